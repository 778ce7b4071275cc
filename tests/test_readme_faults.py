"""Every test the README's fault table names exists (a row whose test was renamed or moved would no longer be
shown by anything)."""

from __future__ import annotations

import ast
import re
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent


def _tests_in(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    return {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


def test_every_test_the_fault_table_names_exists() -> None:
    text = (REPO / "README.md").read_text()
    table = text[text.index("### Faults and what happens"):text.index("## Layout")]
    rows = [line for line in table.splitlines() if line.startswith("| ") and "---" not in line][1:]
    assert len(rows) >= 10
    named = 0
    for row in rows:
        cell = row.rstrip(" |").rsplit(" | ", 1)[-1]
        current: Path | None = None
        for file, name in re.findall(r"`(?:(tests/[\w/]+\.py))?(?:::(\w+))?", cell):
            if file:
                current = REPO / file
                assert current.is_file(), f"{file} (row: {row[:60]})"
            if name:
                assert current is not None and name.split("[")[0] in _tests_in(current), f"{current}::{name}"
                named += 1
    assert named >= 15

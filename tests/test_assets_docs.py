"""docs/assets.md lists every category with the generator's own inventory line."""

from __future__ import annotations

from pathlib import Path

from pipeline.assets.categories import INVENTORY
from pipeline.assets.taxonomy import CATEGORIES

DOC = Path(__file__).resolve().parent.parent / "docs" / "assets.md"


def test_inventory_table_matches_generators() -> None:
    rows = {}
    for line in DOC.read_text().splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) == 4 and cells[0] in CATEGORIES:
            rows[cells[0]] = cells[2]
    assert set(rows) == set(CATEGORIES)
    for cat in CATEGORIES:
        assert rows[cat] == INVENTORY[cat], cat

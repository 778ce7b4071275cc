"""Layering: `pipeline/` is pure compute and imports neither the store layer, the Luigi tasks nor Luigi itself.

Every module under pipeline/ is parsed (not imported), so imports inside functions, under `if TYPE_CHECKING`, and
`importlib.import_module("...")` / `__import__("...")` with a literal name all count.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PIPELINE = REPO / "pipeline"
FORBIDDEN = frozenset({"stores", "tasks", "luigi"})


def imported_modules(tree: ast.AST) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in `tree`, at any depth; relative imports are skipped (they stay
    inside the package)."""
    out: list[tuple[int, str]] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.append((node.lineno, node.module))
        elif isinstance(node, ast.Call) and node.args and isinstance(node.args[0], ast.Constant) \
                and isinstance(node.args[0].value, str):
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else f.id if isinstance(f, ast.Name) else ""
            if name in ("import_module", "__import__"):
                out.append((node.lineno, node.args[0].value))
    return out


def forbidden_imports(path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    rel = path.relative_to(REPO)
    return [f"{rel}:{line}: imports {name}" for line, name in imported_modules(tree)
            if name.split(".")[0] in FORBIDDEN]


def test_pipeline_imports_neither_stores_tasks_nor_luigi() -> None:
    files = sorted(PIPELINE.rglob("*.py"))
    assert len(files) > 10, "pipeline/ not found"
    bad = [hit for f in files for hit in forbidden_imports(f)]
    assert not bad, "pipeline/ must not import stores, tasks or luigi:\n" + "\n".join(bad)


@pytest.mark.parametrize("source", [
    "import stores",
    "import luigi.util as u",
    "from tasks.base import StageTask",
    "def f():\n    from stores import view_data\n",
    "class A:\n    def m(self):\n        import tasks\n",
    "import importlib\nimportlib.import_module('luigi')",
    "__import__('stores.cli')",
])
def test_the_check_sees_every_form_of_import(source: str) -> None:
    assert [name.split(".")[0] for _, name in imported_modules(ast.parse(source))][-1] in FORBIDDEN


def test_the_check_leaves_other_imports_alone() -> None:
    tree = ast.parse("import storesx\nfrom . import tasks\nfrom pipeline.tasks_util import x\nimport numpy")
    assert not [n for _, n in imported_modules(tree) if n.split(".")[0] in FORBIDDEN]

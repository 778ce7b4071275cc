"""A stage's code digest comes from what its task and function import (transitively), not from a hand-kept list:
editing an imported helper changes exactly the fingerprints of the stages that import it, and their dependants."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

import tasks
from tasks.base import StageTask
from tasks.code_deps import forget_code_snapshots, module_closure

REPO = Path(__file__).resolve().parent.parent
STAGES = ("assets", "render", "points", "annotate", "generated", "report")  # not the tests' toy stages


def _fingerprints(root: Path) -> dict[str, str]:
    forget_code_snapshots()
    module_closure.cache_clear()
    return {stage: cls(profile="smoke", store_root=str(root)).fingerprint
            for stage, cls in tasks.all_stage_tasks().items() if stage in STAGES}


@pytest.fixture()
def repo_copy(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The packages a code digest reads, copied, with every stage reading its code there."""
    copy = tmp_path / "repo"
    for pkg in ("pipeline", "tasks", "schemas", "models"):
        shutil.copytree(REPO / pkg, copy / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(StageTask, "CODE_BASE", copy)
    yield copy
    forget_code_snapshots()
    module_closure.cache_clear()


def _changed(before: dict[str, str], after: dict[str, str]) -> set[str]:
    return {s for s in before if before[s] != after[s]}


@pytest.mark.parametrize(("helper", "expected"), [
    ("pipeline/geometry/fps.py", {"points", "annotate", "report"}),
    ("pipeline/generate/prompts.py", {"generated", "report"}),
    ("pipeline/sim/sapien_scene.py", {"render", "points", "annotate", "generated", "report"}),
    ("pipeline/geometry/npcs.py", {"annotate", "report"}),
    ("pipeline/assets/categories.py", {"assets", "render", "points", "annotate", "generated", "report"}),
])
def test_editing_a_helper_changes_exactly_the_right_fingerprints(repo_copy: Path, store_root: Path, helper: str,
                                                                 expected: set[str]) -> None:
    before = _fingerprints(store_root)
    with (repo_copy / helper).open("a") as f:
        f.write("\n# an edit\n")
    assert _changed(before, _fingerprints(store_root)) == expected


def test_a_new_import_brings_its_module_into_the_digest(repo_copy: Path, store_root: Path) -> None:
    from tasks.points import SamplePoints

    assert "pipeline/geometry/npcs.py" not in SamplePoints.code_files()
    fn = repo_copy / "pipeline/points/object_points.py"
    fn.write_text(fn.read_text().replace("def sample_object(", "def _lazy() -> None:\n"
                                         "    from pipeline.geometry.npcs import npcs  # noqa: F401\n\n\n"
                                         "def sample_object(", 1))
    module_closure.cache_clear()
    files = SamplePoints.code_files()
    assert "pipeline/geometry/npcs.py" in files, "an import inside a function counts"
    assert not any(f.startswith(("stores/", "tasks/runner", "tasks/base")) for f in files)


def test_infrastructure_and_other_stages_are_left_out() -> None:
    from tasks.annotate import Annotate

    files = Annotate.code_files()
    assert "tasks/annotate.py" in files and "pipeline/annotate/object_labels.py" in files
    assert "tasks/points.py" not in files and "tasks/render.py" not in files, "upstream tasks enter by fingerprint"
    assert not [f for f in files if f.startswith(("schemas/", "stores/"))]

"""One registry of stages, in schemas/: `stores` reads it without importing `tasks` (a notebook's plain
`import stores`), validates each stage's own metadata, and names the task that builds a stage in its messages."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

import schemas
import tasks
from schemas import RenderMeta
from stores import StoreWriter

REPO = Path(__file__).resolve().parent.parent


def _fresh(code: str, root: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, timeout=120,
                          env={"PATH": "/usr/bin:/bin", "DISCO_STORE_ROOT": str(root), "PYTHONPATH": str(REPO)})


def test_every_stage_has_one_contract_and_its_task() -> None:
    contracts = schemas.all_contracts()
    by_task = tasks.all_stage_tasks()
    pipeline_stages = ["assets", "render", "points", "annotate", "generated", "report"]
    assert [s for s in contracts if s in pipeline_stages] == pipeline_stages
    for stage in pipeline_stages:
        cls = by_task[stage]
        assert cls.__name__ == contracts[stage].task and cls.STAGE == stage
        assert getattr(cls, "contract", contracts[stage]) is contracts[stage]


def test_a_fresh_process_validates_stage_metadata_without_tasks(tmp_path: Path) -> None:
    with StoreWriter("render", "f" * 16, tmp_path) as w:
        w.write("rgb", np.zeros((1, 2, 2, 3), np.uint8), dims=("view", "row", "col", "channel"))
        w.commit(stage_version=1, code_digest="x", params={}, upstream={},
                 stage_meta=RenderMeta(image_size=2, fov_deg=35.0, views_per_object=1, n_views=1))
    code = ("import sys, stores; s = stores.open('render'); print(s.stage_meta['n_views']); "
            "print('tasks' in sys.modules, 'luigi' in sys.modules)")
    r = _fresh(code, tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == ["1", "False", "False"]

    doc_path = tmp_path / "render" / f"{'f' * 16}.zarr" / "zarr.json"
    doc = json.loads(doc_path.read_text())
    del doc["attributes"]["stage_meta"]["n_views"]  # metadata a RenderMeta rejects
    doc_path.write_text(json.dumps(doc))
    r = _fresh("import stores; stores.open('render')", tmp_path)
    assert r.returncode != 0
    assert "stage metadata is invalid" in r.stderr and "luigi --module tasks Render" in r.stderr


def test_messages_name_the_task_that_builds_the_stage(tmp_path: Path) -> None:
    for stage, task in [("annotate", "Annotate"), ("points", "SamplePoints"), ("generated", "GenerateImages")]:
        r = _fresh(f"import stores; stores.open({stage!r})", tmp_path)
        assert r.returncode != 0 and f"luigi --module tasks {task}" in r.stderr, r.stderr

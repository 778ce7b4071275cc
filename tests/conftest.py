"""Shared test set-up: every test gets its own store root, synchronous Dask, the smoke profile, no log file."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parent.parent
os.environ.setdefault("DISCO_NO_LOG_FILE", "1")
os.environ["DISCO_DASK_MODE"] = "sync"
os.environ["DISCO_PROFILE"] = "smoke"
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))
pytest_plugins = ("shared_fixtures",)  # shared fixtures: `mem_root`, `clean`


FIRST = ("tests/test_stage_dag.py::test_run_benchmark_cli",)
"""the longest tests (the whole smoke DAG), run first: under `make test` (two processes, `--dist worksteal`) one
process runs it while the other works through the rest, and whichever is done first takes the other's remaining
tests"""


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    items.sort(key=lambda item: item.nodeid not in FIRST)  # stable: the rest keep their order


@pytest.fixture()
def store_root(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    root = tmp_path / "stores"
    monkeypatch.setenv("DISCO_STORE_ROOT", str(root))
    return root


@pytest.fixture()
def venv_bin() -> Path:
    return Path(sys.executable).parent

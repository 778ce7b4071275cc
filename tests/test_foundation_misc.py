"""Profiles, the per-object executor (sync and a real Dask LocalCluster), the per-run log file, setup script."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import ValidationError

from schemas import PROFILES, Profile, get_profile

REPO = Path(__file__).resolve().parent.parent


def test_profiles() -> None:
    assert set(PROFILES) == {"smoke", "quick", "paper"}
    assert get_profile("quick").n_points == 20000 and get_profile("paper").views_per_object == 32
    assert get_profile("paper").image_size == 800 and get_profile("quick").image_size == 800
    with pytest.raises(ValueError, match="unknown profile 'big'.*paper"):
        get_profile("big")
    with pytest.raises(ValidationError):
        Profile(name="x", description="", objects_per_category=0, intra_test_per_category=0,
                objects_per_unseen_category=1, views_per_object=1, image_size=64, n_points=100,
                generated_variants=0)


def _cube(x: int) -> int:
    if x == 2:
        raise ValueError("bad two")
    return x**3


def test_map_unordered_sync_and_local_cluster(monkeypatch: pytest.MonkeyPatch) -> None:
    from tasks import parallel

    def collect() -> dict[int, object]:
        return {i: (r if e is None else repr(e)) for i, r, e in parallel.map_unordered(_cube, [0, 1, 2, 3])}

    sync = collect()
    assert sync == {0: 0, 1: 1, 2: "ValueError('bad two')", 3: 27}
    monkeypatch.setenv("DISCO_DASK_MODE", "local")
    monkeypatch.setenv("DISCO_DASK_WORKERS", "2")
    try:
        assert collect() == sync
    finally:
        client = parallel.get_client()
        client.close()
        client.cluster.close()
        parallel._CLIENT = None


def test_bad_dask_mode(monkeypatch: pytest.MonkeyPatch) -> None:
    from tasks import parallel

    monkeypatch.setenv("DISCO_DASK_MODE", "threads")
    with pytest.raises(ValueError, match="sync, local or distributed"):
        parallel.dask_mode()
    monkeypatch.setenv("DISCO_DASK_MODE", "local")
    monkeypatch.setenv("DISCO_DASK_ADDRESS", "tcp://127.0.0.1:8786")
    assert parallel.dask_mode() == "distributed"


def test_per_run_log_file(tmp_path: Path) -> None:
    cfg = tmp_path / "luigi.cfg"
    cfg.write_text(f"[pipeline]\nlog_dir = {tmp_path / 'logs'}\n")
    env = {k: v for k, v in os.environ.items() if k != "DISCO_NO_LOG_FILE"}
    env.update(LUIGI_CONFIG_PATH=str(cfg), DISCO_STORE_ROOT=str(tmp_path / "stores"), PYTHONPATH=str(REPO))
    r = subprocess.run([str(Path(sys.executable).parent / "luigi"), "--module", "tasks", "Render",
                        "--profile", "smoke"], cwd=REPO, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    logs = list((tmp_path / "logs").glob("run-*.log"))
    assert len(logs) == 1
    text = logs[0].read_text()  # both stages' events (assets upstream, then render) and Luigi's own lines
    assert '"stage": "assets"' in text and '"stage": "render"' in text and "luigi-interface" in text


def test_setup_system_script_is_a_fast_noop_when_done() -> None:
    """The machine running the tests has been set up, so the script only checks and returns."""

    r = subprocess.run(["bash", str(REPO / "scripts" / "setup-system.sh")], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "ok: mesa-vulkan-drivers" in r.stdout

"""Helpers shared by the fault tests."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from pathlib import Path

import stores

REPO = Path(__file__).resolve().parent.parent


def chunk_checksums(store: stores.Store) -> dict[str, list]:
    """Checksums of every chunk of a store, except metadata (it holds created_at) and `path` (absolute folders,
    which differ between two store roots)."""
    entries = json.loads((store.path / "manifest.json").read_text())
    return {k: v for k, v in entries.items() if not k.endswith("zarr.json") and not k.startswith("path/")}


def kill_luigi_when(args: list[str], env: Mapping[str, str], ready: Callable[[], bool], timeout: float = 300.0,
                    what: str = "the run made no progress") -> None:
    """Run `luigi --module tasks ARGS --no-lock` in a session of its own and SIGKILL it (and its children) as soon
    as `ready()` is true. Fails if it finishes first or `ready()` stays false for `timeout` seconds."""
    proc = subprocess.Popen([str(Path(sys.executable).parent / "luigi"), "--module", "tasks", *args, "--no-lock"],
                            cwd=REPO, env=dict(env), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    deadline = time.time() + timeout
    try:
        while time.time() < deadline:
            if ready():
                return
            assert proc.poll() is None, "the run finished before it could be killed"
            time.sleep(0.02)
        raise AssertionError(what)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()

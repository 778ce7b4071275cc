"""On-disk layout: `<root>/<stage>/<fingerprint>.zarr`, `<root>/<stage>/latest`, temporaries and work areas."""

from __future__ import annotations

import os
import socket
import time
import uuid
from pathlib import Path

from stores.fspath import StorePath, local_mirror, mtime, rmtree

STORE_SUFFIX = ".zarr"
TMP_TAG = ".tmp-"
WORK_SUFFIX = ".work"
MARKER = ".committed"
MANIFEST = "manifest.json"
LATEST = "latest"
STALE_AFTER_S = 6 * 3600.0
"""A temporary of another host (or one we cannot attribute) older than this is stale."""


def stage_dir(root: StorePath, stage: str) -> StorePath:
    return root / stage


def store_path(root: StorePath, stage: str, fp: str) -> StorePath:
    return root / stage / f"{fp}{STORE_SUFFIX}"


def work_path(root: StorePath, stage: str, fp: str) -> Path:
    """Per-object progress of an unfinished run (kept across crashes so a re-run resumes). Always on a local disk:
    beside the store for a local root, in the root's local mirror (`stores.fspath.local_mirror`) otherwise."""
    return local_mirror(root / stage) / f"{fp}{WORK_SUFFIX}"


def tmp_path(root: StorePath, stage: str, fp: str) -> StorePath:
    return root / stage / f"{fp}{STORE_SUFFIX}{TMP_TAG}{socket.gethostname()}-{os.getpid()}-{uuid.uuid4().hex[:8]}"


def pid_alive(pid: int) -> bool:
    """True if process `pid` exists on this host (also when it belongs to another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def is_stale_temporary(path: StorePath) -> bool:
    """True for a temporary whose writer is gone: same host and dead pid, or older than STALE_AFTER_S."""
    if TMP_TAG not in path.name:
        return False
    parts = path.name.split(TMP_TAG, 1)[1].rsplit("-", 2)
    try:
        old = time.time() - mtime(path) > STALE_AFTER_S
    except FileNotFoundError:
        return False
    mine = len(parts) == 3 and parts[0] == socket.gethostname() and parts[1].isdigit()
    return old or (mine and not pid_alive(int(parts[1])))


def clean_stale_temporaries(root: StorePath, stage: str) -> list[StorePath]:
    """Remove temporaries of crashed writers under `<root>/<stage>`; return what was removed."""
    d = stage_dir(root, stage)
    removed = [p for p in (d.iterdir() if d.is_dir() else ()) if is_stale_temporary(p)]
    for p in removed:
        rmtree(p)
    return removed


def read_latest(root: StorePath, stage: str) -> str | None:
    try:
        return (stage_dir(root, stage) / LATEST).read_text().strip() or None
    except FileNotFoundError:
        return None


def write_latest(root: StorePath, stage: str, fp: str) -> None:
    """Point `latest` at `fp`, atomically: a temporary then os.replace on a local disk; elsewhere one whole-object
    write (atomic on object storage)."""
    d = stage_dir(root, stage)
    d.mkdir(parents=True, exist_ok=True)
    if not isinstance(d, Path):
        (d / LATEST).write_text(fp + "\n")
        return
    tmp = d / f".{LATEST}.{os.getpid()}.{uuid.uuid4().hex[:6]}"
    tmp.write_text(fp + "\n")
    os.replace(tmp, d / LATEST)


def list_stages(root: StorePath) -> list[str]:
    return sorted(p.name for p in root.iterdir() if p.is_dir() and not p.name.startswith(".")) if root.is_dir() else []


def list_fingerprints(root: StorePath, stage: str) -> list[str]:
    """Fingerprints of committed-looking stores of `stage` (those with the marker), newest first."""
    d = stage_dir(root, stage)
    found = [p for p in (d.iterdir() if d.is_dir() else ()) if p.name.endswith(STORE_SUFFIX) and (p / MARKER).is_file()]
    found.sort(key=lambda p: mtime(p / MARKER), reverse=True)
    return [p.name[: -len(STORE_SUFFIX)] for p in found]

"""The per-(stage, fingerprint) lock that keeps two runs from building one store at the same time.

On a local root it is an `flock` on `<root>/<stage>/<fp>.lock` (released by the kernel when the holder dies). Where
there is no flock (object storage, `memory://`) it is a lease: the file `<fp>.lock` created with exclusive create
(`open(..., "xb")`), holding the owner's host, pid, a token and a heartbeat time that a thread refreshes. A waiter
takes the lease over when its holder is gone: the heartbeat is older than `stale_after_s`, or the holder ran on
this host and its pid is dead. Both wait for the holder, then the waiter finds the store committed and does nothing.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stores import layout
from stores.fspath import FsPath, StorePath, rmtree

log = logging.getLogger(__name__)

LEASE_STALE_AFTER_S = 120.0
LEASE_HEARTBEAT_S = 20.0


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@contextlib.contextmanager
def file_lock(path: Path, what: str) -> Iterator[None]:
    """An exclusive flock on `path` for the block; logs once if it has to wait."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_CREAT | os.O_RDWR, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log.info("%s is being built by another run; waiting for it", what)
            fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        fcntl.flock(fd, fcntl.LOCK_UN)
        os.close(fd)


class LeaseLock:
    """An exclusive lease on an fsspec path (see the module docstring). Use as a context manager."""

    def __init__(self, path: FsPath, what: str = "", stale_after_s: float = LEASE_STALE_AFTER_S,
                 heartbeat_s: float = LEASE_HEARTBEAT_S, poll_s: float = 0.5) -> None:
        self.path = path
        self.what = what or str(path)
        self.stale_after_s = stale_after_s
        self.heartbeat_s = heartbeat_s
        self.poll_s = poll_s
        self.token = uuid.uuid4().hex
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def _record(self) -> bytes:
        return json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": self.token,
                           "time": time.time()}).encode()

    def _holder(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_bytes())
        except FileNotFoundError:
            return None
        except (ValueError, OSError):  # being written right now, or garbage: judge it by its age
            try:
                return {"time": self.path.stat().st_mtime}
            except FileNotFoundError:
                return None
        return data if isinstance(data, dict) else {"time": 0.0}

    def _is_stale(self, holder: dict[str, Any]) -> bool:
        if time.time() - float(holder.get("time", 0.0)) > self.stale_after_s:
            return True
        pid = holder.get("pid")
        return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not _pid_alive(pid)

    def _try_create(self) -> bool:
        self.path.parent.mkdir()
        try:
            with self.path.open("xb") as f:
                f.write(self._record())
        except FileExistsError:
            return False
        return True

    def acquire(self) -> None:
        waited = False
        while not self._try_create():
            holder = self._holder()
            if holder is not None and self._is_stale(holder):
                again = self._holder()  # only break the lease we judged, not a fresh one taken meanwhile
                if again is not None and again.get("token") == holder.get("token"):
                    log.warning("%s: taking over a stale lock %s (holder %s)", self.what, self.path, holder)
                    self.path.unlink(missing_ok=True)
                continue
            if not waited:
                log.info("%s is being built by another run; waiting for it", self.what)
                waited = True
            time.sleep(self.poll_s)
        self._stop.clear()
        self._thread = threading.Thread(target=self._beat, name=f"lease {self.path.name}", daemon=True)
        self._thread.start()

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            holder = self._holder()
            if holder is None or holder.get("token") != self.token:
                log.error("%s: lost the lock %s (taken over as stale)", self.what, self.path)
                return
            self.path.write_bytes(self._record())

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        holder = self._holder()
        if holder is not None and holder.get("token") == self.token:
            self.path.unlink(missing_ok=True)

    def __enter__(self) -> LeaseLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextlib.contextmanager
def stage_lock(root: StorePath, stage: str, fp: str) -> Iterator[None]:
    """An exclusive lock on (stage, fingerprint) for a whole run: a second run of the same stage on the same root
    (another process, another Luigi worker, another machine) waits here, then finds the store committed."""
    d = layout.stage_dir(root, stage)
    what = f"{stage}: {fp}"
    if isinstance(d, Path):
        with file_lock(d / f"{fp}.lock", what):
            yield
    else:
        with LeaseLock(d / f"{fp}.lock", what):
            yield


def clean_abandoned_partials(root: StorePath, stage: str) -> list[StorePath]:
    """On a non-local root (stores written in place): remove `<fp>.zarr` folders without a commit marker whose lease
    no live run holds, i.e. writes of crashed runs. Returns what was removed. A local root has none (it writes
    temporaries; see `layout.clean_stale_temporaries`)."""
    d = layout.stage_dir(root, stage)
    if isinstance(d, Path) or not d.is_dir():
        return []
    removed: list[StorePath] = []
    for p in d.iterdir():
        if not p.name.endswith(layout.STORE_SUFFIX) or (p / layout.MARKER).exists():
            continue
        lease = LeaseLock(d / f"{p.name[: -len(layout.STORE_SUFFIX)]}.lock")
        holder = lease._holder()
        if holder is None or lease._is_stale(holder):
            rmtree(p)
            removed.append(p)
    return removed

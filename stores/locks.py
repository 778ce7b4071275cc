"""The per-(stage, fingerprint) lock that keeps two runs from building one store at the same time.

On a local root it is a `filelock.FileLock` (an flock, released by the kernel when the holder dies) on
`<root>/<stage>/<fp>.lock`. Where there is no flock (object storage, `memory://`) it is a lease: the file `<fp>.lock`
created with exclusive create (`open(..., "xb")`; a filesystem that does not honour it is refused), holding the
owner's host, pid, a token and a heartbeat time that a thread refreshes. A waiter takes the lease over when its holder
is gone: the heartbeat is older than `stale_after_s` (`DISCO_LEASE_STALE_S`, default 120 s), or the holder ran on
this host and its pid is dead; only one waiter breaks a given stale lease. A holder checks that the lease is still its
own just before it commits. Either way the waiter then finds the store committed and does nothing.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import socket
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from filelock import FileLock, Timeout
from upath import UPath

from stores import layout
from stores.errors import LockLostError, StoreError
from stores.fspath import StorePath, mtime, rmtree

log = logging.getLogger(__name__)

ENV_LEASE_STALE_S = "DISCO_LEASE_STALE_S"
LEASE_STALE_AFTER_S = 120.0
LEASE_HEARTBEAT_S = 20.0
_EXCLUSIVE_OK: set[Any] = set()  # filesystems whose exclusive create was checked


def check_exclusive_create(directory: UPath) -> None:
    """Refuse filesystems where `open(path, "xb")` is not exclusive (e.g. s3fs releases before mid-2025 treat it as
    "wb"): a lease there would exclude no one. Probed once per filesystem object and process."""
    if directory.fs in _EXCLUSIVE_OK:
        return
    probe = directory / f".exclusive-create-probe-{uuid.uuid4().hex[:8]}"
    try:
        with probe.open("xb") as f:
            f.write(b"1")
        try:
            with probe.open("xb") as f:
                f.write(b"2")
        except FileExistsError:
            _EXCLUSIVE_OK.add(directory.fs)
            return
        raise StoreError(directory, "this filesystem does not honour exclusive create (open mode 'xb'), so two runs "
                         "could build one store at once", "upgrade its fsspec backend (s3fs >= 2025.5) or use a "
                         "local or network-mounted path as the store root")
    except (NotImplementedError, ValueError) as exc:
        raise StoreError(directory, f"this filesystem cannot create a file exclusively ({exc})",
                         "use a filesystem whose fsspec backend supports mode 'xb', or a local path") from exc
    finally:
        probe.unlink(missing_ok=True)


class LeaseLock:
    """An exclusive lease on an fsspec path (see the module docstring). Use as a context manager.

    Taking over a stale lease is itself exclusive: the taker first creates `<lock>.takeover-<stale token>` with
    exclusive create, so of several waiters that judge one lease stale only one breaks it, and it re-reads the
    lease before breaking it, so a lease taken meanwhile is never broken.
    """

    def __init__(self, path: UPath, what: str = "", stale_after_s: float | None = None,
                 heartbeat_s: float | None = None, poll_s: float = 0.5) -> None:
        self.path, self.what, self.poll_s = path, what or str(path), poll_s
        self.stale_after_s = stale_after_s or float(os.environ.get(ENV_LEASE_STALE_S) or LEASE_STALE_AFTER_S)
        self.heartbeat_s = heartbeat_s or min(LEASE_HEARTBEAT_S, self.stale_after_s / 6)
        self.token = uuid.uuid4().hex
        self._stop, self._lost = threading.Event(), threading.Event()
        self._thread: threading.Thread | None = None

    def _record(self) -> bytes:
        return json.dumps({"host": socket.gethostname(), "pid": os.getpid(), "token": self.token,
                           "time": time.time()}).encode()

    def _holder(self) -> dict[str, Any] | None:
        try:
            data = json.loads(self.path.read_bytes())
            return data if isinstance(data, dict) else {"time": 0.0}
        except FileNotFoundError:
            return None
        except (ValueError, OSError):  # being written right now, or garbage: judge it by its age
            try:
                return {"time": mtime(self.path)}
            except FileNotFoundError:
                return None

    def _is_stale(self, holder: dict[str, Any]) -> bool:
        """Heartbeat older than `stale_after_s` (by this machine's clock: keep clocks in sync), or a holder on this
        host whose process is gone."""
        if time.time() - float(holder.get("time", 0.0)) > self.stale_after_s:
            return True
        pid = holder.get("pid")
        return holder.get("host") == socket.gethostname() and isinstance(pid, int) and not layout.pid_alive(pid)

    def _create(self, path: UPath) -> bool:
        try:
            with path.open("xb") as f:
                f.write(self._record())
        except FileExistsError:
            return False
        return True

    def _try_take_over(self, holder: dict[str, Any]) -> None:
        """Break the stale lease `holder` if this process wins the right to (see the class docstring)."""
        claim = self.path.with_name(f"{self.path.name}.takeover-{holder.get('token', 'unknown')}")
        if not self._create(claim):
            return  # another waiter is breaking it
        try:
            again = self._holder()
            if again is not None and again.get("token") == holder.get("token") and self._is_stale(again):
                log.warning("%s: taking over a stale lock %s (holder %s)", self.what, self.path, holder)
                self.path.unlink(missing_ok=True)
        finally:
            claim.unlink(missing_ok=True)

    def try_acquire(self) -> bool:
        """One attempt (breaking a stale lease if need be); True if the lease is now ours."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        check_exclusive_create(self.path.parent)
        for _ in range(3):
            if self._create(self.path):
                self._stop.clear()
                self._lost.clear()
                self._thread = threading.Thread(target=self._beat, name=f"lease {self.path.name}", daemon=True)
                self._thread.start()
                return True
            holder = self._holder()
            if holder is not None:
                if not self._is_stale(holder):
                    return False
                self._try_take_over(holder)
        return False

    def _beat(self) -> None:
        """Renew the lease every `heartbeat_s`; a failed renewal (a network error) is retried at the next beat."""
        while not self._stop.wait(self.heartbeat_s):
            try:
                holder = self._holder()
                if holder is not None and "token" in holder and holder.get("token") != self.token:
                    log.error("%s: lost the lock %s (taken over as stale by %s)", self.what, self.path, holder)
                    self._lost.set()
                    return
                self.path.write_bytes(self._record())
            except Exception as exc:  # noqa: BLE001 - keep beating; staleness takes minutes of failures
                log.warning("%s: could not renew the lock %s (%r); retrying", self.what, self.path, exc)

    def assert_held(self) -> None:
        """Raise StoreError unless the lease is still ours (call before committing)."""
        holder = self._holder()
        if self._lost.is_set() or holder is None or holder.get("token") != self.token:
            raise LockLostError(self.path, f"{self.what}: this run lost its lock (taken over as stale by another "
                                "run); nothing was committed", "run again; keep the heartbeat alive (a process paused "
                                f"for more than {self.stale_after_s:.0f} s loses its lock)")

    def release(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None
        holder = self._holder()
        if holder is not None and holder.get("token") == self.token:
            self.path.unlink(missing_ok=True)

    def acquire(self) -> None:
        waited = False
        while not self.try_acquire():
            if not waited:
                log.info("%s is being built by another run; waiting for it", self.what)
                waited = True
            time.sleep(self.poll_s)

    def __enter__(self) -> LeaseLock:
        self.acquire()
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


@contextlib.contextmanager
def stage_lock(root: StorePath, stage: str, fp: str) -> Iterator[Callable[[], None]]:
    """An exclusive lock on (stage, fingerprint) for a whole run: a second run of the same stage on the same root
    (another process, another Luigi worker, another machine) waits here, then finds the store committed.

    Yields a check to call just before committing: it raises StoreError if a lease was lost meanwhile (a flock
    cannot be lost; its check does nothing). On a non-local root the filesystem's listing cache is dropped once
    the lock is held, so what the run then sees of the store is current."""
    d, what = layout.stage_dir(root, stage), f"{stage}: {fp}"
    if not isinstance(d, Path):
        with LeaseLock(d / f"{fp}.lock", what) as lease:
            d.fs.invalidate_cache()
            yield lease.assert_held
        return
    d.mkdir(parents=True, exist_ok=True)
    lock = FileLock(d / f"{fp}.lock")
    try:
        lock.acquire(timeout=0)
    except Timeout:
        log.info("%s is being built by another run; waiting for it", what)
        lock.acquire()
    try:
        yield lambda: None
    finally:
        lock.release()


def clean_abandoned_partials(root: StorePath, stage: str) -> list[StorePath]:
    """On a non-local root (stores written in place): remove `<fp>.zarr` folders without a commit marker that no
    run is writing: the cleaner takes each one's lease itself first (without waiting), so it never deletes a store
    being written or one committed meanwhile. Returns what was removed. A local root has none (it writes
    temporaries; see `layout.clean_stale_temporaries`)."""
    d = layout.stage_dir(root, stage)
    if isinstance(d, Path) or not d.is_dir():
        return []
    removed: list[StorePath] = []
    for p in list(d.iterdir()):
        if not p.name.endswith(layout.STORE_SUFFIX) or (p / layout.MARKER).exists():
            continue
        lease = LeaseLock(d / f"{p.name[: -len(layout.STORE_SUFFIX)]}.lock", f"clean-tmp {p.name}")
        if lease.try_acquire():
            try:
                d.fs.invalidate_cache()
                if not (p / layout.MARKER).exists():
                    rmtree(p)
                    removed.append(p)
            finally:
                lease.release()
    return removed

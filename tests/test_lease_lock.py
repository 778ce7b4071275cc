"""The lease lock of non-local store roots, in real processes: exclusive across processes, taken over from dead
or silent holders by one waiter at a time, a heartbeat that survives transient errors, a refused filesystem without
exclusive create; and writers killed (SIGKILL) or paused (SIGSTOP) mid-write on a `simremote://` root."""

from __future__ import annotations

import json
import multiprocessing as mp
import os
import signal
import socket
import subprocess
import sys
import textwrap
import threading
import time
import uuid
from pathlib import Path

import fsspec
import numpy as np
import pytest
import sim_remote_fs
import upath.registry
from shared_fixtures import _write
from upath import UPath

import stores
from stores import StoreError, StoreWriter, layout
from stores.fspath import rmtree
from stores.locks import LeaseLock, stage_lock

TESTS = Path(__file__).resolve().parent

MEM = fsspec.filesystem("memory")



def _file_fspath(path: Path) -> UPath:
    """A lease on the local disk through fsspec, so that several processes can share it in a test."""
    return UPath(path, protocol="file")


def _hold(lock_path: str, log_path: str, name: str, hold_s: float) -> None:
    lock = LeaseLock(_file_fspath(Path(lock_path)), stale_after_s=2.0, heartbeat_s=0.2, poll_s=0.05)
    with lock:
        with open(log_path, "a") as f:
            f.write(f"{name} start {time.time()}\n")
        time.sleep(hold_s)
        with open(log_path, "a") as f:
            f.write(f"{name} end {time.time()}\n")


def test_lease_lock_is_exclusive_across_processes(tmp_path: Path) -> None:
    """Two processes; each holds the lease longer than `stale_after_s`, so only the heartbeat keeps the other out."""
    lock, log = tmp_path / "x.lock", tmp_path / "log.txt"
    ctx = mp.get_context("spawn")
    procs = [ctx.Process(target=_hold, args=(str(lock), str(log), n, 3.0)) for n in ("a", "b")]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
        assert p.exitcode == 0
    events = [line.split() for line in log.read_text().splitlines()]
    assert [e[1] for e in events] == ["start", "end", "start", "end"]
    assert events[0][0] == events[1][0] and events[2][0] == events[3][0] != events[0][0]
    assert not lock.exists()


def test_lease_lock_takes_over_dead_or_silent_holders(tmp_path: Path) -> None:
    lock = _file_fspath(tmp_path / "y.lock")
    # a holder on this host whose process is gone
    dead = mp.get_context("spawn").Process(target=time.sleep, args=(0,))
    dead.start()
    dead.join()
    assert dead.pid is not None
    lock.write_text(json.dumps({"host": socket.gethostname(), "pid": dead.pid, "token": "old", "time": time.time()}))
    t0 = time.time()
    with LeaseLock(lock, stale_after_s=60, poll_s=0.05) as held:
        assert json.loads(lock.read_text())["token"] == held.token
    assert time.time() - t0 < 5 and not lock.exists()
    # a holder on another machine whose heartbeat stopped long ago
    lock.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "old", "time": time.time() - 600}))
    with LeaseLock(lock, stale_after_s=60, poll_s=0.05):
        pass
    # a live holder on another machine: wait until it lets go
    lock.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "live", "time": time.time()}))
    got = threading.Event()

    def waiter() -> None:
        with LeaseLock(lock, stale_after_s=60, poll_s=0.05):
            got.set()

    t = threading.Thread(target=waiter)
    t.start()
    time.sleep(1.0)
    assert not got.is_set()
    lock.unlink()
    t.join(10)
    assert got.is_set()


def test_a_writer_that_lost_its_lease_commits_nothing(mem_root: UPath) -> None:
    lock_path = mem_root / "toy" / "lost.lock"
    lease = LeaseLock(lock_path, heartbeat_s=60)
    with lease:
        with pytest.raises(StoreError, match="lost its lock"):
            with StoreWriter("toy", "lost", mem_root, before_commit=lease.assert_held) as w:
                w.write("x", np.ones(4), dims=("i",))
                # another run judged the lease stale and took it over
                lock_path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "theirs",
                                                 "time": time.time()}))
                w.commit(stage_version=1, code_digest="c0de", params={}, upstream={})
        assert not (mem_root / "toy" / "lost.zarr" / layout.MARKER).exists()
        assert json.loads(lock_path.read_text())["token"] == "theirs"  # release leaves their lease alone
    assert lock_path.exists()


def test_lease_heartbeat_survives_transient_errors(mem_root: UPath, monkeypatch: pytest.MonkeyPatch) -> None:
    """One failed renewal (a network error) must not stop the heartbeat: the lease stays fresh and nobody takes
    it over, though it is held for several times `stale_after_s`."""
    lock_path = mem_root / "toy" / "beat.lock"
    kind = type(lock_path)
    real = kind.write_bytes
    failures = {"left": 2}

    def flaky(self: UPath, data: bytes) -> None:
        if self == lock_path and failures["left"] > 0:
            failures["left"] -= 1
            raise OSError("503 Slow Down")
        real(self, data)

    monkeypatch.setattr(kind, "write_bytes", flaky)
    got = threading.Event()
    with LeaseLock(lock_path, stale_after_s=1.0, heartbeat_s=0.1) as held:
        def other() -> None:
            with LeaseLock(lock_path, stale_after_s=1.0, heartbeat_s=0.1, poll_s=0.05):
                got.set()

        t = threading.Thread(target=other)
        t.start()
        time.sleep(3.0)
        assert failures["left"] == 0 and not got.is_set()
        held.assert_held()
    t.join(10)
    assert got.is_set()


def test_many_waiters_on_a_stale_lease_enter_one_at_a_time(mem_root: UPath) -> None:
    lock_path = mem_root / "toy" / "crowd.lock"
    lock_path.write_text(json.dumps({"host": "elsewhere", "pid": 1, "token": "dead", "time": time.time() - 999}))
    inside: list[int] = []
    overlaps: list[int] = []
    order: list[int] = []

    def waiter(i: int) -> None:
        with LeaseLock(lock_path, stale_after_s=60, heartbeat_s=0.05, poll_s=0.01):
            inside.append(i)
            if len(inside) > 1:
                overlaps.append(i)
            time.sleep(0.1)
            order.append(i)
            inside.remove(i)

    threads = [threading.Thread(target=waiter, args=(i,)) for i in range(6)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30)
    assert sorted(order) == list(range(6)) and overlaps == []
    assert not lock_path.exists() and not list((mem_root / "toy").glob("crowd.lock.takeover-*"))


def test_a_filesystem_without_exclusive_create_is_refused(tmp_path: Path) -> None:
    from fsspec.implementations.memory import MemoryFileSystem

    class NoExclusive(MemoryFileSystem):
        protocol = ("noexcl",)

        def _open(self, path: str, mode: str = "rb", **kwargs: object) -> object:
            return super()._open(path, mode.replace("x", "w"), **kwargs)

    class NoExclusivePath(UPath):
        pass

    fsspec.register_implementation("noexcl", NoExclusive, clobber=True)
    upath.registry.register_implementation("noexcl", NoExclusivePath, clobber=True)
    d = UPath(f"noexcl:///noexcl-{uuid.uuid4().hex[:6]}")
    with pytest.raises(StoreError, match="does not honour exclusive create"):
        LeaseLock(d / "x.lock").acquire()
    rmtree(d)


# -- real writer processes on a non-local root: killed, or paused until their lease is taken over -------------------
WRITER = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    import numpy as np
    import sim_remote_fs
    sim_remote_fs.register()
    import stores
    from stores.locks import stage_lock
    root, fp, ready, go = stores.store_root(sys.argv[1]), sys.argv[2], Path(sys.argv[3]), Path(sys.argv[4])
    with stage_lock(root, "toy", fp) as still_held:
        with stores.StoreWriter("toy", fp, root, before_commit=still_held) as w:
            for i in range(3):
                w.write(f"a{i}", np.full((4, 100), i), dims=("view", "point"), chunks=(1, 100))
            ready.write_text("written")
            while not go.exists():
                time.sleep(0.02)
            w.commit(stage_version=1, code_digest="c0de", params={}, upstream={})
""")


def _start_writer(tmp_path: Path, root: UPath, fp: str, **env: str) -> tuple[subprocess.Popen[str], Path]:
    """A process that takes the stage lock, writes three arrays in place, signals through a file, and commits once
    the returned `go` file exists."""
    ready, go = tmp_path / f"{fp}.ready", tmp_path / f"{fp}.go"
    path = os.pathsep.join([str(TESTS), str(TESTS.parent), os.environ.get("PYTHONPATH", "")])
    proc = subprocess.Popen([sys.executable, "-c", WRITER, str(root), fp, str(ready), str(go)], text=True,
                            env=dict(os.environ, PYTHONPATH=path, **env), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    deadline = time.time() + 60
    while not ready.exists():
        assert proc.poll() is None, proc.communicate()
        assert time.time() < deadline, "the writer never got going"
        time.sleep(0.02)
    return proc, go


@pytest.fixture()
def remote_root(tmp_path: Path) -> UPath:
    sim_remote_fs.register()
    root = stores.store_root(f"simremote://{tmp_path}/remote")
    assert isinstance(root, UPath) and not isinstance(root, Path)
    return root


def test_a_writer_killed_mid_write_leaves_a_partial_store_that_the_next_run_replaces(
        tmp_path: Path, remote_root: UPath) -> None:
    proc, _ = _start_writer(tmp_path, remote_root, "dead")
    os.kill(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=30)
    folder, lock = tmp_path / "remote" / "toy" / "dead.zarr", tmp_path / "remote" / "toy" / "dead.lock"
    assert (folder / "a0").is_dir() and lock.exists(), "the killed writer left its arrays and its lease"
    with pytest.raises(StoreError, match="partial \\(no commit marker\\)"):
        stores.open_store("toy", "dead", remote_root, verify="none")
    assert not stores.is_valid("toy", "dead", remote_root, verify="none") and stores.list(remote_root) == []
    t0 = time.time()
    with stage_lock(remote_root, "toy", "dead"):  # the dead holder's lease is taken over at once (its pid is gone)
        assert time.time() - t0 < 10
        _write(remote_root, "dead")  # ... and the partial write is removed before writing
    s = stores.open_store("toy", "dead", remote_root)
    assert "x" in s and "a0" not in s and not lock.exists()


def test_a_paused_writer_whose_lease_was_taken_over_commits_nothing(tmp_path: Path, remote_root: UPath) -> None:
    """The writer is stopped (SIGSTOP) past its lease's stale time (2 s here); another run takes the lease over,
    rebuilds the store and commits it; the writer, continued (SIGCONT), must raise at its commit and leave the other
    run's store and lease as they are."""
    proc, go = _start_writer(tmp_path, remote_root, "lost", DISCO_LEASE_STALE_S="2")
    lock_path = remote_root / "toy" / "lost.lock"
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        t0 = time.time()
        with LeaseLock(lock_path, stale_after_s=2.0, poll_s=0.05) as theirs:
            assert time.time() - t0 > 1.0, "a live holder's lease was broken before it went stale"
            with StoreWriter("toy", "lost", remote_root, before_commit=theirs.assert_held) as w:
                w.write("x", np.ones((4, 100)), dims=("view", "point"))
                w.commit(stage_version=1, code_digest="c0de", params={}, upstream={})
            go.write_text("go")
            os.kill(proc.pid, signal.SIGCONT)
            _, err = proc.communicate(timeout=60)
            assert proc.returncode != 0 and "lost its lock" in err, err
            assert json.loads(lock_path.read_text())["token"] == theirs.token, "the other run's lease was touched"
        s = stores.open_store("toy", "lost", remote_root, verify="full")
        assert "x" in s and "a0" not in s
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
            proc.communicate()

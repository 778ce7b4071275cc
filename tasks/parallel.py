"""Per-object fan-out: synchronous, a Dask LocalCluster, or an existing Dask cluster.

Mode from `DISCO_DASK_MODE` or `luigi.cfg [dask] mode` (sync | local | distributed); the address of an existing
cluster from `DISCO_DASK_ADDRESS` or `[dask] scheduler_address` (setting an address implies `distributed`).
One client is kept per process, so worker processes (and the SAPIEN renderer each keeps alive) are reused across
stages. Results never depend on the mode: seeds come from (root seed, stage, object), not from worker order.
"""

from __future__ import annotations

import logging
import multiprocessing.util
import os
from collections.abc import Callable, Iterator, Sequence
from typing import Any

from stores.config import read_cfg

log = logging.getLogger(__name__)
_CLIENT: Any = None
_OWN_CLUSTER = False
WORKER_CONFIG = {"distributed.worker.profile.enabled": False}
"""Dask settings of the LocalCluster's workers: no statistical profiler. It samples the task thread's Python stack
every 10 ms holding the GIL, and its cost grows with the worker's age: oracle episodes ran 1.2 times slower in one
worker (`python -m bench scaleout`), the smoke oracle's eight 2.2 times once. An existing cluster is configured by
whoever started it (docs/scaleout.md)."""


def dask_mode() -> str:
    addr = dask_address()
    mode = os.environ.get("DISCO_DASK_MODE") or read_cfg("dask", "mode", "local") or "local"
    if addr and mode != "sync":
        return "distributed"
    if mode not in {"sync", "local", "distributed"}:
        raise ValueError(f"[dask] mode must be sync, local or distributed, not {mode!r}")
    return mode


def dask_address() -> str | None:
    return os.environ.get("DISCO_DASK_ADDRESS") or read_cfg("dask", "scheduler_address", "") or None


def n_workers() -> int:
    value = os.environ.get("DISCO_DASK_WORKERS") or read_cfg("dask", "n_workers", "0") or "0"
    n = int(value)
    return n if n > 0 else max(1, os.cpu_count() or 1)


def get_client() -> Any:
    """The process's Dask client (created on first use), or None in sync mode."""
    global _CLIENT, _OWN_CLUSTER
    mode = dask_mode()
    if mode == "sync":
        return None
    if _CLIENT is not None and _CLIENT.status == "running":
        want = dask_address()
        if want is None or _CLIENT.scheduler.address == want:
            return _CLIENT
        reset_client()
    import dask
    from distributed import Client, LocalCluster

    if mode == "distributed":
        addr = dask_address()
        if not addr:
            raise ValueError("[dask] mode = distributed needs [dask] scheduler_address or DISCO_DASK_ADDRESS")
        log.info("connecting to Dask scheduler at %s", addr)
        _CLIENT = Client(addr)
        _OWN_CLUSTER = False
    else:
        workers = n_workers()
        log.info("starting a Dask LocalCluster with %d worker processes", workers)
        previous = os.environ.get("DISCO_DASK_WORKER")
        os.environ["DISCO_DASK_WORKER"] = "1"  # inherited by the worker processes: no per-run log file there
        try:
            with dask.config.set(WORKER_CONFIG):  # the nannies hand the config to the processes they start
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None, host="127.0.0.1")
        finally:
            if previous is None:
                os.environ.pop("DISCO_DASK_WORKER", None)
        _CLIENT = Client(cluster)
        _OWN_CLUSTER = True
        # Closed before the process's daemonic children are terminated at its exit (multiprocessing runs
        # finalizers with an exit priority first): a Luigi worker process (`--workers 2`) ends after its task, and
        # otherwise the nannies saw their workers killed, restarted them, and the restarts died as the process
        # went, leaving a traceback in a successful run's log (tests/test_scaleout.py). A worker that has imported
        # SAPIEN does not finish its own exit: its nanny kills it after 4 s (a warning), and none is restarted;
        # Luigi takes the task's result before its process ends, so the wait holds up no other task.
        multiprocessing.util.Finalize(None, reset_client, exitpriority=10)
    return _CLIENT


def reset_client() -> None:
    """Close the process's Dask client (and the LocalCluster it started); the next use makes a new one."""
    global _CLIENT
    if _CLIENT is not None:
        cluster = _CLIENT.cluster if _OWN_CLUSTER else None
        _CLIENT.close()
        if cluster is not None:
            cluster.close()
        _CLIENT = None


FAULT_ENV = "DISCO_FAULT_KILL_ONCE"
"""Fault injection for the tests: "<marker file>" makes the first task that finds no marker create it and kill its
own process with SIGKILL (a worker lost mid-stage). Unset in normal runs."""


def _run_item(fn: Callable[..., Any], item: Any, *args: Any, **kwargs: Any) -> Any:
    marker = os.environ.get(FAULT_ENV)
    if marker:
        try:
            fd = os.open(marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            pass
        else:
            os.close(fd)
            import signal

            log.warning("fault injection: killing worker process %d", os.getpid())
            os.kill(os.getpid(), signal.SIGKILL)
    return fn(item, *args, **kwargs)


def map_unordered(
    fn: Callable[..., Any], items: Sequence[Any], *args: Any, sync: bool = False, **kwargs: Any
) -> Iterator[tuple[int, Any, BaseException | None]]:
    """Apply `fn(item, *args, **kwargs)` to every item; yield (index, result, error) as each finishes.

    An error raised by one item is yielded, not raised, so one bad object never takes down the others. `sync=True`
    runs in this process whatever the mode (for work that needs something only this process has).
    """
    client = None if sync else get_client()
    if client is None:
        for i, item in enumerate(items):
            try:
                yield i, fn(item, *args, **kwargs), None
            except Exception as exc:  # noqa: BLE001 - reported to the caller per item
                yield i, None, exc
        return
    from distributed import as_completed

    futures = {client.submit(_run_item, fn, item, *args, pure=False, retries=2, **kwargs): i
               for i, item in enumerate(items)}
    for fut in as_completed(futures):
        i = futures[fut]
        try:
            yield i, fut.result(), None
        except Exception as exc:  # noqa: BLE001
            yield i, None, exc

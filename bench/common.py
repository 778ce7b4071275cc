"""Timing helpers shared by the benchmarks."""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import psutil

log = logging.getLogger("bench")


def best_of(fn: Callable[[], Any], repeats: int = 5) -> float:
    """Best wall time of `repeats` calls, in seconds."""
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def best_of_pair(a: Callable[[], Any], b: Callable[[], Any], repeats: int = 7) -> tuple[float, float]:
    """Best wall times of `a` and `b`, measured alternately so that drift in the machine affects both alike."""
    ta, tb = float("inf"), float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        a()
        ta = min(ta, time.perf_counter() - t0)
        t0 = time.perf_counter()
        b()
        tb = min(tb, time.perf_counter() - t0)
    return ta, tb


def report(name: str, value: float, unit: str, reference: str, ratio: float | None = None,
           target: str = "") -> dict[str, Any]:
    row = {"benchmark": name, "value": value, "unit": unit, "reference": reference, "ratio": ratio, "target": target}
    ratio_txt = f"ratio {ratio:6.2f}" if ratio is not None else " " * 12
    log.info("%-44s %10.3f %-8s %s  vs %s %s", name, value, unit, ratio_txt, reference, f"(target {target})"
             if target else "")
    return row


def peak_rss(fn: Callable[[], Any]) -> tuple[float, int]:
    """(seconds, peak RSS of this process in bytes while `fn()` ran), RSS sampled every 20 ms."""
    proc = psutil.Process()
    peak = proc.memory_info().rss
    stop = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not stop.is_set():
            peak = max(peak, proc.memory_info().rss)
            time.sleep(0.02)

    th = threading.Thread(target=sample, daemon=True)
    th.start()
    t0 = time.perf_counter()
    fn()
    seconds = time.perf_counter() - t0
    stop.set()
    th.join()
    return seconds, peak

"""The manipulation benchmark's cost on this machine: physics steps per second with the arm against the object
alone, and episodes per minute of the oracle with and without the observation picture, and of a (randomly
initialised) network with the observation, sampling and perception, and of the oracle with the placement it
recorded reused instead of searched for (what every other method does); and the seconds per episode of the
placement search with its slack (the plans of two estimates 2 cm and 10° off must also roll out) against the search
without, and of the checked transit to the ready pose against the unchecked straight one; all on one generated
Table (the drawer the tests open) in the same run."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.common import report
from models.perception_net import PerceptionNet
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.evaluation.inference import InferenceConfig
from pipeline.manipulation.episode import REAL, Episode, Seams, run_episode, start_qpos
from pipeline.manipulation.episode_scene import EpisodeScene
from pipeline.manipulation.perception_loop import network_estimator
from pipeline.perception.forward import ForwardConfig

STEPS = 2000


def _steps_per_second(folder: Path, with_arm: bool) -> float:
    info = read_object(folder)
    T = np.eye(4)
    T[0, 3], T[2, 3] = 0.9, 0.4  # in front of the arm, clear of it
    scene = EpisodeScene(info, T, 1.0, start_qpos(info))
    try:
        if with_arm:
            arm = scene.add_robot()
            t0 = time.perf_counter()
            for _ in range(STEPS // 10):
                arm.control_step()
        else:
            t0 = time.perf_counter()
            for _ in range(STEPS):
                scene.scene.step()
        return STEPS / (time.perf_counter() - t0)
    finally:
        scene.close()


def _episodes_per_minute(ep: Episode, repeats: int, **kw: Any) -> float:
    t0 = time.perf_counter()
    for _ in range(repeats):
        run_episode(ep, **kw)
    return 60.0 * repeats / (time.perf_counter() - t0)


def _timed(ep: Episode, repeats: int, search: Any = None, transit: Any = None) -> tuple[float, float]:
    """(seconds per episode in the placement search, in the transit planning) over `repeats` episodes, with
    `search` / `transit` in place of the real ones (None: the real)."""
    spent = {"search": 0.0, "transit": 0.0}

    def timing(name: str, fn: Any) -> Any:
        def call(*args: Any) -> Any:
            t0 = time.perf_counter()
            try:
                return fn(*args)
            finally:
                spent[name] += time.perf_counter() - t0
        return call

    seams = Seams(search=timing("search", search or REAL.search), transit=timing("transit", transit or REAL.transit))
    for _ in range(repeats):
        run_episode(ep, seams=seams)
    return spent["search"] / repeats, spent["transit"] / repeats


def run() -> list[dict[str, Any]]:
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_generated("Table", "Table-b", 1, Path(tmp) / "Table-b")
        alone = _steps_per_second(folder, with_arm=False)
        arm = _steps_per_second(folder, with_arm=True)
        small = Episode(str(folder), "link_1", "open_drawer", seed=3, image_size=16)
        full = Episode(str(folder), "link_1", "open_drawer", seed=3, image_size=800)
        placed = run_episode(small).placement  # also warms: the first picture of a process compiles shaders
        bare = _episodes_per_minute(small, 3)
        observed = _episodes_per_minute(full, 3)
        reused = _episodes_per_minute(replace(full, placement=placed), 3)
        torch.manual_seed(0)
        net = PerceptionNet(16, 5).eval()
        est = network_estimator(net, InferenceConfig(forward=ForwardConfig(voxel_size=0.03)), 20000)
        perceived = _episodes_per_minute(full, 2, estimator=est)
        search, transit = _timed(small, 2)
        plain_search, plain_transit = _timed(small, 2, search=lambda *a: REAL.search(*a[:6]),
                                             transit=lambda arm, q0, q1, pts: REAL.transit(arm, q0, q1, None))
    ref_steps = f"object alone {alone:.0f} steps/s"
    ref_eps = f"oracle, 16 px observation {bare:.1f} /min"
    return [report("manipulation: physics steps/s, arm + object", arm, "steps/s", ref_steps, arm / alone),
            report("manipulation: oracle episodes/min, 800 px observation", observed, "/min", ref_eps, observed / bare),
            report("manipulation: network episodes/min (random weights)", perceived, "/min", ref_eps, perceived / bare),
            report("manipulation: oracle episodes/min, 800 px, the oracle's placement reused", reused, "/min",
                   f"the same with the placement search {observed:.1f} /min", reused / observed),
            report("manipulation: placement search with slack, s/episode", search, "s",
                   f"the search without slack {plain_search:.2f} s", search / max(plain_search, 1e-9)),
            report("manipulation: checked transit planning, s/episode", transit, "s",
                   f"the unchecked straight path {plain_transit:.3f} s", transit / max(plain_transit, 1e-9))]

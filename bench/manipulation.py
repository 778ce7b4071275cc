"""The manipulation benchmark's cost on this machine: physics steps per second with the arm against the object
alone, and episodes per minute of the oracle with and without the observation picture, and of a (randomly
initialised) network with the observation, sampling and perception, and of the oracle with the placement it
recorded reused instead of searched for (what every other method does); and the seconds per episode of the
placement search with its slack (the plans of two estimates 2 cm and 10° off must also roll out) against the search
without, and of the checked transit to the ready pose against the unchecked straight one; all on one generated
Table (the drawer the tests open) in the same run. Also the transit's collision check per pose with the points
indexed (`transit.Obstacles`) against every point tested (`transit.colliding_links`, its reference), 16,384 points
(a 128-px observation) about the arm, an arm built with its planar IK table reused against computed afresh, and an
800-px picture in a scene without shadows (trials, the learned baselines' and the oracle's episodes) against one with
them (what a network observes)."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.common import best_of, best_of_pair, report
from models.perception_net import PerceptionNet
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.evaluation.inference import InferenceConfig
from pipeline.manipulation import transit
from pipeline.manipulation.episode import REAL, Episode, Seams, run_episode, start_qpos
from pipeline.manipulation.episode_scene import EpisodeScene
from pipeline.manipulation.perception_loop import network_estimator
from pipeline.manipulation.roll_out import kinematic_arm
from pipeline.perception.forward import ForwardConfig
from pipeline.sim import franka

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


def _collision_checks() -> tuple[float, float]:
    """(seconds per pose indexed, per pose with every point) over 50 random arm poses, 16,384 points."""
    arm = kinematic_arm()
    bounds = transit.link_bounds(arm)
    rng = np.random.default_rng(0)
    lim = arm.arm_limits
    poses = [np.concatenate([rng.uniform(lim[:, 0], lim[:, 1]), franka.REST_QPOS[franka.ARM_DOF:]])
             for _ in range(50)]
    points = rng.uniform((-0.2, -0.8, 0.0), (1.2, 0.8, 1.2), (16384, 3))
    obstacles = transit.Obstacles(points, bounds)
    fast, slow = best_of_pair(lambda: [obstacles.colliding(arm, q) for q in poses],
                              lambda: [transit.colliding_links(arm, q, points, bounds) for q in poses], 3)
    return fast / len(poses), slow / len(poses)


def _arm_seconds(cached: bool) -> float:
    """Seconds to build an arm and draw its planar IK seeds once, the table cached or computed afresh."""
    target = np.diag([1.0, -1.0, -1.0, 1.0])
    target[:3, 3] = (0.5, 0.1, 0.3)
    saved = franka._PLANAR_TABLES
    try:
        if not cached:
            franka._PLANAR_TABLES = {}
        t0 = time.perf_counter()
        kinematic_arm().planar_seeds(target)
        return time.perf_counter() - t0
    finally:
        franka._PLANAR_TABLES = saved


def _picture_seconds(folder: Path, shadows: bool, repeats: int = 3) -> float:
    """Best seconds of an 800-px picture (the viewpoint of `observe`) of the object alone, its scene's lights
    casting shadows or not; the first picture of the scene is not counted."""
    info = read_object(folder)
    scene = EpisodeScene(info, np.eye(4), 1.0, start_qpos(info), shadows=shadows)
    try:
        scene.observe(np.random.default_rng(0), 800, 60.0)
        return best_of(lambda: scene.reobserve(800, 60.0), repeats)
    finally:
        scene.close()


def run() -> list[dict[str, Any]]:
    check_fast, check_slow = _collision_checks()
    _arm_seconds(True)
    afresh, arm_reused = _arm_seconds(False), _arm_seconds(True)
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
        unshadowed, shadowed = _picture_seconds(folder, False), _picture_seconds(folder, True)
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
                   f"the unchecked straight path {plain_transit:.3f} s", transit / max(plain_transit, 1e-9)),
            report("manipulation: transit collision check, ms/pose, indexed", 1000 * check_fast, "ms",
                   f"every point tested {1000 * check_slow:.2f} ms", check_fast / check_slow),
            report("manipulation: an arm built and its planar IK seeds drawn, s", arm_reused, "s",
                   f"its planar table computed afresh {afresh:.2f} s", arm_reused / afresh),
            report("manipulation: an 800-px picture without shadows, s", unshadowed, "s",
                   f"the same with shadows {shadowed:.2f} s", unshadowed / shadowed)]

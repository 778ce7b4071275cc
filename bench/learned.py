"""The learned baselines' cost on this machine (docs/conventions.md §12, §13), what sizes their data: interaction
trials per minute, and oracle episodes per minute recording a demonstration, against the exact oracle's episodes per
minute in its recorded scene (what every other method runs); the Where2act and behaviour-cloning episodes per minute
(randomly initialised networks: the whole loop, to the step budget when they do not succeed); the demonstration
episode with the arm drawn with its collision meshes against its glTF meshes; behaviour cloning's
seconds per epoch per 1,000 observation-action pairs against the same epoch without the shifted observations. All on
the generated Table of the tests (its drawer), in the same run."""

from __future__ import annotations

import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from bench.common import report
from models.where2act_net import Where2actNet
from pipeline.assets.generate import write_generated
from pipeline.imitation import bc_training
from pipeline.imitation.bc_episode import run_bc_episode
from pipeline.imitation.bc_training import BCConfig, Demos, policy_net, train_bc
from pipeline.imitation.demonstration import DemoRequest
from pipeline.interaction.interactive_episode import run_interactive_episode
from pipeline.interaction.trial import TrialSetup, run_trial
from pipeline.interaction.where2act_policy import where2act_policy
from pipeline.manipulation.episode import Episode, run_episode
from pipeline.sim import franka


def _per_minute(fn: Any, repeats: int) -> float:
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return 60.0 * repeats / (time.perf_counter() - t0)


def _epoch_seconds(demos: Demos, shift: float) -> float:
    saved = bc_training.SHIFT
    bc_training.SHIFT = shift
    try:
        t0 = time.perf_counter()
        train_bc(demos, BCConfig(epochs=3, patience=3), progress=False)
        return (time.perf_counter() - t0) / 3 * 1000 / len(demos.action)
    finally:
        bc_training.SHIFT = saved


def run() -> list[dict[str, Any]]:
    torch.set_num_threads(1)
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_generated("Table", "Table-b", 1, Path(tmp) / "Table-b")
        ep = Episode(str(folder), "link_1", "open_drawer", seed=3, image_size=800)
        first = run_episode(ep)  # also warms: the first picture of a process compiles shaders
        assert first.placement is not None
        placed = replace(ep, placement=first.placement)
        oracle = _per_minute(lambda: run_episode(placed), 2)
        req = DemoRequest(512)
        recorded = _per_minute(lambda: run_episode(placed, demo=req), 2)
        saved, franka.LIGHT_VISUALS = franka.LIGHT_VISUALS, ()
        try:  # the arm drawn with its glTF meshes, as before
            recorded_gltf = _per_minute(lambda: run_episode(placed, demo=req), 1)
        finally:
            franka.LIGHT_VISUALS = saved
        trials = _per_minute(lambda: run_trial(TrialSetup(str(folder), first.placement, first.scale, 7, "pull", 800)),
                             4)
        torch.manual_seed(0)
        w2a = Where2actNet(16, 5, 8).eval()
        interactive = _per_minute(lambda: run_interactive_episode(placed, where2act_policy(w2a, 0.03, ep.task, 4096,
                                                                                         ep.seed)), 1)
        bc = policy_net(BCConfig())
        cloned = _per_minute(lambda: run_bc_episode(placed, bc, 512), 1)
        d = req.arrays()
        demos = Demos(np.repeat(d["demo_points"], 10, 0), np.repeat(d["demo_state"], 10, 0),
                      np.repeat(d["demo_action"], 10, 0), np.array([f"o{k % 5}" for k in range(10 * len(
                          d["demo_action"]))]))
        shifted, plain = _epoch_seconds(demos, bc_training.SHIFT), _epoch_seconds(demos, 0.0)
    ref = f"exact oracle, its scene reused, {oracle:.1f} /min"
    return [report("learned: interaction trials/min, 800 px", trials, "/min", ref, trials / oracle),
            report("learned: oracle episodes/min recording a demonstration", recorded, "/min", ref, recorded / oracle),
            report("learned: demonstration episodes/min, the arm drawn with its collision meshes", recorded, "/min",
                   f"drawn with its glTF meshes {recorded_gltf:.1f} /min", recorded / recorded_gltf),
            report("learned: where2act episodes/min (random weights)", interactive, "/min", ref, interactive / oracle),
            report("learned: behaviour-cloning episodes/min (random weights)", cloned, "/min", ref, cloned / oracle),
            report("learned: behaviour cloning s/epoch per 1,000 pairs", shifted, "s",
                   f"without the shifted observations {plain:.2f} s", shifted / max(plain, 1e-9))]

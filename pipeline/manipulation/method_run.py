"""What one method's manipulation run hands its episodes and records (docs/conventions.md §11–§13): the methods,
each method's own arguments of `episode_item.run_candidate`, the profile's episode settings, and the run's meta."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.evaluation.inference import perception_args
from pipeline.manipulation.candidates import success_rates
from pipeline.manipulation.estimate_noise import EstimateNoise
from pipeline.perception.perception_training import METHODS
from pipeline.sim.franka import CONTROL_HZ, SIM_HZ
from schemas import ManipulationMeta, Profile

LEARNED_BASELINES = ("where2act", "maniskill")
"""methods that learn from interaction or demonstrations instead of part poses"""
MANIPULATION_METHODS = ("oracle", *METHODS, *LEARNED_BASELINES)
POLICY_SHAPE = {"where2act": ("feature_dim", "levels", "proposals", "voxel"), "maniskill": ("width",)}
"""what of a learned baseline's stage meta rebuilds its network (`learned_episode.policy_network`)"""


def method_args(method: str, path: str, meta: Mapping[str, Any], p: Profile) -> dict[str, Any]:
    """The method's own arguments of `run_candidate`, from its network's store (`path`, stage `meta`): a perception
    network's (`perception_args`), or a learned baseline's policy and its observed points per decision."""
    if method in LEARNED_BASELINES:
        return {"perception_path": path, "perception_meta": {k: meta[k] for k in POLICY_SHAPE[method]},
                "policy_points": p.trial_points if method == "where2act" else p.demo_points}
    return perception_args(path, meta, p)


def episode_settings(p: Profile) -> dict[str, Any]:
    """The profile's settings every episode takes (`candidates.episode_args`)."""
    return {"image_size": p.image_size, "fov_deg": p.fov_deg, "n_points": p.n_points,
            "max_steps": p.manipulation_max_steps}


def manipulation_meta(method: str, feature_dim: int, distill_weight: float, splits: Sequence[str], network: str,
                      task: np.ndarray, split: np.ndarray, success: np.ndarray, max_steps: int, noise: EstimateNoise
                      ) -> ManipulationMeta:
    """The run's meta from its episodes' task, split, success (E,): success rates and counts per task and split,
    and the settings (a perception network's `feature_dim` and disco's `distill_weight` only where they apply)."""
    rate, count = success_rates(task, split, success, splits)
    return ManipulationMeta(
        method=method, feature_dim=feature_dim if method in METHODS else 0,
        distill_weight=distill_weight if method == "disco" else 0.0, splits=list(splits), perception=network,
        n_episodes=len(task), success_rate=rate, n_candidates=count, sim_hz=SIM_HZ, control_hz=CONTROL_HZ,
        max_steps=max_steps, estimate_noise=[noise.shift, noise.turn])

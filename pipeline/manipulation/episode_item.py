"""ManipulationBenchmark's per-item function: one episode (a candidate object, its target part, the task) with one
method -> the episode's row and, when recorded, its key frames. Runs in a Dask worker like Render's objects; the
trained network is read once per process and store (`stored_weights.cached_network`)."""

from __future__ import annotations

import logging
from collections.abc import Sequence
from typing import Any

import numpy as np

from pipeline.evaluation.inference import InferenceConfig
from pipeline.imitation.demonstration import DemoRequest
from pipeline.manipulation.episode import Episode, Estimator, run_episode
from pipeline.manipulation.estimate_noise import parse_noise
from pipeline.manipulation.learned_episode import learned_episode
from pipeline.manipulation.perception_loop import network_estimator
from pipeline.manipulation.success import SuccessRule
from pipeline.perception.stored_weights import cached_network

log = logging.getLogger(__name__)
RECORD_EVERY = 10
"""control steps between two key frames of a recorded episode"""
RECORD_SIZE = 192
"""pixels (square) of the report camera"""


def run_candidate(folder: str, link: str, task: str, method: str, seed: int, image_size: int, fov_deg: float,
                  n_points: int, max_steps: int, record: bool, perception_path: str = "",
                  perception_meta: dict[str, Any] | None = None, inlier_threshold: float = 0.02,
                  ransac_iterations: int = 100, extent_quantile: float = 1.0, estimate_noise: str = "",
                  placement: list[float] | None = None, face_classes: Sequence[int] = (), demo_points: int = 0,
                  policy_points: int = 0, test_time_views: int = 1, hinge_classes: Sequence[int] = ()) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """One episode. Returns per-episode arrays (leading length 1): success, steps, failure, final_progress,
    progress (1,T) float32; and frame_rgb (F,H,W,3), frame_step (F,) when `record`. `estimate_noise`: the oracle's
    box error 'METRES,DEGREES' ('' exact). `placement`: the oracle's object pose (16 floats, row-major 4×4) to
    reuse instead of the placement search. Also returns placement (1,4,4) (NaN: none), scale (1,), detail (1,) (a
    perception miss: why) and estimate_offset (1,) (metres, the estimate's centre from the true part's).
    `perception_path`, `perception_meta`: the method's network store and what rebuilds it (a perception network,
    or a learned baseline's policy, `policy_points` observed points a decision). `demo_points` > 0 (the oracle):
    also the episode as a demonstration of so many points an observation (`demonstration.DemoRecorder.arrays`)."""
    ep = Episode(folder, link, task, seed, image_size, fov_deg, parse_noise(estimate_noise),
                 None if placement is None else np.asarray(placement, np.float64).reshape(4, 4))
    rule = SuccessRule(max_steps=max_steps)
    demo = DemoRequest(demo_points) if demo_points > 0 else None
    if method in ("where2act", "maniskill"):
        result = learned_episode(ep, method, perception_path, perception_meta or {}, policy_points, rule)
    else:
        estimator: Estimator | None = None
        if method != "oracle":
            net, forward = cached_network(perception_path, perception_meta or {})
            cfg = InferenceConfig(forward=forward, inlier_threshold=inlier_threshold,
                                  ransac_iterations=ransac_iterations, extent_quantile=extent_quantile,
                                  face_classes=tuple(face_classes), test_time_views=test_time_views,
                                  hinge_classes=tuple(hinge_classes))
            estimator = network_estimator(net, cfg, n_points)
        result = run_episode(ep, estimator, rule, record_every=RECORD_EVERY if record else 0,
                             record_size=RECORD_SIZE, demo=demo)
    o = result.outcome
    trace = result.progress.astype(np.float32)
    arrays: dict[str, np.ndarray] = {
        "success": np.array([o.success]), "steps": np.array([o.steps], np.int32), "failure": np.array([o.failure]),
        "final_progress": np.array([o.final_progress]),
        "progress": trace[None] if len(trace) else np.full((1, 1), np.nan, np.float32),
        "placement": (np.full((1, 4, 4), np.nan) if result.placement is None else result.placement[None]),
        "scale": np.array([result.scale]), "detail": np.array([result.detail]),
        "estimate_offset": np.array([result.estimate_offset])}
    if demo is not None:
        arrays.update(demo.arrays())
    if record and result.frames:
        arrays["frame_rgb"] = np.stack(result.frames).astype(np.uint8)
        arrays["frame_step"] = (np.arange(1, len(result.frames) + 1) * RECORD_EVERY).astype(np.int32)
    why = ": ".join(s for s in (o.failure, result.detail) if s)
    log.info("episode %s %s %s (%s): %s in %d steps, progress %.2f%s", task, folder.rsplit("/", 1)[-1], link, method,
             "success" if o.success else "failure", o.steps, o.final_progress, f" ({why})" if why else "")
    return arrays, {"failure": o.failure}

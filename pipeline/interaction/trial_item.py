"""CollectTrials' per-item function: the interaction trials of one oracle episode's scene (an object, its placement
and scale, the task whose primitive the trials try) -> one row per trial (docs/conventions.md §12)."""

from __future__ import annotations

import logging
import time
from typing import Any

import numpy as np

from pipeline.interaction.trial import TrialRecord, TrialSetup, run_trial
from pipeline.interaction.trial_label import direction_cosine
from pipeline.seeding import derive_seed

log = logging.getLogger(__name__)
TASK_PRIMITIVE = {"open_drawer": "pull", "open_door": "pull", "manipulate_handle": "pull", "press_button": "push"}
"""the primitive a task's trials try: its part is pulled out, swung, lifted, or pressed"""
SEED_STAGE = "interaction-trials"


def trial_seed(root_seed: int, task: str, object_id: str, link: str, k: int) -> int:
    """The seed of trial k of an episode's scene (viewpoint, contact, action, kept points)."""
    return derive_seed(root_seed, SEED_STAGE, f"{task}/{object_id}/{link}/{k}")


def collect_trials(folder: str, task: str, object_id: str, link: str, placement: list[float], scale: float,
                   seed: int, trials: int, image_size: int, fov_deg: float, n_points: int
                   ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """`trials` trials of the task's primitive (`TASK_PRIMITIVE`) on the object placed by the row-major 4×4
    `placement` at `scale`. Returns per-trial arrays (leading length: the trials whose view showed a movable link):
    primitive, contact_link, label, failure, q_delta (the target joint's motion, metres or radians), cosine (the
    touched point's displacement against the intended direction; NaN when it did not move), points (T,n,3) and
    normals (T,n,3) float32, world metres, the contact first, movable (T,n) bool, approach (T,3), close (T,3),
    seconds (T,)."""
    if task not in TASK_PRIMITIVE:
        raise ValueError(f"unknown task {task!r}; choose one of {tuple(TASK_PRIMITIVE)}")
    T = np.asarray(placement, np.float64).reshape(4, 4)
    recs: list[tuple[TrialRecord, float]] = []
    for k in range(trials):
        t0 = time.perf_counter()
        rec = run_trial(TrialSetup(folder, T, float(scale), trial_seed(seed, task, object_id, link, k),
                                   TASK_PRIMITIVE[task], image_size, fov_deg), n_points=n_points)
        if rec is not None:
            recs.append((rec, time.perf_counter() - t0))
    n = len(recs)
    arrays: dict[str, np.ndarray] = {
        "primitive": np.array([r.outcome.primitive for r, _ in recs], dtype=str).reshape(n),
        "contact_link": np.array([r.link for r, _ in recs], dtype=str).reshape(n),
        "label": np.array([r.label for r, _ in recs], bool).reshape(n),
        "failure": np.array([r.outcome.failure for r, _ in recs], dtype=str).reshape(n),
        "q_delta": np.array([r.outcome.q_end - r.outcome.q_start for r, _ in recs], np.float64).reshape(n),
        "cosine": np.array([direction_cosine(r.outcome) for r, _ in recs], np.float64).reshape(n),
        "points": np.stack([r.points for r, _ in recs]).astype(np.float32) if n else np.zeros((0, n_points, 3),
                                                                                                np.float32),
        "normals": np.stack([r.normals for r, _ in recs]).astype(np.float32) if n else np.zeros((0, n_points, 3),
                                                                                                  np.float32),
        "movable": np.stack([r.movable for r, _ in recs]) if n else np.zeros((0, n_points), bool),
        "approach": np.array([r.action.approach for r, _ in recs], np.float64).reshape(n, 3),
        "close": np.array([r.action.close for r, _ in recs], np.float64).reshape(n, 3),
        "seconds": np.array([s for _, s in recs], np.float64).reshape(n)}
    log.info("trials %s %s %s: %d run, %d positive", task, object_id, link, n, int(arrays["label"].sum()))
    return arrays, {"positives": int(arrays["label"].sum()), "trials": n}

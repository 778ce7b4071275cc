"""A noisy oracle (docs/conventions.md §11, the tolerance curve): the annotated part boxes of an episode, each moved
by a known error before the policy sees them, to measure how much pose error the policies tolerate.

Every part box the estimate is built from (the target and the handles) is shifted by `shift` metres in a random
direction and turned by `turn` degrees about a random axis through its centre; the joint and the handle attachment
are then derived from the noisy boxes by the same rules as for a network's estimate (`targets.estimate`). The
directions come from the episode's seed alone (`noise_rng`), not from the magnitudes, so the cells of a grid move
each box the same way by different amounts.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.manipulation.part_estimate import estimate
from pipeline.manipulation.targets import HANDLE_CLASSES, Box, PartEstimate
from pipeline.seeding import derive_seed


@dataclass(frozen=True)
class EstimateNoise:
    """shift: metres of translation error; turn: degrees of rotation error (both ≥ 0)."""

    shift: float = 0.0
    turn: float = 0.0

    @property
    def exact(self) -> bool:
        return self.shift == 0.0 and self.turn == 0.0

    def label(self) -> str:
        return f"{self.shift * 100:g} cm, {self.turn:g}°"


def parse_noise(text: str, method: str = "oracle") -> EstimateNoise:
    """'0.02,10' (metres, degrees) -> EstimateNoise; '' is no noise. ValueError for anything else, and for noise
    given to a `method` other than the oracle (a network estimates its own poses)."""
    if not str(text).strip():
        return EstimateNoise()
    if method != "oracle":
        raise ValueError(f"--estimate-noise is the oracle's; --method {method} estimates its own poses")
    parts = str(text).split(",")
    try:
        shift, turn = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"--estimate-noise {text!r}: expected 'METRES,DEGREES', e.g. '0.02,10'") from None
    if not (np.isfinite(shift) and np.isfinite(turn)) or shift < 0 or turn < 0 or shift > 1 or turn > 180:
        raise ValueError(f"--estimate-noise {text!r}: metres in [0, 1] and degrees in [0, 180]")
    return EstimateNoise(shift, turn)


def noise_rng(episode_seed: int) -> np.random.Generator:
    """The generator of an episode's noise directions (from its seed alone)."""
    return np.random.default_rng(derive_seed(episode_seed, "estimate-noise", "boxes"))


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def perturb_box(box: Box, noise: EstimateNoise, rng: np.random.Generator) -> Box:
    """`box` (world metres) shifted by `noise.shift` m along a random unit direction and turned by `noise.turn`°
    about a random unit axis through its centre; the size is kept. Draws two directions from `rng` either way."""
    direction, axis = _unit(rng), _unit(rng)
    R = Rotation.from_rotvec(np.radians(noise.turn) * axis).as_matrix()
    return Box(R @ box.R, box.t + noise.shift * direction, box.size.copy(), box.points)


def noisy_estimate(boxes: dict[str, tuple[int, Box]], link: str, task: str, T: np.ndarray, scale: float,
                   noise: EstimateNoise, rng: np.random.Generator, seen: dict[str, np.ndarray] | None = None
                   ) -> PartEstimate:
    """The oracle's estimate (`start_state.oracle_estimate`) from boxes each moved by `noise`: `boxes` part link ->
    (class id, Box in the object frame, unscaled), carried into the world by scale and T (4,4); `seen`: link ->
    its observed world points (N,3) (`observed.link_points`; the observation is not noisy). The boxes are
    perturbed in sorted link order, so the draw does not depend on dict order."""
    seen = seen or {}
    world = {lk: (c, replace(b.transformed(T, scale), points=seen.get(lk))) for lk, (c, b) in boxes.items()}
    noisy = {lk: (c, perturb_box(b, noise, rng)) for lk, (c, b) in sorted(world.items())}
    cls, box = noisy[link]
    return estimate(cls, box, [b for c, b in noisy.values() if c in HANDLE_CLASSES], task)

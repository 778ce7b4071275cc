"""Follow the joint, not the estimate (docs/conventions.md §11): while the hand turns a door about its estimated
hinge, the held point can only move on a circle about the real one, so the hand's own path (proprioception, not
the simulation's state) tells where the hinge is. After `REFIT_ANGLE` of the arc, the hinge's origin is fitted to
the TCP's path in the plane normal to the estimated axis (`fit_hinge`; the axis direction itself is the refined
estimate's, which the vertical snap of `observed.refine` already corrects), and the rest of the arc is planned
about the fitted hinge from where the hand is (`rest_of_arc`), the swept angle measured about the fitted hinge.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from pipeline.manipulation.policies import arc

REFIT_ANGLE = 0.5
"""radians of the planned arc after which the hinge is fitted to the hand's path"""
MAX_RMS = 0.004
"""metres: a circle fit with a larger RMS residual is not trusted (the hand slid, or barely moved)"""
RADIUS_RANGE = (0.05, 1.5)
"""metres: the fitted radius must lie in this range"""


def _plane(axis: np.ndarray) -> np.ndarray:
    """(3,2) an orthonormal basis of the plane normal to `axis` (3,)."""
    a = axis / np.linalg.norm(axis)
    u = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(a, u)], axis=1)


def fit_hinge(points: np.ndarray, axis: np.ndarray) -> tuple[np.ndarray, float, float] | None:
    """The circle through points (N,3) (world metres) about a line along `axis` (3,): (a point on the line (3,),
    radius m, RMS residual m), by the algebraic (Kåsa) circle fit of the points projected onto the plane normal to
    the axis; None for fewer than 5 points, a degenerate fit, or one outside `MAX_RMS` / `RADIUS_RANGE`."""
    if len(points) < 5:
        return None
    B = _plane(axis)
    xy = (points - points.mean(0)) @ B
    A = np.column_stack([2 * xy, np.ones(len(xy))])
    b = (xy**2).sum(1)
    sol, *_ = np.linalg.lstsq(A, b, rcond=None)
    c2 = sol[:2]
    r2 = sol[2] + c2 @ c2
    if not np.isfinite(r2) or r2 <= 0:
        return None
    r = float(np.sqrt(r2))
    rms = float(np.sqrt(np.mean((np.linalg.norm(xy - c2, axis=1) - r) ** 2)))
    if rms > MAX_RMS or not RADIUS_RANGE[0] <= r <= RADIUS_RANGE[1]:
        return None
    return points.mean(0) + B @ c2, r, rms


def swept_angle(points: np.ndarray, axis: np.ndarray, origin: np.ndarray) -> float:
    """Radians (signed, right-handed about `axis`) from the first to the last of points (N,3) about the line."""
    a = axis / np.linalg.norm(axis)
    d0, d1 = points[0] - origin, points[-1] - origin
    d0, d1 = d0 - (d0 @ a) * a, d1 - (d1 @ a) * a
    return float(np.arctan2(np.cross(d0, d1) @ a, d0 @ d1))


def rest_of_arc(tcp: np.ndarray, path: np.ndarray, axis: np.ndarray, total: float, steps_left: int
                ) -> np.ndarray | None:
    """(n,4,4) the remaining TCP targets about the hinge fitted to `path` (N,3), the TCP's positions since the
    grasp, from the TCP pose `tcp` (4,4) now: `total` radians of arc minus the angle swept so far about the fitted
    hinge, in as many steps as the plan had left (at least 2). None when the fit is not trusted."""
    fit = fit_hinge(path, axis)
    if fit is None:
        return None
    origin, _, _ = fit
    rest = total - swept_angle(path, axis, origin)
    if rest <= 0:
        return None
    return arc(tcp, axis, origin, rest, max(2, steps_left))


class Feed:
    """The control loop's targets: iterate it, and `swap` in a re-planned rest at any step."""

    def __init__(self, targets: Iterable[np.ndarray]) -> None:
        self._it: Iterator[np.ndarray] = iter(targets)

    def swap(self, targets: Iterable[np.ndarray]) -> None:
        self._it = iter(targets)

    def __iter__(self) -> Iterator[np.ndarray]:
        while True:
            try:
                yield next(self._it)
            except StopIteration:
                return

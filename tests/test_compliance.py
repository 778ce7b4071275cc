"""Following the joint (`pipeline.manipulation.compliance`): the hinge fitted to the hand's own path, and the rest
of a door's arc re-planned about it."""

from __future__ import annotations

import numpy as np
import pytest

from pipeline.manipulation.compliance import Feed, fit_hinge, rest_of_arc, swept_angle
from pipeline.manipulation.policies import arc, pose, tcp_frame


def _path(origin: np.ndarray, axis: np.ndarray, radius: float, angle: float, n: int, noise: float = 0.0
          ) -> np.ndarray:
    start = pose(tcp_frame(np.array([1.0, 0.0, 0.0]), axis), origin + np.array([0.0, radius, 0.0]))
    pts = arc(start, axis, origin, angle, n)[:, :3, 3]
    return pts + np.random.default_rng(0).normal(scale=noise, size=pts.shape)


def test_the_hinge_is_fitted_to_the_hands_path() -> None:
    """A hand 0.35 m from a vertical hinge at (0.6, 0.2, ·), swept by 0.5 rad with 0.3 mm of jitter: the fitted line
    passes within 1 cm of the hinge (the estimate it replaces was 2 cm off)."""
    axis, hinge = np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.2, 0.5])
    pts = _path(hinge, axis, 0.35, 0.5, 25, noise=0.0003)
    fit = fit_hinge(pts, axis)
    assert fit is not None
    origin, radius, rms = fit
    off = origin - hinge
    assert np.linalg.norm(off - (off @ axis) * axis) < 0.01 and radius == pytest.approx(0.35, abs=0.01)
    assert rms < 0.002 and swept_angle(pts, axis, origin) == pytest.approx(0.5 * 24 / 25, abs=0.03)
    assert fit_hinge(pts[:4], axis) is None  # too few points
    assert fit_hinge(pts + np.random.default_rng(1).normal(scale=0.02, size=pts.shape), axis) is None  # slid about


def test_the_rest_of_the_arc_follows_the_fitted_hinge() -> None:
    axis, hinge = np.array([0.0, 0.0, 1.0]), np.array([0.6, 0.2, 0.5])
    pts = _path(hinge, axis, 0.35, 0.5, 25)
    now = pose(tcp_frame(np.array([1.0, 0.0, 0.0]), axis), pts[-1])
    rest = rest_of_arc(now, pts, axis, 1.55, 60)
    assert rest is not None and len(rest) == 60
    end = rest[-1, :3, 3] - hinge
    assert np.linalg.norm(end - (end @ axis) * axis) == pytest.approx(0.35, abs=0.005)  # still on the real circle
    assert swept_angle(np.vstack([pts[:1], rest[-1:, :3, 3]]), axis, hinge) == pytest.approx(1.55 - 0.5 / 25, abs=0.03)


def test_the_feed_takes_a_swapped_rest() -> None:
    feed = Feed([np.full(1, i) for i in range(5)])
    out = []
    for k, x in enumerate(feed):
        out.append(int(x[0]))
        if k == 1:
            feed.swap([np.full(1, 10), np.full(1, 11)])
    assert out == [0, 1, 10, 11]

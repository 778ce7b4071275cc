"""Joint parameters from a part pose alone (docs/conventions.md §4): the unified GAPart definition in code."""

from __future__ import annotations

import numpy as np

from pipeline.assets.taxonomy import PART_BY_ID


def joint_from_box(part_class: str | int, R: np.ndarray, t: np.ndarray, S: np.ndarray
                   ) -> tuple[str, np.ndarray | None, np.ndarray | None]:
    """(joint type, unit axis (3,), a point on the joint line (3,)) of a part with box rotation R (3,3, part axes as
    columns), centre t (3,) and sizes S (3,), all in the same frame and unit. Positive motion along the axis opens /
    pulls out / presses / lifts / turns the part. Fixed handles give ('fixed', None, None)."""
    name = PART_BY_ID[part_class].name if isinstance(part_class, int) else part_class
    R, t, S = np.asarray(R, float), np.asarray(t, float), np.asarray(S, float)
    x, z = R[:, 0], R[:, 2]
    if name in ("hinge_door", "hinge_lid"):
        return "revolute", x, t + R @ np.array([0.0, -S[1] / 2, 0.0])
    if name == "slider_drawer":
        return "prismatic", x, t
    if name == "slider_button":
        return "prismatic", -z, t
    if name == "slider_lid":
        return "prismatic", z, t
    if name == "hinge_knob":
        return "revolute", z, t
    if name == "hinge_handle":
        return "revolute", x, t + R @ np.array([0.0, 0.0, -S[2] / 2])
    if name in ("line_fixed_handle", "round_fixed_handle"):
        return "fixed", None, None
    raise KeyError(f"unknown part class {name!r}")


def distance_to_line(p: np.ndarray, origin: np.ndarray, axis: np.ndarray) -> float:
    """Distance (same unit as the inputs) from point p (3,) to the line through origin (3,) along axis (3,)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    d = np.asarray(p, float) - np.asarray(origin, float)
    return float(np.linalg.norm(d - (d @ a) * a))

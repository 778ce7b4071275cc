"""A hinged panel's hinge edge read off the handle mounted on it (docs/conventions.md §9, "Hinge from the handle").

A door seen from the front is a flat rectangle: the face fit (`face_box.fit_face`) puts its normal right to a
degree, but which of the rectangle's four edges is the hinge comes from the predicted NPCS alone, and a door whose
NPCS names the wrong edge is 90° or 180° off (a turn about the normal; the symmetry group of a door does not hold
it). A handle on a hinged door is mounted near its free edge, where a pull opens it with the most leverage (the
procedural objects' `Kit.front_door` mounts it there; so do real cabinets). `hinge_from_handle` turns a box about
its normal by the multiple of 90° whose hinge → free-edge axis points at the handles on the panel; with no handle
on it, or one near the middle, the box is left as it is. The box's z may point into the object (a door's symmetry
group holds the half turn about y, diag(−1, 1, −1), so the NPCS fit may give either); handles are mounted on the
front, so a box whose z points away from its handles is first given that half turn: its z then faces out and its x,
as the joint recipe reads it, opens the door (the rotation error, taken over the group, is unchanged by it).

Box frame (docs/conventions.md §3): x = hinge axis, y = from the hinge towards the free edge, z = front normal; R
(3,3) its axes as columns, t (3,) its centre, size (3,) its edges, in any one frame and unit (camera metres in
`pipeline.evaluation.inference.resolve_hinges`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

MIN_OFFSET = 0.3
"""a handle counts when its centre lies at least this fraction of the half extent from the panel's centre, along
the chosen y (the generator's handles sit at 0.7 or more)"""
IN_FACE_MARGIN = 0.02
"""a handle is on the panel when its centre lies within the panel's rectangle grown by this much per side (the
frame's unit: metres in a camera frame; a double door's other handle sits 0.06 inside its own door's edge) ..."""
IN_FRONT = 0.15
"""... and no farther in front of its front face (or behind its back face: z may point either way) than this"""

_TURNS = [np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]]).round(12)
          for a in np.arange(4) * np.pi / 2]
"""rotations about the box's own z by 0, 90, 180, 270°: R·T is the box turned about its normal"""
FLIP = np.diag([-1.0, 1.0, -1.0])
"""the half turn about the box's y: the other frame of the same door (its symmetry group, docs/conventions.md §3)"""


@dataclass
class HingeSide:
    """The box after the rule: R (3,3), size (3,) (x and y swapped by a quarter turn), `quarter_turns` (0-3, the
    turn about z applied), `flipped` (whether the half turn about y, `FLIP`, was applied first) and `handles` (how
    many handles voted)."""

    R: np.ndarray
    size: np.ndarray
    quarter_turns: int
    handles: int
    flipped: bool = False

    @property
    def changed(self) -> bool:
        return bool(self.quarter_turns or self.flipped)


def on_panel(R: np.ndarray, t: np.ndarray, size: np.ndarray, point: np.ndarray) -> bool:
    """Whether `point` (3,) lies over the box's face rectangle (grown by `IN_FACE_MARGIN`) and no farther than
    `IN_FRONT` in front of its +z face or behind its −z face."""
    u = np.asarray(R, np.float64).T @ (np.asarray(point, np.float64) - np.asarray(t, np.float64))
    half = np.asarray(size, np.float64) / 2
    in_face = bool(np.all(np.abs(u[:2]) <= half[:2] + IN_FACE_MARGIN))
    return in_face and bool(abs(u[2]) <= half[2] + IN_FRONT)


def hinge_from_handle(R: np.ndarray, t: np.ndarray, size: np.ndarray, handles: Sequence[np.ndarray]
                      ) -> HingeSide:
    """The box (R, t, size) turned about its z by the quarter turn whose +y points at the handle centres (each (3,),
    the box's frame and unit) that lie on it (`on_panel`): the turn maximising the mean of their offsets along the
    new y, each as a fraction of the new half extent, when that mean reaches `MIN_OFFSET`; else unchanged. Before
    the turn, `FLIP` when the handles lie behind the box's z (their mean offset along it below 0). The centre
    stays; a quarter turn swaps the x and y edges."""
    R, t, size = np.asarray(R, np.float64), np.asarray(t, np.float64), np.asarray(size, np.float64)
    on = [np.asarray(h, np.float64) for h in handles if on_panel(R, t, size, h)]
    if not on:
        return HingeSide(R.copy(), size.copy(), 0, 0)
    u3 = np.stack([R.T @ (h - t) for h in on])  # (H,3) in the box's axes
    flip = bool(np.mean(u3[:, 2]) < 0)
    R1 = R @ FLIP if flip else R
    u = (u3 @ FLIP if flip else u3)[:, :2]  # FLIP is its own inverse and transpose
    best, best_score = 0, -np.inf
    for k, T in enumerate(_TURNS):
        half_y = (size[0] if k % 2 else size[1]) / 2
        score = float(np.mean(u @ T[:2, 1])) / max(half_y, 1e-12)  # the handles' mean offset along the new y
        if score > best_score + 1e-9:
            best, best_score = k, score
    if best_score < MIN_OFFSET or (best == 0 and not flip):
        return HingeSide(R.copy(), size.copy(), 0, len(on))
    new_size = size[[1, 0, 2]] if best % 2 else size.copy()
    return HingeSide(R1 @ _TURNS[best], new_size, best, len(on), flip)

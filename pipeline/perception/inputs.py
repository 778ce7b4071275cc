"""The network's input contract and its augmentations, in one place (docs/conventions.md §8, §10).

Input of one view: xyz in the unit-ball frame, (camera xyz - center) / radius (so within [-1, 1]^3), and rgb / 255.

Augmentations keep every target consistent with the geometry they are applied to:
- a similarity transform p' = s·Q·M·p of the whole view (Q a random rotation about the camera's vertical axis, s a
  uniform scale, M the identity or a mirror x -> -x): a part's pose becomes R' = Q·M·R·D, t' = s·Q·M·t, S' = s·S,
  and its NPCS npcs' = D·npcs, where D is the identity without the mirror and, with it, the per-class axis flip
  `MIRROR_FLIP` that keeps R' a rotation *and* the class's canonical-frame conventions (a door's x stays the hinge
  axis with opening the positive rotation, y towards the free edge, z the front; a drawer's x stays the pull-out
  direction). An anisotropic ("affine") jitter is not offered: it would shear the parts, and no NPCS target fits a
  sheared box;
- per-point position noise (sensor noise: targets unchanged) and colour jitter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MIRROR = np.diag([-1.0, 1.0, 1.0])
_X, _Y = np.diag([-1.0, 1.0, 1.0]), np.diag([1.0, -1.0, 1.0])
MIRROR_FLIP: dict[int, np.ndarray] = {
    1: _Y,  # line_fixed_handle: z out of the surface, x along the handle: flip y
    2: _Y,  # round_fixed_handle
    3: _Y,  # slider_button: z outward
    4: _X,  # hinge_door: x = hinge axis (its sense flips with the mirror), y to the free edge, z front
    5: _Y,  # slider_drawer: x = pull-out, z = up
    6: _Y,  # slider_lid: z = lift
    7: _X,  # hinge_lid: as hinge_door
    8: _Y,  # hinge_knob: z = rotation axis outward
    9: _X,  # hinge_handle: x = revolute axis
}
"""part class -> the canonical-axis flip D applied with a mirror of the view (det D = -1)."""


def network_input(xyz: np.ndarray, rgb: np.ndarray, center: np.ndarray, radius: float
                  ) -> tuple[np.ndarray, np.ndarray]:
    """xyz (N,3) camera-frame metres, rgb (N,3) uint8, the view's unit-ball center (3,) metres and radius (metres)
    -> xyz (N,3) float32 in the unit-ball frame and rgb (N,3) float32 in [0, 1]."""
    if radius <= 0:
        raise ValueError(f"radius must be positive, got {radius}")
    return ((np.asarray(xyz, np.float64) - center) / radius).astype(np.float32), \
        (np.asarray(rgb, np.float32) / 255.0)


@dataclass(frozen=True)
class Augmentation:
    """One draw of the augmentations for one view."""

    rotation: np.ndarray  # (3,3) Q
    scale: float          # s
    mirror: bool          # M = MIRROR if True
    position_sigma: float  # per-point noise, unit-ball units
    brightness: float     # rgb * brightness + shift, then noise
    shift: float
    colour_sigma: float

    @property
    def linear(self) -> np.ndarray:
        """(3,3) s·Q·M."""
        return self.scale * self.rotation @ (MIRROR if self.mirror else np.eye(3))


def sample_augmentation(rng: np.random.Generator, max_rotation_deg: float = 30.0, scale: tuple[float, float] =
                        (0.9, 1.1), mirror_probability: float = 0.5, position_sigma: float = 0.005,
                        colour: float = 0.1) -> Augmentation:
    """Draw the augmentations of one view: rotation about the camera's vertical axis (y) uniform within
    ±max_rotation_deg, a uniform scale, a mirror with the given probability, position noise and colour jitter."""
    a = np.radians(rng.uniform(-max_rotation_deg, max_rotation_deg))
    c, s = np.cos(a), np.sin(a)
    q = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return Augmentation(q, float(rng.uniform(*scale)), bool(rng.uniform() < mirror_probability), position_sigma,
                        float(rng.uniform(1 - colour, 1 + colour)), float(rng.uniform(-colour, colour) / 2),
                        colour / 4)


def augment_view(aug: Augmentation, rng: np.random.Generator, xyz: np.ndarray, rgb: np.ndarray, npcs: np.ndarray,
                 sem: np.ndarray, inst_R: np.ndarray, inst_t: np.ndarray, inst_size: np.ndarray,
                 inst_class: np.ndarray) -> dict[str, np.ndarray]:
    """Apply `aug` to one view in the unit-ball frame: xyz (N,3), rgb (N,3) in [0,1], npcs (N,3), sem (N,) 0-9, and
    per instance I its pose R (I,3,3), t (I,3), sizes (I,3) (unit-ball units) and class (I,) 1-9. Returns the
    transformed arrays under the same names (xyz with noise added after the transform; rgb jittered, clipped)."""
    A = aug.linear
    out_xyz = np.asarray(xyz, np.float64) @ A.T
    out_xyz += rng.normal(scale=aug.position_sigma, size=out_xyz.shape)
    out_npcs = np.asarray(npcs, np.float64).copy()
    out_R = np.einsum("ij,kjl->kil", aug.rotation @ (MIRROR if aug.mirror else np.eye(3)), inst_R)
    if aug.mirror:
        for c, D in MIRROR_FLIP.items():
            m = sem == c
            out_npcs[m] = out_npcs[m] @ D.T
            k = inst_class == c
            out_R[k] = out_R[k] @ D
    out_rgb = np.clip(np.asarray(rgb, np.float64) * aug.brightness + aug.shift
                      + rng.normal(scale=aug.colour_sigma, size=np.shape(rgb)), 0.0, 1.0)
    return {"xyz": out_xyz.astype(np.float32), "rgb": out_rgb.astype(np.float32),
            "npcs": out_npcs.astype(np.float32), "inst_R": out_R, "inst_t": np.asarray(inst_t) @ A.T,
            "inst_size": np.asarray(inst_size) * aug.scale}

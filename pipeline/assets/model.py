"""An articulated object as the generator builds it: links made of primitives, in the world frame at rest.

World frame (GAPART.md §1): z up, the object's front faces -x. Everything here is in metres, at rest pose (every
joint position 0). `pipeline.assets.urdf` turns it into GAPartNet's on-disk format.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.assets.taxonomy import PART_BY_NAME


@dataclass
class Prim:
    """A box or a cylinder. `R` (3,3) has the primitive's axes as columns (world); `size` (3,) metres is the full
    extent along them (a cylinder's axis is its local z, size = (2r, 2r, height))."""

    kind: str
    center: np.ndarray
    R: np.ndarray
    size: np.ndarray
    material: str
    collide: bool = True

    def vertices(self, segments: int = 24) -> np.ndarray:
        """(V,3) world vertices; cylinders use `segments` (a multiple of 4, so their box stays tight)."""
        return self.mesh(segments)[0]

    def mesh(self, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
        """(V,3) world vertices and (F,3) int triangles, counter-clockwise seen from outside."""
        h = self.size / 2.0
        if self.kind == "box":
            s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                          [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64)
            local = s * h
            faces = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                              [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
        elif self.kind == "cyl":
            if segments % 4:
                raise ValueError("cylinder segments must be a multiple of 4")
            a = 2 * np.pi * np.arange(segments) / segments
            ring = np.stack([np.cos(a) * h[0], np.sin(a) * h[1]], -1)
            bottom = np.concatenate([ring, np.full((segments, 1), -h[2])], 1)
            top = np.concatenate([ring, np.full((segments, 1), h[2])], 1)
            local = np.concatenate([bottom, top, [[0, 0, -h[2]], [0, 0, h[2]]]])
            cb, ct = 2 * segments, 2 * segments + 1
            f = []
            for i in range(segments):
                j = (i + 1) % segments
                f += [[i, j, segments + j], [i, segments + j, segments + i], [cb, j, i], [ct, segments + i,
                                                                                        segments + j]]
            faces = np.array(f)
        else:
            raise ValueError(f"unknown primitive {self.kind!r}")
        return local @ self.R.T + self.center, faces


@dataclass
class Link:
    """One link: its primitives (world, rest), its joint to the parent, and its GAPart class if it is one.

    `joint_origin` (3,) and `joint_axis` (3,) are world, at rest. `part_R` (3,3) is the part's canonical frame
    (columns x, y, z, world) for GAPart links."""

    name: str
    prims: list[Prim] = field(default_factory=list)
    parent: str | None = None
    joint_type: str = "fixed"
    joint_origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    joint_axis: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    limit: tuple[float, float] = (0.0, 0.0)
    gapart: str | None = None
    part_R: np.ndarray | None = None

    def vertices(self) -> np.ndarray:
        return np.concatenate([p.vertices() for p in self.prims]) if self.prims else np.zeros((0, 3))


@dataclass
class ArticulatedObject:
    """What a category generator returns."""

    object_id: str
    category: str
    links: list[Link] = field(default_factory=list)
    materials: dict[str, tuple[tuple[float, float, float], float, float]] = field(default_factory=dict)
    """material name -> (rgb in [0,1], metallic, roughness)"""

    def link(self, name: str) -> Link:
        for lk in self.links:
            if lk.name == name:
                return lk
        raise KeyError(name)

    def add_link(self, **kwargs: object) -> Link:
        lk = Link(name=f"link_{len(self.links)}", **kwargs)  # type: ignore[arg-type]
        if lk.gapart is not None:
            if lk.gapart not in PART_BY_NAME:
                raise KeyError(f"unknown GAPart class {lk.gapart!r}")
            if lk.part_R is None:
                raise ValueError(f"{lk.name}: a GAPart link needs its canonical frame part_R")
        self.links.append(lk)
        return lk


def frame(x: np.ndarray | list[float], z: np.ndarray | list[float]) -> np.ndarray:
    """(3,3) right-handed frame with columns (x, y = z × x, z); x and z must be orthogonal unit vectors."""
    xa, za = np.asarray(x, dtype=np.float64), np.asarray(z, dtype=np.float64)
    xa, za = xa / np.linalg.norm(xa), za / np.linalg.norm(za)
    if abs(float(xa @ za)) > 1e-9:
        raise ValueError("frame axes must be orthogonal")
    return np.stack([xa, np.cross(za, xa), za], axis=1)


def frame_xy(x: np.ndarray | list[float], y: np.ndarray | list[float]) -> np.ndarray:
    """(3,3) right-handed frame with columns (x, y, z = x × y)."""
    xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    xa, ya = xa / np.linalg.norm(xa), ya / np.linalg.norm(ya)
    if abs(float(xa @ ya)) > 1e-9:
        raise ValueError("frame axes must be orthogonal")
    return np.stack([xa, ya, np.cross(xa, ya)], axis=1)


def tight_box(vertices: np.ndarray, R: np.ndarray) -> np.ndarray:
    """(8,3) world corners, GAPartNet order, of the tightest box with axes `R` (columns) around `vertices` (V,3).

    Order: (-x,+y,+z) (+x,+y,+z) (+x,-y,+z) (-x,-y,+z) (-x,+y,-z) (+x,+y,-z) (+x,-y,-z) (-x,-y,-z).
    """
    local = vertices @ R
    lo, hi = local.min(0), local.max(0)
    sx = np.array([lo[0], hi[0], hi[0], lo[0], lo[0], hi[0], hi[0], lo[0]])
    sy = np.array([hi[1], hi[1], lo[1], lo[1], hi[1], hi[1], lo[1], lo[1]])
    sz = np.array([hi[2], hi[2], hi[2], hi[2], lo[2], lo[2], lo[2], lo[2]])
    return np.stack([sx, sy, sz], 1) @ R.T


def box_pose(corners: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """From (8,3) GAPartNet-order corners: rotation R (3,3, columns x̂ ŷ ẑ), centre t (3,), sizes S (3,) metres.

    x̂ = c1 - c0, ŷ = c1 - c2, ẑ = c0 - c4 (GAPART.md §1).
    """
    c = np.asarray(corners, dtype=np.float64)
    if c.shape != (8, 3):
        raise ValueError(f"a box has 8x3 corners, got {c.shape}")
    ex, ey, ez = c[1] - c[0], c[1] - c[2], c[0] - c[4]
    S = np.array([np.linalg.norm(ex), np.linalg.norm(ey), np.linalg.norm(ez)])
    if np.any(S < 1e-9):
        raise ValueError("degenerate box (a zero-length side)")
    R = np.stack([ex / S[0], ey / S[1], ez / S[2]], axis=1)
    return R, c.mean(0), S

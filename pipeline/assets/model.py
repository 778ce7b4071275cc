"""An articulated object as the generator builds it: links made of primitives, in the world frame at rest.

World frame (docs/conventions.md §1): z up, the object's front faces -x. Everything here is in metres, at rest pose (every
joint position 0). `pipeline.assets.urdf` turns it into GAPartNet's on-disk format.
The box and frame math (`box_pose`, `tight_box`, `frame`, `frame_xy`) lives in `pipeline.geometry.boxes`
and is re-exported here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.geometry.boxes import box_pose, frame, frame_xy, tight_box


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


__all__ = ["ArticulatedObject", "Link", "Prim", "box_pose", "frame", "frame_xy", "tight_box"]

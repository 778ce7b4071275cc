"""Part builders shared by the category generators: carcasses, doors, drawers, lids, handles, buttons, knobs.

All inputs are world coordinates at rest (z up, front faces -x), metres. Each builder adds links to an
`ArticulatedObject` with the part's canonical frame set exactly as docs/conventions.md §3 defines it, so that the annotated
tight box and the joint agree by construction.
"""

from __future__ import annotations

import colorsys
from dataclasses import dataclass

import numpy as np

from pipeline.assets.model import ArticulatedObject, Link, Prim
from pipeline.geometry.boxes import frame_xy

X, Y, Z = np.eye(3)
GAP = 0.002
"""clearance between a moving part and the body at rest (metres)"""

MATERIAL_KINDS = {
    # kind: (hue range, saturation range, value range, metallic, roughness)
    "wood": ((0.05, 0.11), (0.35, 0.7), (0.35, 0.8), 0.0, 0.7),
    "metal": ((0.0, 1.0), (0.0, 0.08), (0.55, 0.9), 0.9, 0.3),
    "dark_metal": ((0.0, 1.0), (0.0, 0.1), (0.15, 0.35), 0.8, 0.35),
    "plastic": ((0.0, 1.0), (0.2, 0.8), (0.3, 0.95), 0.0, 0.5),
    "white": ((0.0, 1.0), (0.0, 0.06), (0.85, 0.98), 0.0, 0.4),
    "black": ((0.0, 1.0), (0.0, 0.1), (0.04, 0.15), 0.1, 0.5),
    "glass": ((0.45, 0.62), (0.1, 0.35), (0.2, 0.5), 0.2, 0.05),
    "rubber": ((0.0, 1.0), (0.0, 0.2), (0.1, 0.3), 0.0, 0.9),
}


class Kit:
    """Shortcuts for one object: materials drawn from the object's rng, primitive constructors, part builders."""

    def __init__(self, obj: ArticulatedObject, rng: np.random.Generator) -> None:
        self.obj = obj
        self.rng = rng

    # -- materials / primitives ---------------------------------------------------------------------------------
    def mat(self, kind: str) -> str:
        (h0, h1), (s0, s1), (v0, v1), metallic, rough = MATERIAL_KINDS[kind]
        name = f"{kind}_{len(self.obj.materials)}"
        rgb = colorsys.hsv_to_rgb(self.rng.uniform(h0, h1), self.rng.uniform(s0, s1), self.rng.uniform(v0, v1))
        self.obj.materials[name] = (tuple(round(c, 4) for c in rgb), metallic, rough)  # type: ignore[assignment]
        return name

    def u(self, lo: float, hi: float) -> float:
        return float(self.rng.uniform(lo, hi))

    def choice(self, options: list) -> object:  # type: ignore[type-arg]
        return options[int(self.rng.integers(len(options)))]

    @staticmethod
    def box(center: np.ndarray | list[float], size: np.ndarray | list[float] | tuple[float, ...], material: str,
            R: np.ndarray | None = None) -> Prim:
        return Prim("box", np.asarray(center, float), np.eye(3) if R is None else R, np.asarray(size, float), material)

    @staticmethod
    def cyl(center: np.ndarray | list[float], radius: float, height: float, axis: np.ndarray, material: str) -> Prim:
        a = np.asarray(axis, float) / np.linalg.norm(axis)
        helper = X if abs(a @ X) < 0.9 else Y
        x = np.cross(helper, a)
        x /= np.linalg.norm(x)
        R = np.stack([x, np.cross(a, x), a], 1)
        return Prim("cyl", np.asarray(center, float), R, np.array([2 * radius, 2 * radius, height]), material)

    def body(self, prims: list[Prim]) -> Link:
        return self.obj.add_link(prims=prims)

    # -- carcass ---------------------------------------------------------------------------------------------------
    @staticmethod
    def carcass(c: np.ndarray, D: float, W: float, H: float, t: float, material: str, front: bool = False,
                top: bool = True) -> list[Prim]:
        """Open-front (or open-top with `top=False`) box of outer size (D along x, W along y, H along z)."""
        cx, cy, cz = c
        prims = [
            Kit.box([cx + D / 2 - t / 2, cy, cz], [t, W, H], material),
            Kit.box([cx, cy - W / 2 + t / 2, cz], [D, t, H], material),
            Kit.box([cx, cy + W / 2 - t / 2, cz], [D, t, H], material),
            Kit.box([cx, cy, cz - H / 2 + t / 2], [D, W, t], material),
        ]
        if top:
            prims.append(Kit.box([cx, cy, cz + H / 2 - t / 2], [D, W, t], material))
        if front:
            prims.append(Kit.box([cx - D / 2 + t / 2, cy, cz], [t, W, H], material))
        return prims

    # -- revolute panels ----------------------------------------------------------------------------------------
    def hinge_panel(self, parent: Link, center: np.ndarray, y_dir: np.ndarray, z_dir: np.ndarray,
                    size: tuple[float, float, float], material: str, cls: str = "hinge_door",
                    max_angle: float = 1.6) -> Link:
        """A door or lid panel. `y_dir` points from the hinge to the free edge, `z_dir` is the outward normal;
        `size` = (along the hinge, hinge -> free edge, thickness). The hinge runs along the -y edge at mid-thickness,
        axis x = y × z, positive rotation opens (docs/conventions.md §3, §4)."""
        R = frame_xy(np.cross(y_dir, z_dir), y_dir)
        c = np.asarray(center, float)
        pivot = c - R[:, 1] * size[1] / 2
        prim = self.box(c, size, material, R)
        return self.obj.add_link(prims=[prim], parent=parent.name, joint_type="revolute", joint_origin=pivot,
                                 joint_axis=R[:, 0], limit=(0.0, max_angle), gapart=cls, part_R=R)

    def front_door(self, parent: Link, y0: float, y1: float, z0: float, z1: float, x_front: float, th: float,
                   hinge: str, material: str, handle: str | None = "line", handle_mat: str | None = None) -> Link:
        """An overlay door in front of the plane x = x_front over the opening y0..y1, z0..z1.
        `hinge` in {'left' (-y), 'right' (+y), 'bottom', 'top'}."""
        c = np.array([x_front - GAP - th / 2, (y0 + y1) / 2, (z0 + z1) / 2])
        dy, dz = y1 - y0, z1 - z0
        zdir = -X
        if hinge == "left":
            door = self.hinge_panel(parent, c, Y, zdir, (dz, dy, th), material)
        elif hinge == "right":
            door = self.hinge_panel(parent, c, -Y, zdir, (dz, dy, th), material)
        elif hinge == "bottom":
            door = self.hinge_panel(parent, c, Z, zdir, (dy, dz, th), material, max_angle=1.45)
        elif hinge == "top":
            door = self.hinge_panel(parent, c, -Z, zdir, (dy, dz, th), material, max_angle=1.45)
        else:
            raise ValueError(hinge)
        if handle:
            R = door.part_R
            assert R is not None
            ext = dy if hinge in ("left", "right") else dz
            along = dz if hinge in ("left", "right") else dy
            free_edge = c + R[:, 1] * (ext / 2 - min(0.06, 0.15 * ext))
            surface = free_edge + zdir * th / 2
            self.handle(door, surface, zdir, R[:, 0], handle, min(0.6 * along, 0.35), handle_mat or self.mat("metal"))
        return door

    # -- drawers ------------------------------------------------------------------------------------------------
    def drawer(self, parent: Link, y0: float, y1: float, z0: float, z1: float, x_front: float, depth: float,
               th: float, overlay: float, material: str, handle: str | None = "line",
               handle_mat: str | None = None) -> Link:
        """A drawer in the opening y0..y1, z0..z1 of the front plane x = x_front, sliding out along -x."""
        c = 0.004
        w, h = y1 - y0, z1 - z0
        yc, zc = (y0 + y1) / 2, (z0 + z1) / 2
        fx = x_front - GAP - th / 2
        wall = min(0.012, 0.1 * h)
        tray_h = h - 2 * c
        tray_x0, tray_x1 = x_front - GAP, x_front + depth
        tx = (tray_x0 + tray_x1) / 2
        tl = tray_x1 - tray_x0
        prims = [
            self.box([fx, yc, zc], [th, w + 2 * overlay, h + 2 * overlay], material),
            self.box([tx, yc, z0 + c + wall / 2], [tl, w - 2 * c, wall], material),
            self.box([tx, y0 + c + wall / 2, z0 + c + tray_h * 0.4], [tl, wall, tray_h * 0.8], material),
            self.box([tx, y1 - c - wall / 2, z0 + c + tray_h * 0.4], [tl, wall, tray_h * 0.8], material),
            self.box([tray_x1 - wall / 2, yc, z0 + c + tray_h * 0.4], [wall, w - 2 * c, tray_h * 0.8], material),
        ]
        R = frame_xy(-X, -Y)  # x = pull-out (-x world), y = z × x, z = world up
        verts = np.concatenate([p.vertices() for p in prims])
        centre = R @ ((verts @ R).min(0) + (verts @ R).max(0)) / 2
        link = self.obj.add_link(prims=prims, parent=parent.name, joint_type="prismatic", joint_origin=centre,
                                 joint_axis=-X, limit=(0.0, 0.8 * depth), gapart="slider_drawer", part_R=R)
        if handle:
            surface = np.array([fx - th / 2, yc, zc + 0.2 * h if handle == "round" else zc])
            self.handle(link, surface, -X, Y, handle, min(0.5 * w, 0.3), handle_mat or self.mat("metal"))
        return link

    # -- fixed handles ------------------------------------------------------------------------------------------
    def handle(self, parent: Link, surface: np.ndarray, normal: np.ndarray, long_dir: np.ndarray, style: str,
               length: float, material: str) -> Link:
        """A line (bar on two posts) or round (knob on a stem) handle fixed to `parent` at `surface` point."""
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        xdir = np.asarray(long_dir, float) / np.linalg.norm(long_dir)
        R = frame_xy(xdir, np.cross(n, xdir))
        s = np.asarray(surface, float) + n * 0.001
        if style == "line":
            standoff, r = self.u(0.025, 0.04), self.u(0.006, 0.011)
            bar_kind = self.choice(["cyl", "box"])
            bar_c = s + n * (standoff + r)
            if bar_kind == "cyl":  # a cylinder's axis is its local z: columns (y, z, x) of R put it along x
                bar = Prim("cyl", bar_c, np.stack([R[:, 1], R[:, 2], R[:, 0]], 1), np.array([2 * r, 2 * r, length]),
                           material)
            else:
                bar = self.box(bar_c, [length, 2 * r, 2 * r], material, R)
            post = [self.box(s + n * (standoff / 2) + xdir * sgn * (length / 2 - r), [2 * r, 2 * r, standoff],
                             material, R) for sgn in (-1, 1)]
            prims = [bar, *post]
            cls = "line_fixed_handle"
        elif style == "round":
            rad, stem = self.u(0.015, 0.028), self.u(0.015, 0.03)
            prims = [self.cyl(s + n * stem / 2, rad * 0.4, stem, n, material),
                     self.cyl(s + n * (stem + 0.008), rad, 0.016, n, material)]
            prims = [Prim(p.kind, p.center, R, p.size, material) for p in prims]
            cls = "round_fixed_handle"
        else:
            raise ValueError(style)
        return self.obj.add_link(prims=prims, parent=parent.name, joint_type="fixed", joint_origin=s, gapart=cls,
                                 part_R=R)

    # -- buttons and knobs --------------------------------------------------------------------------------------
    def button(self, parent: Link, surface: np.ndarray, normal: np.ndarray, tangent: np.ndarray,
               size: tuple[float, float, float], material: str, ring_mat: str, round_: bool = False) -> Link:
        """A push button in a socket: the button floats `travel + 1 mm` above the surface inside a ring of
        primitives added to `parent`, so pressing it along -z never meets the parent. The ring rises to the
        button's unpressed bottom, so a fully pressed button still stands `h - travel` (>= 0.4 h) proud of it and
        a fingertip wider than the button presses it through its whole travel."""
        body_prims = parent.prims
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        tx = np.asarray(tangent, float) / np.linalg.norm(tangent)
        R = frame_xy(tx, np.cross(n, tx))
        sx, sy, h = size
        travel = min(0.6 * h, 0.008)
        s = np.asarray(surface, float)
        base = s + n * (travel + 0.001)
        c = base + n * h / 2
        prim = (Prim("cyl", c, R, np.array([sx, sx, h]), material) if round_ else self.box(c, [sx, sy, h], material, R))
        ring_h = travel + 0.001
        wall = 0.003
        gy = (sx if round_ else sy)
        for sgn in (-1, 1):
            body_prims.append(self.box(s + n * ring_h / 2 + R[:, 0] * sgn * (sx / 2 + 0.0015 + wall / 2),
                                       [wall, gy + 2 * (0.0015 + wall), ring_h], ring_mat, R))
            body_prims.append(self.box(s + n * ring_h / 2 + R[:, 1] * sgn * (gy / 2 + 0.0015 + wall / 2),
                                       [sx + 2 * 0.0015, wall, ring_h], ring_mat, R))
        # the joint axis is -z (pressing), origin at the button's centre
        return self.obj.add_link(prims=[prim], parent=parent.name, joint_type="prismatic", joint_origin=c,
                                 joint_axis=-n, limit=(0.0, travel), gapart="slider_button", part_R=R)

    def knob(self, parent: Link, surface: np.ndarray, normal: np.ndarray, tangent: np.ndarray, radius: float,
             height: float, material: str) -> Link:
        """A rotary knob: a cylinder with a pointer ridge across its face, 1 mm off the surface, turning about z."""
        n = np.asarray(normal, float) / np.linalg.norm(normal)
        tx = np.asarray(tangent, float) / np.linalg.norm(tangent)
        R = frame_xy(tx, np.cross(n, tx))
        s = np.asarray(surface, float) + n * 0.001
        body = Prim("cyl", s + n * height / 2, R, np.array([2 * radius, 2 * radius, height]), material)
        ridge = self.box(s + n * (height + 0.003), [2 * radius, 0.3 * radius, 0.006], material, R)
        c = s + n * (height + 0.006) / 2
        return self.obj.add_link(prims=[body, ridge], parent=parent.name, joint_type="revolute", joint_origin=c,
                                 joint_axis=n, limit=(0.0, 4.7), gapart="hinge_knob", part_R=R)

    # -- lids -----------------------------------------------------------------------------------------------------
    def top_hinge_lid(self, parent: Link, x0: float, x1: float, y0: float, y1: float, z_top: float, th: float,
                      material: str, max_angle: float = 1.7) -> Link:
        """A lid lying on the plane z = z_top over x0..x1, y0..y1, hinged at the back edge (x = x1)."""
        c = np.array([(x0 + x1) / 2, (y0 + y1) / 2, z_top + GAP + th / 2])
        return self.hinge_panel(parent, c, -X, Z, (y1 - y0, x1 - x0, th), material, cls="hinge_lid",
                                max_angle=max_angle)

    def slider_lid(self, parent: Link, center: np.ndarray, radius: float, th: float, lift: float, material: str,
                   knob_mat: str) -> Link:
        """A round lid resting on a rim, lifted along +z, with a round handle on top."""
        R = frame_xy(X, Y)
        c = np.asarray(center, float) + Z * (GAP + th / 2)
        lid = self.obj.add_link(prims=[Prim("cyl", c, R, np.array([2 * radius, 2 * radius, th]), material)],
                                parent=parent.name, joint_type="prismatic", joint_origin=c, joint_axis=Z,
                                limit=(0.0, lift), gapart="slider_lid", part_R=R)
        self.handle(lid, c + Z * th / 2, Z, X, "round", 0.0, knob_mat)
        return lid

    def bail_handle(self, parent: Link, pivot: np.ndarray, half_span: float, height: float, thick: float,
                    material: str) -> Link:
        """A bucket-style hinge handle: an inverted U whose legs pivot about the world-y line through `pivot`."""
        R = frame_xy(Y, -X)  # x = axis (world y), y = -x world, z = up (lift direction at mid-range)
        p = np.asarray(pivot, float)
        prims = [self.box(p + Y * sgn * half_span + Z * height / 2, [thick, thick, height], material, R)
                 for sgn in (-1, 1)]
        prims.append(self.box(p + Z * (height + thick / 2), [2 * half_span + thick, thick, thick], material, R))
        return self.obj.add_link(prims=prims, parent=parent.name, joint_type="revolute", joint_origin=p,
                                 joint_axis=Y, limit=(-1.35, 1.35), gapart="hinge_handle", part_R=R)


@dataclass
class Opening:
    """A rectangle of a front plane: y0..y1, z0..z1."""

    y0: float
    y1: float
    z0: float
    z1: float

"""Generators of furniture, appliances and boxes (StorageFurniture ... Toilet); see `pipeline.assets.categories`."""

from __future__ import annotations

import numpy as np

from pipeline.assets.category_kit import handle_style, register
from pipeline.assets.model import Link
from pipeline.assets.parts import GAP, Kit, X, Y, Z


def _cabinet_front(k: Kit, body, W: float, D: float, H: float, t: float, rows: list[str], mat: str,
                   front_mat: str, hmat: str, z_lo: float | None = None, z_hi: float | None = None) -> None:
    """Fill the open front of a carcass centred at the origin with rows of drawers / doors (bottom row first)."""
    x_f = -D / 2
    z_lo = -H / 2 + t if z_lo is None else z_lo
    z_hi = H / 2 - t if z_hi is None else z_hi
    n = len(rows)
    inner = z_hi - z_lo - (n - 1) * t
    heights = np.array([k.u(0.7, 1.3) for _ in rows])
    heights = heights / heights.sum() * inner
    y0, y1 = -W / 2 + t, W / 2 - t
    ov = t / 2 - 0.002
    z = z_lo
    style = handle_style(k)
    for i, (kind, h) in enumerate(zip(rows, heights, strict=True)):
        za, zb = z, z + h
        if i < n - 1:
            body.prims.append(k.box([t / 2 * 0 - t / 2, 0, zb + t / 2], [D - t, W - 2 * t, t], mat))
        if kind == "drawers2":
            body.prims.append(k.box([-t / 2, 0, (za + zb) / 2], [D - t, t, h], mat))
            for ya, yb in ((y0, -t / 2), (t / 2, y1)):
                k.drawer(body, ya, yb, za, zb, x_f, 0.85 * (D - t), 0.018, ov, front_mat, style, hmat)
        elif kind == "drawer":
            k.drawer(body, y0, y1, za, zb, x_f, 0.85 * (D - t), 0.018, ov, front_mat, style, hmat)
        elif kind == "door":
            hinge = str(k.choice(["left", "right"]))
            k.front_door(body, y0 - ov, y1 + ov, za - ov, zb + ov, x_f, 0.018, hinge, front_mat, style, hmat)
        elif kind == "doors2":
            k.front_door(body, y0 - ov, -0.002, za - ov, zb + ov, x_f, 0.018, "left", front_mat, style, hmat)
            k.front_door(body, 0.002, y1 + ov, za - ov, zb + ov, x_f, 0.018, "right", front_mat, style, hmat)
        z = zb + t


@register("StorageFurniture", "drawers (1-2 per row), hinge doors (single or double), line or round handles")
def storage_furniture(k: Kit) -> None:
    W, D, H, t = k.u(0.5, 1.1), k.u(0.35, 0.55), k.u(0.5, 1.4), 0.018
    mat = k.mat(str(k.choice(["wood", "white", "plastic"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    n_rows = int(k.rng.integers(1, 4)) if H > 0.8 else int(k.rng.integers(1, 3))
    rows = [str(k.choice(["drawer", "drawers2", "door", "doors2"])) for _ in range(n_rows)]
    if not any(r.startswith("door") for r in rows) and not any(r.startswith("drawer") for r in rows):
        rows[0] = "door"
    _cabinet_front(k, body, W, D, H, t, rows, mat, k.mat("wood") if k.u(0, 1) < 0.5 else mat, k.mat("metal"))


def _control_panel(k: Kit, parent, x_front: float, y0: float, y1: float, z0: float, z1: float, n_buttons: int,
                   n_knobs: int, mat: str, bmat: str, ring: str) -> None:
    """Buttons and knobs in a column on a front panel spanning y0..y1, z0..z1 at x = x_front (normal -x)."""
    items = ["knob"] * n_knobs + ["button"] * n_buttons
    if not items:
        return
    zs = np.linspace(z1, z0, len(items) + 2)[1:-1]
    yc = (y0 + y1) / 2
    span = (z1 - z0) / (len(items) + 1)
    for kind, zc in zip(items, zs, strict=True):
        p = np.array([x_front, yc, zc])
        if kind == "knob":
            r = min(0.4 * span, 0.45 * (y1 - y0), 0.03)
            k.knob(parent, p, -X, Y, r, k.u(0.012, 0.02), bmat)
        else:
            s = min(0.5 * span, 0.5 * (y1 - y0), 0.025)
            k.button(parent, p, -X, Y, (s, s * k.u(0.5, 1.0), k.u(0.006, 0.01)), bmat, ring)



@register("Microwave", "hinge door (side hinge, optional line handle), slider buttons and hinge knobs on the panel")
def microwave(k: Kit) -> None:
    W, D, H, t = k.u(0.42, 0.6), k.u(0.3, 0.42), k.u(0.25, 0.36), 0.015
    mat = k.mat(str(k.choice(["white", "black", "metal"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    y_split = W / 2 - t - k.u(0.1, 0.14)
    body.prims.append(k.box([-t / 2, y_split + t / 2, 0], [D - t, t, H - 2 * t], mat))
    panel_y0 = y_split + t
    body.prims.append(k.box([-D / 2 + t / 2, (panel_y0 + W / 2 - t) / 2, 0], [t, W / 2 - t - panel_y0, H - 2 * t],
                            mat))
    ov = t / 2 - 0.002
    k.front_door(body, -W / 2 + t - ov, y_split + ov, -H / 2 + t - ov, H / 2 - t + ov, -D / 2, 0.02, "left",
                 k.mat("glass"), "line" if k.u(0, 1) < 0.5 else None)
    bm, ring = k.mat("plastic"), k.mat("black")
    _control_panel(k, body, -D / 2, panel_y0, W / 2 - t, -H / 2 + t, H / 2 - t, int(k.rng.integers(1, 4)),
                   int(k.rng.integers(0, 3)), mat, bm, ring)


def _bottom_door_appliance(k: Kit, W: float, D: float, H: float, strip_range: tuple[float, float],
                           door_material: str, mat: str, shelf: bool) -> tuple[Link, float, float]:
    """Carcass with a control strip across the top of its front and a bottom-hinged door with a line handle below
    it (ovens, dishwashers). Returns the body, the strip's lower edge z and its height."""
    t = 0.02
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    strip = k.u(*strip_range)
    z_strip = H / 2 - t - strip
    body.prims.append(k.box([-D / 2 + t / 2, 0, z_strip + strip / 2], [t, W - 2 * t, strip], mat))
    door_top = z_strip - 0.003
    if shelf:  # an oven closes its cavity under the strip with a shelf
        body.prims.append(k.box([-t / 2, 0, z_strip - t / 2], [D - t, W - 2 * t, t], mat))
        door_top -= t
    ov = t / 2 - 0.002
    k.front_door(body, -W / 2 + t - ov, W / 2 - t + ov, -H / 2 + t - ov, door_top, -D / 2, 0.03, "bottom",
                 door_material, "line")
    return body, z_strip, strip


@register("Oven", "bottom-hinged hinge door with a line handle, hinge knobs on the control strip")
def oven(k: Kit) -> None:
    W, D, H = k.u(0.5, 0.75), k.u(0.5, 0.65), k.u(0.55, 0.9)
    mat = k.mat(str(k.choice(["metal", "black", "white"])))
    door_mat = k.mat("glass") if k.u(0, 1) < 0.5 else mat
    body, z_strip, strip = _bottom_door_appliance(k, W, D, H, (0.1, 0.15), door_mat, mat, shelf=True)
    n_knobs = int(k.rng.integers(2, 5))
    for y in np.linspace(-W / 2, W / 2, n_knobs + 2)[1:-1]:
        k.knob(body, np.array([-D / 2, y, z_strip + strip / 2]), -X, Y, min(0.35 * strip, 0.025),
               k.u(0.012, 0.022), k.mat("dark_metal"))


@register("Dishwasher", "bottom-hinged hinge door with a line handle, slider buttons on the top strip")
def dishwasher(k: Kit) -> None:
    W, D, H, t = k.u(0.45, 0.6), k.u(0.5, 0.6), k.u(0.75, 0.85), 0.02
    mat = k.mat(str(k.choice(["metal", "white", "black"])))
    body, z_strip, strip = _bottom_door_appliance(k, W, D, H, (0.08, 0.11), mat, mat, shelf=False)
    n = int(k.rng.integers(2, 6))
    bm, ring = k.mat("plastic"), k.mat("black")
    for y in np.linspace(-W / 2 + t, W / 2 - t, n + 2)[1:-1]:
        k.button(body, np.array([-D / 2, y, z_strip + strip / 2]), -X, Y, (0.018, 0.012, 0.007), bm, ring)


@register("WashingMachine", "front hinge door (side hinge), hinge knob and slider buttons on the top strip")
def washing_machine(k: Kit) -> None:
    W, D, H, t = k.u(0.55, 0.65), k.u(0.5, 0.62), k.u(0.8, 0.9), 0.02
    mat = k.mat(str(k.choice(["white", "metal"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    strip = k.u(0.1, 0.14)
    z_strip = H / 2 - t - strip
    door = k.u(0.38, 0.46)
    zc = (z_strip - t + (-H / 2 + t)) / 2
    za, zb, ya, yb = zc - door / 2, zc + door / 2, -door / 2, door / 2
    xf = -D / 2 + t / 2
    # front face with a square opening
    body.prims += [k.box([xf, 0, z_strip + strip / 2], [t, W - 2 * t, strip], mat),
                   k.box([xf, 0, (z_strip + zb) / 2], [t, W - 2 * t, z_strip - zb], mat),
                   k.box([xf, 0, (za - H / 2 + t) / 2], [t, W - 2 * t, za - (-H / 2 + t)], mat),
                   k.box([xf, (-W / 2 + t + ya) / 2, zc], [t, ya - (-W / 2 + t), door], mat),
                   k.box([xf, (yb + W / 2 - t) / 2, zc], [t, W / 2 - t - yb, door], mat)]
    k.front_door(body, ya - 0.03, yb + 0.03, za - 0.03, zb + 0.03, -D / 2, 0.04, str(k.choice(["left", "right"])),
                 k.mat("glass"), "line" if k.u(0, 1) < 0.3 else None)
    n_b = int(k.rng.integers(1, 4))
    bm, ring = k.mat("plastic"), k.mat("black")
    k.knob(body, np.array([-D / 2, -W / 4, z_strip + strip / 2]), -X, Y, min(0.35 * strip, 0.035), 0.02, bm)
    for y in np.linspace(0, W / 2 - t, n_b + 2)[1:-1]:
        k.button(body, np.array([-D / 2, y, z_strip + strip / 2]), -X, Y, (0.018, 0.012, 0.007), bm, ring)


@register("Refrigerator", "hinge doors (one, two stacked, or side by side) with line handles; optional freezer drawer")
def refrigerator(k: Kit) -> None:
    W, D, H, t = k.u(0.55, 0.9), k.u(0.6, 0.75), k.u(1.4, 1.9), 0.03
    mat = k.mat(str(k.choice(["white", "metal", "black"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    layout = str(k.choice(["single", "stacked", "side", "drawer"]))
    if layout == "single":
        rows = ["door"]
    elif layout == "side":
        rows = ["doors2"]
    elif layout == "stacked":
        rows = ["door", "door"]
    else:
        rows = ["drawer", "door"]
    _cabinet_front(k, body, W, D, H, t, rows, mat, mat, k.mat("metal"))


@register("Safe", "hinge door carrying a hinge knob (dial) and a line or round handle")
def safe(k: Kit) -> None:
    W, D, H, t = k.u(0.3, 0.6), k.u(0.3, 0.5), k.u(0.3, 0.7), 0.04
    mat = k.mat(str(k.choice(["dark_metal", "black", "metal"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    ov = t / 2 - 0.002
    hinge = str(k.choice(["left", "right"]))
    door = k.front_door(body, -W / 2 + t - ov, W / 2 - t + ov, -H / 2 + t - ov, H / 2 - t + ov, -D / 2, 0.05,
                        hinge, mat, handle_style(k))
    R = door.part_R
    assert R is not None
    c = door.prims[0].center
    k.knob(door, c - X * 0.025 + R[:, 1] * 0.05, -X, Y, k.u(0.025, 0.04), k.u(0.015, 0.025), k.mat("metal"))


@register("Box", "hinge lid (hinged at the back) or a lift-off slider lid")
def box(k: Kit) -> None:
    W, D, H, t = k.u(0.2, 0.5), k.u(0.15, 0.4), k.u(0.1, 0.3), k.u(0.008, 0.015)
    mat = k.mat(str(k.choice(["wood", "plastic", "white"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat, top=False))
    if k.u(0, 1) < 0.7:
        k.top_hinge_lid(body, -D / 2, D / 2, -W / 2, W / 2, H / 2, t, mat)
    else:
        c = np.array([0, 0, H / 2 + GAP + t / 2])
        from pipeline.geometry.boxes import frame_xy

        R = frame_xy(X, Y)
        lid = k.obj.add_link(prims=[k.box(c, [D, W, t], mat)], parent=body.name, joint_type="prismatic",
                             joint_origin=c, joint_axis=Z, limit=(0.0, 0.15), gapart="slider_lid", part_R=R)
        if k.u(0, 1) < 0.6:
            k.handle(lid, c + Z * t / 2, Z, Y, "round", 0.0, k.mat("metal"))


@register("Suitcase", "hinge lid (hinged at the back), line handle on the front")
def suitcase(k: Kit) -> None:
    W, D, H, t = k.u(0.4, 0.7), k.u(0.3, 0.45), k.u(0.1, 0.2), 0.01
    mat = k.mat(str(k.choice(["plastic", "black", "dark_metal"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat, top=False))
    k.top_hinge_lid(body, -D / 2, D / 2, -W / 2, W / 2, H / 2, 0.04, mat, max_angle=1.9)
    k.handle(body, np.array([-D / 2, 0, 0]), -X, Y, "line", min(0.5 * W, 0.16), k.mat("black"))


@register("Toilet", "hinge lid (seat cover, hinged at the back), slider button (flush) on the tank")
def toilet(k: Kit) -> None:
    W, D, Hb = k.u(0.35, 0.42), k.u(0.45, 0.55), k.u(0.36, 0.42)
    mat = k.mat("white")
    tank_d, tank_h = k.u(0.15, 0.2), k.u(0.3, 0.4)
    bowl_d = D - tank_d
    prims = [k.box([-D / 2 + bowl_d / 2, 0, -Hb / 2], [bowl_d, W * 0.8, Hb], mat),
             k.box([D / 2 - tank_d / 2, 0, -Hb / 2 + tank_h / 2 + Hb / 2], [tank_d, W, Hb + tank_h], mat)]
    body = k.body(prims)
    lid_t = 0.03
    # the hinge line sits lid_t/2 + 4 mm in front of the tank so the lid's back edge clears it while opening
    k.top_hinge_lid(body, -D / 2, D / 2 - tank_d - lid_t / 2 - 0.004, -W * 0.4, W * 0.4, 0.0, lid_t, mat,
                    max_angle=1.5)
    if k.u(0, 1) < 0.8:
        top = -Hb / 2 + (Hb + tank_h)
        k.button(body, np.array([D / 2 - tank_d / 2, 0, top]), Z, Y, (0.03, 0.03, 0.008), k.mat("metal"),
                 k.mat("white"), round_=k.u(0, 1) < 0.5)

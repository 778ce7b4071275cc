"""Generators of buckets, pots, handheld devices, tables, doors and bins (Bucket ... TrashCan); see
`pipeline.assets.categories`."""

from __future__ import annotations

import numpy as np

from pipeline.assets.category_kit import handle_style, panel_row, register
from pipeline.assets.parts import GAP, Kit, X, Y, Z


@register("Bucket", "hinge handle (bail) pivoting at the rim")
def bucket(k: Kit) -> None:
    R, H = k.u(0.1, 0.17), k.u(0.2, 0.35)
    mat = k.mat(str(k.choice(["plastic", "metal"])))
    body = k.body([k.cyl([0, 0, 0], R, H, Z, mat)])
    thick = k.u(0.008, 0.012)
    k.bail_handle(body, np.array([0, 0, H / 2 - 0.03]), R + 0.004 + thick / 2, k.u(1.2, 1.5) * R, thick,
                  k.mat(str(k.choice(["metal", "black"]))))


@register("KitchenPot", "slider lid with a round handle; line handles on the sides or a bail hinge handle")
def kitchen_pot(k: Kit) -> None:
    R, H = k.u(0.09, 0.16), k.u(0.09, 0.18)
    mat = k.mat(str(k.choice(["metal", "dark_metal"])))
    body = k.body([k.cyl([0, 0, 0], R, H, Z, mat)])
    bail = k.u(0, 1) >= 0.7
    bail_h = 1.6 * R
    # with a bail handle the lid (and its knob, <= 45 mm tall) must stop 5 mm below the handle's bar
    lift = min(0.12, bail_h - 0.02 - 0.012 - 0.045 - 0.005) if bail else 0.12
    k.slider_lid(body, np.array([0, 0, H / 2]), R + 0.005, 0.01, lift, k.mat("glass") if k.u(0, 1) < 0.5 else mat,
                 k.mat("black"))
    hm = k.mat("black")
    if not bail:
        for sgn in (-1, 1):
            k.handle(body, np.array([0, sgn * R, H / 4]), sgn * Y, X, "line", min(0.8 * R, 0.1), hm)
    else:
        thick = 0.008
        # legs clear the lid's rim (radius R + 5 mm) by 4 mm
        k.bail_handle(body, np.array([0, 0, H / 2 - 0.02]), R + 0.009 + thick / 2, bail_h, thick, hm)


def _slab_keys(k: Kit, body, x0: float, x1: float, y0: float, y1: float, z_top: float, rows: int, cols: int,
               h: float) -> None:
    bm, ring = k.mat(str(k.choice(["black", "white", "plastic"]))), k.mat("black")
    px, py = (x1 - x0) / rows, (y1 - y0) / cols
    for i in range(rows):
        for j in range(cols):
            p = np.array([x0 + (i + 0.5) * px, y0 + (j + 0.5) * py, z_top])
            k.button(body, p, Z, Y, (0.7 * py - 0.008, 0.7 * px - 0.008, h), bm, ring)


@register("Keyboard", "slider buttons (keys) in a grid")
def keyboard(k: Kit) -> None:
    W, D, H = k.u(0.3, 0.45), k.u(0.11, 0.16), k.u(0.018, 0.028)
    body = k.body([k.box([0, 0, 0], [D, W, H], k.mat(str(k.choice(["black", "white", "plastic"]))))])
    _slab_keys(k, body, -D / 2 + 0.01, D / 2 - 0.01, -W / 2 + 0.01, W / 2 - 0.01, H / 2, int(k.rng.integers(2, 4)),
               int(k.rng.integers(6, 10)), 0.008)


@register("Remote", "slider buttons on the top face")
def remote(k: Kit) -> None:
    W, D, H = k.u(0.04, 0.06), k.u(0.14, 0.22), k.u(0.015, 0.025)
    body = k.body([k.box([0, 0, 0], [D, W, H], k.mat(str(k.choice(["black", "plastic", "white"]))))])
    rows, cols = int(k.rng.integers(2, 5)), int(k.rng.integers(1, 3))
    _slab_keys(k, body, -D / 2 + 0.015, -D / 2 + 0.015 + rows * 0.03, -W / 2 + 0.004, W / 2 - 0.004, H / 2, rows,
               cols, 0.006)


@register("Phone", "slider buttons on the sides and the face")
def phone(k: Kit) -> None:
    W, D, H = k.u(0.065, 0.08), k.u(0.13, 0.16), k.u(0.008, 0.011)
    mat = k.mat(str(k.choice(["black", "dark_metal", "white"])))
    body = k.body([k.box([0, 0, 0], [D, W, H], mat)])
    bm, ring = k.mat("metal"), mat
    n_side = int(k.rng.integers(1, 4))
    for i in range(n_side):
        sgn = 1 if i % 2 == 0 else -1
        x = -D / 4 + (i // 2) * 0.025
        k.button(body, np.array([x, sgn * W / 2, 0]), sgn * Y, X, (0.014, 0.003, 0.002), bm, ring)
    if k.u(0, 1) < 0.6:
        k.button(body, np.array([-D / 2 + 0.012, 0, H / 2]), Z, Y, (0.01, 0.01, 0.002), bm, ring, round_=True)


@register("Camera", "slider button (shutter) and hinge knob (mode dial) on top")
def camera(k: Kit) -> None:
    W, D, H = k.u(0.1, 0.14), k.u(0.05, 0.08), k.u(0.07, 0.1)
    mat = k.mat(str(k.choice(["black", "dark_metal", "metal"])))
    lens_r = k.u(0.022, 0.032)
    body = k.body([k.box([0, 0, 0], [D, W, H], mat),
                   k.cyl([-D / 2 - 0.02, -W * 0.1, 0], lens_r, 0.04, X, k.mat("black"))])
    k.button(body, np.array([0, W / 2 - 0.02, H / 2]), Z, Y, (0.012, 0.012, 0.006), k.mat("metal"), mat,
             round_=True)
    if k.u(0, 1) < 0.8:
        k.knob(body, np.array([0, -W / 2 + 0.025, H / 2]), Z, X, k.u(0.01, 0.016), 0.008, k.mat("metal"))


@register("CoffeeMachine", "slider buttons and a hinge knob on the front, hinge lid or slider lid on top")
def coffee_machine(k: Kit) -> None:
    W, D, H = k.u(0.2, 0.3), k.u(0.25, 0.35), k.u(0.3, 0.42)
    mat = k.mat(str(k.choice(["black", "metal", "white", "plastic"])))
    body = k.body([k.box([0, 0, 0], [D, W, H], mat)])
    bm, ring = k.mat("plastic"), k.mat("black")
    n_b = int(k.rng.integers(1, 4))
    for y in np.linspace(-W / 2, W / 2, n_b + 2)[1:-1]:
        k.button(body, np.array([-D / 2, y, H / 2 - 0.05]), -X, Y, (0.02, 0.015, 0.007), bm, ring)
    if k.u(0, 1) < 0.6:
        k.knob(body, np.array([-D / 2, 0, H / 2 - 0.11]), -X, Y, 0.02, 0.015, bm)
    if k.u(0, 1) < 0.6:
        k.top_hinge_lid(body, D / 2 - 0.4 * D, D / 2, -W / 2 + 0.01, W / 2 - 0.01, H / 2, 0.015, mat)
    else:
        from pipeline.geometry.boxes import frame_xy

        c = np.array([D / 4, 0, H / 2 + GAP + 0.0075])
        k.obj.add_link(prims=[k.box(c, [0.35 * D, 0.6 * W, 0.015], k.mat("plastic"))], parent=body.name,
                       joint_type="prismatic", joint_origin=c, joint_axis=Z, limit=(0.0, 0.1), gapart="slider_lid",
                       part_R=frame_xy(X, Y))


@register("Printer", "hinge lid (scanner, hinged at the back), slider buttons on top, slider drawer (paper tray)")
def printer(k: Kit) -> None:
    W, D, H, t = k.u(0.35, 0.5), k.u(0.3, 0.45), k.u(0.15, 0.25), 0.012
    mat = k.mat(str(k.choice(["white", "black", "plastic"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat))
    tray_h = k.u(0.05, 0.07)
    z_div = -H / 2 + t + tray_h
    body.prims.append(k.box([-t / 2, 0, z_div + t / 2], [D - t, W - 2 * t, t], mat))
    body.prims.append(k.box([-D / 2 + t / 2, 0, (z_div + t + H / 2 - t) / 2], [t, W - 2 * t, H / 2 - t - z_div - t],
                            mat))
    ov = t / 2 - 0.002
    if k.u(0, 1) < 0.8:
        k.drawer(body, -W / 2 + t, W / 2 - t, -H / 2 + t, z_div, -D / 2, 0.8 * D, 0.012, ov, mat, None)
    lid_x0 = -D / 2 + 0.25 * D
    k.top_hinge_lid(body, lid_x0, D / 2, -W / 2, W / 2, H / 2, 0.02, k.mat("plastic"))
    n_b = int(k.rng.integers(1, 5))
    panel_row(k, body, H / 2, (-D / 2 + lid_x0) / 2, -W / 2, W / 2, ["button"] * n_b, k.mat("plastic"),
               k.mat("black"))


@register("Toaster", "slider button (lever) and hinge knob on the front")
def toaster(k: Kit) -> None:
    W, D, H = k.u(0.25, 0.33), k.u(0.14, 0.2), k.u(0.17, 0.22)
    mat = k.mat(str(k.choice(["metal", "white", "black", "plastic"])))
    slot = k.mat("black")
    body = k.body([k.box([0, 0, 0], [D, W, H], mat)] +
                  [k.box([x, 0, H / 2 + 0.001], [0.02, 0.7 * W, 0.002], slot) for x in (-D / 5, D / 5)])
    k.button(body, np.array([-D / 2, W / 2 - 0.04, H / 4]), -X, Y, (0.03, 0.015, 0.012), k.mat("black"), mat)
    if k.u(0, 1) < 0.8:
        k.knob(body, np.array([-D / 2, W / 2 - 0.04, -H / 4]), -X, Y, 0.015, 0.012, k.mat("black"))


@register("Door", "hinge door in a frame with a line or round handle")
def door(k: Kit) -> None:
    W, H, T = k.u(0.75, 1.0), k.u(1.9, 2.1), 0.1
    fw = k.u(0.05, 0.08)
    mat = k.mat(str(k.choice(["wood", "white"])))
    body = k.body([k.box([0, -W / 2 - fw / 2, 0], [T, fw, H], mat), k.box([0, W / 2 + fw / 2, 0], [T, fw, H], mat),
                   k.box([0, 0, H / 2 + fw / 2], [T, W + 2 * fw, fw], mat)])
    k.front_door(body, -W / 2 - fw / 2, W / 2 + fw / 2, -H / 2, H / 2 + fw / 2, -T / 2, 0.04,
                 str(k.choice(["left", "right"])), k.mat("wood"), handle_style(k), k.mat("metal"))


@register("Laptop", "hinge lid (screen, hinged at the back), slider buttons (keys) on the base")
def laptop(k: Kit) -> None:
    W, D, H = k.u(0.3, 0.38), k.u(0.2, 0.26), k.u(0.015, 0.02)
    mat = k.mat(str(k.choice(["metal", "black", "dark_metal"])))
    body = k.body([k.box([0, 0, 0], [D, W, H], mat)])
    _slab_keys(k, body, -D / 2 + 0.03, D / 2 - 0.03, -W / 2 + 0.03, W / 2 - 0.03, H / 2, 2, int(k.rng.integers(4, 7)),
               0.003)
    ring_top = H / 2 + 0.003 * 0.6 + 0.001 + 0.5 * 0.003 + 0.002
    k.top_hinge_lid(body, -D / 2, D / 2, -W / 2, W / 2, ring_top, 0.01, mat, max_angle=2.0)


@register("Table", "one or two slider drawers under the top, with line or round handles")
def table(k: Kit) -> None:
    W, D, H = k.u(0.8, 1.3), k.u(0.5, 0.8), k.u(0.7, 0.78)
    mat = k.mat(str(k.choice(["wood", "white"])))
    top_t, leg, apron_h, t = 0.03, 0.05, k.u(0.12, 0.16), 0.018
    prims = [k.box([0, 0, H / 2 - top_t / 2], [D, W, top_t], mat)]
    for sx in (-1, 1):
        for sy in (-1, 1):
            prims.append(k.box([sx * (D / 2 - leg / 2 - 0.02), sy * (W / 2 - leg / 2 - 0.02), -top_t / 2],
                               [leg, leg, H - top_t], mat))
    body = k.body(prims)
    ad, aw = D - 0.1, W - 0.14
    cz = H / 2 - top_t - apron_h / 2
    body.prims += k.carcass(np.array([0, 0, cz]), ad, aw, apron_h, t, mat, top=False)
    n = int(k.rng.integers(1, 3))
    edges = np.linspace(-aw / 2 + t, aw / 2 - t, n + 1)
    style = handle_style(k)
    for i in range(n):
        ya, yb = edges[i] + (t / 2 if i else 0), edges[i + 1] - (t / 2 if i < n - 1 else 0)
        if i < n - 1:
            body.prims.append(k.box([t / 2 - t / 2, edges[i + 1], cz], [ad - t, t, apron_h - 2 * t], mat))
        k.drawer(body, ya, yb, cz - apron_h / 2 + t, cz + apron_h / 2 - 0.01, -ad / 2, 0.8 * (ad - t), 0.018, 0.006,
                 mat, style, k.mat("metal"))


@register("TrashCan", "hinge lid (hinged at the back) or slider lid on top")
def trash_can(k: Kit) -> None:
    W, D, H, t = k.u(0.25, 0.4), k.u(0.25, 0.4), k.u(0.35, 0.7), 0.01
    mat = k.mat(str(k.choice(["metal", "plastic", "white", "black"])))
    body = k.body(k.carcass(np.zeros(3), D, W, H, t, mat, top=False))
    if k.u(0, 1) < 0.6:
        k.top_hinge_lid(body, -D / 2, D / 2, -W / 2, W / 2, H / 2, 0.015, mat, max_angle=1.6)
    else:
        from pipeline.geometry.boxes import frame_xy

        c = np.array([0, 0, H / 2 + GAP + 0.01])
        lid = k.obj.add_link(prims=[k.box(c, [D, W, 0.02], mat)], parent=body.name, joint_type="prismatic",
                             joint_origin=c, joint_axis=Z, limit=(0.0, 0.15), gapart="slider_lid",
                             part_R=frame_xy(X, Y))
        k.handle(lid, c + Z * 0.01, Z, Y, "line", 0.6 * W if W < 0.3 else 0.15, k.mat("black"))

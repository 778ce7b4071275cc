"""The registry of procedural category generators and the helpers several of them share."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from pipeline.assets.parts import Kit, X, Y, Z

Generator = Callable[[Kit], None]
GENERATORS: dict[str, Generator] = {}
INVENTORY: dict[str, str] = {}


def register(category: str, inventory: str) -> Callable[[Generator], Generator]:
    def deco(fn: Generator) -> Generator:
        GENERATORS[category] = fn
        INVENTORY[category] = inventory
        return fn

    return deco


def handle_style(k: Kit) -> str:
    return str(k.choice(["line", "line", "round"]))


def panel_row(k: Kit, parent, z_top: float, x_c: float, y0: float, y1: float, kinds: list[str], bmat: str,
              ring: str) -> None:
    """Buttons / knobs in a row on a horizontal surface z = z_top (normal +z) along y at x = x_c."""
    ys = np.linspace(y0, y1, len(kinds) + 2)[1:-1]
    pitch = (y1 - y0) / (len(kinds) + 1)
    for kind, yc in zip(kinds, ys, strict=True):
        p = np.array([x_c, yc, z_top])
        if kind == "knob":
            k.knob(parent, p, Z, X, min(0.4 * pitch, 0.025), k.u(0.01, 0.018), bmat)
        else:
            s = min(0.5 * pitch, 0.02)
            k.button(parent, p, Z, Y, (s, s * k.u(0.6, 1.0), k.u(0.005, 0.009)), bmat, ring)


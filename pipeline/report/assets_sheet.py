"""A contact sheet of generated objects: one SAPIEN render per category, GAPart links tinted by part class.

`render_object_tile(folder)` renders one object folder (GAPartNet format) from the front-left-above, with every
GAPart link's pixels blended towards its class colour; `make_assets_sheet(out_png)` lays one tile per category out
in a labelled grid with a legend of the part-class colours. `make assets-sheet` (`python -m tasks.figures_cli
assets-sheet`) writes `artifacts/figures/assets_sheet.png`. SAPIEN's scene, camera and lights come from
`pipeline.sim.sapien_scene`.
"""

from __future__ import annotations

import logging
import math
import tempfile
import textwrap
import time
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.sim_checks import urdf_path
from pipeline.assets.taxonomy import CATEGORIES, PART_NAMES
from pipeline.sim.sapien_scene import articulation, get_camera, set_ambient, take_pictures, visual_vertices

log = logging.getLogger(__name__)

PART_COLOURS: dict[str, tuple[float, float, float]] = {
    "line_fixed_handle": (0.122, 0.467, 0.706),   # blue
    "round_fixed_handle": (1.000, 0.498, 0.055),  # orange
    "slider_button": (0.173, 0.627, 0.173),       # green
    "hinge_door": (0.839, 0.153, 0.157),          # red
    "slider_drawer": (0.580, 0.404, 0.741),       # purple
    "slider_lid": (0.549, 0.337, 0.294),          # brown
    "hinge_lid": (0.890, 0.467, 0.761),           # pink
    "hinge_knob": (0.737, 0.741, 0.133),          # olive
    "hinge_handle": (0.090, 0.745, 0.812),        # cyan
}
"""Part class name -> RGB in [0, 1] (tab10 without its grey), one per GAPart class."""
assert set(PART_COLOURS) == set(PART_NAMES[1:])

TINT = 0.6
"""Weight of the class colour in a tinted pixel; the rest is the rendered luminance (the shading)."""
FOVY_DEG = 35.0
AMBIENT = 0.4
"""Ambient light level of a tile (the scene's directional lights as they are)."""
CAMERA_OWNER = "assets_sheet"
"""Owner of the tile cameras in the process scene (apart from the render stage's: the sheet moves their planes)."""
ELEVATION_DEG = 35.0
"""Camera height above the object's centre, in degrees."""
AZIMUTH_DEG = 30.0
"""Camera offset from straight in front (world -x) towards world -y, in degrees."""
MARGIN = 1.08
"""Extra distance so the object does not touch the tile border."""
LUMA = np.array([0.299, 0.587, 0.114])
"""RGB weights of the luminance (Rec. 601)."""
DEFAULT_OUT = Path("artifacts/figures/assets_sheet.png")

def _rgb(c: np.ndarray) -> tuple[float, float, float]:
    return float(c[0]), float(c[1]), float(c[2])


def tint(rgb: np.ndarray, colour: Sequence[float]) -> np.ndarray:
    """Blend float RGB pixels (..., 3) in [0, 1] towards `colour`: TINT * colour + (1 - TINT) * luminance."""
    lum = rgb @ LUMA
    return TINT * np.asarray(colour, dtype=np.float64) + (1.0 - TINT) * lum[..., None]


def camera_pose(points: np.ndarray) -> tuple[np.ndarray, float]:
    """A SAPIEN camera pose (4,4; x forward, y left, z up) looking at the centre of `points` (N,3) from the
    front-left-above, at the smallest distance whose view (FOVY_DEG, square) holds every point; and that distance."""
    lo, hi = points.min(0), points.max(0)
    centre = (lo + hi) / 2
    el, az = math.radians(ELEVATION_DEG), math.radians(AZIMUTH_DEG)
    towards_cam = np.array([-math.cos(el) * math.cos(az), -math.cos(el) * math.sin(az), math.sin(el)])
    fwd = -towards_cam
    left = np.cross([0.0, 0.0, 1.0], fwd)
    left /= np.linalg.norm(left)
    up = np.cross(fwd, left)
    rel = points - centre
    depth = rel @ fwd  # along the view direction, from the centre
    half = math.tan(math.radians(FOVY_DEG) / 2)
    lateral = np.maximum(np.abs(rel @ left), np.abs(rel @ up))
    # a point at depth f and lateral offset a is inside the view when a / (d + f) <= tan(half fov)
    dist = float(np.max(lateral / half - depth)) * MARGIN
    radius = float(np.linalg.norm(rel, axis=1).max())
    dist = max(dist, radius * 1.05, 1e-3)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = fwd, left, up
    T[:3, 3] = centre + dist * towards_cam
    return T, dist


def render_object_tile(folder: Path, size: int = 256, grey_others: bool = False) -> np.ndarray:
    """Render the object in `folder` at rest: (size, size, 3) uint8 RGB on white, with each GAPart link's pixels
    tinted by its class colour (PART_COLOURS, via `tint`) and other object pixels as rendered (or, with
    `grey_others`, as their grey luminance, so that material colours cannot be mistaken for class colours)."""
    folder = Path(folder)
    info = read_object(folder)
    part_of = {p.link: p.cls for p in info.parts}
    with articulation(urdf_path(folder)) as art:
        # setting qpos also computes the link poses; before it every link sits at the identity
        art.set_qpos(np.zeros(art.dof, dtype=np.float32))
        pts = visual_vertices(art)
        T, dist = camera_pose(pts)
        radius = float(np.linalg.norm(pts - (pts.min(0) + pts.max(0)) / 2, axis=1).max())
        cam = get_camera(size, size, FOVY_DEG, owner=CAMERA_OWNER)
        cam.near = max(1e-3, (dist - radius) * 0.5)
        cam.far = dist + radius * 2 + 1.0
        set_ambient(AMBIENT)
        pics = take_pictures(cam, T, ("Color", "Segmentation"))
        rgb = pics["Color"].astype(np.float64)[..., :3]
        seg = pics["Segmentation"][..., 1]
        ids = {lk.entity.per_scene_id: lk.name for lk in art.links}
    out = np.ones((size, size, 3), dtype=np.float64)
    ours = np.isin(seg, np.fromiter(ids, dtype=np.int64))
    out[ours] = np.clip(rgb[ours], 0.0, 1.0)
    if grey_others:
        out[ours] = (out[ours] @ LUMA)[:, None]
    for eid, name in ids.items():
        cls = part_of.get(name)
        if cls is None:
            continue
        m = seg == eid
        if m.any():
            out[m] = tint(np.clip(rgb[m], 0.0, 1.0), PART_COLOURS[cls])
    if not ours.any():
        log.warning("%s: the render shows no pixel of the object", folder)
    return np.round(out * 255).astype(np.uint8)


def _label(folder: Path) -> tuple[str, str]:
    """(category, wrapped list of the part classes present, with counts)."""
    info = read_object(folder)
    counts = Counter(p.cls for p in info.parts)
    names = [f"{c} x{counts[c]}" if counts[c] > 1 else c for c in PART_NAMES[1:] if c in counts]
    return info.category, "\n".join(textwrap.wrap(", ".join(names), 34))


def _sheet(out_png: Path, folders: Sequence[Path], size: int, cols: int, grey_others: bool) -> tuple[Path, list[str]]:
    """Render and lay out the tiles; returns the PNG path and the folders that failed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    n = len(folders)
    cols = max(1, min(cols, n))
    rows = max(1, math.ceil(n / cols))
    tile_in = size / 100
    fig, axes = plt.subplots(rows, cols, figsize=(cols * (tile_in + 0.3), rows * (tile_in + 0.9) + 0.9),
                             dpi=100, squeeze=False)
    failed: list[str] = []
    for k, ax in enumerate(axes.flat):
        ax.set_xticks([])
        ax.set_yticks([])
        if k >= n:
            ax.axis("off")
            continue
        folder = Path(folders[k])
        t0 = time.perf_counter()
        try:
            tile = render_object_tile(folder, size, grey_others)
            title, parts = _label(folder)
        except Exception as exc:  # one broken object should not cost the whole sheet
            log.exception("could not render %s", folder)
            failed.append(str(folder))
            tile = np.full((size, size, 3), 255, dtype=np.uint8)
            title, parts = folder.name, "\n".join(textwrap.wrap(f"FAILED: {exc}", 34))
        log.info("tile %d/%d %s: %.2f s", k + 1, n, title, time.perf_counter() - t0)
        ax.imshow(tile, interpolation="nearest")
        ax.set_title(title, fontsize=10, fontweight="bold", color="red" if str(folder) in failed else "black")
        ax.set_xlabel(parts, fontsize=7, linespacing=1.1)
        for sp in ax.spines.values():
            sp.set_color("0.8")
    handles = [Patch(facecolor=_rgb(tint(np.ones(3) * 0.8, c)), edgecolor="0.3", label=name)
               for name, c in PART_COLOURS.items()]
    fig.legend(handles=handles, loc="lower center", ncol=min(len(handles), max(3, cols)), fontsize=8,
               frameon=False, bbox_to_anchor=(0.5, 0.0))
    fig.tight_layout(rect=(0, 0.9 / fig.get_figheight(), 1, 1))  # the bottom 0.9 inch holds the legend
    out_png = Path(out_png)
    out_png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out_png, facecolor="white")
    plt.close(fig)
    return out_png, failed


def make_assets_sheet(out_png: Path, folders: Sequence[Path] | None = None, size: int = 256, seed: int = 0,
                      cols: int = 6, grey_others: bool = False) -> Path:
    """Write a PNG grid of object tiles (`render_object_tile`), each labelled with its category and the part
    classes present, plus a legend of the part-class colours. With `folders` None, one object per category is
    generated into a temporary directory (category i from seed `seed + i`); `grey_others` as in
    `render_object_tile`. Returns `out_png`."""
    t0 = time.perf_counter()
    if folders is not None:
        path, failed = _sheet(Path(out_png), [Path(f) for f in folders], size, cols, grey_others)
    else:
        with tempfile.TemporaryDirectory(prefix="assets_sheet_") as tmp:
            made = [write_generated(cat, f"{cat}-sheet", seed + i, Path(tmp) / cat) for i, cat in enumerate(CATEGORIES)]
            path, failed = _sheet(Path(out_png), made, size, cols, grey_others)
    if failed:
        log.error("%d object(s) failed to render: %s", len(failed), ", ".join(failed))
    log.info("wrote %s (%.1f s)", path, time.perf_counter() - t0)
    return path

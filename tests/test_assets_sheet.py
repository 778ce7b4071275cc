"""The assets contact sheet: tiles render the object framed on white with GAPart links tinted by class colour,
and the sheet is a readable PNG."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.report.assets_sheet import (
    FOVY_DEG,
    PART_COLOURS,
    TINT,
    camera_pose,
    make_assets_sheet,
    render_object_tile,
    tint,
)

CATS = ("Microwave", "StorageFurniture", "Bucket")
SIZE = 160


@pytest.fixture(scope="module")
def folders(tmp_path_factory: pytest.TempPathFactory) -> list[Path]:
    root = tmp_path_factory.mktemp("sheet_objects")
    return [write_generated(cat, f"{cat}-t", i, root / cat) for i, cat in enumerate(CATS)]


@pytest.fixture(scope="module")
def tiles(folders: list[Path]) -> list[np.ndarray]:
    return [render_object_tile(f, SIZE) for f in folders]


def class_mask(tile: np.ndarray, colour: tuple[float, float, float], tol: float = 3 / 255) -> np.ndarray:
    """Pixels that are `tint(shading, colour)` for some grey shading in [0, 1]: removing TINT * colour leaves a
    grey in [0, 1 - TINT]."""
    rest = tile.astype(np.float64) / 255 - TINT * np.asarray(colour)
    grey = rest.max(-1) - rest.min(-1) <= tol
    return grey & (rest.min(-1) >= -tol) & (rest.max(-1) <= 1 - TINT + tol)


def test_tint_is_a_blend_towards_the_class_colour() -> None:
    c = PART_COLOURS["hinge_door"]
    np.testing.assert_allclose(tint(np.ones(3), c), TINT * np.asarray(c) + (1 - TINT))
    np.testing.assert_allclose(tint(np.zeros(3), c), TINT * np.asarray(c))
    assert len(PART_COLOURS) == 9 and len(set(PART_COLOURS.values())) == 9


def test_camera_pose_frames_the_points_from_front_left_above() -> None:
    rng = np.random.default_rng(0)
    for scale in (0.05, 0.5, 2.0):
        pts = (rng.random((500, 3)) - 0.5) * scale * np.array([0.3, 1.0, 2.0]) + 0.01
        T, dist = camera_pose(pts)
        R, eye = T[:3, :3], T[:3, 3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert np.linalg.det(R) == pytest.approx(1.0)
        centre = (pts.min(0) + pts.max(0)) / 2
        assert eye[0] < centre[0] and eye[2] > centre[2]  # in front (fronts face -x) and above
        looking_down = math.degrees(math.asin(-R[2, 0]))  # R[:, 0] is the view direction
        assert 25 < looking_down < 45
        cam = (pts - eye) @ R  # camera coordinates: x forward, y left, z up
        assert (cam[:, 0] > 0).all()
        half = math.tan(math.radians(FOVY_DEG) / 2)
        ratio = np.abs(cam[:, 1:]) / cam[:, :1]
        assert ratio.max() <= half + 1e-9  # nothing outside the view
        assert ratio.max() > 0.7 * half  # and the object is not a speck in the middle
        assert 0.5 * scale < dist < 20 * scale


def test_tile_shape_background_and_framing(tiles: list[np.ndarray]) -> None:
    for cat, tile in zip(CATS, tiles, strict=True):
        assert tile.shape == (SIZE, SIZE, 3) and tile.dtype == np.uint8, cat
        white = (tile == 255).all(-1)
        for corner in (white[0, 0], white[0, -1], white[-1, 0], white[-1, -1]):
            assert corner, f"{cat}: the corners should be background"
        fill = 1 - white.mean()
        assert 0.1 < fill < 0.9, f"{cat}: the object covers {fill:.0%} of the tile"
        rows, cols = np.nonzero(~white)
        # framed: the object reaches near the border on at least one axis but is not cut off everywhere
        span = max(rows.max() - rows.min(), cols.max() - cols.min()) + 1
        assert span > 0.6 * SIZE, f"{cat}: the object spans only {span} px"


def test_tile_tints_parts_by_class(folders: list[Path], tiles: list[np.ndarray]) -> None:
    for folder, tile in zip(folders, tiles, strict=True):
        info = read_object(folder)
        present = {p.cls for p in info.parts}
        obj_px = int((~(tile == 255).all(-1)).sum())
        biggest = max(info.parts, key=lambda p: float(np.prod(p.size)))
        n_big = int(class_mask(tile, PART_COLOURS[biggest.cls]).sum())
        assert n_big > 0.02 * obj_px, f"{info.category}: {biggest.cls} tint on only {n_big} of {obj_px} px"
        for cls, colour in PART_COLOURS.items():
            if cls not in present:
                n = int(class_mask(tile, colour).sum())
                assert n < 0.005 * obj_px, f"{info.category}: {n} px look like {cls}, which it does not have"


def test_grey_others_leaves_colour_only_on_parts(folders: list[Path]) -> None:
    tile = render_object_tile(folders[2], SIZE, grey_others=True).astype(int)  # Bucket: one hinge_handle
    coloured = tile.max(-1) - tile.min(-1) > 3
    handle = class_mask(tile.astype(np.uint8), PART_COLOURS["hinge_handle"])
    assert handle.sum() > 20
    assert (coloured <= handle).all(), "only the tinted part may carry colour"


def test_make_assets_sheet_writes_a_readable_png(folders: list[Path], tmp_path: Path) -> None:
    from PIL import Image

    out = make_assets_sheet(tmp_path / "figs" / "sheet.png", folders=folders, size=SIZE)
    assert out == tmp_path / "figs" / "sheet.png" and out.is_file()
    with Image.open(out) as im:
        im.load()
        w, h = im.size
        arr = np.asarray(im.convert("RGB"))
    assert w >= len(folders) * SIZE and SIZE <= h <= 4 * SIZE
    assert arr.std() > 10  # not a blank page
    # the tiles are pasted at full resolution: the biggest part colour of the microwave tile is in the sheet
    assert class_mask(arr, PART_COLOURS["hinge_door"]).sum() > 100


def test_main_writes_the_full_sheet(tmp_path: Path) -> None:
    from PIL import Image

    from tasks.figures_cli import main

    out = tmp_path / "all.png"
    assert main(["assets-sheet", "--out", str(out), "--size", "64", "--seed", "3"]) == 0
    with Image.open(out) as im:
        w, h = im.size
    assert w >= 6 * 64 and h >= 4 * 64


def test_tile_leaves_the_scene_as_it_found_it(folders: list[Path], tiles: list[np.ndarray]) -> None:
    """The tile removes its object again, and another user's ambient light (the render sets its own per view)
    does not change the tile."""
    from pipeline.sim.sapien_scene import get_scene, set_ambient

    before = len(get_scene().entities)
    set_ambient(0.05)
    again = render_object_tile(folders[0], SIZE)
    assert len(get_scene().entities) == before
    np.testing.assert_array_equal(again, tiles[0])

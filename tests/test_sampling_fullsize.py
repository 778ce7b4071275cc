"""The sampling contract at full size: a real 800x800 SAPIEN view, 20 000 points, the fast FPS path only."""

from __future__ import annotations

import importlib
import logging

import fpsample
import numpy as np
import pytest

from pipeline.assets.generate import write_generated
from pipeline.geometry.camera import backproject
from pipeline.geometry.sampling import sample_view
from pipeline.render.object_views import RenderSpec, render_object

SIZE, N_POINTS, FOV = 800, 20000, 35.0
"""the quick and paper profiles' image size, points per view and field of view"""


def _no_fallback(*args: object, **kwargs: object) -> None:
    raise AssertionError("fps fell back to fpsample's vanilla FPS (the start-index mapping failed)")


@pytest.fixture(scope="module")
def view(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    folder = write_generated("StorageFurniture", "full", 2, tmp_path_factory.mktemp("full") / "full")
    arrays, meta = render_object(RenderSpec("full", "StorageFurniture", str(folder), 1, SIZE, FOV, 7))
    assert meta["n_views"] == 1, meta["skipped_views"]
    return {k: arrays[k][0] for k in ("depth", "K", "rgb", "link_seg")}


def test_full_size_view_starts_at_first_foreground_pixel_on_the_fast_path(
        view: dict[str, np.ndarray], monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setattr(fpsample, "fps_sampling", _no_fallback)
    depth, K, rgb, seg = view["depth"], view["K"], view["rgb"], view["link_seg"]
    assert depth.shape == (SIZE, SIZE)
    fg = (seg >= 0) & (depth > 0)
    assert fg.sum() > 2 * N_POINTS, "the view must have far more foreground pixels than points"
    with caplog.at_level(logging.WARNING, logger="pipeline.geometry.fps"):
        s = sample_view(depth, K, rgb, seg, N_POINTS)
    assert not [r for r in caplog.records if r.name == "pipeline.geometry.fps"], "fps logged a fallback"
    rows, cols = np.nonzero(fg)
    assert tuple(s["pixel"][0]) == (rows[0], cols[0]), "the first point is the first foreground pixel (raster)"
    pix = s["pixel"]
    assert len(np.unique(pix[:, 0] * SIZE + pix[:, 1])) == N_POINTS, "no duplicated pixel"
    assert fg[pix[:, 0], pix[:, 1]].all()
    np.testing.assert_array_equal(s["xyz"], backproject(depth, K)[pix[:, 0], pix[:, 1]].astype(np.float32))
    np.testing.assert_array_equal(s["link"], seg[pix[:, 0], pix[:, 1]])
    np.testing.assert_array_equal(s["rgb"], rgb[pix[:, 0], pix[:, 1]])


def test_full_size_view_with_another_start(view: dict[str, np.ndarray], monkeypatch: pytest.MonkeyPatch) -> None:
    """`start` counts foreground pixels in raster order (a start deep inside the tree, not position 0)."""
    monkeypatch.setattr(fpsample, "fps_sampling", _no_fallback)
    depth, K, rgb, seg = view["depth"], view["K"], view["rgb"], view["link_seg"]
    rows, cols = np.nonzero((seg >= 0) & (depth > 0))
    k = len(rows) // 2 + 123
    s = sample_view(depth, K, rgb, seg, 2000, start=k)
    assert tuple(s["pixel"][0]) == (rows[k], cols[k])


def test_fallback_is_detected(monkeypatch: pytest.MonkeyPatch,
                              caplog: pytest.LogCaptureFixture) -> None:
    """The safety net itself: a broken start mapping takes the fallback, which warns (the tests above fail on it)."""
    fps_mod = importlib.import_module("pipeline.geometry.fps")  # the module (the package exports a function `fps`)
    pts = np.random.default_rng(0).random((5000, 3)).astype(np.float32)
    monkeypatch.setattr(fps_mod, "tree_order", lambda p, h: np.arange(len(p)))  # as if the mapping were removed
    with caplog.at_level(logging.WARNING, logger="pipeline.geometry.fps"):
        out = fps_mod.fps(pts, 50, start=4321)
    assert out[0] == 4321
    assert any("vanilla FPS" in r.getMessage() for r in caplog.records)

"""Closed views (issue 22's perception misses): the manipulation episodes start with doors and drawers closed, so
Render puts a `closed_view_fraction` of its views at every joint's modelled, closed position; the other views are
the views a render without closed ones would draw."""

from __future__ import annotations

from pathlib import Path

import luigi
import numpy as np
import pytest

from pipeline.assets.generate import write_generated
from pipeline.render.object_block import render_block
from pipeline.render.object_views import RenderSpec, render_object
from pipeline.render.views import rest_qpos
from schemas.profile import get_profile
from tasks import GenerateAssets, Render


def test_rest_qpos_is_zero_clipped_into_the_limits() -> None:
    limits = np.array([[0.0, 1.5], [-1.2, 0.0], [0.2, 0.9], [-np.inf, np.inf]])
    assert np.array_equal(rest_qpos(limits), [0.0, 0.0, 0.2, 0.0])


@pytest.fixture(scope="module")
def cabinet(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_generated("StorageFurniture", "c0", 11, tmp_path_factory.mktemp("closed") / "c0")


def test_closed_views_are_at_rest_and_the_others_are_unchanged(cabinet: Path) -> None:
    """Six views at fractions 0, 0.5 and 1 with one seed: at 1 every view is at `rest_qpos`; at 0.5 some are, the
    others are the fraction-0 render's views (joints and camera), and the closed ones keep its camera direction
    (the distance frames the object as posed). The closed draw has its own random stream: drawing it from the
    views' stream would move every later view."""
    spec = RenderSpec("c0", "StorageFurniture", str(cabinet), 6, 64, 35.0, 5)
    base, meta = render_object(spec)
    rest = rest_qpos(np.asarray(meta["joint_limits"]))
    assert meta["n_views"] == 6 and not np.any(np.all(np.isclose(base["qpos"], rest, atol=1e-6), axis=1))
    closed, _ = render_object(RenderSpec(**{**spec.__dict__, "closed_fraction": 1.0}))
    assert np.allclose(closed["qpos"], rest, atol=1e-6)
    half, _ = render_object(RenderSpec(**{**spec.__dict__, "closed_fraction": 0.5}))
    at_rest = np.all(np.isclose(half["qpos"], rest, atol=1e-6), axis=1)
    assert 0 < at_rest.sum() < 6, at_rest  # this seed draws both kinds
    assert np.allclose(half["cam2world"][~at_rest], base["cam2world"][~at_rest])
    assert np.allclose(half["qpos"][~at_rest], base["qpos"][~at_rest])
    assert np.allclose(half["cam2world"][at_rest, :3, :3], base["cam2world"][at_rest, :3, :3])
    arrays, _ = render_block(str(cabinet), "c0", "StorageFurniture", 2, 64, 35.0, 5, closed_fraction=1.0)
    assert np.allclose(arrays["qpos"], rest, atol=1e-6)  # the stage's per-object function passes it on


def test_render_passes_the_profiles_closed_fraction(store_root: Path) -> None:
    assert luigi.build([GenerateAssets(profile="smoke")], local_scheduler=True, log_level="WARNING")
    assets = GenerateAssets(profile="smoke").output().open()
    for name, want in (("quick", 1 / 3), ("paper", 0.0), ("smoke", 0.0)):
        assert get_profile(name).closed_view_fraction == want
        items = Render(profile=name).items({"assets": assets})
        assert items and all(it.args["closed_fraction"] == want for it in items), name

"""The data half on the smoke profile: Render -> SamplePoints -> Annotate on real SAPIEN renders and real stores."""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import luigi
import numpy as np
import pytest
from shared_fixtures import copy_root

import stores
from pipeline.geometry.boxes import points_in_box
from pipeline.geometry.camera import backproject, intrinsics
from pipeline.geometry.npcs import npcs_to_points
from pipeline.render.views import AMBIENT_BASE, BACKGROUND_RGB
from schemas import get_profile
from tasks import Annotate, MakeDataset


@pytest.fixture(scope="module")
def root(smoke_data: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Path]:
    """A copy of the session's smoke data half (`MakeDataset`), the default store root while the module runs."""
    r = copy_root(smoke_data, tmp_path_factory.mktemp("dataset") / "stores")
    old = os.environ.get("DISCO_STORE_ROOT")
    os.environ["DISCO_STORE_ROOT"] = str(r)
    yield r
    if old is None:
        os.environ.pop("DISCO_STORE_ROOT", None)
    else:
        os.environ["DISCO_STORE_ROOT"] = old


def test_render_store(root: Path) -> None:
    r = stores.open("render", root=root)
    p = get_profile("smoke")
    V = r["rgb"].shape[0]
    assert r["rgb"].shape == (V, p.image_size, p.image_size, 3) and r["rgb"].dtype == np.uint8
    assert V == len(r.read("object_id")) * p.views_per_object - sum("/" in s.key for s in r.meta.skipped)
    depth, seg = r.read("depth"), r.read("link_seg")
    assert np.array_equal(depth > 0, seg >= 0), "foreground = rendered link = positive depth"
    np.testing.assert_allclose(r.read("K")[0], intrinsics(p.image_size, p.image_size, p.fov_deg))
    T = r.read("cam2world")
    np.testing.assert_allclose(T[:, :3, :3] @ np.transpose(T[:, :3, :3], (0, 2, 1)), np.broadcast_to(np.eye(3),
                               (V, 3, 3)), atol=1e-9)
    # the camera looks at the object from its front (-x side), from above
    fwd = T[:, :3, 2]
    assert (fwd[:, 2] < 0).all(), "cameras look down at the object"
    cats = r.read("category")[r.read("view_object")]
    front = cats != "Camera"
    assert (fwd[front, 0] > 0).all(), "cameras sit on the -x side (in front) and look towards +x"
    # joint positions lie within their limits, and differ between views
    q, lim, vo = r.read("qpos"), r.read("joint_limits"), r.read("view_object")
    lo, hi = lim[vo, :, 0], lim[vo, :, 1]
    ok = np.isnan(q) | ((q >= lo - 1e-5) & (q <= hi + 1e-5))
    assert ok.all()
    amb = r.read("ambient")
    assert amb.min() >= 0.1 * AMBIENT_BASE - 1e-6 and amb.max() <= 0.9 * AMBIENT_BASE + 1e-6 and np.ptp(amb) > 0.05
    assert AMBIENT_BASE == 0.5, "the reference's ambient level before dimming"
    bg = r["depth"][0] == 0
    assert np.all(r["rgb"][0][bg] == BACKGROUND_RGB), "one fixed background colour, whatever the light"


def test_points_store(root: Path) -> None:
    pts, r = stores.open("points", root=root), stores.open("render", root=root)
    n = get_profile("smoke").n_points
    V = pts["xyz"].shape[0]
    assert pts["xyz"].shape == (V, n, 3) and V > 0
    rv = pts.read("render_view")
    for v in range(0, V, max(1, V // 8)):
        depth, seg, K = r["depth"][rv[v]], r["link_seg"][rv[v]], r["K"][rv[v]]
        pix = pts["pixel"][v]
        full = backproject(depth, K)
        np.testing.assert_allclose(pts["xyz"][v], full[pix[:, 0], pix[:, 1]], atol=1e-6)
        assert np.array_equal(pts["link"][v], seg[pix[:, 0], pix[:, 1]])
        assert np.array_equal(pts["rgb"][v], r["rgb"][rv[v]][pix[:, 0], pix[:, 1]])
        assert len(np.unique(pix, axis=0)) == n, "no duplicated points"
        c, rad = pts["center"][v], pts["radius"][v]
        xyz = pts["xyz"][v]
        np.testing.assert_allclose(c, (xyz.min(0) + xyz.max(0)) / 2, atol=1e-6)
        assert abs(np.linalg.norm(xyz - c, axis=1).max() - rad) < 1e-6


def test_annotate_store(root: Path) -> None:
    a, pts = stores.open("annotate", root=root), stores.open("points", root=root)
    sem, ins, coords, xyz = a.read("sem"), a.read("ins"), a.read("npcs"), pts.read("xyz")
    assert sem.shape == ins.shape == xyz.shape[:2]
    assert np.array_equal(sem == 0, ins == -100)
    has_part = a.read("view_has_part")
    assert has_part.dtype == bool and np.array_equal(has_part, (ins >= 0).any(1)), "the flag says what the labels say"
    assert a.stage_meta["n_views_without_part"] == int((~has_part).sum())
    assert np.abs(coords).max() <= 0.5 + 1e-6, "every NPCS value within ±0.5"
    iv, ii, cls = a.read("inst_view"), a.read("inst_index"), a.read("inst_class")
    R, t, S = a.read("inst_R"), a.read("inst_t"), a.read("inst_size")
    assert set(np.unique(cls)) <= set(range(1, 10)) and len(iv) > 0
    for k in range(len(iv)):
        m = ins[iv[k]] == ii[k]
        assert m.any() and (sem[iv[k]][m] == cls[k]).all()
        inside = points_in_box(xyz[iv[k]][m], R[k], t[k], S[k], tol=1e-3).mean()
        assert inside >= 0.99, f"instance {k}: only {inside:.3f} of its points inside its posed box"
        np.testing.assert_allclose(npcs_to_points(coords[iv[k]][m], R[k], t[k], S[k]), xyz[iv[k]][m], atol=1e-5)
    jt = a.read("inst_joint_type")
    revolute = np.isin(jt, ["revolute", "continuous"])
    axis = a.read("inst_joint_axis")
    assert np.allclose(np.linalg.norm(axis[jt != "fixed"], axis=1), 1, atol=1e-6)
    assert revolute.any() and (jt == "prismatic").any() and (jt == "fixed").any()
    rng = a.read("inst_joint_range")
    q = a.read("inst_qpos")
    movable = jt != "fixed"
    assert ((q[movable] >= rng[movable, 0] - 1e-5) & (q[movable] <= rng[movable, 1] + 1e-5)).all()


def test_second_run_is_cached(root: Path) -> None:
    task = Annotate(profile="smoke")
    assert task.complete()
    assert luigi.build([MakeDataset(profile="smoke")], local_scheduler=True, log_level="WARNING")
    assert stores.open("annotate", root=root).fingerprint == task.fingerprint


def test_view_figure(root: Path, tmp_path: Path) -> None:
    from tasks.figures_cli import save_view_figure

    d = stores.view_data(3, root=root)
    assert d["xyz"].shape[1] == 3 and d["rgb"].ndim == 3 and len(d["inst_class"]) == len(d["inst_bbox"])
    out = save_view_figure(3, tmp_path / "v.png", root=str(root))
    import PIL.Image

    img = np.asarray(PIL.Image.open(out))
    assert img.shape[0] > 400 and img.shape[1] > 800 and img.std() > 5
    with pytest.raises(IndexError):
        stores.view_data(10**6, root=root)

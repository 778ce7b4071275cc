"""Render under faults: killed mid-way and resumed (same bytes), and an object SAPIEN cannot load (skipped)."""

from __future__ import annotations

import os
from pathlib import Path

import luigi
import numpy as np
import pytest
from store_helpers import chunk_checksums, kill_luigi_when

import stores
from pipeline.assets.generate import write_generated
from tasks import Annotate, Render


def test_killed_render_resumes_with_the_same_bytes(tmp_path: Path) -> None:
    killed_root, clean_root = tmp_path / "killed", tmp_path / "clean"
    env = dict(os.environ, DISCO_STORE_ROOT=str(killed_root), DISCO_DASK_MODE="sync", DISCO_NO_LOG_FILE="1")
    kill_luigi_when(["Render", "--profile", "smoke"], env,
                    lambda: len(list((killed_root / "render").glob("*.work/*.done.json"))) >= 8, 240,
                    "render made no progress")
    assert not list((killed_root / "render").glob("*.zarr")), "no store under the final name after the kill"
    kept = len(list((killed_root / "render").glob("*.work/*.done.json")))
    assert kept >= 8
    resumed = Render(profile="smoke", store_root=str(killed_root))
    assert luigi.build([resumed], local_scheduler=True, log_level="WARNING")
    assert (resumed.reused, resumed.computed) == (kept, 36 - kept), "the resume reuses exactly the kept objects"
    assert luigi.build([Render(profile="smoke", store_root=str(clean_root))], local_scheduler=True,
                       log_level="WARNING")
    a = stores.open_store("render", root=killed_root)
    b = stores.open_store("render", root=clean_root)
    assert a.fingerprint == b.fingerprint
    assert chunk_checksums(a) == chunk_checksums(b), "the resumed store has the clean run's bytes"
    assert not list((killed_root / "render").glob("*.tmp-*")), "the killed run's temporary was cleaned"


def test_object_sapien_cannot_load_is_skipped(tmp_path: Path, store_root: Path) -> None:
    tree = tmp_path / "tree"
    for i, cat in enumerate(("Microwave", "Bucket", "Box")):
        write_generated(cat, f"{100 + i}", i, tree / f"{100 + i}")
    write_generated("Safe", "103", 3, tree / "103")
    urdf = tree / "103" / "mobility_annotation_gapartnet.urdf"
    text = urdf.read_text()
    first_limit = text.index("<limit")
    urdf.write_text(text[:first_limit] + text[text.index("/>", first_limit) + 2:])  # a revolute joint without limits
    assert luigi.build([Annotate(profile="smoke", assets_root=str(tree))], local_scheduler=True,
                       log_level="WARNING")
    r = stores.open("render")
    skipped = {s.key: s.reason for s in r.meta.skipped}
    assert "103" in skipped and "SAPIEN could not load" in skipped["103"]
    assert sorted(r.read("object_id")) == ["100", "101", "102"]
    a = stores.open("annotate")
    assert "103" in {s.key for s in a.meta.skipped}, "downstream stores carry the upstream skip and its reason"
    assert a["sem"].shape[0] == r["rgb"].shape[0] - sum("/" in k for k in skipped)
    assert np.isin(a.read("inst_class"), np.arange(1, 10)).all()


@pytest.mark.timeout(180)
def test_rendering_goes_on_after_an_unreadable_mesh(tmp_path: Path) -> None:
    """SAPIEN fails inside a picture on a mesh it cannot read; the next object, same camera size, still renders
    (without the fix the process waited forever in take_picture)."""
    from pipeline.render.object_views import RenderError, RenderSpec, render_object

    bad = write_generated("Microwave", "bad", 1, tmp_path / "bad")
    (bad / "textured_objs" / "link_0.obj").write_text("v 0 0 0\n")
    good = write_generated("Bucket", "good", 2, tmp_path / "good")
    with pytest.raises(RenderError, match="could not render"):
        render_object(RenderSpec("bad", "Microwave", str(bad), 1, 96, 35.0, 0))
    arrays, _ = render_object(RenderSpec("good", "Bucket", str(good), 2, 96, 35.0, 0))
    assert (arrays["link_seg"] >= 0).any()

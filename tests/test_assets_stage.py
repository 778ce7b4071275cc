"""The `assets` store: GenerateAssets on the smoke profile, and ImportGAPartNet with bad input."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import luigi
import numpy as np
import pytest

import stores
from pipeline.assets.generate import write_generated
from pipeline.assets.model import box_pose
from pipeline.assets.taxonomy import CATEGORIES, SEEN_CATEGORIES
from tasks import GenerateAssets, ImportGAPartNet, RunBenchmark


def test_generate_assets_smoke(store_root: Path) -> None:
    assert luigi.build([GenerateAssets(profile="smoke")], local_scheduler=True, log_level="WARNING")
    s = stores.open("assets")
    cats = list(s.read("category"))
    assert set(cats) == set(CATEGORIES)
    split = np.array(s.read("split"))
    assert set(split[[c in SEEN_CATEGORIES for c in cats]]) == {"train", "intra_test"}
    assert set(split[[c not in SEEN_CATEGORIES for c in cats]]) == {"outer_test"}
    paths = [Path(p) for p in s.read("path")]
    assert all((p / "mobility_annotation_gapartnet.urdf").is_file() for p in paths)
    assert all(p.parent.name.endswith(".objects") and p.parent.parent == store_root / "assets" for p in paths)
    bbox = s.read("part_bbox")
    assert bbox.shape[1:] == (8, 3) and set(np.unique(s.read("part_class"))) == set(range(1, 10))
    R, t, S = box_pose(bbox[0])
    assert np.allclose(R.T @ R, np.eye(3), atol=1e-6)
    assert s.stage_meta is not None and s.stage_meta["source"] == "procedural"
    # the root of the DAG depends on this very store
    assert RunBenchmark(profile="smoke").requires()["assets"].fingerprint == s.fingerprint
    assert GenerateAssets(profile="smoke").complete()


def _make_tree(root: Path) -> Path:
    tree = root / "gapartnet"
    for i, cat in enumerate(("StorageFurniture", "Microwave", "Oven", "Bucket", "Safe", "Box", "Keyboard")):
        write_generated(cat, f"{1000 + i}", i, tree / f"{1000 + i}")
    return tree


def _break(tree: Path) -> dict[str, str]:
    """Break five objects in five ways; return object -> expected reason fragment."""
    (tree / "1000" / "mobility_annotation_gapartnet.urdf").write_text("<robot><link name='base'>")
    next((tree / "1001" / "textured_objs").glob("link_1.obj")).unlink()
    ann = json.loads((tree / "1002" / "link_annotation_gapartnet.json").read_text())
    next(a for a in ann if a["is_gapart"])["link_name"] = "link_99"
    (tree / "1002" / "link_annotation_gapartnet.json").write_text(json.dumps(ann))
    ann = json.loads((tree / "1003" / "link_annotation_gapartnet.json").read_text())
    next(a for a in ann if a["is_gapart"])["bbox"] = [[0, 0, 0]] * 7
    (tree / "1003" / "link_annotation_gapartnet.json").write_text(json.dumps(ann))
    ann = json.loads((tree / "1004" / "link_annotation_gapartnet.json").read_text())
    for a in ann:
        a.update(is_gapart=False, category="", bbox=[])
    (tree / "1004" / "link_annotation_gapartnet.json").write_text(json.dumps(ann))
    return {"1000": "malformed URDF", "1001": "missing mesh textured_objs/link_1.obj", "1002": "link_99",
            "1003": "shape (7, 3)", "1004": "no GAParts"}


def test_import_skips_bad_objects_with_reasons(tmp_path: Path, store_root: Path) -> None:
    tree = _make_tree(tmp_path)
    expected = _break(tree)
    # a degenerate box too
    ann = json.loads((tree / "1005" / "link_annotation_gapartnet.json").read_text())
    part = next(a for a in ann if a["is_gapart"])
    part["bbox"] = [part["bbox"][0]] * 8
    (tree / "1005" / "link_annotation_gapartnet.json").write_text(json.dumps(ann))
    expected["1005"] = "degenerate"
    assert luigi.build([ImportGAPartNet(root_dir=str(tree), profile="smoke")], local_scheduler=True,
                       log_level="WARNING")
    s = stores.open("assets")
    skipped = {sk.key: sk.reason for sk in s.meta.skipped}
    assert set(skipped) == set(expected)
    for key, fragment in expected.items():
        assert fragment in skipped[key], (key, skipped[key])
    assert list(s.read("object_id")) == ["1006"]
    assert list(s.read("category")) == ["Keyboard"]
    assert Path(s.read("path")[0]) == (tree / "1006").resolve()


def test_import_fingerprint_follows_the_tree(tmp_path: Path, store_root: Path) -> None:
    tree = _make_tree(tmp_path)
    a = ImportGAPartNet(root_dir=str(tree), profile="smoke").fingerprint
    shutil.rmtree(tree / "1003")
    assert ImportGAPartNet(root_dir=str(tree), profile="smoke").fingerprint != a


def test_import_bad_root(tmp_path: Path, store_root: Path) -> None:
    (tmp_path / "empty").mkdir()
    task = ImportGAPartNet(root_dir=str(tmp_path / "empty"), profile="smoke")
    assert not luigi.build([task], local_scheduler=True, log_level="CRITICAL")
    with pytest.raises(stores.StoreError):
        stores.open("assets")

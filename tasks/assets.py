"""GenerateAssets and ImportGAPartNet: both write the `assets` store (DESIGN.md), one row per usable object.

Arrays: `object_id`, `category`, `split` (train | intra_test | outer_test), `path` (absolute folder in GAPartNet
format), `n_links`, `n_joints` per object (O); the part table `part_object` (index into O), `part_link`,
`part_class` (1-9), `part_bbox` (P,8,3 world metres at rest, GAPartNet corner order).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import luigi
import numpy as np

from pipeline.assets.index import generate_one, import_one, split_for, tree_digest
from pipeline.assets.taxonomy import CATEGORIES, SEEN_CATEGORIES, UNSEEN_CATEGORIES
from pipeline.seeding import derive_seed
from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from stores.fspath import as_location, local_mirror, publish
from tasks.base import StageTask

ASSETS_CODE = ("pipeline/assets", "pipeline/seeding.py", "tasks/assets.py")


@register_stage_meta
class AssetsMeta(StageMeta):
    STAGE = "assets"
    source: str
    """'procedural' or the imported root directory"""
    objects_dir: str
    categories: dict[str, int]
    parts: dict[str, int]


class _AssetsBase(StageTask):
    STAGE = "assets"
    STAGE_VERSION = 1
    CODE = ASSETS_CODE
    PROFILE_FIELDS = ("objects_per_category", "intra_test_per_category", "objects_per_unseen_category")

    def _write(self, writer: StoreWriter, results: Mapping[str, tuple[dict[str, np.ndarray], dict[str, Any]]],
               splits: dict[str, str], source: str, objects_dir: str) -> AssetsMeta:
        from pipeline.assets.taxonomy import PART_NAMES

        keys = list(results)
        rows = [results[k][1] for k in keys]
        writer.write("object_id", [r["object_id"] for r in rows], dims=("object",))
        writer.write("category", [r["category"] for r in rows], dims=("object",))
        writer.write("split", [splits[k] for k in keys], dims=("object",))
        writer.write("path", [r["path"] for r in rows], dims=("object",))
        writer.write("n_links", np.array([r["n_links"] for r in rows], np.int32), dims=("object",))
        writer.write("n_joints", np.array([r["n_joints"] for r in rows], np.int32), dims=("object",))
        part_obj = np.concatenate([np.full(len(results[k][0]["part_class"]), i, np.int32) for i, k in
                                   enumerate(keys)]) if keys else np.zeros(0, np.int32)
        cls = np.concatenate([results[k][0]["part_class"] for k in keys]) if keys else np.zeros(0, np.int8)
        writer.write("part_object", part_obj, dims=("part",))
        writer.write("part_link", np.concatenate([results[k][0]["part_link"] for k in keys]) if keys else
                     np.zeros(0, str), dims=("part",))
        writer.write("part_class", cls.astype(np.int8), dims=("part",))
        writer.write("part_bbox", np.concatenate([results[k][0]["part_bbox"] for k in keys]) if keys else
                     np.zeros((0, 8, 3)), dims=("part", "corner", "xyz"))
        cats: dict[str, int] = {}
        for r in rows:
            cats[r["category"]] = cats.get(r["category"], 0) + 1
        parts = {PART_NAMES[c]: int((cls == c).sum()) for c in range(1, 10)}
        return AssetsMeta(source=source, objects_dir=objects_dir, categories=cats, parts=parts)


def generate_object(spec: tuple[str, str, int, str]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker: (category, object_id, seed, objects location) -> the object's rows. On a non-local store root the
    folder is generated into the local mirror, then uploaded beside the store, and `path` names the uploaded copy
    (stages on other machines download it on first use: `stores.fspath.materialise`)."""
    category, object_id, seed, objects = spec
    if isinstance(as_location(objects), Path):
        return generate_one(spec)
    mirror = local_mirror(objects)
    mirror.mkdir(parents=True, exist_ok=True)
    arrays, row = generate_one((category, object_id, seed, str(mirror)))
    location = f"{objects.rstrip('/')}/{object_id}"
    publish(mirror / object_id, location)
    row["path"] = location
    return arrays, row


class GenerateAssets(_AssetsBase):
    """Procedural objects of all 23 categories in GAPartNet format, sized by the profile.

    Per seen category `objects_per_category` objects (the last `intra_test_per_category` are intra-test), per
    unseen category `objects_per_unseen_category` (outer-test). Folders live beside the store in
    `<root>/assets/<fingerprint>.objects/<object_id>/` (for a non-local root: uploaded there, and kept in the local
    mirror). Seeds derive from (root seed, 'assets', object id).
    """

    def object_specs(self) -> list[tuple[str, str, str]]:
        """(category, object_id, split) for every object of the profile."""
        p = self.prof
        specs = []
        for cat in SEEN_CATEGORIES:
            n = p.objects_per_category
            for i in range(n):
                specs.append((cat, f"{cat}-{i:03d}", "intra_test" if i >= n - p.intra_test_per_category else "train"))
        for cat in UNSEEN_CATEGORIES:
            for i in range(p.objects_per_unseen_category):
                specs.append((cat, f"{cat}-{i:03d}", "outer_test"))
        return specs

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        objects_dir = self.root / self.STAGE / f"{self.fingerprint}.objects"
        objects_dir.mkdir(parents=True, exist_ok=True)
        specs = self.object_specs()
        keys = [oid for _, oid, _ in specs]
        items = [(cat, oid, derive_seed(self.seed, "assets", oid), str(objects_dir)) for cat, oid, _ in specs]
        results = self.map_objects(keys, generate_object, items, desc="generate assets")
        splits = {oid: split for _, oid, split in specs}
        return self._write(writer, results, splits, "procedural", str(objects_dir))


class ImportGAPartNet(_AssetsBase):
    """A user's copy of GAPartNet (a folder of object folders): validated, indexed, split.

    Category from each `meta.json` `model_cat`. Unusable objects (malformed URDF, missing mesh, an annotation naming
    an unknown link, a bad box, no GAPart, unknown category) are recorded in `skipped` with the reason. Seen
    categories are split into train / intra-test by a seeded hash of the object id (intra-test fraction as in the
    profile), unseen ones are outer-test.
    """

    root_dir = luigi.Parameter(description="folder of GAPartNet-format object folders")

    def significant_params(self) -> dict[str, Any]:
        params = super().significant_params()
        params["root_dir"] = str(Path(str(self.root_dir)).resolve())
        params["tree_digest"] = tree_digest(Path(str(self.root_dir)))
        return params

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        base = Path(str(self.root_dir)).resolve()
        if not base.is_dir():
            raise FileNotFoundError(f"ImportGAPartNet: --root-dir {base} is not a directory")
        folders = sorted(p for p in base.iterdir() if p.is_dir() and not p.name.startswith("."))
        if not folders:
            raise FileNotFoundError(f"ImportGAPartNet: {base} holds no object folders")
        keys = [f.name for f in folders]
        results = self.map_objects(keys, import_one, [str(f) for f in folders], desc="import GAPartNet")
        p = self.prof
        frac = p.intra_test_per_category / p.objects_per_category
        splits = {k: split_for(results[k][1]["category"], results[k][1]["object_id"], frac, self.seed)
                  for k in results}
        return self._write(writer, results, splits, str(base), str(base))


def assets_task(assets_root: str, profile: str, store_root: str) -> _AssetsBase:
    """The assets stage for a downstream `--assets-root`: empty -> GenerateAssets, a directory -> ImportGAPartNet."""
    if assets_root:
        return ImportGAPartNet(root_dir=assets_root, profile=profile, store_root=store_root)
    return GenerateAssets(profile=profile, store_root=store_root)


assert len(CATEGORIES) == 23

"""GenerateAssets: procedural objects, the `assets` store (contract `schemas.stages.ASSETS`; its other builder is
`tasks.import_gapartnet.ImportGAPartNet`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.index import generate_one, object_specs
from pipeline.assets.taxonomy import PART_NAMES
from pipeline.seeding import derive_seed
from schemas import AssetsMeta, stages
from stores import Store, StoreWriter
from stores.fspath import as_location, local_mirror, publish
from tasks.runner import ITEM_INDEX, Item, PerItemStage, written


def generate_published(category: str, object_id: str, seed: int, objects: str) -> tuple[dict[str, np.ndarray],
                                                                                       dict[str, Any]]:
    """`generate_one`; on a non-local root the folder is made in the local mirror, uploaded beside the store, and
    `path` names the uploaded copy (stages elsewhere download it on first use)."""
    if isinstance(as_location(objects), Path):
        return generate_one(category, object_id, seed, objects)
    mirror = local_mirror(objects)
    mirror.mkdir(parents=True, exist_ok=True)
    arrays, info = generate_one(category, object_id, seed, str(mirror))
    arrays["path"] = np.array([f"{objects.rstrip('/')}/{object_id}"])
    publish(mirror / object_id, str(arrays["path"][0]))
    return arrays, info


class _Assets(PerItemStage):
    contract = stages.ASSETS
    PROFILE_FIELDS = ("objects_per_category", "intra_test_per_category", "objects_per_unseen_category")

    def source(self) -> str:
        raise NotImplementedError

    def objects_dir(self) -> str:
        raise NotImplementedError

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> AssetsMeta:
        cls, cats = written(writer, "part_class"), written(writer, "category")
        return AssetsMeta(source=self.source(), objects_dir=self.objects_dir(), parts={
            PART_NAMES[c]: int((cls == c).sum()) for c in range(1, 10)}, categories={
            str(c): int((cats == c).sum()) for c in dict.fromkeys(cats.tolist())})


class GenerateAssets(_Assets):
    """Procedural objects of all 23 categories in GAPartNet format (`pipeline.assets.index.object_specs`), in
    `<root>/assets/<fingerprint>.objects/<object_id>/`; seeds from (root seed, 'assets', object id)."""

    function = generate_published

    def source(self) -> str:
        return "procedural"

    def objects_dir(self) -> str:
        return str(self.root / self.STAGE / f"{self.fingerprint}.objects")

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        folder = self.root / self.STAGE / f"{self.fingerprint}.objects"
        folder.mkdir(parents=True, exist_ok=True)
        objects = str(folder)
        return [Item(oid, args={"category": cat, "object_id": oid, "objects": objects,
                                "seed": derive_seed(self.seed, "assets", oid)},
                     tags={"split": split, "part_object": ITEM_INDEX}) for cat, oid, split in object_specs(
            self.prof.objects_per_category, self.prof.intra_test_per_category, self.prof.objects_per_unseen_category)]

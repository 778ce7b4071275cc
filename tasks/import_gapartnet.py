"""ImportGAPartNet: a user's copy of GAPartNet as the `assets` store (contract `schemas.stages.ASSETS`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import luigi

from pipeline.assets.index import import_one, tree_digest
from stores import Store
from tasks.assets import _Assets
from tasks.runner import ITEM_INDEX, Item


class ImportGAPartNet(_Assets):
    """A user's copy of GAPartNet (a folder of object folders): validated, split by a seeded hash of the id; an
    unusable object is skipped with its reason."""

    function = import_one
    root_dir = luigi.Parameter(description="folder of GAPartNet-format object folders")

    def significant_params(self) -> dict[str, Any]:
        base = Path(str(self.root_dir))
        return {**super().significant_params(), "root_dir": str(base.resolve()), "tree_digest": tree_digest(base)}

    def source(self) -> str:
        return str(Path(str(self.root_dir)).resolve())

    objects_dir = source

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        base, p = Path(self.source()), self.prof
        folders = sorted(f for f in base.iterdir() if f.is_dir() and not f.name.startswith(".")) \
            if base.is_dir() else []
        if not folders:
            raise FileNotFoundError(f"ImportGAPartNet: --root-dir {base} is not a directory of object folders")
        frac = p.intra_test_per_category / p.objects_per_category
        return [Item(f.name, args={"folder": str(f), "intra_fraction": frac, "seed": self.seed},
                     tags={"part_object": ITEM_INDEX}) for f in folders]

"""MakeDataset: the data half of the DAG (assets -> render -> points -> annotate, and generated images).

It requires every data stage that exists; `make dataset` runs it. Stages are added here as they land.
"""

from __future__ import annotations

import luigi

from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.generate import GenerateImages


class MakeDataset(luigi.WrapperTask):
    """Wrapper over the data stages of the profile (no store of its own); takes the shared stage parameters."""

    profile = StageTask.profile
    store_root = StageTask.store_root
    assets_root = StageTask.assets_root

    def requires(self) -> list[luigi.Task]:
        return [self.clone(Annotate), self.clone(GenerateImages)]

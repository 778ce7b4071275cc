"""MakeDataset: the data half of the DAG (assets -> render -> points -> annotate -> generated images).

It requires every data stage that exists; `make dataset` runs it. Stages are added here as they land.
"""

from __future__ import annotations

import luigi


class MakeDataset(luigi.WrapperTask):
    """Wrapper over the data stages of the profile (no store of its own)."""

    profile = luigi.Parameter(default="", description="smoke | quick | paper (default: luigi.cfg [pipeline])")
    store_root = luigi.Parameter(default="", significant=False)
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")

    def requires(self) -> list[luigi.Task]:
        from tasks.annotate import Annotate
        from tasks.generate import GenerateImages

        kw = {"assets_root": self.assets_root, "profile": self.profile, "store_root": self.store_root}
        return [Annotate(**kw), GenerateImages(**kw)]

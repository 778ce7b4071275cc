"""CollectTrials: the interaction trials a Where2act-style baseline learns from (contract `schemas.learned_stages.TRIALS`,
per-item function `pipeline.interaction.trial_item.collect_trials`, docs/conventions.md §12).

    luigi --module tasks CollectTrials

One item per episode the exact oracle completed on the `train` split (its scene: the object, placement and
scale), `interaction_trials` trials each of the task's primitive; never a test split."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.interaction.trial_item import TASK_PRIMITIVE, collect_trials
from pipeline.manipulation.candidates import completed
from schemas import TrialsMeta, learned_stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.manipulation import ORACLE, ManipulationBenchmark
from tasks.runner import Item, PerItemStage, written

SPLIT = "train"


class CollectTrials(PerItemStage):
    """Interaction trials in the oracle's train-split scenes."""

    contract = learned_stages.TRIALS
    function = collect_trials
    EMPTY_INNER = {"points": (0, 3), "normals": (0, 3), "movable": (0,), "approach": (3,), "close": (3,)}
    IN_PROCESS = True  # like the episode stages: one scene at a time, on half the machine
    MACHINE_SHARE = 0.5
    PROFILE_FIELDS = ("interaction_trials", "trial_points", "image_size", "fov_deg")

    def upstream(self) -> dict[str, StageTask]:
        return {"assets": self.assets(),
                "oracle": self.clone(ManipulationBenchmark, **{**ORACLE, "splits": SPLIT})}

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        a, o = inputs["assets"], inputs["oracle"]
        paths = dict(zip(map(str, a.read("object_id")), map(str, a.read("path")), strict=True))
        task, oid, link = (np.array(list(map(str, o.read(k))), dtype=str) for k in ("task", "object_id", "link"))
        done = completed(task, oid, link, o.read("success"), o.read("placement"))
        scale = {(t, ob, lk): float(s) for t, ob, lk, s in zip(task, oid, link, o.read("scale"), strict=True)}
        p = self.prof
        return [Item(f"{t}/{ob}/{lk}", folders=("folder",),
                     args={"folder": paths[ob], "task": t, "object_id": ob, "link": lk, "placement": T,
                           "scale": scale[(t, ob, lk)], "seed": self.seed, "trials": p.interaction_trials,
                           "image_size": p.image_size, "fov_deg": p.fov_deg, "n_points": p.trial_points},
                     tags={"task": t, "object_id": ob, "link": lk})
                for (t, ob, lk), T in done.items() if t in TASK_PRIMITIVE]

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> TrialsMeta:
        prim, label, secs = (written(writer, k) for k in ("primitive", "label", "seconds"))
        kinds = sorted(set(TASK_PRIMITIVE.values()))
        return TrialsMeta(n_trials=len(label), n_positive={k: int(label[prim == k].sum()) for k in kinds},
                          n_by_primitive={k: int((prim == k).sum()) for k in kinds},
                          seconds_per_trial=float(secs.mean()) if len(secs) else 0.0,
                          trials_per_episode=self.prof.interaction_trials, oracle=inputs["oracle"].fingerprint)

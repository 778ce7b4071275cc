"""TrainWhere2act: the Where2act-style network learned from the interaction trials (contract
`schemas.learned_stages.WHERE2ACT`, training in `pipeline.interaction.where2act_training`, docs/conventions.md §12).

    luigi --module tasks TrainWhere2act
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pipeline.interaction.where2act_training import Trials, Where2actConfig, split_trials, train_where2act
from schemas import Where2actMeta, learned_stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.interaction import CollectTrials
from tasks.training_stage import TrainingStage, fit_fields


def read_trials(store: Store) -> Trials:
    """The `Trials` of a trials store (the one place its array names are read for training); the group of a
    trial is its object."""
    pts, nrm = np.asarray(store.read("points")), np.asarray(store.read("normals"))
    return Trials(list(pts.astype(np.float64)), list(nrm.astype(np.float64)), np.asarray(store.read("approach")),
                  np.asarray(store.read("close")), np.asarray(store.read("label"), bool),
                  np.array(list(map(str, store.read("object_id"))), dtype=str),
                  list(np.asarray(store.read("movable"), bool)))


class TrainWhere2act(TrainingStage):
    """The critic, actor and actionability heads on the project's sparse UNet, from the trials."""

    contract = learned_stages.WHERE2ACT
    PROFILE_FIELDS = ("val_fraction", "where2act_epochs", "where2act_batch_size", "where2act_learning_rate",
                      "patience", "voxel_size", "unet_levels")

    def upstream(self) -> dict[str, StageTask]:
        return {"trials": self.clone(CollectTrials)}

    def config(self) -> Where2actConfig:
        p = self.prof
        return Where2actConfig(levels=p.unet_levels, voxel=p.voxel_size, epochs=p.where2act_epochs,
                               batch_size=p.where2act_batch_size, learning_rate=p.where2act_learning_rate,
                               patience=p.patience, val_fraction=p.val_fraction, seed=self.seed)

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> Where2actMeta:
        cfg = self.config()
        trials = read_trials(inputs["trials"])
        result, net = train_where2act(trials, cfg, self.checkpoint)
        self.write_run(writer, result, {"net": net}, f"TrainWhere2act ({self.profile_name})")
        train, val = split_trials(trials.group, cfg.val_fraction, cfg.seed)
        self._n_objects = len(set(trials.group))
        return Where2actMeta(**fit_fields(result, sorted(set(trials.group[val]))), n_train_trials=len(train),
                             n_val_trials=len(val), n_positive=int(trials.label.sum()),
                             val_accuracy=float(result.curves["val_accuracy"][result.best_epoch]),
                             feature_dim=cfg.feature_dim, levels=cfg.levels, proposals=cfg.proposals,
                             voxel=cfg.voxel, trials=inputs["trials"].fingerprint)

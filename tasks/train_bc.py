"""TrainBehaviourCloning: the ManiSkill-style point-cloud policy cloned from the exact oracle's train-split
demonstrations (contract `schemas.learned_stages.BEHAVIOUR_CLONING`, training in `pipeline.imitation.bc_training`,
docs/conventions.md §13).

    luigi --module tasks TrainBehaviourCloning
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from pipeline.imitation.bc_training import SEED_STAGE, BCConfig, Demos, train_bc
from pipeline.interaction.where2act_training import split_trials
from schemas import BehaviourCloningMeta, learned_stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.manipulation import ORACLE, ManipulationBenchmark
from tasks.training_stage import TrainingStage, fit_fields

SPLIT = "train"


def read_demos(store: Store) -> Demos:
    """The `Demos` of a manipulation store (the one place its demonstration arrays are read for training): the
    observations of its successful episodes, grouped by object."""
    episode = np.asarray(store.read("demo_episode"), np.int64)
    success = np.asarray(store.read("success"), bool)
    objects = np.array(list(map(str, store.read("object_id"))), dtype=str)
    keep = success[episode] if len(episode) else np.zeros(0, bool)
    return Demos(np.asarray(store.read("demo_points"))[keep], np.asarray(store.read("demo_state"))[keep],
                 np.asarray(store.read("demo_action"))[keep], objects[episode[keep]], episode[keep])


class TrainBehaviourCloning(TrainingStage):
    """The PointNet policy from the oracle's recorded train-split episodes."""

    contract = learned_stages.BEHAVIOUR_CLONING
    PROFILE_FIELDS = ("val_fraction", "bc_epochs", "bc_batch_size", "bc_learning_rate", "bc_patience")

    def upstream(self) -> dict[str, StageTask]:
        return {"oracle": self.clone(ManipulationBenchmark, **{**ORACLE, "splits": SPLIT})}

    def config(self) -> BCConfig:
        p = self.prof
        return BCConfig(epochs=p.bc_epochs, batch_size=p.bc_batch_size, learning_rate=p.bc_learning_rate,
                        patience=p.bc_patience, val_fraction=p.val_fraction, seed=self.seed)

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> BehaviourCloningMeta:
        cfg = self.config()
        demos = read_demos(inputs["oracle"])
        result, net = train_bc(demos, cfg, self.checkpoint)
        self.write_run(writer, result, {"net": net}, f"TrainBehaviourCloning ({self.profile_name})")
        train, val = split_trials(demos.group, cfg.val_fraction, cfg.seed, SEED_STAGE)
        self._n_objects = len(set(demos.group))
        return BehaviourCloningMeta(**fit_fields(result, sorted(set(demos.group[val]))),
                                    n_demonstrations=len(set(demos.episode.tolist())),
                                    n_train_samples=len(train), n_val_samples=len(val), width=cfg.width,
                                    oracle=inputs["oracle"].fingerprint)

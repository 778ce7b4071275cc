"""ManipulationBenchmark: the manipulation benchmark of one method in SAPIEN with a Franka Panda (contract
`schemas.stages.MANIPULATION`, per-episode function `pipeline.manipulation.episode_item.run_candidate`, the run's
arguments and meta `pipeline.manipulation.method_run`; docs/conventions.md §11–§13).

    luigi --module tasks ManipulationBenchmark --method baseline
    luigi --module tasks ManipulationBenchmark --method oracle --splits train --estimate-noise 0.02,10
    luigi --module tasks ManipulationBenchmark --method maniskill

The exact oracle runs a pool of `manipulation_candidates + manipulation_spares` draws per task and split and records
its train-split episodes as demonstrations; every other method runs the first `manipulation_candidates` it
completed, in its scene."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import luigi

from pipeline.evaluation.inference import INFERENCE_FIELDS
from pipeline.imitation.demonstration import ACTION_DIM, STATE_DIM
from pipeline.manipulation import candidates as plan
from pipeline.manipulation import method_run as run
from pipeline.manipulation.episode_item import run_candidate
from pipeline.manipulation.estimate_noise import EstimateNoise, parse_noise
from pipeline.perception.perception_training import distill_weight_of
from schemas import ManipulationMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.distill_weight import DistillWeighted
from tasks.runner import ITEM_INDEX, Item, PerItemStage, written
from tasks.train_perception import TrainPerception

ORACLE: dict[str, Any] = {"method": "oracle", "feature_dim": 16, "distill_weight": None, "estimate_noise": ""}


class ManipulationBenchmark(DistillWeighted, PerItemStage):
    """Episodes of the four tasks with one method's part poses (`oracle`: the annotation's)."""

    contract = stages.MANIPULATION
    function = run_candidate
    EMPTY_INNER = {"frame_rgb": (0, 0, 3), "progress": (0,), "demo_points": (0, 3), "demo_state": (STATE_DIM,),
                   "demo_action": (ACTION_DIM,)}  # no episode recorded, or no candidate at all
    IN_PROCESS = True  # one episode after another in this process, on half the machine: an episode stage runs
    MACHINE_SHARE = 0.5  # beside the last training run instead of waiting for the whole machine
    PROFILE_FIELDS = ("manipulation_candidates", "manipulation_spares", "manipulation_max_steps", "image_size",
                      "fov_deg", "n_points", *INFERENCE_FIELDS, "demo_points", "trial_points")
    method = luigi.ChoiceParameter(choices=list(run.MANIPULATION_METHODS), default="oracle")
    feature_dim = luigi.IntParameter(default=16, description="z of the method's network (as TrainPerception)")
    splits = luigi.Parameter(default="intra_test,outer_test", description="comma-separated candidate splits")
    estimate_noise = luigi.Parameter(default="", description="oracle only: 'METRES,DEGREES' of error put on every "
                                     "part box it estimates (the tolerance curve; '' exact)")

    def split_list(self) -> list[str]:
        return plan.parse_splits(str(self.splits))

    def noise(self) -> EstimateNoise:
        """The parsed `--estimate-noise` (ValueError for a bad one, or for one given to a network method)."""
        return parse_noise(str(self.estimate_noise), str(self.method))

    def own_params(self) -> dict[str, Any]:
        weight = distill_weight_of(self.distill_weight, self.prof.distill_weight)
        return plan.method_params({**super().own_params(), "distill_weight": weight}, str(self.method), self.noise())

    def upstream(self) -> dict[str, StageTask]:
        self.split_list(), self.noise()  # a bad --splits or --estimate-noise fails here, before anything runs
        up: dict[str, StageTask] = {"assets": self.assets()}
        if self.method == "where2act":
            from tasks.train_where2act import TrainWhere2act  # its trials name the oracle's run of this stage

            up["perception"] = self.clone(TrainWhere2act)
        elif self.method == "maniskill":
            from tasks.train_bc import TrainBehaviourCloning

            up["perception"] = self.clone(TrainBehaviourCloning)
        elif self.method != "oracle":
            up["perception"] = self.clone(TrainPerception, method=self.method)
        if self.method != "oracle" or not self.noise().exact:  # its episodes; ORACLE: one task for every method
            up["oracle"] = self.clone(ManipulationBenchmark, **ORACLE)
        return up

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p, method, net = self.prof, str(self.method), inputs.get("perception")
        runs, done = plan.stage_episodes(inputs["assets"].read, inputs["oracle"].read if "oracle" in inputs else None,
                                         self.split_list(), p.manipulation_candidates, p.manipulation_spares, self.seed)
        extra = {} if net is None else run.method_args(method, str(net.path), dict(net.stage_meta or {}), p)
        demos = p.demo_points if method == "oracle" and self.noise().exact else 0
        return [Item(key, folders=("folder",), args=plan.episode_args(
            c, seed, record, method, run.episode_settings(p), str(self.estimate_noise), extra, done, demos),
            tags={"task": c[0], "object_id": c[2], "link": c[4], "split": c[1], "method": method,
                  "frame_episode": ITEM_INDEX, "demo_episode": ITEM_INDEX})
            for key, c, seed, record in runs]

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> ManipulationMeta:
        net, weight = inputs.get("perception"), distill_weight_of(self.distill_weight, self.prof.distill_weight)
        task, split, success = (written(writer, k) for k in ("task", "split", "success"))
        return run.manipulation_meta(str(self.method), int(self.feature_dim), weight, self.split_list(),
                                     net.fingerprint if net is not None else "", task, split, success,
                                     self.prof.manipulation_max_steps, self.noise())

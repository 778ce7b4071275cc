"""ManipulationBenchmark: the manipulation benchmark of one method in SAPIEN with a Franka Panda (contract
`schemas.stages.MANIPULATION`, per-episode function `pipeline.manipulation.episode_item.run_candidate`).

    luigi --module tasks ManipulationBenchmark --method oracle
    luigi --module tasks ManipulationBenchmark --method baseline
    luigi --module tasks ManipulationBenchmark --method disco --feature-dim 32 --splits outer_test
    luigi --module tasks ManipulationBenchmark --method oracle --splits train --estimate-noise 0.02,10
    luigi --module tasks ManipulationBenchmark --method where2act --splits train,intra_test,outer_test
    luigi --module tasks ManipulationBenchmark --method maniskill

Candidates (`pipeline.manipulation.candidates`, docs/conventions.md §11): the exact oracle runs a pool of
`manipulation_candidates + manipulation_spares` draws per task and split; every other method (and a noisy oracle) the
first `manipulation_candidates` it completed, in its placement and with its per-episode seed (viewpoint). The
exact oracle records its train-split episodes as demonstrations (`demo_*` arrays: what `maniskill` learns from).
The learned baselines (docs/conventions.md §12, §13): `where2act` (TrainWhere2act's network, interactive rounds)
and `maniskill` (TrainBehaviourCloning's policy, closed loop)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import luigi

from pipeline.evaluation.inference import perception_args
from pipeline.imitation.demonstration import ACTION_DIM, STATE_DIM
from pipeline.manipulation import candidates as plan
from pipeline.manipulation.episode_item import run_candidate
from pipeline.manipulation.estimate_noise import EstimateNoise, parse_noise
from pipeline.perception.perception_training import METHODS
from pipeline.sim.franka import CONTROL_HZ, SIM_HZ
from schemas import ManipulationMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.runner import ITEM_INDEX, Item, PerItemStage, written
from tasks.train_perception import TrainPerception

LEARNED_BASELINES = ("where2act", "maniskill")
"""methods that learn from interaction or demonstrations instead of part poses"""
MANIPULATION_METHODS = ("oracle", *METHODS, *LEARNED_BASELINES)
ORACLE: dict[str, Any] = {"method": "oracle", "feature_dim": 16, "distill_weight": 1.0, "estimate_noise": ""}
"""the oracle's task parameters: the network settings at their defaults, so that every method (the ablation's
`distill_weight` 0 too) needs the same oracle task, not one per setting (its store is the same either way)"""


class ManipulationBenchmark(PerItemStage):
    """Episodes of the four tasks with one method's part poses (`oracle`: the annotation's)."""

    contract = stages.MANIPULATION
    function = run_candidate
    EMPTY_INNER = {"frame_rgb": (0, 0, 3), "progress": (0,), "demo_points": (0, 3), "demo_state": (STATE_DIM,),
                   "demo_action": (ACTION_DIM,)}  # no episode recorded, or no candidate at all
    IN_PROCESS = True  # one episode after another in this process, on half the machine: an episode stage runs
    MACHINE_SHARE = 0.5  # beside the last training run instead of waiting for the whole machine
    PROFILE_FIELDS = ("manipulation_candidates", "manipulation_spares", "manipulation_max_steps", "image_size", "fov_deg", "n_points",
                      "pose_inlier_threshold", "ransac_iterations", "pose_extent_quantile", "pose_face_classes",
                      "demo_points", "trial_points")
    method = luigi.ChoiceParameter(choices=list(MANIPULATION_METHODS), default="oracle")
    feature_dim = luigi.IntParameter(default=16, description="z of the method's network (as TrainPerception)")
    distill_weight = luigi.FloatParameter(default=1.0, description="as TrainPerception (disco only)")
    splits = luigi.Parameter(default="intra_test,outer_test", description="comma-separated candidate splits")
    estimate_noise = luigi.Parameter(default="", description="oracle only: 'METRES,DEGREES' of error put on every "
                                     "part box it estimates (the tolerance curve; '' exact)")

    def split_list(self) -> list[str]:
        return plan.parse_splits(str(self.splits))

    def noise(self) -> EstimateNoise:
        """The parsed `--estimate-noise` (ValueError for a bad one, or for one given to a network method)."""
        return parse_noise(str(self.estimate_noise), str(self.method))

    def own_params(self) -> dict[str, Any]:
        return plan.method_params(super().own_params(), str(self.method), self.noise())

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
        if self.method != "oracle" or not self.noise().exact:  # the exact oracle's completed episodes, its scenes
            up["oracle"] = self.clone(ManipulationBenchmark, **ORACLE)
        return up

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p, method = self.prof, str(self.method)
        runs, done = plan.stage_episodes(inputs["assets"].read, inputs["oracle"].read if "oracle" in inputs else None,
                                         self.split_list(), p.manipulation_candidates, p.manipulation_spares, self.seed)
        extra = self.method_args(inputs.get("perception"))
        settings = {"image_size": p.image_size, "fov_deg": p.fov_deg, "n_points": p.n_points,
                    "max_steps": p.manipulation_max_steps}
        demos = method == "oracle" and self.noise().exact  # the exact oracle records its train-split episodes
        return [Item(key, folders=("folder",), args={**plan.episode_args(
            c, seed, record, method, settings, str(self.estimate_noise), extra, done),
            **({"demo_points": p.demo_points} if demos and c[1] == "train" else {})},
            tags={"task": c[0], "object_id": c[2], "link": c[4], "split": c[1], "method": method,
                  "frame_episode": ITEM_INDEX, "demo_episode": ITEM_INDEX})
            for key, c, seed, record in runs]

    def method_args(self, policy: Store | None) -> dict[str, Any]:
        """The method's own arguments of `run_candidate`: a perception network's (`perception_args`), a learned
        baseline's policy store and point count, none for the oracle."""
        p, method = self.prof, str(self.method)
        if policy is None:
            return {}
        meta = dict(policy.stage_meta or {})
        if method in LEARNED_BASELINES:
            keys = ("feature_dim", "levels", "proposals", "voxel") if method == "where2act" else ("width",)
            return {"perception_path": str(policy.path), "perception_meta": {k: meta[k] for k in keys},
                    "policy_points": p.trial_points if method == "where2act" else p.demo_points}
        return perception_args(str(policy.path), meta, p.pose_inlier_threshold, p.pose_extent_quantile,
                               p.ransac_iterations, p.pose_face_classes)

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> ManipulationMeta:
        task, split, success = (written(writer, k) for k in ("task", "split", "success"))
        rate, count = plan.success_rates(task, split, success, self.split_list())
        perception = inputs.get("perception")
        return ManipulationMeta(
            method=str(self.method), feature_dim=int(self.feature_dim) if self.method in METHODS else 0,
            distill_weight=float(self.distill_weight) if self.method == "disco" else 0.0, splits=self.split_list(),
            perception=perception.fingerprint if perception is not None else "", n_episodes=len(done),
            success_rate=rate, n_candidates=count, sim_hz=SIM_HZ, control_hz=CONTROL_HZ,
            max_steps=self.prof.manipulation_max_steps, estimate_noise=[self.noise().shift, self.noise().turn])

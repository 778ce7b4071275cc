"""ManipulationBenchmark: the manipulation benchmark of one method in SAPIEN with a Franka Panda (contract
`schemas.stages.MANIPULATION`, per-episode function `pipeline.manipulation.episode_item.run_candidate`).

    luigi --module tasks ManipulationBenchmark --method oracle
    luigi --module tasks ManipulationBenchmark --method baseline
    luigi --module tasks ManipulationBenchmark --method disco --feature-dim 32 --splits outer_test

Candidates (docs/conventions.md §11): per task and split, the first `manipulation_candidates` objects of the split
(assets order) with a part of the task's class, each with its first such part. The oracle (ground-truth part poses,
no trained model upstream) runs every candidate; any other method runs the candidates the oracle completed, with
the same per-episode seed (so the same observation viewpoint).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import luigi
import numpy as np

from pipeline.manipulation.episode_item import run_candidate
from pipeline.manipulation.targets import TASK_CLASS, TASKS
from pipeline.perception.perception_training import METHODS
from pipeline.seeding import derive_seed
from pipeline.sim.franka import CONTROL_HZ, SIM_HZ
from schemas import ManipulationMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask
from tasks.runner import ITEM_INDEX, Item, PerItemStage, written
from tasks.train_perception import TrainPerception

SPLIT_CHOICES = ("train", "intra_test", "outer_test")
MANIPULATION_METHODS = ("oracle", *METHODS)


def candidates(assets: Store, splits: Sequence[str], per_split: int) -> list[tuple[str, str, str, str, str]]:
    """(task, split, object_id, folder, link) of every candidate, in task, split, assets order."""
    ids, split, path = (np.asarray(assets.read(k)) for k in ("object_id", "split", "path"))
    part_object, part_class, part_link = (np.asarray(assets.read(k)) for k in ("part_object", "part_class",
                                                                                 "part_link"))
    out = []
    for task in TASKS:
        for s in splits:
            n = 0
            for o in np.flatnonzero(split == s):
                links = part_link[(part_object == o) & (part_class == TASK_CLASS[task])]
                if len(links) and n < per_split:
                    out.append((task, s, str(ids[o]), str(path[o]), str(links[0])))
                    n += 1
    return out


ORACLE: dict[str, Any] = {"method": "oracle", "feature_dim": 16, "distill_weight": 1.0}
"""the oracle's task parameters: the network settings at their defaults, so that every method (the ablation's
`distill_weight` 0 too) needs the same oracle task, not one per setting (its store is the same either way)"""


class ManipulationBenchmark(PerItemStage):
    """Episodes of the four tasks with one method's part poses (`oracle`: the annotation's)."""

    contract = stages.MANIPULATION
    function = run_candidate
    PROFILE_FIELDS = ("manipulation_candidates", "manipulation_max_steps", "image_size", "fov_deg", "n_points",
                      "pose_inlier_threshold", "ransac_iterations", "pose_extent_quantile")
    method = luigi.ChoiceParameter(choices=list(MANIPULATION_METHODS), default="oracle")
    feature_dim = luigi.IntParameter(default=16, description="z of the method's network (as TrainPerception)")
    distill_weight = luigi.FloatParameter(default=1.0, description="as TrainPerception (disco only)")
    splits = luigi.Parameter(default="intra_test,outer_test", description="comma-separated splits to draw "
                             "candidates from")

    def split_list(self) -> list[str]:
        out = [s.strip() for s in str(self.splits).split(",") if s.strip()]
        bad = [s for s in out if s not in SPLIT_CHOICES]
        if bad or not out:
            raise ValueError(f"--splits {self.splits!r}: choose from {', '.join(SPLIT_CHOICES)}")
        return out

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.method == "oracle":  # no network: its settings do not change the oracle's episodes
            return {k: v for k, v in params.items() if k not in ("feature_dim", "distill_weight")}
        if self.method == "baseline":
            params.pop("distill_weight", None)
        return params

    def upstream(self) -> dict[str, StageTask]:
        self.split_list()  # a bad --splits fails here, before anything runs
        up: dict[str, StageTask] = {"assets": self.assets()}
        if self.method != "oracle":
            up["perception"] = self.clone(TrainPerception, method=self.method)
            up["oracle"] = self.clone(ManipulationBenchmark, **ORACLE)
        return up

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        p = self.prof
        cands = candidates(inputs["assets"], self.split_list(), p.manipulation_candidates)
        extra: dict[str, Any] = {}
        if self.method != "oracle":
            done = self._oracle_successes(inputs["oracle"])
            cands = [c for c in cands if (c[0], c[2], c[4]) in done]
            perception = inputs["perception"]
            meta = dict(perception.stage_meta or {})
            extra = {"perception_path": str(perception.path),
                     "perception_meta": {k: meta[k] for k in ("feature_dim", "levels", "forward") if k in meta},
                     "inlier_threshold": p.pose_inlier_threshold, "extent_quantile": p.pose_extent_quantile,
                     "ransac_iterations": p.ransac_iterations}
        first: set[str] = set()
        out = []
        for task, split, oid, folder, link in cands:
            key = f"{task}/{oid}/{link}"
            record = task not in first
            first.add(task)
            out.append(Item(key, folders=("folder",), args={
                "folder": folder, "link": link, "task": task, "method": str(self.method),
                "seed": derive_seed(self.seed, "manipulation", key), "image_size": p.image_size,
                "fov_deg": p.fov_deg, "n_points": p.n_points, "max_steps": p.manipulation_max_steps,
                "record": record, **extra},
                tags={"task": task, "object_id": oid, "link": link, "split": split, "method": str(self.method),
                      "frame_episode": ITEM_INDEX}))
        return out

    @staticmethod
    def _oracle_successes(oracle: Store) -> set[tuple[str, str, str]]:
        cols = [np.asarray(oracle.read(k)) for k in ("task", "object_id", "link", "success")]
        return {(str(t), str(o), str(lk)) for t, o, lk, s in zip(*cols, strict=True) if bool(s)}

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> ManipulationMeta:
        for name in ("frame_rgb", "frame_episode", "frame_step", "progress"):
            if name not in writer.group:  # no episode recorded / none ran
                spec = self.contract.array(name)
                shape = {"frame_rgb": (0, 0, 0, 3), "progress": (0, 0)}.get(name, (0,))
                writer.write(name, np.zeros(shape, "float32" if name == "progress" else spec.dtype), dims=spec.dims)
        for name in ("task", "object_id", "link", "split", "method", "failure"):
            if name not in writer.group:
                writer.write(name, np.zeros(0, str), dims=("episode",))
        for name, dt in (("success", bool), ("steps", np.int32), ("final_progress", np.float64)):
            if name not in writer.group:
                writer.write(name, np.zeros(0, dt), dims=("episode",))
        task, split, success = (written(writer, k) for k in ("task", "split", "success"))
        rate: dict[str, dict[str, float]] = {}
        count: dict[str, dict[str, int]] = {}
        for t in TASKS:
            rate[t], count[t] = {}, {}
            for s in self.split_list():
                sel = (task == t) & (split == s)
                count[t][s] = int(sel.sum())
                rate[t][s] = float(success[sel].mean()) if sel.any() else float("nan")
        self._n_objects = len(done)
        perception = inputs.get("perception")
        return ManipulationMeta(
            method=str(self.method), feature_dim=int(self.feature_dim) if self.method != "oracle" else 0,
            distill_weight=float(self.distill_weight) if self.method == "disco" else 0.0, splits=self.split_list(),
            perception=perception.fingerprint if perception is not None else "", n_episodes=len(done),
            success_rate=rate, n_candidates=count, sim_hz=SIM_HZ, control_hz=CONTROL_HZ,
            max_steps=self.prof.manipulation_max_steps)

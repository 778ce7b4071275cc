"""RunBenchmark: the root of the DAG (a whole-store stage, contract `schemas.stages.REPORT`): every stage is upstream
of it, and it writes `report.md` with its figures into the report store's folder (and prints the path): the dataset
summary, the generated-image grid, Table 1 with the ablation row, the pose tables, Table 2 (manipulation) beside the
published rows, key frames and one MP4 per task, and per-stage run times."""

from __future__ import annotations

import json
import logging
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.report.eval_tables import table1_markdown
from pipeline.report.figures import save_figure
from pipeline.report.generated_figure import generated_figure
from pipeline.report.manipulation_report import (
    episode_videos,
    failure_table_markdown,
    key_frames_figure,
    table2_markdown,
)
from schemas import ReportMeta
from stores import Store, StoreWriter
from tasks.annotate import Annotate
from tasks.base import StageTask
from tasks.evaluate import Evaluate
from tasks.generate import GenerateImages
from tasks.manipulation import ORACLE, ManipulationBenchmark
from tasks.points import SamplePoints
from tasks.render import Render
from tasks.train_perception import TrainPerception
from tasks.train_teacher import TrainTeacher2D

METHOD_RUNS: dict[str, dict[str, Any]] = {"baseline": {"method": "baseline"}, "disco_no_distill": {"method": "disco", "distill_weight": 0.0},
               "disco": {"method": "disco"}}
"""the trained rows of Table 1: name -> TrainPerception parameters (feature dimension: its default)"""

log = logging.getLogger(__name__)
METHOD_LABELS = {"baseline": "baseline (GAPartNet)", "disco_no_distill": "disco, no distillation (w = 0)",
                 "disco": "disco", "oracle": "oracle (annotated poses)"}
EPISODE_COLUMNS = ("task", "object_id", "split", "success", "failure")
FRAME_COLUMNS = ("frame_rgb", "frame_episode")
"""read from the oracle's store only: its recorded episodes are the report's key frames and videos"""


def evaluation_row(name: str, store: Store) -> dict[str, Any]:
    """One Table 1 line from an `evaluate` store's summary rows."""
    cols = {k: np.asarray(store.read(k)) for k in ("split", "feature_dim", "mAP", "AP50", "mIoU", "mAP_ci",
                                                   "n_ap_classes")}
    row: dict[str, Any] = {"method": METHOD_LABELS.get(name, name), "feature_dim": int(cols["feature_dim"][0])}
    for i, s in enumerate(str(x) for x in cols["split"]):
        row[s] = {k: float(cols[k][i]) for k in ("mAP", "AP50", "mIoU")}
        row[s]["mAP_ci"] = [float(x) for x in cols["mAP_ci"][i]]
        row[s]["n_ap_classes"] = int(cols["n_ap_classes"][i])
    return row


def _build_seconds(store: Store) -> float | None:
    """The wall time the store's stage took to build it (attribute `build_seconds`), or None for older stores."""
    value = store.group.attrs.get("build_seconds")
    return float(value) if isinstance(value, (int, float)) else None


class RunBenchmark(StageTask):
    """Runs the whole pipeline for the profile and writes a `report` store summarising every upstream store: one
    row per upstream stage (`stage`, `fingerprint`, `objects`, `skipped`), the summary as JSON in its attributes."""

    STAGE = "report"
    SEEDED = False

    def upstream(self) -> dict[str, StageTask]:
        # The evaluation and manipulation stages are added here as they land.
        return {"assets": self.assets(), "render": self.clone(Render), "points": self.clone(SamplePoints),
                "annotate": self.clone(Annotate), "generated": self.clone(GenerateImages),
                "teacher": self.clone(TrainTeacher2D),
                **{f"perception_{name}": self.clone(TrainPerception, **params) for name, params in METHOD_RUNS.items()},
                **{f"evaluate_{name}": self.clone(Evaluate, **params) for name, params in METHOD_RUNS.items()},
                "manipulation_oracle": self.clone(ManipulationBenchmark, **ORACLE),
                **{f"manipulation_{name}": self.clone(ManipulationBenchmark, **params)
                   for name, params in METHOD_RUNS.items()}}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> ReportMeta:
        rows = [{"stage": n, "fingerprint": inputs[n].fingerprint, "objects": inputs[n].meta.n_objects,
                 "skipped": len(inputs[n].meta.skipped)} for n in sorted(inputs)]
        for name in ("stage", "fingerprint", "objects", "skipped"):
            writer.write(name, [r[name] for r in rows], dims=("stage",))
        keys = ("val_miou", "epochs_run", "best_epoch", "seconds_per_epoch", "majority_miou")
        training = {n: {k: v for k, v in (inputs[n].stage_meta or {}).items() if k in keys} for n in sorted(inputs)
                    if n == "teacher" or n.startswith("perception_")}
        writer.attrs["summary"] = json.dumps(rows)
        writer.attrs["training"] = json.dumps(training)
        table1 = table1_markdown([evaluation_row(name, inputs[f"evaluate_{name}"]) for name in METHOD_RUNS])
        writer.attrs["table1"] = table1
        (writer.path / "table1.md").write_text(table1)
        log.info("report: Table 1\n%s", table1)
        manip = {METHOD_LABELS[n]: {k: np.asarray(inputs[f"manipulation_{n}"].read(k)) for k in EPISODE_COLUMNS}
                 for n in ("oracle", *METHOD_RUNS)}
        manip[METHOD_LABELS["oracle"]].update({k: np.asarray(inputs["manipulation_oracle"].read(k))
                                               for k in FRAME_COLUMNS})
        table2 = table2_markdown(manip)
        writer.attrs["table2"] = table2
        log.info("report: Table 2\n%s", table2)
        for r in rows:
            log.info("report: %s", r)
        for n, t in training.items():
            log.info("report: %s %s", n, t)
        with tempfile.TemporaryDirectory(prefix="report-") as tmp:  # figures and videos are written with Path
            folder = Path(tmp)
            self._write_report(folder, inputs, rows, training, table1, table2, manip)
            for f in sorted(folder.iterdir()):  # into the store's folder, on whatever filesystem the root is
                (writer.path / f.name).write_bytes(f.read_bytes())
        return ReportMeta(stages={n: inputs[n].fingerprint for n in inputs})

    def run(self) -> None:
        super().run()
        path = self.output().open(verify="quick").path / "report.md"
        log.info("report: %s", path)
        print(f"report: {path}")  # noqa: T201 - the one line a user of `make benchmark` looks for

    def _write_report(self, folder: Path, inputs: Mapping[str, Store], rows: list[dict[str, Any]],
                      training: Mapping[str, Any], table1: str, table2: str,
                      manip: Mapping[str, Mapping[str, np.ndarray]]) -> Path:
        """`report.md` with its figures and videos in the local `folder`; returns the report's path."""
        out = [f"# DisCo benchmark report: profile `{self.profile_name}`", ""]
        out += ["## Dataset", "", "| stage | fingerprint | objects | skipped | build seconds |", "|---|---|---|---|---|"]
        seconds = {n: _build_seconds(inputs[n]) for n in inputs}
        for row in rows:
            secs = seconds[row["stage"]]
            out.append(f"| {row['stage']} | `{row['fingerprint']}` | {row['objects']} | {row['skipped']} | "
                       f"{'–' if secs is None else f'{secs:.0f}'} |")
        total = sum(v for v in seconds.values() if v is not None)
        out += ["", f"Per-stage build times as each store recorded them (a reused store keeps the time of the run that "
                f"built it); sum {total:.0f} s.", ""]
        g, r = inputs["generated"], inputs["render"]
        n_views = min(3, int(g["rgb"].shape[0]))
        if n_views:
            cats, ids, vo = r.read("category"), r.read("object_id"), r.read("view_object")
            views = np.linspace(0, int(g["rgb"].shape[0]) - 1, n_views).round().astype(int).tolist()
            fig = generated_figure([r["rgb"][v] for v in views], [g["rgb"][v] for v in views],
                                   [list(g["prompt"][v]) for v in views],
                                   [f"{cats[vo[v]]} {ids[vo[v]]}" for v in views])
            save_figure(fig, folder / "generated.png")
            out += ["## Generated images", "", "![generated](generated.png)", ""]
        out += ["## Training", "", "| run | " + " | ".join(("val_miou", "majority_miou", "epochs_run", "best_epoch",
                                                           "seconds_per_epoch")) + " |", "|---|---|---|---|---|---|"]
        for n, t in training.items():
            out.append(f"| {n} | " + " | ".join(str(round(t[k], 3)) if isinstance(t.get(k), float) else
                                                str(t.get(k, "–")) for k in ("val_miou", "majority_miou",
                                                                            "epochs_run", "best_epoch",
                                                                            "seconds_per_epoch")) + " |")
        out += ["", "## Table 1: part segmentation", "", table1, ""]
        for name in METHOD_RUNS:
            e = inputs[f"evaluate_{name}"]
            pose = e.path / "pose.md"
            if pose.is_file():
                out += [f"### Pose errors: {METHOD_LABELS[name]}", "", pose.read_text(), ""]
        out += ["## Table 2: manipulation", "", table2, "", "### Failure reasons", "", failure_table_markdown(manip)]
        oracle = manip[METHOD_LABELS["oracle"]]
        fig = key_frames_figure(oracle, folder / "key_frames.png")
        if fig is not None:
            out += ["### Key frames (oracle, first candidate of each task)", "", "![key frames](key_frames.png)", ""]
        videos = episode_videos(oracle, folder, "episode")
        if videos:
            out += ["Videos: " + ", ".join(f"[{v.stem}]({v.name})" for v in videos), ""]
        path = folder / "report.md"
        path.write_text("\n".join(out))
        return path

"""`report.md` of `RunBenchmark` (docs/architecture.md): the dataset summary with per-stage build times, the
generated-image grid, the training table, Table 1 with the pose tables, Table 2 with the failure reasons, the
oracle's key frames and one MP4 per task. Everything arrives as values; the task reads the stores."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.report.figures import save_figure
from pipeline.report.generated_figure import generated_figure
from pipeline.report.manipulation_report import episode_videos, failure_table_markdown, key_frames_figure

TRAINING_KEYS = ("val_miou", "majority_miou", "epochs_run", "best_epoch", "seconds_per_epoch")
METHOD_LABELS = {"baseline": "baseline (GAPartNet)", "disco_no_distill": "disco, no distillation (w = 0)",
                 "disco": "disco", "oracle": "oracle (annotated poses)"}


def evaluation_row(label: str, cols: Mapping[str, np.ndarray]) -> dict[str, Any]:
    """One Table 1 line from an `evaluate` store's summary rows (`split`, `feature_dim`, `mAP`, `AP50`, `mIoU`,
    `mAP_ci`, `n_ap_classes`)."""
    row: dict[str, Any] = {"method": label, "feature_dim": int(cols["feature_dim"][0])}
    for i, s in enumerate(str(x) for x in cols["split"]):
        row[s] = {k: float(cols[k][i]) for k in ("mAP", "AP50", "mIoU")}
        row[s]["mAP_ci"] = [float(x) for x in cols["mAP_ci"][i]]
        row[s]["n_ap_classes"] = int(cols["n_ap_classes"][i])
    return row


@dataclass
class ReportInputs:
    """What the report shows: per upstream stage its summary row (stage, fingerprint, objects, skipped) and build
    seconds (the store's `build_seconds` attribute; anything but a number: unknown, an older store); per training
    store its `TRAINING_KEYS`; Table 1 and Table 2 (markdown); the episodes per method label (the oracle's with
    its key frames); the pose table of each method by label; sample renders, their generated images, prompts and
    titles."""

    profile: str
    rows: Sequence[Mapping[str, Any]]
    seconds: Mapping[str, Any]
    training: Mapping[str, Mapping[str, Any]]
    table1: str
    table2: str
    manip: Mapping[str, Mapping[str, np.ndarray]]
    oracle_label: str
    pose: Mapping[str, str] = field(default_factory=dict)
    samples: tuple[list[Any], list[Any], list[list[str]], list[str]] | None = None


def write_report(folder: Path, r: ReportInputs) -> Path:
    """`report.md` with its figures and videos in the local `folder`; returns the report's path."""
    out = [f"# DisCo benchmark report: profile `{r.profile}`", ""]
    out += ["## Dataset", "", "| stage | fingerprint | objects | skipped | build seconds |", "|---|---|---|---|---|"]
    seconds = {n: float(v) if isinstance(v, (int, float)) else None for n, v in r.seconds.items()}
    for row in r.rows:
        secs = seconds[row["stage"]]
        out.append(f"| {row['stage']} | `{row['fingerprint']}` | {row['objects']} | {row['skipped']} | "
                   f"{'–' if secs is None else f'{secs:.0f}'} |")
    total = sum(v for v in seconds.values() if v is not None)
    out += ["", "Per-stage build times as each store recorded them (a reused store keeps the time of the run that "
            f"built it); sum {total:.0f} s.", ""]
    if r.samples is not None:
        save_figure(generated_figure(*r.samples), folder / "generated.png")
        out += ["## Generated images", "", "![generated](generated.png)", ""]
    out += ["## Training", "", "| run | " + " | ".join(TRAINING_KEYS) + " |", "|---|---|---|---|---|---|"]
    for n, t in r.training.items():
        out.append(f"| {n} | " + " | ".join(str(round(t[k], 3)) if isinstance(t.get(k), float) else
                                            str(t.get(k, "–")) for k in TRAINING_KEYS) + " |")
    out += ["", "## Table 1: part segmentation", "", r.table1, ""]
    for label, text in r.pose.items():
        out += [f"### Pose errors: {label}", "", text, ""]
    out += ["## Table 2: manipulation", "", r.table2, "", "### Failure reasons", "", failure_table_markdown(r.manip)]
    oracle = r.manip[r.oracle_label]
    if key_frames_figure(oracle, folder / "key_frames.png") is not None:
        out += ["### Key frames (oracle, first candidate of each task)", "", "![key frames](key_frames.png)", ""]
    videos = episode_videos(oracle, folder, "episode")
    if videos:
        out += ["Videos: " + ", ".join(f"[{v.stem}]({v.name})" for v in videos), ""]
    path = folder / "report.md"
    path.write_text("\n".join(out))
    return path

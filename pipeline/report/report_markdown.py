"""`report.md` of `RunBenchmark` (docs/architecture.md): the dataset summary with per-stage build times, the
generated-image grid, the training table and each method's curves, Table 1 with each method's segmentation figures
and pose tables, Table 2 with the failure reasons, the
tolerance curve, the oracle's key frames and one MP4 per task. Everything arrives as values; the task reads the stores."""

from __future__ import annotations

import tempfile
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.choices import parse_choices
from pipeline.report.eval_tables import table1_markdown
from pipeline.report.figures import save_figure
from pipeline.report.generated_figure import generated_figure
from pipeline.report.learned_report import LearnedSummary, learned_markdown
from pipeline.report.manipulation_report import (
    episode_videos,
    failure_table_markdown,
    key_frames_figure,
    perception_table_markdown,
    table2_markdown,
)
from pipeline.report.tolerance_report import tolerance_figure, tolerance_markdown

TRAINING_KEYS = ("val_miou", "majority_miou", "epochs_run", "best_epoch", "seconds_per_epoch")
METHOD_RUNS: dict[str, dict[str, Any]] = {"baseline": {"method": "baseline"},
                                          "disco_no_distill": {"method": "disco", "distill_weight": 0.0},
                                          "disco": {"method": "disco"}}
"""the trained rows of Table 1: name -> TrainPerception parameters (feature dimension: its default)"""
TABLE1_COLUMNS = ("split", "feature_dim", "mAP", "AP50", "mIoU", "mAP_ci", "n_ap_classes")
"""what Table 1 reads of an evaluate store's summary rows"""
EPISODE_COLUMNS = ("task", "object_id", "split", "success", "failure", "detail", "estimate_offset")
"""what Table 2 and the failure table read of each manipulation store"""
FRAME_COLUMNS = ("frame_rgb", "frame_episode")
"""read from the oracle's store only: its recorded episodes are the report's key frames and videos"""
LEARNED_RUNS: dict[str, dict[str, Any]] = {"where2act": {"method": "where2act"}, "maniskill": {"method": "maniskill"}}
"""Table 2's learned baselines: name -> ManipulationBenchmark parameters (each also runs on the train split: its own
train objects)"""
def chosen_runs(text: str) -> tuple[dict[str, dict[str, Any]], dict[str, dict[str, Any]]]:
    """`RunBenchmark --methods` parsed (`parse_choices`: ValueError naming the choices for an unknown one): the
    perception rows asked for, in `METHOD_RUNS` order, and the learned baselines, in `LEARNED_RUNS` order."""
    chosen = parse_choices(text, [*METHOD_RUNS, *LEARNED_RUNS], "--methods")
    return ({n: p for n, p in METHOD_RUNS.items() if n in chosen},
            {n: p for n, p in LEARNED_RUNS.items() if n in chosen})


METHOD_LABELS = {"baseline": "baseline (GAPartNet)", "disco_no_distill": "disco, no distillation (w = 0)",
                 "disco": "disco", "oracle": "oracle (annotated poses)", "where2act": "where2act (interaction)",
                 "maniskill": "maniskill (behaviour cloning)"}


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
    tolerance: Mapping[tuple[float, float], Mapping[str, tuple[int, int]]] = field(default_factory=dict)
    """the tolerance curve: (metres, degrees) -> task -> (successes, episodes) (`tolerance_report`)"""
    figures: Mapping[str, Mapping[str, bytes]] = field(default_factory=dict)
    """method label -> file name -> PNG bytes of its training curves (`curves_*.png`) and segmentation figures
    (`segmentation_*.png`), from `method_figures`"""
    learned: Mapping[str, LearnedSummary] = field(default_factory=dict)
    """method label -> a learned baseline's data, training and own-train-objects episodes"""


def sample_views(render_rgb: Any, generated_rgb: Any, prompts: Any, category: np.ndarray, object_id: np.ndarray,
                 view_object: np.ndarray, n: int = 3) -> tuple[list[Any], list[Any], list[list[str]], list[str]] | None:
    """The report's sample images: `n` views evenly spaced over the generated store's rows (its rows are the
    render's views): their renders, generated images, prompts and titles ('category object'); None without any."""
    n_views = min(n, int(generated_rgb.shape[0]))
    if not n_views:
        return None
    views = np.linspace(0, int(generated_rgb.shape[0]) - 1, n_views).round().astype(int).tolist()
    return ([render_rgb[v] for v in views], [generated_rgb[v] for v in views], [list(prompts[v]) for v in views],
            [f"{category[view_object[v]]} {object_id[view_object[v]]}" for v in views])


def report_tables(evaluated: Mapping[str, Mapping[str, np.ndarray]], episodes: Mapping[str, Mapping[str, Any]]
                  ) -> tuple[str, str, dict[str, Mapping[str, Any]]]:
    """Table 1 from each method's evaluate summary rows (`TABLE1_COLUMNS`) and Table 2 from each method's
    episodes (the oracle's with its frames), both keyed by `METHOD_RUNS` name or 'oracle'; returns the two markdown
    tables and the episodes keyed by method label (what `ReportInputs` takes)."""
    table1 = table1_markdown([evaluation_row(METHOD_LABELS[n], c) for n, c in evaluated.items()])
    by_label = {METHOD_LABELS[n]: e for n, e in episodes.items()}
    return table1, table2_markdown(by_label), by_label


def stage_summary(stores: Mapping[str, tuple[str, int, int, Mapping[str, Any] | None]]
                  ) -> tuple[list[dict[str, Any]], dict[str, dict[str, Any]]]:
    """Upstream name -> (fingerprint, objects, skipped, stage meta) -> the summary rows (stage, fingerprint,
    objects, skipped; by name) and each training store's `TRAINING_KEYS` (the teacher's and perception_*)."""
    rows = [{"stage": n, "fingerprint": f, "objects": o, "skipped": k} for n, (f, o, k, _) in sorted(stores.items())]
    training = {n: {k: v for k, v in (m or {}).items() if k in TRAINING_KEYS} for n, (_, _, _, m) in
                sorted(stores.items()) if n == "teacher" or n.startswith("perception_")}
    return rows, training


def method_figures(folders: Mapping[str, tuple[Any, Any]]) -> dict[str, dict[str, bytes]]:
    """method name -> (perception store folder, evaluate store folder) (Paths or UPaths) -> label -> the report's
    file name -> bytes of the run's `curves.png` and the evaluation's `segmentation_<split>.png` that exist."""
    out: dict[str, dict[str, bytes]] = {}
    for n, (train, evaluate) in folders.items():
        files = {f"curves_{n}.png": train / "curves.png"}
        files.update({f"segmentation_{n}_{p.name.removeprefix('segmentation_')}": p
                      for p in sorted(evaluate.glob("segmentation_*.png"), key=lambda p: p.name)})
        out[METHOD_LABELS[n]] = {name: p.read_bytes() for name, p in files.items() if p.exists()}
    return out


def report_files(r: ReportInputs) -> dict[str, bytes]:
    """`write_report` into a temporary local folder (figures and videos are written with Path): every file by
    name, for the caller to put into the report store on whatever filesystem its root is."""
    with tempfile.TemporaryDirectory(prefix="report-") as tmp:
        write_report(Path(tmp), r)
        return {f.name: f.read_bytes() for f in sorted(Path(tmp).iterdir())}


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
    for label, files in r.figures.items():
        for name in (n for n in files if n.startswith("curves_")):
            out += [f"![training curves: {label}]({name})", ""]
    out += ["", "## Table 1: part segmentation", "", r.table1, ""]
    for label, files in r.figures.items():
        segs = [n for n in files if n.startswith("segmentation_")]
        if segs:
            out += [f"### Segmentation: {label}", "", *(f"![{n.removesuffix('.png')}]({n})" for n in segs), ""]
    for label, text in r.pose.items():
        out += [f"### Pose errors: {label}", "", text, ""]
    out += ["## Table 2: manipulation", "", r.table2, "", "### Failure reasons", "", failure_table_markdown(r.manip),
            "### What each method's estimate was", "",
            "Per episode the estimate's box centre against the true part's (the oracle's: its refinement by the "
            "observed points), and why the perception misses missed (`detail` in the manipulation store says it "
            "per episode).", "", perception_table_markdown(r.manip)]
    if r.learned:
        out += ["### Learned baselines: their data, training and own train objects", "",
                "Where2act learns from interaction trials in the exact oracle's train-split scenes, the behaviour-"
                "cloned policy from the exact oracle's successful train-split episodes; both then run on the same "
                "candidates, scenes and start states as every other method, and also on their own train objects "
                "(the last column: that they learned to act at all).", "", learned_markdown(r.learned)]
    if r.tolerance:
        save_figure(tolerance_figure(r.tolerance), folder / "tolerance.png")
        out += ["### Tolerance of the policies to pose error (oracle, train split)", "",
                "The oracle's part boxes (target and handles) each moved by the error of the column (a random "
                "direction and axis per episode, the same for every column), its joint and handle derived from the "
                "moved boxes; successes / episodes. The exact column runs every candidate, the others the "
                "candidates the exact oracle completed (in its scenes).", "", tolerance_markdown(r.tolerance),
                "![tolerance](tolerance.png)", ""]
    oracle = r.manip[r.oracle_label]
    if key_frames_figure(oracle, folder / "key_frames.png") is not None:
        out += ["### Key frames (oracle, first candidate of each task)", "", "![key frames](key_frames.png)", ""]
    videos = episode_videos(oracle, folder, "episode")
    if videos:
        out += ["Videos: " + ", ".join(f"[{v.stem}]({v.name})" for v in videos), ""]
    for files in r.figures.values():
        for name, data in files.items():
            (folder / name).write_bytes(data)
    path = folder / "report.md"
    path.write_text("\n".join(out))
    return path

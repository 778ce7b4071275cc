"""The manipulation part of the report (docs/conventions.md §11): Table 2 (success per task, seen / unseen, per
method, beside the seed's published rows), the key-frame figure and one MP4 per task."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.manipulation.targets import MISS_ABSENT, MISS_FAR
from pipeline.manipulation.task_spec import TASK_SPECS

PUBLISHED_TABLE2 = (
    ("Where2act (published)", ((69.9, 54.5), (44.4, 18.2), (78.7, 49.2), (82.2, 80.9))),
    ("ManiSkill (published)", ((32.9, 26.6), (27.8, 28.3), (53.9, 42.1), (65.5, 54.5))),
    ("GAPartNet (published)", ((95.0, 90.0), (70.0, 55.0), (90.0, 85.0), (100.0, 95.0))),
    ("DisCo (published)", ((90.0, 80.0), (80.0, 75.0), (90.0, 90.0), (95.0, 95.0))),
)
"""the seed's Table 2 (percent, seen / unseen categories) in the registered tasks' order: open drawer, open door, manipulate
handle, press button"""
TASK_TITLES = {"open_drawer": "Drawer", "open_door": "Door", "manipulate_handle": "Handle", "press_button": "Button"}
SET_UP_NOTE = (
    "Published rows: real GAPartNet objects (20 seen and 20 unseen per task), the seed's SAPIEN set-up, success "
    "rates of the methods that ran after the seed's oracle filter. This project's rows: the profile's generated "
    "objects (candidates per task and split as counted), the Panda at a fixed base with the object placed (doors "
    "wider than 0.5 m from the hinge scaled down to it) by docs/conventions.md §11, a door without a handle starting "
    "0.2 rad ajar, this project's scripted policies (GAPartNet released no manipulation code); the oracle row uses annotated poses on every "
    "drawn candidate (the profile's candidates per task and split and its spares), the other rows the first "
    "candidates per task and split the oracle completed, in draw order (n in brackets).")


def _rate(success: np.ndarray) -> str:
    return "–" if len(success) == 0 else f"{100 * float(np.mean(success)):.0f} ({len(success)})"


def table2_markdown(runs: Mapping[str, Mapping[str, np.ndarray]], splits: Sequence[str] = ("intra_test",
                                                                                          "outer_test")) -> str:
    """Markdown Table 2. `runs`: method label -> columns task, split, success of its manipulation store."""
    head = "| method | " + " | ".join(f"{TASK_TITLES[t]} seen | {TASK_TITLES[t]} unseen" for t in TASK_SPECS) + " |"
    lines = ["Success rate, percent (episodes)", "", head, "|" + "---|" * (1 + 2 * len(TASK_SPECS))]
    for label, cols in runs.items():
        task, split, success = (np.asarray(cols[k]) for k in ("task", "split", "success"))
        cells = [_rate(success[(task == t) & (split == s)]) for t in TASK_SPECS for s in splits]
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    for label, values in PUBLISHED_TABLE2:
        lines.append(f"| {label} | " + " | ".join(f"{v:.1f}" for pair in values for v in pair) + " |")
    return "\n".join(lines + ["", SET_UP_NOTE, ""])


def failure_table_markdown(runs: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    """Markdown counts of failure reasons per method and task."""
    lines = ["| method | task | failures |", "|---|---|---|"]
    for label, cols in runs.items():
        task, failure = np.asarray(cols["task"]), np.asarray(cols["failure"])
        for t in TASK_SPECS:
            reasons, counts = np.unique(failure[(task == t) & (failure != "")], return_counts=True)
            text = ", ".join(f"{r}: {c}" for r, c in zip(reasons, counts, strict=True)) or "–"
            lines.append(f"| {label} | {t} | {text} |")
    return "\n".join(lines) + "\n"


def perception_table_markdown(runs: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    """Markdown, per method and task: the episodes, how many had an estimate and the median distance of its centre
    from the true part's, and the perception misses by kind (no instance of the task's class predicted; the nearest
    one too far from the reach point). `runs`: method label -> columns task, failure, detail, estimate_offset."""
    lines = ["| method | task | episodes | estimated | median centre offset (cm) | miss: class not predicted | "
             "miss: too far |", "|---|---|---|---|---|---|---|"]
    for label, cols in runs.items():
        task, failure = np.asarray(cols["task"]), np.asarray(cols["failure"])
        offset = np.asarray(cols["estimate_offset"], np.float64)
        detail = [str(d) for d in np.asarray(cols["detail"])]  # the store's StringDType: compared as Python text
        absent = np.array([d.startswith(MISS_ABSENT) for d in detail], bool)
        far = np.array([d.startswith(MISS_FAR) for d in detail], bool)
        for t in TASK_SPECS:
            m = task == t
            miss = m & (failure == "perception miss")
            est = offset[m & np.isfinite(offset)]
            med = f"{100 * float(np.median(est)):.1f}" if len(est) else "–"
            lines.append(f"| {label} | {t} | {int(m.sum())} | {len(est)} | {med} | "
                         f"{int((miss & absent).sum())} | {int((miss & far).sum())} |")
    return "\n".join(lines) + "\n"


def episode_frames(cols: Mapping[str, np.ndarray]) -> dict[int, np.ndarray]:
    """episode row -> its key frames (F,H,W,3) uint8, from a manipulation store's frame columns."""
    rgb, ep = np.asarray(cols["frame_rgb"]), np.asarray(cols["frame_episode"])
    return {int(e): rgb[ep == e] for e in np.unique(ep)}


def key_frames_figure(cols: Mapping[str, np.ndarray], out: Path, per_row: int = 6) -> Path | None:
    """PNG strip per recorded episode (evenly spaced key frames, titled with the task, object and outcome)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = episode_frames(cols)
    if not frames:
        return None
    fig, axes = plt.subplots(len(frames), per_row, figsize=(2.0 * per_row, 2.2 * len(frames)), squeeze=False)
    for r, (e, f) in enumerate(sorted(frames.items())):
        pick = np.linspace(0, len(f) - 1, per_row).round().astype(int)
        for c, k in enumerate(pick):
            ax = axes[r, c]
            ax.imshow(f[k])
            ax.set_axis_off()
        ok = bool(np.asarray(cols["success"])[e])
        why = str(np.asarray(cols["failure"])[e])
        axes[r, 0].set_title(f"{cols['task'][e]} {cols['object_id'][e]}: {'success' if ok else why}", fontsize=8,
                             loc="left")
    fig.tight_layout()
    fig.savefig(out, dpi=80)
    plt.close(fig)
    return out


def write_mp4(frames: np.ndarray, out: Path, fps: int = 5) -> Path | None:
    """An MP4 (mp4v) of frames (F,H,W,3) uint8 RGB through OpenCV; None when OpenCV cannot write one."""
    import cv2

    if len(frames) == 0:
        return None
    h, w = frames.shape[1:3]
    fourcc = cv2.VideoWriter_fourcc(*"mp4v")  # type: ignore[attr-defined]
    writer = cv2.VideoWriter(str(out), fourcc, fps, (w, h))
    if not writer.isOpened():
        return None
    try:
        for f in frames:
            writer.write(np.ascontiguousarray(f[..., ::-1]))
    finally:
        writer.release()
    return out if out.is_file() and out.stat().st_size > 0 else None


def episode_videos(cols: Mapping[str, Any], folder: Path, prefix: str) -> list[Path]:
    """One MP4 per recorded episode (the first candidate of each task): `<prefix>_<task>.mp4`."""
    out = []
    for e, f in sorted(episode_frames(cols).items()):
        p = write_mp4(f, folder / f"{prefix}_{cols['task'][e]}.mp4")
        if p is not None:
            out.append(p)
    return out

"""The report's section on Table 2's learned baselines (docs/conventions.md §12, §13): how much interaction or
demonstration data each got, its training, and its episodes on its own `train` objects (does it act at all where
it learned?)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from pipeline.manipulation.task_spec import TASK_SPECS


@dataclass(frozen=True)
class LearnedSummary:
    """One learned baseline's data, training and own-train-objects figures, as text cells."""

    data: str
    training: str
    on_train: str


def _seconds(value: Any) -> str:
    return f"{float(value):.0f} s" if isinstance(value, (int, float)) else "? s"


def train_successes(cols: Mapping[str, np.ndarray]) -> str:
    """'k / n (task k/n, …)' of a manipulation store's `train`-split episodes (columns task, split, success)."""
    task, split, success = (np.asarray(cols[k]) for k in ("task", "split", "success"))
    on = split == "train"
    per = ", ".join(f"{t} {int(success[on & (task == t)].sum())}/{int((on & (task == t)).sum())}" for t in TASK_SPECS
                    if (on & (task == t)).any())
    return f"{int(success[on].sum())} / {int(on.sum())}" + (f" ({per})" if per else "")


def where2act_summary(trials: Mapping[str, Any], trials_seconds: Any, fit: Mapping[str, Any], fit_seconds: Any,
                      episodes: Mapping[str, np.ndarray]) -> LearnedSummary:
    """From the trials store's meta and build time, the where2act store's meta and build time, and its episodes."""
    pos = sum(dict(trials.get("n_positive", {})).values())
    data = (f"{trials.get('n_trials', 0)} interaction trials ({pos} positive) in {_seconds(trials_seconds)}, "
            f"{float(trials.get('seconds_per_trial', 0.0)):.2f} s a trial")
    training = (f"{fit.get('epochs_run', 0)} epochs (best {fit.get('best_epoch', 0)}) in {_seconds(fit_seconds)}; "
                f"critic validation accuracy {float(fit.get('val_accuracy', float('nan'))):.2f}")
    return LearnedSummary(data, training, train_successes(episodes))


def bc_summary(oracle_seconds: Any, fit: Mapping[str, Any], fit_seconds: Any, episodes: Mapping[str, np.ndarray]
               ) -> LearnedSummary:
    """From the behaviour-cloning store's meta and build time (and the oracle's train-split run's, which recorded
    the demonstrations), and its episodes."""
    pairs = int(fit.get("n_train_samples", 0)) + int(fit.get("n_val_samples", 0))
    data = (f"{fit.get('n_demonstrations', 0)} demonstrations ({pairs} observation-action pairs), recorded by the "
            f"oracle's train-split run ({_seconds(oracle_seconds)})")
    training = f"{fit.get('epochs_run', 0)} epochs (best {fit.get('best_epoch', 0)}) in {_seconds(fit_seconds)}"
    return LearnedSummary(data, training, train_successes(episodes))


def learned_markdown(rows: Mapping[str, LearnedSummary]) -> str:
    """Markdown table: method label -> its summary."""
    lines = ["| method | data | training | successes on its own train objects |", "|---|---|---|---|"]
    lines += [f"| {label} | {s.data} | {s.training} | {s.on_train} |" for label, s in rows.items()]
    return "\n".join(lines) + "\n"


def learned_summaries(labels: Mapping[str, str], trials: Mapping[str, Any], fits: Mapping[str, Mapping[str, Any]],
                      seconds: Mapping[str, Any], own: Mapping[str, Mapping[str, np.ndarray]]
                      ) -> dict[str, LearnedSummary]:
    """label -> summary of each learned baseline named in `labels` (name -> label): from the trials store's meta
    (`trials`, where2act's), each one's policy store meta (`fits`), the build seconds of the upstream stores by
    report name (`trials`, `policy_<name>`, `oracle_train`) and its own train-split episodes (`own`)."""
    out: dict[str, LearnedSummary] = {}
    for n, label in labels.items():
        if n == "where2act":
            out[label] = where2act_summary(trials, seconds.get("trials"), fits[n], seconds.get(f"policy_{n}"), own[n])
        else:
            out[label] = bc_summary(seconds.get("oracle_train"), fits[n], seconds.get(f"policy_{n}"), own[n])
    return out


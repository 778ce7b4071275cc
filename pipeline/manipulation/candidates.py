"""Which episodes a manipulation run holds, and how they add up (docs/conventions.md §11): the candidates per
task and split (the exact oracle runs a pool of `per_split + spares` draws), the first `per_split` of them the
oracle completed (every other method runs only those, as the seed keeps the objects its heuristics complete), and
the success rates."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import numpy as np

from pipeline.choices import parse_choices
from pipeline.manipulation.estimate_noise import EstimateNoise, parse_noise
from pipeline.manipulation.task_spec import TASK_SPECS
from pipeline.seeding import derive_seed

SPLIT_CHOICES = ("train", "intra_test", "outer_test")

Candidate = tuple[str, str, str, str, str]
"""(task, split, object_id, folder, link)"""



def candidates(object_id: np.ndarray, split: np.ndarray, path: np.ndarray, part_object: np.ndarray,
               part_class: np.ndarray, part_link: np.ndarray, splits: Sequence[str], per_split: int,
               root_seed: int) -> list[Candidate]:
    """Every candidate, in task, split, draw order: per task and split `per_split` objects drawn by seed from those
    of the split with a part of the task's class, each with one such part drawn by seed (as the seed selects its
    episodes at random). An object's rank and part come from (root seed, 'manipulation-candidates', task/object)
    alone, not from the assets order or the other objects. object_id, split, path (O,) the assets store's object
    table; part_object, part_class, part_link (P,) its part table."""
    out = []
    for task, spec in TASK_SPECS.items():
        for s in splits:
            drawn = []
            for o in np.flatnonzero(np.asarray(split) == s):
                links = part_link[(part_object == o) & (part_class == spec.part_class)]
                if len(links):
                    key = derive_seed(root_seed, "manipulation-candidates", f"{task}/{object_id[o]}")
                    drawn.append((key, str(object_id[o]), str(path[o]), str(sorted(map(str, links))[key % len(links)])))
            out += [(task, s, oid, folder, link) for _, oid, folder, link in sorted(drawn)[:per_split]]
    return out


def completed(task: np.ndarray, object_id: np.ndarray, link: np.ndarray, success: np.ndarray,
              placement: np.ndarray, pool: Sequence[Candidate] | None = None, per_split: int | None = None
              ) -> dict[tuple[str, str, str], list[float]]:
    """(task, object_id, link) -> placement (16 floats, the 4×4 row-major object pose) of the successful episodes
    of a run (the oracle's: the other methods' candidates, each in the oracle's scene). With `pool` (the candidates
    the run drew, in draw order) and `per_split`: only the first `per_split` successes of each task and split in
    draw order (the spares fill in for the draws the oracle failed, and are left out otherwise)."""
    won = {(str(t), str(o), str(lk)): [float(v) for v in np.asarray(T).ravel()]
           for t, o, lk, s, T in zip(task, object_id, link, success, placement, strict=True) if bool(s)}
    if pool is None or per_split is None:
        return won
    kept: dict[tuple[str, str, str], list[float]] = {}
    taken: dict[tuple[str, str], int] = {}
    for t, s, o, _, lk in pool:
        if (t, o, lk) in won and taken.get((t, s), 0) < per_split:
            kept[(t, o, lk)] = won[(t, o, lk)]
            taken[(t, s)] = taken.get((t, s), 0) + 1
    return kept


def success_rates(task: np.ndarray, split: np.ndarray, success: np.ndarray, splits: Sequence[str]
                  ) -> tuple[dict[str, dict[str, float]], dict[str, dict[str, int]]]:
    """Per task and split the success rate (NaN without episodes) and the number of episodes."""
    rate: dict[str, dict[str, float]] = {}
    count: dict[str, dict[str, int]] = {}
    for t in TASK_SPECS:
        rate[t], count[t] = {}, {}
        for s in splits:
            sel = (task == t) & (split == s)
            count[t][s] = int(sel.sum())
            rate[t][s] = float(success[sel].mean()) if sel.any() else float("nan")
    return rate, count


def parse_splits(text: str, choices: Sequence[str] = SPLIT_CHOICES) -> list[str]:
    """'intra_test,outer_test' -> the splits (`parse_choices`: ValueError for an unknown or empty list)."""
    return parse_choices(text, choices, "--splits")


def episodes(cands: Sequence[Candidate], done: Mapping[tuple[str, str, str], object] | None, root_seed: int
             ) -> list[tuple[str, Candidate, int, bool]]:
    """(key 'task/object/link', candidate, episode seed, recorded) of each episode to run: every candidate, or with
    `done` (the oracle's `completed`) only those; the first episode of each task is recorded. The seed comes from
    (root seed, 'manipulation', key) alone, so every method sees the same observation viewpoint."""
    out, first = [], set()
    for c in cands:
        task, _, oid, _, link = c
        if done is not None and (task, oid, link) not in done:
            continue
        key = f"{task}/{oid}/{link}"
        out.append((key, c, derive_seed(root_seed, "manipulation", key), task not in first))
        first.add(task)
    return out


def episode_args(cand: Candidate, seed: int, record: bool, method: str, settings: Mapping[str, Any],
                 estimate_noise: str, extra: Mapping[str, Any],
                 done: Mapping[tuple[str, str, str], list[float]] | None, demo_points: int = 0) -> dict[str, Any]:
    """The keyword arguments of `episode_item.run_candidate` for one episode: the candidate, its seed, whether it
    is recorded (never with box noise), the profile's `settings` (image_size, fov_deg, n_points, max_steps), the
    method's `extra` (`method_run.method_args`) and, with `done` (the exact oracle's `completed`), its placement;
    `demo_points` > 0 (the exact oracle): a train-split episode is also recorded as a demonstration of so many
    points an observation."""
    task, _, oid, folder, link = cand
    args = {"folder": folder, "link": link, "task": task, "method": method, "seed": seed, **settings,
            "record": record and parse_noise(estimate_noise).exact, "estimate_noise": estimate_noise, **extra}
    if done is not None:
        args["placement"] = done[(task, oid, link)]
    if demo_points > 0 and cand[1] == "train":
        args["demo_points"] = demo_points
    return args


def store_candidates(read: Callable[[str], Any], splits: Sequence[str], per_split: int, root_seed: int
                     ) -> list[Candidate]:
    """`candidates` from the assets store's arrays, `read(name)` each."""
    oid, split, path, po, pc, pl = (np.asarray(read(k)) for k in ("object_id", "split", "path", "part_object",
                                                                  "part_class", "part_link"))
    return candidates(oid, split, path, po, pc, pl, splits, per_split, root_seed)


def store_completed(read: Callable[[str], Any], pool: Sequence[Candidate] | None = None,
                    per_split: int | None = None) -> dict[tuple[str, str, str], list[float]]:
    """`completed` from the exact oracle's store arrays, `read(name)` each."""
    task, oid, link, success, placement = (np.asarray(read(k)) for k in ("task", "object_id", "link", "success",
                                                                         "placement"))
    return completed(task, oid, link, success, placement, pool, per_split)


def stage_episodes(read_assets: Callable[[str], Any], read_oracle: Callable[[str], Any] | None,
                   splits: Sequence[str], per_split: int, spares: int, root_seed: int
                   ) -> tuple[list[tuple[str, Candidate, int, bool]], dict[tuple[str, str, str], list[float]] | None]:
    """A run's `episodes` and the exact oracle's `completed` (None without `read_oracle`, the exact oracle's own
    run): the pool of `per_split + spares` draws per task and split from the assets store, and with the oracle's
    store only the first `per_split` it completed of each."""
    pool = store_candidates(read_assets, splits, per_split + spares, root_seed)
    done = store_completed(read_oracle, pool, per_split) if read_oracle is not None else None
    return episodes(pool, done, root_seed), done


def method_params(params: dict[str, Any], method: str, noise: EstimateNoise) -> dict[str, Any]:
    """A ManipulationBenchmark's parameters as its fingerprint reads them: the noise as numbers ('0.02,10' is
    '0.020,10.0'); no perception network settings for the oracle and the learned baselines (they do not change
    their episodes), no distillation weight for the baseline."""
    params = {**params, "estimate_noise": [noise.shift, noise.turn]}
    no_net = ("feature_dim", "distill_weight")
    drop = {"oracle": no_net, "where2act": no_net, "maniskill": no_net, "baseline": ("distill_weight",)}.get(method, ())
    return {k: v for k, v in params.items() if k not in drop}

"""`python -m bench.tolerance ASSETS_STORE [--splits train] [--per-split 4] [--cells '0,0;0.02,10'] [--workers 2]
[--perception NAME=PERCEPTION_STORE,...] [--profile quick]`: the oracle's success per task and cell of box error on
an assets store's candidates, outside the DAG (the README's tolerance table was measured with it), and with
`--perception` each trained network's success on the same candidates. Each episode runs
`pipeline.manipulation.episode_item.run_candidate` exactly as `ManipulationBenchmark --method oracle
--estimate-noise CELL` (or `--method` of the network's store) does, with the same candidates and seeds: the exact
oracle on every candidate, each noisy cell and each network on the exact oracle's successes, in its placements,
with the profile's observation and pose-fit settings. The rows go to stdout as JSON lines, the tables to the log.
Not part of `make bench` (minutes per cell on 2 cores)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

log = logging.getLogger("bench.tolerance")


Job = tuple[tuple[str, str, str, str, str], int, str, dict[str, Any], list[float] | None]
"""(candidate, episode seed, cell or method name, `run_candidate`'s settings and method arguments, placement)"""


def _episode(job: Job) -> dict[str, Any]:
    from pipeline.manipulation.episode_item import run_candidate

    (task, split, oid, folder, link), seed, cell, args, placed = job
    row, _ = run_candidate(folder, link, task, seed=seed, record=False, placement=placed, **args)
    T = np.asarray(row["placement"])[0]
    return {"task": task, "split": split, "object_id": oid, "link": link, "cell": cell,
            "success": bool(row["success"][0]), "failure": str(row["failure"][0]),
            "placement": None if not np.isfinite(T).all() else T.ravel().tolist()}


def _perception(spec: str, profile: Any) -> dict[str, dict[str, Any]]:
    """'baseline=STORE,disco=STORE' -> name -> `run_candidate`'s method arguments (the store's method and network,
    the profile's pose fit)."""
    import zarr

    from pipeline.evaluation.inference import perception_args

    out = {}
    for item in filter(None, spec.split(",")):
        name, _, path = item.partition("=")
        meta = dict(zarr.open_group(path, mode="r").attrs["stage_meta"])
        out[name] = {"method": str(meta["method"]),
                     **perception_args(path, meta, profile)}
    return out


def main(argv: list[str]) -> int:
    import zarr

    from pipeline.manipulation.candidates import candidates, completed, episodes, parse_splits
    from pipeline.manipulation.estimate_noise import parse_noise
    from pipeline.report.tolerance_report import grid_cells, success_by_cell, tolerance_markdown
    from schemas.profile import get_profile

    ap = argparse.ArgumentParser(prog="python -m bench.tolerance", description=__doc__)
    ap.add_argument("assets", help="an assets store (<root>/assets/<fingerprint>.zarr)")
    ap.add_argument("--splits", default="train")
    ap.add_argument("--per-split", type=int, default=4)
    ap.add_argument("--spares", type=int, default=0, help="more draws per task and split the exact oracle runs "
                    "(the profile's manipulation_spares): the noisy cells get its first --per-split successes")
    ap.add_argument("--cells", default="0,0;0.02,0;0,10;0.02,10", help="';'-separated METRES,DEGREES")
    ap.add_argument("--seed", type=int, default=0, help="the root seed (luigi.cfg's)")
    ap.add_argument("--profile", default="quick", help="the profile whose observation, step budget and pose-fit "
                    "settings the episodes use")
    ap.add_argument("--perception", default="", help="comma-separated NAME=PERCEPTION_STORE: networks to run on "
                    "the exact oracle's successes")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tasks", default="", help="comma-separated tasks to run (default: all four)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cells = a.cells.split(";")
    grid = grid_cells(cells)  # a bad cell fails here, before any episode
    prof = get_profile(a.profile)
    nets = _perception(a.perception, prof)  # an unreadable store fails here too
    settings = {"image_size": prof.image_size, "fov_deg": prof.fov_deg, "n_points": prof.n_points,
                "max_steps": prof.manipulation_max_steps}
    g = zarr.open_group(a.assets, mode="r")
    oid, split, path, po, pc, pl = (np.asarray(g[k]) for k in ("object_id", "split", "path", "part_object",
                                                               "part_class", "part_link"))
    cands = candidates(oid, split, path, po, pc, pl, parse_splits(a.splits), a.per_split + a.spares, a.seed)
    cands = [c for c in cands if not a.tasks or c[0] in a.tasks.split(",")]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(a.workers) as ex:
        # the exact oracle first, on every candidate; each noisy cell then on its successes, in its placements
        oracle = {**settings, "method": "oracle"}
        exact: list[Job] = [(c, seed, "0,0", oracle, None) for _, c, seed, _ in episodes(cands, None, a.seed)]
        for row in ex.map(_episode, exact):
            rows.append(row)
        task, oid_, link, ok = (np.array([r[k] for r in rows]) for k in ("task", "object_id", "link", "success"))
        placed = np.array([np.full(16, np.nan) if r["placement"] is None else r["placement"] for r in rows])
        won = completed(task, oid_, link, ok, placed, cands, a.per_split)
        later: list[Job] = [(c, seed, cell, {**oracle, "estimate_noise": cell}, won[(c[0], c[2], c[4])])
                            for cell in cells if not parse_noise(cell).exact
                            for _, c, seed, _ in episodes(cands, won, a.seed)]
        later += [(c, seed, name, {**settings, **net}, won[(c[0], c[2], c[4])]) for name, net in nets.items()
                  for _, c, seed, _ in episodes(cands, won, a.seed)]
        rows += list(ex.map(_episode, later))
    for row in rows:
        print(json.dumps({k: v for k, v in row.items() if k != "placement"}), flush=True)  # noqa: T201
    by = {c: {k: np.array([r[k] for r in rows if r["cell"] == (cell if not parse_noise(cell).exact else "0,0")])
              for k in ("task", "success")} for c, cell in zip(grid, cells, strict=True)}
    log.info("\n%s", tolerance_markdown(success_by_cell(by)))
    for name in nets:
        mine = [r for r in rows if r["cell"] == name]
        for t in sorted({r["task"] for r in mine}):
            for sp in sorted({r["split"] for r in mine}):
                sel = [r for r in mine if r["task"] == t and r["split"] == sp]
                if sel:
                    fails = sorted({r["failure"] for r in sel if not r["success"]})
                    log.info("%s %s %s: %d / %d  (%s)", name, t, sp, sum(r["success"] for r in sel), len(sel),
                             ", ".join(fails))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

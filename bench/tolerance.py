"""`python -m bench.tolerance ASSETS_STORE [--splits train] [--per-split 4] [--cells '0,0;0.02,10'] [--workers 2]`:
the oracle's success per task and cell of box error on an assets store's candidates, outside the DAG (the README's
tolerance table was measured with it). Each episode runs `pipeline.manipulation.episode.run_episode` exactly as
`ManipulationBenchmark --method oracle --estimate-noise CELL` does, with the same candidates and seeds (the exact
oracle on every candidate, each noisy cell on the exact oracle's successes, in its placements); the rows go
to stdout as JSON lines, the table to the log. Not part of `make bench` (minutes per cell on 2 cores)."""

from __future__ import annotations

import argparse
import json
import logging
import sys
from concurrent.futures import ProcessPoolExecutor
from typing import Any

import numpy as np

log = logging.getLogger("bench.tolerance")


def _episode(job: tuple[tuple[str, str, str, str, str], int, str, int, list[float] | None]) -> dict[str, Any]:
    from pipeline.manipulation.episode import Episode, run_episode
    from pipeline.manipulation.estimate_noise import parse_noise

    (task, split, oid, folder, link), seed, cell, size, placed = job
    placement = None if placed is None else np.asarray(placed).reshape(4, 4)
    r = run_episode(Episode(folder, link, task, seed, size, 35.0, parse_noise(cell), placement))
    return {"task": task, "split": split, "object_id": oid, "link": link, "cell": cell,
            "success": bool(r.outcome.success), "failure": r.outcome.failure,
            "placement": None if r.placement is None else r.placement.ravel().tolist()}


def main(argv: list[str]) -> int:
    import zarr

    from pipeline.manipulation.candidates import candidates, episodes, parse_splits
    from pipeline.manipulation.estimate_noise import parse_noise
    from pipeline.report.tolerance_report import grid_cells, success_by_cell, tolerance_markdown

    ap = argparse.ArgumentParser(prog="python -m bench.tolerance", description=__doc__)
    ap.add_argument("assets", help="an assets store (<root>/assets/<fingerprint>.zarr)")
    ap.add_argument("--splits", default="train")
    ap.add_argument("--per-split", type=int, default=4)
    ap.add_argument("--cells", default="0,0;0.02,0;0,10;0.02,10", help="';'-separated METRES,DEGREES")
    ap.add_argument("--seed", type=int, default=0, help="the root seed (luigi.cfg's)")
    ap.add_argument("--image-size", type=int, default=800)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--tasks", default="", help="comma-separated tasks to run (default: all four)")
    a = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    cells = a.cells.split(";")
    grid = grid_cells(cells)  # a bad cell fails here, before any episode
    g = zarr.open_group(a.assets, mode="r")
    oid, split, path, po, pc, pl = (np.asarray(g[k]) for k in ("object_id", "split", "path", "part_object",
                                                               "part_class", "part_link"))
    cands = candidates(oid, split, path, po, pc, pl, parse_splits(a.splits), a.per_split, a.seed)
    cands = [c for c in cands if not a.tasks or c[0] in a.tasks.split(",")]
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(a.workers) as ex:
        # the exact oracle first, on every candidate; each noisy cell then on its successes, in its placements
        exact = [(c, seed, "0,0", a.image_size, None) for _, c, seed, _ in episodes(cands, None, a.seed)]
        for row in ex.map(_episode, exact):
            rows.append(row)
        won = {(r["task"], r["object_id"], r["link"]): r["placement"] for r in rows if r["success"]}
        noisy = [(c, seed, cell, a.image_size, won[(c[0], c[2], c[4])]) for cell in cells if not parse_noise(cell).exact
                 for _, c, seed, _ in episodes(cands, won, a.seed)]
        rows += list(ex.map(_episode, noisy))
    for row in rows:
        print(json.dumps({k: v for k, v in row.items() if k != "placement"}), flush=True)  # noqa: T201
    by = {c: {k: np.array([r[k] for r in rows if r["cell"] == (cell if not parse_noise(cell).exact else "0,0")])
              for k in ("task", "success")} for c, cell in zip(grid, cells, strict=True)}
    log.info("\n%s", tolerance_markdown(success_by_cell(by)))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

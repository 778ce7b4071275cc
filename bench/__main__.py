"""`python -m bench [name ...]`: run the benchmarks and print one line each (ratios against same-run references)."""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from bench import assets, dataset, evaluation, generate, learned, manipulation, perception, runner, scaleout, store_io

SUITES = {"store": store_io.run, "assets": assets.run, "dataset": dataset.run,
          "generate": generate.run, "runner": runner.run, "perception": perception.run, "evaluation": evaluation.run,
          "manipulation": manipulation.run, "learned": learned.run,
          "scaleout": scaleout.run}


def main(argv: list[str]) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    logging.getLogger("stores").setLevel(logging.WARNING)
    chosen = argv or list(SUITES)
    rows = []
    for name in chosen:
        logging.getLogger("bench").info("== %s", name)
        rows += SUITES[name]()
    out = Path("artifacts/bench")
    out.mkdir(parents=True, exist_ok=True)
    (out / "latest.json").write_text(json.dumps(rows, indent=1, default=str))
    logging.getLogger("bench").info("results written to %s", out / "latest.json")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

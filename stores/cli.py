"""Store maintenance from the command line: `python -m stores.cli {list,clean-stage,clean-tmp}`."""

from __future__ import annotations

import argparse
import logging
import shutil
import sys
from pathlib import Path

from stores import layout
from stores.config import store_root
from stores.fspath import rmtree
from stores.locks import clean_abandoned_partials
from stores.notebook import list as list_stores

log = logging.getLogger("stores.cli")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(prog="python -m stores.cli")
    ap.add_argument("--root", default=None, help="store root (default: $DISCO_STORE_ROOT or luigi.cfg)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="every store under the root")
    cs = sub.add_parser("clean-stage", help="delete every store of one stage (it is rebuilt on the next run)")
    cs.add_argument("stage")
    sub.add_parser("clean-tmp", help="delete what crashed runs left: stale temporaries, and on a non-local root "
                   "partial in-place writes that no live run holds the lock of")
    args = ap.parse_args(argv)
    root = store_root(args.root)

    if args.cmd == "list":
        for row in list_stores(root):
            state = "ok" if row["valid"] else f"BROKEN ({row.get('problem')})"
            log.info("%-12s %s %s %s", row["stage"], row["fingerprint"], "latest" if row["latest"] else "      ", state)
        return 0
    if args.cmd == "clean-stage":
        d = layout.stage_dir(root, args.stage)
        if not d.is_dir():
            log.info("nothing to clean: %s does not exist", d)
            return 0
        if isinstance(d, Path) and isinstance(root, Path) and d.resolve().parent != root.resolve():
            log.error("refusing to delete %s: not directly under the store root %s", d, root)
            return 2
        if args.stage in ("", ".", "..") or "/" in args.stage:
            log.error("refusing to delete %r: not a stage name", args.stage)
            return 2
        if isinstance(d, Path):
            shutil.rmtree(d)  # errors (permissions, a busy mount) are reported, not swallowed
        else:
            rmtree(d)
        log.info("deleted %s", d)
        return 0
    if args.cmd == "clean-tmp":
        n = 0
        for stage in layout.list_stages(root):
            for p in [*layout.clean_stale_temporaries(root, stage), *clean_abandoned_partials(root, stage)]:
                log.info("deleted %s", p)
                n += 1
        log.info("%d stale temporaries and partial writes deleted", n)
        return 0
    return 2


if __name__ == "__main__":
    sys.exit(main())

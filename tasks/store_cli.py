"""Store maintenance from the command line: `python -m tasks.store_cli {list,clean-stage,clean-tmp}`."""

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

log = logging.getLogger("disco.store_cli")


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(prog="python -m tasks.store_cli")
    ap.add_argument("--root", default=None, help="store root (default: $DISCO_STORE_ROOT or luigi.cfg)")
    sub = ap.add_subparsers(dest="cmd", required=True)
    sub.add_parser("list", help="every store under the root")
    sub.add_parser("clean-stage", help="delete every store of one stage (it is rebuilt on the next run)"
                   ).add_argument("stage")
    sub.add_parser("clean-tmp", help="delete what crashed runs left: stale temporaries, and on a non-local root "
                   "partial in-place writes that no live run holds the lock of")
    args = ap.parse_args(argv)
    root = store_root(args.root)
    if args.cmd == "list":
        for row in list_stores(root):
            state = "ok" if row["valid"] else f"BROKEN ({row.get('problem')})"
            log.info("%-12s %s %s %s", row["stage"], row["fingerprint"], "latest" if row["latest"] else "      ", state)
    elif args.cmd == "clean-stage":
        d = layout.stage_dir(root, args.stage)
        if args.stage in ("", ".", "..") or "/" in args.stage or (
                isinstance(d, Path) and isinstance(root, Path) and d.resolve().parent != root.resolve()):
            log.error("refusing to delete %s: not a stage folder directly under the store root %s", d, root)
            return 2
        if not d.is_dir():
            log.info("nothing to clean: %s does not exist", d)
            return 0
        if isinstance(d, Path):
            shutil.rmtree(d)  # errors (permissions, a busy mount) are reported, not swallowed
        else:
            rmtree(d)
        log.info("deleted %s", d)
    else:
        removed = [p for stage in layout.list_stages(root)
                   for p in [*layout.clean_stale_temporaries(root, stage), *clean_abandoned_partials(root, stage)]]
        for p in removed:
            log.info("deleted %s", p)
        log.info("%d stale temporaries and partial writes deleted", len(removed))
    return 0


if __name__ == "__main__":
    sys.exit(main())

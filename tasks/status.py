"""`make status`: one row per stage: current fingerprint for the profile, cached or not, when it was made."""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

import tasks
from stores import StoreError, open_store
from stores.store import _validate, resolve


def status_rows(profile: str | None = None, root: str | None = None) -> list[dict[str, str]]:
    rows = []
    for stage, cls in tasks.all_stage_tasks().items():
        kwargs: dict[str, Any] = {}
        if profile:
            kwargs["profile"] = profile
        if root:
            kwargs["store_root"] = root
        try:
            task = cls(**kwargs)
            fp = task.fingerprint
        except Exception as exc:  # noqa: BLE001 - a stage that needs parameters (e.g. an import root)
            rows.append({"stage": stage, "task": cls.__name__, "fingerprint": "-", "cached": "-",
                         "created": f"({type(exc).__name__}: needs parameters)"})
            continue
        path = resolve(stage, fp, task.root)
        problem = _validate(path, stage, "quick")
        created = "-"
        if problem is None:
            try:
                created = open_store(stage, fp, task.root, verify="none").meta.created_at.strftime("%Y-%m-%d %H:%M:%S")
            except StoreError:
                pass
        cached = "yes" if problem is None else ("no" if "missing" in problem[0] else "BROKEN")
        rows.append({"stage": stage, "task": cls.__name__, "fingerprint": fp, "cached": cached, "created": created})
    return rows


def format_table(rows: list[dict[str, str]]) -> str:
    cols = ["stage", "task", "fingerprint", "cached", "created"]
    widths = {c: max(len(c), *(len(r[c]) for r in rows)) if rows else len(c) for c in cols}
    head = "  ".join(c.ljust(widths[c]) for c in cols)
    lines = [head, "  ".join("-" * widths[c] for c in cols)]
    lines += ["  ".join(r[c].ljust(widths[c]) for c in cols) for r in rows]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.WARNING)
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--profile", default=None)
    ap.add_argument("--store-root", default=None)
    args = ap.parse_args(argv)
    profile = args.profile or tasks.config.default_profile()
    from stores import store_root

    sys.stdout.write(f"profile: {profile}   store root: {store_root(args.store_root)}\n")
    sys.stdout.write(format_table(status_rows(profile, args.store_root)) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

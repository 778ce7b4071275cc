"""Pipeline-wide Luigi configuration: `[pipeline] profile`, `seed`, and the logging of a run."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import luigi

from stores.config import REPO_ROOT, read_cfg


class pipeline(luigi.Config):  # noqa: N801 - luigi maps the section name [pipeline] to this class name
    profile = luigi.Parameter(default="quick", description="smoke | quick | paper")
    log_dir = luigi.Parameter(default="artifacts/logs", description="one log file per run is written here")


def default_profile() -> str:
    return os.environ.get("DISCO_PROFILE") or pipeline().profile


_LOG_FILE: Path | None = None
_CONFIGURED = False


def setup_run_log() -> Path | None:
    """Once per process: send the pipeline's own loggers to the terminal, and everything (Luigi's lines too) to a
    per-run log file `<log_dir>/run-<time>-<pid>.log` unless DISCO_NO_LOG_FILE is set. Returns the file."""
    global _LOG_FILE, _CONFIGURED
    if _CONFIGURED:
        return _LOG_FILE
    _CONFIGURED = True
    root = logging.getLogger()
    if root.level > logging.INFO or root.level == logging.NOTSET:
        root.setLevel(logging.INFO)
    # The pipeline's own loggers go to the terminal; Luigi's have their own console handler.
    if not any(isinstance(h, logging.StreamHandler) and not isinstance(h, logging.FileHandler)
               for h in root.handlers):
        console = logging.StreamHandler()
        console.setLevel(logging.INFO)
        console.setFormatter(logging.Formatter("%(levelname)s: %(name)s: %(message)s"))
        console.addFilter(lambda rec: not rec.name.startswith("luigi"))
        root.addHandler(console)
    if os.environ.get("DISCO_NO_LOG_FILE") or os.environ.get("DISCO_DASK_WORKER"):
        return None
    d = Path(read_cfg("pipeline", "log_dir", "artifacts/logs") or "artifacts/logs")
    if not d.is_absolute():
        d = REPO_ROOT / d
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError:
        return None
    _LOG_FILE = d / f"run-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.log"
    handler = logging.FileHandler(_LOG_FILE)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    handler.setLevel(logging.DEBUG)
    root.addHandler(handler)
    for name in ("luigi", "luigi-interface"):
        lg = logging.getLogger(name)
        if not lg.propagate:
            lg.addHandler(handler)
    return _LOG_FILE

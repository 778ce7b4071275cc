"""Where stores live: `DISCO_STORE_ROOT`, else `luigi.cfg [stores] root`, else `artifacts/stores`."""

from __future__ import annotations

import configparser
import os
from pathlib import Path

from stores.fspath import Location, StorePath, as_location

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ROOT = "artifacts/stores"
ENV_ROOT = "DISCO_STORE_ROOT"


def read_cfg(section: str, key: str, default: str | None = None) -> str | None:
    """Read one value from luigi.cfg (repo root, cwd, or $LUIGI_CONFIG_PATH; later files win)."""
    extra = os.environ.get("LUIGI_CONFIG_PATH")
    paths = [REPO_ROOT / "luigi.cfg", Path.cwd() / "luigi.cfg", *([Path(extra)] if extra else [])]
    parser = configparser.ConfigParser()
    parser.read([str(p) for p in paths if p.is_file()])
    return parser.get(section, key, fallback=default)


def store_root(root: Location | None = None) -> StorePath:
    """Resolve the store root. An explicit `root` wins, then $DISCO_STORE_ROOT, then luigi.cfg, then the default.

    Relative paths are taken relative to the repository root, so the answer does not depend on the cwd. A local
    fsspec URL (`file://...`, `local://...`) gives a plain `Path`; any other fsspec URL (`memory://...`, object
    storage such as `s3://bucket/prefix`) gives a `upath.UPath` (see `stores.fspath`).
    """
    value = root if root is not None else os.environ.get(ENV_ROOT) or read_cfg("stores", "root", DEFAULT_ROOT)
    try:
        loc = as_location(value or DEFAULT_ROOT)
    except (ImportError, ValueError) as exc:  # unknown protocol, or its fsspec package is not installed
        raise ValueError(f"store root {str(value)!r}: fsspec cannot open it ({exc}); install the fsspec backend for "
                         "that protocol (e.g. `pip install s3fs` for s3://) or give a local path") from exc
    if not isinstance(loc, Path):
        return loc
    path = loc.expanduser()
    return path if path.is_absolute() else REPO_ROOT / path

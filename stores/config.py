"""Where stores live: `DISCO_STORE_ROOT`, else `luigi.cfg [stores] root`, else `artifacts/stores`."""

from __future__ import annotations

import configparser
import os
from pathlib import Path

from stores.fspath import FsPath, StorePath, as_location

REPO_ROOT = Path(__file__).resolve().parent.parent
DEFAULT_ROOT = "artifacts/stores"
ENV_ROOT = "DISCO_STORE_ROOT"


def _luigi_cfg_paths() -> list[Path]:
    paths = [REPO_ROOT / "luigi.cfg", Path.cwd() / "luigi.cfg"]
    extra = os.environ.get("LUIGI_CONFIG_PATH")
    if extra:
        paths.append(Path(extra))
    return paths


def read_cfg(section: str, key: str, default: str | None = None) -> str | None:
    """Read one value from luigi.cfg (repo root, cwd, or $LUIGI_CONFIG_PATH; later files win)."""
    parser = configparser.ConfigParser()
    parser.read([str(p) for p in _luigi_cfg_paths() if p.is_file()])
    return parser.get(section, key, fallback=default)


def store_root(root: str | os.PathLike[str] | FsPath | None = None) -> StorePath:
    """Resolve the store root. An explicit `root` wins, then $DISCO_STORE_ROOT, then luigi.cfg, then the default.

    Relative paths are taken relative to the repository root, so the answer does not depend on the cwd. A local
    fsspec URL (`file://...`, `local://...`) gives a plain `Path`; any other fsspec URL (`memory://...`, object
    storage such as `s3://bucket/prefix`) gives an `FsPath` (see `stores.fspath`).
    """
    if isinstance(root, FsPath):
        return root
    value = str(root) if root is not None else os.environ.get(ENV_ROOT) or read_cfg("stores", "root", DEFAULT_ROOT)
    assert value is not None
    try:
        loc = as_location(value)
    except (ImportError, ValueError) as exc:  # unknown protocol, or its fsspec package is not installed
        raise ValueError(f"store root {value!r}: fsspec cannot open it ({exc}); install the fsspec backend for "
                         "that protocol (e.g. `pip install s3fs` for s3://) or give a local path") from exc
    if isinstance(loc, FsPath):
        return loc
    path = loc.expanduser()
    if not path.is_absolute():
        path = REPO_ROOT / path
    return path

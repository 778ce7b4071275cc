"""Where stores live: `DISCO_STORE_ROOT`, else `luigi.cfg [stores] root`, else `artifacts/stores`."""

from __future__ import annotations

import configparser
import os
from pathlib import Path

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


def store_root(root: str | os.PathLike[str] | None = None) -> Path:
    """Resolve the store root. An explicit `root` wins, then $DISCO_STORE_ROOT, then luigi.cfg, then the default.

    Relative paths are taken relative to the repository root, so the answer does not depend on the cwd. An fsspec
    URL is accepted when it names a local filesystem (`file://...`, `local://...`); other protocols (object storage,
    `memory://`) are refused with a clear error: the store layer needs POSIX rename, fsync and flock today.
    """
    value = str(root) if root is not None else os.environ.get(ENV_ROOT) or read_cfg("stores", "root", DEFAULT_ROOT)
    assert value is not None
    if "://" in value:
        from fsspec.core import url_to_fs

        fs, local = url_to_fs(value)
        if not getattr(fs, "local_file", False):
            raise ValueError(f"store root {value!r}: only local fsspec filesystems (file://, local://) are supported "
                             "yet; mount remote storage and give its path instead")
        value = local
    path = Path(value).expanduser()
    if not path.is_absolute():
        path = REPO_ROOT / path
    return path

"""Store locations on any fsspec filesystem.

A location is a plain `pathlib.Path` when it is local (a path, `file://...`, `local://...`) and a `upath.UPath`
otherwise (`memory://...`, `s3://...`): both have the `pathlib` API, so the store code is written once. What differs
is here: `rename_is_atomic`, `is_process_local`, `rmtree`, `file_sizes`, `mtime`.

Local mirrors: SAPIEN reads object folders from a local disk and a run's per-object work area must be local, so for
a non-local root those live under the local directory (`DISCO_LOCAL_DIR`, else `luigi.cfg [stores] local_dir`, else
`artifacts/local`) at `<local>/<protocol>/<path>`. `materialise(location)` downloads a folder there once;
`publish(folder, location)` uploads one.
"""

from __future__ import annotations

import os
import shutil
import uuid
from pathlib import Path

from upath import UPath

ENV_LOCAL_DIR = "DISCO_LOCAL_DIR"
DEFAULT_LOCAL_DIR = "artifacts/local"

StorePath = Path | UPath
"""Where a store (or the root, or any file in a store) is: a local `Path`, or a `UPath` on another filesystem."""
Location = str | os.PathLike[str] | StorePath
"""What may name a location: a `StorePath`, a path or an fsspec URL."""


def as_location(value: Location) -> StorePath:
    """A `Path` for local places (plain paths, `file://`, `local://`), else a `UPath`."""
    if isinstance(value, Path):
        return value
    if not isinstance(value, UPath):
        if "://" not in str(value):
            return Path(value)
        value = UPath(str(value))
    return Path(value.path) if getattr(value.fs, "local_file", False) else value


def rename_is_atomic(p: StorePath) -> bool:
    """True where a directory rename is atomic (POSIX); elsewhere a completion marker written last replaces it."""
    return isinstance(p, Path)


def is_process_local(p: StorePath) -> bool:
    """True for roots only this process can see (`memory://`): other processes (Dask workers) cannot read them."""
    return not isinstance(p, Path) and p.protocol == "memory"


def rmtree(p: StorePath) -> None:
    """Remove a directory tree (or a file); nothing happens when it is already gone."""
    if not isinstance(p, Path):
        try:
            p.fs.rm(p.path, recursive=True)
        except FileNotFoundError:
            pass
    elif p.is_dir() and not p.is_symlink():
        shutil.rmtree(p, ignore_errors=True)
    else:
        p.unlink(missing_ok=True)


def file_sizes(store: StorePath) -> dict[str, int]:
    """Relative POSIX path -> size in bytes of every file under `store` (one listing; cheap on object storage)."""
    if isinstance(store, Path):
        return {f.relative_to(store).as_posix(): f.stat().st_size for f in store.rglob("*") if f.is_file()}
    base = store.path.strip("/")
    return {str(name).strip("/")[len(base):].lstrip("/"): int(info.get("size") or 0)
            for name, info in store.fs.find(store.path, detail=True).items() if info.get("type") != "directory"}


def mtime(p: StorePath) -> float:
    """Modification time of a file; its creation time where the filesystem records only that (`memory://`)."""
    st = p.stat()
    return float(st.st_mtime or getattr(st, "st_birthtime", 0.0))


# -- local mirrors of non-local locations --------------------------------------------------------------------------
def local_dir() -> Path:
    """Root of the local mirrors: $DISCO_LOCAL_DIR, else luigi.cfg [stores] local_dir, else artifacts/local."""
    from stores.config import REPO_ROOT, read_cfg

    value = os.environ.get(ENV_LOCAL_DIR) or read_cfg("stores", "local_dir", DEFAULT_LOCAL_DIR) or DEFAULT_LOCAL_DIR
    p = Path(value).expanduser()
    return p if p.is_absolute() else REPO_ROOT / p


def local_mirror(location: Location) -> Path:
    """The local place that stands for `location`: itself when local, else `<local dir>/<protocol>/<path>`."""
    loc = as_location(location)
    return loc if isinstance(loc, Path) else local_dir() / loc.protocol / loc.path.strip("/")


def materialise(location: Location) -> Path:
    """A local folder with the content of `location` (an object folder in a store): the location itself when local,
    else its mirror, downloaded once (into a temporary, then renamed, so a mirror is complete or absent)."""
    loc = as_location(location)
    mirror = local_mirror(loc)
    if isinstance(loc, Path) or mirror.is_dir():
        return mirror
    if not loc.is_dir():
        raise FileNotFoundError(f"{loc} does not exist (the store that names it is incomplete)")
    tmp = mirror.with_name(f".{mirror.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:6]}")
    try:
        for rel in file_sizes(loc):
            (tmp / rel).parent.mkdir(parents=True, exist_ok=True)
            loc.fs.get_file((loc / rel).path, str(tmp / rel))
        tmp.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(tmp, mirror)
        except OSError:  # another process mirrored it first: same content
            if not mirror.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return mirror


def publish(folder: Path, location: Location) -> None:
    """Upload the files of local `folder` to `location` (a no-op when `location` is that folder)."""
    loc = as_location(location)
    if isinstance(loc, Path):
        if loc.resolve() != folder.resolve():
            raise ValueError(f"publish: {folder} is not the local location {loc}")
        return
    for rel in sorted(file_sizes(folder)):
        (loc / rel).parent.mkdir(parents=True, exist_ok=True)
        loc.fs.put_file(str(folder / rel), (loc / rel).path)

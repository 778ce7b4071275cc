"""Store locations on any fsspec filesystem.

A location is a plain `pathlib.Path` when it is local (a path, `file://...`, `local://...`) and an `FsPath`
otherwise (`memory://...`, `s3://...`, `gs://...`, ...). `FsPath` implements the part of the `pathlib.Path` API the
store layer uses (`/`, `name`, `parent`, `exists`, `is_dir`, `is_file`, `iterdir`, `glob`, `stat`, `read_text`,
`write_text`, `open`, `mkdir`, `unlink`), so most store code is written once for both. What differs is spelled out
by the helpers below: `rmtree`, `rename_is_atomic`, `file_sizes`, `is_process_local`.

Local mirrors: SAPIEN reads object folders from a local disk and a run's per-object work area must be local, so for
a non-local root those live under the local directory (`DISCO_LOCAL_DIR`, else `luigi.cfg [stores] local_dir`, else
`artifacts/local`) at `<local>/<protocol>/<path>`. `materialise(location)` downloads a folder there once;
`publish(folder, location)` uploads one.
"""

from __future__ import annotations

import os
import posixpath
import shutil
import uuid
from collections.abc import Iterator
from datetime import datetime
from pathlib import Path, PurePosixPath
from typing import IO, Any, NamedTuple

LOCAL_PROTOCOLS = {"file", "local"}
ENV_LOCAL_DIR = "DISCO_LOCAL_DIR"
DEFAULT_LOCAL_DIR = "artifacts/local"


class StatResult(NamedTuple):
    st_size: int
    st_mtime: float


def _mtime(info: dict[str, Any]) -> float:
    """Modification time (seconds since the epoch) from an fsspec `info` dict, whatever the backend calls it."""
    for key in ("mtime", "created", "LastModified", "last_modified", "updated", "timeCreated"):
        value = info.get(key)
        if value is None:
            continue
        if isinstance(value, datetime):
            return value.timestamp()
        if isinstance(value, (int, float)):
            return float(value)
        try:
            return datetime.fromisoformat(str(value).replace("Z", "+00:00")).timestamp()
        except ValueError:
            continue
    return 0.0


class FsPath:
    """A path on an fsspec filesystem, with the subset of `pathlib.Path` the store layer uses.

    `str()` gives the full URL (`memory://root/render/abc.zarr`), which zarr, xarray and Dask workers can open.
    """

    __slots__ = ("fs", "path")

    def __init__(self, fs: Any, path: str) -> None:
        self.fs = fs
        self.path = str(fs._strip_protocol(str(path))).rstrip("/") or str(fs.root_marker)

    @classmethod
    def from_url(cls, url: str) -> FsPath:
        from fsspec.core import url_to_fs

        fs, path = url_to_fs(url)
        return cls(fs, path)

    # -- naming --------------------------------------------------------------------------------------------------
    @property
    def protocol(self) -> str:
        proto = self.fs.protocol
        return str(proto[0] if isinstance(proto, (tuple, list)) else proto)

    def __str__(self) -> str:
        return str(self.fs.unstrip_protocol(self.path))

    def __repr__(self) -> str:
        return f"FsPath({str(self)!r})"

    def __eq__(self, other: object) -> bool:
        return isinstance(other, FsPath) and (self.protocol, self.path) == (other.protocol, other.path)

    def __hash__(self) -> int:
        return hash((self.protocol, self.path))

    def __truediv__(self, other: str) -> FsPath:
        return FsPath(self.fs, posixpath.join(self.path, str(other)))

    @property
    def name(self) -> str:
        return posixpath.basename(self.path)

    @property
    def parent(self) -> FsPath:
        return FsPath(self.fs, posixpath.dirname(self.path) or str(self.fs.root_marker))

    def with_name(self, name: str) -> FsPath:
        return self.parent / name

    def relative_to(self, other: FsPath) -> PurePosixPath:
        return PurePosixPath(self.path).relative_to(PurePosixPath(other.path))

    # -- queries -------------------------------------------------------------------------------------------------
    def exists(self) -> bool:
        return bool(self.fs.exists(self.path))

    def is_dir(self) -> bool:
        return bool(self.fs.isdir(self.path))

    def is_file(self) -> bool:
        return bool(self.fs.isfile(self.path))

    def stat(self) -> StatResult:
        info = self.fs.info(self.path)
        return StatResult(int(info.get("size") or 0), _mtime(info))

    def iterdir(self) -> Iterator[FsPath]:
        for p in sorted(str(q) for q in self.fs.ls(self.path, detail=False)):
            child = FsPath(self.fs, p)
            if child.path != self.path:
                yield child

    def glob(self, pattern: str) -> Iterator[FsPath]:
        for p in sorted(str(q) for q in self.fs.glob(posixpath.join(self.path, pattern))):
            yield FsPath(self.fs, p)

    # -- reading and writing -------------------------------------------------------------------------------------
    def open(self, mode: str = "rb") -> IO[Any]:
        f: IO[Any] = self.fs.open(self.path, mode)
        return f

    def read_bytes(self) -> bytes:
        data: bytes = self.fs.cat_file(self.path)
        return data

    def read_text(self) -> str:
        return self.read_bytes().decode()

    def write_bytes(self, data: bytes) -> None:
        self.fs.pipe_file(self.path, data)

    def write_text(self, text: str) -> None:
        self.write_bytes(text.encode())

    def mkdir(self, parents: bool = True, exist_ok: bool = True) -> None:
        self.fs.makedirs(self.path, exist_ok=True)

    def unlink(self, missing_ok: bool = False) -> None:
        try:
            self.fs.rm_file(self.path)
        except FileNotFoundError:
            if not missing_ok:
                raise


StorePath = Path | FsPath
"""Where a store (or the root, or any file in a store) is: local path or fsspec location."""


def as_location(value: str | os.PathLike[str]) -> StorePath:
    """A `Path` for local places (plain paths, `file://`, `local://`), else an `FsPath`."""
    text = str(value)
    if "://" not in text:
        return Path(text)
    from fsspec.core import url_to_fs

    fs, path = url_to_fs(text)
    if getattr(fs, "local_file", False):
        return Path(path)
    return FsPath(fs, path)


def rename_is_atomic(p: StorePath) -> bool:
    """True where a directory rename is atomic (POSIX); elsewhere a completion marker written last replaces it."""
    return isinstance(p, Path)


def is_process_local(p: StorePath) -> bool:
    """True for roots only this process can see (`memory://`): other processes (Dask workers) cannot read them."""
    return isinstance(p, FsPath) and p.protocol == "memory"


def rmtree(p: StorePath) -> None:
    """Remove a directory tree (or a file); nothing happens when it is already gone."""
    if isinstance(p, Path):
        if p.is_dir() and not p.is_symlink():
            shutil.rmtree(p, ignore_errors=True)
        else:
            p.unlink(missing_ok=True)
        return
    try:
        if p.fs.isdir(p.path):
            p.fs.rm(p.path, recursive=True)
        else:
            p.fs.rm_file(p.path)
    except FileNotFoundError:
        pass


def move(src: StorePath, dst: StorePath) -> None:
    """Move a tree: an atomic rename on a local disk, a copy then delete elsewhere (not atomic)."""
    if isinstance(src, Path) and isinstance(dst, Path):
        os.rename(src, dst)
        return
    assert isinstance(src, FsPath) and isinstance(dst, FsPath), "move within one kind of filesystem only"
    src.fs.mv(src.path, dst.path, recursive=True)


def file_sizes(store: StorePath) -> dict[str, int]:
    """Relative POSIX path -> size in bytes of every file under `store` (one listing; cheap on object storage)."""
    if isinstance(store, Path):
        out: dict[str, int] = {}
        for dirpath, _, files in os.walk(store):
            for f in files:
                full = os.path.join(dirpath, f)
                out[Path(full).relative_to(store).as_posix()] = os.stat(full).st_size
        return out
    found = store.fs.find(store.path, detail=True)
    base = store.path.strip("/")
    sizes: dict[str, int] = {}
    for name, info in found.items():
        if info.get("type") == "directory":
            continue
        rel = str(name).strip("/")[len(base):].lstrip("/")
        sizes[rel] = int(info.get("size") or 0)
    return sizes


# -- local mirrors of non-local locations --------------------------------------------------------------------------
def local_dir() -> Path:
    """Root of the local mirrors: $DISCO_LOCAL_DIR, else luigi.cfg [stores] local_dir, else artifacts/local."""
    from stores.config import REPO_ROOT, read_cfg

    value = os.environ.get(ENV_LOCAL_DIR) or read_cfg("stores", "local_dir", DEFAULT_LOCAL_DIR) or DEFAULT_LOCAL_DIR
    p = Path(value).expanduser()
    return p if p.is_absolute() else REPO_ROOT / p


def local_mirror(location: StorePath | str) -> Path:
    """The local place that stands for `location`: itself when local, else `<local dir>/<protocol>/<path>`."""
    loc = as_location(location) if isinstance(location, str) else location
    if isinstance(loc, Path):
        return loc
    return local_dir() / loc.protocol / loc.path.strip("/")


def materialise(location: str) -> Path:
    """A local folder with the content of `location` (an object folder in a store): the location itself when local,
    else its mirror, downloaded once (into a temporary, then renamed, so a mirror is complete or absent)."""
    loc = as_location(location)
    if isinstance(loc, Path):
        return loc
    mirror = local_mirror(loc)
    if mirror.is_dir():
        return mirror
    if not loc.is_dir():
        raise FileNotFoundError(f"{loc} does not exist (the store that names it is incomplete)")
    tmp = mirror.with_name(f".{mirror.name}.tmp-{os.getpid()}-{uuid.uuid4().hex[:6]}")
    try:
        for rel in file_sizes(loc):
            target = tmp / rel
            target.parent.mkdir(parents=True, exist_ok=True)
            loc.fs.get_file((loc / rel).path, str(target))
        tmp.mkdir(parents=True, exist_ok=True)
        try:
            os.rename(tmp, mirror)
        except OSError:  # another process mirrored it first: same content
            if not mirror.is_dir():
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return mirror


def publish(folder: Path, location: str) -> None:
    """Upload the files of local `folder` to `location` (a no-op when `location` is that folder)."""
    loc = as_location(location)
    if isinstance(loc, Path):
        if loc.resolve() != folder.resolve():
            raise ValueError(f"publish: {folder} is not the local location {loc}")
        return
    loc.mkdir()
    for rel in sorted(file_sizes(folder)):
        dst = loc / rel
        dst.parent.mkdir()
        loc.fs.put_file(str(folder / rel), dst.path)

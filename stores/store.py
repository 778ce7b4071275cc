"""Writing and opening versioned stores.

Write on a local root: `StoreWriter` creates `<fp>.zarr.tmp-<host>-<pid>-<rand>`, the stage writes arrays into it,
`commit()` validates the metadata, consolidates zarr metadata, writes a checksum manifest and the commit marker, then
renames the temporary to `<fp>.zarr` (atomic on a local filesystem) and points `latest` at it. A crash at any point
leaves no store under the final name; `clean_stale_temporaries` removes what the crash left.

Write on a root where rename is not atomic (object storage, `memory://`; see `stores.fspath`): the arrays go straight
under the final name and the commit marker, written last (after the manifest), is what makes it a store. A crash
leaves a folder without the marker, which `open_store` reports as partial and the next writer removes first. The
stage lock (`stores.locks`) keeps two writers of one fingerprint apart.

Open: `open_store` checks, in this order, that the store exists, carries the commit marker, has the current schema
version, valid metadata and intact files, and raises one `StoreError` naming the path and the remedy otherwise.
"""

from __future__ import annotations

import json
import logging
import os
import time
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Literal

import numpy as np
import zarr
from pydantic import ValidationError
from upath import UPath
from zarr.codecs import ZstdCodec

from schemas import SCHEMA_VERSION, SkippedObject, StageMeta, StoreMeta, stage_meta_model, task_name
from stores import layout
from stores.config import store_root
from stores.errors import LockLostError, StoreError
from stores.fspath import Location, StorePath, rename_is_atomic, rmtree
from stores.manifest import check_manifest, write_manifest

log = logging.getLogger(__name__)

Verify = Literal["full", "quick", "none"]
META_KEY = "disco"
STAGE_META_KEY = "stage_meta"

warnings.filterwarnings("ignore", message="Consolidated metadata is currently not part", category=UserWarning)


def _remedy_run(stage: str) -> str:
    task = task_name(stage)  # from the stage's contract in schemas/: no need to import tasks
    if task is None:
        return f"run the task that builds stage {stage!r} (or `make benchmark`) to (re)build it"
    return f"run `luigi --module tasks {task}` (or `make dataset` / `make benchmark`) to (re)build it"


def _remedy_rebuild(stage: str) -> str:
    return f"delete it (`make clean-stage STAGE={stage}`) and " + _remedy_run(stage)


def default_compressors() -> list[Any]:
    """zstd at a fast level with its content checksum: reading a corrupted chunk raises instead of returning
    garbage (a separate crc32c codec costs ~20 % of read throughput in zarr 3.1; zstd's checksum ~0-10 %)."""
    return [ZstdCodec(level=1, checksum=True)]


def default_chunks(shape: Sequence[int], itemsize: int, target_bytes: int = 8 << 20) -> tuple[int, ...]:
    """One chunk per leading index (object / view) when that is small enough, else split the leading axis."""
    if not shape:
        return ()
    inner = int(np.prod(shape[1:], dtype=np.int64)) * itemsize if len(shape) > 1 else itemsize
    lead = max(1, min(int(shape[0]) or 1, target_bytes // max(inner, 1)))
    return (lead, *[int(s) or 1 for s in shape[1:]])


class StoreWriter:
    """Context manager writing one store into a temporary and committing it atomically.

    Use:
        with StoreWriter("render", fp, root) as w:
            w.write("rgb", rgb, dims=("view", "row", "col", "channel"))
            w.skip("obj7", "URDF failed to load")
            w.commit(meta_fields, stage_meta)
    Leaving the block without `commit()` (or by an exception) deletes the temporary.
    """

    def __init__(self, stage: str, fingerprint: str, root: Location | None = None,
                 before_commit: Callable[[], None] | None = None) -> None:
        self.stage = stage
        self.before_commit = before_commit
        """Called just before the commit becomes visible; raising there commits nothing (the stage lock's check)."""
        self.fingerprint = fingerprint
        self.root = store_root(root)
        self.final = layout.store_path(self.root, stage, fingerprint)
        self.atomic = rename_is_atomic(self.final)
        """True: write a temporary and rename it; False: write in place, the marker last."""
        self.tmp = layout.tmp_path(self.root, stage, fingerprint) if self.atomic else self.final
        self.skipped: list[SkippedObject] = []
        self.attrs: dict[str, Any] = {}
        self._group: zarr.Group | None = None
        self.committed: StorePath | None = None
        self._aside: UPath | None = None  # a committed store moved aside for an in-place rebuild

    # -- context -----------------------------------------------------------------------------------------------
    def __enter__(self) -> StoreWriter:
        self.tmp.parent.mkdir(parents=True, exist_ok=True)
        if not self.atomic and self.final.exists():
            self._clear_final_for_in_place_write()
        self._group = zarr.open_group(str(self.tmp), mode="w-", zarr_format=3)
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if self.committed is not None or isinstance(exc, LockLostError):
            return  # committed; or the lock was lost, and the final place is the run's that took it over
        if self.tmp.exists():
            rmtree(self.tmp)
        if self._aside is not None:  # the rebuild failed: put the old store back
            log.warning("%s: rebuilding %s failed; restoring the previous store", self.stage, self.final)
            self._aside.rename(self.final)
            self._aside = None

    def _clear_final_for_in_place_write(self) -> None:
        """Before writing in place: remove a partial write (no marker) left by a crash; move a committed store
        aside (it is being rebuilt, so it was found unusable or is being replaced on purpose)."""
        if not (self.final / layout.MARKER).exists():
            log.info("%s: removing the partial write %s left by an interrupted run", self.stage, self.final)
            rmtree(self.final)
            return
        assert isinstance(self.final, UPath)
        aside = self.final.with_name(self.final.name + f".replaced-{int(time.time())}")
        log.warning("%s: moving the existing store %s aside to %s before rewriting it", self.stage, self.final,
                    aside.name)
        self.final.rename(aside)
        self._aside = aside

    @property
    def group(self) -> zarr.Group:
        if self._group is None:
            raise RuntimeError("StoreWriter used outside its `with` block")
        return self._group

    @property
    def path(self) -> StorePath:
        """Where the data is being written now (the temporary, or the final place on a non-atomic root)."""
        return self.tmp

    # -- writing -----------------------------------------------------------------------------------------------
    def create(
        self,
        name: str,
        shape: Sequence[int],
        dtype: Any,
        dims: Sequence[str],
        chunks: Sequence[int] | None = None,
        fill_value: Any = None,
    ) -> zarr.Array:
        """Create an empty array `name` (path with '/' for sub-groups) with named dimensions."""
        if len(dims) != len(shape):
            raise ValueError(f"{name}: {len(dims)} dimension names for a {len(shape)}-d array")
        is_str = dtype is str or np.dtype(dtype).kind in "UO"
        if chunks is None:
            chunks = default_chunks(shape, 16 if is_str else np.dtype(dtype).itemsize)
        return self.group.create_array(name, shape=tuple(int(s) for s in shape), dtype=str if is_str else dtype,
                                       chunks=tuple(int(c) for c in chunks) if shape else "auto",
                                       dimension_names=tuple(dims), fill_value=fill_value,
                                       compressors=default_compressors())

    def write(
        self,
        name: str,
        data: Any,
        dims: Sequence[str],
        chunks: Sequence[int] | None = None,
        attrs: Mapping[str, Any] | None = None,
    ) -> zarr.Array:
        """Write a whole numpy array (or list of strings) as `name`."""
        arr = np.asarray(data)
        if arr.dtype.kind in "UO":
            arr = arr.astype(str)
        a = self.create(name, arr.shape, arr.dtype, dims, chunks)
        if arr.size:
            a[...] = arr
        if attrs:
            a.attrs.update(dict(attrs))
        return a

    def skip(self, key: str, reason: str) -> None:
        """Record that object (or view) `key` was not produced, and why."""
        log.warning("%s: skipped %s: %s", self.stage, key, reason)
        self.skipped.append(SkippedObject(key=key, reason=reason))

    def carry_skipped(self, upstream: Store) -> None:
        """Record every object / view the upstream store skipped, with the same reason."""
        for sk in upstream.meta.skipped:
            self.skip(sk.key, sk.reason)

    # -- commit ------------------------------------------------------------------------------------------------
    def _check_still_ours(self) -> None:
        if self.before_commit is not None:
            self.before_commit()

    def commit(
        self,
        *,
        stage_version: int,
        code_digest: str,
        params: Mapping[str, Any],
        upstream: Mapping[str, str],
        seed: int | None = None,
        n_objects: int = 0,
        stage_meta: StageMeta | None = None,
    ) -> StorePath:
        """Validate metadata, consolidate, checksum, mark and rename into place. Returns the committed path."""
        meta = StoreMeta(stage=self.stage, stage_version=stage_version, fingerprint=self.fingerprint,
                         params=dict(params), upstream=dict(upstream), code_digest=code_digest, seed=seed,
                         created_at=datetime.now(timezone.utc), skipped=self.skipped, n_objects=n_objects)
        model = stage_meta_model(self.stage)
        if model is not None and not isinstance(stage_meta, model):
            raise TypeError(f"stage {self.stage!r} must commit a {model.__name__}, got {type(stage_meta).__name__}")
        attrs: dict[str, Any] = {META_KEY: meta.model_dump(mode="json")}
        if stage_meta is not None:
            attrs[STAGE_META_KEY] = stage_meta.model_dump(mode="json")
        self._check_still_ours()  # before the root metadata is rewritten: the store may be another run's now
        self.group.attrs.update({**attrs, **self.attrs})
        zarr.consolidate_metadata(str(self.tmp))
        write_manifest(self.tmp)
        self._check_still_ours()
        # the marker, written last, is the commit where the store is written in place; elsewhere the rename is
        (self.tmp / layout.MARKER).write_text(json.dumps({"fingerprint": self.fingerprint, "time": time.time()}))
        if self.atomic:
            self._rename_into_place()
        self.committed, self._aside = self.final, None  # an aside store is kept until `make clean-stage`
        layout.write_latest(self.root, self.stage, self.fingerprint)
        return self.final

    def _rename_into_place(self) -> None:
        """Rename the temporary to the final name. A valid store already there (another run committed the same
        fingerprint: same inputs, same store) is kept; an unusable one is moved aside to `.broken-<time>`."""
        assert isinstance(self.tmp, Path) and isinstance(self.final, Path)
        _fsync_tree(self.tmp)
        if self.final.exists():
            problem = _validate(self.final, self.stage, "quick")
            if problem is None:
                log.info("%s: %s already committed by another run; keeping it", self.stage, self.final.name)
                rmtree(self.tmp)
                return
            aside = self.final.with_name(self.final.name + f".broken-{int(time.time())}")
            log.warning("%s: replacing unusable store %s (%s); old one kept as %s", self.stage, self.final,
                        problem[0], aside.name)
            os.rename(self.final, aside)
        os.rename(self.tmp, self.final)


def _fsync_tree(path: Path) -> None:
    """Flush the marker and the directory entries so a crash after rename cannot leave a torn store."""
    try:
        for p in (path / layout.MARKER, path):
            fd = os.open(p, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
    except OSError:  # pragma: no cover - filesystems without fsync on directories
        pass


# -- opening ---------------------------------------------------------------------------------------------------
class Store:
    """A committed, validated store opened read-only: a zarr group plus its validated metadata."""

    def __init__(self, path: StorePath, group: zarr.Group, meta: StoreMeta, stage_meta: dict[str, Any] | None) -> None:
        self.path = path
        self.group = group
        self.meta = meta
        self.stage_meta = stage_meta

    @property
    def stage(self) -> str:
        return self.meta.stage

    @property
    def fingerprint(self) -> str:
        return self.meta.fingerprint

    def __getitem__(self, name: str) -> Any:
        return self.group[name]

    def __contains__(self, name: str) -> bool:
        return name in self.group

    def arrays(self) -> Iterator[tuple[str, zarr.Array]]:
        """(path, array) for every array, sub-groups included."""
        nodes = sorted(self.group.members(max_depth=None), key=lambda kv: kv[0].split("/"))
        yield from ((k, v) for k, v in nodes if isinstance(v, zarr.Array))

    def read(self, name: str) -> np.ndarray:
        """The whole array `name` as numpy (strings come back as a str array)."""
        node = self.group[name]
        if not isinstance(node, zarr.Array):
            raise KeyError(f"{name!r} is a group in {self.path}, not an array")
        return np.asarray(node[...])

    def __repr__(self) -> str:
        return f"Store({self.stage}/{self.fingerprint}, {len(list(self.arrays()))} arrays, {self.path})"


def _read_root_attrs(path: StorePath) -> dict[str, Any]:
    return dict(json.loads((path / "zarr.json").read_text()).get("attributes", {}))


def _validate(path: StorePath, stage: str, verify: Verify) -> tuple[str, str] | None:
    """Return (problem, remedy) for an unusable store, or None if it is fine at the requested depth."""
    if not path.is_dir():
        partial = sorted(p.name for p in path.parent.glob(path.name + layout.TMP_TAG + "*"))
        return ("store is missing" + (f"; only a partial write exists ({partial[0]}), from an interrupted run"
                                      if partial else ""), _remedy_run(stage))
    if not (path / layout.MARKER).is_file():
        if not rename_is_atomic(path):  # written in place: the next run of the stage replaces it
            return "store is partial (no commit marker): an interrupted write", _remedy_run(stage)
        return "store is partial (no commit marker): an interrupted or foreign write", _remedy_rebuild(stage)
    try:
        attrs = _read_root_attrs(path)
    except (OSError, json.JSONDecodeError) as exc:
        return f"store metadata is unreadable ({exc})", _remedy_rebuild(stage)
    raw = attrs.get(META_KEY)
    if not isinstance(raw, dict):
        return "store has no pipeline metadata", _remedy_rebuild(stage)
    version = raw.get("schema_version")
    if version != SCHEMA_VERSION:
        return (f"store has schema version {version}, this code reads version {SCHEMA_VERSION} (old store)",
                _remedy_rebuild(stage))
    try:
        meta = StoreMeta.model_validate(raw)
    except ValidationError as exc:
        return (f"store metadata is invalid ({exc.error_count()} errors: {exc.errors()[0]['msg']})",
                _remedy_rebuild(stage))
    if meta.stage != stage:
        return f"store belongs to stage {meta.stage!r}, not {stage!r}", _remedy_rebuild(stage)
    model = stage_meta_model(stage)
    if model is not None:
        try:
            model.model_validate(attrs.get(STAGE_META_KEY))
        except ValidationError as exc:
            return f"stage metadata is invalid ({exc.errors()[0]['msg']})", _remedy_rebuild(stage)
    if verify != "none":
        problem = check_manifest(path, full=verify == "full")
        if problem is not None:
            return f"store is corrupt: {problem}", _remedy_rebuild(stage)
    return None


def resolve(stage: str, fingerprint: str = "latest", root: Location | None = None) -> StorePath:
    """The path of store `stage`/`fingerprint` ('latest' follows the `latest` pointer). Raises StoreError."""
    r = store_root(root)
    if fingerprint == "latest":
        fp = layout.read_latest(r, stage)
        if fp is None:
            raise StoreError(layout.stage_dir(r, stage), f"no committed store for stage {stage!r}",
                             _remedy_run(stage))
        fingerprint = fp
    return layout.store_path(r, stage, fingerprint)


def is_valid(stage: str, fingerprint: str, root: Location | None = None, verify: Verify = "quick") -> bool:
    """True if the store exists and passes validation at depth `verify` (never raises for a bad store)."""
    return _validate(resolve(stage, fingerprint, root), stage, verify) is None


def open_store(stage: str, fingerprint: str = "latest", root: Location | None = None, verify: Verify = "full"
               ) -> Store:
    """Open a committed store read-only after validating it; raise StoreError naming the path and remedy."""
    path = resolve(stage, fingerprint, root)
    problem = _validate(path, stage, verify)
    if problem is not None:
        raise StoreError(path, *problem)
    attrs = _read_root_attrs(path)
    meta = StoreMeta.model_validate(attrs[META_KEY])
    try:
        group = zarr.open_consolidated(str(path), mode="r", zarr_format=3)
    except Exception as exc:  # noqa: BLE001 - any zarr failure here means a corrupt store
        raise StoreError(path, f"store cannot be opened by zarr ({exc})", _remedy_rebuild(stage)) from exc
    return Store(path, group, meta, attrs.get(STAGE_META_KEY))

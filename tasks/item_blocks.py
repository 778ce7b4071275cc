"""The work area of a per-item stage: each finished item's block, written once, kept across crashes.

An item's arrays with one chunk per leading index (`ArraySpec.chunk_lead == 1`: images, point clouds) are encoded
row by row into `<work>/<item>.chunks/<array>/<row>` exactly as the final store encodes a chunk (`encode_chunk`:
little-endian C-order bytes, zstd with its content checksum; a row equal to the fill value is not stored, as zarr
does); its other, small arrays go into one `<work>/<item>.npz`; then `<work>/<item>.done.json` (its info) is written
last: an item is done exactly when its marker exists. At commit the chunk files are *moved* into the store under
their final index (a rename on a local root; the encoded bytes do not depend on the index), so the large bytes are
written once; the small arrays are read back and concatenated.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import zarr
from numcodecs.zstd import Zstd

from schemas import ArraySpec
from stores.store import default_chunks, default_compressors

DONE = ".done.json"


def safe_name(key: str) -> str:
    """A file name for item `key`: readable, unique (digest suffix)."""
    safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in key)[:80]
    return f"{safe}-{hashlib.sha1(key.encode()).hexdigest()[:10]}"


def spec_dtype(spec: ArraySpec) -> Any:
    return str if spec.dtype == "str" else np.dtype(spec.dtype)


def spec_chunks(spec: ArraySpec, shape: Sequence[int]) -> tuple[int, ...]:
    """The chunk shape of `spec` for an array of `shape`: `chunk_lead` (or about 8 MB) along the leading axis, one
    chunk along every other axis."""
    chunks = default_chunks(shape, 16 if spec.dtype == "str" else np.dtype(spec.dtype).itemsize)
    return chunks if spec.chunk_lead is None else (spec.chunk_lead, *chunks[1:])


def create_array(group: zarr.Group, spec: ArraySpec, shape: Sequence[int]) -> zarr.Array:
    """An empty array of `spec` in `group` with the store's codecs (identical chunk bytes wherever it lives)."""
    return group.create_array(spec.name, shape=tuple(int(s) for s in shape), dtype=spec_dtype(spec),
                              chunks=spec_chunks(spec, shape), dimension_names=spec.dims,
                              fill_value=spec.fill_value, compressors=default_compressors())


def _chunk_codec() -> Zstd:
    (zstd,) = default_compressors()  # the store's one bytes-to-bytes codec
    return Zstd(level=zstd.level, checksum=zstd.checksum)


_ZSTD = _chunk_codec()


def fill_of(spec: ArraySpec) -> Any:
    """The value an array of `spec` holds where nothing was written ("" for strings, zarr's 0 when unset)."""
    if spec.dtype == "str":
        return ""
    return 0 if spec.fill_value is None else spec.fill_value


def is_fill(row: np.ndarray, spec: ArraySpec) -> bool:
    """True when every element of `row` equals the array's fill value (zarr then stores no chunk)."""
    fill = fill_of(spec)
    if isinstance(fill, float) and np.isnan(fill):
        return bool(np.isnan(row).all())
    return bool((row == fill).all())


def encode_chunk(row: np.ndarray) -> bytes:
    """The bytes zarr stores for one chunk holding `row` (the store's codecs: little-endian bytes, then zstd)."""
    raw = np.ascontiguousarray(row, dtype=row.dtype.newbyteorder("<"))
    return bytes(_ZSTD.encode(raw.tobytes()))


def write_file(path: Path, data: bytes) -> None:
    """Every chunk file of the work area is written here (one place for the tests' disk-full fault injection)."""
    path.write_bytes(data)


class ItemBlocks:
    """Done items of one (stage, fingerprint): `save` once per item, `load` / `move_chunks` at commit."""

    def __init__(self, path: Path, specs: Mapping[str, ArraySpec]) -> None:
        self.path = path
        self.specs = specs
        self._small: dict[str, dict[str, np.ndarray]] = {}
        self._infos: dict[str, dict[str, Any]] = {}

    def _chunk_dir(self, key: str) -> Path:
        return self.path / f"{safe_name(key)}.chunks"

    def _small_path(self, key: str) -> Path:
        return self.path / f"{safe_name(key)}.npz"

    def _marker(self, key: str) -> Path:
        return self.path / f"{safe_name(key)}{DONE}"

    def has(self, key: str) -> bool:
        return self._marker(key).is_file()

    def n_done(self) -> int:
        return len(list(self.path.glob(f"*{DONE}"))) if self.path.is_dir() else 0

    def save(self, key: str, arrays: Mapping[str, np.ndarray], info: Mapping[str, Any]) -> None:
        """Write the item's arrays (checked against the contract), then its marker, atomically."""
        self._infos.pop(key, None)
        self._small.pop(key, None)
        cdir = self._chunk_dir(key)
        if cdir.exists():  # a write interrupted before its marker
            shutil.rmtree(cdir)
        self.path.mkdir(parents=True, exist_ok=True)
        unknown = set(arrays) - set(self.specs)
        if unknown:
            raise ValueError(f"item {key}: arrays {sorted(unknown)} are not in the stage's contract")
        shapes, small = {}, {}
        for name, data in arrays.items():
            spec = self.specs[name]
            arr = np.asarray(data)
            if arr.ndim != len(spec.dims):
                raise ValueError(f"item {key}: {name} has {arr.ndim} dimensions, the contract says {spec.dims}")
            arr = arr.astype(str) if spec.dtype == "str" else arr.astype(spec.dtype, copy=False)
            shapes[name] = list(arr.shape)
            if spec.chunk_lead != 1:
                small[name] = arr
                continue
            (cdir / name).mkdir(parents=True)
            for i, row in enumerate(arr):
                if row.size and not is_fill(row, spec):
                    write_file(cdir / name / str(i), encode_chunk(row))
        if small:
            with self._small_path(key).open("wb") as f:
                np.savez(f, **small)  # type: ignore[arg-type]
        tmp = self._marker(key).with_suffix(f".tmp-{os.getpid()}")
        tmp.write_text(json.dumps({"key": key, "shapes": shapes, "info": dict(info)}))
        os.replace(tmp, self._marker(key))

    def info(self, key: str) -> dict[str, Any]:
        """The done item's marker: its array shapes and its info (read once; a done item does not change)."""
        if key not in self._infos:
            self._infos[key] = json.loads(self._marker(key).read_text())
        return self._infos[key]

    def load(self, key: str, name: str) -> np.ndarray:
        """One array of a done item, as numpy."""
        if self.specs[name].chunk_lead != 1:
            if key not in self._small:  # read once per item: the small arrays of one item are a few kB
                with np.load(self._small_path(key), allow_pickle=False) as z:
                    self._small[key] = {k: np.asarray(z[k]) for k in z.files}
            return self._small[key][name]
        spec, shape = self.specs[name], self.info(key)["shapes"][name]
        out = np.full(shape, fill_of(spec), dtype=spec.dtype)
        for f in (self._chunk_dir(key) / name).iterdir():
            raw = _ZSTD.decode(f.read_bytes())
            out[int(f.name)] = np.frombuffer(raw, dtype=out.dtype.newbyteorder("<")).reshape(shape[1:])
        return out

    def move_chunks(self, key: str, name: str, dest: Any, offset: int) -> None:
        """Move the chunk files of the item's array `name` into array folder `dest` (a local Path or a UPath-like
        store path) with the leading chunk index shifted by `offset`."""
        src = self._chunk_dir(key) / name
        inner = len(self.info(key)["shapes"][name]) - 1
        for f in sorted(src.iterdir(), key=lambda p: int(p.name)):
            target = dest / "c" / str(int(f.name) + offset)
            for _ in range(inner):
                target = target / "0"
            target.parent.mkdir(parents=True, exist_ok=True)
            if isinstance(target, Path):
                os.replace(f, target)
            else:
                with target.open("wb") as out:
                    out.write(f.read_bytes())

    def clear(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

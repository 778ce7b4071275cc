"""Fingerprints: hash of (stage, STAGE_VERSION, code digest, significant params, upstream fingerprints)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

FINGERPRINT_LENGTH = 16
_DIGEST_CACHE: dict[tuple[str, int, int], str] = {}


def _normalise(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ValueError(f"non-finite float {value!r} in a significant parameter")
        if value.is_integer():
            return int(value)
        return value
    if isinstance(value, (str, int, bool)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "model_dump"):
        return _normalise(value.model_dump(mode="json"))
    raise TypeError(f"cannot put {type(value).__name__} into a fingerprint; pass plain JSON values")


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no whitespace, integral floats as ints: equal values give equal text."""
    return json.dumps(_normalise(value), sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def _file_digest(path: Path) -> str:
    st = path.stat()
    key = (str(path), st.st_mtime_ns, st.st_size)
    cached = _DIGEST_CACHE.get(key)
    if cached is None:
        cached = hashlib.sha256(path.read_bytes()).hexdigest()
        _DIGEST_CACHE[key] = cached
    return cached


def expand_code_paths(paths: Iterable[str | os.PathLike[str]], base: Path) -> list[Path]:
    """Expand declared source paths (files or folders, relative to `base`) into a sorted list of `.py` files and
    other files. Folders contribute their `*.py` files recursively (caches excluded). A missing path is an error."""
    out: set[Path] = set()
    for p in paths:
        path = Path(p)
        if not path.is_absolute():
            path = base / path
        if path.is_dir():
            out.update(f for f in path.rglob("*.py") if "__pycache__" not in f.parts)
        elif path.is_file():
            out.add(path)
        else:
            raise FileNotFoundError(f"declared source path does not exist: {path}")
    return sorted(out)


def code_file_digests(paths: Iterable[str | os.PathLike[str]], base: Path) -> dict[str, str]:
    """Relative path -> content digest of every declared source file, in sorted order."""
    out: dict[str, str] = {}
    for f in expand_code_paths(paths, base):
        try:
            rel = f.relative_to(base).as_posix()
        except ValueError:
            rel = f.as_posix()
        out[rel] = _file_digest(f)
    return out


def combine_file_digests(files: Mapping[str, str]) -> str:
    """The code digest of a `code_file_digests` result."""
    h = hashlib.sha256()
    for rel, digest in files.items():
        h.update(rel.encode())
        h.update(b"\0")
        h.update(digest.encode())
        h.update(b"\n")
    return h.hexdigest()


def code_digest(paths: Iterable[str | os.PathLike[str]], base: Path) -> str:
    """sha256 over (relative path, content digest) of every declared source file. Content, not mtime, counts."""
    return combine_file_digests(code_file_digests(paths, base))


_SNAPSHOTS: dict[tuple[tuple[str, ...], str], dict[str, str]] = {}


def code_snapshot(paths: Iterable[str | os.PathLike[str]], base: Path) -> dict[str, str]:
    """`code_file_digests` as this process first saw them. Python keeps running the code it imported, so a
    process's fingerprints describe its code as of then, however the files change later (see `changed_code`)."""
    key = (tuple(str(p) for p in paths), str(base))
    snap = _SNAPSHOTS.get(key)
    if snap is None:
        snap = _SNAPSHOTS[key] = code_file_digests(key[0], base)
    return snap


def changed_code(paths: Iterable[str | os.PathLike[str]], base: Path) -> list[str]:
    """Declared source files whose content differs now from this process's snapshot (added and removed ones too)."""
    key = tuple(str(p) for p in paths)
    snap = code_snapshot(key, base)
    try:
        now = code_file_digests(key, base)
    except FileNotFoundError as exc:
        return [str(exc)]
    return sorted(k for k in set(snap) | set(now) if snap.get(k) != now.get(k))


def newly_changed_code(paths: Iterable[str | os.PathLike[str]], base: Path) -> list[str]:
    """`changed_code`, but reported once per snapshot: [] after the first non-empty answer (for warnings)."""
    key = (tuple(str(p) for p in paths), str(base))
    if key in _REPORTED:
        return []
    changed = changed_code(key[0], base)
    if changed:
        _REPORTED.add(key)
    return changed


_REPORTED: set[tuple[tuple[str, ...], str]] = set()


def forget_code_snapshots() -> None:
    """Drop the snapshots, as a new process would (after `importlib.reload`, or in tests that edit sources)."""
    _SNAPSHOTS.clear()
    _REPORTED.clear()


def fingerprint(
    stage: str,
    stage_version: int,
    code: str,
    params: Mapping[str, Any],
    upstream: Mapping[str, str],
) -> str:
    """The store's fingerprint: changes when, and only when, one of its five inputs changes."""
    payload = canonical_json(
        {"stage": stage, "stage_version": stage_version, "code": code, "params": params, "upstream": upstream}
    )
    return hashlib.sha256(payload.encode()).hexdigest()[:FINGERPRINT_LENGTH]

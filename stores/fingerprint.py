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
CodePaths = Iterable[str | os.PathLike[str]]
_Key = tuple[tuple[str, ...], str]
_SNAPSHOTS: dict[_Key, dict[str, str]] = {}
_REPORTED: set[_Key] = set()


def _normalise(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite float {value!r} in a significant parameter")
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "model_dump"):
        return _normalise(value.model_dump(mode="json"))
    raise TypeError(f"cannot put {type(value).__name__} into a fingerprint; pass plain JSON values")


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no whitespace, integral floats as ints: equal values give equal text."""
    return json.dumps(_normalise(value), sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def expand_code_paths(paths: CodePaths, base: Path) -> list[Path]:
    """Expand declared source paths (files or folders, relative to `base`) into a sorted list of `.py` files and
    other files. Folders contribute their `*.py` files recursively (caches excluded). A missing path is an error."""
    out: set[Path] = set()
    for p in paths:
        path = base / p  # an absolute `p` stays itself
        if path.is_dir():
            out.update(f for f in path.rglob("*.py") if "__pycache__" not in f.parts)
        elif path.is_file():
            out.add(path)
        else:
            raise FileNotFoundError(f"declared source path does not exist: {path}")
    return sorted(out)


def code_file_digests(paths: CodePaths, base: Path) -> dict[str, str]:
    """Relative path -> sha256 of the content of every declared source file, in sorted order."""
    return {(f.relative_to(base) if f.is_relative_to(base) else f).as_posix(): hashlib.sha256(f.read_bytes()).hexdigest()
            for f in expand_code_paths(paths, base)}


def combine_file_digests(files: Mapping[str, str]) -> str:
    """The code digest of a `code_file_digests` result."""
    return hashlib.sha256("".join(f"{rel}\0{digest}\n" for rel, digest in files.items()).encode()).hexdigest()


def code_digest(paths: CodePaths, base: Path) -> str:
    """sha256 over (relative path, content digest) of every declared source file. Content, not mtime, counts."""
    return combine_file_digests(code_file_digests(paths, base))


def _key(paths: CodePaths, base: Path) -> _Key:
    return tuple(str(p) for p in paths), str(base)


def code_snapshot(paths: CodePaths, base: Path) -> dict[str, str]:
    """`code_file_digests` as this process first saw them. Python keeps running the code it imported, so a
    process's fingerprints describe its code as of then, however the files change later (see `changed_code`)."""
    key = _key(paths, base)
    if key not in _SNAPSHOTS:
        _SNAPSHOTS[key] = code_file_digests(key[0], base)
    return _SNAPSHOTS[key]


def changed_code(paths: CodePaths, base: Path) -> list[str]:
    """Declared source files whose content differs now from this process's snapshot (added and removed ones too)."""
    key = _key(paths, base)
    snap = code_snapshot(key[0], base)
    try:
        now = code_file_digests(key[0], base)
    except FileNotFoundError as exc:
        return [str(exc)]
    return sorted(k for k in snap.keys() | now.keys() if snap.get(k) != now.get(k))


def newly_changed_code(paths: CodePaths, base: Path) -> list[str]:
    """`changed_code`, but reported once per snapshot: [] after the first non-empty answer (for warnings)."""
    key = _key(paths, base)
    changed = [] if key in _REPORTED else changed_code(key[0], base)
    if changed:
        _REPORTED.add(key)
    return changed


def forget_code_snapshots() -> None:
    """Drop the snapshots, as a new process would (after `importlib.reload`, or in tests that edit sources)."""
    _SNAPSHOTS.clear()
    _REPORTED.clear()


def fingerprint(stage: str, stage_version: int, code: str, params: Mapping[str, Any], upstream: Mapping[str, str]
                ) -> str:
    """The store's fingerprint: changes when, and only when, one of its five inputs changes."""
    payload = {"stage": stage, "stage_version": stage_version, "code": code, "params": params, "upstream": upstream}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:FINGERPRINT_LENGTH]

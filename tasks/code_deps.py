"""The code digest of a stage. Which repository files a stage's output depends on: its task module and every repository module it imports,
transitively (read statically with `ast`, imports inside functions included).

Left out, because `SCHEMA_VERSION` and `STAGE_VERSION` version them instead: the store layer (`stores/`), the
runner and the base of every task (`INFRASTRUCTURE`), and `schemas/` other than the stage's own contract module.

`from a.b import c` depends on `a/b/c.py` when that is a module, else on `a/b/__init__.py` (then its imports are
followed too). A package's `__init__.py` is read when a submodule of it is imported, but its own imports are then
not followed: re-exports do not change what the submodule computes.
"""

from __future__ import annotations

import ast
import functools
import hashlib
import os
from collections.abc import Iterable, Mapping
from pathlib import Path

from stores.config import REPO_ROOT

CodePaths = Iterable[str | os.PathLike[str]]
_Key = tuple[tuple[str, ...], str]
_SNAPSHOTS: dict[_Key, dict[str, str]] = {}
_REPORTED: set[_Key] = set()
PACKAGES = ("pipeline", "models", "tasks", "schemas")
INFRASTRUCTURE = frozenset({
    "tasks/__init__.py", "tasks/base.py", "tasks/runner.py", "tasks/item_blocks.py", "tasks/parallel.py",
    "tasks/config.py", "tasks/code_deps.py", "tasks/params.py", "schemas/__init__.py", "schemas/contracts.py",
    "schemas/store_meta.py", "schemas/profile.py",
})


def _module_file(module: str, base: Path) -> Path | None:
    """`pipeline.geometry.fps` -> pipeline/geometry/fps.py (or the package's __init__.py), None outside."""
    if module.split(".")[0] not in PACKAGES:
        return None
    rel = Path(*module.split("."))
    for candidate in (base / rel.with_suffix(".py"), base / rel / "__init__.py"):
        if candidate.is_file():
            return candidate
    return None


def _imports(path: Path, base: Path) -> list[tuple[Path, bool]]:
    """(file, follow its imports?) for every repository import in `path`."""
    tree = ast.parse(path.read_text(), filename=str(path))
    pkg = ".".join(path.relative_to(base).with_suffix("").parts[:-1])
    out: list[tuple[Path, bool]] = []
    for node in ast.walk(tree):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            mod = node.module or ""
            if node.level:
                parent = pkg.split(".")[: len(pkg.split(".")) - node.level + 1]
                mod = ".".join([*parent, mod] if mod else parent)
            sub = [f"{mod}.{a.name}" for a in node.names if _module_file(f"{mod}.{a.name}", base) is not None]
            names = sub or [mod]
        for name in names:
            parts = name.split(".")
            for k in range(1, len(parts)):  # the packages above it: their __init__ files, not their imports
                init = _module_file(".".join(parts[:k]), base)
                if init is not None and init.name == "__init__.py":
                    out.append((init, False))
            f = _module_file(name, base)
            if f is not None:
                out.append((f, True))
    return out


@functools.lru_cache(maxsize=256)
def module_closure(start: tuple[str, ...], base: Path = REPO_ROOT, keep: tuple[str, ...] = ()) -> tuple[str, ...]:
    """Sorted repository-relative files that the modules `start` (dotted names) import, transitively, without the
    infrastructure (see the module docstring); `keep` are files kept even if infrastructure-like (a contract)."""
    seen: dict[Path, bool] = {}
    starts = {f for f in (_module_file(m, base) for m in start) if f is not None}
    todo = [(f, True) for f in starts]
    while todo:
        f, follow = todo.pop()
        rel = f.relative_to(base).as_posix()
        own = rel in keep or f in starts
        if not own and (rel in INFRASTRUCTURE or rel.startswith(("schemas/", "tasks/"))):
            continue  # versioned by SCHEMA_VERSION / STAGE_VERSION, or another stage's task (its upstream)
        if seen.get(f) is True or (f in seen and not follow):
            continue
        seen[f] = follow or seen.get(f, False)
        if follow:
            todo.extend(_imports(f, base))
    return tuple(sorted(p.relative_to(base).as_posix() for p in seen))


# -- digests of the files, read once per process ----------------------------------------------------------------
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
    """Drop the snapshots and the import closures, as a new process would (after `importlib.reload`, or in tests
    that edit sources)."""
    _SNAPSHOTS.clear()
    _REPORTED.clear()
    module_closure.cache_clear()

"""The per-object rows the `assets` store holds, computed from an object folder (pure; no store access)."""

from __future__ import annotations

import hashlib
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.gapartnet_io import AssetError, read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.taxonomy import PART_BY_NAME, SEEN_CATEGORIES, UNSEEN_CATEGORIES, is_seen
from pipeline.skip import SkipObject


def object_rows(folder: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Validate `folder`; return its row of the assets store (object_id, category, path, n_links, n_joints: one
    each) and its part table (part_link, part_class 1-9, part_bbox (P,8,3) world metres at rest). Raises
    AssetError."""
    info = read_object(folder)
    arrays = {
        # the folder name is the id (GAPartNet names folders by id): unique within a tree, whatever meta.json says
        "object_id": np.array([Path(folder).name]), "category": np.array([info.category]),
        "path": np.array([str(Path(folder).resolve())]),
        "n_links": np.array([len(info.links)], np.int32),
        "n_joints": np.array([sum(j.type != "fixed" for j in info.joints.values())], np.int32),
        "part_link": np.array([p.link for p in info.parts]),
        "part_class": np.array([PART_BY_NAME[p.cls].id for p in info.parts], dtype=np.int8),
        "part_bbox": np.stack([p.bbox for p in info.parts]).astype(np.float64),
    }
    return arrays, {}


def generate_one(category: str, object_id: str, seed: int, objects_dir: str) -> tuple[dict[str, np.ndarray],
                                                                                    dict[str, Any]]:
    """Write the object's folder under `objects_dir` atomically (kept if a resumed run already wrote the same
    deterministic folder) and return its rows (`object_rows`); a folder failing validation raises SkipObject."""
    final = Path(objects_dir) / object_id
    tmp = Path(objects_dir) / f".{object_id}.tmp-{os.getpid()}-{uuid.uuid4().hex[:6]}"
    write_generated(category, object_id, seed, tmp)
    try:
        os.rename(tmp, final)
    except OSError:  # already there (a resumed or concurrent run wrote the same deterministic folder): keep it
        if not (final / "mobility_annotation_gapartnet.urdf").is_file():
            raise
        shutil.rmtree(tmp, ignore_errors=True)
    try:
        return object_rows(final)
    except AssetError as exc:  # a generator bug: the written folder failed validation
        raise SkipObject(f"generated folder failed validation: {exc}") from None


def import_one(folder: str, intra_fraction: float, seed: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Validate one user folder and return its rows with its split (`split_for`); an unusable folder raises
    SkipObject with the reason."""
    try:
        arrays, info = object_rows(Path(folder))
    except AssetError as exc:
        raise SkipObject(str(exc)) from None
    arrays["split"] = np.array([split_for(str(arrays["category"][0]), str(arrays["object_id"][0]), intra_fraction,
                                          seed)])
    return arrays, info


def object_specs(per_category: int, intra_test_per_category: int, per_unseen_category: int
                 ) -> list[tuple[str, str, str]]:
    """(category, object_id, split) of every procedural object: per seen category `per_category` objects, the last
    `intra_test_per_category` of them intra-test, the others train; per unseen category `per_unseen_category`
    objects, all outer-test."""
    specs = []
    for cat in SEEN_CATEGORIES:
        for i in range(per_category):
            split = "intra_test" if i >= per_category - intra_test_per_category else "train"
            specs.append((cat, f"{cat}-{i:03d}", split))
    specs += [(cat, f"{cat}-{i:03d}", "outer_test") for cat in UNSEEN_CATEGORIES for i in range(per_unseen_category)]
    return specs


def split_for(category: str, object_id: str, intra_fraction: float, seed: int) -> str:
    """train / intra_test for seen categories (by a seeded hash of the id), outer_test for unseen ones."""
    if not is_seen(category):
        return "outer_test"
    h = int.from_bytes(hashlib.sha256(f"{seed}/split/{object_id}".encode()).digest()[:8], "little") / 2**64
    return "intra_test" if h < intra_fraction else "train"


_TREE_CACHE: dict[str, tuple[str, str]] = {}


def tree_digest(root: Path) -> str:
    """Digest of an imported tree: every file's relative path and size, and the content of URDF/JSON/text files.

    The fingerprint asks for it many times per run, so the content digest is cached behind a cheap signature of
    the tree (paths, sizes, mtimes): an unchanged tree is only stat-ed, never re-read."""
    files = sorted(p for p in Path(root).rglob("*") if p.is_file())
    sig = hashlib.sha256()
    for p in files:
        st = p.stat()
        sig.update(f"{p.relative_to(root).as_posix()}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    key, signature = str(Path(root).resolve()), sig.hexdigest()
    cached = _TREE_CACHE.get(key)
    if cached is not None and cached[0] == signature:
        return cached[1]
    h = hashlib.sha256()
    for p in files:
        rel = p.relative_to(root).as_posix()
        h.update(f"{rel}\0{p.stat().st_size}\n".encode())
        if p.suffix in (".urdf", ".json", ".txt"):
            h.update(hashlib.sha256(p.read_bytes()).digest())
    _TREE_CACHE[key] = (signature, h.hexdigest())
    return h.hexdigest()


__all__ = ["AssetError", "generate_one", "import_one", "object_rows", "object_specs", "split_for", "tree_digest"]

"""Helpers shared by the fault tests."""

from __future__ import annotations

import json

import stores


def chunk_checksums(store: stores.Store) -> dict[str, list]:
    """Checksums of every chunk of a store, except metadata (it holds created_at) and `path` (absolute folders,
    which differ between two store roots)."""
    entries = json.loads((store.path / "manifest.json").read_text())
    return {k: v for k, v in entries.items() if not k.endswith("zarr.json") and not k.startswith("path/")}

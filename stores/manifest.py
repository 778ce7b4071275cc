"""Per-file checksums of a committed store, so that a corrupt or truncated chunk is found on open."""

from __future__ import annotations

import json
from pathlib import Path

import google_crc32c

from stores.fspath import StorePath, file_sizes
from stores.layout import MANIFEST, MARKER

_SKIP = {MANIFEST, MARKER}


def _digest(path: StorePath) -> str:
    """crc32c of the file (hardware-accelerated, ~5 GB/s): for finding corruption, not for security."""
    h = google_crc32c.Checksum()
    with path.open("rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.hexdigest().decode()


def write_manifest(store: StorePath) -> dict[str, list[object]]:
    """Write `manifest.json`: relative path -> [size, crc32c] for every file of the store."""
    sizes = file_sizes(store)
    entries: dict[str, list[object]] = {rel: [sizes[rel], _digest(store / rel)] for rel in sorted(sizes)
                                        if rel not in _SKIP}
    (store / MANIFEST).write_text(json.dumps(entries, sort_keys=True, indent=0))
    return entries


def check_manifest(store: StorePath, full: bool) -> str | None:
    """Compare the store's files with its manifest. Returns None when intact, else a description of the first
    problem. `full=False` checks presence and sizes only (cheap); `full=True` also checks every checksum."""
    mpath = store / MANIFEST
    try:
        entries = json.loads(mpath.read_text())
    except FileNotFoundError:
        return f"manifest {MANIFEST} is missing"
    except json.JSONDecodeError as exc:
        return f"manifest {MANIFEST} is unreadable ({exc})"
    listed = None if isinstance(store, Path) else file_sizes(store)  # one listing instead of a request per file
    for rel, (size, digest) in entries.items():
        if listed is None:
            try:
                actual = (store / rel).stat().st_size
            except FileNotFoundError:
                return f"file {rel} is missing"
        elif rel not in listed:
            return f"file {rel} is missing"
        else:
            actual = listed[rel]
        if actual != size:
            return f"file {rel} has {actual} bytes, {size} expected (truncated or corrupt chunk)"
        if full and _digest(store / rel) != digest:
            return f"file {rel} fails its checksum (corrupt chunk)"
    return None

"""Per-file checksums of a committed store, so that a corrupt or truncated chunk is found on open."""

from __future__ import annotations

import json

import google_crc32c

from stores.fspath import StorePath, file_sizes
from stores.layout import MANIFEST, MARKER


def _digest(path: StorePath) -> str:
    """crc32c of the file (hardware-accelerated, ~5 GB/s): for finding corruption, not for security."""
    h = google_crc32c.Checksum()
    with path.open("rb") as f:
        while chunk := f.read(1 << 22):
            h.update(chunk)
    return h.hexdigest().decode()


def write_manifest(store: StorePath) -> None:
    """Write `manifest.json`: relative path -> [size, crc32c] for every file of the store."""
    sizes = file_sizes(store)
    entries = {rel: [sizes[rel], _digest(store / rel)] for rel in sorted(sizes) if rel not in (MANIFEST, MARKER)}
    (store / MANIFEST).write_text(json.dumps(entries, sort_keys=True, indent=0))


def check_manifest(store: StorePath, full: bool) -> str | None:
    """Compare the store's files with its manifest. Returns None when intact, else a description of the first
    problem. `full=False` checks presence and sizes only (one listing, cheap); `full=True` also every checksum."""
    try:
        entries = json.loads((store / MANIFEST).read_text())
    except FileNotFoundError:
        return f"manifest {MANIFEST} is missing"
    except json.JSONDecodeError as exc:
        return f"manifest {MANIFEST} is unreadable ({exc})"
    listed = file_sizes(store)
    for rel, (size, digest) in entries.items():
        if rel not in listed:
            return f"file {rel} is missing"
        if listed[rel] != size:
            return f"file {rel} has {listed[rel]} bytes, {size} expected (truncated or corrupt chunk)"
        if full and _digest(store / rel) != digest:
            return f"file {rel} fails its checksum (corrupt chunk)"
    return None

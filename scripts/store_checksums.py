"""Record and compare the content of every array of every store under a store root (the "same bytes" check).

    python scripts/store_checksums.py record ROOT OUT.json      # sha256 of every array's decoded bytes
    python scripts/store_checksums.py compare OLD.json NEW.json [--old-root R1 --new-root R2 --rtol 1e-9]

Arrays are hashed decoded (dtype, shape and the C-order bytes), so a change of chunking or compression does not
count, a change of one value does. Fingerprints (16 hex digits) inside string arrays are replaced by `<fp>` and the
root's own path by `<root>`, since they change whenever any code a stage reads changes. Generated object folders
(`assets/<fp>.objects`) are hashed file by file too.

`compare` lists every array that differs; given both roots it says for each differing float array how many values
differ and whether they agree to `--rtol` or to one unit in the last place of the array's dtype (a library that
computes the same floats in another order), which label and image arrays may not.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import logging
import re
import sys
from pathlib import Path
from typing import Any

import numpy as np
import zarr

log = logging.getLogger("store_checksums")
FP = re.compile(r"(?<![0-9a-f])[0-9a-f]{16}(?![0-9a-f])")


def _normalise(text: str, root: str) -> str:
    return FP.sub("<fp>", text.replace(root, "<root>"))


def array_digest(a: Any, root: str) -> dict[str, Any]:
    """sha256 of a zarr array's decoded content, read one leading slice block at a time."""
    h = hashlib.sha256()
    h.update(f"{a.dtype}|{a.shape}".encode())
    step = max(1, a.chunks[0] if a.ndim else 1)
    if a.ndim == 0:
        blocks = [np.asarray(a[...])]
    else:
        blocks = (np.asarray(a[i:i + step]) for i in range(0, a.shape[0], step))
    for block in blocks:
        if block.dtype.kind in "UOT":
            h.update("\x1f".join(_normalise(str(s), root) for s in block.ravel().tolist()).encode())
        else:
            h.update(np.ascontiguousarray(block).tobytes())
    return {"sha256": h.hexdigest(), "dtype": str(a.dtype), "shape": list(a.shape)}


def _arrays(group: Any, prefix: str = "") -> list[tuple[str, Any]]:
    out = []
    for name, node in sorted(group.members(), key=lambda kv: kv[0]):
        if isinstance(node, zarr.Array):
            out.append((prefix + name, node))
        else:
            out.extend(_arrays(node, prefix + name + "/"))
    return out


def record(root: Path) -> dict[str, Any]:
    """stage -> {array -> digest}, for the `latest` store of every stage under `root`; plus object folders."""
    out: dict[str, Any] = {}
    root_s = str(root.resolve())
    for stage_dir in sorted(p for p in root.iterdir() if p.is_dir()):
        latest = stage_dir / "latest"
        if not latest.is_file():
            continue
        fp = latest.read_text().strip()
        store = stage_dir / f"{fp}.zarr"
        g = zarr.open_group(str(store), mode="r")
        out[stage_dir.name] = {name: array_digest(a, root_s) for name, a in _arrays(g)}
        objects = stage_dir / f"{fp}.objects"
        if objects.is_dir():
            files = {}
            for f in sorted(p for p in objects.rglob("*") if p.is_file()):
                files[str(f.relative_to(objects))] = hashlib.sha256(
                    _normalise(f.read_bytes().decode("latin-1"), root_s).encode("latin-1")).hexdigest()
            out[stage_dir.name + ".objects"] = files
        log.info("%s: %d arrays", stage_dir.name, len(out[stage_dir.name]))
    return out


def _open_latest(root: Path, stage: str) -> Any:
    fp = (root / stage / "latest").read_text().strip()
    return zarr.open_group(str(root / stage / f"{fp}.zarr"), mode="r")


def compare(old: dict[str, Any], new: dict[str, Any], old_root: Path | None, new_root: Path | None,
            rtol: float) -> int:
    """Print every difference; return the number of differences not explained by float round-off."""
    bad = 0
    for stage in sorted(set(old) | set(new)):
        a, b = old.get(stage), new.get(stage)
        if a is None or b is None:
            print(f"{stage}: only in {'new' if a is None else 'old'}")
            bad += 1
            continue
        for name in sorted(set(a) | set(b)):
            x, y = a.get(name), b.get(name)
            if x == y:
                continue
            if x is None or y is None:
                print(f"{stage}/{name}: only in {'new' if x is None else 'old'}")
                bad += 1
                continue
            kind = np.dtype(x["dtype"]).kind if x["dtype"] not in ("str", "StringDType()") else "U"
            if (old_root and new_root and not stage.endswith(".objects") and kind == "f"
                    and x["shape"] == y["shape"]):
                va = np.asarray(_open_latest(old_root, stage)[name][...])
                vb = np.asarray(_open_latest(new_root, stage)[name][...])
                diff = np.abs(va - vb)
                scale = np.maximum(np.abs(va), np.abs(vb))
                both_nan = np.isnan(va) & np.isnan(vb)
                # round-off: within rtol, or within one unit in the last place of the array's own dtype
                ulp = np.spacing(scale.astype(va.dtype)).astype(np.float64)
                close = both_nan | (diff <= rtol * np.maximum(scale, 1e-300)) | (diff <= ulp) | (diff <= 1e-15)
                ok = bool(np.all(close))
                rel = float(np.nanmax(np.where(scale > 0, diff / np.where(scale > 0, scale, 1), 0))) if diff.size else 0
                n_diff = int(np.sum(~both_nan & (diff > 0)))
                print(f"{stage}/{name}: {n_diff} of {va.size} float values differ, max relative {rel:.2e} "
                      f"({'within' if ok else 'OUTSIDE'} rtol {rtol:g} or 1 ulp of {va.dtype})")
                bad += 0 if ok else 1
                continue
            print(f"{stage}/{name}: differs ({x['dtype']} {x['shape']} vs {y['dtype']} {y['shape']})")
            bad += 1
    print(f"{bad} difference(s) beyond float round-off")
    return bad


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("root", type=Path)
    r.add_argument("out", type=Path)
    c = sub.add_parser("compare")
    c.add_argument("old", type=Path)
    c.add_argument("new", type=Path)
    c.add_argument("--old-root", type=Path)
    c.add_argument("--new-root", type=Path)
    c.add_argument("--rtol", type=float, default=1e-9)
    args = ap.parse_args(argv)
    if args.cmd == "record":
        args.out.write_text(json.dumps(record(args.root), indent=1, sort_keys=True))
        return 0
    return 1 if compare(json.loads(args.old.read_text()), json.loads(args.new.read_text()), args.old_root,
                        args.new_root, args.rtol) else 0


if __name__ == "__main__":
    sys.exit(main())

"""Read-only helpers for Jupyter: `stores.open`, `stores.summary`, `stores.as_xarray`, `stores.list`."""

from __future__ import annotations

import builtins
from typing import Any

from stores import layout
from stores.config import store_root
from stores.fspath import Location
from stores.store import Store, _validate, open_store, resolve


def open(stage: str, fingerprint: str = "latest", root: Location | None = None) -> Store:  # noqa: A001
    """Open a committed store read-only, fully verified (checksums included)."""
    return open_store(stage, fingerprint, root, verify="full")


def summary(stage: str, fingerprint: str = "latest", root: Location | None = None) -> str:
    """A human-readable description: metadata, skipped objects, and every array's shape, dtype and dimensions."""
    s = open_store(stage, fingerprint, root, verify="quick")
    m = s.meta
    lines = [
        f"{m.stage} {m.fingerprint}  (stage v{m.stage_version}, schema v{m.schema_version})",
        f"  path:     {s.path}",
        f"  created:  {m.created_at.isoformat(timespec='seconds')}",
        f"  seed:     {m.seed}   objects: {m.n_objects}   skipped: {len(m.skipped)}",
        f"  upstream: {m.upstream or '-'}",
        f"  params:   {m.params}",
        "  arrays:",
    ]
    for name, arr in s.arrays():
        dims = ",".join(str(d) for d in (getattr(arr.metadata, "dimension_names", None) or ()))
        lines.append(f"    {name:<24} {str(arr.shape):<24} {str(arr.dtype):<10} ({dims})")
    for sk in m.skipped[:20]:
        lines.append(f"  skipped {sk.key}: {sk.reason}")
    if len(m.skipped) > 20:
        lines.append(f"  ... and {len(m.skipped) - 20} more skipped")
    return "\n".join(lines)


def as_xarray(stage: str, fingerprint: str = "latest", root: Location | None = None) -> Any:
    """The store's top-level arrays as a lazily loaded (dask-backed) `xarray.Dataset`."""
    import xarray as xr

    s = open_store(stage, fingerprint, root, verify="quick")
    ds = xr.open_zarr(str(s.path), consolidated=True, zarr_format=3, chunks={})
    ds.attrs["fingerprint"] = s.fingerprint
    return ds


def list(root: Location | None = None) -> builtins.list[dict[str, Any]]:  # noqa: A001
    """One row per store under the root: stage, fingerprint, latest?, valid?, created_at, objects, skipped."""
    r = store_root(root)
    rows: builtins.list[dict[str, Any]] = []
    for stage in layout.list_stages(r):
        latest = layout.read_latest(r, stage)
        for fp in layout.list_fingerprints(r, stage):
            path = resolve(stage, fp, r)
            problem = _validate(path, stage, "quick")
            row: dict[str, Any] = {"stage": stage, "fingerprint": fp, "latest": fp == latest,
                                   "valid": problem is None, "path": str(path)}
            if problem is None:
                meta = open_store(stage, fp, r, verify="none").meta
                row.update(created_at=meta.created_at, objects=meta.n_objects, skipped=len(meta.skipped))
            else:
                row["problem"] = problem[0]
            rows.append(row)
    return rows


def view_data(view: int, root: Location | None = None) -> dict[str, Any]:
    """Everything about annotated view `view` (its index in the points / annotate stores) as numpy arrays:
    rgb, depth, link_seg, K, cam2world (render); xyz, pixel, center, radius (points); sem, ins, npcs and the view's
    instances: inst_class, inst_bbox, inst_link, inst_joint_type/axis/origin (annotate); object_id, category."""
    pts = open_store("points", root=root, verify="quick")
    ann = open_store("annotate", root=root, verify="quick")
    ren = open_store("render", fingerprint=pts.meta.upstream["render"], root=root, verify="quick")
    n = pts["xyz"].shape[0]
    if not 0 <= view < n:
        raise IndexError(f"view {view} out of range: the annotate store has {n} views")
    rv = int(pts["render_view"][view])
    obj = int(ren["view_object"][rv])
    out: dict[str, Any] = {"view": view, "render_view": rv, "object_id": str(ren["object_id"][obj]),
                           "category": str(ren["category"][obj])}
    for k in ("rgb", "depth", "link_seg", "K", "cam2world"):
        out[k] = ren[k][rv]
    for k in ("xyz", "pixel", "center", "radius"):
        out[k] = pts[k][view]
    for k in ("sem", "ins", "npcs"):
        out[k] = ann[k][view]
    sel = ann.read("inst_view") == view
    for k in ("inst_class", "inst_bbox", "inst_index", "inst_link", "inst_joint_type", "inst_joint_axis",
              "inst_joint_origin"):
        out[k] = ann.read(k)[sel]
    return out

"""Render all views of one object: the per-object unit of work of the Render stage (runs in a Dask worker)."""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.gapartnet_io import AssetError, read_object
from pipeline.assets.urdf import URDF_NAME
from pipeline.geometry.camera import intrinsics
from pipeline.render.views import (
    AMBIENT_BASE,
    Capture,
    capture,
    check_view,
    link_vertices,
    posed_vertices,
    rest_qpos,
    sample_camera,
    sample_qpos,
)
from pipeline.seeding import rng_for
from pipeline.sim.sapien_scene import discard_camera, get_camera, load_articulation, remove_articulation, set_ambient
from pipeline.skip import SkipObject

log = logging.getLogger(__name__)


class RenderError(RuntimeError):
    """The object cannot be rendered at all (e.g. SAPIEN refuses its URDF)."""


@dataclass(frozen=True)
class RenderSpec:
    object_id: str
    category: str
    folder: str
    n_views: int
    size: int
    fovy_deg: float
    seed: int
    closed_fraction: float = 0.0
    """the chance that a view has every joint at its modelled (closed) position (`rest_qpos`) instead of uniform
    within its limits; drawn per view from (seed, view) apart from the views' other draws"""


def _pose(entity_pose: Any) -> np.ndarray:
    return np.asarray(entity_pose.to_transformation_matrix(), dtype=np.float64)


def render_object_or_skip(spec: RenderSpec) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """`render_object`, with an unrenderable or unreadable object turned into SkipObject (Dask-friendly)."""
    try:
        return render_object(spec)
    except (RenderError, AssetError) as exc:
        raise SkipObject(str(exc)) from None


def render_object(spec: RenderSpec) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """All views of one object. Returns per-view arrays (only the usable views) and info: link names (URDF order,
    the index space of `link_seg`), active joint names/types/limits (the order of `qpos`), skipped views."""
    folder = Path(spec.folder)
    info = read_object(folder)
    verts = link_vertices(info.visuals)
    if not verts:
        raise RenderError("no visual OBJ meshes to render")
    try:
        art = load_articulation(str(folder / URDF_NAME))
    except RuntimeError as exc:
        raise RenderError(str(exc)) from None
    try:
        link_index = {name: i for i, name in enumerate(info.links)}
        id_to_link = {lk.entity.per_scene_id: link_index[lk.name] for lk in art.links if lk.name in link_index}
        joints = art.get_active_joints()
        types = [str(j.type) for j in joints]
        limits = np.array([j.limit[0] for j in joints], dtype=np.float64).reshape(-1, 2)
        cam = get_camera(spec.size, spec.size, spec.fovy_deg)
        K = intrinsics(spec.size, spec.size, spec.fovy_deg)
        sapien_K = np.asarray(cam.get_intrinsic_matrix(), dtype=np.float64)
        if not np.allclose(K, sapien_K, atol=1e-3):
            raise RenderError(f"camera intrinsics disagree with SAPIEN's: {sapien_K}")
        rng = np.random.default_rng(spec.seed)
        n, size = spec.n_views, spec.size
        arrays: dict[str, np.ndarray] = {"rgb": np.empty((n, size, size, 3), np.uint8), "depth": np.empty((n, size, size), np.float32),
                  "link_seg": np.empty((n, size, size), np.int16), "K": np.empty((n, 3, 3)),
                  "cam2world": np.empty((n, 4, 4)), "qpos": np.empty((n, len(joints))),
                  "link_pose": np.empty((n, len(info.links), 4, 4)), "ambient": np.empty(n, np.float32),
                  "view_index": np.empty(n, np.int32)}
        skipped: list[tuple[int, str]] = []
        k = 0  # next free slot: skipped views are overwritten by the next one
        for v in range(n):
            # drawn in every view, closed or not, so that the views' camera and light draws do not depend on which
            # views are closed; the closed draw has its own stream
            q = sample_qpos(rng, limits, types)
            if spec.closed_fraction > 0 and rng_for(spec.seed, "closed", str(v)).uniform() < spec.closed_fraction:
                q = rest_qpos(limits)
            art.set_qpos(q.astype(np.float32))
            poses = {lk.name: _pose(lk.entity_pose) for lk in art.links}
            T = sample_camera(rng, spec.category, posed_vertices(verts, poses), spec.fovy_deg)
            ambient = float(rng.uniform(0.1, 0.9)) * AMBIENT_BASE
            set_ambient(ambient)
            try:
                cap = capture(cam, T, id_to_link, Capture(arrays["rgb"][k], arrays["depth"][k],
                                                          arrays["link_seg"][k]))
            except RuntimeError as exc:  # SAPIEN loads meshes lazily: an unreadable mesh surfaces here
                discard_camera(spec.size, spec.size, spec.fovy_deg)  # its next picture would never finish
                raise RenderError(f"SAPIEN could not render the object: {exc}") from None
            reason = check_view(cap.depth, cap.link_seg)
            if reason is not None:
                skipped.append((v, reason))
                continue
            arrays["K"][k] = K
            arrays["cam2world"][k] = T
            arrays["qpos"][k] = np.asarray(art.get_qpos(), dtype=np.float64)
            arrays["link_pose"][k] = np.stack([poses.get(nm, np.full((4, 4), np.nan)) for nm in info.links])
            arrays["ambient"][k] = ambient
            arrays["view_index"][k] = v
            k += 1
    finally:
        remove_articulation(art)
    if k < spec.n_views:
        arrays = {name: a[:k].copy() for name, a in arrays.items()}
    meta: dict[str, Any] = {"link_names": list(info.links), "joint_names": [str(j.name) for j in joints], "joint_types": types,
            "joint_limits": limits.tolist(), "skipped_views": skipped, "n_views": int(k)}
    return arrays, meta

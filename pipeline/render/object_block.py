"""Render's per-object function in the shape of its store contract (schemas/stages.py RENDER)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.render.object_views import RenderSpec, render_object_or_skip


def render_block(folder: str, object_id: str, category: str, n_views: int, size: int, fov_deg: float, seed: int,
                 closed_fraction: float = 0.0) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """All views of one object (`render_object`), plus the object's own row.

    Per usable view U: rgb (U,S,S,3) uint8, depth (U,S,S) float32 metres, link_seg (U,S,S) int16, K (U,3,3),
    cam2world (U,4,4) OpenCV axes, qpos (U,D), link_pose (U,L,4,4) world, ambient (U,), view_index (U,). The object
    row (one each): link_names (1,L), joint_names / joint_types (1,D), joint_limits (1,D,2), n_links, n_dof (1,).
    Info: {"skipped": [(view number, reason)]}. An object SAPIEN cannot load raises SkipObject.
    """
    arrays, meta = render_object_or_skip(RenderSpec(object_id, category, folder, n_views, size, fov_deg, seed,
                                                    closed_fraction))
    arrays["link_names"] = np.array([meta["link_names"]], dtype=str).reshape(1, -1)
    arrays["joint_names"] = np.array([meta["joint_names"]], dtype=str).reshape(1, -1)
    arrays["joint_types"] = np.array([meta["joint_types"]], dtype=str).reshape(1, -1)
    arrays["joint_limits"] = np.asarray(meta["joint_limits"], dtype=np.float64).reshape(1, -1, 2)
    arrays["n_links"] = np.array([len(meta["link_names"])], np.int32)
    arrays["n_dof"] = np.array([len(meta["joint_names"])], np.int32)
    return arrays, {"skipped": [list(s) for s in meta["skipped_views"]]}

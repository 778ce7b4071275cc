"""The process's SAPIEN scene and cameras, as the render stage uses them: re-exported from
`pipeline.sim.sapien_scene`, which owns them (one scene per process, cameras per size and fov, lights, clean-up)."""

from __future__ import annotations

from pipeline.sim.sapien_scene import (
    discard_camera,
    get_camera,
    get_scene,
    load_articulation,
    remove_articulation,
    set_ambient,
)

__all__ = ["discard_camera", "get_camera", "get_scene", "load_articulation", "remove_articulation", "set_ambient"]

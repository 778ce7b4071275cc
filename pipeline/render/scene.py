"""One SAPIEN scene per process, kept alive for the process's life.

Freeing the last SAPIEN scene of a process costs a shader recompile (~4 s) on the next picture, so renders, asset
checks and figures all share this scene, and a Dask worker reuses it across every object it renders.
"""

from __future__ import annotations

from typing import Any

import numpy as np

_SCENE: Any = None
_CAMERAS: dict[tuple[int, int, float], Any] = {}


def get_scene() -> Any:
    """The process's SAPIEN scene (created on first use, with fixed key and fill lights)."""
    global _SCENE
    if _SCENE is None:
        import sapien

        _SCENE = sapien.Scene()
        _SCENE.set_timestep(1 / 240)
        _SCENE.set_ambient_light([0.5, 0.5, 0.5])
        _SCENE.add_directional_light([1.0, 0.6, -1.2], [0.9, 0.9, 0.85], shadow=False)
        _SCENE.add_directional_light([-0.6, -1.0, -0.4], [0.35, 0.35, 0.4], shadow=False)
    return _SCENE


def get_camera(width: int, height: int, fovy_deg: float) -> Any:
    """A camera of this size and field of view, created once per process."""
    key = (int(width), int(height), float(fovy_deg))
    cam = _CAMERAS.get(key)
    if cam is None:
        cam = get_scene().add_camera(f"cam_{width}x{height}_{fovy_deg:g}", int(width), int(height),
                                     float(np.radians(fovy_deg)), 0.01, 100.0)
        _CAMERAS[key] = cam
    return cam


def discard_camera(width: int, height: int, fovy_deg: float) -> None:
    """Forget (and remove from the scene) the camera of this size: after SAPIEN failed in the middle of a picture
    (e.g. a mesh it could not read), that camera waits forever on its next picture; a fresh one works."""
    cam = _CAMERAS.pop((int(width), int(height), float(fovy_deg)), None)
    if cam is not None:
        try:
            get_scene().remove_entity(cam.entity)
        except Exception:  # noqa: BLE001 - best effort: the entity may already be gone
            pass


def load_articulation(urdf: str) -> Any:
    """Load a URDF with a fixed root into the process scene; raise RuntimeError if SAPIEN refuses it."""
    loader = get_scene().create_urdf_loader()
    loader.fix_root_link = True
    try:
        art = loader.load(urdf)
    except Exception as exc:  # noqa: BLE001 - SAPIEN raises many types; the caller records the reason
        raise RuntimeError(f"SAPIEN could not load the URDF: {type(exc).__name__}: {exc}") from exc
    if art is None:
        raise RuntimeError("SAPIEN could not load the URDF")
    return art


def remove_articulation(art: Any) -> None:
    scene = get_scene()
    for lk in art.links:
        scene.remove_entity(lk.entity)

"""SAPIEN scenes, cameras, lights and articulations: the one place that creates and cleans up SAPIEN objects.

One scene per process. SAPIEN's first picture in a process costs a shader compile (~4 s), and the cost comes back
once the process's last scene is freed, so `get_scene()` creates the process scene on first use and keeps it alive
for the life of the process: renders (`pipeline.render.object_views`), asset checks (`pipeline.assets.sim_checks`)
and figures (`pipeline.report.assets_sheet`) all share it, and a Dask worker reuses it across every object it
renders. Whoever loads something into it removes it again (`remove_articulation`, `remove_entities`, or the
`articulation` context manager), so the next user finds the scene as it was: its lights and cached cameras only.

Lights, as the reference renderer sets them (docs/conventions.md §6): ambient (0.5, 0.5, 0.5), one directional light
and three point lights, all casting shadows (`DIRECTIONAL_LIGHT`, `POINT_LIGHTS`), added once when a scene is made. A
user that needs another ambient level sets it before every picture (`set_ambient`).

Cameras: one per (owner, width, height, vertical fov), created on first use and kept in the process scene
(`get_camera`); `discard_camera` drops one that SAPIEN left unusable. Camera entities use SAPIEN's axes (x forward,
y left, z up); OpenCV conversions live in `pipeline.geometry.camera`.

Physics: `new_scene(timestep)` makes a scene of its own with a given physics timestep (e.g. for a manipulation
benchmark that steps a robot and an object); it is not cached, and while the process scene is alive freeing it does
not bring the shader cost back. The process scene steps at `RENDER_TIMESTEP` (the collision checks step it once).
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

RENDER_TIMESTEP = 1 / 240
"""Physics timestep (seconds) of the process scene."""
AMBIENT = (0.5, 0.5, 0.5)
"""Ambient light of a new scene (RGB)."""
DIRECTIONAL_LIGHT = ((0.0, 1.0, -1.0), (0.5, 0.5, 0.5))
"""(direction, RGB colour) of the directional light (world axes; casts shadows)."""
POINT_LIGHTS = (((1.0, 2.0, 2.0), (1.0, 1.0, 1.0)), ((1.0, -2.0, 2.0), (1.0, 1.0, 1.0)),
                ((-1.0, 0.0, 1.0), (1.0, 1.0, 1.0)))
"""(position in metres, RGB colour) of the three point lights (cast shadows)."""
NEAR, FAR = 0.01, 100.0
"""Default near and far planes of a camera (metres)."""
RENDER_OWNER = "cam"
"""`get_camera` owner of the render stage's cameras."""

_SCENE: Any = None
_CAMERAS: dict[tuple[str, int, int, float], Any] = {}


def add_lights(scene: Any, shadows: bool = True) -> None:
    """Put the standard lights into `scene`: ambient `AMBIENT`, `DIRECTIONAL_LIGHT` and `POINT_LIGHTS`, casting
    shadows unless `shadows` is False (a picture then costs about 0.2 s instead of 0.5 s on lavapipe: the three
    point lights' cube maps and the directional light's map are 19 more passes; depth and segmentation are the
    same either way, bit for bit, only the colours differ)."""
    scene.set_ambient_light(list(AMBIENT))
    direction, colour = DIRECTIONAL_LIGHT
    scene.add_directional_light(list(direction), list(colour), shadow=shadows)
    for position, colour in POINT_LIGHTS:
        scene.add_point_light(list(position), list(colour), shadow=shadows)


def new_scene(timestep: float = RENDER_TIMESTEP, lights: bool = True, shadows: bool = True) -> Any:
    """A new SAPIEN scene with physics timestep `timestep` (seconds) and, with `lights`, the standard lights
    (casting shadows unless `shadows` is False: `add_lights`).

    Not cached: the caller owns it (a physics scene of its own). `get_scene()` is the shared one."""
    if timestep <= 0:
        raise ValueError(f"timestep must be positive, got {timestep}")
    import sapien

    scene = sapien.Scene()
    scene.set_timestep(timestep)
    if lights:
        add_lights(scene, shadows)
    return scene


def get_scene() -> Any:
    """The process's SAPIEN scene: created on first use (`new_scene()`: `RENDER_TIMESTEP`, standard lights), then
    kept alive for the life of the process."""
    global _SCENE
    if _SCENE is None:
        _SCENE = new_scene()
        log.debug("created the process SAPIEN scene")
    return _SCENE


def set_ambient(level: float | Sequence[float], scene: Any = None) -> None:
    """Set the ambient light of `scene` (default the process scene): a grey level, or an RGB triple."""
    rgb = [level] * 3 if isinstance(level, (int, float, np.floating)) else list(level)
    (get_scene() if scene is None else scene).set_ambient_light(rgb)


def _camera_key(width: int, height: int, fovy_deg: float, owner: str) -> tuple[str, int, int, float]:
    return owner, int(width), int(height), float(fovy_deg)


def get_camera(width: int, height: int, fovy_deg: float, *, owner: str = RENDER_OWNER) -> Any:
    """The process scene's camera of this size and vertical field of view (degrees) for `owner`, created once per
    process (named `<owner>_<width>x<height>_<fov>`, near `NEAR`, far `FAR`). Owners keep cameras apart whose
    settings (e.g. near / far) a user changes, so that one user's changes never reach another's pictures."""
    key = _camera_key(width, height, fovy_deg, owner)
    cam = _CAMERAS.get(key)
    if cam is None:
        cam = get_scene().add_camera(f"{owner}_{width}x{height}_{fovy_deg:g}", int(width), int(height),
                                     float(np.radians(fovy_deg)), NEAR, FAR)
        _CAMERAS[key] = cam
    return cam


def discard_camera(width: int, height: int, fovy_deg: float, *, owner: str = RENDER_OWNER) -> None:
    """Forget (and remove from the scene) the camera of this size: after SAPIEN failed in the middle of a picture
    (e.g. a mesh it could not read), that camera waits forever on its next picture; a fresh one works."""
    cam = _CAMERAS.pop(_camera_key(width, height, fovy_deg, owner), None)
    if cam is not None:
        try:
            get_scene().remove_entity(cam.entity)
        except Exception:  # noqa: BLE001 - best effort: the entity may already be gone
            log.debug("camera %s was already gone", cam.name)


def take_pictures(camera: Any, pose: np.ndarray, channels: Sequence[str] = ("Color",)) -> dict[str, np.ndarray]:
    """Place `camera` at `pose` ((4,4) in SAPIEN camera axes: x forward, y left, z up), update the render, take one
    picture and return the requested channels (SAPIEN names: Color, Position, Segmentation, ...) as arrays."""
    import sapien

    camera.entity.set_pose(sapien.Pose(np.asarray(pose, dtype=np.float64)))
    camera.entity.scene.update_render()
    camera.take_picture()
    return {name: np.asarray(camera.get_picture(name)) for name in channels}


def load_articulation(urdf: str | Path, *, fix_root: bool = True, scene: Any = None) -> Any:
    """Load a URDF (root link fixed unless `fix_root` is False) into `scene` (default the process scene); raise
    RuntimeError if SAPIEN refuses it. The caller removes it again (`remove_articulation`)."""
    loader = (get_scene() if scene is None else scene).create_urdf_loader()
    loader.fix_root_link = fix_root
    try:
        art = loader.load(str(urdf))
    except Exception as exc:  # noqa: BLE001 - SAPIEN raises many types; the caller records the reason
        raise RuntimeError(f"SAPIEN could not load the URDF: {type(exc).__name__}: {exc}") from exc
    if art is None:
        raise RuntimeError("SAPIEN could not load the URDF")
    return art


def remove_articulation(art: Any, scene: Any = None) -> None:
    """Remove every link of `art` from `scene` (default the process scene)."""
    remove_entities((lk.entity for lk in art.links), scene)


def remove_entities(entities: Iterable[Any], scene: Any = None) -> None:
    """Remove these entities (actors, link entities) from `scene` (default the process scene)."""
    sc = get_scene() if scene is None else scene
    for entity in entities:
        sc.remove_entity(entity)


@contextmanager
def articulation(urdf: str | Path, *, fix_root: bool = True, scene: Any = None) -> Iterator[Any]:
    """`load_articulation` for the length of a `with` block; removed again however the block ends."""
    art = load_articulation(urdf, fix_root=fix_root, scene=scene)
    try:
        yield art
    finally:
        remove_articulation(art, scene)


def pose_matrix(pose: Any) -> np.ndarray:
    """(4,4) float64 matrix of a SAPIEN Pose."""
    return np.asarray(pose.to_transformation_matrix(), dtype=np.float64)


def visual_vertices(art: Any) -> np.ndarray:
    """(N,3) world positions of every visual-mesh vertex of the articulation at its current pose; RuntimeError if
    it has none."""
    import sapien

    pts = []
    for lk in art.links:
        body = lk.entity.find_component_by_type(sapien.render.RenderBodyComponent)
        if body is None:
            continue
        T_link = pose_matrix(lk.entity_pose)
        for shape in body.render_shapes:
            T = T_link @ pose_matrix(shape.local_pose)
            scale = np.asarray(getattr(shape, "scale", (1.0, 1.0, 1.0)), dtype=np.float64)
            for part in getattr(shape, "parts", []):
                v = np.asarray(part.vertices, dtype=np.float64).reshape(-1, 3) * scale
                pts.append(v @ T[:3, :3].T + T[:3, 3])
    if not pts:
        raise RuntimeError("the articulation has no visual meshes")
    return np.concatenate(pts)


__all__ = [
    "AMBIENT", "DIRECTIONAL_LIGHT", "FAR", "POINT_LIGHTS", "NEAR", "RENDER_OWNER", "RENDER_TIMESTEP", "add_lights",
    "articulation", "discard_camera", "get_camera", "get_scene", "load_articulation", "new_scene", "pose_matrix",
    "remove_articulation", "remove_entities", "set_ambient", "take_pictures", "visual_vertices",
]

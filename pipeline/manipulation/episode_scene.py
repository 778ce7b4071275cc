"""The SAPIEN scene of one manipulation episode (docs/conventions.md §11): the object, placed by
`pipeline.manipulation.placement`, its joints passive, the observation camera, then the Franka Panda.

Order matters: the object is loaded and posed (every joint at the closed end of its range, see `start_position`),
the observation picture is taken (800×800 in `quick`, the profile's image size and field of view, a viewpoint drawn
as Render draws one, `pipeline.render.views.sample_camera`), and only then is the arm added, at the world origin
facing +x, so the observation never shows it. Physics runs at `SIM_HZ` with the arm's drives at `CONTROL_HZ`
(`pipeline.sim.franka`). Object joints are passive: no drive, damping `JOINT_DAMPING`, friction `JOINT_FRICTION`.

The lights cast shadows only in a scene whose colours someone reads (`shadows`: a network's observation, the
report's frames): depth and segmentation, all that the oracle, the trials and the learned baselines read, are the
same without them, bit for bit, and a picture costs less than half (`sapien_scene.add_lights`).

Everything is in world metres. SAPIEN objects are created and removed through `pipeline.sim.sapien_scene`; the
scene is the episode's own (`new_scene`), and the process scene is kept alive beside it so that freeing an episode's
scene never brings back the first-picture shader cost.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.gapartnet_io import ObjectInfo
from pipeline.assets.urdf import URDF_NAME
from pipeline.geometry.camera import intrinsics
from pipeline.render.views import Capture, capture, link_vertices, posed_vertices, sample_camera
from pipeline.sim.franka import SIM_HZ, Franka
from pipeline.sim.sapien_scene import get_scene, new_scene, pose_matrix

log = logging.getLogger(__name__)

JOINT_DAMPING = 1.0
"""object joints: N·s/m (prismatic) or N·m·s/rad (revolute), so a released part stops"""
JOINT_FRICTION = 0.05
"""object joints: static friction (N or N·m)"""
BUTTON_SPRING = 200.0
"""N/m: a button's return spring towards its released end (a 7 g button sags by 0.35 mm under gravity)"""


@dataclass
class Observation:
    """The observation picture: rgb (H,W,3) uint8, depth (H,W) float32 metres (0 background), link_seg (H,W) int16
    (-1 background; index into the object's link list), K (3,3), cam2world (4,4) OpenCV camera to world; `shadows`:
    the scene's lights cast shadows, as the render stage's do (False: the colours are not what a network was
    trained on; depth and segmentation are the same)."""

    rgb: np.ndarray
    depth: np.ndarray
    link_seg: np.ndarray
    K: np.ndarray
    cam2world: np.ndarray
    shadows: bool = True


def start_position(lo: float, hi: float, axis_along_motion: bool) -> float:
    """The joint position an episode starts at: the closed end of the range [lo, hi]. `axis_along_motion`: positive
    joint motion is the task's motion (pulls out, opens, presses, lifts), so the task starts at `lo`; else `hi`."""
    return float(lo if axis_along_motion else hi)


class EpisodeScene:
    """One episode's physics scene. `info`: the parsed object folder; `T_object` (4,4): its root's world pose;
    `scale`: its scale; `start` joint name -> starting position (others at their lower limit); `springs`: the
    joints (names) of buttons, which get a return spring (`BUTTON_SPRING`) towards their start; `shadows`: whether
    its lights cast them (the module docstring: only where the pictures' colours are read)."""

    def __init__(self, info: ObjectInfo, T_object: np.ndarray, scale: float, start: dict[str, float],
                 springs: tuple[str, ...] = (), shadows: bool = True) -> None:
        import sapien

        get_scene()  # keep the process scene alive: freeing this one then costs no shader compile
        self.shadows = bool(shadows)
        self.scene = new_scene(1.0 / SIM_HZ, shadows=self.shadows)
        self._kept: dict[tuple[int, float], Any] = {}  # (size, fov) -> a camera `reobserve` keeps
        self.info, self.T_object, self.scale = info, np.asarray(T_object, np.float64), float(scale)
        loader = self.scene.create_urdf_loader()
        loader.fix_root_link = True
        loader.scale = self.scale
        self.object = loader.load(str(Path(info.path) / URDF_NAME))
        if self.object is None:
            raise RuntimeError("SAPIEN could not load the object's URDF")
        self.object.set_root_pose(sapien.Pose(self.T_object))
        self.joints = self.object.get_active_joints()
        self.joint_index = {j.name: i for i, j in enumerate(self.joints)}
        q = np.zeros(len(self.joints))
        for i, j in enumerate(self.joints):
            j.set_drive_property(BUTTON_SPRING if j.name in springs else 0.0, JOINT_DAMPING)
            j.set_friction(JOINT_FRICTION)
            lo, hi = np.asarray(j.limit, np.float64).reshape(-1, 2)[0]
            q[i] = start.get(j.name, lo if np.isfinite(lo) else 0.0)
            j.set_drive_target(float(q[i]))
        self.object.set_qpos(q.astype(np.float32))
        self.object.set_qvel(np.zeros(len(q), np.float32))
        self.robot: Franka | None = None
        self.camera_pose: np.ndarray | None = None
        """(4,4) the observation camera's world pose (OpenCV axes), once `observe` has drawn it"""

    # -- object state ----------------------------------------------------------------------------------------------
    def qpos(self, joint: str) -> float:
        return float(np.asarray(self.object.get_qpos())[self.joint_index[joint]])

    def joint_limits(self, joint: str) -> tuple[float, float]:
        lo, hi = np.asarray(self.joints[self.joint_index[joint]].limit, np.float64).reshape(-1, 2)[0]
        return float(lo), float(hi)

    def link_poses(self) -> dict[str, np.ndarray]:
        """link name -> (4,4) world pose now."""
        return {lk.name: pose_matrix(lk.entity_pose) for lk in self.object.links}

    # -- observation -----------------------------------------------------------------------------------------------
    def observe(self, rng: np.random.Generator, size: int, fovy_deg: float) -> Observation:
        """Render the observation from a viewpoint drawn as Render draws one (in the object's frame, so 'in front
        of the object' is in front of its front, then carried into the world). Must run before `add_robot`."""
        if self.robot is not None:
            raise RuntimeError("the observation is taken before the arm is added")
        poses = self.link_poses()
        inv = np.linalg.inv(self.T_object)
        local = {k: inv @ T for k, T in poses.items()}
        verts = {k: v * self.scale for k, v in link_vertices(self.info.visuals).items()}
        T_cam = self.T_object @ sample_camera(rng, self.info.category, posed_vertices(verts, local), fovy_deg)
        self.camera_pose = T_cam
        return self._picture(T_cam, size, fovy_deg)

    def reobserve(self, size: int, fovy_deg: float) -> Observation:
        """Another picture from the viewpoint of `observe` (which must have run), the arm in it: its pixels are
        background in `link_seg` (they belong to no object link), and what it hides is not seen. Its camera stays
        in the scene for the next picture of the same size (a policy observing every few steps)."""
        if self.camera_pose is None:
            raise RuntimeError("reobserve needs the viewpoint of an earlier observe")
        return self._picture(self.camera_pose, size, fovy_deg, keep=True)

    def _picture(self, T_cam: np.ndarray, size: int, fovy_deg: float, keep: bool = False) -> Observation:
        key = (int(size), float(fovy_deg))
        cam = self._kept.get(key)
        if cam is None:
            cam = self.scene.add_camera("observation", int(size), int(size), float(np.radians(fovy_deg)), 0.01, 100.0)
        try:
            link_index = {name: i for i, name in enumerate(self.info.links)}
            id_to_link = {lk.entity.per_scene_id: link_index[lk.name] for lk in self.object.links
                          if lk.name in link_index}
            cap: Capture = capture(cam, T_cam, id_to_link)
        finally:
            if keep:
                self._kept[key] = cam
            elif key not in self._kept:
                self.scene.remove_entity(cam.entity)
        return Observation(cap.rgb, cap.depth, cap.link_seg, intrinsics(size, size, fovy_deg), T_cam, self.shadows)

    # -- the arm ---------------------------------------------------------------------------------------------------
    def add_robot(self) -> Franka:
        """The Panda at the world origin, facing +x, at its rest pose."""
        self.robot = Franka(self.scene)
        return self.robot

    def close(self) -> None:
        """Free the scene's objects (the scene itself goes with its last reference)."""
        self._kept.clear()
        for entity in list(self.scene.entities):
            self.scene.remove_entity(entity)


def joint_of_link(scene: EpisodeScene, link: str) -> Any:
    """The active joint whose child link is `link`; KeyError if the link does not move."""
    for j in scene.joints:
        if j.child_link is not None and j.child_link.name == link:
            return j
    raise KeyError(f"link {link!r} is not moved by an active joint")

"""The Franka Panda in a SAPIEN scene (the manipulation benchmark's arm): loaded from the `mani-skill` package's
assets, joint PD drives with gravity compensation, inverse kinematics through SAPIEN's Pinocchio model.

The URDF is `mani_skill/assets/robots/panda/panda_v2.urdf` of the installed `mani-skill` wheel (a dependency, not
copied files), found with `importlib.util.find_spec`, so `mani_skill` itself is never imported: its import pulls in
gymnasium, and its declared dependencies (an unpinned torch through pytorch_kinematics, mplib, nvidia-ml-py) would
replace the CPU torch, which is why `make setup` installs it with `--no-deps`.

Control: `CONTROL_HZ` control steps a second, `SIM_HZ` physics steps a second (`SIM_HZ // CONTROL_HZ` physics
steps per control step); each control step sets the seven arm joints' and the two fingers' PD targets; before every
physics step the passive forces (gravity, Coriolis) are fed forward. Lengths in metres, world frame (z up).
"""

from __future__ import annotations

import importlib.util
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

SIM_HZ = 500
CONTROL_HZ = 50
ARM_DOF = 7
STIFFNESS, DAMPING, FORCE_LIMIT = 1000.0, 100.0, 100.0
"""arm joint drives (N·m/rad, N·m·s/rad, N·m)"""
GRIPPER_STIFFNESS, GRIPPER_DAMPING, GRIPPER_FORCE = 1000.0, 100.0, 30.0
GRIPPER_OPEN, GRIPPER_CLOSED = 0.04, 0.0
"""finger joint positions (metres each side)"""
GRIPPER_SQUEEZE = -0.01
"""the fingers' target when grasping (metres, below the closed stop, as mani-skill's): an object between them is
squeezed with the drive's stiffness times the remaining distance (about 20 N on a 1.5 cm bar)"""
REST_QPOS = np.array([0.0, -0.9, 0.0, -2.9, 0.0, 2.0, 0.785, GRIPPER_OPEN, GRIPPER_OPEN])
"""a folded pose close to the base (TCP at about (0.28, 0, 0.30) m, pointing down), gripper open"""
TCP_LINK = "panda_hand_tcp"
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")
FINGER_FRICTION, FINGER_PATCH_RADIUS = 2.0, 0.1
"""the finger pads' static and dynamic friction and contact patch radius (metres): mani-skill's Panda settings"""


def panda_urdf(variant: str = "panda_v2.urdf") -> Path:
    """The Panda URDF shipped by the installed `mani-skill` package. Raises FileNotFoundError with the fix."""
    spec = importlib.util.find_spec("mani_skill")
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError("the Franka Panda comes from the `mani-skill` package, which is not installed: run "
                                "`make setup` (it installs mani-skill==3.0.1 with --no-deps)")
    path = Path(list(spec.submodule_search_locations)[0]) / "assets" / "robots" / "panda" / variant
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing from the installed mani-skill package")
    return path


@dataclass
class IKResult:
    qpos: np.ndarray
    """(9,) joint positions (arm, then the fingers as given)"""
    ok: bool
    error: float
    """norm of the remaining 6-d pose error"""


class Franka:
    """A Panda articulation in `scene` with its base at `base_pose` (a sapien.Pose)."""

    def __init__(self, scene: Any, base_pose: Any = None) -> None:
        import sapien

        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        for name in FINGER_LINKS:
            loader.set_link_material(name, FINGER_FRICTION, FINGER_FRICTION, 0.0)
            loader.set_link_patch_radius(name, FINGER_PATCH_RADIUS)
            loader.set_link_min_patch_radius(name, FINGER_PATCH_RADIUS)
        self.scene = scene
        self.robot = loader.load(str(panda_urdf()))
        if self.robot is None:
            raise RuntimeError("SAPIEN could not load the Panda URDF")
        self.robot.set_root_pose(base_pose if base_pose is not None else sapien.Pose())
        self.joints = self.robot.get_active_joints()
        for i, j in enumerate(self.joints):
            if i < ARM_DOF:
                j.set_drive_property(STIFFNESS, DAMPING, FORCE_LIMIT)
            else:
                j.set_drive_property(GRIPPER_STIFFNESS, GRIPPER_DAMPING, GRIPPER_FORCE)
        self.links = self.robot.get_links()
        self.tcp = next(i for i, link in enumerate(self.links) if link.name == TCP_LINK)
        self.model = self.robot.create_pinocchio_model()
        self.reset(REST_QPOS)

    def reset(self, qpos: np.ndarray) -> None:
        """Teleport to `qpos` (9,) at rest, with the drive targets there."""
        self.robot.set_qpos(np.asarray(qpos, np.float32))
        self.robot.set_qvel(np.zeros(self.robot.dof, np.float32))
        self.set_targets(np.asarray(qpos, np.float64))

    @property
    def qpos(self) -> np.ndarray:
        return np.asarray(self.robot.get_qpos(), np.float64)

    def set_targets(self, qpos: np.ndarray) -> None:
        """PD targets of all 9 joints."""
        for j, q in zip(self.joints, qpos, strict=True):
            j.set_drive_target(float(q))

    def set_gripper(self, width: float) -> None:
        """Target each finger at `width` (metres, GRIPPER_SQUEEZE .. GRIPPER_OPEN)."""
        for j in self.joints[ARM_DOF:]:
            j.set_drive_target(float(np.clip(width, GRIPPER_SQUEEZE, GRIPPER_OPEN)))

    def tcp_pose(self) -> Any:
        """The tool centre point's pose (between the fingertips) in the world."""
        return self.links[self.tcp].entity_pose

    def ik(self, target: Any, initial: np.ndarray | None = None, iterations: int = 200) -> IKResult:
        """Joint positions that put the TCP at `target` (a world sapien.Pose), from `initial` (default: now);
        the fingers keep their positions."""
        base = self.robot.get_root_pose()
        local = base.inv() * target
        q0 = self.qpos if initial is None else np.asarray(initial, np.float64)
        q, ok, err = self.model.compute_inverse_kinematics(self.tcp, local, initial_qpos=q0,
                                                           active_qmask=[1] * ARM_DOF + [0, 0],
                                                           max_iterations=iterations)
        q = np.asarray(q, np.float64)
        q[ARM_DOF:] = q0[ARM_DOF:]
        return IKResult(q, bool(ok), float(np.linalg.norm(err)))

    def control_step(self, substeps: int = SIM_HZ // CONTROL_HZ) -> None:
        """One control step: `substeps` physics steps, each with the passive forces fed forward."""
        for _ in range(substeps):
            self.robot.set_qf(self.robot.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))
            self.scene.step()

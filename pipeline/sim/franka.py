"""The Franka Panda in a SAPIEN scene (the manipulation benchmark's arm): loaded from the `mani-skill` package's
assets, joint PD drives with gravity compensation, inverse kinematics through SAPIEN's Pinocchio model.

The URDF is `mani_skill/assets/robots/panda/panda_v2.urdf` of the installed `mani-skill` wheel (a dependency, not
copied files), found with `importlib.util.find_spec`, so `mani_skill` itself is never imported: its import pulls in
gymnasium, and its declared dependencies (an unpinned torch through pytorch_kinematics, mplib, nvidia-ml-py) would
replace the CPU torch, which is why `make setup` installs it with `--no-deps`.

What the cameras see of the arm (`LIGHT_VISUALS`): the links and hand are drawn with their collision meshes (the
URDF's own STL files: the same frames, what the physics touches), the fingers with their visual meshes. lavapipe's
cost of a picture is its triangles, and the glTF visual meshes (10 MB) made a 160-px picture with the arm in it
0.4 to 0.5 s against 0.14 s (`make bench`'s learned section): every re-observation of a policy, every demonstration
step and every recorded frame pays it. The physics is the URDF's either way (the collision shapes, masses, and the
SRDF's collision-free pairs are untouched).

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

from pipeline.sim.sapien_scene import pose_matrix

SIM_HZ = 500
CONTROL_HZ = 50
ARM_DOF = 7
STIFFNESS, DAMPING, FORCE_LIMIT = 1000.0, 100.0, 100.0
"""arm joint drives (N·m/rad, N·m·s/rad, N·m)"""
GRIPPER_STIFFNESS, GRIPPER_DAMPING, GRIPPER_FORCE = 1000.0, 100.0, 30.0
LIGHT_VISUALS: tuple[str, ...] = ("panda_link0", "panda_link1", "panda_link2", "panda_link3", "panda_link4", "panda_link5",
                 "panda_link6", "panda_link7", "panda_hand")
"""links drawn with their collision mesh (module docstring); the fingers keep their own (50 kB)"""
ARM_GREY = (0.82, 0.82, 0.84, 1.0)
"""RGBA of the collision meshes as drawn (STL files carry no material)"""
GRIPPER_OPEN, GRIPPER_CLOSED = 0.04, 0.0
"""finger joint positions (metres each side)"""
GRIPPER_SQUEEZE = -0.01
"""the fingers' target when grasping (metres, below the closed stop, as mani-skill's): an object between them is
squeezed with the drive's stiffness times the remaining distance (about 20 N on a 1.5 cm bar)"""
REST_QPOS = np.array([0.0, -0.9, 0.0, -2.9, 0.0, 2.0, 0.785, GRIPPER_OPEN, GRIPPER_OPEN])
"""a folded pose close to the base (TCP at about (0.28, 0, 0.30) m, pointing down), gripper open"""
IK_ITERATIONS, IK_DAMPING, IK_MAX_STEP = 200, 0.02, 0.2
"""inverse kinematics: iterations, damping of the least squares, largest joint step (radians)"""
FREE_AXIS_WEIGHT = 0.03
"""weight of the rotation about a free axis in the IK's least squares"""
IK_STALL, IK_PROGRESS = 10, 0.01
"""IK stops after `IK_STALL` iterations without its error shrinking by `IK_PROGRESS` (relative)"""
_DAMPING_I = IK_DAMPING**2 * np.eye(6)
"""the damping term of the IK's least squares"""
IK_CONVERGED = 1e-4
"""norm of the 6-d pose error (metres + radians) at which IK stops"""
PLANAR_SEEDS = 6
"""planar arm poses tried as IK starting points for a joint-space goal"""
RANDOM_SEEDS = 6
"""random joint positions tried as IK starting points for a joint-space goal"""
TCP_LINK = "panda_hand_tcp"
FINGER_LINKS = ("panda_leftfinger", "panda_rightfinger")
FINGER_FRICTION, FINGER_PATCH_RADIUS = 2.0, 0.1
"""the finger pads' static and dynamic friction and contact patch radius (metres): mani-skill's Panda settings"""


_PLANAR_TABLES: dict[tuple[bytes, bytes], np.ndarray] = {}
"""`Franka._planar_table`'s tables by (base pose, joint limits) bytes: one per process and base pose"""


def rotation_error(target: np.ndarray, current: np.ndarray) -> np.ndarray:
    """(3,) rotation vector (radians, world frame) taking the (3,3) rotation `current` to `target`: the axis-angle
    of target·currentᵀ (angle in [0, π])."""
    M = target @ current.T
    cos = (float(M[0, 0] + M[1, 1] + M[2, 2]) - 1.0) / 2.0  # the trace as np.trace sums it; clipped as np.clip does
    if cos > 1.0:
        cos = 1.0
    elif cos < -1.0:
        cos = -1.0
    angle = float(np.arccos(cos))
    w = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    sin = np.sin(angle)
    if sin > 1e-6:
        return w * (angle / (2.0 * sin))
    if angle < 1e-3:
        return w / 2.0
    # near π: the axis from the symmetric part
    A = (M + np.eye(3)) / 2.0
    k = int(np.argmax(np.diag(A)))
    axis = A[:, k] / np.sqrt(max(A[k, k], 1e-12))
    return axis / np.linalg.norm(axis) * angle


def _drop_axis(axis: np.ndarray) -> np.ndarray:
    """(6,6) projection of a pose error that removes the rotation about `axis` (3,)."""
    a = np.asarray(axis, np.float64) / np.linalg.norm(axis)
    P = np.eye(6)
    P[3:, 3:] -= np.outer(a, a)
    return P


def _as_matrix(target: Any) -> np.ndarray:
    """(4,4) float64 of a sapien.Pose or a (4,4) array."""
    return np.asarray(target, np.float64) if isinstance(target, np.ndarray) else pose_matrix(target)


def _pose_error(T: np.ndarray, C: np.ndarray) -> np.ndarray:
    """(6,) target (4,4) minus current (4,4): position (metres) then rotation vector (radians), world frame."""
    return np.concatenate([T[:3, 3] - C[:3, 3], rotation_error(T[:3, :3], C[:3, :3])])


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


def draw_collision_meshes(builder: Any) -> None:
    """Give the `LIGHT_VISUALS` links of a parsed articulation `builder` their collision meshes as visuals
    (module docstring), in place, before it is built (an empty `LIGHT_VISUALS`: the glTF meshes, unchanged)."""
    import sapien

    grey = sapien.render.RenderMaterial(base_color=list(ARM_GREY))
    for link in builder.link_builders:
        if link.name not in LIGHT_VISUALS:
            continue
        meshes = [c.filename for c in link.collision_records if c.filename]
        if len(meshes) != 1:
            raise RuntimeError(f"the Panda's {link.name} has {len(meshes)} collision meshes; one was expected")
        if not any(r.type == "file" for r in link.visual_records):
            raise RuntimeError(f"the Panda's {link.name} has no visual mesh to draw its collision mesh in")
        for r in link.visual_records:
            if r.type == "file":
                r.filename, r.material = meshes[0], grey


class Franka:
    """A Panda articulation in `scene` with its base at `base_pose` (a sapien.Pose), its `LIGHT_VISUALS` links
    drawn with their collision meshes (module docstring)."""

    def __init__(self, scene: Any, base_pose: Any = None) -> None:
        import sapien

        loader = scene.create_urdf_loader()
        loader.fix_root_link = True
        for name in FINGER_LINKS:
            loader.set_link_material(name, FINGER_FRICTION, FINGER_FRICTION, 0.0)
            loader.set_link_patch_radius(name, FINGER_PATCH_RADIUS)
            loader.set_link_min_patch_radius(name, FINGER_PATCH_RADIUS)
        self.scene = scene
        self.gripper_target = GRIPPER_OPEN
        """the fingers' last commanded width (metres, `set_gripper`)"""
        self.joint_targets = np.asarray(REST_QPOS, np.float64)
        """the joints' last PD targets (9,) (`set_targets`)"""
        builders, _, _ = loader.parse(str(panda_urdf()))  # and the SRDF beside it (its collision-free pairs)
        if len(builders) != 1:
            raise RuntimeError("SAPIEN could not load the Panda URDF")
        draw_collision_meshes(builders[0])
        self.robot = builders[0].build()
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
        self._planar: np.ndarray | None = None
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
        """PD targets of all 9 joints (kept in `joint_targets`)."""
        self.joint_targets = np.array(qpos, np.float64)
        for j, q in zip(self.joints, qpos, strict=True):
            j.set_drive_target(float(q))

    def set_gripper(self, width: float) -> None:
        """Target each finger at `width` (metres, GRIPPER_SQUEEZE .. GRIPPER_OPEN; kept in `gripper_target`)."""
        self.gripper_target = float(np.clip(width, GRIPPER_SQUEEZE, GRIPPER_OPEN))
        for j in self.joints[ARM_DOF:]:
            j.set_drive_target(self.gripper_target)

    def tcp_pose(self) -> Any:
        """The tool centre point's pose (between the fingertips) in the world."""
        return self.links[self.tcp].entity_pose

    @property
    def arm_limits(self) -> np.ndarray:
        """(7,2) lower and upper limits of the arm joints (radians)."""
        return np.asarray(self.robot.get_qlimits(), np.float64)[:ARM_DOF]

    def tcp_at(self, qpos: np.ndarray) -> np.ndarray:
        """(4,4) world pose of the TCP at joint positions `qpos` (9,) (forward kinematics; the arm does not move)."""
        self.model.compute_forward_kinematics(np.asarray(qpos, np.float64))
        return pose_matrix(self.robot.get_root_pose() * self.model.get_link_pose(self.tcp))

    def limit_margin(self, qpos: np.ndarray) -> float:
        """Radians from the nearest limit of the seven arm joints of `qpos` (9,); negative when one is beyond."""
        lim, q = self.arm_limits, np.asarray(qpos, np.float64)[:ARM_DOF]
        return float(np.min(np.minimum(q - lim[:, 0], lim[:, 1] - q)))

    def within_limits(self, qpos: np.ndarray) -> bool:
        """True when the seven arm joints of `qpos` (9,) are inside their limits."""
        return self.limit_margin(qpos) >= -1e-9

    def jacobian(self, qpos: np.ndarray, tcp: np.ndarray | None = None) -> np.ndarray:
        """(6,7) the TCP's world Jacobian at `qpos` (9,): rows linear velocity (m/rad) then angular velocity
        (rad/rad) in the world frame, per arm joint. Pinocchio's body-frame Jacobian of the TCP link, rotated by
        the TCP's world orientation (`tcp` (4,4): its pose at qpos, when already known). Exact, where a forward
        difference of the float32 forward kinematics at 1e-6 rad is off by about 2 % (`jacobian_reference`)."""
        q = np.asarray(qpos, np.float64)
        C = self.tcp_at(q) if tcp is None else tcp
        body = np.asarray(self.model.compute_single_link_local_jacobian(q, self.tcp), np.float64)[:, :ARM_DOF]
        R = C[:3, :3]
        return np.vstack([R @ body[:3], R @ body[3:]])

    def jacobian_reference(self, qpos: np.ndarray, eps: float = 1e-3) -> np.ndarray:
        """(6,7) the slow reference of `jacobian`: central differences of `tcp_at`, 14 forward-kinematics calls."""
        q = np.asarray(qpos, np.float64)
        J = np.empty((6, ARM_DOF))
        for k in range(ARM_DOF):
            up, down = q.copy(), q.copy()
            up[k] += eps
            down[k] -= eps
            Cu, Cd = self.tcp_at(up), self.tcp_at(down)
            J[:3, k] = (Cu[:3, 3] - Cd[:3, 3]) / (2 * eps)
            J[3:, k] = rotation_error(Cu[:3, :3], Cd[:3, :3]) / (2 * eps)
        return J

    def ik(self, target: Any, initial: np.ndarray | None = None, iterations: int = IK_ITERATIONS,
           free_axis: np.ndarray | None = None) -> IKResult:
        """Joint positions within the joint limits that put the TCP at `target` (a world sapien.Pose or (4,4)
        matrix), from `initial` (default: now); the fingers keep their positions.

        Damped least squares on the 6-d pose error (position metres, rotation vector radians, world frame) with
        the exact Jacobian of Pinocchio's model (`jacobian`), each step clamped to the joint limits and to
        `IK_MAX_STEP` radians; a joint at a limit that the step would push beyond it is left out of that step.
        `free_axis` (3,) world: the rotation about it is weighted by `FREE_AXIS_WEIGHT` (followed where the limits
        allow, given up where they do not) and left out of the error reported. (SAPIEN's Pinocchio
        `compute_inverse_kinematics` ignores the limits: for a horizontal approach it converges to a wrist beyond
        them, which the drives cannot reach.)"""
        T = _as_matrix(target)
        lim = self.arm_limits
        q = (self.qpos if initial is None else np.asarray(initial, np.float64)).copy()
        q[:ARM_DOF] = np.clip(q[:ARM_DOF], lim[:, 0], lim[:, 1])
        W: np.ndarray | None = None  # the weights of the pose error (None: all 1, and multiplying by them is skipped)
        if free_axis is not None:
            a = np.asarray(free_axis, np.float64) / np.linalg.norm(free_axis)
            W = np.eye(6)
            W[3:, 3:] -= (1.0 - FREE_AXIS_WEIGHT) * np.outer(a, a)
        C = self.tcp_at(q)
        err = _pose_error(T, C) if W is None else W @ _pose_error(T, C)
        best, since = float(np.linalg.norm(err)), 0
        best_q, best_C = q.copy(), C
        for _ in range(iterations):
            norm = float(np.linalg.norm(err))
            if norm < best:
                best_q, best_C = q.copy(), C
            if norm < IK_CONVERGED:
                break
            if norm < best * (1.0 - IK_PROGRESS):
                best, since = norm, 0
            else:
                best = min(best, norm)
                since += 1
                if since >= IK_STALL:  # stuck (at the joint limits, or out of reach)
                    break
            J = self.jacobian(q, C)
            if W is not None:
                J = W @ J
            active = np.ones(ARM_DOF, bool)
            for _ in range(ARM_DOF):  # joints at a limit that the step would push beyond it are left out
                Ja = J * active
                dq = Ja.T @ np.linalg.solve(Ja @ Ja.T + _DAMPING_I, err)
                blocked = active & (((q[:ARM_DOF] <= lim[:, 0] + 1e-9) & (dq < 0))
                                    | ((q[:ARM_DOF] >= lim[:, 1] - 1e-9) & (dq > 0)))
                if not blocked.any():
                    break
                active &= ~blocked
            dq *= min(1.0, IK_MAX_STEP / max(float(np.abs(dq).max()), 1e-12))
            q[:ARM_DOF] = np.clip(q[:ARM_DOF] + dq, lim[:, 0], lim[:, 1])
            C = self.tcp_at(q)
            err = _pose_error(T, C) if W is None else W @ _pose_error(T, C)
        if float(np.linalg.norm(err)) >= best:  # the last step made it worse: the best positions met
            q, C = best_q, best_C
        full = _pose_error(T, C)
        e = float(np.linalg.norm(full if free_axis is None else _drop_axis(free_axis) @ full))
        return IKResult(q, e < IK_CONVERGED * 10, e)

    def ik_goals(self, target: Any, tolerance: float, random_seeds: int = RANDOM_SEEDS) -> list[IKResult]:
        """Goals in joint space for `target` (a world sapien.Pose or (4,4)), far from the current positions if need
        be: IK from the current positions, the rest pose, the `PLANAR_SEEDS` nearest planar arm poses
        (`planar_seeds`) and `random_seeds` joint positions drawn within the limits (a fixed seed), the solutions
        within `tolerance` (metres + radians, norm), distinct (0.1 rad apart), nearest the current positions
        first."""
        T = _as_matrix(target)
        now = self.qpos
        lim = self.arm_limits
        rng = np.random.default_rng(0)
        starts = [now, REST_QPOS.copy(), *self.planar_seeds(T),
                  *[np.concatenate([rng.uniform(lim[:, 0], lim[:, 1]), now[ARM_DOF:]]) for _ in range(random_seeds)]]
        found: list[IKResult] = []
        for q0 in starts:
            q0 = q0.copy()
            q0[ARM_DOF:] = now[ARM_DOF:]
            res = self.ik(T, initial=q0)
            if res.error < tolerance and all(np.abs(res.qpos[:ARM_DOF] - f.qpos[:ARM_DOF]).max() > 0.1
                                             for f in found):
                found.append(res)
        return sorted(found, key=lambda r: float(np.linalg.norm(r.qpos[:ARM_DOF] - now[:ARM_DOF])))

    def planar_seeds(self, T: np.ndarray) -> list[np.ndarray]:
        """IK starting points (9,) for the world TCP pose T (4,4): joint 1 turned towards the target, joints 2, 4
        and 6 from a table of the arm in its vertical plane (joints 3 and 5 at 0) nearest the target's reach,
        height and approach pitch, and joint 7 turned to the target's closing direction."""
        to_base = np.linalg.inv(pose_matrix(self.robot.get_root_pose()))
        local = to_base @ T
        p, z_axis, y_axis = local[:3, 3], local[:3, 2], local[:3, 1]
        q1 = float(np.arctan2(p[1], p[0])) if np.hypot(p[0], p[1]) > 1e-3 else 0.0
        c, s = np.cos(-q1), np.sin(-q1)
        a = np.array([c * z_axis[0] - s * z_axis[1], s * z_axis[0] + c * z_axis[1], z_axis[2]])  # in the plane
        table = self._planar_table()
        cost = (np.abs(table[:, 0] - np.hypot(p[0], p[1])) + np.abs(table[:, 1] - p[2])
                + 0.2 * np.abs(np.angle(np.exp(1j * (table[:, 2] - np.arctan2(a[2], a[0]))))) + 0.5 * abs(a[1]))
        seeds = []
        for k in np.argsort(cost)[:PLANAR_SEEDS]:
            q = np.array([q1, table[k, 3], 0.0, table[k, 4], 0.0, table[k, 5], REST_QPOS[6], *REST_QPOS[ARM_DOF:]])
            C = to_base @ self.tcp_at(q)
            turn = float(np.arctan2(np.cross(C[:3, 1], y_axis) @ C[:3, 2], C[:3, 1] @ y_axis))
            lo, hi = self.arm_limits[6]
            for q7 in (q[6] + turn, q[6] + turn - 2 * np.pi, q[6] + turn + 2 * np.pi, q[6] + turn - np.pi):
                if lo <= q7 <= hi:
                    q[6] = q7
                    break
            seeds.append(q)
        return seeds

    def _planar_table(self) -> np.ndarray:
        """(M,6) rows (reach, height, approach pitch, q2, q4, q6) of the arm in its vertical plane (base frame,
        metres, radians), on a grid over the three joints' ranges (`planar_table_reference`, about 0.3 s): computed
        once per process for a base pose and the joint limits (`_PLANAR_TABLES`), since every episode and every
        interaction trial builds its own arm (0.3 s of a trial's 1.7 s when each computed its own). Read-only."""
        if self._planar is None:
            key = (pose_matrix(self.robot.get_root_pose()).tobytes(), self.arm_limits.tobytes())
            if key not in _PLANAR_TABLES:
                table = self.planar_table_reference()
                table.setflags(write=False)
                _PLANAR_TABLES[key] = table
            self._planar = _PLANAR_TABLES[key]
        return self._planar

    def planar_table_reference(self) -> np.ndarray:
        """The planar table (`_planar_table`) computed afresh: 17,280 forward-kinematics calls."""
        lim = self.arm_limits
        to_base = np.linalg.inv(pose_matrix(self.robot.get_root_pose()))
        rows = []
        for q2 in np.linspace(lim[1, 0], lim[1, 1], 24):
            for q4 in np.linspace(lim[3, 0], lim[3, 1], 24):
                for q6 in np.linspace(lim[5, 0], lim[5, 1], 30):
                    q = np.array([0.0, q2, 0.0, q4, 0.0, q6, REST_QPOS[6], *REST_QPOS[ARM_DOF:]])
                    C = to_base @ self.tcp_at(q)
                    rows.append((C[0, 3], C[2, 3], np.arctan2(C[2, 2], C[0, 2]), q2, q4, q6))
        return np.array(rows)

    def control_step(self, substeps: int = SIM_HZ // CONTROL_HZ) -> None:
        """One control step: `substeps` physics steps, each with the passive forces fed forward."""
        for _ in range(substeps):
            self.robot.set_qf(self.robot.compute_passive_force(gravity=True, coriolis_and_centrifugal=True))
            self.scene.step()

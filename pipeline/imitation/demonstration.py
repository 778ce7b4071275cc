"""What a behaviour-cloned policy sees and does, and the recorder that writes the oracle's episodes down as
demonstrations (docs/conventions.md §13).

Every `DEMO_EVERY` control steps of an episode (counted over the whole episode: the transit and every plan after
it) the camera takes another picture from the episode's viewpoint at `DEMO_IMAGE_SIZE` pixels (the arm's pixels
are background: `EpisodeScene.reobserve`); the observation is `n_points` of the object's observed points (world
metres, the target part not marked) and the robot's state (`robot_state`); the action between two such steps is
the commanded tool centre point at the next observation relative to the TCP now (`pose_delta`, world frame; the
commanded pose is the TCP's at the joints' PD targets, which the arm follows with a lag: where it was told to go,
not the shorter way it went, and from where the arm is, so that a policy's errors do not add up in the command)
and the fingers' commanded width over the interval.
The policy (`bc_episode`) takes the same observations at the same rate and plays its actions back the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.geometry.camera import backproject
from pipeline.manipulation.episode_scene import EpisodeScene, Observation
from pipeline.seeding import derive_seed
from pipeline.sim.franka import ARM_DOF, GRIPPER_OPEN, Franka
from pipeline.sim.sapien_scene import pose_matrix

DEMO_EVERY = 10
"""control steps between two observations (5 per second at the 50 Hz control rate)"""
DEMO_IMAGE_SIZE = 160
"""pixels (square) of the policy's camera: the episode's viewpoint and field of view, at a low resolution (the
ManiSkill baselines' cameras are 128 px)"""
STATE_DIM = ARM_DOF + 2 + 3 + 6
"""joint positions (9), the TCP's position (3) and the first two columns of its rotation (6)"""
TCP_SLICE = (ARM_DOF + 2, ARM_DOF + 5)
"""where the TCP's position lies in the state"""
ACTION_DIM = 7
"""the TCP's translation (3, metres) and rotation vector (3, radians), world frame, then the fingers' width over
`GRIPPER_OPEN` (1)"""


def robot_state(robot: Franka) -> np.ndarray:
    """(STATE_DIM,) float32: joint positions, TCP position, TCP rotation's first two columns."""
    T = pose_matrix(robot.tcp_pose())
    return np.concatenate([robot.qpos, T[:3, 3], T[:3, 0], T[:3, 1]]).astype(np.float32)


def state_tcp(state: np.ndarray) -> np.ndarray:
    """(4,4) the TCP pose a `robot_state` vector holds."""
    a, b = TCP_SLICE
    x, y = state[b:b + 3].astype(np.float64), state[b + 3:b + 6].astype(np.float64)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, np.cross(x, y)
    T[:3, 3] = state[a:b]
    return T


def pose_delta(T0: np.ndarray, T1: np.ndarray) -> np.ndarray:
    """(6,) the motion from pose T0 (4,4) to T1 (4,4): translation (metres) and rotation vector (radians) of
    R1 R0ᵀ, both in the world frame (`apply_delta` inverts it)."""
    rot = Rotation.from_matrix(T1[:3, :3] @ T0[:3, :3].T).as_rotvec()
    return np.concatenate([T1[:3, 3] - T0[:3, 3], rot])


def apply_delta(T0: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """(4,4) pose T0 (4,4) moved by `delta` (6,) (`pose_delta`'s form)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_rotvec(np.asarray(delta[3:6], np.float64)).as_matrix() @ T0[:3, :3]
    T[:3, 3] = T0[:3, 3] + delta[:3]
    return T


def object_cloud(obs: Observation, n_points: int, seed: int) -> np.ndarray:
    """(n_points,3) float32 world metres: the object's observed pixels, drawn by `seed` (with repeats when fewer are
    seen; zeros when none is)."""
    keep = (obs.depth > 0) & (obs.link_seg >= 0)
    if not keep.any():
        return np.zeros((n_points, 3), np.float32)
    cam = backproject(obs.depth, obs.K)[keep]
    world = cam @ obs.cam2world[:3, :3].T + obs.cam2world[:3, 3]
    rng = np.random.default_rng(seed)
    rows = rng.choice(len(world), n_points, replace=len(world) < n_points)
    return world[rows].astype(np.float32)


@dataclass
class DemoRequest:
    """Asks `episode.run_episode` to record its episode as a demonstration of `n_points` points an observation;
    the episode leaves its recorder in `recorder` (None: it ended before the arm moved)."""

    n_points: int
    recorder: DemoRecorder | None = None

    def arrays(self) -> dict[str, np.ndarray]:
        """The recorder's `DemoRecorder.arrays` (empty ones without a recorder)."""
        if self.recorder is None:
            return {"demo_points": np.zeros((0, self.n_points, 3), np.float32),
                    "demo_state": np.zeros((0, STATE_DIM), np.float32),
                    "demo_action": np.zeros((0, ACTION_DIM), np.float32), "demo_step": np.zeros(0, np.int32)}
        return self.recorder.arrays()


@dataclass(frozen=True)
class DemoSample:
    """One observation of an episode: the object's points (N,3), the robot's state (STATE_DIM,), and the commanded
    TCP pose (4,4) (at the joints' PD targets) and fingers' width (metres) at that moment."""

    points: np.ndarray
    state: np.ndarray
    command: np.ndarray
    gripper: float


def observe_for_policy(scene: EpisodeScene, robot: Franka, n_points: int, seed: int, index: int, fov_deg: float
                       ) -> DemoSample:
    """The policy's observation now (the `index`-th of its episode; its points drawn by (seed, index))."""
    obs = scene.reobserve(DEMO_IMAGE_SIZE, fov_deg)
    points = object_cloud(obs, n_points, derive_seed(seed, "demonstration", f"points/{index}"))
    return DemoSample(points, robot_state(robot), robot.tcp_at(robot.joint_targets), robot.gripper_target)


class DemoRecorder:
    """Records an episode as a demonstration: a `control.Grabber` that takes the policy's observation at each
    call (the episode calls it every `DEMO_EVERY` control steps, `control.Recorders`) and one at its start."""

    def __init__(self, scene: EpisodeScene, robot: Franka, n_points: int, seed: int, fov_deg: float) -> None:
        self.scene, self.robot, self.n_points, self.seed, self.fov = scene, robot, n_points, seed, fov_deg
        self.samples: list[DemoSample] = []
        self.grab()  # the observation before the first motion

    def grab(self) -> None:
        self.samples.append(observe_for_policy(self.scene, self.robot, self.n_points, self.seed, len(self.samples),
                                               self.fov))

    def arrays(self) -> dict[str, np.ndarray]:
        """demo_points (S,N,3), demo_state (S,STATE_DIM), demo_action (S,ACTION_DIM) float32 and demo_step (S,)
        int32 (control steps since the start): every observation but the last, with the action that followed it
        (the next observation's commanded TCP pose from the TCP now, and the fingers' width commanded in between)."""
        s = self.samples
        if len(s) < 2:
            return DemoRequest(self.n_points).arrays()
        actions = [np.concatenate([pose_delta(state_tcp(a.state), b.command), [b.gripper / GRIPPER_OPEN]])
                   for a, b in zip(s[:-1], s[1:], strict=True)]
        return {"demo_points": np.stack([x.points for x in s[:-1]]),
                "demo_state": np.stack([x.state for x in s[:-1]]),
                "demo_action": np.asarray(actions, np.float32),
                "demo_step": (np.arange(len(s) - 1) * DEMO_EVERY).astype(np.int32)}

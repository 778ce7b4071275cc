"""Scripted policies from the target part's estimated pose alone (the GAPartNet heuristics; docs/conventions.md §11).

A policy turns a `PartEstimate` into a `Plan`: segments of tool-centre-point (TCP) poses, one per control step, each
with a gripper command. TCP axes: z = approach direction (from the hand towards the fingertips), y = the direction
the fingers close along, x = y × z. World metres, radians.

- open_drawer: grasp the handle (closing across its thin axis, approaching against the drawer's pull direction +x̂),
  or, without a handle, pinch the front panel's top edge from above; pull along +x̂ by the drawer's depth (box x).
- open_door: grasp the handle (approaching against the door's front normal +ẑ), or pinch the free edge across the
  door's thickness; follow the arc about the estimated hinge by `DOOR_ANGLE`.
- manipulate_handle: grasp the bar (the box's +ẑ face, closing across its thin y) and turn it about its axis
  (box x through the box's bottom) by `HANDLE_ANGLE`.
- press_button: fingers closed, approach along the button's +ẑ, press along −ẑ by the button's height (box z),
  and hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from pipeline.manipulation.targets import Box, PartEstimate
from pipeline.sim.franka import CONTROL_HZ, GRIPPER_CLOSED, GRIPPER_OPEN, GRIPPER_SQUEEZE

PRE_GRASP = 0.10
"""metres back along the approach direction before the final straight approach"""
LINEAR_SPEED = 0.15
"""m/s of straight-line motions (approach, pull, press: `PRESS_SPEED`)"""
PRESS_SPEED = 0.02
ANGULAR_SPEED = 0.4
"""rad/s along an arc"""
DOOR_ANGLE = 1.6
"""radians a door is opened by (the generated doors' range: 1.45-1.6)"""
HANDLE_ANGLE = 2.6
"""radians a hinge handle is turned by (lying on one side to the other)"""
FINGERTIPS = np.array([0.0, 0.0, 0.0095])
"""the closed fingers' tip centre in the TCP frame (metres; the Panda's finger geometry)"""
TRANSIT_STEPS, SETTLE_STEPS, CLOSE_STEPS, HOLD_STEPS = 60, 15, 20, 30


@dataclass
class Segment:
    """`poses` (n,4,4) TCP targets, one per control step; `gripper` the fingers' target (metres each side);
    `grasping`: the part should be held during it (slip is checked); `joint_space`: only the last pose is a
    goal, reached by interpolating the joint positions (a transit, where the path in between does not matter)."""

    name: str
    poses: np.ndarray
    gripper: float
    grasping: bool = False
    joint_space: bool = False
    free_axis: np.ndarray | None = None


@dataclass
class Plan:
    """The segments in order, and the grasp pose (4,4) (where the part is held; for slip checks)."""

    segments: list[Segment]
    grasp: np.ndarray


def _unit(v: np.ndarray) -> np.ndarray:
    return np.asarray(v, np.float64) / np.linalg.norm(v)


def tcp_frame(approach: np.ndarray, close: np.ndarray) -> np.ndarray:
    """(3,3) TCP rotation with z = approach and y = the closing direction (made orthogonal to z)."""
    z = _unit(approach)
    y = np.asarray(close, np.float64) - (np.asarray(close, np.float64) @ z) * z
    if np.linalg.norm(y) < 1e-6:
        raise ValueError("the closing direction is parallel to the approach")
    y = _unit(y)
    return np.stack([np.cross(y, z), y, z], axis=1)


def pose(R: np.ndarray, p: np.ndarray) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


def steps_for(distance: float, speed: float) -> int:
    return max(2, int(np.ceil(abs(distance) / speed * CONTROL_HZ)))


def line(T0: np.ndarray, T1: np.ndarray, n: int) -> np.ndarray:
    """(n,4,4) poses from T0 (exclusive) to T1 (inclusive): positions linear, rotations slerped."""
    s = np.linspace(0.0, 1.0, n + 1)[1:]
    rots = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([T0[:3, :3], T1[:3, :3]])))(s).as_matrix()
    out = np.repeat(np.eye(4)[None], n, axis=0)
    out[:, :3, :3] = rots
    out[:, :3, 3] = T0[:3, 3] + s[:, None] * (T1[:3, 3] - T0[:3, 3])
    return out


def arc(T0: np.ndarray, axis: np.ndarray, origin: np.ndarray, angle: float, n: int) -> np.ndarray:
    """(n,4,4) poses of T0 carried about the line through `origin` along `axis` by angle·k/n, k = 1..n."""
    out = np.empty((n, 4, 4))
    for k, a in enumerate(np.linspace(0.0, angle, n + 1)[1:]):
        Rk = Rotation.from_rotvec(_unit(axis) * a).as_matrix()
        out[k] = np.eye(4)
        out[k, :3, :3] = Rk @ T0[:3, :3]
        out[k, :3, 3] = Rk @ (T0[:3, 3] - origin) + origin
    return out


def hold(T: np.ndarray, n: int) -> np.ndarray:
    return np.repeat(T[None], n, axis=0)


def _grasp_and_move(start: np.ndarray, grasp: np.ndarray, motion: np.ndarray, name: str,
                    free_axis: np.ndarray | None = None) -> Plan:
    """Transit to the pre-grasp pose, approach, close, follow `motion` (n,4,4) holding, hold still; `free_axis`:
    while holding, the hand's rotation about it is left to the arm (the held bar turns between the fingers)."""
    approach = grasp[:3, 2]
    pre = grasp.copy()
    pre[:3, 3] -= PRE_GRASP * approach
    segs = [Segment("transit", line(start, pre, TRANSIT_STEPS), GRIPPER_OPEN, joint_space=True),
            Segment("approach", line(pre, grasp, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_OPEN),
            Segment("settle", hold(grasp, SETTLE_STEPS), GRIPPER_OPEN),
            Segment("close", hold(grasp, CLOSE_STEPS), GRIPPER_SQUEEZE),
            Segment(name, motion, GRIPPER_SQUEEZE, grasping=True, free_axis=free_axis),
            Segment("hold", hold(motion[-1], HOLD_STEPS), GRIPPER_SQUEEZE, grasping=True, free_axis=free_axis)]
    return Plan(segs, grasp)


def handle_grasp(handle: Box, approach: np.ndarray) -> np.ndarray:
    """(4,4) TCP pose at a fixed handle's centre, approaching along `approach`, closing across its thinnest axis
    that is not the approach."""
    order = np.argsort(handle.size)
    close = next(handle.R[:, k] for k in order if abs(handle.R[:, k] @ _unit(approach)) < 0.7)
    return pose(tcp_frame(approach, close), handle.t)


def open_drawer(est: PartEstimate, start: np.ndarray) -> Plan:
    b = est.box
    x, z = b.R[:, 0], b.R[:, 2]
    if est.handle is not None:
        grasp = handle_grasp(est.handle, -x)
    else:  # pinch the front panel's top edge from above
        grasp = pose(tcp_frame(-z, x), b.t + x * (b.size[0] / 2 - 0.01) + z * (b.size[2] / 2 - 0.02))
    pulled = grasp.copy()
    pulled[:3, 3] += x * b.size[0]
    return _grasp_and_move(start, grasp, line(grasp, pulled, steps_for(b.size[0], LINEAR_SPEED)), "pull")


def open_door(est: PartEstimate, start: np.ndarray) -> Plan:
    b = est.box
    y, z = b.R[:, 1], b.R[:, 2]
    if est.handle is not None:
        grasp = handle_grasp(est.handle, -z)
    else:  # pinch the free edge across the door's thickness, approaching from beyond the edge
        grasp = pose(tcp_frame(-y, z), b.t + y * (b.size[1] / 2 - 0.015))
    motion = arc(grasp, est.joint_axis, est.joint_origin, DOOR_ANGLE, steps_for(DOOR_ANGLE, ANGULAR_SPEED))
    bar = est.handle.R[:, int(np.argmax(est.handle.size))] if est.handle is not None else est.joint_axis
    free = est.joint_axis if abs(float(bar @ _unit(est.joint_axis))) > 0.7 else None
    return _grasp_and_move(start, grasp, motion, "open", free)


def manipulate_handle(est: PartEstimate, start: np.ndarray) -> Plan:
    b = est.box
    grasp = pose(tcp_frame(-b.R[:, 2], b.R[:, 1]), b.t + b.R[:, 2] * (b.size[2] / 2 - 0.005))
    motion = arc(grasp, est.joint_axis, est.joint_origin, HANDLE_ANGLE, steps_for(HANDLE_ANGLE, ANGULAR_SPEED))
    return _grasp_and_move(start, grasp, motion, "turn")


def press_button(est: PartEstimate, start: np.ndarray) -> Plan:
    """Press with the closed pair of fingertips (`FINGERTIPS`, 2.2 x 5.2 cm) centred on the button's face, the
    long side along the button's longer side (the generated buttons stand proud of their socket through their
    whole travel, so a tip wider than the button still presses it home)."""
    b = est.box
    z = b.R[:, 2]
    along = b.R[:, 0] if b.size[0] >= b.size[1] else b.R[:, 1]
    R = tcp_frame(-z, along)  # TCP y (the closed pair's long side) along the button's longer side
    face = b.t + z * b.size[2] / 2
    touch = pose(R, face + 0.005 * z - R @ FINGERTIPS)
    pre = touch.copy()
    pre[:3, 3] += PRE_GRASP * z
    depth = b.size[2] + 0.01
    pressed = touch.copy()
    pressed[:3, 3] -= (depth + 0.005) * z
    segs = [Segment("transit", line(start, pre, TRANSIT_STEPS), GRIPPER_CLOSED, joint_space=True),
            Segment("approach", line(pre, touch, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_CLOSED),
            Segment("press", line(touch, pressed, steps_for(depth, PRESS_SPEED)), GRIPPER_CLOSED),
            Segment("hold", hold(pressed, HOLD_STEPS), GRIPPER_CLOSED)]
    return Plan(segs, touch)


POLICIES = {"open_drawer": open_drawer, "open_door": open_door, "manipulate_handle": manipulate_handle,
            "press_button": press_button}


def plan(task: str, est: PartEstimate, start: np.ndarray) -> Plan:
    """The plan of `task` for the estimate, starting from the TCP pose `start` (4,4)."""
    return POLICIES[task](est, start)

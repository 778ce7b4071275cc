"""Scripted policies from the target part's estimated pose alone (docs/conventions.md §11). They are this project's
own: GAPartNet's paper describes pose-driven heuristics of this kind but released no manipulation code.

A policy turns a `PartEstimate` into a `Plan`: segments of tool-centre-point (TCP) poses, one per control step, each
with a gripper command. TCP axes: z = approach direction (from the hand towards the fingertips), y = the direction
the fingers close along, x = y × z. World metres, radians.

- open_drawer: grasp the handle (closing across its thin axis, approaching against the drawer's pull direction +x̂),
  or, without a handle, pinch the front panel's top edge from above; pull along +x̂ by the drawer's depth (box x)
  and half as far again (`DRAWER_OVERTRAVEL`), until the drawer's end of travel stops it.
- open_door: grasp the handle (approaching against the door's front normal +ẑ), or pinch the free edge across the
  door's thickness; follow the arc about the estimated hinge by `DOOR_ANGLE`.
- manipulate_handle: grasp the bar (along box x at the box's +ẑ face) from above across the handle's plane (±ŷ),
  turn it about its axis to upright, release, re-grasp along the legs (−ẑ) and turn it on to `HANDLE_ANGLE`, the
  bar free to turn in the grip; or in one grasp from the side that faces up most.
- press_button: fingers closed, approach along the button's +ẑ, press along −ẑ by the button's height (box z),
  and hold; the hand turned so its body clears the observed points around the button.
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
DOOR_ANGLE = 1.55
"""radians a door is opened by (the generated doors' range: 1.45-1.6; 90 % of 1.6 is 1.44)"""
HANDLE_ANGLE = 2.6
"""radians a hinge handle is turned by (lying on one side to the other)"""
FINGERTIPS = np.array([0.0, 0.0, 0.0095])
"""the closed fingers' tip centre in the TCP frame (metres; the Panda's finger geometry)"""
HAND_BOX = (np.array([-0.032, -0.104, -0.129]), np.array([0.032, 0.104, -0.037]))
"""the Panda hand's body (without its fingers) in the TCP frame, metres: the bounds of `panda_hand`'s collision
meshes (measured on the SAPIEN model)"""
HAND_MARGIN = 0.01
"""metres around `HAND_BOX` that observed points keep the hand from"""
GRIP_DEPTH = 0.01
"""metres: the deepest a handle's grip point lies inside its outer face"""
REGRASP_BACK = 0.06
"""metres the opened hand backs off along its approach before a second grasp"""
REGRASP_MIN = 0.3
"""radians: a hinge handle is turned in two grasps only when its bar's upright lies at least this far inside both
ends of the turn"""
READY_BACK = 0.15
"""metres from the pre-grasp pose back to the ready pose, the transit's length"""
DRAWER_OVERTRAVEL = 0.5
"""the share of the estimated depth a drawer is pulled beyond it: an estimate too shallow still opens the drawer
far enough, and the stall at the end of its travel (or the arm's reach) ends the pull (`control.execute`). The
roll-outs check the estimated depth only (`Segment.checked`)"""
SETTLE_STEPS, CLOSE_STEPS, HOLD_STEPS = 15, 20, 30


@dataclass
class Segment:
    """`poses` (n,4,4) TCP targets, one per control step; `gripper` the fingers' target (metres each side);
    `grasping`: the part should be held during it (slip is checked); `free_axis` (3,): while in it, the
    hand's rotation about this world axis may give way where the arm's joint limits require (a bar held between
    the fingers turns between them)."""

    name: str
    poses: np.ndarray
    gripper: float
    grasping: bool = False
    free_axis: np.ndarray | None = None
    arc: tuple[np.ndarray, float] | None = None
    """(axis (3,), radians) when the motion turns a part about a hinge along `axis`: the control loop may re-plan
    the rest about the hinge its own path shows (`pipeline.manipulation.compliance`)"""
    checked_steps: int | None = None
    """the first so many poses are the motion the plan needs; the rest go on past the estimate until a stall or
    the arm's reach ends them (None: every pose is needed)"""

    @property
    def checked(self) -> np.ndarray:
        """(m,4,4) the poses the kinematic roll-outs and the placement follow: the first `checked_steps`"""
        return self.poses if self.checked_steps is None else self.poses[:self.checked_steps]


@dataclass
class Plan:
    """The segments in order, the grasp pose (4,4) (where the part is held or pressed) and the ready pose (4,4):
    the TCP pose the arm is reset to before the first segment (`READY_BACK` behind the pre-grasp pose)."""

    segments: list[Segment]
    grasp: np.ndarray
    ready: np.ndarray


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


def moved_back(T: np.ndarray, distance: float, direction: np.ndarray | None = None) -> np.ndarray:
    """T (4,4) moved `distance` metres back along `direction` (default: its own approach axis, TCP z)."""
    out = T.copy()
    out[:3, 3] -= distance * (T[:3, 2] if direction is None else direction)
    return out


def _grasp_and_move(grasp: np.ndarray, motion: np.ndarray, name: str, free_axis: np.ndarray | None = None,
                    then: tuple[np.ndarray, np.ndarray] | None = None,
                    hinge: tuple[np.ndarray, float] | None = None, checked: int | None = None) -> Plan:
    """From the ready pose: transit to the pre-grasp pose, approach, close, follow `motion` (n,4,4) holding, hold
    still; `free_axis`: see `Segment`. `then` (a second grasp pose (4,4), its motion (m,4,4)): after `motion`,
    release, back off `REGRASP_BACK` along the approach, move to the second pre-grasp pose and grasp and move
    again, before the final hold. `checked`: the motion's first so many poses are what the plan needs
    (`Segment.checked_steps`; the rest goes on past the estimate), and the final hold, wherever the motion stopped,
    is not checked."""
    pre = moved_back(grasp, PRE_GRASP)
    ready = moved_back(pre, READY_BACK)
    segs = [Segment("transit", line(ready, pre, steps_for(READY_BACK, LINEAR_SPEED)), GRIPPER_OPEN),
            *_grip(pre, grasp),
            Segment(name, motion, GRIPPER_SQUEEZE, grasping=True, free_axis=free_axis, arc=hinge,
                    checked_steps=checked)]
    end = motion[-1]
    if then is not None:
        grasp2, motion2 = then
        back = moved_back(end, REGRASP_BACK)
        pre2 = moved_back(grasp2, PRE_GRASP)
        n = steps_for(float(np.linalg.norm(pre2[:3, 3] - back[:3, 3])), LINEAR_SPEED)
        segs += [Segment("release", hold(end, CLOSE_STEPS), GRIPPER_OPEN),
                 Segment("back off", line(end, back, steps_for(REGRASP_BACK, LINEAR_SPEED)), GRIPPER_OPEN),
                 Segment("transit", line(back, pre2, n), GRIPPER_OPEN),
                 *_grip(pre2, grasp2),
                 Segment(name, motion2, GRIPPER_SQUEEZE, grasping=True, free_axis=free_axis)]
        end = motion2[-1]
    segs.append(Segment("hold", hold(end, HOLD_STEPS), GRIPPER_SQUEEZE, grasping=True, free_axis=free_axis,
                        checked_steps=None if checked is None else 0))
    return Plan(segs, grasp, ready)


def _grip(pre: np.ndarray, grasp: np.ndarray) -> list[Segment]:
    """Approach from the pre-grasp pose to the grasp pose (4,4 each) with the fingers open, settle, close."""
    return [Segment("approach", line(pre, grasp, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_OPEN),
            Segment("settle", hold(grasp, SETTLE_STEPS), GRIPPER_OPEN),
            Segment("close", hold(grasp, CLOSE_STEPS), GRIPPER_SQUEEZE)]


def handle_grasp(handle: Box, approach: np.ndarray) -> np.ndarray:
    """(4,4) TCP pose on a fixed handle's grip, approaching along `approach`, closing across its thinnest axis
    that is not the approach: at the box's centre across, and along the approach half the grip's thickness (at
    most `GRIP_DEPTH`) inside the box's outer face (the bar of a line handle stands off its posts; the box's
    centre is the empty space behind it)."""
    a = _unit(approach)
    order = np.argsort(handle.size)
    k_close = next(k for k in order if abs(handle.R[:, k] @ a) < 0.7)
    k_along = int(np.argmax(np.abs(handle.R.T @ a)))
    depth = handle.size[k_along] / 2 - min(handle.size[k_close] / 2, GRIP_DEPTH)
    return pose(tcp_frame(a, handle.R[:, k_close]), handle.t - a * max(depth, 0.0))


def open_drawer(est: PartEstimate) -> Plan:
    b = est.box
    x, z = b.R[:, 0], b.R[:, 2]
    if est.handle is not None:
        grasp = handle_grasp(est.handle, -x)
    else:  # pinch the front panel's top edge from above
        grasp = pose(tcp_frame(-z, x), b.t + x * (b.size[0] / 2 - 0.01) + z * (b.size[2] / 2 - 0.02))
    reach = b.size[0] * (1 + DRAWER_OVERTRAVEL)
    pulled = grasp.copy()
    pulled[:3, 3] += x * reach
    return _grasp_and_move(grasp, line(grasp, pulled, steps_for(reach, LINEAR_SPEED)), "pull",
                           checked=steps_for(b.size[0], LINEAR_SPEED))


def open_door(est: PartEstimate) -> list[Plan]:
    """Grasp the handle; without one, pinch the free edge across the door's thickness: from above at the edge's
    upper end when the edge runs up and down (clear of a control panel's knobs beside the edge), else (or where
    the arm cannot follow that) from beyond the edge, at its middle, a quarter up or down. Each then follows the
    arc about the estimated hinge."""
    b = est.box
    x, y, z = b.R.T
    if est.handle is not None:
        grasps = [handle_grasp(est.handle, -z)]
    else:
        edge = b.t + y * (b.size[1] / 2 - 0.015)
        grasps = [pose(tcp_frame(-y, z), edge + x * f * b.size[0]) for f in (0.0, 0.25, -0.25)]
        up = x if x[2] >= 0 else -x
        if up[2] > 0.9:  # the edge's top end, from above, first: clear of what stands beside the edge
            grasps.insert(0, pose(tcp_frame(-up, z), edge - y * 0.015 + up * (b.size[0] / 2 - 0.015)))
    bar = est.handle.R[:, int(np.argmax(est.handle.size))] if est.handle is not None else est.joint_axis
    free = est.joint_axis if abs(float(bar @ _unit(est.joint_axis))) > 0.7 else None
    n = steps_for(DOOR_ANGLE, ANGULAR_SPEED)
    return [_grasp_and_move(g, arc(g, est.joint_axis, est.joint_origin, DOOR_ANGLE, n), "open", free,
                            hinge=(est.joint_axis, DOOR_ANGLE)) for g in grasps]


def upright_angle(box: Box, axis: np.ndarray) -> float:
    """Radians in [0, 2π) about `axis` (3,) (right-handed) that turn the box's +ẑ (a hinge handle's legs, from
    its pivot to its bar) most upwards (world +z)."""
    k, z = _unit(axis), box.R[:, 2]
    up = np.array([0.0, 0.0, 1.0])
    a = float(np.arctan2(np.cross(k, z) @ up, z @ up - (k @ z) * (k @ up)))
    return a % (2 * np.pi)


def manipulate_handle(est: PartEstimate) -> list[Plan]:
    """Grasp the bar (along box x at the box's +ẑ face) and turn it about its axis by `HANDLE_ANGLE`, the bar free
    to turn in the grip. Preferred: in two grasps, first from across the handle's plane (±ŷ, closing across ẑ,
    the side approaching most downwards: onto a bar lying on the body's side) up to the bar's upright (where that
    hand would next meet the body), then, released and backed off, along the legs (−ẑ from above, closing across
    ŷ: the hand stays outside the circle the bar sweeps) the rest of the way. Then in one grasp along the legs
    or across the plane, the one approaching most downwards first."""
    b = est.box
    x, y, z = b.R.T
    grip = b.t + z * (b.size[2] / 2 - 0.005)
    axis, origin = est.joint_axis, est.joint_origin
    across = sorted(((y, z), (-y, z)), key=lambda ac: float(ac[0][2]))
    out = []
    first = upright_angle(b, axis)
    if REGRASP_MIN <= first <= HANDLE_ANGLE - REGRASP_MIN:
        g1 = pose(tcp_frame(*across[0]), grip)
        turn1 = arc(g1, axis, origin, first, steps_for(first, ANGULAR_SPEED))
        g2 = arc(pose(tcp_frame(-z, y), grip), axis, origin, first, 1)[0]
        rest = HANDLE_ANGLE - first
        turn2 = arc(g2, axis, origin, rest, steps_for(rest, ANGULAR_SPEED))
        out.append(_grasp_and_move(g1, turn1, "turn", axis, then=(g2, turn2), hinge=(axis, first)))
    for approach, close in sorted(((-z, y), *across), key=lambda ac: float(ac[0][2])):
        g = pose(tcp_frame(approach, close), grip)
        out.append(_grasp_and_move(g, arc(g, axis, origin, HANDLE_ANGLE, steps_for(HANDLE_ANGLE, ANGULAR_SPEED)),
                                   "turn", axis, hinge=(axis, HANDLE_ANGLE)))  # the bar turns in the grip
    return out


def hand_clearance(T: np.ndarray, points: np.ndarray | None) -> int:
    """The number of `points` (M,3), world metres, inside the Panda hand's body (`HAND_BOX`, grown by
    `HAND_MARGIN`) with the TCP at T (4,4): 0 when the hand is clear of what the camera saw (or nothing was)."""
    if points is None or not len(points):
        return 0
    local = (np.asarray(points) - T[:3, 3]) @ T[:3, :3]
    lo, hi = HAND_BOX[0] - HAND_MARGIN, HAND_BOX[1] + HAND_MARGIN
    return int(np.all((local >= lo) & (local <= hi), axis=1).sum())


def press_button(est: PartEstimate) -> list[Plan]:
    """Press with the closed pair of fingertips (`FINGERTIPS`, 2.2 x 5.2 cm) centred on the button's face: with
    the pair's long side (the hand's width, TCP y) along the button's longer side, or across it; the one whose
    pressed hand clears the observed points around the button (`hand_clearance`: a laptop's open screen behind
    its keys) first, the longer side on a tie. The generated buttons stand proud of their socket through their
    whole travel, so a tip wider than the button still presses it home."""
    b = est.box
    z = b.R[:, 2]
    longer = 0 if b.size[0] >= b.size[1] else 1
    out = [_press(b, R) for R in (tcp_frame(-z, b.R[:, longer]), tcp_frame(-z, b.R[:, 1 - longer]))]
    return sorted(out, key=lambda p: hand_clearance(p.segments[-1].poses[-1], est.scene))


def _press(b: Box, R: np.ndarray) -> Plan:
    """Press the button box `b` with the TCP turned to R (3,3), approaching along the box's −ẑ."""
    z = b.R[:, 2]
    face = b.t + z * b.size[2] / 2
    touch = pose(R, face + 0.005 * z - R @ FINGERTIPS)
    pre = moved_back(touch, PRE_GRASP, -z)
    ready = moved_back(pre, READY_BACK, -z)
    depth = b.size[2] + 0.01
    pressed = moved_back(touch, depth + 0.005, z)
    segs = [Segment("transit", line(ready, pre, steps_for(READY_BACK, LINEAR_SPEED)), GRIPPER_CLOSED),
            Segment("approach", line(pre, touch, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_CLOSED),
            Segment("press", line(touch, pressed, steps_for(depth, PRESS_SPEED)), GRIPPER_CLOSED),
            Segment("hold", hold(pressed, HOLD_STEPS), GRIPPER_CLOSED)]
    return Plan(segs, touch, ready)

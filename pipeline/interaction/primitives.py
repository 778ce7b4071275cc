"""Where2act-style actions as plans for the episodes' control loop (docs/conventions.md §12).

An `Action` is a contact point on the observed surface, the gripper's approach direction there (into the surface)
and the direction its fingers close along; with a primitive:
- pull: fingers open, approach until the TCP (between the finger pads) is `GRIP_DEPTH` past the contact, close,
  pull back along the approach by the action's distance (the trials': `PULL_DISTANCE`), hold;
- push: fingers closed, approach until the closed fingertips touch the contact, push on along the approach by the
  action's distance (the trials': `PUSH_DISTANCE`), hold.
Both start from a ready pose `READY_BACK` + `PRE_GRASP` behind the contact, as the scripted policies do, and are
`Plan`s that `control.execute` follows (the same Franka controller, IK and checks as every other method).

`sample_action` draws an action as Where2act's data collection does: a contact pixel among the given ones, an
approach uniform on the hemisphere facing into the surface at it (against the surface normal), a closing direction
uniform about the approach. World metres; TCP axes as in `pipeline.manipulation.policies`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pipeline.interaction.trial_label import PRIMITIVES
from pipeline.manipulation.policies import (
    CLOSE_STEPS,
    FINGERTIPS,
    GRIP_DEPTH,
    HOLD_STEPS,
    LINEAR_SPEED,
    PRE_GRASP,
    PRESS_SPEED,
    READY_BACK,
    SETTLE_STEPS,
    Plan,
    Segment,
    hold,
    line,
    moved_back,
    pose,
    steps_for,
    tcp_frame,
)
from pipeline.sim.franka import GRIPPER_CLOSED, GRIPPER_OPEN, GRIPPER_SQUEEZE

PULL_DISTANCE = 0.08
"""metres a pull moves the hand back along its approach (Where2act's pulls: 5 cm)"""
PUSH_DISTANCE = 0.05
"""metres a push moves the closed fingertips on past the contact (Where2act's: about 5 cm)"""
APPROACH_CONE = np.radians(45.0)
"""radians: sampled approaches lie within this angle of the inward surface normal (Where2act's floating gripper
takes the whole hemisphere; with the arm at a fixed base, 60 % of hemisphere draws on `quick`'s train scenes were
unreachable, 227 of 380)"""


@dataclass(frozen=True)
class Action:
    """point (3,) the contact, approach (3,) unit, into the surface, close (3,) unit, orthogonal to the approach:
    the direction the fingers close along; primitive 'pull' or 'push'; distance: metres the primitive moves the
    hand (None: `PULL_DISTANCE` or `PUSH_DISTANCE`, the trials')."""

    point: np.ndarray
    approach: np.ndarray
    close: np.ndarray
    primitive: str
    distance: float | None = None

    def __post_init__(self) -> None:
        if self.primitive not in PRIMITIVES:
            raise ValueError(f"unknown primitive {self.primitive!r}; choose one of {PRIMITIVES}")


def action_plan(a: Action) -> Plan:
    """The action's `Plan` (the module's primitives): segments of TCP poses (n,4,4) with gripper commands."""
    R = tcp_frame(a.approach, a.close)
    z = R[:, 2]
    p = np.asarray(a.point, np.float64)
    if a.primitive == "pull":
        touch = pose(R, p + GRIP_DEPTH * z)  # the TCP, between the finger pads, that deep behind the contact
        pre = moved_back(touch, PRE_GRASP)
        ready = moved_back(pre, READY_BACK)
        d = PULL_DISTANCE if a.distance is None else a.distance
        back = moved_back(touch, d)
        segs = [Segment("transit", line(ready, pre, steps_for(READY_BACK, LINEAR_SPEED)), GRIPPER_OPEN),
                Segment("approach", line(pre, touch, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_OPEN),
                Segment("settle", hold(touch, SETTLE_STEPS), GRIPPER_OPEN),
                Segment("close", hold(touch, CLOSE_STEPS), GRIPPER_SQUEEZE),
                Segment("pull", line(touch, back, steps_for(d, LINEAR_SPEED)), GRIPPER_SQUEEZE, grasping=True),
                Segment("hold", hold(back, HOLD_STEPS), GRIPPER_SQUEEZE, grasping=True)]
        return Plan(segs, touch, ready)
    touch = pose(R, p - R @ FINGERTIPS)
    pre = moved_back(touch, PRE_GRASP)
    ready = moved_back(pre, READY_BACK)
    d = PUSH_DISTANCE if a.distance is None else a.distance
    pushed = moved_back(touch, -d)
    segs = [Segment("transit", line(ready, pre, steps_for(READY_BACK, LINEAR_SPEED)), GRIPPER_CLOSED),
            Segment("approach", line(pre, touch, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_CLOSED),
            Segment("push", line(touch, pushed, steps_for(d, PRESS_SPEED)), GRIPPER_CLOSED),
            Segment("hold", hold(pushed, HOLD_STEPS), GRIPPER_CLOSED)]
    return Plan(segs, touch, ready)


def unit_orthogonal(v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(3,) a unit vector orthogonal to v (3,), uniform on the circle about it."""
    v = np.asarray(v, np.float64) / np.linalg.norm(v)
    while True:
        w = rng.normal(size=3)
        w -= (w @ v) * v
        n = float(np.linalg.norm(w))
        if n > 1e-6:
            return w / n


def sample_action(points: np.ndarray, normals: np.ndarray, rng: np.random.Generator, primitive: str
                  ) -> tuple[int, Action]:
    """One Where2act-style random action on points (N,3) with outward unit normals (N,3) (towards the camera),
    world: the index of the contact point and the action (the module's sampling)."""
    if len(points) == 0 or normals.shape != points.shape:
        raise ValueError(f"points (N,3) and normals (N,3) needed, N > 0; got {points.shape}, {normals.shape}")
    i = int(rng.integers(len(points)))
    n = np.asarray(normals[i], np.float64)
    n /= np.linalg.norm(n)
    # uniform on the cap of directions within APPROACH_CONE of -n (the inward normal): z = cos of the angle
    z = rng.uniform(np.cos(APPROACH_CONE), 1.0)
    side = unit_orthogonal(n, rng)
    d = -z * n + np.sqrt(1.0 - z * z) * side
    return i, Action(np.asarray(points[i], np.float64), d, unit_orthogonal(d, rng), primitive)


def _orthogonal_units(v: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """(..., 3) unit vectors orthogonal to the unit vectors v (..., 3), uniform on the circle about each."""
    w = rng.normal(size=v.shape)
    w -= (w * v).sum(-1, keepdims=True) * v
    n = np.linalg.norm(w, axis=-1, keepdims=True)
    bad = n[..., 0] < 1e-6
    if bad.any():  # a draw along v itself (measure zero): any orthogonal direction
        alt = np.cross(v[bad], np.eye(3)[np.argmin(np.abs(v[bad]), axis=-1)])
        w[bad], n[bad] = alt, np.linalg.norm(alt, axis=-1, keepdims=True)
    return w / n


def cone_directions(normals: np.ndarray, k: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """`k` approach and closing directions at each of M points with outward normals (M,3), as `sample_action`
    draws one (the approach uniform on the cap within `APPROACH_CONE` of the inward normal, the closing direction
    uniform about it), vectorised: approach (M,k,3), close (M,k,3), unit."""
    n = np.asarray(normals, np.float64)
    n = np.repeat((n / np.linalg.norm(n, axis=1, keepdims=True))[:, None], k, axis=1)
    z = rng.uniform(np.cos(APPROACH_CONE), 1.0, size=n.shape[:2])[..., None]
    d = -z * n + np.sqrt(1.0 - z * z) * _orthogonal_units(n, rng)
    return d, _orthogonal_units(d, rng)

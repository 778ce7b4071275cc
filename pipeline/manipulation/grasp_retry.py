"""Another try after a missed grasp (docs/conventions.md §11): when the fingers close on nothing ("no grasp"), the
hand opens, backs off and grasps again with the whole rest of the plan moved by a small offset, a bounded number of
times (`GRASP_RETRIES`): a grip point a centimetre short of a handle's bar, or beside a round knob, is then on it."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from pipeline.manipulation.policies import (
    CLOSE_STEPS,
    LINEAR_SPEED,
    PRE_GRASP,
    Plan,
    Segment,
    hold,
    line,
    moved_back,
    steps_for,
)
from pipeline.sim.franka import GRIPPER_OPEN

GRASP_RETRIES = ((0.015, 0.0, 0.0), (0.015, 0.0, 0.015), (0.015, 0.0, -0.015))
"""metres (deeper along the approach, along the closing direction, across it: the grasp's TCP z, y, x) each retry
moves the missed grasp by, in order"""


def shifted(p: Plan, offset: np.ndarray) -> Plan:
    """The plan with every pose (and its grasp and ready pose) moved by `offset` (3,), world metres."""
    def move(T: np.ndarray) -> np.ndarray:
        out = np.array(T, np.float64)
        out[..., :3, 3] += offset
        return out

    return Plan([replace(s, poses=move(s.poses)) for s in p.segments], move(p.grasp), move(p.ready))


def retry_plan(p: Plan, tcp: np.ndarray, offset: tuple[float, float, float]) -> Plan:
    """From the hand's pose `tcp` (4,4) after a missed grasp of plan `p`: open, back off `PRE_GRASP` along the
    hand's approach, move to the pre-grasp pose of the grasp that missed (the plan's "close" nearest the hand)
    shifted by `offset` (metres along that grasp's TCP z, y, x: deeper, along the closing direction, across it;
    `GRASP_RETRIES`), and run the rest of `p` from that grasp's approach on, shifted alike."""
    closes = [i for i, s in enumerate(p.segments) if s.name == "close"]
    i = min(closes, key=lambda i: float(np.linalg.norm(p.segments[i].poses[0][:3, 3] - tcp[:3, 3])))
    g = p.segments[i].poses[0]
    deeper, along, across = offset
    rest = Plan(p.segments[i - 2:], g, p.ready)  # from its approach ("approach", "settle", "close": `_grip`)
    moved = shifted(rest, deeper * g[:3, 2] + along * g[:3, 1] + across * g[:3, 0])
    pre = moved_back(moved.grasp, PRE_GRASP)  # where the approach starts (`policies._grip`)
    back = moved_back(tcp, PRE_GRASP)
    n = steps_for(float(np.linalg.norm(pre[:3, 3] - back[:3, 3])), LINEAR_SPEED)
    lead = [Segment("release", hold(tcp, CLOSE_STEPS), GRIPPER_OPEN),
            Segment("back off", line(tcp, back, steps_for(PRE_GRASP, LINEAR_SPEED)), GRIPPER_OPEN),
            Segment("transit", line(back, pre, n), GRIPPER_OPEN)]
    return Plan(lead + moved.segments, moved.grasp, moved.ready)

"""Kinematic roll-outs of the policies' plans (docs/conventions.md §11): a plan followed by IK alone from each of
the arm's goal configurations for its ready pose, the best of several plans, and the placement search that moves
the object until the oracle's plans roll out."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from pipeline.manipulation.placement import keep_clear, placement
from pipeline.manipulation.policies import Plan
from pipeline.sim.franka import ARM_DOF, SIM_HZ, Franka
from pipeline.sim.sapien_scene import new_scene

IK_TOLERANCE = 0.01
"""metres (and radians, combined norm) of remaining pose error above which an IK solution is a failure"""
PLACEMENT_OFFSETS = ((0.0, 0.0, 0.0), (-0.1, 0.0, 0.0), (0.0, 0.15, 0.0), (0.0, -0.15, 0.0), (0.1, 0.0, 0.0),
                     (-0.1, 0.15, 0.0), (-0.1, -0.15, 0.0), (0.0, 0.0, -0.1), (0.0, 0.0, 0.1), (-0.2, 0.0, 0.0),
                     (0.0, 0.0, -0.2), (-0.1, 0.0, -0.2), (0.0, 0.0, -0.3), (0.0, 0.3, 0.0), (0.0, -0.3, 0.0))
"""metres added to the task's reach point, in order, until a roll-out of the oracle's plans is good
(`choose_placement`)"""
SLACK_SHIFT, SLACK_TURN, SLACK_DRAWS = 0.02, 10.0, 2
"""the placement's slack: the oracle's boxes moved by this many metres and degrees in this many seeded draws
(`start_state.slack_estimates`), whose plans must also roll out for a placement to be kept at once"""
GOOD_MARGIN = 0.15
"""radians from the joint limits that a roll-out keeps all along for the search to stop at it (`roll_out`)"""
ROLL_OUT_STRIDE = 5
"""control steps between the plan's poses that a roll-out follows (`roll_out`)"""


@dataclass
class RollOut:
    """A kinematic roll-out of a plan: `ready` (9,) the joint positions the arm is reset to (None: the ready pose
    is out of reach); `complete`: IK followed every segment; `margin`: radians, the smallest distance of an arm
    joint from its limits along the way (how far from the edge of the arm's reach the plan runs); `path`: per
    segment, (m,9) the joint positions at its poses 0, `ROLL_OUT_STRIDE`, 2·`ROLL_OUT_STRIDE`, … as far as the
    roll-out got (`warm_start`)."""

    ready: np.ndarray | None
    complete: bool
    margin: float
    """for an incomplete roll-out: minus the number of poses it did not reach"""
    path: list[np.ndarray] = field(default_factory=list)

    @property
    def good(self) -> bool:
        """complete, and `GOOD_MARGIN` from the limits all along: the searches stop at it"""
        return self.complete and self.margin >= GOOD_MARGIN

    def better_than(self, other: RollOut | None) -> bool:
        return other is None or (self.complete, self.margin) > (other.complete, other.margin)


def warm_start(path: list[np.ndarray], segment: int, k: int, previous: np.ndarray) -> np.ndarray:
    """(9,) where IK starts for pose `k` of plan segment `segment`: the roll-out's joint positions there
    (`RollOut.path`, interpolated between its poses), so that the arm follows the branch of the arm's redundancy
    the roll-out checked (solved from the previous solution at every 20 ms step, the IK drifts along the arm's
    self-motion, e.g. straightening the elbow to its limit where the roll-out bent it); `previous` (9,) beyond
    the roll-out's path."""
    qs = path[segment] if segment < len(path) else np.empty((0, len(previous)))
    j, f = divmod(k, ROLL_OUT_STRIDE)
    if j >= len(qs):
        return previous
    q = qs[j] if j + 1 >= len(qs) else qs[j] + (f / ROLL_OUT_STRIDE) * (qs[j + 1] - qs[j])
    out = np.array(previous, np.float64)
    out[:ARM_DOF] = q[:ARM_DOF]
    return out


def roll_out(arm: Franka, p: Plan) -> RollOut:
    """Follow the plan by IK alone (every `ROLL_OUT_STRIDE` poses, no physics) from each of `Franka.ik_goals` for
    its ready pose, nearest the arm's current positions first: the first complete one with `GOOD_MARGIN`, else the
    complete one with the largest margin, else the one that follows the most poses (joints 5 and 6 at their limits
    midway end a door's arc)."""
    todo = [(i, T, seg.free_axis) for i, seg in enumerate(p.segments) for T in seg.checked[::ROLL_OUT_STRIDE]]
    best: RollOut | None = None
    for g in arm.ik_goals(p.ready, IK_TOLERANCE):
        q, n = g.qpos, 0
        margin = arm.limit_margin(q)
        path: list[list[np.ndarray]] = [[] for _ in p.segments]
        for i, T, free in todo:
            res = arm.ik(T, initial=q, free_axis=free)
            if res.error > IK_TOLERANCE:
                break
            q, n = res.qpos, n + 1
            path[i].append(q)
            margin = min(margin, arm.limit_margin(q))
        r = RollOut(g.qpos, n == len(todo), margin if n == len(todo) else -float(len(todo) - n),
                    [np.asarray(qs).reshape(-1, len(g.qpos)) for qs in path])
        if r.good:
            return r
        if r.better_than(best):
            best = r
    return best if best is not None else RollOut(None, False, -np.inf)


def kinematic_arm() -> Franka:
    """A new Panda at the origin of a scene of its own, for kinematics only (placement checks; never stepped).
    Not cached: the caller owns it (about 15 ms after a process's first)."""
    return Franka(new_scene(1.0 / SIM_HZ, lights=False))


def best_plan(arm: Franka, candidates: list[Plan]) -> tuple[Plan, RollOut]:
    """Of the plans, the first whose roll-out is complete with `GOOD_MARGIN`, else the one with the best
    roll-out (`RollOut.better_than`; the earlier on ties)."""
    best: tuple[Plan, RollOut] | None = None
    for p in candidates:
        r = roll_out(arm, p)
        if r.good:
            return p, r
        if best is None or r.better_than(best[1]):
            best = (p, r)
    assert best is not None
    return best


def choose_placement(anchor: np.ndarray, outward: np.ndarray, points: np.ndarray, reach: np.ndarray,
                     plans_at: Callable[[np.ndarray], list[Plan]], arm: Franka,
                     slack_at: Callable[[np.ndarray], list[list[Plan]]] | None = None) -> np.ndarray:
    """(4,4) the object's world pose: `placement` of the object-frame `anchor` (3,) at the reach point `reach`
    (3,) moved by each of `PLACEMENT_OFFSETS` in turn and kept clear of the base (`keep_clear`, `points` (M,3)
    object frame, scaled): the first whose plans (`plans_at(T)`, `best_plan`) the arm follows kinematically with
    `GOOD_MARGIN` and, with `slack_at` (T -> the plans of each perturbed estimate), whose perturbed plans also
    roll out completely (a placement with slack: an estimate 2 cm and 10° off is still in reach); else the first
    good one without that slack; else the one with the best roll-out (the unmoved one when none is complete).
    `arm`: a Panda at the world origin for the roll-outs (`kinematic_arm`)."""
    centre = (points.min(0) + points.max(0)) / 2
    best: tuple[np.ndarray, RollOut] | None = None
    good: np.ndarray | None = None
    for off in PLACEMENT_OFFSETS:
        T = keep_clear(placement(anchor, outward, 1.0, reach + np.asarray(off), centre), points)
        _, r = best_plan(arm, plans_at(T))
        if r.good:
            if slack_at is None or all(best_plan(arm, ps)[1].complete for ps in slack_at(T)):
                return T
            good = T if good is None else good
        if best is None or (r.complete and r.better_than(best[1])):
            best = (T, r)
    assert best is not None
    return good if good is not None else best[0]

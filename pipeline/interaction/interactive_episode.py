"""An episode driven by an interactive policy (docs/conventions.md §12): Where2act at test time.

The episode's scene is the oracle's (its placement is required: every method runs in the oracle's scene), the
first observation the same as every method's. Then, for up to `ROUNDS` rounds: the policy ranks actions on
what the camera sees (`Observation` -> `primitives.Action`s best first, one action, or None: nothing worth
acting on), the arm performs the first of them (at most `TRIES`) it can reach (`trial.perform`: the same plan
shapes, transit, IK and checks as the trials; an unreachable one moves nothing), opens its fingers and backs
off, unless the success rule already holds at the end of the primitive's hold (a pressed button springs back
once the hand lets go); the next round re-observes from the same viewpoint (the arm's own pixels are
background). It stops when the task's success rule holds on the progress so far, when the step budget is spent,
or when a round could not run (a policy with nothing to act on is a perception miss; an unreachable action ends
it too). The judge reads the target part's progress trace, as for every other method; the policy never sees
which part is the target.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import replace

import numpy as np

from pipeline.interaction.primitives import Action
from pipeline.interaction.trial import perform
from pipeline.manipulation.control import execute
from pipeline.manipulation.episode import DEFAULT_RULE, Episode, EpisodeResult
from pipeline.manipulation.episode_scene import Observation
from pipeline.manipulation.observed import scene_points
from pipeline.manipulation.policies import CLOSE_STEPS, LINEAR_SPEED, Plan, Segment, hold, line, moved_back, steps_for
from pipeline.manipulation.scene_setup import OracleScene, run_in_oracle_scene
from pipeline.manipulation.success import SuccessRule, judge
from pipeline.sim.franka import GRIPPER_OPEN
from pipeline.sim.sapien_scene import pose_matrix

ROUNDS = 5
"""interactions an episode may take (Where2act's test-time loop: act, re-observe, act again)"""
ROUND_DISTANCE = {"pull": 0.25, "push": 0.05}
"""metres a round's primitive moves the hand, when the policy leaves it open: a round's pull goes on to a quarter
metre (the trials' 8 cm open a 45 cm drawer by a sixth a round, and four rounds of some 250 control steps each
reach 70 % of it within the 1,000-step budget); the stall at the end of a part's travel stops it earlier"""
TRIES = 32
"""ranked actions a round tries, best first, until one is reachable (the arm's base is fixed: a best-scored
contact can lie beyond its reach). An unreachable one costs a kinematic roll-out, no physics; with 8, 6 of the
13 train-split episodes of `quick` found none within reach in their first round"""
BACK_OFF = 0.08
"""metres the open hand backs off along its approach after a round"""

InteractivePolicy = Callable[[Observation], Action | Sequence[Action] | None]


def ranked(got: Action | Sequence[Action] | None) -> list[Action]:
    """A policy's answer as a list of actions, best first (empty: nothing to act on)."""
    if got is None:
        return []
    return [got] if isinstance(got, Action) else list(got)


def release_plan(tcp: np.ndarray) -> Plan:
    """Open the fingers where the hand is (TCP pose (4,4)) and back off `BACK_OFF` along its approach."""
    back = moved_back(tcp, BACK_OFF)
    return Plan([Segment("release", hold(tcp, CLOSE_STEPS), GRIPPER_OPEN),
                 Segment("back off", line(tcp, back, steps_for(BACK_OFF, LINEAR_SPEED)), GRIPPER_OPEN)], tcp, tcp)


def run_interactive_episode(ep: Episode, policy: InteractivePolicy, rule: SuccessRule = DEFAULT_RULE,
                            rounds: int = ROUNDS) -> EpisodeResult:
    """Run one episode with `policy` (the module's loop). `ep.placement` is required. Never raises for a failure
    inside the episode."""

    def act(opened: OracleScene, progress: list[float]) -> str:
        scene, jr, read_progress = opened.scene, opened.joint, opened.read_progress

        def still(trace: list[float]) -> bool:
            return rule.is_still(np.asarray(trace), jr)

        obs = opened.observation = scene.observe(np.random.default_rng(ep.seed), ep.image_size, ep.fov_deg)
        robot = scene.add_robot()
        failure = ""
        for k in range(rounds):
            if k:
                obs = scene.reobserve(ep.image_size, ep.fov_deg)
            actions = ranked(policy(obs))
            if not actions:
                return "perception miss"
            for action in actions[:TRIES]:
                if action.distance is None:
                    action = replace(action, distance=ROUND_DISTANCE[action.primitive])
                failure = perform(scene, robot, action, ep.link, read_progress, progress, still,
                                  rule.max_steps - len(progress), scene_points(obs))
                if failure != "unreachable":
                    break
            if failure in ("unreachable", "simulation error", "too many steps"):
                return failure  # nothing moved the scene, or nothing more may run
            if judge(np.asarray(progress), jr, rule).success:
                return ""  # done while the hand holds it: a button springs back once released
            released = execute(scene, robot, release_plan(pose_matrix(robot.tcp_pose())), read_progress,
                               progress, ep.link, None, 0, still, rule.max_steps - len(progress))
            if released in ("simulation error", "too many steps"):
                return released
            if judge(np.asarray(progress), jr, rule).success:
                return ""
        return failure

    return run_in_oracle_scene(ep, rule, "interactive", act)

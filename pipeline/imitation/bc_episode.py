"""An episode driven by the behaviour-cloned policy (docs/conventions.md §13), closed loop.

The oracle's scene (`scene_setup.open_oracle_scene`) and first observation, as every method's. Then, every
`DEMO_EVERY` control steps: the policy's observation (`demonstration.observe_for_policy`, the same camera, rate and
point draw as the demonstrations) and the network's action (the commanded TCP pose from the TCP now, the fingers
open or closed), played back over the next `DEMO_EVERY` steps as the demonstrations' motions were commanded (the
commanded TCP pose moved along a straight line to the action's pose, IK per step from the previous targets; a pose
IK cannot reach holds the targets where they are). It stops when the task's success rule holds on the progress so
far, when the step budget is spent, or when the policy has stopped (`STOPPED`: its commanded TCP and the target
part still over the last observations, or the part still for `IDLE` of them; nothing more would happen but the
clock); the judge reads the target part's progress trace, as for every other method (the policy never sees which
part is the target)."""

from __future__ import annotations

import numpy as np
import torch

from models.pointnet_policy import PointNetPolicy
from pipeline.imitation.demonstration import DEMO_EVERY, apply_delta, observe_for_policy, state_tcp
from pipeline.manipulation.control import drive_step
from pipeline.manipulation.episode import DEFAULT_RULE, Episode, EpisodeResult
from pipeline.manipulation.policies import line
from pipeline.manipulation.roll_out import IK_TOLERANCE
from pipeline.manipulation.scene_setup import OracleScene, run_in_oracle_scene
from pipeline.manipulation.success import SuccessRule, judge
from pipeline.sim.franka import GRIPPER_OPEN, GRIPPER_SQUEEZE

STOPPED = (10, 0.03, 0.005)
"""observations, metres, progress: the policy has stopped when over the last so many observations (2 s) its
commanded TCP moved less than so far (1.5 cm/s; the plans move at 15, press at 2) and the target part's progress
changed less than so much"""
IDLE = 40
"""observations (8 s) without the target part's progress changing by `STOPPED`'s amount after which a policy has
stopped too, wherever its hand goes (the oracle's plans touch the part within about 300 control steps)"""


def stopped(commands: list[np.ndarray], marks: list[float]) -> bool:
    """Whether the policy has stopped (`STOPPED`, `IDLE`), from the commanded TCP positions (3,) and the progress at
    each observation so far."""
    n, metres, change = STOPPED
    if len(marks) > IDLE and np.ptp(marks[-IDLE - 1:]) < change:
        return True
    if len(commands) <= n:
        return False
    recent = np.asarray(commands[-n - 1:])
    return bool(np.linalg.norm(recent - recent[-1], axis=1).max() < metres and np.ptp(marks[-n - 1:]) < change)


@torch.no_grad()
def run_bc_episode(ep: Episode, net: PointNetPolicy, n_points: int, rule: SuccessRule = DEFAULT_RULE
                   ) -> EpisodeResult:
    """Run one episode with the policy `net` on `n_points` observed points an observation. `ep.placement` is
    required. Never raises for a failure inside the episode."""
    net.eval()

    def act(opened: OracleScene, progress: list[float]) -> str:
        scene, read_progress = opened.scene, opened.read_progress
        opened.observation = scene.observe(np.random.default_rng(ep.seed), ep.image_size, ep.fov_deg)
        robot = scene.add_robot()
        q = robot.joint_targets
        commands: list[np.ndarray] = []  # (3,) the commanded TCP position at each observation
        marks: list[float] = []  # the progress at each observation
        while len(progress) < rule.max_steps:
            seen = observe_for_policy(scene, robot, n_points, ep.seed, len(commands), ep.fov_deg)
            commands.append(seen.command[:3, 3])
            marks.append(progress[-1] if progress else 0.0)
            if stopped(commands, marks):
                return ""
            action = net(torch.from_numpy(seen.points[None]), torch.from_numpy(seen.state[None]))[0].numpy()
            grip = GRIPPER_OPEN if action[6] >= 0.5 else GRIPPER_SQUEEZE  # open or closed, as the plans command
            goal = apply_delta(state_tcp(seen.state), action[:6].astype(np.float64))
            for target in line(seen.command, goal, DEMO_EVERY):
                if len(progress) >= rule.max_steps:
                    break
                res = robot.ik(target, initial=q)
                if (res.ok or res.error <= IK_TOLERANCE) and robot.within_limits(res.qpos):
                    q = res.qpos
                if not drive_step(robot, q, grip, read_progress, progress):
                    return "simulation error"
            if judge(np.asarray(progress), opened.joint, rule).success:
                return ""
        return ""

    return run_in_oracle_scene(ep, rule, "behaviour-cloning", act)

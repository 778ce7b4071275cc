"""The behaviour-cloned policy's network (docs/conventions.md §13): a PointNet encoder over the object's observed
points and an MLP over its global feature and the robot's state, to the next end-effector motion and gripper
command (the ManiSkill challenge's point-cloud baselines' shape).

Each point enters as its position relative to the tool centre point and its world position (6 numbers); of the
state, the numbers from `state_from` on (the fingers and the TCP pose: the arm's joints say nothing the TCP pose
does not, and a joint the demonstrations hardly moved would weigh a small difference heavily); the state and the
action are standardised by the training demonstrations' mean and spread, held in the module's buffers so that a
stored network acts on raw observations."""

from __future__ import annotations

import torch
from torch import nn

from models.where2act_net import mlp

STATE_FLOOR = 0.05
"""smallest spread a state number is standardised by (metres, radians, or a rotation column's unit)"""
ACTION_FLOOR = 1e-3


class PointNetPolicy(nn.Module):
    """(points (B,N,3) world metres, state (B,S)) -> action (B,A) in the demonstrations' units."""

    state_mean: torch.Tensor
    state_std: torch.Tensor
    action_mean: torch.Tensor
    action_std: torch.Tensor

    def __init__(self, state_dim: int, action_dim: int, width: int = 128, tcp_slice: tuple[int, int] = (9, 12),
                 state_from: int = 7) -> None:
        super().__init__()
        self.state_dim, self.action_dim, self.width, self.tcp_slice = state_dim, action_dim, width, tcp_slice
        self.state_from = state_from
        self.points = nn.Sequential(nn.Linear(6, width // 2), nn.ReLU(), nn.Linear(width // 2, width), nn.ReLU(),
                                    nn.Linear(width, 2 * width))
        self.head = mlp([2 * width + state_dim - state_from, 2 * width, width, action_dim])
        for name, dim in (("state_mean", state_dim), ("action_mean", action_dim)):
            self.register_buffer(name, torch.zeros(dim))
        for name, dim in (("state_std", state_dim), ("action_std", action_dim)):
            self.register_buffer(name, torch.ones(dim))

    def set_normalisation(self, state: torch.Tensor, action: torch.Tensor) -> None:
        """Standardise by the demonstrations' states (M,S) and actions (M,A): their mean and spread, the spread
        floored at `STATE_FLOOR` and `ACTION_FLOOR` (a state number that hardly varies in the demonstrations must
        not make a centimetre's difference look like ten spreads)."""
        for prefix, x, floor in (("state", state, STATE_FLOOR), ("action", action, ACTION_FLOOR)):
            getattr(self, f"{prefix}_mean").copy_(x.mean(0))
            getattr(self, f"{prefix}_std").copy_(x.std(0, unbiased=False).clamp_min(floor) if len(x) > 1
                                                  else torch.ones(x.shape[1]))

    def normalised(self, points: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        """The action (B,A) in standardised units (what the loss compares)."""
        a, b = self.tcp_slice
        tcp = state[:, None, a:b]
        f = self.points(torch.cat([points - tcp, points], dim=-1)).max(dim=1).values
        s = ((state - self.state_mean) / self.state_std)[:, self.state_from:]
        return self.head(torch.cat([f, s], dim=-1))

    def forward(self, points: torch.Tensor, state: torch.Tensor) -> torch.Tensor:
        return self.normalised(points, state) * self.action_std + self.action_mean

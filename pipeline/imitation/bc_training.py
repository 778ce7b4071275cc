"""Behaviour cloning of the oracle's demonstrations (docs/conventions.md §13): `models.pointnet_policy` trained
to give the demonstrated action for each observation (smooth L1 in standardised units), validation on the
demonstrations of held-out objects (`where2act_training.split_trials`), the perception stages' resumable `fit`.

Each training observation is shifted (`SHIFT` metres, normal per axis, drawn per epoch): the TCP is put beside
where it was, and the action's translation relabelled to reach the same commanded pose from there (the action is
that pose from the TCP: `demonstration`). The policy so learns to steer back to the demonstrated path from a
centimetre or two off it, where a closed loop puts it after a few imperfect actions (noise injection with
corrective labels, as DART does)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from models.pointnet_policy import PointNetPolicy
from pipeline.imitation.demonstration import ACTION_DIM, STATE_DIM, TCP_SLICE
from pipeline.interaction.where2act_training import split_trials
from pipeline.perception.fit import FitResult, fit
from pipeline.seeding import derive_seed, rng_for
from pipeline.sim.franka import ARM_DOF

SEED_STAGE = "behaviour-cloning"
SHIFT = 0.02
"""metres (standard deviation per axis) a training observation's TCP is moved by"""


@dataclass(frozen=True)
class Demos:
    """Observation-action pairs: points (M,N,3) world metres, state (M,STATE_DIM), action (M,ACTION_DIM) float32,
    each pair's object (M,) (what validation holds out) and its demonstration (M,) (an episode id; empty: not
    known)."""

    points: np.ndarray
    state: np.ndarray
    action: np.ndarray
    group: np.ndarray
    episode: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


@dataclass(frozen=True)
class BCConfig:
    """Everything a run of `train_bc` depends on besides its demonstrations."""

    width: int = 128
    epochs: int = 100
    batch_size: int = 64
    learning_rate: float = 1e-3
    patience: int = 20
    val_fraction: float = 0.2
    seed: int = 0


def policy_net(cfg: BCConfig) -> PointNetPolicy:
    """The untrained network of a run (its shape from `cfg`)."""
    return PointNetPolicy(STATE_DIM, ACTION_DIM, cfg.width, TCP_SLICE, ARM_DOF)


def shifted(state: torch.Tensor, action: torch.Tensor, shift: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """States (B,S) with the TCP moved by `shift` (B,3) metres, and actions (B,A) relabelled to reach the same
    commanded pose from there."""
    a, b = TCP_SLICE
    state, action = state.clone(), action.clone()
    state[:, a:b] += shift
    action[:, :3] -= shift
    return state, action


def _loss(net: PointNetPolicy, d: Demos, rows: np.ndarray, g: torch.Generator | None = None) -> torch.Tensor:
    pts, st, act = (torch.from_numpy(np.asarray(x[rows], np.float32)) for x in (d.points, d.state, d.action))
    if g is not None:
        st, act = shifted(st, act, SHIFT * torch.randn(len(rows), 3, generator=g))
    target = (act - net.action_mean) / net.action_std
    return F.smooth_l1_loss(net.normalised(pts, st), target)


def train_bc(demos: Demos, cfg: BCConfig, checkpoint: Path | None = None, progress: bool = True
             ) -> tuple[FitResult, PointNetPolicy]:
    """Train (or resume) the policy; returns the fit (curves `train_loss`, `val_loss`: mean smooth L1 per action
    number, standardised) and the network with its best epoch's weights. Seeds: the initialisation from (seed,
    'behaviour-cloning/init'), each epoch's order from (seed, epoch)."""
    if len(demos.action) == 0:
        raise ValueError("no demonstrations to learn from")
    torch.manual_seed(derive_seed(cfg.seed, SEED_STAGE, "init"))
    net = policy_net(cfg)
    train, val = split_trials(demos.group, cfg.val_fraction, cfg.seed, SEED_STAGE)
    val = val if len(val) else train
    net.set_normalisation(torch.from_numpy(demos.state[train]), torch.from_numpy(demos.action[train]))
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)

    def train_epoch(epoch: int) -> dict[str, float]:
        order = rng_for(cfg.seed, SEED_STAGE, f"order/{epoch}").permutation(train)
        steps = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        total = 0.0
        g = torch.Generator().manual_seed(derive_seed(cfg.seed, SEED_STAGE, f"shift/{epoch}"))
        for rows in tqdm(steps, desc=f"behaviour cloning epoch {epoch + 1}/{cfg.epochs}", unit="step", leave=False,
                         disable=not progress, dynamic_ncols=True):
            loss = _loss(net, demos, rows, g)
            optimizer.zero_grad(set_to_none=True)
            loss.backward()  # type: ignore[no-untyped-call]
            optimizer.step()
            total += float(loss.detach()) * len(rows)
        return {"train_loss": total / len(train)}

    @torch.no_grad()
    def validate(epoch: int) -> dict[str, float]:
        total = sum(float(_loss(net, demos, val[i:i + cfg.batch_size])) * len(val[i:i + cfg.batch_size])
                    for i in range(0, len(val), cfg.batch_size))
        return {"val_loss": total / len(val)}

    result = fit({"net": net}, optimizer, train_epoch, validate, cfg.epochs, cfg.patience, checkpoint,
                 name="TrainBehaviourCloning")
    net.load_state_dict(result.best_state["net"])
    return result, net.eval()

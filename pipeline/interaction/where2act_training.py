"""Training and inference of the Where2act-style network (`models.where2act_net`, docs/conventions.md §12).

Losses of a batch of trials (each an observed cloud with its contact first, the action and the label):
- critic: binary cross-entropy of (contact feature, approach, close) against the label; and, as Where2act adds
  them, every trial again with its approach reversed (a gripper pointing out of the surface) labelled negative;
- actor: on the positive trials, the best of the K proposals at the contact: 1 − cos(approach) + 1 − |cos(close)|
  (a parallel gripper closes the same either way round);
- actionability: at `action_points` points of each cloud, binary cross-entropy against the critic's mean success
  over the actor's proposals there (both held fixed), and zero at a point on a link no joint moves (the trials'
  movable-link mask: no action there moves a part; the trials touch movable links only, so the critic alone
  never learns it, and a trained network ranked an object's fixed body first).

Inference (`best_action`): the `top_points` most actionable points, the actor's proposals at each, the one the
critic scores highest.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F
from tqdm.auto import tqdm

from models.where2act_net import Where2actNet
from pipeline.interaction.primitives import cone_directions
from pipeline.perception.fit import FitResult, fit
from pipeline.perception.voxels import devoxelize, grid_size, voxelize
from pipeline.seeding import derive_seed, rng_for

TERMS = ("critic", "actor", "actionability")


def unit_ball(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """points (N,3) metres -> (points − centre) / radius (N,3) within the unit ball, the centre (3,) (of the
    bounding box) and the radius (the farthest point's distance from it, metres)."""
    p = np.asarray(points, np.float64)
    c = (p.min(0) + p.max(0)) / 2
    r = float(np.linalg.norm(p - c, axis=1).max()) or 1.0
    return (p - c) / (r * (1 + 1e-6)), c, r


@dataclass
class TrialBatch:
    """Trials concatenated: xyz (N,3) unit-ball and normals (N,3) of every cloud, batch (N,) int64 the cloud of
    each point, contact (B,) int64 each trial's contact row in the concatenation, approach and close (B,3), label
    (B,) float, movable (N,) bool: the point lies on a link a joint moves."""

    xyz: torch.Tensor
    normals: torch.Tensor
    batch: torch.Tensor
    contact: torch.Tensor
    approach: torch.Tensor
    close: torch.Tensor
    label: torch.Tensor
    movable: torch.Tensor


def trial_batch(points: Sequence[np.ndarray], normals: Sequence[np.ndarray], approach: np.ndarray, close: np.ndarray,
                label: np.ndarray, contact: Sequence[int] | None = None,
                movable: Sequence[np.ndarray] | None = None) -> TrialBatch:
    """A `TrialBatch` of trials with clouds points[b] (N_b,3) world metres, normals[b] (N_b,3), the contact at
    row contact[b] (default 0), movable[b] (N_b,) bool (None: every point movable); directions are unchanged by the
    unit-ball frame (a translation and a scale)."""
    xyz, nrm, bat, con, mov, start = [], [], [], [], [], 0
    for b, (p, n) in enumerate(zip(points, normals, strict=True)):
        xyz.append(unit_ball(p)[0])
        nrm.append(np.asarray(n, np.float64))
        bat.append(np.full(len(p), b))
        con.append(start + (0 if contact is None else int(contact[b])))
        mov.append(np.ones(len(p), bool) if movable is None else np.asarray(movable[b], bool))
        start += len(p)
    f = torch.float32
    return TrialBatch(torch.from_numpy(np.concatenate(xyz)).to(f), torch.from_numpy(np.concatenate(nrm)).to(f),
                      torch.from_numpy(np.concatenate(bat)).long(), torch.tensor(con, dtype=torch.int64),
                      torch.as_tensor(np.asarray(approach), dtype=f), torch.as_tensor(np.asarray(close), dtype=f),
                      torch.as_tensor(np.asarray(label), dtype=f), torch.from_numpy(np.concatenate(mov)))


def point_features(net: Where2actNet, xyz: torch.Tensor, normals: torch.Tensor, batch: torch.Tensor, voxel: float
                   ) -> torch.Tensor:
    """(N,z) per-point features of clouds (unit-ball xyz (N,3), normals (N,3), batch (N,))."""
    idx, feats, inverse = voxelize(xyz, torch.cat([xyz, normals], 1), voxel, batch)
    return devoxelize(net.voxel_features(idx, feats, grid_size(voxel, net.levels), int(batch.max()) + 1), inverse)


def batch_losses(net: Where2actNet, x: TrialBatch, voxel: float, action_points: int, g: torch.Generator
                 ) -> dict[str, torch.Tensor]:
    """The module's three loss terms of one batch; `g` draws the actionability points."""
    f = point_features(net, x.xyz, x.normals, x.batch, voxel)
    fc = f[x.contact]
    logits = net.critic_logit(torch.cat([fc, fc]), torch.cat([x.approach, -x.approach]), torch.cat([x.close, x.close]))
    target = torch.cat([x.label, torch.zeros_like(x.label)])
    out = {"critic": F.binary_cross_entropy_with_logits(logits, target)}
    pos = x.label > 0.5
    if bool(pos.any()):
        a, c = net.propose(fc[pos])
        err = (1 - (a * x.approach[pos][:, None]).sum(-1)) + (1 - (c * x.close[pos][:, None]).sum(-1).abs())
        out["actor"] = err.min(1).values.mean()
    else:
        out["actor"] = f.sum() * 0.0
    pick = torch.randint(len(f), (action_points * len(x.contact),), generator=g)
    fp = f[pick]
    with torch.no_grad():
        mean_success = net.proposal_scores(fp.detach())[0].mean(1)
    target_act = mean_success * x.movable[pick].to(mean_success.dtype)
    out["actionability"] = F.binary_cross_entropy_with_logits(net.actionability_logit(fp), target_act)
    return out


@dataclass(frozen=True)
class Choice:
    """The action `best_action` chose: the point's row, the approach and close (3,) and the critic's success
    probability."""

    point: int
    approach: np.ndarray
    close: np.ndarray
    score: float


@torch.no_grad()
def ranked_actions(net: Where2actNet, points: np.ndarray, normals: np.ndarray, voxel: float, top_points: int = 32,
                   allowed: np.ndarray | None = None, n: int = 8, spread: float = 0.0, samples: int = 0,
                   rng: np.random.Generator | None = None) -> list[Choice]:
    """The `n` best actions on a cloud points (N,3) world metres with normals (N,3), best first (the module's
    inference): the `top_points` most actionable points, each point's best-scored candidate, ranked by the critic;
    `allowed` (N,) bool: the points it may act on (None: all); `spread` metres: an action is left out when its
    point lies closer than that to a better-ranked one's (0: none left out), so that the ranking covers the
    actionable regions instead of the neighbours of the best point. The candidates at a point: the actor's
    proposals and `samples` directions drawn as the trials draw theirs (`primitives.cone_directions`, from `rng`;
    Where2act scores many sampled proposals at test time)."""
    net.eval()
    xyz, _, _ = unit_ball(points)
    t = torch.float32
    f = point_features(net, torch.from_numpy(xyz).to(t), torch.from_numpy(np.asarray(normals)).to(t),
                       torch.zeros(len(points), dtype=torch.int64), voxel)
    act = net.actionability_logit(f)
    m = len(act)
    if allowed is not None:
        ok = torch.from_numpy(np.asarray(allowed, bool))
        if not bool(ok.any()):
            raise ValueError("no point is allowed")
        act, m = act.masked_fill(~ok, -torch.inf), int(ok.sum())
    top = torch.topk(act, min(top_points, m)).indices
    rows, ft = top.numpy(), f[top]
    p, a, c = net.proposal_scores(ft)
    if samples:
        if rng is None:
            raise ValueError("samples need an rng")
        sa, sc = (torch.from_numpy(v).to(t) for v in cone_directions(np.asarray(normals)[rows], samples, rng))
        fk = ft[:, None].expand(-1, samples, -1).reshape(-1, f.shape[1])
        ps = torch.sigmoid(net.critic_logit(fk, sa.reshape(-1, 3), sc.reshape(-1, 3))).view(len(top), samples)
        p, a, c = torch.cat([p, ps], 1), torch.cat([a, sa], 1), torch.cat([c, sc], 1)
    best, k = p.max(dim=1)
    chosen: list[int] = []
    for i in torch.argsort(best, descending=True).tolist():
        if len(chosen) == n:
            break
        if spread > 0 and chosen and np.linalg.norm(points[rows[chosen]] - points[rows[i]], axis=1).min() < spread:
            continue
        chosen.append(i)
    return [Choice(int(top[i]), a[i, k[i]].numpy().astype(np.float64), c[i, k[i]].numpy().astype(np.float64),
                   float(best[i])) for i in chosen]


def best_action(net: Where2actNet, points: np.ndarray, normals: np.ndarray, voxel: float, top_points: int = 32,
                allowed: np.ndarray | None = None) -> Choice:
    """The best of `ranked_actions`."""
    return ranked_actions(net, points, normals, voxel, top_points, allowed, 1)[0]


@dataclass(frozen=True)
class Where2actConfig:
    """Everything a run of `train_where2act` depends on besides its trials."""

    feature_dim: int = 16
    levels: int = 5
    proposals: int = 8
    voxel: float = 0.03
    """unit-ball units"""
    epochs: int = 10
    batch_size: int = 8
    learning_rate: float = 1e-3
    patience: int = 10
    action_points: int = 32
    """points per trial where actionability trains"""
    val_fraction: float = 0.2
    seed: int = 0


SEED_STAGE = "where2act"


@dataclass
class Trials:
    """The trials a run learns from: clouds points[b] (N,3) and normals[b] (N,3), world metres, the contact first;
    approach, close (B,3); label (B,) bool; group (B,) the object of each trial (the validation split holds out
    whole objects); movable, the clouds' movable-link masks."""

    points: Sequence[np.ndarray]
    normals: Sequence[np.ndarray]
    approach: np.ndarray
    close: np.ndarray
    label: np.ndarray
    group: np.ndarray
    movable: Sequence[np.ndarray] | None = None
    """movable[b] (N,) bool: the point lies on a link a joint moves (None: every point)"""

    def batch(self, rows: Sequence[int]) -> TrialBatch:
        r = list(rows)
        return trial_batch([self.points[i] for i in r], [self.normals[i] for i in r], self.approach[r],
                           self.close[r], np.asarray(self.label[r], np.float32),
                           movable=None if self.movable is None else [self.movable[i] for i in r])


def split_trials(group: np.ndarray, val_fraction: float, seed: int, stage: str = SEED_STAGE
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Rows of the training and the validation trials (or any rows grouped by object, `group` (M,)): the
    validation holds the rows of about `val_fraction` of the objects (drawn by (seed, `stage`); at least one object
    when there are two or more; none with one)."""
    objects = sorted(set(map(str, group)))
    n_val = min(len(objects) - 1, max(1, round(val_fraction * len(objects)))) if len(objects) > 1 else 0
    rng = np.random.default_rng(derive_seed(seed, stage, "validation"))
    val = set(rng.permutation(objects)[:n_val].tolist())
    is_val = np.array([str(g) in val for g in group], bool)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def train_where2act(trials: Trials, cfg: Where2actConfig, checkpoint: Path | None = None, progress: bool = True
                    ) -> tuple[FitResult, Where2actNet]:
    """Train (or resume) the network on the trials; returns the fit (curves: the three terms and `train_loss`;
    on the held-out trials `val_loss`, the critic's term, which early stopping watches, `val_actor`,
    `val_actionability` and `val_accuracy`, the critic's) and the network with its best epoch's weights. Seeds: the initialisation from (seed, 'where2act/init'), each epoch's order and points from
    (seed, epoch)."""
    if len(trials.label) == 0:
        raise ValueError("no trials to learn from")
    torch.manual_seed(derive_seed(cfg.seed, SEED_STAGE, "init"))
    net = Where2actNet(cfg.feature_dim, cfg.levels, cfg.proposals)
    train, val = split_trials(trials.group, cfg.val_fraction, cfg.seed)
    val = val if len(val) else train
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.learning_rate)

    def train_epoch(epoch: int) -> dict[str, float]:
        order = rng_for(cfg.seed, SEED_STAGE, f"order/{epoch}").permutation(train)
        steps = [order[i:i + cfg.batch_size] for i in range(0, len(order), cfg.batch_size)]
        sums = dict.fromkeys(("train_loss", *TERMS), 0.0)
        for k, rows in enumerate(tqdm(steps, desc=f"where2act epoch {epoch + 1}/{cfg.epochs}", unit="step",
                                      leave=False, disable=not progress, dynamic_ncols=True)):
            g = torch.Generator().manual_seed(derive_seed(cfg.seed, SEED_STAGE, f"points/{epoch}/{k}"))
            terms = batch_losses(net, trials.batch(rows), cfg.voxel, cfg.action_points, g)
            total = torch.stack([terms[t] for t in TERMS]).sum()
            optimizer.zero_grad(set_to_none=True)
            total.backward()  # type: ignore[no-untyped-call]
            optimizer.step()
            sums["train_loss"] += float(total.detach())
            for t in TERMS:
                sums[t] += float(terms[t].detach())
        return {t: s / len(steps) for t, s in sums.items()}

    def validate(epoch: int) -> dict[str, float]:
        g = torch.Generator().manual_seed(derive_seed(cfg.seed, SEED_STAGE, f"val/{epoch}"))
        sums, right = dict.fromkeys(TERMS, 0.0), 0
        for i in range(0, len(val), cfg.batch_size):
            rows = val[i:i + cfg.batch_size]
            x = trials.batch(rows.tolist())
            for t, v in batch_losses(net, x, cfg.voxel, cfg.action_points, g).items():
                sums[t] += float(v) * len(rows)
            f = point_features(net, x.xyz, x.normals, x.batch, cfg.voxel)[x.contact]
            right += int(((net.critic_logit(f, x.approach, x.close) > 0) == (x.label > 0.5)).sum())
        return {"val_loss": sums["critic"] / len(val), "val_actor": sums["actor"] / len(val),
                "val_actionability": sums["actionability"] / len(val), "val_accuracy": right / len(val)}

    result = fit({"net": net}, optimizer, train_epoch, validate, cfg.epochs, cfg.patience, checkpoint,
                 name="TrainWhere2act")
    net.load_state_dict(result.best_state["net"])
    return result, net

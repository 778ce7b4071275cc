"""The Where2act-style network's training and inference (`pipeline.interaction.where2act_training`) on hand-made
trials: the critic learns the rule the labels follow (and applies it to new trials), inference picks an action
that follows it, the validation holds out whole objects, a resumed run matches an uninterrupted one."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch

from models.where2act_net import orthonormal
from pipeline.interaction.where2act_training import (
    Trials,
    Where2actConfig,
    best_action,
    point_features,
    ranked_actions,
    split_trials,
    train_where2act,
    unit_ball,
)

DOWN = np.array([0.0, 0.0, -1.0])


def _cloud(rng: np.random.Generator, n: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """A 40 cm square plate at z = 0.5 m facing up, seen from above: points (n,3) and normals (n,3)."""
    p = np.column_stack([rng.uniform(-0.2, 0.2, n), rng.uniform(-0.2, 0.2, n), np.full(n, 0.5)])
    return p, np.tile([0.0, 0.0, 1.0], (n, 1))


def _trials(n: int = 24, seed: int = 0) -> Trials:
    """Trials whose label is the rule 'the approach points straight into the plate' (cosine with −z above 0.8),
    half of them positive, on 6 objects; the plate's half at x < 0 is a link no joint moves (the contacts lie on the
    other half)."""
    rng = np.random.default_rng(seed)
    pts, nrm, app, clo, lab, mov = [], [], [], [], [], []
    for k in range(n):
        p, nn_ = _cloud(rng)
        p[0, 0] = abs(p[0, 0])
        mov.append(p[:, 0] > 0)
        if k % 2 == 0:
            a = DOWN + rng.normal(0.0, 0.1, 3)
        else:
            a = rng.normal(size=3)
            a[2] = abs(a[2]) * 0.3 - 0.2
        a /= np.linalg.norm(a)
        c = np.cross(a, [1.0, 0.0, 0.0])
        c /= np.linalg.norm(c)
        pts.append(p)
        nrm.append(nn_)
        app.append(a)
        clo.append(c)
        lab.append(float(a @ DOWN) > 0.8)
    return Trials(pts, nrm, np.array(app), np.array(clo), np.array(lab), np.array([f"obj{k % 6}" for k in range(n)]),
                  mov)


CFG = Where2actConfig(epochs=25, batch_size=8, learning_rate=3e-3, voxel=0.1, levels=3, action_points=8,
                      val_fraction=0.2, patience=100)


def test_unit_ball_and_orthonormal_actions() -> None:
    p = np.array([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [1.0, 1.0, 0.0]])
    u, c, r = unit_ball(p)
    assert np.abs(np.linalg.norm(u, axis=1)).max() <= 1.0 and np.allclose(c, [1.0, 0.5, 0.0])
    a, cl = orthonormal(torch.randn(5, 4, 6))
    assert torch.allclose(a.norm(dim=-1), torch.ones(5, 4)) and torch.allclose(cl.norm(dim=-1), torch.ones(5, 4))
    assert (a * cl).sum(-1).abs().max() < 1e-5


def test_the_validation_holds_out_whole_objects() -> None:
    t = _trials()
    train, val = split_trials(t.group, 0.2, 0)
    assert len(val) and set(t.group[train]).isdisjoint(t.group[val])
    assert sorted([*train, *val]) == list(range(len(t.label)))
    assert len(split_trials(np.array(["a", "a"]), 0.5, 0)[1]) == 0  # one object: nothing held out


def test_the_critic_and_actor_learn_the_rule_the_labels_follow() -> None:
    torch.set_num_threads(1)
    t = _trials()
    result, net = train_where2act(t, CFG, progress=False)
    c = result.curves
    assert c["critic"][-1] < 0.5 * c["critic"][0], c["critic"]
    assert result.curves["val_accuracy"][result.best_epoch] >= 0.8
    fresh = _trials(40, seed=5)  # new plates and actions: the critic applies the rule, not a memory of the trials
    x = fresh.batch(range(40))
    with torch.no_grad():
        f = point_features(net.eval(), x.xyz, x.normals, x.batch, CFG.voxel)[x.contact]
        right = ((net.critic_logit(f, x.approach, x.close) > 0) == (x.label > 0.5)).float().mean()
    assert right >= 0.75, right  # chance: 0.5 (half the fresh trials are positive)
    # inference on a new plate: the chosen action points into it, the critic confident
    rng = np.random.default_rng(9)
    p, n = _cloud(rng)
    choice = best_action(net, p, n, CFG.voxel, top_points=8)
    assert choice.approach @ DOWN > 0.8 and choice.score > 0.5, choice
    allowed = np.zeros(len(p), bool)
    allowed[[3, 17]] = True
    assert best_action(net, p, n, CFG.voxel, top_points=8, allowed=allowed).point in (3, 17)


def test_points_on_a_static_link_are_not_actionable() -> None:
    """The plate's static half (x < 0) never moves, whatever the action: the actionability's zero there makes the
    network rank the movable half first (without it the two halves look alike: the rule depends on the approach
    only)."""
    torch.set_num_threads(1)
    _, net = train_where2act(_trials(), CFG, progress=False)
    p, n = _cloud(np.random.default_rng(9), 400)
    with torch.no_grad():
        f = point_features(net.eval(), torch.from_numpy(unit_ball(p)[0]).float(), torch.from_numpy(n).float(),
                           torch.zeros(len(p), dtype=torch.int64), CFG.voxel)
        act = torch.sigmoid(net.actionability_logit(f)).numpy()
    static = p[:, 0] < 0
    assert act[~static].mean() > act[static].mean() + 0.2, (act[~static].mean(), act[static].mean())
    top = np.argsort(-act)[:32]
    assert static[top].mean() < 0.25  # chance: 0.5
    assert not static[best_action(net, p, n, CFG.voxel, top_points=32).point]
    # a spread ranking: the same best action, then only actions at least `spread` from every better one
    dense = ranked_actions(net, p, n, CFG.voxel, top_points=200, n=12)
    spread = ranked_actions(net, p, n, CFG.voxel, top_points=200, n=12, spread=0.1)
    assert spread[0].point == dense[0].point
    gaps = [np.linalg.norm(p[a.point] - p[b.point]) for i, a in enumerate(dense) for b in dense[:i]]
    assert min(gaps) < 0.1  # the dense ranking crowds its best region
    for i, a in enumerate(spread):
        assert all(np.linalg.norm(p[a.point] - p[b.point]) >= 0.1 for b in spread[:i])
    kept = {c.point for c in spread}
    assert kept <= {c.point for c in ranked_actions(net, p, n, CFG.voxel, top_points=200, n=200)}


def test_a_resumed_run_matches_an_uninterrupted_one(tmp_path: Path) -> None:
    t = _trials(12)
    cfg = replace(CFG, epochs=3)
    full, _ = train_where2act(t, cfg, progress=False)
    ck = tmp_path / "w2a.pt"
    train_where2act(t, replace(cfg, epochs=2), ck, progress=False)
    resumed, _ = train_where2act(t, cfg, ck, progress=False)
    assert resumed.resumed_epochs == 2
    assert resumed.curves["train_loss"] == pytest.approx(full.curves["train_loss"], rel=1e-6)


def test_no_trials_is_refused() -> None:
    t = _trials(2)
    with pytest.raises(ValueError, match="no trials"):
        train_where2act(replace(t, points=[], normals=[], approach=np.zeros((0, 3)), close=np.zeros((0, 3)),
                                label=np.zeros(0, bool), group=np.zeros(0, str)), CFG, progress=False)

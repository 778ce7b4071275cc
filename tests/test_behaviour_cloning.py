"""The ManiSkill-style baseline (docs/conventions.md §13): the demonstration's observation and action forms, the
recorders' episode-wide rate, and the overfit check: a policy cloned from one oracle demonstration of a generated
drawer, in real SAPIEN physics, opens that drawer again closed loop (which fails when what is recorded is not what
the policy's actions replay: the arm's achieved motion instead of the commanded one, a state a centimetre off read
as ten spreads, a different camera or point draw)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from pipeline.assets.generate import write_generated
from pipeline.imitation.bc_episode import run_bc_episode
from pipeline.imitation.bc_training import BCConfig, Demos, train_bc
from pipeline.imitation.demonstration import (
    DEMO_EVERY,
    STATE_DIM,
    TCP_SLICE,
    DemoRequest,
    apply_delta,
    pose_delta,
    state_tcp,
)
from pipeline.manipulation.control import Recorders
from pipeline.manipulation.episode import Episode, run_episode
from pipeline.sim.franka import ARM_DOF

DRAWER_TABLE_SEED = 1  # the generated Table whose drawer the oracle opens (tests/test_manipulation_episode.py)


def _pose(rng: np.random.Generator) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = Rotation.random(random_state=rng.integers(1 << 30)).as_matrix()
    T[:3, 3] = rng.normal(size=3)
    return T


def test_an_action_moves_a_pose_to_the_next_and_a_state_holds_its_tcp() -> None:
    rng = np.random.default_rng(0)
    for _ in range(20):
        T0, T1 = _pose(rng), _pose(rng)
        assert np.allclose(apply_delta(T0, pose_delta(T0, T1)), T1, atol=1e-9)
        state = np.zeros(STATE_DIM)
        a, b = TCP_SLICE
        state[a:b], state[b:b + 3], state[b + 3:b + 6] = T1[:3, 3], T1[:3, 0], T1[:3, 1]
        assert np.allclose(state_tcp(state), T1, atol=1e-12)


def test_recorders_count_the_steps_of_the_whole_episode() -> None:
    class Count:
        def __init__(self) -> None:
            self.n = 0

        def grab(self) -> None:
            self.n += 1

    three, five = Count(), Count()
    rec = Recorders((three, 3), (five, 5))
    for _ in range(7):  # a transit of 7 steps, then a plan of 8: one count across both calls
        rec.grab()
    for _ in range(8):
        rec.grab()
    assert (three.n, five.n) == (5, 3)


@pytest.fixture(scope="module")
def demonstration(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, dict[str, np.ndarray], int]:
    """The Table's folder, the oracle's placement, its drawer episode as a demonstration, and its steps."""
    folder = write_generated("Table", "Table-b", DRAWER_TABLE_SEED, tmp_path_factory.mktemp("objects") / "Table-b")
    req = DemoRequest(256)
    r = run_episode(Episode(str(folder), "link_1", "open_drawer", seed=3), demo=req)
    assert r.outcome.success and r.placement is not None
    return folder, r.placement, req.arrays(), r.outcome.steps


def test_the_oracle_records_its_episode_at_a_fixed_rate(
        demonstration: tuple[Path, np.ndarray, dict[str, np.ndarray], int]) -> None:
    _, _, d, steps = demonstration
    n = len(d["demo_action"])
    assert n == steps // DEMO_EVERY  # every DEMO_EVERY steps over the whole episode, the last one has no action
    assert np.array_equal(d["demo_step"], np.arange(n) * DEMO_EVERY)
    assert d["demo_points"].shape == (n, 256, 3) and d["demo_state"].shape == (n, STATE_DIM)
    grip = d["demo_action"][:, 6]
    assert grip[0] == 1.0 and grip[-1] < 0.1, "open on the way, closed on the handle while pulling"
    z = d["demo_points"][..., 2]
    assert (z > 0.05).mean() > 0.9, "the object's points (no floor, no arm)"
    moved = np.linalg.norm(d["demo_action"][:, :3], axis=1)
    assert moved.max() > 0.02 and moved.max() < 0.2, "a few centimetres an action (0.2 s at the plans' speeds)"
    assert np.allclose(d["demo_state"][1:, :ARM_DOF], d["demo_state"][:-1, :ARM_DOF]) is False


def test_a_policy_cloned_from_one_demonstration_repeats_it(
        demonstration: tuple[Path, np.ndarray, dict[str, np.ndarray], int]) -> None:
    folder, T, d, steps = demonstration
    torch.set_num_threads(2)
    demos = Demos(d["demo_points"], d["demo_state"], d["demo_action"], np.array(["Table-b"] * len(d["demo_action"])))
    result, net = train_bc(demos, BCConfig(epochs=300, batch_size=16, patience=300), progress=False)
    assert result.curves["train_loss"][-1] < 0.2 * result.curves["train_loss"][0]
    with torch.no_grad():  # the same first observation as the demonstration's: the same action
        first = net(torch.from_numpy(d["demo_points"][:1]), torch.from_numpy(d["demo_state"][:1]))[0].numpy()
    assert np.abs(first[:3] - d["demo_action"][0, :3]).max() < 0.015
    out = run_bc_episode(Episode(str(folder), "link_1", "open_drawer", seed=3, placement=T), net, 256)
    assert out.outcome.success, out.outcome
    assert out.progress[0] < 0.05 and out.outcome.steps < 2 * steps


def test_a_cloned_episode_needs_the_oracles_scene(
        demonstration: tuple[Path, np.ndarray, dict[str, np.ndarray], int]) -> None:
    from pipeline.imitation.bc_training import policy_net

    with pytest.raises(ValueError, match="oracle's scene"):
        run_bc_episode(Episode(str(demonstration[0]), "link_1", "open_drawer", seed=3), policy_net(BCConfig()), 64)


def test_a_policy_has_stopped_when_neither_its_command_nor_the_part_moves() -> None:
    from pipeline.imitation.bc_episode import IDLE, STOPPED, stopped

    n = STOPPED[0]
    still = [np.array([0.5, 0.0, 0.4])] * (n + 1)
    assert stopped(still, [0.1] * (n + 1))
    assert not stopped(still[:n], [0.1] * n), "too few observations to say"
    assert not stopped(still, [0.1] * n + [0.2]), "the part still moves"
    moving = [np.array([0.5 + 0.005 * k, 0.0, 0.4]) for k in range(n + 1)]
    assert not stopped(moving, [0.1] * (n + 1)), "the command still moves"
    wandering = [np.array([0.5 + 0.005 * k, 0.0, 0.4]) for k in range(IDLE + 1)]
    assert stopped(wandering, [0.1] * (IDLE + 1)), "the hand wanders, the part has not moved for IDLE observations"
    assert not stopped(wandering[:IDLE], [0.1] * IDLE)
    assert not stopped(wandering, [0.1] * IDLE + [0.3]), "the part moves"


def _random_demos(n: int = 40) -> Demos:
    rng = np.random.default_rng(0)
    return Demos(rng.normal(size=(n, 32, 3)).astype(np.float32), rng.normal(size=(n, STATE_DIM)).astype(np.float32),
                 rng.normal(size=(n, 7)).astype(np.float32), np.array([f"o{k % 4}" for k in range(n)]))


def test_a_resumed_cloning_run_matches_an_uninterrupted_one(tmp_path: Path) -> None:
    d, cfg = _random_demos(), BCConfig(width=16, epochs=3, batch_size=8, patience=3)
    full, net = train_bc(d, cfg, progress=False)
    ck = tmp_path / "bc.pt"
    train_bc(d, BCConfig(width=16, epochs=2, batch_size=8, patience=3), ck, progress=False)
    resumed, again = train_bc(d, cfg, ck, progress=False)
    assert resumed.resumed_epochs == 2 and full.resumed_epochs == 0
    assert resumed.curves["train_loss"] == pytest.approx(full.curves["train_loss"], rel=1e-6)
    assert all(torch.equal(a, b) for a, b in zip(net.state_dict().values(), again.state_dict().values(), strict=True))


def test_validation_holds_out_whole_objects_and_no_demonstrations_is_refused() -> None:
    from pipeline.imitation.bc_training import SEED_STAGE
    from pipeline.interaction.where2act_training import split_trials

    d = _random_demos()
    train, val = split_trials(d.group, 0.25, 0, SEED_STAGE)
    assert len(val) and not set(d.group[train]) & set(d.group[val])
    with pytest.raises(ValueError, match="no demonstrations"):
        train_bc(Demos(d.points[:0], d.state[:0], d.action[:0], d.group[:0]), BCConfig(), progress=False)

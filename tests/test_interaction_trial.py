"""Interaction trials in the real SAPIEN physics (`pipeline.interaction`): a pull on a generated drawer's handle
opens it and is labelled positive, a push on its closed front moves nothing and is negative, a sampled trial
draws its contact on a movable link and is reproducible from its seed; and the actions' plans."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.interaction.primitives import (
    APPROACH_CONE,
    PULL_DISTANCE,
    Action,
    action_plan,
    cone_directions,
    sample_action,
    unit_orthogonal,
)
from pipeline.interaction.trial import TrialSetup, contact_reached, draw_reachable, reach, run_trial
from pipeline.manipulation.episode import Episode, run_episode
from pipeline.manipulation.policies import FINGERTIPS, GRIP_DEPTH, PRE_GRASP, READY_BACK
from pipeline.manipulation.roll_out import ROLL_OUT_STRIDE, RollOut, kinematic_arm
from pipeline.manipulation.start_state import object_boxes, oracle_estimate, start_qpos
from pipeline.manipulation.targets import PartEstimate

DRAWER_TABLE_SEED = 1  # the generated Table whose drawer the oracle opens (tests/test_manipulation_episode.py)


@pytest.fixture(scope="module")
def drawer(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, float]:
    """The Table's folder and the placement and scale of the oracle's episode on its drawer."""
    folder = write_generated("Table", "Table-t", DRAWER_TABLE_SEED, tmp_path_factory.mktemp("objects") / "Table-t")
    r = run_episode(Episode(str(folder), "link_1", "open_drawer", seed=3))
    assert r.outcome.success and r.placement is not None, r.outcome
    return folder, r.placement, r.scale


def _estimate(folder: Path, T: np.ndarray, scale: float) -> PartEstimate:
    info = read_object(folder)
    return oracle_estimate(object_boxes(info, start_qpos(info)), "link_1", "open_drawer", T, scale)


def test_a_pull_on_the_drawer_handle_opens_it_and_is_positive(drawer: tuple[Path, np.ndarray, float]) -> None:
    folder, T, scale = drawer
    est = _estimate(folder, T, scale)
    assert est.handle is not None
    out = est.box.R[:, 0]  # the drawer pulls out along its box x, towards the arm
    h = est.handle
    k = int(np.argmax(np.abs(h.R.T @ out)))
    face = h.t + out * h.size[k] / 2  # the handle's front face, where the fingers meet it
    close = h.R[:, next(i for i in np.argsort(h.size) if abs(h.R[:, i] @ out) < 0.7)]
    rec = run_trial(TrialSetup(str(folder), T, scale, seed=5, primitive="pull"),
                    Action(face, -out, close, "pull"))
    assert rec is not None
    o = rec.outcome
    assert o.q_end - o.q_start > 0.02, o  # the drawer came out, the touched point with it...
    assert (o.touch_end - o.touch_start) @ out > 0.02
    assert rec.label, o  # ...so Where2act's rule calls it a positive


def test_a_push_on_the_closed_drawer_front_is_negative(drawer: tuple[Path, np.ndarray, float]) -> None:
    folder, T, scale = drawer
    b = _estimate(folder, T, scale).box
    out = b.R[:, 0]
    front = b.t + out * b.size[0] / 2 + b.R[:, 1] * b.size[1] / 4  # beside the handle
    rec = run_trial(TrialSetup(str(folder), T, scale, seed=5, primitive="push"),
                    Action(front, -out, unit_orthogonal(out, np.random.default_rng(0)), "push"))
    assert rec is not None
    assert abs(rec.outcome.q_end - rec.outcome.q_start) < 0.005, rec.outcome  # closed: it cannot go further in
    assert not rec.label


def test_a_sampled_trial_touches_a_movable_link_and_repeats_from_its_seed(
        drawer: tuple[Path, np.ndarray, float]) -> None:
    folder, T, scale = drawer
    setup = TrialSetup(str(folder), T, scale, seed=13, primitive="pull")  # its first draws are out of reach
    a, b = run_trial(setup), run_trial(setup)
    assert a is not None and b is not None
    info = read_object(folder)
    assert info.joints[a.link].type != "fixed"  # the contact lies on a link a joint moves
    assert a.contact == b.contact and a.link == b.link
    np.testing.assert_array_equal(a.action.approach, b.action.approach)
    assert a.action.approach @ a.normals[a.contact] <= 0  # into the surface
    assert a.draws > 1 and a.draws == b.draws  # the first draws were out of reach: drawn again...
    assert reach(kinematic_arm(), a.action, None) is not None  # ...until the arm could reach one
    assert a.outcome.failure != "unreachable"
    assert a.outcome.q_end == pytest.approx(b.outcome.q_end, abs=1e-6) and a.label == b.label
    kept = run_trial(setup, n_points=64)  # the stored form: that many points, the contact first
    assert kept is not None and len(kept.points) == 64 and kept.contact == 0 and kept.movable[0]
    np.testing.assert_array_equal(kept.points[0], kept.action.point)
    np.testing.assert_array_equal(kept.action.approach, a.action.approach)  # the same trial, fewer points


def test_the_action_plans_start_behind_the_contact_and_move_along_the_approach() -> None:
    p = np.array([0.6, 0.0, 0.4])
    approach, close = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
    pull = action_plan(Action(p, approach, close, "pull"))
    np.testing.assert_allclose(pull.grasp[:3, 3], p + GRIP_DEPTH * approach)
    np.testing.assert_allclose(pull.grasp[:3, 2], approach)  # TCP z = approach
    np.testing.assert_allclose(pull.grasp[:3, 1], close)  # TCP y = the closing direction
    np.testing.assert_allclose(pull.ready[:3, 3], pull.grasp[:3, 3] - (PRE_GRASP + READY_BACK) * approach)
    seg = {s.name: s for s in pull.segments}
    assert [s.name for s in pull.segments] == ["transit", "approach", "settle", "close", "pull", "hold"]
    np.testing.assert_allclose(seg["pull"].poses[-1][:3, 3], pull.grasp[:3, 3] - PULL_DISTANCE * approach)
    assert seg["pull"].grasping and not seg["approach"].grasping
    push = action_plan(Action(p, approach, close, "push"))
    np.testing.assert_allclose(push.grasp[:3, 3] + push.grasp[:3, :3] @ FINGERTIPS, p, atol=1e-12)  # tips at p
    moves = [s for s in push.segments if s.name == "push"][0].poses[:, :3, 3]
    assert np.all(np.diff(moves @ approach) > 0)  # on into the surface
    assert all(s.gripper == push.segments[0].gripper for s in push.segments)  # fingers closed throughout


def test_sampled_actions_face_into_the_surface() -> None:
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(50, 3))
    normals = np.tile([0.0, 0.0, 1.0], (50, 1))
    for _ in range(40):
        i, a = sample_action(pts, normals, rng, "push")
        assert 0 <= i < 50 and a.approach @ normals[i] <= -np.cos(APPROACH_CONE) + 1e-9  # into it, in the cone
        assert abs(a.close @ a.approach) < 1e-9 and np.isclose(np.linalg.norm(a.close), 1.0)
    with pytest.raises(ValueError):
        sample_action(np.zeros((0, 3)), np.zeros((0, 3)), rng, "pull")


def test_cone_directions_are_drawn_as_sample_action_draws_one() -> None:
    """The vectorised draws against `sample_action`, the slow reference: in the cone, orthonormal, and the same
    distribution (the mean and spread of the angle to the inward normal, the closing direction's spread)."""
    rng = np.random.default_rng(1)
    normals = rng.normal(size=(30, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    a, c = cone_directions(normals, 200, rng)
    assert a.shape == c.shape == (30, 200, 3)
    np.testing.assert_allclose(np.linalg.norm(a, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(c, axis=-1), 1.0, atol=1e-12)
    assert np.abs((a * c).sum(-1)).max() < 1e-9
    cos = -(a * normals[:, None]).sum(-1)
    assert cos.min() >= np.cos(APPROACH_CONE) - 1e-9
    ref = np.array([sample_action(normals[i:i + 1] * 0, normals[i:i + 1], rng, "pull")[1].approach @ -normals[i]
                    for i in range(30) for _ in range(200)])
    assert abs(cos.mean() - ref.mean()) < 0.01 and abs(cos.std() - ref.std()) < 0.01
    side = a + cos[..., None] * normals[:, None]  # the approach's component across the normal: no preferred side
    assert np.abs((side / np.linalg.norm(side, axis=-1, keepdims=True)).mean(1)).max() < 0.25


def test_actions_are_drawn_until_one_is_reachable() -> None:
    pts = np.stack([np.linspace(0.0, 1.0, 40), np.zeros(40), np.zeros(40)], 1)
    normals = np.tile([0.0, 0.0, 1.0], (40, 1))

    def far(a: Action) -> str | None:
        """A reach that only the last few points lie within (what it gives back is passed on)."""
        return "way" if a.point[0] > 0.9 else None

    k, a, got, n = draw_reachable(pts, normals, np.random.default_rng(4), "pull", far, draws=200)
    ref = np.random.default_rng(4)
    singles = [sample_action(pts, normals, ref, "pull") for _ in range(n)]
    assert n > 1 and got == "way" and not any(far(b) for _, b in singles[:-1])  # the first draw that reaches
    assert k == singles[-1][0] and pts[k, 0] > 0.9
    np.testing.assert_array_equal(a.approach, singles[-1][1].approach)  # the same sequence as single draws
    k, a, got, n = draw_reachable(pts, normals, np.random.default_rng(4), "pull", lambda _: None, draws=5)
    assert n == 5 and got is None  # none reaches: the last draw, after the cap
    with pytest.raises(ValueError):
        draw_reachable(pts, normals, np.random.default_rng(4), "pull", far, draws=0)


@pytest.mark.parametrize("primitive", ["pull", "push"])
def test_an_action_is_reachable_when_the_roll_out_gets_past_the_contact(primitive: str) -> None:
    plan = action_plan(Action(np.array([0.6, 0.0, 0.4]), np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0]),
                              primitive, distance=0.25))
    names = [s.name for s in plan.segments]
    m = names.index(primitive)  # the primitive's own motion
    full = [np.zeros((len(s.checked[::ROLL_OUT_STRIDE]), 9)) for s in plan.segments]
    q = np.zeros(9)

    def cut(i: int, n: int) -> list[np.ndarray]:
        """the path of a roll-out that stopped after n poses of segment i (roll_out's form: every segment, the
        later ones empty)"""
        return [*full[:i], full[i][:n], *(np.zeros((0, 9)) for _ in full[i + 1:])]

    assert contact_reached(plan, RollOut(q, True, 0.3, full))
    assert contact_reached(plan, RollOut(q, False, -5.0, cut(m, 2)))  # past the contact, the long motion short
    assert not contact_reached(plan, RollOut(q, False, -30.0, cut(m, 0)))  # stopped at the contact pose itself
    assert not contact_reached(plan, RollOut(q, False, -30.0, cut(1, len(full[1]) - 1)))  # the approach short
    assert not contact_reached(plan, RollOut(None, False, -np.inf))  # the ready pose out of reach


def test_the_trials_and_the_learned_policies_scenes_cast_no_shadows(drawer: tuple[Path, np.ndarray, float],
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """A trial and the learned baselines' episodes read depth and segmentation alone, which shadows do not change
    (tests/test_manipulation_episode.py): their scenes go without them, at less than half a picture's cost."""
    import pipeline.interaction.trial as trial_mod
    import pipeline.manipulation.scene_setup as scene_setup
    from pipeline.manipulation.episode_scene import EpisodeScene

    folder, T, scale = drawer
    seen: list[bool] = []

    class Spy(EpisodeScene):
        def __init__(self, *args, shadows: bool = True, **kw) -> None:  # noqa: ANN002, ANN003
            seen.append(shadows)
            super().__init__(*args, shadows=shadows, **kw)

    monkeypatch.setattr(trial_mod, "EpisodeScene", Spy)
    monkeypatch.setattr(scene_setup, "EpisodeScene", Spy)
    run_trial(TrialSetup(str(folder), T, scale, seed=5, primitive="pull"))
    scene_setup.open_oracle_scene(Episode(str(folder), "link_1", "open_drawer", seed=3, placement=T)).scene.close()
    assert seen == [False, False]

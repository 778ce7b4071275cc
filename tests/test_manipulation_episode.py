"""Manipulation episodes in the real SAPIEN physics (`pipeline.manipulation`): the placement rule, the oracle
opening a generated drawer with the Franka Panda, and failures inside an episode (out of reach, a perception miss,
a crash) recorded as the episode's failure reason instead of raised."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import pipeline.manipulation.control as control
import pipeline.manipulation.episode as episode_mod
import pipeline.manipulation.roll_out as roll_out_mod
import pipeline.manipulation.start_state as start_state_mod
from pipeline.assets.gapartnet_io import ObjectInfo, read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.manipulation.episode import REAL, Episode, Seams, run_episode, start_qpos
from pipeline.manipulation.placement import (
    CLEARANCE_X,
    FRONT_HEIGHT,
    keep_clear,
    object_scale,
    placement,
    reach_point,
    rot_z,
    swing_scale,
    yaw_towards_arm,
)
from pipeline.manipulation.success import JointRange, SuccessRule, judge
from pipeline.manipulation.targets import PerceptionMiss
from pipeline.manipulation.task_spec import TASK_SPECS, task_spec

DRAWER_TABLE_SEED = 1
"""a generated Table whose drawer the oracle opens (seeds 0, 2, 3 fail: the hand meets the table top)"""


@pytest.fixture(scope="module")
def table(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return write_generated("Table", "Table-m", DRAWER_TABLE_SEED, tmp_path_factory.mktemp("objects") / "Table-m")


def _generated(tmp_path: Path, category: str, part_class: str, seed: int = 0) -> tuple[Path, ObjectInfo, str]:
    """A generated object written under tmp_path, its parsed info and its first part of `part_class`."""
    folder = write_generated(category, f"{category}-m", seed, tmp_path / f"{category}-m")
    info = read_object(folder)
    return folder, info, next(p.link for p in info.parts if p.cls == part_class)


def test_placement_turns_the_part_to_the_arm_and_keeps_the_object_clear() -> None:
    for outward in ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-0.6, -0.8, 0.0], [0.3, 0.2, 0.1]):
        T = placement(np.array([0.1, 0.2, 0.3]), np.array(outward), 1.0, np.array([0.6, 0.0, 0.4]))
        d = T[:3, :3] @ np.array(outward)
        assert d[0] < 0 and abs(d[1]) < 1e-9, (outward, d)  # towards the arm at the origin, no sideways part
        np.testing.assert_allclose(T[:3, :3] @ [0.1, 0.2, 0.3] + T[:3, 3], [0.6, 0.0, 0.4], atol=1e-12)
    assert yaw_towards_arm(np.array([0.0, 0.1, 1.0])) == 0.0  # an upward part keeps the object's front...
    turn = yaw_towards_arm(np.array([0.0, 0.1, 1.0]), np.array([0.3, 0.2, 0.0]))  # ...unless its side is known
    np.testing.assert_allclose(rot_z(turn) @ [0.3, 0.2, 0.0], [-np.hypot(0.3, 0.2), 0.0, 0.0], atol=1e-12)
    level, down = reach_point("open_drawer", np.array([1.0, 0.0, 0.1])), reach_point("open_drawer", [0, 0, -1.0])
    assert level[2] == FRONT_HEIGHT and down[2] == task_spec("open_drawer").reach_point[2]
    assert object_scale(np.array([0.5, 0.5, 0.5])) == 1.0 and object_scale(np.array([3.0, 0.0, 4.0])) == 0.4
    corners = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 2.0], [0.6, 0.8, -1.0]])  # 1 m from the z axis at most
    limit = task_spec("open_door").max_swing_radius
    assert np.isclose(swing_scale("open_door", corners, np.array([0.0, 0.0, 2.0]), np.zeros(3)), limit)
    assert swing_scale("open_door", corners * limit / 2, np.array([0, 0, 1.0]), np.zeros(3)) == 1.0  # within
    assert swing_scale("open_drawer", corners, np.array([0, 0, 1.0]), np.zeros(3)) == 1.0  # no limit: slides
    pts = np.array([[-0.5, 0.0, 0.0], [0.2, 0.0, 0.0]])
    moved = keep_clear(np.eye(4), pts)
    assert np.isclose((pts + moved[:3, 3])[:, 0].min(), CLEARANCE_X)
    assert np.array_equal(keep_clear(moved, pts), moved)  # already clear: unchanged


def test_the_oracle_opens_a_generated_drawer(table: Path) -> None:
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9
    assert judge(p, r.joint) == r.outcome  # the flag is the rule applied to the recorded trace
    assert np.all(np.abs(np.diff(p[-20:])) < 1e-3)  # at rest at the end
    assert r.estimate is not None and r.estimate.handle is not None  # it pulled by the handle


def test_a_recorded_placement_is_reused_not_searched_again(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The oracle's episode records its placement; an episode given it runs in that scene without calling the
    placement search (what the other methods do with the oracle's store)."""
    first = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert first.placement is not None and first.placement.shape == (4, 4) and first.scale > 0
    calls: list[int] = []
    seams = Seams(search=lambda *a, **k: calls.append(1) or np.eye(4))
    again = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, placement=first.placement),
                        seams=seams)
    assert calls == [] and np.array_equal(again.placement, first.placement) and again.outcome == first.outcome
    run_episode(Episode(str(table), "link_1", "open_drawer", seed=3), rule=SuccessRule(max_steps=5), seams=seams)
    assert calls == [1]  # without one, the search runs (the spy is what it would call)


def test_the_oracle_presses_a_generated_button(tmp_path: Path) -> None:
    remote, _, button = _generated(tmp_path, "Remote", "slider_button")
    r = run_episode(Episode(str(remote), button, "press_button", seed=0))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9 and judge(p, r.joint) == r.outcome
    assert np.nanargmax(p >= 0.9) > 60  # pressed after the transit, by the press motion, not at once
    cut = run_episode(Episode(str(remote), button, "press_button", seed=0), rule=SuccessRule(max_steps=40))
    assert cut.outcome.failure == "too many steps" and len(cut.progress) == 40  # the loop's budget, then judged


def test_the_hand_presses_a_laptop_key_clear_of_the_open_screen(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A back-row key of a generated laptop: the hand turned along the key's longer side would meet the open
    screen behind it; the press is turned across (`hand_clearance` on the observed points) and succeeds. With
    the clearance test off (an empty hand box), the same episode fails."""
    import pipeline.manipulation.policies as policies

    laptop, info, _ = _generated(tmp_path, "Laptop", "slider_button")
    key = [p.link for p in info.parts if p.cls == "slider_button"][-1]
    ep = Episode(str(laptop), key, "press_button", seed=0)
    r = run_episode(ep)
    assert r.outcome.success, r.outcome
    assert r.estimate is not None and r.estimate.scene is not None and len(r.estimate.scene) > 1000
    monkeypatch.setattr(policies, "HAND_MARGIN", -1.0)  # a box inside out: no point is ever inside the hand
    blind = run_episode(ep)
    assert not blind.outcome.success, blind.outcome


def test_the_oracle_opens_a_generated_door(tmp_path: Path) -> None:
    safe, _, door = _generated(tmp_path, "Safe", "hinge_door")
    r = run_episode(Episode(str(safe), door, "open_door", seed=0))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9 and judge(p, r.joint) == r.outcome
    opening = p[np.nanargmax(p > 0.05):np.nanargmax(p >= 0.9)]
    assert len(opening) > 50 and np.all(np.diff(opening) > -0.01)  # swung open along the arc, not knocked open


def test_a_room_door_is_scaled_to_the_swing_radius(tmp_path: Path) -> None:
    """A generated room door (about 0.9 m from hinge to free edge) is scaled so that its box's farthest corner
    from the hinge is the spec's `max_swing_radius` away; a safe's door (within it) keeps the object's size."""
    from pipeline.geometry.boxes import box_corners

    for category, expect_scaled in (("Door", True), ("Safe", False)):
        _, info, door = _generated(tmp_path, category, "hinge_door")
        boxes = episode_mod.object_boxes(info, start_qpos(info))
        s = start_state_mod.part_swing_scale(boxes, door, "open_door")
        est = episode_mod.oracle_estimate(boxes, door, "open_door", np.eye(4), s)
        box = est.box
        d = box_corners(box.R, box.t, box.size) - est.joint_origin
        radius = np.linalg.norm(d - np.outer(d @ est.joint_axis, est.joint_axis), axis=1).max()
        limit = task_spec("open_door").max_swing_radius
        assert (s < 1.0) == expect_scaled and (np.isclose(radius, limit) if expect_scaled else radius < limit)


def test_a_room_doors_scale_reaches_the_scene(tmp_path: Path) -> None:
    """The swing scale is applied, not only computed: the door's observed points in the episode's scene span
    the scaled door box, not the object's own size."""
    from pipeline.manipulation.observed import link_points

    folder, info, door = _generated(tmp_path, "Door", "hinge_door")
    r = run_episode(Episode(str(folder), door, "open_door", seed=0), rule=SuccessRule(max_steps=1))
    assert r.observation is not None and r.placement is not None and r.scale < 0.8, r
    box = episode_mod.object_boxes(info, start_qpos(info))[door][1]
    seen = link_points(r.observation, info.links)[door]
    local = (seen - r.placement[:3, 3]) @ r.placement[:3, :3] @ box.R  # object frame (scaled), box axes
    spread = np.ptp(local, axis=0)
    assert len(seen) > 100 and np.all(spread <= r.scale * box.size + 0.01), (spread, r.scale * box.size)
    assert spread.max() >= 0.8 * r.scale * box.size.max()  # the whole door seen, at its scaled size


def test_the_placement_search_moves_an_object_out_of_reach_into_it(tmp_path: Path,
                                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """With the reach point 0.5 m further out than the task's, the arm cannot follow the unmoved placement's plan;
    the search tries the offsets in turn and keeps the first whose kinematic roll-out is complete."""
    _, info, button = _generated(tmp_path, "Remote", "slider_button")
    q0 = start_qpos(info)
    boxes = episode_mod.object_boxes(info, q0)
    points = start_state_mod.object_points(info, q0, boxes)
    anchor, approach, outward = episode_mod.anchor_point(boxes, button, "press_button", 1.0)
    far = reach_point("press_button", approach) + [0.5, 0.0, 0.0]
    arm = roll_out_mod.kinematic_arm()
    monkeypatch.setattr(roll_out_mod, "PLACEMENT_OFFSETS", ((0.0, 0.0, 0.0), (-0.25, 0.0, 0.0), (-0.5, 0.0, 0.0)))
    tried = []

    def plans_at(T: np.ndarray) -> list:  # noqa: ANN401 - list of Plan
        tried.append(T[0, 3])
        return episode_mod.plans("press_button", episode_mod.oracle_estimate(boxes, button, "press_button", T, 1.0))

    centre = (points.min(0) + points.max(0)) / 2
    unmoved = keep_clear(placement(anchor, outward, 1.0, far, centre), points)
    assert not any(roll_out_mod.roll_out(arm, p).complete for p in plans_at(unmoved))
    tried.clear()
    chosen = roll_out_mod.choose_placement(anchor, outward, points, far, plans_at, arm)
    assert len(tried) >= 2 and chosen[0, 3] < unmoved[0, 3] - 0.2  # it searched, and moved the object nearer
    _, roll = episode_mod.best_plan(arm, plans_at(chosen))
    assert roll.complete and roll.ready is not None and arm.within_limits(roll.ready)


def test_a_placement_is_kept_only_with_slack_for_a_perturbed_estimate(tmp_path: Path) -> None:
    """Where the exact plans roll out but a perturbed estimate's would not (here: one 0.4 m further out, at the
    first placement only), the search goes on to the next offset; without a placement that has slack it keeps
    the first good one; and an episode's own perturbed estimates (`slack_estimates`) are seeded by the episode
    alone, 2 cm and 10° off."""
    _, info, button = _generated(tmp_path, "Remote", "slider_button")
    q0 = start_qpos(info)
    boxes = episode_mod.object_boxes(info, q0)
    points = start_state_mod.object_points(info, q0, boxes)
    anchor, approach, outward = episode_mod.anchor_point(boxes, button, "press_button", 1.0)
    reach = reach_point("press_button", approach)
    arm = roll_out_mod.kinematic_arm()

    def plans_at(T: np.ndarray) -> list:  # noqa: ANN401 - list of Plan
        return episode_mod.plans("press_button", episode_mod.oracle_estimate(boxes, button, "press_button", T, 1.0))

    first = roll_out_mod.choose_placement(anchor, outward, points, reach, plans_at, arm)
    far = np.eye(4)
    far[0, 3] = 0.4

    def slack_at(T: np.ndarray) -> list:  # noqa: ANN401 - perturbed plans per draw
        return [plans_at(far @ T if np.allclose(T, first) else T)]

    slacked = roll_out_mod.choose_placement(anchor, outward, points, reach, plans_at, arm, slack_at)
    assert not np.allclose(slacked, first)  # the first placement lacked slack: another offset was taken
    never = roll_out_mod.choose_placement(anchor, outward, points, reach, plans_at, arm,
                                          lambda T: [plans_at(far @ far @ T)])
    np.testing.assert_array_equal(never, first)  # no placement has slack: the first good one
    a, b = (start_state_mod.slack_estimates(boxes, button, "press_button", np.eye(4), 1.0, 7) for _ in range(2))
    exact = episode_mod.oracle_estimate(boxes, button, "press_button", np.eye(4), 1.0)
    assert len(a) == roll_out_mod.SLACK_DRAWS and all(np.array_equal(x.box.t, y.box.t) for x, y in zip(a, b, strict=True))
    for e in a:
        assert np.isclose(np.linalg.norm(e.box.t - exact.box.t), roll_out_mod.SLACK_SHIFT)
        turn = np.degrees(Rotation.from_matrix(e.box.R @ exact.box.R.T).magnitude())
        assert np.isclose(turn, roll_out_mod.SLACK_TURN)


def test_the_final_hold_lasts_while_the_part_moves() -> None:
    """The hold ends by the judge's own stillness test (`SuccessRule.is_still`), so a part the hold lets go of
    is one the judge calls at rest."""
    rule, door = SuccessRule(), JointRange(np.pi / 2, revolute=True)

    def still(trace: list[float]) -> bool:
        return rule.is_still(np.asarray(trace), door)

    poses = np.repeat(np.eye(4)[None], 3, axis=0)
    progress = [0.5] * 30
    n = 0
    for _ in control.hold_until_still(poses, progress, still):
        n += 1
        progress.append(progress[-1] + (0.02 if n < 20 else 0.0))  # swinging at 1.6 rad/s for 19 steps, then still
    assert n == 19 + rule.settle_steps and still(progress)  # moved at steps 1-19, then the rule's window
    progress = [0.5] * 30
    assert len(list(control.hold_until_still(poses, progress, still))) == 3  # still from the start: the plan


def test_a_line_handle_is_gripped_at_its_bar() -> None:
    """A line handle's box spans its posts and bar (5 cm out from the door along -x, 20 cm long along y, 1.6 cm
    thick along z): the grip is across its thickness at the bar, half the thickness inside the outer face, not at
    the box's centre (the empty space between the bar and the door)."""
    from pipeline.manipulation.policies import GRIP_DEPTH, handle_grasp
    from pipeline.manipulation.targets import Box

    handle = Box(np.eye(3), np.array([0.5, 0.0, 0.6]), np.array([0.05, 0.2, 0.016]))
    T = handle_grasp(handle, np.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(T[:3, 2], [1, 0, 0], atol=1e-12)  # approaching along +x, into the door
    assert abs(T[2, 1]) > 0.99  # closing across the 1.6 cm thickness (z), not along the bar
    outer = 0.5 - 0.05 / 2
    np.testing.assert_allclose(T[:3, 3], [outer + min(0.016 / 2, GRIP_DEPTH), 0.0, 0.6], atol=1e-12)


def test_lids_start_open_and_other_parts_closed(tmp_path: Path) -> None:
    info = read_object(write_generated("Laptop", "Laptop-m", 0, tmp_path / "Laptop-m"))
    q = start_qpos(info)
    for part in info.parts:
        j = info.joints.get(part.link)
        if j is None or j.type == "fixed" or j.limit is None:
            continue
        at_end = min(abs(q[j.name] - j.limit[0]), abs(q[j.name] - j.limit[1])) < 1e-9
        assert at_end, (part.cls, q[j.name], j.limit)
        if part.cls == "hinge_lid":  # the screen starts open (its range's far end from closed), keys uncovered
            assert abs(q[j.name]) > 1.0, q[j.name]
    assert any(p.cls == "hinge_lid" for p in info.parts) and PART_BY_NAME["hinge_lid"].id in start_state_mod.OPEN_AT_START


def test_a_door_without_a_handle_starts_ajar(tmp_path: Path) -> None:
    """Generated microwaves: seed 1's door has no handle and starts `AJAR` open from its closed end (its free edge
    can be pinched); seed 0's has a handle and starts closed."""
    for seed, has_handle in ((1, False), (0, True)):
        folder = write_generated("Microwave", f"Microwave-{seed}", seed, tmp_path / f"Microwave-{seed}")
        info = read_object(folder)
        assert any(p.cls == "line_fixed_handle" for p in info.parts) == has_handle
        door = next(p.link for p in info.parts if p.cls == "hinge_door")
        j = info.joints[door]
        lo, hi = j.limit
        q = start_qpos(info)[j.name]
        from_closed = min(abs(q - lo), abs(q - hi))
        assert np.isclose(from_closed, 0.0 if has_handle else start_state_mod.AJAR), (seed, q, j.limit)


def test_the_oracle_turns_a_generated_hinge_handle_in_two_grasps(tmp_path: Path,
                                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    """A bucket's handle, lying on one side at the start, is turned over to the other side: gripped from above
    across its plane up to upright, released, and re-gripped along its legs for the rest of the turn."""
    bucket, _, handle = _generated(tmp_path, "Bucket", "hinge_handle")
    chosen = []  # the last call picks the plan the arm runs

    def spy(arm, candidates):  # noqa: ANN001, ANN202
        p, r = REAL.choose_plan(arm, candidates)
        chosen.append(p)
        return p, r

    ways: list[np.ndarray] = []

    def transit(*args):  # noqa: ANN002, ANN202
        ways.append(REAL.transit(*args))
        return ways[-1]

    r = run_episode(Episode(str(bucket), handle, "manipulate_handle", seed=0),
                    seams=Seams(choose_plan=spy, transit=transit))
    assert r.outcome.success, r.outcome
    p = r.progress
    assert len(p) == r.outcome.steps and p[0] < 0.05 and p[-1] >= 0.9 and judge(p, r.joint) == r.outcome
    names = [s.name for s in chosen[-1].segments]
    assert names.count("close") == 2 and "release" in names  # two grasps
    closes = [s for s in chosen[-1].segments if s.name == "close"]
    assert closes[1].poses[0][2, 2] < -0.9  # the second grasp from above, along the upright legs
    at_release = p[len(ways[0]) + sum(len(s.poses) for s in chosen[-1].segments[:names.index("release")])]
    assert 0.3 < at_release < 0.7  # about half-way (upright) when released


def test_an_object_out_of_reach_is_a_failure_reason(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    far = replace(task_spec("open_drawer"), reach_point=(2.5, 0.0, 0.35))
    monkeypatch.setitem(TASK_SPECS, "open_drawer", far)  # a task whose reach point the arm cannot reach
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert not r.outcome.success and r.outcome.failure == "unreachable" and r.outcome.steps == 0


def test_a_perception_miss_is_a_failure_reason(table: Path) -> None:
    seen = []

    def blind(obs, ep):  # noqa: ANN001, ANN202 - an estimator that finds nothing
        seen.append(obs.depth.shape)
        return None

    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, image_size=64), blind)
    assert seen == [(64, 64)]  # it was shown the observation
    assert r.outcome.failure == "perception miss" and not r.outcome.success and len(r.progress) == 0
    assert r.detail == "" and np.isnan(r.estimate_offset)
    why = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, image_size=64),
                      lambda obs, ep: PerceptionMiss("no slider_drawer among 0 instances"))
    assert why.outcome.failure == "perception miss" and why.detail == "no slider_drawer among 0 instances"


def test_the_estimates_offset_from_the_true_part_is_recorded(table: Path) -> None:
    """An estimator that returns the true box moved 3 cm: the episode records 0.03 m, measured against the part's
    box in the scene, whatever the episode's outcome (here cut at one control step)."""
    exact = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, image_size=64),
                        rule=SuccessRule(max_steps=1))
    assert exact.placement is not None and exact.estimate is not None
    info = read_object(table)
    boxes = start_state_mod.object_boxes(info, start_qpos(info))

    def shifted(obs, ep):  # noqa: ANN001, ANN202 - the true box, 3 cm off along world y
        est = start_state_mod.oracle_estimate(boxes, "link_1", "open_drawer", exact.placement, exact.scale)
        return replace(est, box=replace(est.box, t=est.box.t + [0.0, 0.03, 0.0]))

    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, image_size=64,
                            placement=exact.placement), shifted, rule=SuccessRule(max_steps=1))
    assert r.estimate is not None and r.detail == ""
    assert abs(r.estimate_offset - 0.03) < 1e-9, r.estimate_offset
    assert exact.estimate_offset < 0.03  # the oracle's own estimate: the annotated box, refined by what was seen


def test_a_crash_inside_an_episode_is_that_episodes_failure(table: Path) -> None:
    from pipeline.manipulation.episode_scene import EpisodeScene

    calls = []

    class Failing(EpisodeScene):
        def add_robot(self):  # noqa: ANN202
            calls.append(1)
            super().add_robot()
            raise RuntimeError("PxArticulation: simulated PhysX failure")

    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3), seams=Seams(scene=Failing))
    assert calls == [1] and r.outcome.failure == "simulation error" and not r.outcome.success
    r2 = run_episode(Episode(str(table / "missing"), "link_1", "open_drawer", seed=3))
    assert r2.outcome.failure == "simulation error"  # an unreadable object too: recorded, not raised


def test_the_upright_angle_turns_the_legs_up() -> None:
    from pipeline.manipulation.policies import upright_angle
    from pipeline.manipulation.targets import Box

    lying = Box(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]), np.zeros(3), np.ones(3))  # z = +y
    for axis, expect in (([1.0, 0.0, 0.0], np.pi / 2), ([-1.0, 0.0, 0.0], 3 * np.pi / 2)):
        a = upright_angle(lying, np.array(axis))
        assert np.isclose(a, expect), (axis, a)
        turned = Rotation.from_rotvec(np.array(axis) * a).apply(lying.R[:, 2])
        np.testing.assert_allclose(turned, [0, 0, 1], atol=1e-12)


def test_warm_starts_follow_the_roll_out_path() -> None:
    S = roll_out_mod.ROLL_OUT_STRIDE
    qs = np.stack([np.full(9, v) for v in (0.0, 1.0, 3.0)])
    prev = np.arange(9, dtype=float) / 10
    ws = roll_out_mod.warm_start
    np.testing.assert_allclose(ws([qs], 0, S + 2, prev)[:7], 1.0 + 2 / S * 2.0)  # between poses S and 2S
    np.testing.assert_allclose(ws([qs], 0, 2 * S + 1, prev)[:7], 3.0)  # past the last: the last
    np.testing.assert_allclose(ws([qs], 0, 2 * S + 1, prev)[7:], prev[7:])  # the fingers are not the arm's
    assert ws([qs], 0, 3 * S, prev) is prev and ws([qs], 1, 0, prev) is prev  # beyond the roll-out: the previous


def test_the_arm_runs_on_the_roll_outs_joint_path(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Each control step's IK starts at the roll-out's joint positions for that pose (interpolated), not at the
    previous step's solution: at every `ROLL_OUT_STRIDE`-th pose of the transit exactly the roll-out's."""
    chosen, starts = [], []

    def spy_best(arm, candidates):  # noqa: ANN001, ANN202
        chosen.append(REAL.choose_plan(arm, candidates))
        return chosen[-1]

    def spy_execute(scene, arm, *args, **kw):  # noqa: ANN001, ANN202
        real_ik = arm.ik

        def ik(target, initial=None, **k):  # noqa: ANN001, ANN202
            starts.append(np.array(initial))
            return real_ik(target, initial=initial, **k)

        monkeypatch.setattr(arm, "ik", ik)
        return REAL.execute(scene, arm, *args, **kw)

    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3),
                    seams=Seams(choose_plan=spy_best, execute=spy_execute))
    assert r.outcome.success, r.outcome
    plan, roll = chosen[-1]
    assert plan.segments[0].name == "transit" and len(roll.path[0]) >= 3
    S = roll_out_mod.ROLL_OUT_STRIDE
    for j in range(1, 3):
        np.testing.assert_allclose(starts[j * S][:7], roll.path[0][j][:7], atol=1e-12)


@pytest.mark.parametrize("category, seed, part_class, task", [
    ("Remote", 0, "slider_button", "press_button"), ("Safe", 0, "hinge_door", "open_door"),
    ("Table", DRAWER_TABLE_SEED, "slider_drawer", "open_drawer"), ("Bucket", 0, "hinge_handle", "manipulate_handle")])
def test_an_estimate_2cm_and_10_degrees_off_still_succeeds(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                           category: str, seed: int, part_class: str, task: str
                                                           ) -> None:
    """The oracle's boxes moved by 2 cm and turned by 10° (`--estimate-noise 0.02,10`): the observed points put the
    estimate back on the part and the episode succeeds; without the refinement (too few points, by the threshold)
    and without a second grasp, the same noisy episode fails."""
    import pipeline.manipulation.observed as observed
    from pipeline.manipulation.estimate_noise import EstimateNoise

    folder, _, link = _generated(tmp_path, category, part_class, seed)
    ep = Episode(str(folder), link, task, seed=0, noise=EstimateNoise(0.02, 10.0))
    r = run_episode(ep)
    assert r.outcome.success, r.outcome
    monkeypatch.setattr(observed, "MIN_POINTS", 10**9)
    raw = run_episode(ep, seams=Seams(grasp_retries=()))  # no second grasp either: the refinement alone
    assert not raw.outcome.success and raw.outcome.failure in ("not far enough", "unreachable", "no grasp",
                                                               "arm blocked"), raw.outcome


def test_a_missed_grasp_is_tried_again_nearer(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A bucket handle's box 2 cm and 10° off, unrefined (too few points, by the threshold): the first grasp
    closes on nothing; the hand opens, backs off and grasps 1.5 cm deeper, and the turn succeeds. Without
    retries the same episode ends in "no grasp"."""
    import pipeline.manipulation.observed as observed
    from pipeline.manipulation.estimate_noise import EstimateNoise

    folder, _, link = _generated(tmp_path, "Bucket", "hinge_handle")
    monkeypatch.setattr(observed, "MIN_POINTS", 10**9)
    ep = Episode(str(folder), link, "manipulate_handle", seed=0, noise=EstimateNoise(0.02, 10.0))
    ran: list[tuple[list[str], str]] = []

    def spy(*args, **kw):  # noqa: ANN002, ANN003, ANN202
        ran.append(([s.name for s in args[2].segments], REAL.execute(*args, **kw)))
        return ran[-1][1]

    r = run_episode(ep, seams=Seams(execute=spy))
    assert r.outcome.success, r.outcome
    assert [why for _, why in ran][:1] == ["no grasp"] and ran[-1][1] == "" and len(ran) >= 2
    assert ran[1][0][:3] == ["release", "back off", "transit"]  # opened and backed off, then the new approach
    once = run_episode(ep, seams=Seams(grasp_retries=()))
    assert once.outcome.failure == "no grasp", once.outcome


def test_an_episode_runs_through_the_perception_path(table: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A perception episode in smoke: the observation through SamplePoints' sampling, a (randomly initialised)
    network with every point foreground and every proposal kept, and the pose fit; the boxes reach the target
    choice with their observed points, and the episode ends in a recorded outcome, not a crash."""
    import torch

    import pipeline.manipulation.perception_loop as loop
    from models.perception_net import PerceptionNet
    from pipeline.evaluation.inference import InferenceConfig
    from pipeline.perception.forward import ForwardConfig

    torch.manual_seed(0)
    net = PerceptionNet(16, 4).eval()
    cfg = InferenceConfig(forward=ForwardConfig(voxel_size=0.05, fg_threshold=0.0, radius=0.1),
                          score_threshold=0.0, ransac_iterations=10)
    seen: list[list] = []
    real = loop.choose_target

    def spy(boxes: list, task: str) -> object:
        seen.append(boxes)
        return real(boxes, task)

    monkeypatch.setattr(loop, "choose_target", spy)
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3), loop.network_estimator(net, cfg, 2000))
    assert len(seen) == 1 and len(seen[0]) > 0, "the network's instances reached the target choice"
    assert all(b.points is not None and len(b.points) >= 1 for _, _, b in seen[0])  # each with its points
    assert r.outcome.failure != "simulation error" and r.observation is not None
    if r.estimate is None:
        assert r.outcome.failure == "perception miss" and len(r.progress) == 0


def test_a_drawer_estimated_too_shallow_is_pulled_past_its_estimate(table: Path,
                                                                    monkeypatch: pytest.MonkeyPatch) -> None:
    """The oracle's drawer box at 0.6 of its depth (front face kept): the pull goes on past the estimated depth
    until the drawer's end of travel stops it (`DRAWER_OVERTRAVEL`), so it still opens; without the overtravel the
    same estimate ends the pull at 0.6 of the depth, short of the 0.9-of-travel threshold. The roll-outs check the
    estimated depth only, so the search places the object as for the exact pull."""
    import pipeline.manipulation.policies as policies

    real = episode_mod.oracle_estimate

    def shallow(*args, **kwargs):  # noqa: ANN002, ANN003, ANN202 - the oracle's estimate, its depth cut
        est = real(*args, **kwargs)
        b = est.box
        return replace(est, box=replace(b, size=b.size * [0.6, 1.0, 1.0], t=b.t + b.R[:, 0] * 0.2 * b.size[0]))

    monkeypatch.setattr(episode_mod, "oracle_estimate", shallow)
    r = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3))
    assert r.outcome.success and r.outcome.final_progress > 0.9, r.outcome
    monkeypatch.setattr(policies, "DRAWER_OVERTRAVEL", 0.0)
    short = run_episode(Episode(str(table), "link_1", "open_drawer", seed=3, placement=r.placement))
    assert not short.outcome.success and 0.4 < short.outcome.final_progress < 0.9, short.outcome


def test_the_drawer_overtravel_is_left_out_of_what_the_placement_checks(table: Path,
                                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    """The pull runs 1 + `DRAWER_OVERTRAVEL` times the depth, but the poses the roll-outs and the anchor point
    read (`Segment.checked`) end at the depth, so the placement is the one the exact pull would get."""
    import pipeline.manipulation.policies as policies

    info = read_object(table)
    boxes = episode_mod.object_boxes(info, start_qpos(info))
    est = episode_mod.oracle_estimate(boxes, "link_1", "open_drawer", np.eye(4), 1.0)
    p = policies.open_drawer(est)
    pull = next(s for s in p.segments if s.name == "pull")
    depth = est.box.size[0]
    assert np.isclose(np.linalg.norm(pull.poses[-1][:3, 3] - p.grasp[:3, 3]), depth * 1.5)
    assert abs(np.linalg.norm(pull.checked[-1][:3, 3] - p.grasp[:3, 3]) - depth) < 0.01  # a step at most
    assert len(next(s for s in p.segments if s.name == "hold").checked) == 0  # wherever the pull stopped
    anchor = start_state_mod.anchor_point(boxes, "link_1", "open_drawer", 1.0)[0]
    monkeypatch.setattr(policies, "DRAWER_OVERTRAVEL", 0.0)
    np.testing.assert_allclose(start_state_mod.anchor_point(boxes, "link_1", "open_drawer", 1.0)[0], anchor,
                               atol=0.01)


def test_a_scene_whose_colours_no_one_reads_casts_no_shadows_and_sees_the_same(table: Path) -> None:
    """Depth and segmentation do not depend on shadows (bit for bit), only the colours do; the network estimator
    refuses an observation without them, and `run_episode` turns them on only for a network or the report's frames
    (its oracle episodes go without)."""
    from models.perception_net import PerceptionNet
    from pipeline.evaluation.inference import InferenceConfig
    from pipeline.manipulation.episode_scene import EpisodeScene
    from pipeline.manipulation.perception_loop import world_boxes

    info = read_object(table)
    T = np.eye(4)
    T[0, 3], T[2, 3] = 0.9, 0.4
    pictures, flags = [], []
    for shadows in (True, False):
        scene = EpisodeScene(info, T, 1.0, start_qpos(info), shadows=shadows)
        try:
            pictures.append(scene.observe(np.random.default_rng(4), 96, 35.0))
            flags.append([c.shadow for e in scene.scene.entities for c in e.components if hasattr(c, "shadow")])
        finally:
            scene.close()
    lit, unlit = pictures
    assert len(flags[0]) == 4 and all(flags[0]) and not any(flags[1])  # 3 point lights and the directional one
    np.testing.assert_array_equal(lit.depth, unlit.depth)
    np.testing.assert_array_equal(lit.link_seg, unlit.link_seg)
    assert (lit.link_seg >= 0).any() and not np.array_equal(lit.rgb, unlit.rgb)  # the colours are what differs
    assert lit.shadows and not unlit.shadows
    with pytest.raises(ValueError, match="shadows"):
        world_boxes(unlit, PerceptionNet(16, 5).eval(), InferenceConfig(), 2048, 0)

    seen: list[bool] = []

    class Spy(EpisodeScene):
        def __init__(self, *args, shadows: bool = True, **kw) -> None:  # noqa: ANN002, ANN003
            seen.append(shadows)
            super().__init__(*args, shadows=shadows, **kw)

        def add_robot(self):  # noqa: ANN202 - the episode stops here: the scene's lighting is what is checked
            raise RuntimeError("stop")

    placed = replace(Episode(str(table), "link_1", "open_drawer", seed=3), placement=T)
    run_episode(placed, seams=Seams(scene=Spy))
    run_episode(placed, seams=Seams(scene=Spy), record_every=10)
    run_episode(placed, estimator=lambda obs, ep: PerceptionMiss("none seen"), seams=Seams(scene=Spy))
    assert seen == [False, True, True]

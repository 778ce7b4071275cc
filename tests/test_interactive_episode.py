"""Interactive episodes in the real SAPIEN physics (`pipeline.interaction.interactive_episode`, Where2act's test-time
loop): a policy that pulls a generated drawer's handle where the camera sees it opens the drawer over several
rounds of act, release, re-observe (its first round ranking an action out of reach first: the episode goes on to
the next); a push that presses a button succeeds while the hand holds it; a policy with nothing to act on is a
perception miss; an episode needs the oracle's scene."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.interaction.interactive_episode import run_interactive_episode
from pipeline.interaction.primitives import Action
from pipeline.manipulation.episode import Episode, run_episode
from pipeline.manipulation.episode_scene import Observation
from pipeline.manipulation.observed import link_points
from pipeline.manipulation.start_state import object_boxes, oracle_estimate, start_qpos

DRAWER_TABLE_SEED = 1  # the generated Table whose drawer the oracle opens (tests/test_manipulation_episode.py)


@pytest.fixture(scope="module")
def drawer(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, np.ndarray, float]:
    """The Table's folder and the placement and scale of the oracle's episode on its drawer."""
    folder = write_generated("Table", "Table-i", DRAWER_TABLE_SEED, tmp_path_factory.mktemp("objects") / "Table-i")
    r = run_episode(Episode(str(folder), "link_1", "open_drawer", seed=3))
    assert r.outcome.success and r.placement is not None
    return folder, r.placement, r.scale


def test_a_policy_pulling_the_seen_handle_opens_the_drawer_in_rounds(
        drawer: tuple[Path, np.ndarray, float]) -> None:
    folder, T, scale = drawer
    info = read_object(folder)
    boxes = object_boxes(info, start_qpos(info))
    est = oracle_estimate(boxes, "link_1", "open_drawer", T, scale)
    assert est.handle is not None
    handle = next(lk for lk, (_, b) in boxes.items() if np.allclose(b.transformed(T, scale).t, est.handle.t))
    out = est.box.R[:, 0]  # the pull direction, fixed in the world while the drawer slides
    seen: list[int] = []
    robot_pixels: list[int] = []

    def policy(obs: Observation) -> list[Action] | None:
        """Test-only: reads the segmentation to find the handle; pulls at its front-most observed point (the first
        round ranks a contact two metres beyond it first)."""
        pts = link_points(obs, info.links).get(handle)
        robot_pixels.append(int(((obs.depth > 0) & (obs.link_seg < 0)).sum()))
        seen.append(0 if pts is None else len(pts))
        if pts is None or len(pts) < 5:
            return None
        front = pts[np.argmax(pts @ out)]
        close = est.handle.R[:, int(np.argmin(est.handle.size))]
        pull = Action(front, -out, close - (close @ out) * out, "pull")
        far = Action(front + 2.0 * out, -out, pull.close, "pull")
        return [far, pull] if len(seen) == 1 else [pull]

    res = run_interactive_episode(Episode(str(folder), "link_1", "open_drawer", seed=3, placement=T), policy)
    assert res.outcome.success, (res.outcome, seen)
    assert len(seen) >= 2, "one 8 cm pull does not open the drawer: it took rounds"
    assert robot_pixels[0] == 0 and max(robot_pixels[1:]) > 0  # re-observed with the arm in view
    p = res.progress
    assert p[0] < 0.05 and p[-1] >= 0.9 and res.outcome.steps == len(p)


def test_nothing_to_act_on_is_a_perception_miss(drawer: tuple[Path, np.ndarray, float]) -> None:
    folder, T, _ = drawer
    res = run_interactive_episode(Episode(str(folder), "link_1", "open_drawer", seed=3, placement=T),
                                  lambda obs: None)
    assert not res.outcome.success and res.outcome.failure == "perception miss"


def test_an_interactive_episode_needs_the_oracles_scene(drawer: tuple[Path, np.ndarray, float]) -> None:
    with pytest.raises(ValueError, match="oracle's scene"):
        run_interactive_episode(Episode(str(drawer[0]), "link_1", "open_drawer", seed=3), lambda obs: None)


def test_a_push_that_presses_a_button_succeeds_while_the_hand_holds_it(tmp_path: Path) -> None:
    """A pressed button springs back once the hand lets go: the episode is judged at the end of the push's hold,
    before the release (judged only after it, no round could succeed)."""
    folder = write_generated("Remote", "Remote-i", 0, tmp_path / "Remote-i")
    info = read_object(folder)
    button = next(p.link for p in info.parts if p.cls == "slider_button")
    first = run_episode(Episode(str(folder), button, "press_button", seed=0))
    assert first.outcome.success and first.placement is not None
    b = oracle_estimate(object_boxes(info, start_qpos(info)), button, "press_button", first.placement,
                        first.scale).box
    z = b.R[:, 2]
    press = Action(b.t + z * b.size[2] / 2, -z, b.R[:, int(np.argmax(b.size[:2]))], "push")
    rounds: list[int] = []

    def policy(obs: Observation) -> Action:
        rounds.append(1)
        return press

    res = run_interactive_episode(Episode(str(folder), button, "press_button", seed=0, placement=first.placement),
                                  policy)
    assert res.outcome.success, res.outcome
    assert len(rounds) == 1 and res.progress[-1] >= 0.9  # one press, ended pressed

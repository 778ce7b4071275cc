"""Test-time views of the point heads (`pipeline.perception.forward.averaged_point_heads`, `InferenceConfig.
test_time_views`), on a hand-made cloud with a stub network whose features are its voxels' xyz + rgb. Its offsets
are -xyz (equivariant: every transformed view, turned back, gives the same offsets) and its part logit is 400·x
(not mirror-invariant: the mirrored view cancels it). Each test names the mutation it catches."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from test_forward_path import StubNet
from test_forward_path import _Heads as ForwardPathHeads

from pipeline.evaluation.inference import InferenceConfig, perception_args, predict_view, single_view_batch
from pipeline.perception.forward import TEST_TIME_TRANSFORMS, ForwardConfig, averaged_point_heads, forward

VOXEL = 0.005  # below the lattice spacing over √3: every point is its own voxel in every turned view


class _Heads(ForwardPathHeads):
    """Offsets -xyz, the part logit 400·x, background 0, every other class -20."""

    def forward(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        logits = torch.full((len(f), 10), -20.0)
        logits[:, 0] = 0.0
        logits[:, 1] = 400.0 * f[:, 0]
        return logits, -f[:, :3]


class _Net(StubNet):
    """`test_forward_path`'s stub with this module's point heads."""

    def __init__(self) -> None:
        super().__init__()
        self.heads = _Heads()


def _cloud() -> tuple[np.ndarray, np.ndarray]:
    """(N,3) a 6x6x6 lattice at spacing 0.01 centred off the origin on x (half the points at x > 0), (N,3) grey."""
    axes = [np.arange(6) * 0.01 for _ in range(3)]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    xyz = grid - np.array([0.025, -0.3, -0.2]) + 0.0025
    return xyz, np.full_like(xyz, 0.5)


def test_the_transforms_are_orthogonal_turns_about_the_vertical_axis() -> None:
    assert len(TEST_TIME_TRANSFORMS) == 8
    np.testing.assert_allclose(TEST_TIME_TRANSFORMS[0], np.eye(3))
    for A in TEST_TIME_TRANSFORMS:
        np.testing.assert_allclose(A @ A.T, np.eye(3), atol=1e-12)
        np.testing.assert_allclose(A[1], [0.0, 1.0, 0.0], atol=1e-12)  # y is kept
    assert np.linalg.det(TEST_TIME_TRANSFORMS[1]) == pytest.approx(-1.0)


@pytest.mark.parametrize("views", [2, 3, 6, 8])
def test_each_views_offsets_are_turned_back_before_they_are_averaged(views: int) -> None:
    """Catches: the offsets averaged in their transformed frames (o' instead of o' A): the mirrored pass would
    cancel x, a turned one mix x and z, and the mean would no longer be -xyz."""
    xyz, rgb = _cloud()
    x = single_view_batch(xyz, rgb)
    f, _, offsets = averaged_point_heads(_Net(), x, VOXEL, views)  # type: ignore[arg-type]
    np.testing.assert_allclose(offsets.numpy(), -xyz, atol=1e-5)
    np.testing.assert_allclose(f[:, :3].numpy(), xyz, atol=1e-6)  # the features are the view's own


def test_the_logits_are_the_mean_over_the_views() -> None:
    """Catches: the logits of one view kept (or summed): the mirrored view's logit 400·(-x) must cancel the view's."""
    xyz, rgb = _cloud()
    x = single_view_batch(xyz, rgb)
    _, one, _ = averaged_point_heads(_Net(), x, VOXEL, 1)  # type: ignore[arg-type]
    _, two, _ = averaged_point_heads(_Net(), x, VOXEL, 2)  # type: ignore[arg-type]
    np.testing.assert_allclose(one[:, 1].numpy(), 400 * xyz[:, 0], atol=1e-4)
    np.testing.assert_allclose(two[:, 1].numpy(), 0.0, atol=1e-4)
    np.testing.assert_allclose(two[:, 0].numpy(), 0.0)
    np.testing.assert_allclose(two[:, 2].numpy(), -20.0)  # a mean, not a sum


def test_predict_view_reads_its_test_time_views_and_one_view_is_the_plain_pass() -> None:
    """One view: points at x > 0 are class 1, the others background (p(others) ≈ 1). Two views: the part logit
    cancels, p(others) = p(class 1) = 1/2, so every point is foreground class 1. Catches: `predict_view` not passing
    `test_time_views` on to `forward`."""
    xyz, rgb = _cloud()
    cfg = ForwardConfig(voxel_size=VOXEL, proposal_cell=VOXEL)
    one = predict_view(_Net(), xyz, rgb, InferenceConfig(forward=cfg))  # type: ignore[arg-type]
    two = predict_view(_Net(), xyz, rgb, InferenceConfig(forward=cfg, test_time_views=2))  # type: ignore[arg-type]
    assert set(np.unique(one.sem[xyz[:, 0] > 0.001])) == {1} and set(np.unique(one.sem[xyz[:, 0] < -0.001])) == {0}
    assert set(np.unique(two.sem)) == {1}
    plain = forward(_Net(), single_view_batch(xyz, rgb), cfg, heads=False)  # type: ignore[arg-type]
    np.testing.assert_array_equal(one.sem, plain.sem.numpy())


def test_bad_view_counts_fail_before_any_work() -> None:
    xyz, rgb = _cloud()
    x = single_view_batch(xyz, rgb)
    for views in (0, len(TEST_TIME_TRANSFORMS) + 1):
        with pytest.raises(ValueError, match="test-time views must be 1 to 8"):
            averaged_point_heads(_Net(), x, VOXEL, views)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="pass f or views"):
        forward(_Net(), x, ForwardConfig(voxel_size=VOXEL), f=torch.zeros(len(xyz), 6), views=2)  # type: ignore[arg-type]


def test_the_per_item_functions_get_the_profiles_test_time_views() -> None:
    """`perception_args` (what Evaluate's objects and the episodes are called with) carries the profile's count, and
    the profile cannot ask for more views than there are transforms."""
    from schemas.profile import PROFILES, Profile

    assert perception_args("p", {}, PROFILES["quick"])["test_time_views"] == 6
    assert perception_args("p", {}, PROFILES["paper"])["test_time_views"] == 1
    bound = [m for m in Profile.model_fields["test_time_views"].metadata if hasattr(m, "le")]
    assert [m.le for m in bound] == [len(TEST_TIME_TRANSFORMS)]


def test_evaluations_and_episodes_of_other_test_time_views_are_other_stores(monkeypatch: pytest.MonkeyPatch
                                                                            ) -> None:
    """Evaluate and the episodes read the profile's count, so it is in their fingerprints; training does not read
    it, so a network is not retrained for it. Catches: `test_time_views` left out of their `PROFILE_FIELDS`."""
    from schemas.profile import PROFILES
    from tasks.evaluate import Evaluate
    from tasks.manipulation import ManipulationBenchmark
    from tasks.train_perception import TrainPerception

    tasks = (Evaluate, ManipulationBenchmark, TrainPerception)
    before = {t: t(profile="smoke", method="baseline").fingerprint for t in tasks}
    monkeypatch.setitem(PROFILES, "smoke", PROFILES["smoke"].model_copy(update={"test_time_views": 5}))
    after = {t: t(profile="smoke", method="baseline").fingerprint for t in tasks}
    assert after[Evaluate] != before[Evaluate] and after[ManipulationBenchmark] != before[ManipulationBenchmark]
    assert after[TrainPerception] == before[TrainPerception]
    assert PROFILES["paper"].test_time_views == 1, "paper: the seed's single pass"

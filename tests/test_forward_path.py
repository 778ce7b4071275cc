"""The one forward path (`pipeline.perception.forward`) and inference's instance path (`predict_view`) on hand-made
clouds with a stub network whose logits, offsets, scores and NPCS are fixed by the points' colours, so every
threshold of the path is seen to act. Each test names the mutation it catches.

The stub: a point's colour (r, g, b) sets its ScoreNet score (a proposal scores the mean r of its voxels), its class
(round(10 g)) and its offset (b > 0.5: +0.5 along z, else none); its NPCS is its xyz."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from models.heads import N_PART, PointHeads
from pipeline.evaluation.inference import InferenceConfig, predict_view, single_view_batch
from pipeline.perception.batch_losses import output_losses
from pipeline.perception.forward import Batch, ForwardConfig, foreground, forward, stratified
from pipeline.perception.perception_training import PerceptionConfig, class_iou_rows, validation
from pipeline.perception.view_data import View
from pipeline.perception.voxels import proposal_voxels

VOXEL = 0.005  # below the lattice spacing: every point is its own voxel, so colours never mix


class _Heads(nn.Module):
    log_class_weight: torch.Tensor

    def __init__(self) -> None:
        super().__init__()
        self.register_buffer("log_class_weight", torch.zeros(10))

    def forward(self, f: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        cls = torch.round(f[:, 4] * 10).long()
        logits = torch.nn.functional.one_hot(cls, 10).float() * 20.0
        offsets = torch.zeros(len(f), 3)
        offsets[f[:, 5] > 0.5, 2] = 0.5
        return logits, offsets

    calibrated = PointHeads.calibrated


class _Score(nn.Module):
    def forward(self, idx: torch.Tensor, vfeat: torch.Tensor, n: int) -> torch.Tensor:
        which = idx[:, 0].long()
        mean = torch.zeros(n).index_add_(0, which, vfeat[:, 3]) / torch.bincount(which, minlength=n)
        return torch.logit(mean.clamp(1e-6, 1 - 1e-6))


class _NPCS(nn.Module):
    def forward(self, idx: torch.Tensor, vfeat: torch.Tensor, n: int, inverse: torch.Tensor) -> torch.Tensor:
        return vfeat[inverse][:, None, :3].expand(-1, N_PART, 3).clone()


class StubNet(nn.Module):
    """What `forward` calls of a `PerceptionNet`, with fixed outputs; its features are the voxels' xyz + rgb."""

    levels = 3

    def __init__(self) -> None:
        super().__init__()
        self.heads, self.scorenet, self.npcs = _Heads(), _Score(), _NPCS()

    def voxel_features(self, idx: torch.Tensor, feats: torch.Tensor, grid: int, batch_size: int) -> torch.Tensor:
        return feats


def _cube(corner: tuple[float, float, float], shape: tuple[int, int, int], spacing: float = 0.01) -> np.ndarray:
    """(n,3) a lattice of points (off the voxel boundaries) starting at `corner`."""
    axes = [np.arange(k) * spacing for k in shape]
    grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return grid + np.asarray(corner) + 0.0025


def _scene() -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    """xyz (N,3), rgb (N,3) and the point indices of each blob: A (class 1, score 0.1), B1 and B2 (class 2, 0.05
    apart), C = C1 (40 points, score 0.9) + C2 (60 points, score 0.5, offsets +0.5 z; the shifted set splits C in
    two, and C1 is a proposal at IoU 0.4 with C), and background (class 0)."""
    blobs = {
        "A": (_cube((-0.6, 0.0, 0.0), (4, 4, 4)), (0.1, 0.1, 0.0)),
        "B1": (_cube((0.0, -0.5, 0.0), (4, 4, 4)), (0.8, 0.2, 0.0)),
        "B2": (_cube((0.08, -0.5, 0.0), (4, 4, 4)), (0.8, 0.2, 0.0)),
        "C1": (_cube((0.4, 0.3, 0.0), (2, 4, 5)), (0.9, 0.3, 0.0)),
        "C2": (_cube((0.42, 0.3, 0.0), (3, 4, 5)), (0.5, 0.3, 1.0)),
        "bg": (_cube((-0.3, -0.3, -0.5), (5, 5, 5)), (0.5, 0.0, 0.0)),
    }
    xyz, rgb, index, start = [], [], {}, 0
    for name, (p, colour) in blobs.items():
        xyz.append(p)
        rgb.append(np.tile(colour, (len(p), 1)))
        index[name] = np.arange(start, start + len(p))
        start += len(p)
    index["C"] = np.concatenate([index["C1"], index["C2"]])
    return np.concatenate(xyz).astype(np.float32), np.concatenate(rgb).astype(np.float32), index


def _cfg(**kw: float) -> InferenceConfig:
    fwd = {k: v for k, v in kw.items() if k in ("radius", "fg_threshold")}
    post = {k: v for k, v in kw.items() if k in ("score_threshold", "nms_iou")}
    return InferenceConfig(forward=ForwardConfig(voxel_size=VOXEL, proposal_cell=VOXEL, **fwd), **post)  # type: ignore[arg-type]


def _instances(xyz: np.ndarray, rgb: np.ndarray, cfg: InferenceConfig) -> set[tuple[int, tuple[int, ...]]]:
    pred = predict_view(StubNet(), xyz, rgb, cfg)  # type: ignore[arg-type]
    return {(int(c), tuple(np.flatnonzero(m).tolist())) for c, m in zip(pred.classes, pred.masks, strict=True)}


def test_predict_view_keeps_low_scores_suppresses_overlaps_and_splits_distant_clusters() -> None:
    """Catches: the score threshold raised (0.9 drops A's 0.1), NMS loosened (0.7 keeps C beside C1), the cluster
    radius widened (0.3 merges B1 and B2), a background class clustered."""
    xyz, rgb, ix = _scene()
    expected = {(1, tuple(ix["A"])), (2, tuple(ix["B1"])), (2, tuple(ix["B2"])), (3, tuple(ix["C1"])),
                (3, tuple(ix["C2"]))}
    assert _instances(xyz, rgb, _cfg()) == expected
    assert (3, tuple(ix["C"])) in _instances(xyz, rgb, _cfg(nms_iou=0.7)), "the check sees NMS act"
    assert (1, tuple(ix["A"])) not in _instances(xyz, rgb, _cfg(score_threshold=0.9))
    merged = _instances(xyz, rgb, _cfg(radius=0.3))
    assert (2, tuple(np.concatenate([ix["B1"], ix["B2"]]))) in merged
    pred = predict_view(StubNet(), xyz, rgb, _cfg())  # type: ignore[arg-type]
    assert np.all(pred.sem[ix["bg"]] == 0) and np.all(pred.sem[ix["A"]] == 1)
    np.testing.assert_allclose(pred.npcs[ix["C1"]], xyz[ix["C1"]], atol=1e-6)  # the kept instance's NPCS channel


def test_the_foreground_threshold_decides_which_points_are_clustered() -> None:
    """Catches: the foreground rule skipped (every point takes its argmax class) or its threshold ignored."""
    xyz, rgb, ix = _scene()
    rgb[ix["A"], 1] = 0.0  # A now background by its logits; with fg_threshold 0 every point is foreground
    assert not any(c == 1 for c, _ in _instances(xyz, rgb, _cfg()))
    pred = predict_view(StubNet(), xyz, rgb, _cfg(fg_threshold=0.0))  # type: ignore[arg-type]
    assert np.all(pred.sem[ix["A"]] > 0)


def test_the_foreground_rule_reads_the_calibrated_logits() -> None:
    """A net whose loss weighted `others` by e^-25: its raw logits call every part point foreground, its
    calibrated ones (+25 on `others`) none. Catches: the rule reading the raw logits."""
    xyz, rgb, _ = _scene()
    net = StubNet()
    assert _instances(xyz, rgb, _cfg())
    net.heads.log_class_weight[0] = -25.0
    pred = predict_view(net, xyz, rgb, _cfg())  # type: ignore[arg-type]
    assert len(pred.classes) == 0 and np.all(pred.sem == 0)


def test_the_part_class_follows_the_weighted_logits() -> None:
    """Foreground from the calibrated probabilities, the part class from the weighted logits: a point whose
    weighted logits favour a rare part (class 2) over a frequent one (class 4) keeps the rare class although the
    calibration (log w 3 for class 2, 0 for 4) turns the order. Catches: the class read from the calibrated
    logits, or the foreground score from the raw ones."""
    logits = torch.tensor([[0.0, 0.0, 5.0, 0.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                           [5.0, 0.0, 6.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]])
    log_w = torch.zeros(10)
    log_w[2] = 3.0
    log_w[0] = -3.0
    fg, sem = foreground(logits, logits - log_w, 0.4)
    assert sem.tolist() == [2, 0]
    cal = torch.softmax(logits - log_w, 1)
    assert fg.tolist() == pytest.approx((1 - cal[:, 0]).tolist())
    assert float(torch.softmax(logits, 1)[1, 0]) < 0.6 < float(cal[1, 0]), "the second point: raw says part"


def _labelled(xyz: np.ndarray, rgb: np.ndarray, seed: int) -> Batch:
    """A batch of the view with arbitrary labels (none of them true)."""
    g = torch.Generator().manual_seed(seed)
    n = len(xyz)
    ins = torch.randint(-1, 4, (n,), generator=g)
    return Batch(torch.from_numpy(xyz), torch.from_numpy(rgb), torch.zeros(n, dtype=torch.int64),
                 torch.randint(0, 10, (n,), generator=g), ins, torch.rand(n, 3, generator=g) - 0.5,
                 torch.randint(1, 10, (4,), generator=g))


def test_proposals_follow_the_predictions_not_the_labels() -> None:
    """Catches: training proposals clustered on the ground truth (`sem` / `ins`) instead of the predictions."""
    xyz, rgb, _ = _scene()
    cfg = ForwardConfig(voxel_size=VOXEL)
    net = StubNet()
    plain = forward(net, single_view_batch(xyz, rgb), cfg)  # type: ignore[arg-type]
    assert len(plain.proposals) >= 5
    for seed in (0, 1):
        out = forward(net, _labelled(xyz, rgb, seed), cfg)  # type: ignore[arg-type]
        assert [p.tolist() for p in out.proposals] == [p.tolist() for p in plain.proposals]
        assert out.classes is not None and plain.classes is not None and torch.equal(out.classes, plain.classes)
    # the proposal grid's cell floor (0.02 by default) reaches the heads: C1's 40 points share voxels there
    assert plain.npcs_all is not None and plain.which is not None
    c1 = next(k for k, p in enumerate(plain.proposals) if len(p) == 40)
    assert len(torch.unique(plain.npcs_all[plain.which == c1][:, 0], dim=0)) < 40


def test_the_npcs_head_reads_the_positions_and_scorenet_does_not() -> None:
    """The NPCS head's voxels hold the point features and then each voxel's position in its proposal's box;
    ScoreNet's hold the features alone. Catches: the positions dropped, or given to ScoreNet."""
    xyz, rgb, _ = _scene()
    net = StubNet()
    seen: dict[str, torch.Tensor] = {}
    net.scorenet.register_forward_hook(lambda m, args, out: seen.__setitem__("score", args[1]))
    net.npcs.register_forward_hook(lambda m, args, out: seen.__setitem__("npcs", args[1]))
    out = forward(net, single_view_batch(xyz, rgb), ForwardConfig(voxel_size=VOXEL))  # type: ignore[arg-type]
    assert out.proposals and out.point_index is not None and out.which is not None
    assert seen["score"].shape[1] == out.f.shape[1] and seen["npcs"].shape[1] == out.f.shape[1] + 3
    torch.testing.assert_close(seen["npcs"][:, :-3], seen["score"])
    idx, _, inverse, _ = proposal_voxels(torch.from_numpy(xyz), out.f, out.proposals, min_cell=0.02)
    for k, p in enumerate(out.proposals):
        q = torch.from_numpy(xyz)[p].double()
        lo, hi = q.min(0).values, q.max(0).values
        entries = torch.nonzero(out.which == k)[:, 0]
        v = inverse[entries[0]]
        same = inverse[entries] == v
        expected = ((q - (lo + hi) / 2) / (hi - lo).max())[same].mean(0)
        np.testing.assert_allclose(seen["npcs"][v, -3:].numpy(), expected.numpy(), atol=1e-5)


def test_stratified_keeps_every_class_before_a_second_of_any() -> None:
    """Catches: the largest proposals kept instead (8 doors, no handle)."""
    classes = [4] * 20 + [1] * 3 + [3] * 2
    sizes = [5000 - k for k in range(20)] + [100, 90, 80] + [60, 50]
    kept = stratified(classes, sizes, 8)
    assert len(kept) == 8 and {classes[k] for k in kept} == {1, 3, 4}
    assert {k for k in kept if classes[k] == 3} == {23, 24} and {k for k in kept if classes[k] == 1} == {20, 21, 22}
    assert stratified(classes, sizes, None) == list(range(25)) == stratified(classes, sizes, 25)


def test_a_batch_of_doors_handles_and_buttons_supervises_each_class() -> None:
    """With 8 proposals a batch, ScoreNet and the NPCS head get proposals of every class present: 12 large door
    blobs beside two handles and two buttons. Catches: proposals chosen by size."""
    parts = []
    for k in range(12):
        parts.append((_cube((-0.9 + 0.15 * k, 0.5, 0.0), (8, 8, 2)), 4))
    for k in range(2):
        parts.append((_cube((-0.8 + 0.3 * k, -0.5, 0.0), (5, 2, 2)), 1))
        parts.append((_cube((0.3 + 0.3 * k, -0.5, 0.0), (3, 3, 1)), 3))
    xyz = np.concatenate([p for p, _ in parts]).astype(np.float32)
    rgb = np.concatenate([np.tile((0.9, c / 10, 0.0), (len(p), 1)) for p, c in parts]).astype(np.float32)
    n = len(xyz)
    ins = np.concatenate([np.full(len(p), i) for i, (p, _) in enumerate(parts)])
    batch = Batch(torch.from_numpy(xyz), torch.from_numpy(rgb), torch.zeros(n, dtype=torch.int64),
                  torch.from_numpy(np.concatenate([np.full(len(p), c) for p, c in parts])), torch.from_numpy(ins),
                  torch.from_numpy(xyz - xyz.mean(0)), torch.tensor([c for _, c in parts]))
    out = forward(StubNet(), batch, ForwardConfig(voxel_size=VOXEL, max_proposals=8))  # type: ignore[arg-type]
    assert out.classes is not None and len(out.proposals) == 8
    assert set(out.classes.tolist()) == {1, 3, 4}
    terms = output_losses(out, batch)
    assert float(terms["npcs"]) > 0 and float(terms["score"]) > 0


def test_a_small_proposal_keeps_its_neighbours_on_the_floored_grid() -> None:
    """A ~100-point handle (4 x 1.5 x 1 cm in unit-ball units of a 0.5 m object: 0.16 x 0.06 x 0.04) on the 50^3
    proposal grid: with the 0.02 floor at least 90 % of its voxels have a 3x3x3 neighbour; stretched to the grid
    (no floor), few do. Catches: the floor dropped."""
    rng = np.random.default_rng(0)
    xyz = torch.from_numpy(rng.uniform(0, 1, (100, 3)) * np.array([0.16, 0.06, 0.04]))
    feats = torch.zeros(100, 4)

    def with_neighbour(min_cell: float) -> float:
        idx, _, _, _ = proposal_voxels(xyz, feats, [torch.arange(100)], 50, min_cell=min_cell)
        cells = idx[:, 1:].long()
        d = (cells[:, None, :] - cells[None, :, :]).abs().max(-1).values
        return float(((d <= 1).sum(1) > 1).float().mean())

    assert with_neighbour(0.02) >= 0.9
    assert with_neighbour(0.0) < 0.5


@pytest.mark.parametrize("power", [0.5, 1.0])
def test_calibrated_foreground_undoes_the_class_weighting(power: float) -> None:
    """A semantic head trained with class-weighted cross-entropy on a constant feature where 80 % of the points
    are `others` and 20 % a part: its raw p(others) is deflated towards the weights, the calibrated one is 0.8
    again. Catches: the foreground rule reading the raw (weighted) probabilities."""
    from models.heads import PointHeads
    from pipeline.perception.class_balance import class_weights, floored_frequencies

    labels = torch.cat([torch.zeros(800, dtype=torch.int64), torch.full((200,), 3)])
    prior = floored_frequencies(np.bincount(labels.numpy(), minlength=10).astype(np.float64))
    weight = torch.from_numpy(class_weights(prior, power)).float()
    torch.manual_seed(0)
    heads = PointHeads(4)
    heads.set_class_weight(weight)
    opt = torch.optim.Adam(heads.semantic.parameters(), lr=0.1)
    f = torch.ones(1000, 4)
    for _ in range(200):
        loss = torch.nn.functional.cross_entropy(heads.semantic(f), labels, weight=weight)
        opt.zero_grad()
        loss.backward()
        opt.step()
    with torch.no_grad():
        logits = heads.semantic(f[:1])
        raw = float(torch.softmax(logits, 1)[0, 0])
        calibrated = float(torch.softmax(heads.calibrated(logits), 1)[0, 0])
    assert calibrated == pytest.approx(0.8, abs=0.02)
    assert raw < 0.7, "the weighting deflates p(others) (else this test shows nothing)"


def test_the_profile_threshold_trains_is_stored_and_is_read_back_by_inference(monkeypatch: pytest.MonkeyPatch,
                                                                             tmp_path) -> None:
    """A profile's `fg_threshold` is the forward path's in training (its config, its fingerprint) and is what the
    perception store's meta hands back to inference (`perception_network`), so Evaluate and the episodes apply the
    rule the network trained with. Catches: the field left out of `TrainPerception.config()` or its
    `PROFILE_FIELDS`, or `network_spec` / `perception_network` dropping it."""
    import zarr

    from models.perception_net import PerceptionNet
    from pipeline.perception.stored_weights import network_spec, perception_network, weight_arrays
    from schemas.profile import PROFILES
    from tasks.train_perception import TrainPerception

    quick = PROFILES["quick"]
    assert quick.fg_threshold != ForwardConfig().fg_threshold, "quick's threshold is not the seed's default"
    assert TrainPerception(profile="quick").config().forward.fg_threshold == quick.fg_threshold
    assert PROFILES["paper"].fg_threshold == 0.4 and PROFILES["smoke"].fg_threshold == 0.4, "the seed's 0.4"
    before = TrainPerception(profile="quick").fingerprint
    monkeypatch.setitem(PROFILES, "quick", quick.model_copy(update={"fg_threshold": 0.25}))
    task = TrainPerception(profile="quick")
    assert task.fingerprint != before, "a network trained at another threshold is another store"
    cfg = task.config().forward
    assert cfg.fg_threshold == 0.25
    net = PerceptionNet(8, 3)
    group = zarr.open_group(str(tmp_path / "p.zarr"), mode="w")
    for name, arr in weight_arrays({"net": net}).items():
        group.create_array(name, data=arr)
    _, read_back = perception_network(group, network_spec(net, cfg))
    assert read_back.fg_threshold == 0.25 and read_back.max_proposals is None


class _OneView:
    """`validation`'s view source: the same hand-made view for every row."""

    def __init__(self, view: View) -> None:
        self._view = view

    def view(self, v: int, source: int = 0, with_crop: bool = False) -> View:
        return self._view


def test_validation_reports_the_iou_of_each_class() -> None:
    """Validation's per-class IoU (`val_iou_<c>`, the store's `val_class_iou`) is that of the labels the forward
    path gives, class by class: three part classes at IoU 1, 0.6 and 2/3, the absent ones NaN, and their mean with
    the others' IoU is `val_miou`. Mutations caught: the classes keyed one off, an absent class given 0, the
    IoU read from the ground truth's own labels."""
    groups = [  # (predicted class, ground-truth class, points)
        (1, 1, 10), (2, 2, 6), (0, 2, 4), (4, 4, 10), (4, 0, 5), (0, 0, 15)]
    xyz, rgb, sem = [], [], []
    for k, (pred, gt, n) in enumerate(groups):
        xyz.append(_cube((0.2 * k - 0.6, 0.0, 0.0), (n, 1, 1)))
        rgb.append(np.tile((0.5, pred / 10, 0.0), (n, 1)))
        sem.append(np.full(n, gt, np.int64))
    p, n = np.concatenate(xyz).astype(np.float32), sum(g[2] for g in groups)
    view = View(0, p, np.concatenate(rgb).astype(np.float32), np.concatenate(sem), np.full(n, -1, np.int64),
                np.zeros((n, 3), np.float32), np.zeros(0, np.int64), np.zeros((n, 2)), np.zeros((n, 2)), None)
    cfg = PerceptionConfig(warmup_epochs=5, forward=ForwardConfig(voxel_size=VOXEL, proposal_cell=VOXEL))
    out = validation(_OneView(view), np.array([0]), StubNet(), cfg, epoch=0)  # type: ignore[arg-type]
    iou = [out[f"val_iou_{c}"] for c in range(10)]
    np.testing.assert_allclose(iou[:5], [15 / 24, 1.0, 0.6, np.nan, 10 / 15])
    assert np.isnan(iou[5:]).all(), "classes the views do not hold are NaN, not 0"
    assert out["val_miou"] == pytest.approx(float(np.nanmean(iou)))
    rows = class_iou_rows({f"val_iou_{c}": [iou[c], 0.5] for c in range(10)})
    assert np.array_equal(np.asarray(rows)[0], np.asarray(iou), equal_nan=True) and rows[1] == [0.5] * 10

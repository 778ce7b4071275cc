"""The epoch loop (`pipeline.perception.fit`): early stopping keeps the best epoch's weights, a checkpoint resumes
after its last epoch without re-running it; and the metrics and view helpers training relies on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from pipeline.perception.fit import fit
from pipeline.perception.metrics import confusion, majority_miou, mean_iou
from pipeline.perception.view_data import crop_image, generated_rows, square_box, validation_objects
from pipeline.perception.voxels import crop_pixels


class Scripted:
    """A module whose weight is set to the epoch number by `train_epoch`, validated by a scripted loss."""

    def __init__(self, val_losses: list[float]) -> None:
        self.net = torch.nn.Linear(1, 1)
        self.opt = torch.optim.Adam(self.net.parameters())
        self.val_losses, self.trained = val_losses, []

    def train_epoch(self, epoch: int) -> dict[str, float]:
        self.trained.append(epoch)
        with torch.no_grad():
            self.net.weight.fill_(float(epoch))
        return {"train_loss": 1.0 / (epoch + 1)}

    def validate(self, epoch: int) -> dict[str, float]:
        return {"val_loss": self.val_losses[epoch]}

    def fit(self, epochs: int, patience: int, checkpoint: Path | None, track_from: int = 0):  # type: ignore[no-untyped-def]
        return fit({"net": self.net}, self.opt, self.train_epoch, self.validate, epochs, patience, checkpoint,
                   track_from)


def test_early_stopping_keeps_the_best_epoch() -> None:
    s = Scripted([3.0, 2.0, 2.5, 2.6, 2.7, 1.0])
    r = s.fit(epochs=6, patience=3, checkpoint=None)
    assert s.trained == [0, 1, 2, 3, 4], "stops after 3 epochs without a better validation loss"
    assert r.stopped_early and r.best_epoch == 1 and r.epochs_run == 5
    assert float(r.best_state["net"]["weight"]) == 1.0, "the best epoch's weights, not the last"
    assert r.curves["val_loss"] == [3.0, 2.0, 2.5, 2.6, 2.7]


def test_tracking_starts_after_the_warm_up() -> None:
    s = Scripted([0.1, 0.2, 2.0, 1.5, 1.7])
    r = s.fit(epochs=5, patience=5, checkpoint=None, track_from=2)
    assert r.best_epoch == 3, "epochs before track_from (fewer loss terms) never count as best"


def test_a_checkpoint_resumes_after_its_last_epoch(tmp_path: Path) -> None:
    ck = tmp_path / "work" / "checkpoint.pt"
    first = Scripted([5.0, 4.0, 3.0, 2.0])
    first.fit(epochs=2, patience=5, checkpoint=ck)
    assert ck.is_file() and torch.load(ck, weights_only=False)["epoch"] == 2
    second = Scripted([5.0, 4.0, 3.0, 2.0])
    r = second.fit(epochs=4, patience=5, checkpoint=ck)
    assert second.trained == [2, 3], "finished epochs come from the checkpoint, not from training again"
    assert r.resumed_epochs == 2 and r.curves["epoch"] == [0.0, 1.0, 2.0, 3.0] and r.best_epoch == 3
    assert not list(ck.parent.glob("*.tmp-*")), "the checkpoint is written through a temporary and renamed"


def test_bad_arguments_fail_before_any_epoch() -> None:
    s = Scripted([1.0])
    with pytest.raises(ValueError, match="at least 1"):
        s.fit(epochs=0, patience=1, checkpoint=None)
    assert s.trained == []


def test_miou_on_hand_made_labels() -> None:
    gt = np.array([0, 0, 0, 0, 1, 1, 2, 2])
    pred = np.array([0, 0, 0, 1, 1, 1, 0, 2])
    conf = confusion(pred, gt, 3)
    # class 0: TP 3, FP 1 (a 2 predicted 0), FN 1 -> 3/5; class 1: TP 2, FP 1 -> 2/3; class 2: TP 1, FN 1 -> 1/2
    assert mean_iou(conf) == pytest.approx((3 / 5 + 2 / 3 + 1 / 2) / 3)
    assert majority_miou(gt, 3) == pytest.approx((4 / 8) / 3), "predicting class 0 everywhere"
    assert mean_iou(confusion(gt, gt, 10)) == 1.0, "classes absent from the ground truth are left out"


def test_validation_objects_depend_on_the_seed_and_ids_only() -> None:
    ids = [f"Obj-{i:03d}" for i in range(40)]
    a = validation_objects(ids, 0.1, seed=0)
    assert len(a) == 4 and set(a) <= set(ids)
    assert validation_objects(list(reversed(ids)), 0.1, seed=0) == a, "independent of the order"
    assert validation_objects(ids, 0.1, seed=1) != a
    assert validation_objects(ids[:1], 0.5, 0) == [] and validation_objects(ids, 0.0, 0) == []


def test_validation_objects_cover_the_part_classes_rarest_first() -> None:
    """40 objects with buttons (3); drawers (5) on 4 of them, lids (6) on 3, knobs (8) on 2: the 4 held out cover
    drawers and lids (each still on training objects), not knobs (too few to spare one); drawn by the hash alone
    none of them would hold a drawer or a lid. With room for one object, it covers the rarest class it can (lids)."""
    ids = [f"Obj-{i:03d}" for i in range(40)]
    plain = validation_objects(ids, 0.1, seed=0)
    rest = [o for o in ids if o not in plain]
    classes = {o: {3} for o in ids}
    for o in rest[:4]:
        classes[o].add(5)
    for o in rest[4:7]:
        classes[o].add(6)
    for o in rest[7:9]:
        classes[o].add(8)
    chosen = validation_objects(ids, 0.1, 0, classes)
    held = set().union(*(classes[o] for o in chosen))
    assert len(chosen) == 4 and {5, 6} <= held and 8 not in held
    assert set(plain) - set(chosen), "the covering objects replace some of the hash's picks"
    assert validation_objects(list(reversed(ids)), 0.1, 0, {o: classes[o] for o in reversed(ids)}) == chosen
    one = validation_objects(ids, 0.025, 0, classes)
    assert len(one) == 1 and 6 in classes[one[0]], "rarest sought class first"


def test_generated_rows_skip_the_objects_generation_skipped() -> None:
    view_object = np.array([0, 0, 1, 1, 2])
    ids = np.array(["a", "b", "c"])
    assert generated_rows(view_object, ids, [], 5).tolist() == [0, 1, 2, 3, 4]
    assert generated_rows(view_object, ids, ["b"], 3).tolist() == [0, 1, -1, -1, 2]
    with pytest.raises(ValueError, match="do not belong together"):
        generated_rows(view_object, ids, [], 4)


def test_the_crop_holds_each_point_at_its_pixel() -> None:
    """A point's grid pixel on the 112x112 map is where its image pixel lands in the 224x224 crop (per-point loop
    over a crop of a marked image), also for a crop reaching past the image border."""
    rng = np.random.default_rng(0)
    for _ in range(3):
        image = np.zeros((120, 100, 3), np.uint8)
        pixel = np.stack([rng.integers(0, 120, 30), rng.integers(0, 100, 30)], 1)
        top, left, side = square_box(pixel)
        grid = crop_pixels(torch.from_numpy(pixel), top, left, side, 112).numpy()
        for (r, c), (gr, gc) in zip(pixel, grid, strict=True):
            marked = image.copy()
            marked[r, c] = 255
            crop = crop_image(marked, top, left, side, 224)[0].numpy()
            # the 2x2 block of crop pixels that feature pixel (gr, gc) covers holds the brightest response
            peak = np.unravel_index(np.argmax(crop), crop.shape)
            assert (peak[0] // 2, peak[1] // 2) in {(gr + a, gc + b) for a in (-1, 0, 1) for b in (-1, 0, 1)}
            assert abs(peak[0] / 2 - (gr + 0.5)) <= 1.0 and abs(peak[1] / 2 - (gc + 0.5)) <= 1.0

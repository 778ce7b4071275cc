"""The training stages on the smoke profile: what their stores hold, which views they read, and a training run killed
mid-way (SIGKILL) resuming from its checkpoint to the weights of an uninterrupted run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import luigi
import numpy as np
import pytest
import sim_remote_fs
import torch
from shared_fixtures import copy_root
from store_helpers import kill_luigi_when

import stores
from models.encoder2d import Encoder2D
from models.perception_net import PerceptionNet
from pipeline.perception.view_data import ViewReader
from tasks import TrainPerception
from tasks.training_stage import FIGURE, read_weights, view_arrays


def build(task: luigi.Task) -> bool:
    return bool(luigi.build([task], local_scheduler=True, log_level="WARNING"))


def test_teacher_and_disco_stores(smoke_data: Path, tmp_path: Path) -> None:
    """The teacher, then the distilled network reading it, on a non-local root (`simremote://`, holding a copy of
    the smoke data half): both stores are written in place and read back by URL (the baseline's whole DAG on such
    a root: test_stage_dag.test_run_benchmark_cli)."""
    sim_remote_fs.register()
    local = copy_root(smoke_data, tmp_path / "r")
    root = stores.store_root(f"simremote://{local}")
    task = TrainPerception(profile="smoke", store_root=str(root), method="disco")
    assert set(task.upstream()) == {"points", "annotate", "render", "generated", "teacher"}
    assert build(task)
    t, p = stores.open("teacher", root=root), stores.open("perception", root=root)
    for s in (t, p):
        for name in ("epoch", "train_loss", "val_loss", "val_miou"):
            assert s.read(name).shape == (s.stage_meta["epochs_run"],), name
        assert (s.path / FIGURE).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert p.stage_meta["teacher"] == t.fingerprint and p.stage_meta["method"] == "disco"
    assert np.all(p.read("distill")[:] > 0), "the distillation term was trained"
    # the optimised loss is the task terms plus w x the distillation term, epoch by epoch (means of per-step sums)
    terms = sum(np.asarray(p.read(t)[:], np.float64) for t in ("sem", "offset_l1", "offset_dir", "score", "npcs"))
    np.testing.assert_allclose(p.read("train_loss")[:], terms + p.stage_meta["distill_weight"] * p.read("distill")[:],
                               rtol=1e-4, atol=1e-5)
    assert np.all(p.read("npcs")[: task.prof.warmup_epochs] == 0), "the NPCS head waits for its warm-up"
    class_iou = p.read("val_class_iou")[:]  # per epoch the IoU of each class, whose mean is the epoch's mIoU
    assert class_iou.shape == (p.stage_meta["epochs_run"], 10) and np.isfinite(class_iou[:, 0]).all()
    np.testing.assert_allclose(np.nanmean(class_iou, 1), p.read("val_miou")[:])
    # the stored weights are the network: loaded into fresh modules they reproduce themselves
    net = PerceptionNet(16, int(p.stage_meta["levels"]))
    net.load_state_dict(read_weights(p, "net"))
    assert p.stage_meta["levels"] == task.prof.unet_levels
    assert p.stage_meta["forward"]["proposal_cell"] == task.prof.proposal_cell
    teacher = Encoder2D(width=int(t.stage_meta["width"]))
    teacher.load_state_dict(read_weights(t, "teacher"))
    assert {"domain", "semantic"} <= {k.split("/")[1] for k, _ in p.arrays() if k.startswith("weights/")}
    assert str(p.path).startswith("simremote://")
    assert not list((local / "perception").glob("*.work")), "the work area goes once the store is committed"
    assert not list(local.rglob("*.lock")), "the lease locks go with their runs"


def test_training_reads_train_objects_only(smoke_data: Path) -> None:
    """Training and validation views come from `train` objects only, split by object, the same for every method;
    the ablation without distillation does not need the teacher."""
    base = TrainPerception(profile="smoke", store_root=str(smoke_data), method="baseline")
    ablation = TrainPerception(profile="smoke", store_root=str(smoke_data), method="disco", distill_weight=0.0)
    assert set(base.upstream()) == {"points", "annotate", "render"}
    assert set(ablation.upstream()) == {"points", "annotate", "render", "generated"}
    assert base.fingerprint == TrainPerception(profile="smoke", store_root=str(smoke_data), method="baseline",
                                               distill_weight=0.5).fingerprint, "baseline ignores the weight"
    inputs = {n: stores.open(n, root=smoke_data) for n in ("points", "annotate", "render")}
    _, sel_b = base.views(inputs)
    _, sel_a = ablation.views(inputs)
    assert np.array_equal(sel_b.train, sel_a.train) and np.array_equal(sel_b.val, sel_a.val)
    assert sel_b.val_objects == sel_a.val_objects
    r, view_object = inputs["render"], inputs["points"].read("view_object")
    split, ids = r.read("split"), r.read("object_id")
    used = np.concatenate([sel_b.train, sel_b.val])
    assert set(split[view_object[used]]) == {"train"}
    assert set(ids[view_object[sel_b.val]]) == set(sel_b.val_objects)
    assert not set(ids[view_object[sel_b.train]]) & set(sel_b.val_objects), "split by object"
    assert inputs["annotate"].read("view_has_part")[used].all()


def test_disco_views_take_generated_colours(smoke_data: Path) -> None:
    inputs = {n: stores.open(n, root=smoke_data) for n in ("points", "annotate", "render", "generated")}
    reader = ViewReader(view_arrays(inputs))
    assert reader.n_sources == 2
    a, b = reader.view(0, 0, with_crop=True), reader.view(0, 1, with_crop=True)
    assert np.array_equal(a.xyz, b.xyz) and np.array_equal(a.sem, b.sem), "same points, same labels"
    assert not np.array_equal(a.rgb, b.rgb), "another appearance"
    assert np.allclose(a.rgb, inputs["points"]["rgb"][0] / 255.0), "source 0 is the render's colours"
    assert a.crop is not None and a.crop.shape == (3, 224, 224)


def test_a_reader_keeps_the_views_it_read_and_training_learns_the_same(smoke_data: Path) -> None:
    """Every epoch reads every view: a reader reads each (view, colour source) from the stores once and gives it
    from memory after, the same values as a read afresh; with no memory for it (cache_mb 0) every read goes to
    the stores; two epochs of training (6 views, the point heads) give the same curves and weights either way."""
    from pipeline.perception.perception_training import train_perception

    inputs = {n: stores.open(n, root=smoke_data) for n in ("points", "annotate", "render", "generated")}
    kept, fresh = ViewReader(view_arrays(inputs)), ViewReader(view_arrays(inputs), cache_mb=0)
    first = kept.view(1, 1)
    assert kept.view(1, 1) is first and kept.reads == 1  # from memory the second time
    again = fresh.read_view(1, 1)
    for name in ("xyz", "rgb", "sem", "ins", "npcs", "ins_class", "grid3", "grid2"):
        np.testing.assert_array_equal(getattr(first, name), getattr(again, name))
    assert kept.view(1, 1, with_crop=True).crop is not None and kept.reads == 2  # a crop is read, never kept
    fresh.view(1, 1), fresh.view(1, 1)
    assert fresh.reads == 3
    base = TrainPerception(profile="smoke", store_root=str(smoke_data), method="baseline")
    _, every = base.views(inputs)
    selection = replace(every, train=every.train[:6])
    runs, threads = [], torch.get_num_threads()
    torch.set_num_threads(1)  # as the stage trains (`use_training_threads`)
    try:
        for reader in (ViewReader(view_arrays(inputs)), ViewReader(view_arrays(inputs), cache_mb=0)):
            result, modules = train_perception(reader, selection, replace(base.config(), epochs=2, warmup_epochs=2),
                                               None, progress=False)
            runs.append((result.curves, modules["net"].state_dict(), reader.reads))
    finally:
        torch.set_num_threads(threads)
    (curves_a, state_a, reads_a), (curves_b, state_b, reads_b) = runs
    assert curves_a.keys() == curves_b.keys()  # the same curves to the bit (NaN: a class validation does not hold)
    assert all(np.array_equal(curves_a[k], curves_b[k], equal_nan=True) for k in curves_a if k != "seconds")
    assert all(torch.equal(state_a[k], state_b[k]) for k in state_a)
    assert len(selection.val) and reads_a == len(selection.train) + len(selection.val)  # each view once
    assert reads_b >= 2 * reads_a  # without the memory, every view every epoch


def test_the_kept_weights_are_the_moving_average_from_the_first_tracked_epoch(smoke_data: Path,
                                                                              monkeypatch: pytest.MonkeyPatch) -> None:
    """`weight_average` d: the training itself is unchanged (the same training losses as a run without it); the
    kept network is a ← d·a + (1 − d)·w over the optimisation steps of the tracked epochs, started as a copy at the
    first of them (recomputed here from the network's state after every step); validation of the tracked epochs
    reads the average (the kept network's validation loss is the curve's)."""
    from pipeline.perception import perception_training as pt
    from pipeline.perception.class_balance import class_prior, weight_tensor

    inputs = {n: stores.open(n, root=smoke_data) for n in ("points", "annotate", "render")}
    base = TrainPerception(profile="smoke", store_root=str(smoke_data), method="baseline")
    reader, every = base.views(inputs)
    selection = replace(every, train=every.train[:6])
    cfg = replace(base.config(), epochs=2, warmup_epochs=1, batch_size=2, weight_average=0.6)
    built: dict[str, torch.nn.Module] = {}
    real_build = pt.build_modules

    def build_and_keep(c: pt.PerceptionConfig, teacher_dim: int = 512) -> dict[str, torch.nn.Module]:
        built.clear()
        built.update(real_build(c, teacher_dim))
        return dict(built)

    states: list[dict[str, torch.Tensor]] = []

    class Recorded(torch.optim.Adam):
        def step(self, closure=None):  # type: ignore[no-untyped-def, override]
            out = super().step(closure)
            states.append({k: v.detach().clone() for k, v in built["net"].state_dict().items()})
            return out

    monkeypatch.setattr(pt, "build_modules", build_and_keep)
    monkeypatch.setattr(torch.optim, "Adam", Recorded)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        plain, _ = pt.train_perception(reader, selection, replace(cfg, weight_average=0.0), None, progress=False)
        states.clear()
        averaged, modules = pt.train_perception(reader, selection, cfg, None, progress=False)
        kept = modules["net"]
        assert isinstance(kept, PerceptionNet) and set(modules) == {"net"}
        class_weight = weight_tensor(class_prior(reader, selection.train), cfg.class_weight_power, "cpu")
        with torch.no_grad():
            again = pt.validation(reader, selection.val, kept.eval(), cfg, 1, "cpu", class_weight)
    finally:
        torch.set_num_threads(threads)
    assert averaged.curves["train_loss"] == plain.curves["train_loss"], "averaging changes no training step"
    assert averaged.curves["val_loss"][0] == plain.curves["val_loss"][0], "epoch 0 is before the tracked epochs"
    per_epoch = len(states) // 2
    assert per_epoch == 3 and averaged.best_epoch == 1
    expected = {k: v.clone() for k, v in states[per_epoch].items()}  # a copy at the first tracked step
    for state in states[per_epoch + 1:]:
        for k, v in state.items():
            expected[k] = 0.6 * expected[k] + 0.4 * v if v.is_floating_point() else v.clone()
    got = kept.state_dict()
    assert all(torch.allclose(got[k].double(), expected[k].double(), rtol=1e-5, atol=1e-7) for k in expected)
    assert not all(torch.equal(got[k], states[-1][k]) for k in expected), "not the last step's weights"
    assert again["val_loss"] == pytest.approx(averaged.curves["val_loss"][1], rel=1e-6)
    assert averaged.curves["val_loss"][1] != plain.curves["val_loss"][1]


def _checkpoint_epoch(work: Path) -> int:
    ck = list(work.glob("*.work/checkpoint.pt"))
    return int(torch.load(ck[0], weights_only=False)["epoch"]) if ck else 0


def _luigi_run(args: list[str], env: dict[str, str]) -> dict[str, object]:
    """Run `luigi --module tasks ARGS` to the end; returns the stage's JSON log line."""
    r = subprocess.run([str(Path(sys.executable).parent / "luigi"), "--module", "tasks", *args, "--no-lock"],
                       cwd=Path(__file__).resolve().parent.parent, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if '"stage": "perception"' in ln]
    assert lines, r.stderr[-3000:]
    return dict(json.loads(lines[-1][lines[-1].index("{"):]))


def test_killed_training_resumes_to_the_same_weights(smoke_data: Path, tmp_path: Path) -> None:
    """Every run in a process of its own with the same thread count (CPU float sums depend on it; see
    docs/conventions.md §10)."""
    clean_root, killed_root = copy_root(smoke_data, tmp_path / "clean"), copy_root(smoke_data, tmp_path / "killed")
    env = dict(os.environ, DISCO_NO_LOG_FILE="1", OMP_NUM_THREADS="2")
    killed_env = dict(env, DISCO_STORE_ROOT=str(killed_root))
    kill_luigi_when(["TrainPerception", "--profile", "smoke"], killed_env,
                    lambda: _checkpoint_epoch(killed_root / "perception") >= 1, 300, "training wrote no checkpoint")
    kept = _checkpoint_epoch(killed_root / "perception")
    epochs = TrainPerception(profile="smoke").prof.epochs
    assert 1 <= kept < epochs, "killed mid-way"
    assert not list((killed_root / "perception").glob("*.zarr"))
    resumed = _luigi_run(["TrainPerception", "--profile", "smoke"], killed_env)
    assert (resumed["reused"], resumed["computed"]) == (kept, epochs - kept), "epochs before the kill are not re-run"
    clean = _luigi_run(["TrainPerception", "--profile", "smoke"], dict(env, DISCO_STORE_ROOT=str(clean_root)))
    assert clean["computed"] == epochs and clean["fingerprint"] == resumed["fingerprint"]
    a, b = stores.open("perception", root=killed_root), stores.open("perception", root=clean_root)
    wa, wb = read_weights(a, "net"), read_weights(b, "net")
    assert wa.keys() == wb.keys()
    assert all(torch.equal(wa[k], wb[k]) for k in wa), "the resumed run ends at the uninterrupted run's weights"
    assert np.array_equal(a.read("train_loss"), b.read("train_loss"))

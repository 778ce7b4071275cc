"""A two-stage toy DAG on real stores: caching, invalidation, resumption, skipping, the Luigi command line."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import luigi
import numpy as np
import pytest
import sim_remote_fs
import toy_stages
from toy_stages import RUNS, ToyA, ToyB

import stores
from pipeline.manipulation.success import FAILURES
from tasks.base import CodeChangedError
from tasks.code_deps import forget_code_snapshots

REPO = Path(__file__).resolve().parent.parent


@pytest.fixture()
def toy(tmp_path: Path, store_root: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    src = tmp_path / "src"
    src.mkdir()
    (src / "a_src.py").write_text("A = 1\n")
    (src / "b_src.py").write_text("B = 1\n")
    monkeypatch.setattr(ToyA, "CODE_BASE", src)
    monkeypatch.setattr(ToyB, "CODE_BASE", src)
    RUNS.update(toy_a=0, toy_b=0)
    return src


def _build() -> None:
    assert luigi.build([ToyB()], local_scheduler=True, log_level="WARNING")


def test_dag_caching_and_invalidation(toy: Path, store_root: Path) -> None:
    _build()
    assert RUNS == {"toy_a": 1, "toy_b": 1}
    b = stores.open("toy_b")
    np.testing.assert_array_equal(b.read("double"), 2 * (np.array([0, 1, 4, 16]) + 10))
    a = stores.open("toy_a")
    assert [s.key for s in a.meta.skipped] == ["obj3"] and a.meta.skipped[0].reason == "object 3 is bad input"
    assert a.meta.n_objects == 4
    assert b.meta.upstream == {"toy_a": a.fingerprint}
    assert a.meta.params == {"n": 5, "profile.n_points": 512, "seed": 0}

    _build()  # second run: no-op
    assert RUNS == {"toy_a": 1, "toy_b": 1}

    (toy / "a_src.py").write_text("A = 2  # upstream edit\n")
    _build()  # this process still runs the code it imported: its fingerprints stay; nothing is rebuilt
    assert RUNS == {"toy_a": 1, "toy_b": 1}
    forget_code_snapshots()  # as a new process would
    _build()
    assert RUNS == {"toy_a": 2, "toy_b": 2}

    (toy / "b_src.py").write_text("B = 2  # downstream edit\n")
    forget_code_snapshots()
    _build()
    assert RUNS == {"toy_a": 2, "toy_b": 3}
    # older stores stay in place
    assert len(list((store_root / "toy_a").glob("*.zarr"))) == 2
    assert len(list((store_root / "toy_b").glob("*.zarr"))) == 3


def test_an_in_process_stage_runs_on_trainings_thread_count(toy: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A per-item stage with `IN_PROCESS` (evaluation, episodes) runs its items on `[training] threads` torch
    threads (here 1, from 2 before the build): set by the runner, not by each stage."""
    import torch

    seen: list[int] = []
    real = toy_stages._square

    def spy(item: int, offset: int) -> tuple:
        seen.append(torch.get_num_threads())
        return real(item, offset)

    monkeypatch.setattr(toy_stages, "_square", spy)
    monkeypatch.setattr(ToyA, "IN_PROCESS", True)
    monkeypatch.setenv("DISCO_TRAIN_THREADS", "1")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        assert luigi.build([ToyA()], local_scheduler=True, log_level="WARNING")
    finally:
        torch.set_num_threads(before)
    assert seen and set(seen) == {1}, seen


def test_param_change_reruns(toy: Path) -> None:
    assert luigi.build([ToyB(n=4)], local_scheduler=True, log_level="WARNING")
    assert luigi.build([ToyB(n=5)], local_scheduler=True, log_level="WARNING")
    assert RUNS == {"toy_a": 2, "toy_b": 2}


def test_resume_keeps_finished_objects(toy: Path, store_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[int] = []
    failed: list[int] = []
    real = toy_stages._square

    def flaky(item: int, offset: int):  # fails on object 4 the first time
        calls.append(item)
        if item == 4 and not failed:
            failed.append(item)
            raise OSError("worker lost")
        return real(item, offset)

    monkeypatch.setattr(toy_stages, "_square", flaky)
    assert not luigi.build([ToyA()], local_scheduler=True, log_level="CRITICAL")
    assert not list((store_root / "toy_a").glob("*.zarr"))
    assert len(list((store_root / "toy_a").glob("*.work/*.done.json"))) == 4  # 0,1,2 done, 3 skipped, 4 failed
    calls.clear()
    task = ToyA()
    assert luigi.build([task], local_scheduler=True, log_level="WARNING")
    assert calls == [4], "only the failed object is redone"
    assert (task.computed, task.reused) == (1, 4)
    np.testing.assert_array_equal(stores.open("toy_a").read("value"), [10, 11, 14, 26])
    assert not list((store_root / "toy_a").glob("*.work"))


def test_corrupt_upstream_stops_downstream(toy: Path, store_root: Path) -> None:
    """A whole-store stage: the corrupt chunk is found when the stage opens its inputs, before `build` runs."""
    assert luigi.build([ToyA()], local_scheduler=True, log_level="WARNING")
    a = stores.open("toy_a")
    chunk = next(p for p in (a.path / "value").rglob("*") if p.is_file() and p.name != "zarr.json")
    data = bytearray(chunk.read_bytes())
    data[-1] ^= 0xFF
    chunk.write_bytes(bytes(data))
    result = luigi.build([ToyB()], local_scheduler=True, log_level="CRITICAL", detailed_summary=True)
    assert not result.scheduling_succeeded
    assert RUNS["toy_b"] == 0, "the stage never started its work"
    left = [p.name for p in (store_root / "toy_b").iterdir()] if (store_root / "toy_b").exists() else []
    assert all(n.endswith(".lock") for n in left), f"no store, temporary or work area: {left}"
    with pytest.raises(stores.StoreError, match="value/c/0"):
        ToyB().run()
    assert RUNS["toy_b"] == 0
    with pytest.raises(stores.StoreError, match="value/c/0"):
        stores.open("toy_a")


def _luigi(*args: str, env_extra: dict | None = None, simremote: bool = False, timeout: float = 600
           ) -> subprocess.CompletedProcess:
    """The `luigi` command with `args`; `simremote`: its entry point in a process that knows `simremote://`;
    `timeout` seconds before it is killed."""
    env = dict(os.environ, PYTHONPATH=f"{REPO / 'tests'}:{REPO}", **(env_extra or {}))
    cmd = [sys.executable, "-c", sim_remote_fs.LUIGI_RUN] if simremote else [str(Path(sys.executable).parent / "luigi")]
    return subprocess.run([*cmd, *args], cwd=REPO, env=env, capture_output=True, text=True, timeout=timeout)


def test_luigi_help() -> None:
    r = _luigi("--module", "tasks", "RunBenchmark", "--help")
    assert r.returncode == 0, r.stderr
    assert "--profile" in r.stdout


def test_failing_task_exits_nonzero() -> None:
    r = _luigi("--module", "toy_stages", "Boom")
    assert r.returncode == 30, (r.returncode, r.stderr[-2000:])


def test_run_benchmark_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """`make benchmark`'s command, the whole smoke DAG: two Luigi workers, with one of the three perception rows
    and both learned baselines (`--methods baseline,where2act,maniskill`; the ablation row is the distilled one's
    path at w = 0, and the distilled row's teacher and training run in test_training_stages), on a non-local root (`simremote://`: stores committed in place,
    the lease lock for flock, object folders mirrored to a local disk for SAPIEN; the data half on a `memory://`
    root is test_fsspec_root's)."""
    sim_remote_fs.register()
    url = f"simremote://{tmp_path}/stores"
    monkeypatch.setenv("DISCO_STORE_ROOT", url)
    monkeypatch.setenv("DISCO_LOCAL_DIR", str(tmp_path / "local"))
    methods = "baseline,where2act,maniskill"
    r = _luigi("--module", "tasks", "RunBenchmark", "--profile", "smoke", "--workers", "2", "--methods", methods,
               simremote=True, timeout=1000)  # 240 s measured alone (500 s before the arm was drawn light)
    assert r.returncode == 0, r.stderr[-3000:]
    assert '"stage": "report"' in r.stderr
    report = stores.open("report")
    assert report.meta.stage == "report" and str(report.path).startswith(url)
    assert not Path(str(report.path)).exists()  # on the root, not in a local folder named after the URL
    on_disk = tmp_path / "stores"
    assert not [p for p in on_disk.rglob("*") if p.name.endswith(".lock") or ".tmp-" in p.name or
                p.name.endswith(".work")], "no lock files, work areas or temporaries left on the root"
    md = report.path / "report.md"
    assert f"report: {md}" in r.stdout  # the path it prints at the end is the committed report's
    text = md.read_text()
    for section in ("## Dataset", "## Generated images", "## Training", "## Table 1", "### Pose errors",
                    "## Table 2: manipulation", "DisCo (published)", "### Failure reasons", "build seconds",
                    "### Tolerance of the policies to pose error", "| task | 2 cm + 10° |"):
        assert section in text, section
    assert "![tolerance](tolerance.png)" in text and (report.path / "tolerance.png").stat().st_size > 0
    assert "![training curves: baseline (GAPartNet)](curves_baseline.png)" in text  # the seed's Figures 3 and 4
    assert "### Segmentation: baseline (GAPartNet)" in text and (report.path / "curves_baseline.png").is_file()
    assert list(report.path.glob("segmentation_baseline_*.png"))
    assert "![generated](generated.png)" in text and (report.path / "generated.png").stat().st_size > 0
    assert "baseline (GAPartNet)" in text and "no distillation" not in text and "| disco |" not in text, \
        "the rows asked for, only"
    assert "teacher" not in report.meta.upstream  # no distilled row: no teacher
    oracle = stores.open("manipulation", fingerprint=report.meta.upstream["manipulation_oracle"])
    assert len(oracle.read("task")) == 8  # one candidate per task and split (smoke)
    assert set(oracle.read("failure")[~oracle.read("success")]) <= set(FAILURES) - {""}
    done = int(oracle.read("success").sum())
    cell = stores.open("manipulation", fingerprint=report.meta.upstream["tolerance_0"])
    assert set(cell.read("split")) <= {"train"} and (cell.stage_meta or {})["estimate_noise"] == [0.02, 10.0]
    train = stores.open("manipulation", fingerprint=cell.meta.upstream["oracle"])  # the exact oracle on train
    won = {(t, o, lk): T for t, o, lk, T, ok in zip(*(train.read(k) for k in (
        "task", "object_id", "link", "placement", "success")), strict=True) if ok}
    for t, o, lk, T in zip(*(cell.read(k) for k in ("task", "object_id", "link", "placement")), strict=True):
        assert np.array_equal(T, won[(t, o, lk)])  # its completed episodes only, in its scenes
    for name in ("baseline", "where2act", "maniskill"):  # the other methods run the oracle's completed candidates only
        other = stores.open("manipulation", fingerprint=report.meta.upstream[f"manipulation_{name}"])
        assert len(other.read("task")) == done and set(other.read("method")) <= {name}
        where = {(t, o, lk): T for t, o, lk, T in zip(*(oracle.read(k) for k in ("task", "object_id", "link",
                                                                             "placement")), strict=True)}
        for t, o, lk, T in zip(*(other.read(k) for k in ("task", "object_id", "link", "placement")), strict=True):
            assert np.array_equal(T, where[(t, o, lk)])  # in the oracle's scene, not a placement of its own
        fail, why, off = (np.asarray(other.read(k)) for k in ("failure", "detail", "estimate_offset"))
        miss = fail == "perception miss"
        assert all(why[miss]) and not any(why[~miss]), "a miss says why, nothing else has a detail"
        if name == "baseline":  # the learned baselines estimate no part box
            assert np.isnan(off[miss]).all() and np.isfinite(off[~miss & (fail != "simulation error")]).all()
    assert "### What each method's estimate was" in text and "| miss: class not predicted |" in text
    if len(oracle.read("frame_episode")):  # recorded episodes: key frames and one video per task
        assert "![key frames](key_frames.png)" in text and (report.path / "key_frames.png").is_file()
        assert list(report.path.glob("episode_*.mp4"))
    r2 = _luigi("--module", "tasks", "RunBenchmark", "--profile", "smoke", "--methods", methods, simremote=True)
    assert r2.returncode == 0 and '"stage": "report"' not in r2.stderr, "a cached DAG re-runs nothing"
    for row in ("| where2act (interaction) |", "| maniskill (behaviour cloning) |", "Where2act (published)"):
        assert row in text, row
    assert "### Learned baselines: their data, training and own train objects" in text
    # Where2act's data and network: the trials run in the exact oracle's train-split scenes
    up = report.meta.upstream
    assert up["oracle_train"] == cell.meta.upstream["oracle"]
    trials = stores.open("trials", fingerprint=up["trials"])
    assert trials.meta.upstream["oracle"] == cell.meta.upstream["oracle"]
    ids, lab = trials.read("object_id"), trials.read("label")
    assert set(map(str, ids)) <= {str(o) for o, ok in zip(train.read("object_id"), train.read("success"),
                                                            strict=True) if ok}, "completed train scenes only"
    n = len(lab)
    assert 0 < n <= 2 * int(train.read("success").sum()) and trials.read("points").shape == (n, 256, 3)
    assert trials.read("movable")[:, 0].all(), "the contact, the first point, lies on a link a joint moves"
    assert np.all(np.abs(np.linalg.norm(trials.read("approach"), axis=1) - 1) < 1e-6)
    assert not (lab & np.isin(trials.read("failure"), ["unreachable", "ik failure", "arm blocked"])).any()
    w2a = stores.open("where2act", fingerprint=up["policy_where2act"])
    assert w2a.meta.upstream["trials"] == trials.fingerprint and (w2a.stage_meta or {})["epochs_run"] == 2
    assert any(k.startswith("weights/net/") for k, _ in w2a.arrays())
    # the behaviour-cloned policy: the exact oracle's train-split episodes are its demonstrations
    episode, split = train.read("demo_episode"), np.array(list(map(str, train.read("split"))))
    assert len(episode) and set(split[episode]) == {"train"} and train.read("demo_points").shape[1:] == (64, 3)
    steps = train.read("demo_step")
    assert all(np.array_equal(steps[episode == e], np.arange((episode == e).sum()) * 10) for e in set(episode))
    assert len(oracle.read("demo_episode")) == 0, "the test splits' episodes are not demonstrations"
    bc = stores.open("bc", fingerprint=up["policy_maniskill"])
    assert bc.meta.upstream["oracle"] == up["oracle_train"] and (bc.stage_meta or {})["epochs_run"] == 2
    meta = bc.stage_meta or {}
    won = {int(e) for e in episode if train.read("success")[e]}
    assert meta["n_demonstrations"] == len(won) and meta["n_train_samples"] + meta["n_val_samples"] == int(
        np.isin(episode, list(won)).sum()), "the successful episodes' observations, all of them"
    for name in ("where2act", "maniskill"):  # and each on its own train objects, in the oracle's train scenes
        own = stores.open("manipulation", fingerprint=up[f"train_{name}"])
        assert set(own.read("split")) <= {"train"} and len(own.read("task")) == int(train.read("success").sum())


def test_one_oracle_task_serves_every_method() -> None:
    """The ablation (distill_weight 0) and the other methods need the same oracle task as the report, so the oracle
    runs once per DAG."""
    from tasks.manipulation import ManipulationBenchmark
    from tasks.report import RunBenchmark

    ups = [t for n, t in RunBenchmark(profile="smoke").upstream().items() if n.startswith("manipulation_")]
    oracles = {u.task_id for t in ups for u in [t, *t.upstream().values()]
               if isinstance(u, ManipulationBenchmark) and u.method == "oracle"}
    assert len(ups) == 6 and len(oracles) == 1, oracles


def test_the_tolerance_cells_are_noisy_oracles_on_the_train_split() -> None:
    """One oracle ManipulationBenchmark per cell of the profile's `tolerance_grid`, on `train` (never a test split),
    each with its cell's box error; none of them is the exact oracle the other methods read."""
    from schemas.profile import PROFILES
    from tasks.manipulation import ManipulationBenchmark
    from tasks.report import RunBenchmark

    bench = RunBenchmark(profile="quick", methods="baseline")
    cells = {n: t for n, t in bench.upstream().items() if n.startswith("tolerance_")}
    from pipeline.manipulation.estimate_noise import parse_noise

    grid = [parse_noise(g) for g in PROFILES["quick"].tolerance_grid]
    assert [cells[f"tolerance_{i}"].noise() for i in range(len(cells))] == grid
    assert all(isinstance(t, ManipulationBenchmark) and t.method == "oracle" and t.split_list() == ["train"]
               for t in cells.values())
    assert len({t.fingerprint for t in cells.values()}) == len(cells)  # each cell its own store
    exact = bench.upstream()["manipulation_baseline"].upstream()["oracle"]
    assert exact.fingerprint not in {t.fingerprint for t in cells.values()} and exact.noise().exact
    exact_train = next(t for t in cells.values() if t.noise().exact)
    for t in cells.values():  # a noisy cell runs the exact train oracle's completed episodes, in its scenes
        if not t.noise().exact:
            assert t.upstream()["oracle"].task_id == exact_train.task_id


def test_run_benchmark_leaves_out_the_methods_not_asked_for() -> None:
    """`RunBenchmark --methods`: only the named trained rows (and the oracle) are upstream, the teacher only when a
    distilled run is among them, the order of the names does not matter, and a bad name fails before any work."""
    from tasks.report import RunBenchmark

    def ups(methods: str) -> set[str]:
        return set(RunBenchmark(profile="smoke", methods=methods).upstream())

    only = ups("baseline")
    assert {"perception_baseline", "evaluate_baseline", "manipulation_baseline", "manipulation_oracle"} <= only
    assert "teacher" not in only and not any(n.endswith(("_disco", "_disco_no_distill")) for n in only)
    assert "teacher" in ups("disco") and "teacher" not in ups("disco_no_distill")
    assert set(RunBenchmark(profile="smoke").upstream()) == ups("disco,disco_no_distill,baseline,where2act,maniskill")
    w2a = ups("where2act")  # a learned baseline: its data, its network, its test-split and train-split episodes
    assert {"trials", "policy_where2act", "manipulation_where2act", "train_where2act", "oracle_train"} <= w2a
    assert "policy_maniskill" not in w2a and "perception_baseline" not in w2a and "teacher" not in w2a
    assert {"policy_maniskill", "manipulation_maniskill", "train_maniskill"} <= ups("maniskill") and \
        "trials" not in ups("maniskill")
    assert RunBenchmark(profile="smoke", methods="disco,baseline").fingerprint == \
        RunBenchmark(profile="smoke", methods="baseline,disco").fingerprint
    assert RunBenchmark(profile="smoke", methods="baseline").fingerprint != RunBenchmark(profile="smoke").fingerprint
    assert not any(n.startswith("tolerance_") for n in RunBenchmark(profile="smoke", tolerance=False).upstream())
    assert any(n.startswith("tolerance_") for n in RunBenchmark(profile="smoke").upstream())
    for bad in ("baseline,dicso", " , "):
        with pytest.raises(ValueError, match="--methods"):
            RunBenchmark(profile="smoke", methods=bad).upstream()


def test_status_table(store_root: Path) -> None:
    from tasks.status import format_table, status_rows

    rows = status_rows("smoke")
    assert any(r["stage"] == "report" and r["cached"] == "no" for r in rows)
    assert "fingerprint" in format_table(rows)


def test_source_edited_during_a_run(toy: Path, store_root: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """An edit while a run is going never labels results with a fingerprint that names other code: a stage whose
    source changed before it started is refused at its start, one whose source changed while it ran is refused
    before its commit; nothing of theirs is committed, and a new process builds them with the new code."""
    real = toy_stages._square

    def editing(item: int, offset: int):  # while toy_a runs, someone edits both stages' sources
        if item == 2:
            (toy / "b_src.py").write_text("B = 5  # edited mid-run\n")
        return real(item, offset)

    monkeypatch.setattr(toy_stages, "_square", editing)
    assert not luigi.build([ToyB()], local_scheduler=True, log_level="CRITICAL")
    assert RUNS == {"toy_a": 1, "toy_b": 0}  # toy_a committed; toy_b refused at its start
    assert stores.open("toy_a").meta.n_objects == 4
    assert not (store_root / "toy_b").exists() or not list((store_root / "toy_b").glob("*.zarr"))

    def editing_own(item: int, offset: int):
        if item == 2:
            (toy / "a_src.py").write_text("A = 7  # edited while toy_a runs\n")
        return real(item, offset)

    monkeypatch.setattr(toy_stages, "_square", editing_own)
    forget_code_snapshots()
    with pytest.raises(CodeChangedError, match="its source changed while this run was going"):
        ToyA(n=6).run()  # not built yet; its own source changes while it runs: its commit is refused
    assert len(list((store_root / "toy_a").glob("*.zarr"))) == 1  # only the first one

    monkeypatch.setattr(toy_stages, "_square", real)
    forget_code_snapshots()  # a new process: the new code, new fingerprints
    _build()
    assert RUNS == {"toy_a": 3, "toy_b": 1}
    b = stores.open("toy_b")
    assert b.meta.upstream == {"toy_a": stores.open("toy_a").fingerprint}


def _next_task(added: list[tuple[Any, str, list[Any]]]) -> str:
    """The task id luigi's own scheduler hands out next on a 2-unit machine (`[resources] machine`, two workers)
    when the rows (task, status, upstream tasks) are added in their order, each with its real resources and
    priority; added order matters: at equal priority luigi's tie-break picks the earlier task."""
    from luigi.scheduler import Scheduler

    scheduler = Scheduler(resources={"machine": 2})
    scheduler.add_worker("w", {"workers": 2})
    for task, status, deps in added:
        scheduler.add_task(worker="w", task_id=task.task_id, status=status, runnable=True,
                           deps=[d.task_id for d in deps], resources=task.resources, priority=task.priority)
    return str(scheduler.get_work(worker="w")["task_id"])


def test_a_free_unit_goes_to_the_next_training_run_not_to_a_waiting_episode_stage() -> None:
    """Luigi's scheduler with the real stages' resources and priorities, on a 2-unit machine: the `disco w=0` run
    has just ended, the baseline run still trains, and three stages wait (added downstream first, as luigi adds
    them): the episodes of the finished run, the distilled run and an evaluation (one unit each). The free unit
    goes to the distilled run. Once the distilled run is the last one training, the other unit goes to an episode
    stage beside it: a whole-machine episode stage would wait for it (in the f0f452d quick benchmark one unit
    ran two 40-s evaluations in the last run's 33 minutes and was idle the rest)."""
    from luigi.scheduler import DONE, PENDING, RUNNING

    from tasks.evaluate import Evaluate
    from tasks.manipulation import ManipulationBenchmark
    from tasks.train_perception import TrainPerception

    ablation, baseline = TrainPerception(method="disco", distill_weight=0.0), TrainPerception(method="baseline")
    episodes = ManipulationBenchmark(method="disco", distill_weight=0.0)
    distilled, evaluation = TrainPerception(method="disco"), Evaluate(method="disco", distill_weight=0.0)
    assert baseline.resources == distilled.resources == episodes.resources == {"machine": 1}
    assert _next_task([(episodes, PENDING, [ablation]), (distilled, PENDING, []), (evaluation, PENDING, [ablation]),
                       (ablation, DONE, []), (baseline, RUNNING, [])]) == distilled.task_id
    oracle = ManipulationBenchmark()
    assert _next_task([(oracle, PENDING, []), (distilled, RUNNING, [])]) == oracle.task_id  # beside the last run


def test_the_distilled_run_gets_the_unit_the_teacher_frees_before_the_other_training_runs() -> None:
    """The teacher has just ended, one unit trains the ablation, and every other training run waits (added first,
    as luigi adds them): the freed unit goes to the distilled run, the head of the DAG's longest chain."""
    from luigi.scheduler import DONE, PENDING, RUNNING

    from tasks.train_bc import TrainBehaviourCloning
    from tasks.train_perception import TrainPerception
    from tasks.train_teacher import TrainTeacher2D
    from tasks.train_where2act import TrainWhere2act

    distilled, teacher = TrainPerception(method="disco"), TrainTeacher2D()
    waiting = [TrainPerception(method="baseline"), TrainWhere2act(), TrainBehaviourCloning()]
    assert all(distilled.priority > t.priority for t in waiting)
    added = [*((t, PENDING, []) for t in waiting), (distilled, PENDING, [teacher]), (teacher, DONE, []),
             (TrainPerception(method="disco", distill_weight=0.0), RUNNING, [])]
    assert _next_task(added) == distilled.task_id


def test_the_unit_a_perception_run_frees_goes_to_the_next_perception_run_before_the_learned_baselines() -> None:
    """Longest first: the baseline run has just ended, the distilled run trains, and cloning, Where2act (their
    inputs done) and the w = 0 run wait (added in that order, so that luigi's tie-break, the earlier task first,
    would pick cloning at equal priority): the freed unit goes to the w = 0 run, some 21 minutes of training,
    not to the 4-minute cloning (in the fresh-clone run of 52be54f it went to cloning, and w = 0 then trained
    alone for its last 6 minutes)."""
    from luigi.scheduler import DONE, PENDING, RUNNING

    from tasks.interaction import CollectTrials
    from tasks.train_bc import TrainBehaviourCloning
    from tasks.train_perception import TrainPerception
    from tasks.train_where2act import TrainWhere2act

    ablation, cloning, where2act = TrainPerception(method="disco", distill_weight=0.0), TrainBehaviourCloning(), \
        TrainWhere2act()
    assert ablation.resources == cloning.resources == where2act.resources == {"machine": 1}
    added = [(cloning, PENDING, []), (where2act, PENDING, [CollectTrials()]), (ablation, PENDING, []),
             (CollectTrials(), DONE, []), (TrainPerception(method="baseline"), DONE, []),
             (TrainPerception(method="disco"), RUNNING, [])]
    assert _next_task(added) == ablation.task_id


def test_an_unset_distillation_weight_is_the_profiles_and_the_same_run_as_naming_it() -> None:
    """`--distill-weight` unset trains with the profile's weight (`quick` 0.3, `smoke` 1), and its stores are those
    of the weight named: TrainPerception, Evaluate and the episodes fingerprint the resolved value, not None."""
    from schemas.profile import PROFILES
    from tasks.evaluate import Evaluate
    from tasks.manipulation import ManipulationBenchmark
    from tasks.train_perception import TrainPerception

    for profile in ("quick", "smoke"):
        weight = PROFILES[profile].distill_weight
        unset, named = TrainPerception(profile=profile, method="disco"), TrainPerception(
            profile=profile, method="disco", distill_weight=weight)
        assert unset.config().distill_weight == weight and unset.distills
        assert unset.fingerprint == named.fingerprint, profile
        assert unset.fingerprint != TrainPerception(profile=profile, method="disco", distill_weight=weight + 0.5
                                                    ).fingerprint
        for task in (Evaluate, ManipulationBenchmark):
            assert task(profile=profile, method="disco").fingerprint == task(
                profile=profile, method="disco", distill_weight=weight).fingerprint, (task.__name__, profile)
    assert PROFILES["quick"].distill_weight == 0.3 and PROFILES["paper"].distill_weight == 1.0, "paper: the seed's"
    with pytest.raises(ValueError, match="distill-weight"):
        TrainPerception(profile="quick", method="disco", distill_weight=-1.0).config()

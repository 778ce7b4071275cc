"""The base of every stage: shared parameters, fingerprinted output, validated completeness, locked commit.

A stage sets `STAGE` and `STAGE_VERSION`, lists the profile fields it reads in `PROFILE_FIELDS`, returns its upstream
tasks from `upstream()` (`self.clone(Task)` passes the shared parameters on) and either writes its arrays in
`build(writer, inputs)` (a whole-store stage) or is a `tasks.runner.PerItemStage` (a per-item stage). Here:

- shared parameters, declared once: `profile`, `store_root`, `assets_root`;
- `fingerprint` = hash(stage, STAGE_VERSION, digest of the code, significant params, upstream fingerprints), where
  the code is the task's module and every repository module it imports, transitively (`tasks.code_deps`), or an
  explicit `CODE` list (files or folders) where a stage sets one;
- `output()` is a `StoreTarget` over the committed store; `complete()` validates it (cheap checks);
- `run()` takes the stage lock, opens every upstream store fully verified *before any work*, cleans stale
  temporaries, calls `build`, commits atomically and logs one JSON line (stage, fingerprint, seconds, objects,
  skipped, computed, reused).
"""

from __future__ import annotations

import errno
import json
import logging
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import luigi
import numpy as np

from pipeline.skip import SkipObject
from schemas import Profile, StageMeta, all_contracts, get_profile
from stores import Store, StoreError, StoreWriter, is_valid, layout, open_store, store_root
from stores.config import REPO_ROOT, read_cfg
from stores.fingerprint import fingerprint
from stores.fspath import StorePath
from stores.locks import stage_lock
from tasks.code_deps import changed_code, code_snapshot, combine_file_digests, module_closure, newly_changed_code
from tasks.config import default_profile

log = logging.getLogger("disco.stages")

__all__ = ["CodeChangedError", "SkipObject", "StageTask", "StoreTarget", "all_stage_tasks", "views_by_object"]


class CodeChangedError(RuntimeError):
    """A stage's source files changed during the run that is building it."""


class StoreTarget(luigi.Target):
    """A committed, valid store `<root>/<stage>/<fingerprint>.zarr`."""

    def __init__(self, stage: str, fp: str, root: str | None = None) -> None:
        self.stage = stage
        self.fingerprint = fp
        self.root = store_root(root or None)

    @property
    def path(self) -> StorePath:
        return layout.store_path(self.root, self.stage, self.fingerprint)

    def exists(self) -> bool:
        return is_valid(self.stage, self.fingerprint, self.root, verify="quick")

    def open(self, verify: str = "full") -> Store:  # type: ignore[override]
        return open_store(self.stage, self.fingerprint, self.root, verify=verify)  # type: ignore[arg-type]


class StageTask(luigi.Task):
    """Base of every stage task (see the module docstring)."""

    STAGE: ClassVar[str] = ""
    STAGE_VERSION: ClassVar[int] = 1
    CODE: ClassVar[Sequence[str] | None] = None
    """None: derived from the imports of the task's module (`tasks.code_deps`); else files/folders under CODE_BASE"""
    CODE_BASE: ClassVar[Path] = REPO_ROOT
    PROFILE_FIELDS: ClassVar[Sequence[str]] = ()
    SEEDED: ClassVar[bool] = True
    SHARED: ClassVar[frozenset[str]] = frozenset({"profile", "store_root", "assets_root"})
    """parameters every stage has; they enter the fingerprint through the profile fields and the upstream stores"""
    computed: int = 0
    """items whose function ran in this process's last run of the stage (the per-item runner counts them)"""
    reused: int = 0
    """items taken from the work area of an interrupted run instead"""

    profile = luigi.Parameter(default="", description="smoke | quick | paper (default: luigi.cfg [pipeline])")
    store_root = luigi.Parameter(default="", significant=False, description="override the store root")
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder of GAPartNet-format "
                                  "objects: import those (ImportGAPartNet)")

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        contract = cls.__dict__.get("contract")
        if contract is not None:  # a stage with a contract is the contract's: one name, never two that disagree
            cls.STAGE = contract.stage

    MACHINE_SHARE: ClassVar[float] = 1.0
    """the fraction of the machine's units ([resources] machine in luigi.cfg) this stage holds while it runs: 1 =
    alone (the data stages, whose Dask workers use every core); a training run holds one unit"""

    @property
    def resources(self) -> dict[str, int]:  # type: ignore[override]
        total = machine_units()
        return {"machine": max(1, min(total, round(total * self.MACHINE_SHARE)))}

    PRIORITY: ClassVar[int] = 0
    """Luigi's scheduling priority (higher first among the tasks that can run; luigi raises a stage's upstream to
    at least its own). A task that cannot get its units reserves them against every lower-priority task, so a
    whole-machine stage ranked above a training run would hold a free unit idle until the other run ends: the
    long single-unit stages (training) rank above the shorter ones (evaluations, episodes) and the whole-machine
    report."""

    @property
    def priority(self) -> int:  # type: ignore[override]
        return self.PRIORITY

    # -- identity ----------------------------------------------------------------------------------------------
    @property
    def profile_name(self) -> str:
        return str(self.profile) or default_profile()

    @property
    def prof(self) -> Profile:
        return get_profile(self.profile_name)

    @property
    def root(self) -> StorePath:
        return store_root(str(self.store_root) or None)

    def upstream(self) -> dict[str, StageTask]:
        """Upstream stage name -> task. Override in stages that read other stores."""
        return {}

    def requires(self) -> dict[str, StageTask]:
        return self.upstream()

    def assets(self) -> StageTask:
        """The assets stage for this task's `--assets-root`: GenerateAssets, or ImportGAPartNet of that folder."""
        from tasks.assets import GenerateAssets
        from tasks.import_gapartnet import ImportGAPartNet

        if self.assets_root:
            return self.clone(ImportGAPartNet, root_dir=str(self.assets_root))
        return self.clone(GenerateAssets)

    def own_params(self) -> dict[str, Any]:
        """Significant Luigi parameters other than the shared ones (which enter through their values)."""
        out: dict[str, Any] = {}
        for name, param in self.get_params():
            if name in self.SHARED or not param.significant:
                continue
            value = getattr(self, name)
            out[name] = list(value) if isinstance(value, tuple) else value
        return out

    def significant_params(self) -> dict[str, Any]:
        params = self.own_params()
        prof = self.prof
        for f in self.PROFILE_FIELDS:
            params[f"profile.{f}"] = getattr(prof, f)
        if self.SEEDED:
            params["seed"] = prof.seed
        return params

    @classmethod
    def code_files(cls) -> tuple[str, ...]:
        """The source files (or folders) the stage's output depends on: `CODE`, else the task's module and every
        repository module it imports, transitively, the stage's function included."""
        if cls.CODE is not None:
            return tuple(cls.CODE)
        fn = getattr(cls, "function", None)
        start = (cls.__module__, *((fn.__module__,) if fn is not None else ()))
        return module_closure(start, cls.CODE_BASE)

    def code_digest(self) -> str:
        """Digest of the stage's code as this process first read it (`tasks.code_deps.code_snapshot`), so a
        fingerprint never changes in the middle of a run."""
        return combine_file_digests(code_snapshot(self.code_files(), self.CODE_BASE))

    def check_code_unchanged(self) -> None:
        """Raise if the stage's source files changed since this process read them: its results would be stored
        under a fingerprint that names other code (the process runs what it imported; Dask workers may import the
        new files). Called when the stage starts and again just before it commits."""
        changed = changed_code(self.code_files(), self.CODE_BASE)
        if changed:
            raise CodeChangedError(
                f"{self.STAGE}: its source changed while this run was going ({', '.join(changed[:5])}"
                f"{' …' if len(changed) > 5 else ''}); nothing was committed. Run again (a new process) to build it "
                "with the new code; finished upstream stores are kept")

    def upstream_fingerprints(self) -> dict[str, str]:
        return {name: task.fingerprint for name, task in sorted(self.upstream().items())}

    @property
    def fingerprint(self) -> str:
        return fingerprint(self.STAGE, self.STAGE_VERSION, self.code_digest(), self.significant_params(),
                           self.upstream_fingerprints())

    @property
    def seed(self) -> int:
        return self.prof.seed

    def output(self) -> StoreTarget:
        return StoreTarget(self.STAGE, self.fingerprint, str(self.store_root) or None)

    def complete(self) -> bool:
        if newly_changed_code(self.code_files(), self.CODE_BASE):
            log.warning("%s: its source changed since this process read it; this process keeps the fingerprints of "
                        "the code it imported and will not build the stage: start a new process (restart the "
                        "kernel) to build it with the new code", self.STAGE)
        return self.output().exists()

    # -- running -----------------------------------------------------------------------------------------------
    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta | None:
        """Write the stage's arrays into `writer`; return the stage's metadata model (or None)."""
        raise NotImplementedError

    def run(self) -> None:
        fp = self.fingerprint
        self.check_code_unchanged()
        with stage_lock(self.root, self.STAGE, fp) as still_held:
            if self.complete():  # another run of the same DAG built it while we waited for the lock
                log.info("%s: %s was committed by a concurrent run; nothing to do", self.STAGE, fp)
                return
            try:
                self._run_locked(fp, still_held)
            except OSError as exc:
                if exc.errno == errno.ENOSPC:
                    raise StoreError(self.root / self.STAGE, f"{self.STAGE}: no space left on the device while "
                                     "writing (nothing was committed; finished objects are kept)",
                                     "free space (or point DISCO_STORE_ROOT elsewhere) and run again: it "
                                     "resumes") from exc
                raise

    def _run_locked(self, fp: str, still_held: Callable[[], None]) -> None:
        t0 = time.perf_counter()
        removed = layout.clean_stale_temporaries(self.root, self.STAGE)
        if removed:
            log.info("%s: removed %d stale temporaries: %s", self.STAGE, len(removed), [p.name for p in removed])
        # every upstream checksum is verified before any work starts: a corrupt chunk stops the stage here
        inputs = {name: task.output().open(verify="full") for name, task in self.upstream().items()}
        self._n_objects = 0
        self.computed = self.reused = 0

        def before_commit() -> None:
            self.check_code_unchanged()
            still_held()

        with StoreWriter(self.STAGE, fp, self.root, before_commit=before_commit) as writer:
            self._writer = writer
            stage_meta = self.build(writer, inputs)
            writer.attrs["build_seconds"] = round(time.perf_counter() - t0, 3)  # the report's per-stage times
            n = self._n_objects
            writer.commit(
                stage_version=self.STAGE_VERSION,
                code_digest=self.code_digest(),
                params=self.significant_params(),
                upstream=self.upstream_fingerprints(),
                seed=self.seed if self.SEEDED else None,
                n_objects=n,
                stage_meta=stage_meta,
            )
        self.after_commit()
        record = {"stage": self.STAGE, "fingerprint": fp, "seconds": round(time.perf_counter() - t0, 3),
                  "objects": n, "skipped": len(writer.skipped), "computed": self.computed, "reused": self.reused,
                  "profile": self.profile_name}
        log.info(json.dumps(record))

    def after_commit(self) -> None:
        """Called once the store is committed (the per-item runner removes its work area here)."""

    def report_progress(self, done: int, total: int, message: str = "") -> None:
        """Tell the Luigi scheduler how far the stage is (no-op outside a Luigi worker)."""
        if callable(getattr(self, "set_progress_percentage", None)):
            self.set_progress_percentage(round(100.0 * done / max(total, 1), 1))
        if message and callable(getattr(self, "set_status_message", None)):
            self.set_status_message(message)


def machine_units() -> int:
    """[resources] machine of luigi.cfg (default 2): the units a stage's `resources` are counted in."""
    return max(1, int(read_cfg("resources", "machine", "2") or "2"))


def views_by_object(view_object: np.ndarray) -> dict[int, list[int]]:
    """Object index -> its view indices (ascending), for objects that have views. One pass over (V,) indices."""
    out: dict[int, list[int]] = {}
    for v, o in enumerate(np.asarray(view_object).tolist()):
        out.setdefault(int(o), []).append(v)
    return dict(sorted(out.items()))


def all_stage_tasks() -> dict[str, type[StageTask]]:
    """Every stage of the contract registry (schemas/) -> the Luigi task class that builds it, in DAG order."""
    import tasks  # noqa: F401 - every task module is imported there

    registry = luigi.task_register.Register
    return {stage: registry.get_task_cls(c.task) for stage, c in all_contracts().items()}

"""The base of every stage: fingerprinted output, validated completeness, resumable per-object work.

A stage subclasses `StageTask`, sets `STAGE`, `STAGE_VERSION` and `CODE` (the source files and folders its output
depends on, relative to the repository root), lists the profile fields it reads in `PROFILE_FIELDS`, returns its
upstream tasks from `upstream()`, and writes its arrays in `build(writer, inputs)`. Everything else is here:

- `fingerprint` = hash(stage, STAGE_VERSION, digest of CODE, significant params, upstream fingerprints);
- `output()` is a `StoreTarget` over the committed store; `complete()` validates it (cheap checks);
- `run()` opens every upstream store fully verified, cleans stale temporaries, calls `build`, commits atomically and
  logs one JSON line (stage, fingerprint, seconds, objects, skipped);
- `map_objects()` fans per-object work out (sync or Dask), shows a tqdm bar, reports progress to the Luigi
  scheduler, and keeps each finished object in a work area so that a crashed run resumes.
"""

from __future__ import annotations

import errno
import json
import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, ClassVar

import luigi
import numpy as np
from tqdm.auto import tqdm

from pipeline.skip import SkipObject
from schemas import Profile, StageMeta, get_profile
from stores import (
    STAGE_TASKS,
    ObjectScratch,
    Store,
    StoreError,
    StoreWriter,
    is_valid,
    layout,
    open_store,
    store_root,
)
from stores.config import REPO_ROOT
from stores.fingerprint import changed_code, code_snapshot, combine_file_digests, fingerprint, newly_changed_code
from stores.fspath import StorePath, is_process_local
from stores.locks import stage_lock
from tasks.config import default_profile
from tasks.parallel import map_unordered

log = logging.getLogger("disco.stages")

STAGE_REGISTRY: dict[str, type[StageTask]] = {}
__all__ = ["STAGE_REGISTRY", "CodeChangedError", "ObjectResults", "SkipObject", "StageTask", "StoreTarget", "all_stage_tasks",
           "views_by_object"]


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
    CODE: ClassVar[Sequence[str]] = ()
    CODE_BASE: ClassVar[Path] = REPO_ROOT
    PROFILE_FIELDS: ClassVar[Sequence[str]] = ()
    SEEDED: ClassVar[bool] = True

    profile = luigi.Parameter(default="", description="smoke | quick | paper (default: luigi.cfg [pipeline])")
    store_root = luigi.Parameter(default="", significant=False, description="override the store root")

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if cls.STAGE and not cls.__name__.startswith("_"):
            STAGE_REGISTRY.setdefault(cls.STAGE, cls)
            STAGE_TASKS.setdefault(cls.STAGE, cls.__name__)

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

    def own_params(self) -> dict[str, Any]:
        """Significant Luigi parameters other than profile/store_root (which enter through their values)."""
        out: dict[str, Any] = {}
        for name, param in self.get_params():
            if name in {"profile", "store_root"} or not param.significant:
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

    def code_digest(self) -> str:
        """Digest of the stage's declared code as this process first read it (`stores.fingerprint.code_snapshot`),
        so a fingerprint never changes in the middle of a run."""
        return combine_file_digests(code_snapshot(self.CODE, self.CODE_BASE))

    def check_code_unchanged(self) -> None:
        """Raise if the stage's source files changed since this process read them: its results would be stored
        under a fingerprint that names other code (the process runs what it imported; Dask workers may import the
        new files). Called when the stage starts and again just before it commits."""
        changed = changed_code(self.CODE, self.CODE_BASE)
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
        if newly_changed_code(self.CODE, self.CODE_BASE):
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
        inputs = {name: task.output().open(verify="full") for name, task in self.upstream().items()}
        self._scratch = ObjectScratch(layout.work_path(self.root, self.STAGE, fp))
        self._n_objects = 0
        def before_commit() -> None:
            self.check_code_unchanged()
            still_held()

        with StoreWriter(self.STAGE, fp, self.root, before_commit=before_commit) as writer:
            self._writer = writer
            stage_meta = self.build(writer, inputs)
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
        self._scratch.clear()
        record = {"stage": self.STAGE, "fingerprint": fp, "seconds": round(time.perf_counter() - t0, 3),
                  "objects": n, "skipped": len(writer.skipped), "profile": self.profile_name}
        log.info(json.dumps(record))

    def report_progress(self, done: int, total: int, message: str = "") -> None:
        """Tell the Luigi scheduler how far the stage is (no-op outside a Luigi worker)."""
        if callable(getattr(self, "set_progress_percentage", None)):
            self.set_progress_percentage(round(100.0 * done / max(total, 1), 1))
        if message and callable(getattr(self, "set_status_message", None)):
            self.set_status_message(message)

    def map_objects(
        self,
        keys: Sequence[str],
        fn: Callable[..., tuple[dict[str, np.ndarray], dict[str, Any]]],
        items: Sequence[Any] | None = None,
        *args: Any,
        desc: str | None = None,
    ) -> ObjectResults:
        """Run `fn(item, *args) -> (arrays, info)` for every object, resumably; return key -> result in key order
        (skipped objects left out), loaded lazily from the work area.

        `items` (default: `keys`) are what `fn` receives; they must be picklable for Dask. A `SkipObject` raised by
        `fn` records the object in the store's `skipped` list; any other error fails the stage after every other
        object has finished and been kept, so a re-run redoes only the failed ones.
        """
        items = list(keys) if items is None else list(items)
        if len(items) != len(keys):
            raise ValueError("keys and items differ in length")
        scratch: ObjectScratch = self._scratch
        todo = [i for i, k in enumerate(keys) if not scratch.has(k)]
        if len(todo) < len(keys):
            log.info("%s: resuming, %d of %d objects already done", self.STAGE, len(keys) - len(todo), len(keys))
        failures: list[tuple[str, BaseException]] = []
        bar = tqdm(total=len(keys), initial=len(keys) - len(todo), desc=desc or self.STAGE, unit="obj",
                   dynamic_ncols=True, leave=False)
        done = len(keys) - len(todo)
        try:
            here_only = is_process_local(self.root)
            if here_only:
                log.info("%s: the store root %s is visible to this process only; running per-object work here, "
                         "not on Dask workers", self.STAGE, self.root)
            for j, result, err in map_unordered(fn, [items[i] for i in todo], *args, sync=here_only):
                key = keys[todo[j]]
                if isinstance(err, SkipObject):
                    scratch.save(key, {}, {"__skipped__": str(err)})
                elif err is not None:
                    log.error("%s: object %s failed: %r", self.STAGE, key, err)
                    failures.append((key, err))
                else:
                    arrays, info = result
                    scratch.save(key, arrays, info)
                done += 1
                bar.update(1)
                self.report_progress(done, len(keys), f"{self.STAGE}: {done}/{len(keys)} objects")
        finally:
            bar.close()
        if failures:
            key, err = failures[0]
            raise RuntimeError(f"{self.STAGE}: {len(failures)} object(s) failed, first {key}: {err!r}; "
                               f"finished objects are kept, re-run to retry the failed ones") from err
        done_keys = []
        for k in keys:
            info = scratch.load_info(k)
            if "__skipped__" in info:
                self._writer.skip(k, info["__skipped__"])
            else:
                done_keys.append(k)
        self._n_objects = len(done_keys)
        return ObjectResults(scratch, done_keys)


class ObjectResults(Mapping[str, tuple[dict[str, np.ndarray], dict[str, Any]]]):
    """Per-object results of `map_objects`, in key order, loaded from the work area only when asked for, so a
    stage can stream large outputs (renders) into its store one object at a time."""

    def __init__(self, scratch: ObjectScratch, keys: list[str]) -> None:
        self._scratch = scratch
        self._keys = keys

    def __getitem__(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        if key not in self._keys:
            raise KeyError(key)
        return self._scratch.load(key)

    def __iter__(self) -> Iterator[str]:
        return iter(self._keys)

    def __len__(self) -> int:
        return len(self._keys)

    def info(self, key: str) -> dict[str, Any]:
        """The object's info only (cheap)."""
        return self._scratch.load_info(key)


def views_by_object(view_object: np.ndarray) -> dict[int, list[int]]:
    """Object index -> its view indices (ascending), for objects that have views. One pass over (V,) indices."""
    out: dict[int, list[int]] = {}
    for v, o in enumerate(np.asarray(view_object).tolist()):
        out.setdefault(int(o), []).append(v)
    return dict(sorted(out.items()))


def all_stage_tasks() -> dict[str, type[StageTask]]:
    """Every registered stage, in registration (DAG) order."""
    return dict(STAGE_REGISTRY)

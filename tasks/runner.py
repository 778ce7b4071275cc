"""The one runner of every per-item stage (render, points, annotate, generated, assets; later episodes).

A per-item stage is a `PerItemStage` with a `contract` (schemas/), a pure `function` (pipeline/) and `items()`, the
list of `Item`s it hands that function. The runner does the rest:

1. opens the upstream stores (fully verified, by `StageTask.run`) and, per item, reads the item's slices of them
   (`Item.reads`), downloads object folders to the local disk (`Item.folders`), and calls
   `function(**args, **slices) -> (arrays, info)`: synchronously, on a LocalCluster or on an existing cluster;
2. keeps each finished item's block in the work area (`tasks.item_blocks`) so that a crashed run resumes;
   a `SkipObject` records the item in the store's `skipped`, `info["skipped"]` = [(sub-key, reason)] records
   views (`<item>/<sub-key>`);
3. writes every contract array: the items' blocks concatenated along the leading dimension in item order
   (trailing dimensions padded with the contract's `fill_value`), chunks of per-view arrays moved, not copied,
   plus the per-item values of `Item.tags` (one per row of the block, `ITEM_INDEX` = the item's row in the
   store's item table), then the stage's `finish()` adds its metadata model; the store is committed.

Work done by `function` is counted (`self.computed`, logged in the stage's JSON line with `reused`), so tests can
check that a resumed run recomputes exactly the items that were not finished.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np
import zarr
from tqdm.auto import tqdm

from pipeline.skip import SkipObject
from schemas import StageContract, StageMeta
from stores import Store, StoreWriter, layout
from stores.fspath import is_process_local, materialise
from tasks.base import StageTask
from tasks.item_blocks import ItemBlocks, create_array, fill_of
from tasks.parallel import map_unordered

log = logging.getLogger("disco.runner")
ITEM_INDEX = "__item_index__"
Selection = int | slice | list[int]


@dataclass(frozen=True)
class Item:
    """One unit of per-item work. `reads`: argument -> (upstream stage, array, selection) read in the worker;
    `args`: plain arguments; `folders`: names of `args` that are object folders (made local first); `tags`: array
    name -> value repeated for every row the item contributes to that array's leading dimension."""

    key: str
    args: Mapping[str, Any] = field(default_factory=dict)
    reads: Mapping[str, tuple[str, str, Selection]] = field(default_factory=dict)
    folders: tuple[str, ...] = ()
    tags: Mapping[str, Any] = field(default_factory=dict)


def written(writer: StoreWriter, name: str) -> np.ndarray:
    """Array `name` as written so far into the store being built (for `finish`); strings as a plain str array
    (zarr hands them back as numpy's variable-width StringDType, which some numpy casts refuse)."""
    arr = writer.group[name]
    assert isinstance(arr, zarr.Array)
    out = np.asarray(arr[...])
    return np.array(out.tolist(), dtype=str) if out.dtype.kind == "T" else out


def _read(path: str, name: str, sel: Selection, cache: dict[str, Any]) -> np.ndarray:
    group = cache.get(path)
    if group is None:
        group = cache[path] = zarr.open_group(path, mode="r")
    arr = group[name]
    assert isinstance(arr, zarr.Array), f"{name} is not an array"
    if isinstance(sel, list):
        return np.asarray(arr.get_orthogonal_selection((np.asarray(sel, dtype=np.int64),)))
    return np.asarray(arr[sel])


def run_item(item: Item, fn: Callable[..., Any], paths: Mapping[str, str]) -> Any:
    """Worker side: read the item's slices, make its folders local, call the pure function."""
    cache: dict[str, Any] = {}
    kwargs = dict(item.args)
    for name in item.folders:
        kwargs[name] = str(materialise(str(kwargs[name])))
    for arg, (stage, array, sel) in item.reads.items():
        kwargs[arg] = _read(paths[stage], array, sel, cache)
    return fn(**kwargs)


class PerItemStage(StageTask):
    """Base of a per-item stage: set `contract` and `function`, implement `items`, optionally `finish`."""

    contract: ClassVar[StageContract]
    function: ClassVar[Callable[..., tuple[dict[str, np.ndarray], dict[str, Any]]]]
    EMPTY_INNER: ClassVar[Mapping[str, tuple[int, ...]] | None] = None
    """None: a per-item array that no item produced is left to `finish`. A mapping: the runner writes each such
    array empty, (0, *EMPTY_INNER.get(name, zeros)) (e.g. no episode recorded, or no candidate at all)."""

    IN_PROCESS: ClassVar[bool] = False
    """True: the items run one after another in the stage's own process (a stage that holds part of the machine,
    `MACHINE_SHARE` < 1, and must not fan out over every core), still one block per item in the work area, on
    training's torch thread count (`training_stage.use_training_threads`: predictions match training's bit for bit
    and the stage uses no more than its share)"""

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        raise NotImplementedError

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> StageMeta | None:
        """Write what is not per item (attributes, whole-store arrays); return the stage's metadata model."""
        return None

    # -- the runner ------------------------------------------------------------------------------------------------
    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta | None:
        if self.IN_PROCESS:
            from tasks.training_stage import use_training_threads  # torch is imported only by stages that need it

            use_training_threads()
        items = self.items(inputs)
        keys = [it.key for it in items]
        if len(set(keys)) != len(keys):
            raise ValueError(f"{self.STAGE}: item keys are not unique")
        specs = {a.name: a for a in self.contract.arrays}
        blocks = ItemBlocks(layout.work_path(self.root, self.STAGE, self.fingerprint), specs)
        self._blocks = blocks
        self._map(items, blocks, {name: str(s.path) for name, s in inputs.items()})
        done, infos = [], []
        for it in items:
            doc = blocks.info(it.key)
            if "__skipped__" in doc["info"]:
                writer.skip(it.key, doc["info"]["__skipped__"])
                continue
            for sub, reason in doc["info"].get("skipped", []):
                writer.skip(f"{it.key}/{sub}", reason)
            done.append(it)
            infos.append(doc)
        self._n_objects = len(done)
        self._assemble(writer, blocks, done, infos)
        meta = self.finish(writer, inputs, done, [d["info"] for d in infos])
        missing = [n for n in self.contract.names if n not in writer.group]
        if missing:
            raise RuntimeError(f"{self.STAGE}: the contract's arrays {missing} were not written")
        return meta

    def after_commit(self) -> None:
        self._blocks.clear()

    def _map(self, items: Sequence[Item], blocks: ItemBlocks, paths: Mapping[str, str]) -> None:
        todo = [it for it in items if not blocks.has(it.key)]
        self.reused = len(items) - len(todo)
        self.computed = 0
        if self.reused:
            log.info("%s: resuming, %d of %d items already done", self.STAGE, self.reused, len(items))
        failures: list[tuple[str, BaseException]] = []
        bar = tqdm(total=len(items), initial=self.reused, desc=self.STAGE, unit=self.contract.item or "item",
                   dynamic_ncols=True, leave=False)
        here_only = is_process_local(self.root)
        if here_only and todo and not self.IN_PROCESS:
            log.info("%s: the store root %s is visible to this process only; running per-item work here, not on "
                     "Dask workers", self.STAGE, self.root)
        fn = type(self).function
        try:
            for j, result, err in map_unordered(run_item, todo, fn, paths, sync=here_only or self.IN_PROCESS):
                key = todo[j].key
                if isinstance(err, SkipObject):
                    blocks.save(key, {}, {"__skipped__": str(err)})
                    self.computed += 1
                elif err is not None:
                    log.error("%s: item %s failed: %r", self.STAGE, key, err)
                    failures.append((key, err))
                else:
                    blocks.save(key, *result)
                    self.computed += 1
                bar.update(1)
                self.report_progress(bar.n, len(items), f"{self.STAGE}: {bar.n}/{len(items)} {self.contract.item}s")
        finally:
            bar.close()
        if failures:
            key, err = failures[0]
            raise RuntimeError(f"{self.STAGE}: {len(failures)} item(s) failed, first {key}: {err!r}; finished "
                               "items are kept, re-run to retry the failed ones") from err

    def _assemble(self, writer: StoreWriter, blocks: ItemBlocks, done: Sequence[Item],
                  infos: Sequence[dict[str, Any]]) -> None:
        """Write every contract array the items produced or tagged, in item order: chunks of one-chunk-per-row
        arrays are moved from the work area; the other (small) arrays are concatenated here and written once."""
        for spec in self.contract.arrays:
            shapes = [d["shapes"].get(spec.name) for d in infos]
            tagged = [spec.name in it.tags for it in done]
            if all(s is None for s in shapes) and not any(tagged):
                if self.EMPTY_INNER is not None:
                    empty = self.EMPTY_INNER.get(spec.name, (0,) * (len(spec.dims) - 1))
                    create_array(writer.group, spec, (0, *empty))
                continue  # else not per item: finish() writes it
            rows = [self._rows(spec.lead, d) for d in infos]
            inner = [max(s[k] for s in shapes if s is not None) for k in range(1, len(spec.dims))] \
                if any(s is not None for s in shapes) else []
            offsets = np.concatenate([[0], np.cumsum(rows)]).astype(int)
            movable = spec.chunk_lead == 1 and not any(tagged) and all(s is None or s[1:] == inner for s in shapes)
            z = create_array(writer.group, spec, (int(offsets[-1]), *inner))
            if movable:
                for it, off, shape in zip(done, offsets[:-1], shapes, strict=False):
                    if shape is not None:  # an item without the array (e.g. an episode not recorded) adds no rows
                        blocks.move_chunks(it.key, spec.name, writer.path / spec.name, int(off))
                continue
            data = np.full((int(offsets[-1]), *inner), fill_of(spec), dtype=object if spec.dtype == "str" else spec.dtype)
            for i, (it, n) in enumerate(zip(done, rows, strict=True)):
                off = int(offsets[i])
                if n == 0:
                    continue
                if spec.name in it.tags:
                    value = it.tags[spec.name]
                    data[off:off + n] = i if value == ITEM_INDEX else value
                elif shapes[i] is not None:
                    block = blocks.load(it.key, spec.name)
                    data[(slice(off, off + n), *(slice(0, s) for s in block.shape[1:]))] = block
            if data.size:
                z[...] = data.astype(str) if spec.dtype == "str" else data

    def _rows(self, lead: str, doc: Mapping[str, Any]) -> int:
        """How many rows an item contributes along dimension `lead`: from any array of its block on that dimension;
        one on the item dimension itself; else none."""
        for name, s in doc["shapes"].items():
            if self.contract.array(name).lead == lead:
                return int(s[0])
        return 1 if lead == self.contract.item else 0

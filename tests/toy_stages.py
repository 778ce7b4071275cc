"""Two toy stages used by the DAG tests (and importable by `luigi --module toy_stages`): a per-item stage on the
real runner and a whole-store stage, with their contracts registered like the pipeline's own."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import luigi
import numpy as np

from schemas import ArraySpec, StageContract, register
from stores import Store, StoreWriter
from tasks.base import SkipObject, StageTask
from tasks.runner import Item, PerItemStage

RUNS: dict[str, int] = {"toy_a": 0, "toy_b": 0}
TOY_A = register(StageContract(stage="toy_a", task="ToyA", item="object", arrays=(
    ArraySpec("value", "int64", ("object",)), ArraySpec("object_id", "str", ("object",)))))
TOY_B = register(StageContract(stage="toy_b", task="ToyB", arrays=(ArraySpec("double", "int64", ("object",)),)))


def _square(item: int, offset: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    if item == 3:
        raise SkipObject("object 3 is bad input")
    return {"value": np.array([item * item + offset], dtype=np.int64)}, {"item": item}


def square_item(item: int, offset: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """The per-item function; looks `_square` up at call time so that tests can swap it."""
    return _square(item, offset)


class ToyA(PerItemStage):
    STAGE_VERSION = 1
    contract = TOY_A
    function = square_item
    CODE: ClassVar[tuple[str, ...]] = ("a_src.py",)
    CODE_BASE: ClassVar[Path] = Path("/nonexistent")
    PROFILE_FIELDS = ("n_points",)
    n = luigi.IntParameter(default=5)

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        RUNS["toy_a"] += 1
        return [Item(f"obj{i}", args={"item": i, "offset": 10}, tags={"object_id": f"obj{i}"}) for i in range(self.n)]


class ToyB(StageTask):
    STAGE = "toy_b"
    STAGE_VERSION = 1
    CODE: ClassVar[tuple[str, ...]] = ("b_src.py",)
    CODE_BASE: ClassVar[Path] = Path("/nonexistent")
    n = luigi.IntParameter(default=5)

    def upstream(self) -> dict[str, StageTask]:
        return {"toy_a": ToyA(n=self.n, profile=self.profile, store_root=self.store_root)}

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> None:
        RUNS["toy_b"] += 1
        v = inputs["toy_a"].read("value")
        writer.write("double", v * 2, dims=("object",))


class Boom(luigi.Task):
    """A task that raises: `luigi` must exit non-zero."""

    def complete(self) -> bool:
        return False

    def run(self) -> None:
        raise RuntimeError("boom")

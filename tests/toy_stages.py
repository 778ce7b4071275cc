"""Two toy stages used by the DAG tests (and importable by `luigi --module toy_stages`)."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any, ClassVar

import luigi
import numpy as np

from stores import Store, StoreWriter
from tasks.base import SkipObject, StageTask

RUNS: dict[str, int] = {"toy_a": 0, "toy_b": 0}


def _square(item: int, offset: int) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    if item == 3:
        raise SkipObject("object 3 is bad input")
    return {"v": np.array([item * item + offset], dtype=np.int64)}, {"item": item}


class ToyA(StageTask):
    STAGE = "toy_a"
    STAGE_VERSION = 1
    CODE: ClassVar[tuple[str, ...]] = ("a_src.py",)
    CODE_BASE: ClassVar[Path] = Path("/nonexistent")
    PROFILE_FIELDS = ("n_points",)
    n = luigi.IntParameter(default=5)

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> None:
        RUNS["toy_a"] += 1
        keys = [f"obj{i}" for i in range(self.n)]
        results = self.map_objects(keys, _square, list(range(self.n)), 10)
        writer.write("value", np.concatenate([r[0]["v"] for r in results.values()]), dims=("object",))
        writer.write("object_id", list(results), dims=("object",))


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

"""Store contracts: what a stage's store holds (arrays and metadata model), and the one registry of stages.

A contract is data, readable by `stores` without importing `tasks`: `stores.open("render")` in a fresh process
validates the render store's own metadata, and every "what to run" message names the task that builds the stage.

    RENDER = register(StageContract(stage="render", task="Render", meta=RenderMeta, item="object", arrays=(
        ArraySpec("rgb", "uint8", ("view", "row", "col", "channel"), chunk_lead=1), ...)))

`ArraySpec.dims[0]` is the array's leading dimension. In a per-item stage every array the per-item function returns
has that leading dimension, and the runner concatenates the items' blocks along it in item order (padding trailing
dimensions that vary per item with `fill_value`). `chunk_lead=1` says one chunk per leading index: such an array's
chunks are written once, by the item, and moved into the store at commit instead of being copied.
"""

from __future__ import annotations

from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from schemas.store_meta import StageMeta


class ArraySpec(BaseModel):
    """One array of a store: name, dtype ('str' for strings), dimension names, chunking and fill value."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    name: str
    dtype: str
    dims: tuple[str, ...]
    chunk_lead: int | None = Field(None, ge=1, description="chunk length along the leading dimension "
                                   "(None: about 8 MB a chunk); the other dimensions are one chunk each")
    fill_value: float | int | str | None = None
    doc: str = ""

    def __init__(self, name: str, dtype: str, dims: tuple[str, ...], **kw: Any) -> None:
        super().__init__(name=name, dtype=dtype, dims=dims, **kw)

    @property
    def lead(self) -> str:
        return self.dims[0]


class StageContract(BaseModel):
    """A stage's store: its arrays, its metadata model and the Luigi task that builds it."""

    model_config = ConfigDict(frozen=True, extra="forbid", arbitrary_types_allowed=True)

    stage: str
    task: str = Field(description="the Luigi task that builds this stage (named in error messages)")
    meta: type[StageMeta] | None = None
    item: str | None = None
    """what one unit of per-item work is (object, episode); None for a whole-store stage"""
    arrays: tuple[ArraySpec, ...] = ()
    doc: str = ""

    def array(self, name: str) -> ArraySpec:
        for a in self.arrays:
            if a.name == name:
                return a
        raise KeyError(f"stage {self.stage!r} declares no array {name!r}")

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(a.name for a in self.arrays)


_CONTRACTS: dict[str, StageContract] = {}


def register(contract: StageContract) -> StageContract:
    """Make `contract` the contract of its stage (once per stage; a second, different one is an error)."""
    old = _CONTRACTS.get(contract.stage)
    if old is not None and (old.task, old.names) != (contract.task, contract.names):
        raise ValueError(f"stage {contract.stage!r} already has a contract (task {old.task})")
    if contract.meta is not None and contract.meta.STAGE not in ("", contract.stage):
        raise ValueError(f"{contract.meta.__name__}.STAGE is {contract.meta.STAGE!r}, not {contract.stage!r}")
    _CONTRACTS[contract.stage] = contract
    return contract


def contract(stage: str) -> StageContract | None:
    """The registered contract of `stage`, or None (a stage outside the pipeline, e.g. a test's toy stage)."""
    return _CONTRACTS.get(stage)


def all_contracts() -> dict[str, StageContract]:
    """Every registered stage, in registration (DAG) order."""
    return dict(_CONTRACTS)


def stage_meta_model(stage: str) -> type[StageMeta] | None:
    """The metadata model of `stage`, or None if it has none."""
    c = _CONTRACTS.get(stage)
    return c.meta if c is not None else None


def task_name(stage: str) -> str | None:
    """The Luigi task that builds `stage`, or None for an unknown stage."""
    c = _CONTRACTS.get(stage)
    return c.task if c is not None else None

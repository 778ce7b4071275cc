"""Metadata every store carries in its root attributes, and the pattern for per-stage metadata.

`StoreMeta` is common to all stages. A stage that records more defines a subclass of `StageMeta` and names it in
its contract (`schemas/stages.py`); the store layer validates both on commit and on open.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, ClassVar

from pydantic import BaseModel, ConfigDict, Field

SCHEMA_VERSION = 2
"""Bump when the layout of a store changes incompatibly (metadata, manifest, codecs); stores with another version are
rejected on open with a clear message. 2: crc32c manifest, zstd content checksums."""


class SkippedObject(BaseModel):
    """One object (or view) a stage did not produce, and why."""

    model_config = ConfigDict(extra="forbid")

    key: str = Field(description="object id, or '<object>/<view>' for a view")
    reason: str


class StoreMeta(BaseModel):
    """Root attributes of every committed store."""

    model_config = ConfigDict(extra="forbid")

    stage: str
    stage_version: int
    schema_version: int = SCHEMA_VERSION
    fingerprint: str
    params: dict[str, Any] = Field(default_factory=dict, description="significant parameters, canonical JSON")
    upstream: dict[str, str] = Field(default_factory=dict, description="upstream stage -> fingerprint")
    code_digest: str
    seed: int | None = None
    created_at: datetime
    skipped: list[SkippedObject] = Field(default_factory=list)
    n_objects: int = Field(0, ge=0, description="objects (or items) the stage produced")


class StageMeta(BaseModel):
    """Base of per-stage metadata, stored under the root attribute key `stage_meta`.

    Subclasses set `STAGE` and add their fields; the stage's contract (`schemas.contracts.StageContract.meta`)
    names the model, and the store layer validates it on commit and on open.
    """

    model_config = ConfigDict(extra="forbid")
    STAGE: ClassVar[str] = ""

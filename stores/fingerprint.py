"""Fingerprints: hash of (stage, STAGE_VERSION, code digest, significant params, upstream fingerprints).

The code digest itself (which files a stage's output depends on, read once per process) is `tasks.code_deps`."""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

FINGERPRINT_LENGTH = 16


def _normalise(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        raise ValueError(f"non-finite float {value!r} in a significant parameter")
    if isinstance(value, float) and value.is_integer():
        return int(value)
    if isinstance(value, (str, int, float, bool)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    if hasattr(value, "model_dump"):
        return _normalise(value.model_dump(mode="json"))
    raise TypeError(f"cannot put {type(value).__name__} into a fingerprint; pass plain JSON values")


def canonical_json(value: Any) -> str:
    """JSON with sorted keys, no whitespace, integral floats as ints: equal values give equal text."""
    return json.dumps(_normalise(value), sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def fingerprint(stage: str, stage_version: int, code: str, params: Mapping[str, Any], upstream: Mapping[str, str]
                ) -> str:
    """The store's fingerprint: changes when, and only when, one of its five inputs changes."""
    payload = {"stage": stage, "stage_version": stage_version, "code": code, "params": params, "upstream": upstream}
    return hashlib.sha256(canonical_json(payload).encode()).hexdigest()[:FINGERPRINT_LENGTH]

"""Per-object progress of a running stage, kept across crashes so that a re-run resumes where it stopped.

Each finished object is saved as one `.npz` (arrays) plus its small JSON info, written to a temporary name and
renamed, so an object is either fully saved or absent. The work area lives beside the store as `<fp>.work` and is
removed once the store is committed.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
from pathlib import Path
from typing import Any

import numpy as np


class ObjectScratch:
    """Resumable per-object results for one (stage, fingerprint)."""

    def __init__(self, path: Path) -> None:
        self.path = path

    def _file(self, key: str) -> Path:
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in key)[:80]
        digest = hashlib.sha1(key.encode()).hexdigest()[:10]
        return self.path / f"{safe}-{digest}.npz"

    def has(self, key: str) -> bool:
        return self._file(key).is_file()

    def save(self, key: str, arrays: dict[str, np.ndarray], info: dict[str, Any]) -> None:
        """Save one object's result atomically."""
        self.path.mkdir(parents=True, exist_ok=True)
        final = self._file(key)
        tmp = final.with_name(f".{final.name}.{os.getpid()}.{uuid.uuid4().hex[:6]}.tmp")
        payload = {f"a_{k}": np.asarray(v) for k, v in arrays.items()}
        payload["__info__"] = np.frombuffer(json.dumps({"key": key, **info}).encode(), dtype=np.uint8)
        with tmp.open("wb") as f:
            np.savez(f, **payload)  # type: ignore[arg-type]
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, final)

    def load_info(self, key: str) -> dict[str, Any]:
        """Only the small JSON info of a saved object (the arrays are not read)."""
        with np.load(self._file(key), allow_pickle=False) as z:
            info: dict[str, Any] = json.loads(bytes(z["__info__"]).decode())
        info.pop("key", None)
        return info

    def load(self, key: str) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        with np.load(self._file(key), allow_pickle=False) as z:
            info = json.loads(bytes(z["__info__"]).decode())
            arrays = {k[2:]: z[k] for k in z.files if k.startswith("a_")}
        info.pop("key", None)
        return arrays, info

    def done_keys(self) -> int:
        return len(list(self.path.glob("*.npz"))) if self.path.is_dir() else 0

    def clear(self) -> None:
        shutil.rmtree(self.path, ignore_errors=True)

"""Seeds derive from (root seed, stage, object): never from worker count or order."""

from __future__ import annotations

import hashlib

import numpy as np


def derive_seed(root_seed: int, stage: str, key: str) -> int:
    """A 63-bit seed from the root seed, the stage name and the object (or view) key."""
    h = hashlib.sha256(f"{int(root_seed)}/{stage}/{key}".encode()).digest()
    return int.from_bytes(h[:8], "little") >> 1


def rng_for(root_seed: int, stage: str, key: str) -> np.random.Generator:
    return np.random.default_rng(derive_seed(root_seed, stage, key))

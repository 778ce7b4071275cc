"""Procedural objects: `generate_object(category, object_id, seed)` and `write_generated(...)` into a folder."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pipeline.assets.categories import GENERATORS
from pipeline.assets.model import ArticulatedObject
from pipeline.assets.parts import Kit
from pipeline.assets.taxonomy import CATEGORIES
from pipeline.assets.urdf import write_folder

GENERATOR_VERSION = 2


def generate_object(category: str, object_id: str, seed: int) -> ArticulatedObject:
    """Build one object of `category` from `seed` (same seed, same object)."""
    if category not in CATEGORIES:
        raise KeyError(f"unknown object category {category!r}; choose from {CATEGORIES}")
    obj = ArticulatedObject(object_id=object_id, category=category)
    GENERATORS[category](Kit(obj, np.random.default_rng(seed)))
    if not any(lk.gapart for lk in obj.links):
        raise RuntimeError(f"generator for {category} produced no GAPart (seed {seed})")
    return obj


def write_generated(category: str, object_id: str, seed: int, folder: Path) -> Path:
    """Generate and write one object folder in GAPartNet format; returns the folder."""
    obj = generate_object(category, object_id, seed)
    return write_folder(obj, folder, {"generator": "disco-procedural", "generator_version": GENERATOR_VERSION,
                                      "seed": int(seed)})

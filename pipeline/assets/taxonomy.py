"""The one registry of object categories, splits and GAPart classes (docs/conventions.md §3, §5). Every stage imports it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PartClass:
    """A GAPart class: network id (1-9, 0 = others), name, joint kind and canonical-frame summary."""

    id: int
    name: str
    joint: str
    """'fixed' | 'revolute' | 'prismatic' (the class's URDF joint kind; knobs may also be 'continuous')"""
    frame: str


PART_CLASSES: tuple[PartClass, ...] = (
    PartClass(1, "line_fixed_handle", "fixed", "z out of the mounting surface, x along the long side"),
    PartClass(2, "round_fixed_handle", "fixed", "z out of the mounting surface"),
    PartClass(3, "slider_button", "prismatic", "z outward; pressing moves along -z"),
    PartClass(4, "hinge_door", "revolute", "x = hinge axis (positive opens), y hinge -> free edge, z = front normal"),
    PartClass(5, "slider_drawer", "prismatic", "x = pull-out direction, z = world up"),
    PartClass(6, "slider_lid", "prismatic", "z = lift direction"),
    PartClass(7, "hinge_lid", "revolute", "as hinge_door"),
    PartClass(8, "hinge_knob", "revolute", "z outward, rotation about z"),
    PartClass(9, "hinge_handle", "revolute", "x = revolute axis, z = lift direction at mid-range"),
)
PART_BY_NAME: dict[str, PartClass] = {p.name: p for p in PART_CLASSES}
PART_BY_ID: dict[int, PartClass] = {p.id: p for p in PART_CLASSES}
PART_NAMES: tuple[str, ...] = ("others",) + tuple(p.name for p in PART_CLASSES)
"""Index = semantic id (0 = others)."""

SEEN_CATEGORIES: tuple[str, ...] = (
    "Box", "Bucket", "Camera", "CoffeeMachine", "Dishwasher", "Keyboard", "Microwave", "Printer", "Remote",
    "StorageFurniture", "Toaster", "Toilet", "WashingMachine",
)
UNSEEN_CATEGORIES: tuple[str, ...] = (
    "Door", "KitchenPot", "Laptop", "Oven", "Phone", "Refrigerator", "Safe", "Suitcase", "Table", "TrashCan",
)
CATEGORIES: tuple[str, ...] = SEEN_CATEGORIES + UNSEEN_CATEGORIES
SPLITS: tuple[str, ...] = ("train", "intra_test", "outer_test")


def is_seen(category: str) -> bool:
    if category not in CATEGORIES:
        raise KeyError(f"unknown object category {category!r}")
    return category in SEEN_CATEGORIES


def _rot_z(k: int, n: int) -> np.ndarray:
    a = 2 * np.pi * k / n
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def symmetry_group(part_class: str | int) -> np.ndarray:
    """(G,3,3) rotations the NPCS loss is invariant to, in the part's canonical frame (docs/conventions.md §3)."""
    name = PART_BY_ID[part_class].name if isinstance(part_class, int) else part_class
    flip = np.diag([-1.0, 1.0, -1.0])
    if name in ("line_fixed_handle", "hinge_handle"):
        mats = [np.eye(3), _rot_z(1, 2)]
    elif name in ("round_fixed_handle", "slider_button", "slider_lid"):
        mats = [_rot_z(k, 12) for k in range(12)]
    elif name in ("hinge_door", "hinge_lid"):
        mats = [np.eye(3), flip]
    elif name == "slider_drawer":
        mats = [np.eye(3)]
    elif name == "hinge_knob":
        zflip = np.diag([1.0, -1.0, -1.0])  # z -> -z as a proper rotation (180 deg about x)
        mats = [_rot_z(k, 12) for k in range(12)] + [_rot_z(k, 12) @ zflip for k in range(12)]
    else:
        raise KeyError(f"unknown part class {name!r}")
    return np.stack(mats)

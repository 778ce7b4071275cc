"""Read and validate a GAPartNet-format object folder (generated here or from the real dataset).

`read_object(folder)` parses the URDF (links, joints, meshes), the annotations and `meta.json`, computes every
link's rest pose in the world, and raises `AssetError` with a one-line reason for anything unusable: the importer
records that reason in the store's `skipped` list and goes on with the other objects.
"""

from __future__ import annotations

import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.assets.model import box_pose
from pipeline.assets.taxonomy import CATEGORIES, PART_BY_NAME
from pipeline.assets.urdf import ANNOTATION_NAME, META_NAME, URDF_NAME


class AssetError(ValueError):
    """An object folder that cannot be used, with the reason."""


@dataclass
class JointInfo:
    """A URDF joint. `origin` (4,4) parent-link -> child-link transform at q = 0; `axis` (3,) in the child frame."""

    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    limit: tuple[float, float]


@dataclass
class GAPart:
    """One annotated part: link, class name, (8,3) world corners at rest, and the box pose derived from them."""

    link: str
    cls: str
    bbox: np.ndarray
    R: np.ndarray
    t: np.ndarray
    size: np.ndarray


@dataclass
class ObjectInfo:
    """A parsed object folder."""

    path: Path
    object_id: str
    category: str
    links: list[str]
    joints: dict[str, JointInfo]
    """child link name -> the joint that moves it"""
    meshes: dict[str, list[Path]]
    parts: list[GAPart]
    visuals: dict[str, list[tuple[Path, np.ndarray, np.ndarray]]] = field(default_factory=dict)
    """link -> [(mesh file, (4,4) visual origin in the link frame, (3,) scale)]"""
    rest_pose: dict[str, np.ndarray] = field(default_factory=dict)
    """link -> (4,4) link-to-world transform at rest"""

    def joint_world(self, link: str) -> tuple[np.ndarray, np.ndarray]:
        """World axis (3,) unit and a point (3,) on the joint line of the joint moving `link`, at rest."""
        j = self.joints[link]
        T = self.rest_pose[link]
        axis = T[:3, :3] @ j.axis
        return axis / np.linalg.norm(axis), T[:3, 3].copy()


def _floats(text: str | None, n: int, default: float = 0.0) -> np.ndarray:
    if text is None:
        return np.full(n, default)
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise AssetError(f"expected {n} numbers, got {text!r}")
    return np.array(vals)


def _origin(el: ET.Element | None) -> np.ndarray:
    T = np.eye(4)
    if el is not None:
        T[:3, :3] = Rotation.from_euler("xyz", _floats(el.get("rpy"), 3)).as_matrix()
        T[:3, 3] = _floats(el.get("xyz"), 3)
    return T


def parse_visuals(path: Path) -> dict[str, list[tuple[Path, np.ndarray, np.ndarray]]]:
    """link -> [(visual mesh file, (4,4) origin in the link frame, (3,) scale)] of a URDF (assumed parseable)."""
    out: dict[str, list[tuple[Path, np.ndarray, np.ndarray]]] = {}
    for lk in ET.parse(path).getroot().findall("link"):
        items = []
        for vis in lk.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is None:
                continue
            items.append((path.parent / mesh.get("filename", ""), _origin(vis.find("origin")),
                          _floats(mesh.get("scale"), 3, 1.0)))
        out[str(lk.get("name"))] = items
    return out


def parse_urdf(path: Path) -> tuple[list[str], dict[str, JointInfo], dict[str, list[Path]]]:
    """Links, joints (by child) and each link's mesh files (visual and collision) of a URDF."""
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise AssetError(f"missing {path.name}") from None
    except ET.ParseError as exc:
        raise AssetError(f"malformed URDF {path.name}: {exc}") from None
    if root.tag != "robot":
        raise AssetError(f"malformed URDF {path.name}: root element is <{root.tag}>, not <robot>")
    links, meshes = [], {}
    for lk in root.findall("link"):
        name = lk.get("name")
        if not name:
            raise AssetError("malformed URDF: a <link> without a name")
        links.append(name)
        meshes[name] = [path.parent / m.get("filename", "") for m in lk.findall("./*/geometry/mesh")]
    joints = {}
    for j in root.findall("joint"):
        try:
            parent = j.find("parent").get("link")  # type: ignore[union-attr]
            child = j.find("child").get("link")  # type: ignore[union-attr]
        except AttributeError:
            raise AssetError(f"malformed URDF: joint {j.get('name')!r} lacks parent or child") from None
        if parent not in links or child not in links:
            raise AssetError(f"malformed URDF: joint {j.get('name')!r} names an unknown link")
        ax = j.find("axis")
        lim = j.find("limit")
        jt = j.get("type", "")
        if jt not in ("fixed", "revolute", "prismatic", "continuous"):
            raise AssetError(f"unsupported joint type {jt!r} in joint {j.get('name')!r}")
        limit = (float(lim.get("lower", 0)), float(lim.get("upper", 0))) if lim is not None else (0.0, 0.0)
        if jt == "continuous":
            limit = (-np.pi, np.pi)
        joints[str(child)] = JointInfo(str(j.get("name")), jt, str(parent), str(child), _origin(j.find("origin")),
                                       _floats(ax.get("xyz") if ax is not None else None, 3, 0.0) if ax is not None
                                       else np.array([1.0, 0.0, 0.0]), limit)
    return links, joints, meshes


def rest_poses(links: list[str], joints: dict[str, JointInfo]) -> dict[str, np.ndarray]:
    """Every link's (4,4) world transform at q = 0 (roots at identity)."""
    out: dict[str, np.ndarray] = {}

    def pose(name: str, depth: int = 0) -> np.ndarray:
        if name in out:
            return out[name]
        if depth > len(links):
            raise AssetError("malformed URDF: the joints form a cycle")
        j = joints.get(name)
        T = np.eye(4) if j is None else pose(j.parent, depth + 1) @ j.origin
        out[name] = T
        return T

    for lk in links:
        pose(lk)
    return out


def read_object(folder: Path, check_meshes: bool = True) -> ObjectInfo:
    """Parse and validate one object folder; raise AssetError with the reason if it is unusable."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / META_NAME).read_text())
    except FileNotFoundError:
        raise AssetError(f"missing {META_NAME}") from None
    except json.JSONDecodeError as exc:
        raise AssetError(f"malformed {META_NAME}: {exc}") from None
    category = meta.get("model_cat")
    if category not in CATEGORIES:
        raise AssetError(f"unknown object category {category!r} in {META_NAME}")
    links, joints, meshes = parse_urdf(folder / URDF_NAME)
    if check_meshes:
        for lk, files in meshes.items():
            for f in files:
                if not f.is_file():
                    raise AssetError(f"missing mesh {f.relative_to(folder) if f.is_relative_to(folder) else f} "
                                     f"(link {lk})")
    for j in joints.values():
        if j.type != "fixed" and np.linalg.norm(j.axis) < 1e-9:
            raise AssetError(f"joint {j.name!r} has a zero axis")
    try:
        ann = json.loads((folder / ANNOTATION_NAME).read_text())
    except FileNotFoundError:
        raise AssetError(f"missing {ANNOTATION_NAME}") from None
    except json.JSONDecodeError as exc:
        raise AssetError(f"malformed {ANNOTATION_NAME}: {exc}") from None
    if not isinstance(ann, list):
        raise AssetError(f"{ANNOTATION_NAME} must be a list of link entries")
    parts = []
    for entry in ann:
        if not isinstance(entry, dict) or not entry.get("is_gapart"):
            continue
        name, cls = entry.get("link_name"), entry.get("category")
        if name not in links:
            raise AssetError(f"annotation names link {name!r}, which the URDF lacks")
        if cls not in PART_BY_NAME:
            raise AssetError(f"annotation of link {name!r} has unknown part class {cls!r}")
        bbox = np.asarray(entry.get("bbox"), dtype=np.float64)
        if bbox.shape != (8, 3):
            raise AssetError(f"bbox of link {name!r} has shape {bbox.shape}, not (8, 3)")
        if not np.all(np.isfinite(bbox)):
            raise AssetError(f"bbox of link {name!r} is not finite")
        try:
            R, t, S = box_pose(bbox)
        except ValueError as exc:
            raise AssetError(f"bbox of link {name!r}: {exc}") from None
        if S.min() < 1e-4 or abs(np.linalg.det(R) - 1) > 1e-3 or np.abs(R.T @ R - np.eye(3)).max() > 1e-3:
            raise AssetError(f"bbox of link {name!r} is degenerate or not a right-handed box")
        parts.append(GAPart(str(name), str(cls), bbox, R, t, S))
    if not parts:
        raise AssetError("no GAParts annotated")
    info = ObjectInfo(folder, str(meta.get("object_id", folder.name)), str(category), links, joints, meshes, parts)
    info.rest_pose = rest_poses(links, joints)
    info.visuals = parse_visuals(folder / URDF_NAME)
    return info

"""Read and validate a GAPartNet-format object folder (generated here or from the real dataset).

`read_object(folder)` reads the URDF with yourdfpy (links, joints, meshes), the annotations and `meta.json`,
computes every link's rest pose in the world (`pipeline.geometry.kinematics`, yourdfpy's forward kinematics), and
raises `AssetError` with a one-line reason for anything unusable: the importer records that reason in the store's
`skipped` list and goes on with the other objects. The GAPartNet-format checks that yourdfpy does not make
(well-formed XML, named links, joints naming known links, supported joint types, three numbers per vector) are
made on the XML before yourdfpy reads it. Meshes are read with trimesh (`mesh_vertices`).
"""

from __future__ import annotations

import io
import json
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.taxonomy import CATEGORIES, PART_BY_NAME
from pipeline.assets.urdf import ANNOTATION_NAME, META_NAME, URDF_NAME
from pipeline.geometry.boxes import box_pose
from pipeline.geometry.kinematics import JOINT_TYPES, Joint, JointChain, link_poses


class AssetError(ValueError):
    """An object folder that cannot be used, with the reason."""


JointInfo = Joint
"""A URDF joint (`pipeline.geometry.kinematics.Joint`): name, type, parent, child, `origin` (4,4) parent-link ->
child-link transform at q = 0, `axis` (3,) in the child frame, `limit`."""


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
    """A parsed object folder (a `pipeline.geometry.kinematics.KinematicTree`: `links` and `joints`)."""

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


def _check_floats(text: str | None, n: int) -> None:
    """The GAPartNet-format check of a vector attribute: absent, or exactly `n` numbers."""
    if text is None:
        return
    try:
        vals = [float(v) for v in text.split()]
    except ValueError:
        raise AssetError(f"expected {n} numbers, got {text!r}") from None
    if len(vals) != n:
        raise AssetError(f"expected {n} numbers, got {text!r}")


def _check_origin(el: ET.Element | None) -> None:
    if el is not None:
        _check_floats(el.get("rpy"), 3)
        _check_floats(el.get("xyz"), 3)


def _check_urdf_xml(path: Path) -> tuple[bytes, set[str]]:
    """Make the format checks yourdfpy does not make, on the XML; return the document for yourdfpy and the names
    of the joints whose <axis> has no xyz (GAPartNet reads that as a zero axis, yourdfpy as x)."""
    try:
        root = ET.parse(path).getroot()
    except FileNotFoundError:
        raise AssetError(f"missing {path.name}") from None
    except ET.ParseError as exc:
        raise AssetError(f"malformed URDF {path.name}: {exc}") from None
    if root.tag != "robot":
        raise AssetError(f"malformed URDF {path.name}: root element is <{root.tag}>, not <robot>")
    links = []
    for lk in root.findall("link"):
        name = lk.get("name")
        if not name:
            raise AssetError("malformed URDF: a <link> without a name")
        links.append(name)
    no_xyz = set()
    for j in root.findall("joint"):
        parent, child = j.find("parent"), j.find("child")
        if parent is None or child is None:
            raise AssetError(f"malformed URDF: joint {j.get('name')!r} lacks parent or child")
        if parent.get("link") not in links or child.get("link") not in links:
            raise AssetError(f"malformed URDF: joint {j.get('name')!r} names an unknown link")
        jt = j.get("type", "")
        if jt not in JOINT_TYPES:
            raise AssetError(f"unsupported joint type {jt!r} in joint {j.get('name')!r}")
        if not j.get("name"):
            raise AssetError("malformed URDF: a <joint> without a name")
        _check_origin(j.find("origin"))
        ax = j.find("axis")
        if ax is not None:
            _check_floats(ax.get("xyz"), 3)
            if ax.get("xyz") is None:
                no_xyz.add(str(j.get("name")))
    for lk in root.findall("link"):
        for vis in lk.findall("visual"):
            mesh = vis.find("geometry/mesh")
            if mesh is not None:
                _check_origin(vis.find("origin"))
                _check_floats(mesh.get("scale"), 3)
    if root.get("name") is None:
        root.set("name", "")  # yourdfpy needs the attribute
    return ET.tostring(root), no_xyz


def _mesh_file(folder: Path, mesh: Any) -> Path:
    return folder / (mesh.filename or "")


def _visual_item(folder: Path, vis: Any) -> tuple[Path, np.ndarray, np.ndarray]:
    origin = np.eye(4) if vis.origin is None else np.array(vis.origin, dtype=np.float64)
    scale = np.ones(3) if vis.geometry.mesh.scale is None else np.array(vis.geometry.mesh.scale, dtype=np.float64)
    return _mesh_file(folder, vis.geometry.mesh), origin, scale


def load_urdf(path: Path) -> Any:
    """The URDF at `path` as a yourdfpy model (`yourdfpy.URDF`, no scene graph, no meshes), after the
    GAPartNet-format checks; raises AssetError."""
    return _load(path)[0]


def _load(path: Path) -> tuple[Any, set[str]]:
    import yourdfpy

    data, no_xyz = _check_urdf_xml(path)
    try:
        urdf = yourdfpy.URDF.load(io.BytesIO(data), build_scene_graph=False, load_meshes=False)
    except Exception as exc:  # noqa: BLE001 - any reason yourdfpy cannot read it makes the folder unusable
        raise AssetError(f"malformed URDF {path.name}: {type(exc).__name__}: {exc}") from None
    return urdf, no_xyz


def _joint(j: Any, no_xyz: set[str]) -> JointInfo:
    if j.type == "continuous":
        limit = (-np.pi, np.pi)
    elif j.limit is None:
        limit = (0.0, 0.0)
    else:
        limit = (float(j.limit.lower or 0.0), float(j.limit.upper or 0.0))
    axis = np.zeros(3) if j.name in no_xyz else np.array(j.axis, dtype=np.float64)
    origin = np.eye(4) if j.origin is None else np.array(j.origin, dtype=np.float64)
    return JointInfo(str(j.name), str(j.type), str(j.parent), str(j.child), origin, axis, limit)


def parse_urdf(path: Path) -> tuple[list[str], dict[str, JointInfo], dict[str, list[Path]]]:
    """Links, joints (by child) and each link's mesh files (visual, then collision) of a URDF."""
    urdf, no_xyz = _load(path)
    return _model(path, urdf, no_xyz)[:3]


def _model(path: Path, urdf: Any, no_xyz: set[str]) -> tuple[list[str], dict[str, JointInfo], dict[str, list[Path]],
                                                            dict[str, list[tuple[Path, np.ndarray, np.ndarray]]]]:
    folder = path.parent
    links = [str(lk.name) for lk in urdf.robot.links]
    meshes: dict[str, list[Path]] = {}
    visuals: dict[str, list[tuple[Path, np.ndarray, np.ndarray]]] = {}
    for lk in urdf.robot.links:
        meshes[lk.name] = [_mesh_file(folder, g.geometry.mesh) for g in [*lk.visuals, *lk.collisions]
                           if g.geometry is not None and g.geometry.mesh is not None]
        visuals[lk.name] = [_visual_item(folder, v) for v in lk.visuals
                            if v.geometry is not None and v.geometry.mesh is not None]
    joints = {str(j.child): _joint(j, no_xyz) for j in urdf.robot.joints}
    return links, joints, meshes, visuals


def parse_visuals(path: Path) -> dict[str, list[tuple[Path, np.ndarray, np.ndarray]]]:
    """link -> [(visual mesh file, (4,4) origin in the link frame, (3,) scale)] of a URDF."""
    urdf, no_xyz = _load(path)
    return _model(path, urdf, no_xyz)[3]


def rest_poses(links: list[str], joints: dict[str, JointInfo]) -> dict[str, np.ndarray]:
    """Every link's (4,4) world transform at q = 0 (roots at identity), metres."""
    try:
        return link_poses(JointChain(list(links), dict(joints)), {})
    except ValueError as exc:
        raise AssetError(f"malformed URDF: {exc}") from None


def mesh_vertices(path: Path) -> np.ndarray:
    """(V,3) float64 vertices of a mesh file (OBJ here), in the file's unit (metres), read with trimesh.

    trimesh keeps the file's vertex order within one material; a file with several `usemtl` materials comes back
    grouped by material (the same vertices, another order)."""
    import trimesh

    mesh = trimesh.load(Path(path), force="mesh", process=False)
    if not isinstance(mesh, trimesh.Trimesh):
        raise AssetError(f"{Path(path).name} holds no triangle mesh")
    return np.asarray(mesh.vertices, dtype=np.float64).reshape(-1, 3)


def read_object(folder: Path | str, check_meshes: bool = True) -> ObjectInfo:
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
    urdf, no_xyz = _load(folder / URDF_NAME)
    links, joints, meshes, visuals = _model(folder / URDF_NAME, urdf, no_xyz)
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
    info.visuals = visuals
    return info

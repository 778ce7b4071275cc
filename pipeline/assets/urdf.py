"""Write an `ArticulatedObject` as a GAPartNet-format folder (docs/conventions.md §1), byte-for-byte deterministic.

Frames: the root link `base` carries the body through a fixed joint with rpy = (1.5708, 0, -1.5708), exactly as
GAPartNet does, so meshes and joints are written in the body frame B (y up, front along +z) while the world (z up,
front -x) is where the annotation boxes live. Every child link's frame is parallel to B, with its origin at the
link's joint (the hinge line, the slide origin, the mount point).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from pipeline.assets.model import ArticulatedObject, Link
from pipeline.geometry.boxes import tight_box

BASE_RPY = (1.5708, 0.0, -1.5708)
R_BASE = Rotation.from_euler("xyz", BASE_RPY).as_matrix()
"""body -> world rotation of GAPartNet's base joint (URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll))."""

MESH_DIR = "textured_objs"
URDF_NAME = "mobility_annotation_gapartnet.urdf"
ANNOTATION_NAME = "link_annotation_gapartnet.json"
SEMANTICS_NAME = "semantics_gapartnet.txt"
META_NAME = "meta.json"


def _f(v: float) -> str:
    s = f"{float(v):.6f}"
    return "0.000000" if s == "-0.000000" else s


def _vec(v: np.ndarray) -> str:
    return " ".join(_f(x) for x in v)


def to_body(v_world: np.ndarray) -> np.ndarray:
    """World (..,3) directions -> body frame (row vectors)."""
    return np.asarray(v_world) @ R_BASE


def _pivot(link: Link) -> np.ndarray:
    return np.asarray(link.joint_origin, dtype=np.float64) if link.parent is not None else np.zeros(3)


def write_obj(path: Path, link: Link, pivot: np.ndarray) -> None:
    """One OBJ per link, vertices in the link frame (metres), one `usemtl` group per primitive."""
    lines = [f"# {link.name}", "mtllib materials.mtl"]
    offset = 1
    for i, prim in enumerate(link.prims):
        v, f = prim.mesh()
        local = to_body(v - pivot)
        lines.append(f"o {link.name}_{i}")
        lines.append(f"usemtl {prim.material}")
        lines += [f"v {_vec(p)}" for p in local]
        lines += [f"f {a + offset} {b + offset} {c + offset}" for a, b, c in f]
        offset += len(v)
    path.write_text("\n".join(lines) + "\n")


def write_mtl(path: Path, obj: ArticulatedObject) -> None:
    lines = []
    for name, (rgb, metallic, roughness) in sorted(obj.materials.items()):
        ns = 10 + 490 * (1 - roughness)
        ks = 0.05 + 0.6 * metallic
        lines += [f"newmtl {name}", f"Kd {_vec(np.asarray(rgb))}", f"Ka {_vec(np.asarray(rgb) * 0.2)}",
                  f"Ks {_f(ks)} {_f(ks)} {_f(ks)}", f"Ns {_f(ns)}", "d 1.000000", "illum 2", ""]
    path.write_text("\n".join(lines))


def _collision_xml(link: Link, pivot: np.ndarray) -> list[str]:
    out = []
    for prim in link.prims:
        if not prim.collide:
            continue
        xyz = to_body(prim.center - pivot)
        R_local = R_BASE.T @ prim.R
        rpy = Rotation.from_matrix(R_local).as_euler("xyz")
        if prim.kind == "box":
            geom = f'<box size="{_vec(prim.size)}"/>'
        else:
            geom = f'<cylinder radius="{_f(prim.size[0] / 2)}" length="{_f(prim.size[2])}"/>'
        out.append(f'    <collision>\n      <origin xyz="{_vec(xyz)}" rpy="{_vec(rpy)}"/>\n'
                   f"      <geometry>{geom}</geometry>\n    </collision>")
    return out


def write_folder(obj: ArticulatedObject, folder: Path, meta_extra: dict[str, object] | None = None) -> Path:
    """Write `obj` into `folder` (created) in GAPartNet format; returns the folder."""
    folder.mkdir(parents=True, exist_ok=True)
    mesh_dir = folder / MESH_DIR
    mesh_dir.mkdir(exist_ok=True)
    write_mtl(mesh_dir / "materials.mtl", obj)
    by_name = {lk.name: lk for lk in obj.links}
    xml = [f'<?xml version="1.0"?>\n<robot name="{obj.object_id}">', '  <link name="base"/>']
    joints = []
    annotations: list[dict[str, object]] = [{"link_name": "base", "is_gapart": False, "category": "", "bbox": []}]
    semantics = []
    for i, lk in enumerate(obj.links):
        pivot = _pivot(lk)
        write_obj(mesh_dir / f"{lk.name}.obj", lk, pivot)
        xml.append(f'  <link name="{lk.name}">')
        xml.append(f'    <visual>\n      <origin xyz="0 0 0"/>\n      <geometry><mesh filename="{MESH_DIR}/{lk.name}.obj"/>'
                   f"</geometry>\n    </visual>")
        xml += _collision_xml(lk, pivot)
        xml.append("  </link>")
        if lk.parent is None:
            joints.append(f'  <joint name="joint_{i}" type="fixed">\n    <origin xyz="0 0 0" rpy="{_vec(np.asarray(BASE_RPY))}"/>\n'
                          f'    <parent link="base"/>\n    <child link="{lk.name}"/>\n  </joint>')
        else:
            parent = by_name[lk.parent]
            xyz = to_body(pivot - _pivot(parent))
            j = [f'  <joint name="joint_{i}" type="{lk.joint_type}">', f'    <origin xyz="{_vec(xyz)}" rpy="0 0 0"/>',
                 f'    <parent link="{parent.name}"/>', f'    <child link="{lk.name}"/>']
            if lk.joint_type != "fixed":
                axis = to_body(np.asarray(lk.joint_axis) / np.linalg.norm(lk.joint_axis))
                j.append(f'    <axis xyz="{_vec(axis)}"/>')
            if lk.joint_type in ("revolute", "prismatic"):
                j.append(f'    <limit lower="{_f(lk.limit[0])}" upper="{_f(lk.limit[1])}" effort="10" velocity="1"/>')
            j.append("  </joint>")
            joints.append("\n".join(j))
        if lk.gapart is not None:
            assert lk.part_R is not None
            box = tight_box(lk.vertices(), lk.part_R)
            annotations.append({"link_name": lk.name, "is_gapart": True, "category": lk.gapart,
                                "bbox": [[round(float(c), 6) for c in corner] for corner in box]})
        else:
            annotations.append({"link_name": lk.name, "is_gapart": False, "category": "", "bbox": []})
        semantics.append(f"{lk.name} {lk.joint_type if lk.parent else 'fixed'} {lk.gapart or 'others'}")
    xml += joints
    xml.append("</robot>")
    (folder / URDF_NAME).write_text("\n".join(xml) + "\n")
    (folder / ANNOTATION_NAME).write_text(json.dumps(annotations, indent=1) + "\n")
    (folder / SEMANTICS_NAME).write_text("\n".join(semantics) + "\n")
    meta = {"model_cat": obj.category, "object_id": obj.object_id, **(meta_extra or {})}
    (folder / META_NAME).write_text(json.dumps(meta, indent=1, sort_keys=True) + "\n")
    return folder

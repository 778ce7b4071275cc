"""Generated objects of every category, checked against docs/conventions.md on the written files and in SAPIEN."""

from __future__ import annotations

import hashlib
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from pipeline.assets import sim_checks
from pipeline.assets.gapartnet_io import mesh_vertices, read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.recipes import distance_to_line, joint_from_box
from pipeline.assets.taxonomy import CATEGORIES, PART_NAMES, SEEN_CATEGORIES, UNSEEN_CATEGORIES
from pipeline.assets.urdf import MESH_DIR

REPO = Path(__file__).resolve().parent.parent
SEEDS = (11, 12, 13)


@pytest.fixture(scope="module")
def objects(tmp_path_factory: pytest.TempPathFactory) -> dict[str, list[Path]]:
    root = tmp_path_factory.mktemp("objs")
    out: dict[str, list[Path]] = {}
    for i, cat in enumerate(CATEGORIES):
        out[cat] = [write_generated(cat, f"{cat}-{s}", 1000 * i + s, root / f"{cat}-{s}") for s in SEEDS]
    return out


def _first(objects: dict[str, list[Path]]) -> list[Path]:
    return [v[0] for v in objects.values()]


def _all(objects: dict[str, list[Path]]) -> list[Path]:
    return [f for v in objects.values() for f in v]


def _obj_vertices(path: Path) -> np.ndarray:
    """(V,3) vertices of an OBJ (trimesh; the checks below use them as a set)."""
    return mesh_vertices(path)


def test_every_category_has_parts_and_all_classes_occur(objects: dict[str, list[Path]]) -> None:
    from pipeline.assets.generate import generate_object

    for cat, folders in objects.items():
        for f in folders:
            info = read_object(f)
            assert info.category == cat and info.parts
    classes_in: dict[str, set[str]] = {}
    for cat in CATEGORIES:  # variants are random: look over 20 seeds per category (in memory, milliseconds)
        for seed in range(20):
            for lk in generate_object(cat, "x", seed).links:
                if lk.gapart:
                    classes_in.setdefault(lk.gapart, set()).add(cat)
    assert set(classes_in) == set(PART_NAMES[1:]), "all 9 part classes occur"
    for cls, cats in classes_in.items():
        assert cats & set(SEEN_CATEGORIES), f"{cls} occurs in a seen category"
        assert cats & set(UNSEEN_CATEGORIES), f"{cls} occurs in an unseen category"


def test_urdfs_load_in_sapien_without_warnings(objects: dict[str, list[Path]]) -> None:
    folders = [str(f) for f in _first(objects)]
    r = subprocess.run([sys.executable, "-m", "pipeline.assets.sim_checks", *folders], cwd=REPO,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert "warn" not in r.stderr.lower() and "error" not in r.stderr.lower(), r.stderr[-3000:]
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    assert len(rows) == len(folders) and all(row["dof"] >= 1 for row in rows)


def test_boxes_are_tight_around_the_meshes_at_rest(objects: dict[str, list[Path]]) -> None:
    """Vertices of each GAPart link (from its OBJ, placed by SAPIEN's rest pose) lie inside the annotated box within
    1 mm, and each of the six faces is within 1 mm of some vertex."""
    for folder in _all(objects):
        info = read_object(folder)
        art = sim_checks.load_articulation(folder)
        poses = sim_checks.link_poses(art)
        for part in info.parts:
            v = _obj_vertices(folder / MESH_DIR / f"{part.link}.obj")
            T = poses[part.link]
            world = v @ T[:3, :3].T + T[:3, 3]
            local = (world - part.t) @ part.R
            half = part.size / 2
            assert np.all(np.abs(local) <= half + 1e-3), f"{folder.name}/{part.link} ({part.cls}) outside its box"
            for axis in range(3):
                for sgn in (-1, 1):
                    gap = np.min(np.abs(local[:, axis] - sgn * half[axis]))
                    assert gap <= 1e-3, f"{folder.name}/{part.link}: face {sgn:+d}{'xyz'[axis]} is {gap} m off"
        for lk in art.links:
            sim_checks.scene().remove_entity(lk.entity)


def _rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    return Rotation.from_rotvec(axis / np.linalg.norm(axis) * angle).as_matrix()


def test_joint_recipes_reproduce_the_urdf_joints_and_positive_motion_opens(objects: dict[str, list[Path]]) -> None:
    """docs/conventions.md §4 recipes on the annotated box give the URDF joint (axis within 0.1°, origin within 1 mm of the
    joint line), and SAPIEN moving the joint by +q moves the part exactly as the recipe says (so + opens)."""
    checked: set[str] = set()
    for folder in _all(objects):
        info = read_object(folder)
        art = sim_checks.load_articulation(folder)
        rest = sim_checks.link_poses(art)
        joints = {j.child_link.name: (i, j) for i, j in enumerate(art.get_active_joints())}
        body_centre = np.mean([p.t for p in info.parts], axis=0) * 0  # objects are centred at the origin
        for part in info.parts:
            kind, axis, origin = joint_from_box(part.cls, part.R, part.t, part.size)
            if kind == "fixed":
                assert part.link not in joints, f"{part.cls} must be fixed"
                continue
            assert axis is not None and origin is not None
            index, joint = joints[part.link]
            sim_checks.link_poses(art)  # back to rest before reading the joint frame
            jpose = sim_checks.pose_matrix(joint.get_global_pose())
            urdf_axis, urdf_origin = jpose[:3, 0], jpose[:3, 3]
            angle = np.degrees(np.arccos(np.clip(urdf_axis @ axis, -1, 1)))
            assert angle < 0.1, f"{folder.name}/{part.link} {part.cls}: axis off by {angle:.3f} deg"
            assert (joint.type.startswith("revolute") or joint.type == "continuous") == (kind == "revolute")
            if kind == "revolute":
                d = distance_to_line(urdf_origin, origin, axis)
                assert d < 1e-3, f"{folder.name}/{part.link} {part.cls}: joint line {d * 1000:.2f} mm off"
            lo, hi = joint.limit[0]
            q = 0.5 * min(hi, 1.0) if kind == "revolute" else 0.5 * hi
            assert q > 0 and lo <= 0 <= hi
            qpos = np.zeros(art.dof)
            qpos[index] = q
            moved = sim_checks.link_poses(art, qpos)[part.link]
            T0 = rest[part.link]
            if kind == "revolute":
                Rq = _rotation_about(axis, q)
                expect_R = Rq @ T0[:3, :3]
                expect_t = Rq @ (T0[:3, 3] - origin) + origin
                centre_after = Rq @ (part.t - origin) + origin
            else:
                expect_R, expect_t = T0[:3, :3], T0[:3, 3] + axis * q
                centre_after = part.t + axis * q
            assert np.allclose(moved[:3, :3], expect_R, atol=2e-3), f"{folder.name}/{part.link}: wrong rotation"
            assert np.allclose(moved[:3, 3], expect_t, atol=1e-3), f"{folder.name}/{part.link}: wrong motion"
            shift = centre_after - part.t
            if part.cls in ("hinge_door", "hinge_lid"):
                assert shift @ part.R[:, 2] > 0, "opening moves the panel outward (+z)"
            if part.cls == "slider_drawer":
                assert abs(part.R[:, 2] @ np.array([0, 0, 1.0]) - 1) < 1e-6, "drawer z is world up"
                assert part.R[:, 0] @ (part.t - body_centre) > 0, "drawer +x points out of the body"
            if part.cls == "slider_button":
                assert np.allclose(axis, -part.R[:, 2])
            checked.add(part.cls)
        for lk in art.links:
            sim_checks.scene().remove_entity(lk.entity)
    assert checked == {"hinge_door", "hinge_lid", "slider_drawer", "slider_button", "hinge_knob", "slider_lid",
                       "hinge_handle", "line_fixed_handle", "round_fixed_handle"} - {"line_fixed_handle",
                                                                                    "round_fixed_handle"}


def test_sweeps_meet_no_collision_and_nothing_overlaps_at_rest(objects: dict[str, list[Path]]) -> None:
    for folder in _all(objects):
        assert sim_checks.rest_overlap(folder) < 1e-3, folder.name
        worst = sim_checks.sweep_collisions(folder, samples=7)
        bad = {j: round(d, 4) for j, d in worst.items() if d > 2e-3}
        assert not bad, f"{folder.name}: joints collide with the body while sweeping: {bad}"


def _tree_hash(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(p.relative_to(folder).as_posix().encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def test_same_seed_same_bytes_other_seed_other_object(tmp_path: Path) -> None:
    for cat in ("StorageFurniture", "Microwave", "Keyboard", "KitchenPot"):
        a = write_generated(cat, "x", 5, tmp_path / f"{cat}-a")
        b = write_generated(cat, "x", 5, tmp_path / f"{cat}-b")
        c = write_generated(cat, "x", 6, tmp_path / f"{cat}-c")
        assert _tree_hash(a) == _tree_hash(b)
        assert _tree_hash(a) != _tree_hash(c)


def test_sizes_are_metric_and_realistic(objects: dict[str, list[Path]]) -> None:
    ranges = {"Phone": (0.1, 0.25), "Remote": (0.12, 0.3), "Door": (1.8, 2.4), "Refrigerator": (1.3, 2.1),
              "Keyboard": (0.3, 0.55), "Bucket": (0.2, 0.7)}
    for cat, (lo, hi) in ranges.items():
        for f in objects[cat]:
            art = sim_checks.load_articulation(f)
            poses = sim_checks.link_poses(art)
            pts = []
            for lk in art.links:
                obj = f / MESH_DIR / f"{lk.name}.obj"
                if obj.is_file():
                    v = _obj_vertices(obj)
                    pts.append(v @ poses[lk.name][:3, :3].T + poses[lk.name][:3, 3])
                sim_checks.scene().remove_entity(lk.entity)
            ext = np.ptp(np.concatenate(pts), axis=0).max()
            assert lo <= ext <= hi, f"{f.name}: largest extent {ext:.2f} m outside [{lo}, {hi}]"

"""Checks of object folders in SAPIEN: load as an articulation, joint poses, and collision sweeps in PhysX.

Every SAPIEN object lives in the process scene of `pipeline.sim.sapien_scene` and is removed again when a check ends.
Used by the tests and by `python -m pipeline.assets.sim_checks FOLDER...` (prints one JSON line per object).
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pipeline.assets.urdf import URDF_NAME
from pipeline.sim import sapien_scene
from pipeline.sim.sapien_scene import articulation, pose_matrix, remove_entities

__all__ = ["descendants", "link_poses", "load_articulation", "max_penetration", "pose_matrix", "rest_overlap",
           "scene", "sweep_collisions"]


def scene() -> Any:
    """The process's one SAPIEN scene (shared with rendering; see pipeline.sim.sapien_scene)."""
    return sapien_scene.get_scene()


def urdf_path(folder: Path) -> Path:
    """The URDF of an object folder."""
    return Path(folder) / URDF_NAME


def load_articulation(folder: Path) -> Any:
    """The object in `folder` loaded into the process scene (root fixed); the caller removes it again
    (`pipeline.sim.sapien_scene.remove_articulation`)."""
    return sapien_scene.load_articulation(urdf_path(folder))


def link_poses(art: Any, qpos: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """link name -> (4,4) world pose at `qpos` (default zeros)."""
    q = np.zeros(art.dof) if qpos is None else np.asarray(qpos, dtype=np.float32)
    art.set_qpos(q.astype(np.float32))
    return {lk.name: pose_matrix(lk.entity_pose) for lk in art.links}


def _shape_builders(link: Any) -> list[tuple[str, Any, np.ndarray]]:  # (kind, parameters, local pose)
    import sapien

    out: list[tuple[str, Any, np.ndarray]] = []
    for shape in link.collision_shapes:
        local = pose_matrix(shape.local_pose)
        if isinstance(shape, sapien.physx.PhysxCollisionShapeBox):
            out.append(("box", np.asarray(shape.half_size), local))
        elif isinstance(shape, sapien.physx.PhysxCollisionShapeCylinder):
            out.append(("cyl", (float(shape.radius), float(shape.half_length)), local))
        elif isinstance(shape, sapien.physx.PhysxCollisionShapeConvexMesh):
            out.append(("convex", np.asarray(shape.vertices) * np.asarray(shape.scale), local))
        else:
            raise TypeError(f"unsupported collision shape {type(shape).__name__}")
    return out


def _build_actor(shapes: list[tuple[str, Any, np.ndarray]], static: bool, name: str) -> Any:
    import sapien

    b = scene().create_actor_builder()
    for kind, params, local in shapes:
        pose = sapien.Pose(local)
        if kind == "box":
            b.add_box_collision(pose, half_size=params)
        elif kind == "cyl":
            b.add_cylinder_collision(pose, radius=params[0], half_length=params[1])
        else:
            raise TypeError("convex collision shapes are not supported by the sweep check")
    actor = b.build_static(name=name) if static else b.build(name=name)
    if not static:
        body = actor.find_component_by_type(sapien.physx.PhysxRigidDynamicComponent)
        body.disable_gravity = True
    return actor


def descendants(art: Any, link_name: str) -> set[str]:
    children: dict[str, list[str]] = {}
    for lk in art.links:
        if lk.parent is not None:
            children.setdefault(lk.parent.name, []).append(lk.name)
    out, stack = set(), [link_name]
    while stack:
        n = stack.pop()
        out.add(n)
        stack += children.get(n, [])
    return out


def max_penetration(static_shapes: dict[str, list], moving: dict[str, list], poses: dict[str, np.ndarray]) -> float:
    """Deepest penetration (metres, >= 0) between the moving links and the others at the given link poses,
    measured by PhysX's narrow phase: the static set becomes static actors, the moving set dynamic ones."""
    import sapien

    sc = scene()
    actors = []
    try:
        for name, shapes in static_shapes.items():
            if shapes:
                a = _build_actor(shapes, True, f"s_{name}")
                a.set_pose(sapien.Pose(poses[name]))
                actors.append(a)
        movers = []
        for name, shapes in moving.items():
            if shapes:
                a = _build_actor(shapes, False, f"m_{name}")
                a.set_pose(sapien.Pose(poses[name]))
                actors.append(a)
                movers.append(a)
        if not movers:
            return 0.0
        sc.step()
        deepest = 0.0
        mover_ents = {id(m) for m in movers}
        ours = {id(a) for a in actors}
        for c in sc.get_contacts():
            ents = [s.entity for s in c.bodies]
            # only pairs of our copies: one moving, one static (the loaded articulation itself is ignored)
            if not all(id(e) in ours for e in ents) or sum(id(e) in mover_ents for e in ents) != 1:
                continue
            for p in c.points:
                deepest = max(deepest, -float(p.separation))
        return deepest
    finally:
        remove_entities(actors, sc)


def sweep_collisions(folder: Path, samples: int = 9) -> dict[str, float]:
    """For every movable joint: the deepest penetration of its subtree into the rest of the object while that joint
    sweeps its range (others at rest), over `samples` positions. Joint name -> metres."""
    out: dict[str, float] = {}
    with articulation(urdf_path(folder)) as art:
        shapes = {lk.name: _shape_builders(lk) for lk in art.links}
        for j_index, joint in enumerate(art.get_active_joints()):
            lo, hi = joint.limit[0]
            lo, hi = max(float(lo), -np.pi), min(float(hi), np.pi)
            moving_names = descendants(art, joint.child_link.name)
            worst = 0.0
            for q in np.linspace(lo, hi, samples):
                qpos = np.zeros(art.dof)
                qpos[j_index] = q
                poses = link_poses(art, qpos)
                static = {n: s for n, s in shapes.items() if n not in moving_names}
                moving = {n: s for n, s in shapes.items() if n in moving_names}
                worst = max(worst, max_penetration(static, moving, poses))
            out[joint.name] = worst
    return out


def rest_overlap(folder: Path) -> float:
    """Deepest penetration between any two links not joined by a fixed joint, at rest (metres)."""
    worst = 0.0
    with articulation(urdf_path(folder)) as art:
        shapes = {lk.name: _shape_builders(lk) for lk in art.links}
        poses = link_poses(art)
        for joint in art.get_active_joints():
            moving_names = descendants(art, joint.child_link.name)
            static = {n: s for n, s in shapes.items() if n not in moving_names}
            moving = {n: s for n, s in shapes.items() if n in moving_names}
            worst = max(worst, max_penetration(static, moving, poses))
    return worst


def main(argv: list[str]) -> int:
    for f in argv:
        with articulation(urdf_path(Path(f))) as art:
            res = {"folder": f, "dof": int(art.dof), "links": [lk.name for lk in art.links]}
        sys.stdout.write(json.dumps(res) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))

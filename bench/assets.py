"""Objects generated per second and SAPIEN URDF load time per object, on the `quick` profile's object list."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from bench.common import report
from pipeline.assets.generate import write_generated
from pipeline.seeding import derive_seed
from schemas import get_profile

MINIMAL_URDF = """<?xml version="1.0"?>
<robot name="ref"><link name="base"/><link name="a"><collision><geometry><box size="0.1 0.1 0.1"/></geometry>
</collision></link><joint name="j" type="revolute"><parent link="base"/><child link="a"/><axis xyz="0 0 1"/>
<limit lower="0" upper="1" effort="1" velocity="1"/></joint></robot>
"""


def _quick_specs() -> list[tuple[str, str]]:
    from tasks.assets import GenerateAssets

    return [(c, o) for c, o, _ in GenerateAssets(profile="quick").object_specs()]


def run() -> list[dict[str, Any]]:
    from pipeline.assets import sim_checks

    rows = []
    specs = _quick_specs()
    p = get_profile("quick")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        folders = [write_generated(c, o, derive_seed(p.seed, "assets", o), Path(tmp) / o) for c, o in specs]
        dt = time.perf_counter() - t0
        rows.append(report("objects generated per second (quick profile)", len(folders) / dt, "obj/s",
                           f"{len(folders)} objects in {dt:.2f} s"))
        ref = Path(tmp) / "ref.urdf"
        ref.write_text(MINIMAL_URDF)
        scene = sim_checks.scene()
        loader = scene.create_urdf_loader()
        loader.fix_root_link = True

        def load(path: Path) -> float:
            t = time.perf_counter()
            art = loader.load(str(path))
            dt = time.perf_counter() - t
            for lk in art.links:
                scene.remove_entity(lk.entity)
            return dt

        load(ref)  # warm-up
        t_ref = min(load(ref) for _ in range(5))
        times = [load(f / "mobility_annotation_gapartnet.urdf") for f in folders]
        mean = sum(times) / len(times)
        rows.append(report("SAPIEN URDF load per object (quick profile)", mean * 1000, "ms",
                           f"one-box URDF {t_ref * 1000:.1f} ms", mean / t_ref))
    return rows

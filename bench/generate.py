"""Built-in generator throughput at 800x800 and at the 2D teacher's input size (224x224), against one SAPIEN
capture of the same view at the same size, measured in the same run."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from bench.common import report
from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.generate import write_generated
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.generate.builtin import generate_builtin
from pipeline.render.object_views import RenderSpec, render_object

TEACHER_SIZE = 224  # H1 of the seed's supplementary material


def run() -> list[dict[str, Any]]:
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = write_generated("Microwave", "gb", 5, Path(tmp) / "gb")
        info = read_object(folder)
        for size in (800, TEACHER_SIZE):
            spec = RenderSpec("gb", "Microwave", str(folder), 4, size, 35.0, 2)
            render_object(spec)  # warm-up
            t0 = time.perf_counter()
            arrays, meta = render_object(spec)
            t_render = (time.perf_counter() - t0) / 4
            cls = np.zeros(len(meta["link_names"]), np.int64)
            for p in info.parts:
                cls[meta["link_names"].index(p.link)] = PART_BY_NAME[p.cls].id
            n = 8
            t0 = time.perf_counter()
            for i in range(n):
                generate_builtin(arrays["depth"][i % 4], arrays["link_seg"][i % 4], arrays["K"][i % 4], cls,
                                 "Microwave", i)
            t_gen = (time.perf_counter() - t0) / n
            rows.append(report(f"builtin generator {size}x{size}", 1 / t_gen, "img/s",
                               f"SAPIEN render of the same view {1 / t_render:.1f} views/s", t_render / t_gen))
    return rows

"""End of set-up: check that SAPIEN can open a rendering device and take one picture.

Exits non-zero with what to install when it cannot (usually: Mesa's Vulkan CPU driver is too old or missing).
"""

from __future__ import annotations

import logging
import sys
import time

log = logging.getLogger("check_render")

ADVICE = """SAPIEN could not open a rendering device.
  SAPIEN 3 renders on a CPU through Mesa's lavapipe Vulkan driver, version 24.3 or newer.
  - Debian 13: apt-get install mesa-vulkan-drivers libvulkan1
  - Debian 12: add bookworm-backports to apt's sources, then
               apt-get install -t bookworm-backports mesa-vulkan-drivers libvulkan1
  (`bash scripts/setup-system.sh` does exactly this.) Check with: vulkaninfo --summary (package vulkan-tools).
  On a GPU machine, install the GPU vendor's Vulkan driver instead."""


def main() -> int:
    logging.basicConfig(level=logging.INFO, format="[check-render] %(message)s")
    t0 = time.perf_counter()
    try:
        import numpy as np
        import sapien

        scene = sapien.Scene()
        scene.set_ambient_light([0.6, 0.6, 0.6])
        builder = scene.create_actor_builder()
        builder.add_box_visual(half_size=[0.2, 0.2, 0.2])
        builder.build_static(name="box")
        cam = scene.add_camera("cam", 64, 64, np.deg2rad(35.0), 0.01, 10.0)
        cam.entity.set_pose(sapien.Pose([-1.5, 0.0, 0.0]))
        scene.update_render()
        cam.take_picture()
        pos = cam.get_picture("Position")
    except Exception as exc:  # noqa: BLE001 - report any failure with the advice
        log.error("%s: %s", type(exc).__name__, exc)
        log.error(ADVICE)
        return 1
    fg = int((pos[..., 3] < 1).sum())
    if fg == 0:
        log.error("SAPIEN rendered an empty picture (no foreground pixels).\n%s", ADVICE)
        return 1
    log.info("ok: SAPIEN %s rendered a test picture (%d foreground px) in %.1f s", sapien.__version__, fg,
             time.perf_counter() - t0)
    return 0


if __name__ == "__main__":
    sys.exit(main())

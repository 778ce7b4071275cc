"""GenerateImages' per-object function: K depth-conditioned images of every rendered view of one object."""

from __future__ import annotations

from typing import Any

import numpy as np

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.generate.builtin import generate_builtin
from pipeline.generate.controlnet import generate_controlnet
from pipeline.generate.prompts import view_prompt
from pipeline.seeding import derive_seed


def link_classes(folder: str, link_names: list[str]) -> np.ndarray:
    """(L,) GAPart class id of each link in `link_names` order (0 = not a part)."""
    info = read_object(folder)
    cls = np.zeros(len(link_names), np.int64)
    for part in info.parts:
        if part.link in link_names:
            cls[link_names.index(part.link)] = PART_BY_NAME[part.cls].id
    return cls


def generate_object(folder: str, object_id: str, category: str, link_names: np.ndarray, depth: np.ndarray,
                    link_seg: np.ndarray, K: np.ndarray, view_numbers: np.ndarray, variants: int, seed: int,
                    backend: str = "builtin", controlnet_dir: str = "", steps: int = 20
                    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Every variant of every view of one object.

    depth (V,H,W) metres, link_seg (V,H,W) int16 (-1 background), K (V,3,3), view_numbers (V,) the views' numbers
    within the object; link_names (L,) padded with ""; `seed` the root seed: variant k of view v draws with
    derive_seed(seed, "generate", "<object>/<view number>/<k>").
    Returns rgb (V,K,H,W,3) uint8 pixel-aligned with the renders, prompt (V,K) str, seed (V,K) int64.
    """
    cls = link_classes(folder, [str(s) for s in link_names if s])
    n, (h, w) = len(view_numbers), depth.shape[1:]
    rgb = np.zeros((n, variants, h, w, 3), np.uint8)
    prompts = np.empty((n, variants), dtype=object)
    seeds = np.zeros((n, variants), np.int64)
    for i in range(n):
        for k in range(variants):
            s = seeds[i, k] = derive_seed(seed, "generate", f"{object_id}/{int(view_numbers[i])}/{k}")
            if backend == "builtin":
                rgb[i, k], prompts[i, k] = generate_builtin(depth[i], link_seg[i], K[i], cls, category, s)
            else:
                prompts[i, k] = view_prompt(np.random.default_rng(s), category, link_seg[i], cls).text
                rgb[i, k] = generate_controlnet(controlnet_dir, depth[i], prompts[i, k], s, steps)
    return {"rgb": rgb, "prompt": prompts.astype(str), "seed": seeds}, {}

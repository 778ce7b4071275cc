"""GenerateImages: K depth-conditioned images per rendered view (the `generated` store of DESIGN.md).

Arrays: `rgb` (V,K,H,W,3) uint8, pixel-aligned with the `render` store's views (same V, same order), `prompt` (V,K),
`seed` (V,K). Attributes: `backend`, the root `seed`. Views skipped upstream are skipped here with the same reason.
Backends: `builtin` (default, offline, `pipeline/generate/builtin.py`) and `controlnet` (local weights only,
`[GenerateImages] controlnet_dir` in luigi.cfg or `--controlnet-dir`).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import luigi
import numpy as np
import zarr

from pipeline.assets.gapartnet_io import read_object
from pipeline.assets.taxonomy import PART_BY_NAME
from pipeline.generate.builtin import generate_builtin
from pipeline.generate.controlnet import check_model_dir, generate_controlnet
from pipeline.generate.prompts import make_prompt
from pipeline.seeding import derive_seed
from schemas import StageMeta, register_stage_meta
from stores import Store, StoreWriter
from stores.fspath import materialise
from tasks.base import StageTask, views_by_object
from tasks.render import Render


@register_stage_meta
class GeneratedMeta(StageMeta):
    STAGE = "generated"
    backend: str
    variants: int
    controlnet_dir: str = ""
    steps: int = 0


def link_classes(folder: str, link_names: list[str]) -> np.ndarray:
    """(L,) GAPart class id of each link in `link_names` order (0 = not a part)."""
    info = read_object(materialise(folder))
    cls = np.zeros(len(link_names), np.int64)
    for part in info.parts:
        if part.link in link_names:
            cls[link_names.index(part.link)] = PART_BY_NAME[part.cls].id
    return cls


def generate_object(job: dict[str, Any]) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Worker: every variant of every view of one object."""
    r: Any = zarr.open_group(job["render_path"], mode="r")
    o = job["object"]
    names = [str(s) for s in r["link_names"][o] if s]
    cls = link_classes(str(r["path"][o]), names)
    category, object_id = str(r["category"][o]), str(r["object_id"][o])
    k_var = job["variants"]
    h, w = r["depth"].shape[1:]
    views = job["views"]
    rgb = np.zeros((len(views), k_var, h, w, 3), np.uint8)
    prompts = np.empty((len(views), k_var), dtype=object)
    seeds = np.zeros((len(views), k_var), np.int64)
    for i, v in enumerate(views):
        depth, seg, K = r["depth"][v], r["link_seg"][v], r["K"][v]
        for k in range(k_var):
            seed = derive_seed(job["seed"], "generate", f"{object_id}/{int(r['view_index'][v])}/{k}")
            seeds[i, k] = seed
            if job["backend"] == "builtin":
                rgb[i, k], prompts[i, k] = generate_builtin(depth, seg, K, cls, category, seed)
            else:
                present = [int(c) for c in np.unique(cls[np.unique(seg[seg >= 0])]) if c > 0]
                prompts[i, k] = make_prompt(np.random.default_rng(seed), category, present).text
                rgb[i, k] = generate_controlnet(job["controlnet_dir"], depth, prompts[i, k], seed, job["steps"])
    return {"rgb": rgb, "prompt": prompts.astype(str), "seed": seeds}, {"n_views": len(views)}


class GenerateImages(StageTask):
    """Depth-conditioned appearance variants of every rendered view."""

    STAGE = "generated"
    STAGE_VERSION = 1
    CODE = ("pipeline/generate", "tasks/generate.py")
    PROFILE_FIELDS = ("generated_variants",)
    assets_root = luigi.Parameter(default="", description="empty: procedural objects; a folder: import GAPartNet")
    backend = luigi.ChoiceParameter(choices=["builtin", "controlnet"], default="builtin")
    controlnet_dir = luigi.Parameter(default="", description="a local StableDiffusionControlNetPipeline folder")
    steps = luigi.IntParameter(default=20, description="denoising steps of the controlnet backend")

    def upstream(self) -> dict[str, StageTask]:
        return {"render": Render(assets_root=self.assets_root, profile=self.profile, store_root=self.store_root)}

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.backend == "builtin":  # the ControlNet settings do not change builtin images
            params.pop("controlnet_dir", None)
            params.pop("steps", None)
        else:
            params["controlnet_dir"] = str(Path(str(self.controlnet_dir)).expanduser().resolve())
        return params

    def build(self, writer: StoreWriter, inputs: Mapping[str, Store]) -> StageMeta:
        if self.backend == "controlnet":
            check_model_dir(str(self.controlnet_dir))  # fail now, with the setting's name, not in every worker
        r = inputs["render"]
        writer.carry_skipped(r)
        k_var = self.prof.generated_variants
        V, H, W = r["depth"].shape
        view_object = r.read("view_object")
        object_ids = list(r.read("object_id"))
        jobs: list[dict[str, Any]] = []
        keys: list[str] = []
        for o, views in views_by_object(view_object).items():
            jobs.append({"render_path": str(r.path), "object": o, "views": views, "variants": k_var,
                         "backend": str(self.backend), "controlnet_dir": str(self.controlnet_dir),
                         "steps": int(self.steps), "seed": self.seed})
            keys.append(str(object_ids[o]))
        results = self.map_objects(keys, generate_object, jobs, desc=f"generate ({self.backend})")
        rgb = writer.create("rgb", (V, k_var, H, W, 3), np.uint8, ("view", "variant", "row", "col", "channel"),
                            (1, 1, H, W, 3))
        prompt = np.full((V, k_var), "", dtype=object)
        seeds = np.zeros((V, k_var), np.int64)
        for key, job in zip(keys, jobs, strict=True):
            arrays, _ = results[key]
            v0, v1 = job["views"][0], job["views"][-1] + 1  # an object's views are contiguous in the render store
            rgb[v0:v1] = arrays["rgb"]
            prompt[v0:v1] = arrays["prompt"]
            seeds[v0:v1] = arrays["seed"]
        writer.write("prompt", prompt.astype(str), dims=("view", "variant"))
        writer.write("seed", seeds, dims=("view", "variant"))
        writer.attrs["backend"] = str(self.backend)
        writer.attrs["root_seed"] = self.seed
        return GeneratedMeta(backend=str(self.backend), variants=k_var,
                             controlnet_dir=str(self.controlnet_dir) if self.backend == "controlnet" else "",
                             steps=int(self.steps) if self.backend == "controlnet" else 0)

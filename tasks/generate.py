"""GenerateImages: K depth-conditioned images per rendered view, pixel-aligned with the renders (contract
`schemas.stages.GENERATED`, function `pipeline.generate.object_images.generate_object`). Backends: `builtin`
(default, offline) and `controlnet` (local weights only: `[GenerateImages] controlnet_dir` or `--controlnet-dir`)."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import luigi

from pipeline.generate.controlnet import check_model_dir
from pipeline.generate.object_images import generate_object
from schemas import GeneratedMeta, stages
from stores import Store, StoreWriter
from tasks.base import StageTask, views_by_object
from tasks.render import Render
from tasks.runner import Item, PerItemStage


class GenerateImages(PerItemStage):
    """Depth-conditioned appearance variants of every rendered view."""

    contract = stages.GENERATED
    function = generate_object
    PROFILE_FIELDS = ("generated_variants",)
    backend = luigi.ChoiceParameter(choices=["builtin", "controlnet"], default="builtin")
    controlnet_dir = luigi.Parameter(default="", description="a local StableDiffusionControlNetPipeline folder")
    steps = luigi.IntParameter(default=20, description="denoising steps of the controlnet backend")

    def upstream(self) -> dict[str, StageTask]:
        return {"render": self.clone(Render)}

    def own_params(self) -> dict[str, Any]:
        params = super().own_params()
        if self.backend == "builtin":  # the ControlNet settings do not change builtin images
            return {k: v for k, v in params.items() if k not in ("controlnet_dir", "steps")}
        return {**params, "controlnet_dir": str(Path(str(self.controlnet_dir)).expanduser().resolve())}

    def items(self, inputs: Mapping[str, Store]) -> list[Item]:
        if self.backend == "controlnet":
            check_model_dir(str(self.controlnet_dir))  # fail now, with the setting's name, not in every worker
        r = inputs["render"]
        ids, cats, paths, number = (r.read(n) for n in ("object_id", "category", "path", "view_index"))
        out = []
        for o, views in views_by_object(r.read("view_object")).items():
            span = slice(views[0], views[-1] + 1)
            out.append(Item(str(ids[o]), folders=("folder",), args={
                "folder": str(paths[o]), "object_id": str(ids[o]), "category": str(cats[o]),
                "view_numbers": number[span].tolist(), "variants": self.prof.generated_variants, "seed": self.seed,
                "backend": str(self.backend), "controlnet_dir": str(self.controlnet_dir), "steps": int(self.steps)},
                reads={"link_names": ("render", "link_names", o), **{k: ("render", k, span) for k in
                                                                       ("depth", "link_seg", "K")}}))
        return out

    def finish(self, writer: StoreWriter, inputs: Mapping[str, Store], done: Sequence[Item],
               infos: Sequence[dict[str, Any]]) -> GeneratedMeta:
        writer.carry_skipped(inputs["render"])
        writer.attrs.update(backend=str(self.backend), root_seed=self.seed)
        cn = self.backend == "controlnet"
        return GeneratedMeta(backend=str(self.backend), variants=self.prof.generated_variants,
                             controlnet_dir=str(self.controlnet_dir) if cn else "", steps=int(self.steps) if cn else 0)

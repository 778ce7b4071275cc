"""The `controlnet` backend: diffusers' Stable Diffusion ControlNet pipeline with a depth ControlNet, loaded only
from a local directory (never from a hub: offline flags set, `local_files_only=True`).

The directory is a `StableDiffusionControlNetPipeline` saved with `save_pretrained` (model_index.json plus the
sub-folders unet, vae, text_encoder, tokenizer, scheduler and controlnet). Install with `pip install -e .[gen]`.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

log = logging.getLogger(__name__)

REQUIRED = ("model_index.json", "unet", "vae", "text_encoder", "tokenizer", "scheduler", "controlnet")
SETTING = "luigi.cfg [generate] controlnet_dir (or --controlnet-dir)"


class GeneratorConfigError(RuntimeError):
    """The ControlNet backend was asked for but its model directory is missing or incomplete."""


def check_model_dir(model_dir: str | os.PathLike[str] | None) -> Path:
    """The model directory if it is complete; otherwise one clear GeneratorConfigError naming the setting."""
    if not model_dir:
        raise GeneratorConfigError(f"backend 'controlnet' needs a local model directory: set {SETTING}")
    d = Path(model_dir).expanduser()
    if not d.is_dir():
        raise GeneratorConfigError(f"{SETTING} = {str(d)!r} does not exist (weights are never downloaded here)")
    missing = [name for name in REQUIRED if not (d / name).exists()]
    if missing:
        raise GeneratorConfigError(f"{SETTING} = {str(d)!r} is incomplete: it lacks {', '.join(missing)} "
                                   "(expected a StableDiffusionControlNetPipeline saved with save_pretrained)")
    return d


def depth_to_control(depth: np.ndarray) -> np.ndarray:
    """(H,W) metres (0 = background) -> (H,W,3) uint8 control image as depth ControlNets expect: near = bright.
    Inverse depth over the foreground, normalised to [0.2, 1]; background black."""
    fg = depth > 0
    out = np.zeros(depth.shape, np.float64)
    if fg.any():
        inv = 1.0 / depth[fg]
        lo, hi = inv.min(), inv.max()
        out[fg] = 0.2 + 0.8 * (inv - lo) / max(hi - lo, 1e-9)
    img = (out * 255.0 + 0.5).astype(np.uint8)
    return np.repeat(img[..., None], 3, axis=-1)


_PIPELINES: dict[str, Any] = {}


def load_pipeline(model_dir: str | os.PathLike[str]) -> Any:
    """Load (once per process) the pipeline from disk, offline; CUDA when available, else CPU float32."""
    d = check_model_dir(model_dir)
    key = str(d.resolve())
    if key in _PIPELINES:
        return _PIPELINES[key]
    for var in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE", "DIFFUSERS_OFFLINE"):
        os.environ[var] = "1"
    try:
        import torch
        from diffusers import StableDiffusionControlNetPipeline
    except ImportError as exc:  # pragma: no cover - the optional extra is missing
        raise GeneratorConfigError("backend 'controlnet' needs the optional extra: pip install -e '.[gen]'") from exc
    pipe = StableDiffusionControlNetPipeline.from_pretrained(str(d), local_files_only=True, safety_checker=None,
                                                             requires_safety_checker=False)
    device = "cuda" if torch.cuda.is_available() else "cpu"
    pipe = pipe.to(device)
    pipe.set_progress_bar_config(disable=True)
    _PIPELINES[key] = pipe
    log.info("loaded ControlNet pipeline from %s on %s", d, device)
    return pipe


def generate_controlnet(model_dir: str | os.PathLike[str], depth: np.ndarray, prompt: str, seed: int,
                        steps: int = 20, guidance: float = 7.5) -> np.ndarray:
    """One image (H,W,3) uint8 of the view's size from its depth map and a prompt."""
    import torch
    from PIL import Image

    pipe = load_pipeline(model_dir)
    h, w = depth.shape
    gh, gw = max(8, (h // 8) * 8), max(8, (w // 8) * 8)  # the UNet needs multiples of 8
    control = Image.fromarray(depth_to_control(depth)).resize((gw, gh), Image.Resampling.BILINEAR)
    generator = torch.Generator(device="cpu").manual_seed(int(seed) % (2**63))
    out = pipe(prompt, image=control, num_inference_steps=int(steps), guidance_scale=float(guidance), height=gh,
               width=gw, generator=generator, output_type="np")
    img = (np.clip(out.images[0], 0, 1) * 255.0 + 0.5).astype(np.uint8)
    if (gh, gw) != (h, w):
        img = np.asarray(Image.fromarray(img).resize((w, h), Image.Resampling.BICUBIC))
    return img

"""The 2D teacher E2D in plain torch (torchvision and timm are not used: their wheels here replace the CPU torch).

A ResNet-18-shaped encoder (stem at 1/2, max-pool, stages of 64, 128, 256, 512 channels at 1/4 ... 1/32) and a light
feature-pyramid decoder (128 channels) that brings every stage to 1/2 resolution, sums them and widens to 512: a 224x224 crop in, per-pixel 512-d
features at 112x112 out, plus a 2D part-segmentation head (10 classes) for its own training. `load_backbone` can
start it from a checkpoint file the user has on disk (never downloaded)."""

from __future__ import annotations

import logging
from pathlib import Path

import torch
import torch.nn.functional as F
from torch import nn

log = logging.getLogger(__name__)


class BasicBlock(nn.Module):
    def __init__(self, c_in: int, c_out: int, stride: int) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(c_out)
        self.conv2 = nn.Conv2d(c_out, c_out, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(c_out)
        self.down = None if stride == 1 and c_in == c_out else nn.Sequential(
            nn.Conv2d(c_in, c_out, 1, stride, bias=False), nn.BatchNorm2d(c_out))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.bn2(self.conv2(F.relu(self.bn1(self.conv1(x)))))
        return F.relu(y + (x if self.down is None else self.down(x)))


class Encoder2D(nn.Module):
    """(B,3,224,224) rgb in [0,1] -> features (B,512,112,112) and segmentation logits (B,10,112,112)."""

    STAGES = (64, 128, 256, 512)

    def __init__(self, out_dim: int = 512, n_classes: int = 10, width: int = 64, decoder: int = 128) -> None:
        super().__init__()
        widths = [width * k for k in (1, 2, 4, 8)]
        self.stem = nn.Sequential(nn.Conv2d(3, widths[0], 7, 2, 3, bias=False), nn.BatchNorm2d(widths[0]), nn.ReLU())
        stages, c = [], widths[0]
        for i, w in enumerate(widths):
            stages.append(nn.Sequential(BasicBlock(c, w, 1 if i == 0 else 2), BasicBlock(w, w, 1)))
            c = w
        self.stages = nn.ModuleList(stages)
        # the decoder works at `decoder` channels and widens to out_dim last: a 3x3 convolution at 512 channels over
        # 112x112 would cost ~30 GFLOP an image and dominate the step
        self.lateral = nn.ModuleList([nn.Conv2d(w, decoder, 1) for w in widths])
        self.smooth = nn.Sequential(nn.Conv2d(decoder, decoder, 3, 1, 1), nn.BatchNorm2d(decoder), nn.ReLU(),
                                    nn.Conv2d(decoder, out_dim, 1), nn.BatchNorm2d(out_dim), nn.ReLU())
        self.seg = nn.Conv2d(out_dim, n_classes, 1)
        self.out_dim, self.decoder = out_dim, decoder

    def forward(self, rgb: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        x = self.stem(rgb)  # 1/2: the resolution of the output
        size = x.shape[-2:]
        x = F.max_pool2d(x, 3, 2, 1)  # 1/4, as in ResNet-18
        fused = torch.zeros(x.shape[0], self.decoder, *size, dtype=x.dtype, device=x.device)
        for stage, lateral in zip(self.stages, self.lateral, strict=True):
            x = stage(x)
            fused = fused + F.interpolate(lateral(x), size=size, mode="bilinear", align_corners=False)
        features = self.smooth(fused)
        return features, self.seg(features)

    def load_backbone(self, path: str | Path) -> list[str]:
        """Start from a checkpoint on disk (a state dict, or a dict with `state_dict`); keys that do not fit are
        reported and left at their initial values. Returns the keys that were not loaded."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"backbone checkpoint {path} does not exist (it is never downloaded)")
        state = torch.load(path, map_location="cpu", weights_only=True)
        state = state.get("state_dict", state)
        own = self.state_dict()
        fitting = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
        self.load_state_dict(fitting, strict=False)
        missing = sorted(set(own) - set(fitting))
        log.info("backbone %s: %d tensors loaded, %d left as initialised", path, len(fitting), len(missing))
        return missing


class DomainAdaptor(nn.Module):
    """The teacher's 512-d pixel features -> z (one linear layer per pixel): (B,512,H,W) -> (B,z,H,W)."""

    def __init__(self, in_dim: int = 512, feature_dim: int = 16) -> None:
        super().__init__()
        self.proj = nn.Conv2d(in_dim, feature_dim, 1)

    def forward(self, f: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.proj(f)
        return out

    def per_pixel(self, f: torch.Tensor) -> torch.Tensor:
        """The same layer on features listed per pixel: (P,512) -> (P,z)."""
        return F.linear(f, self.proj.weight.flatten(1), self.proj.bias)


class SemanticAdaptor(nn.Module):
    """3D features laid on the crop's 223x223 pixel grid -> 112x112 (one 3x3 convolution, stride 2, padding 1)."""

    def __init__(self, feature_dim: int = 16) -> None:
        super().__init__()
        self.conv = nn.Conv2d(feature_dim, feature_dim, 3, 2, 1)

    def forward(self, grid: torch.Tensor) -> torch.Tensor:
        out: torch.Tensor = self.conv(grid)
        return out

"""An exponential moving average of a network's weights (Polyak averaging), the network `train_perception` keeps
when `weight_average` > 0 (docs/conventions.md §10).

The average is a second copy of the network that no optimiser touches: it starts as a copy of the trained network
at the first step of the first tracked epoch (ScoreNet and the NPCS head switch on then, so nothing is averaged
from their untrained initial weights) and after every later optimisation step moves towards it,
a ← d·a + (1 − d)·w, for every floating-point tensor of the state dict: the parameters and BatchNorm's running
statistics alike. Integer buffers (BatchNorm's step counter) are copied. It changes nothing of the training itself.
"""

from __future__ import annotations

import torch
from torch import nn


@torch.no_grad()
def start_average(average: nn.Module, model: nn.Module) -> None:
    """Set every tensor of `average`'s state dict to `model`'s (the two must have the same architecture)."""
    theirs = model.state_dict()
    for key, mine in average.state_dict().items():
        mine.copy_(theirs[key])


@torch.no_grad()
def update_average(average: nn.Module, model: nn.Module, decay: float) -> None:
    """One step of the moving average: a ← decay·a + (1 − decay)·w for the floating-point tensors of the state
    dicts (parameters and running statistics), integer buffers copied. `decay` in [0, 1]."""
    if not 0.0 <= decay <= 1.0:
        raise ValueError(f"the average's decay must be in [0, 1], got {decay}")
    theirs = model.state_dict()
    for key, mine in average.state_dict().items():
        if mine.is_floating_point():
            mine.mul_(decay).add_(theirs[key], alpha=1.0 - decay)
        else:
            mine.copy_(theirs[key])

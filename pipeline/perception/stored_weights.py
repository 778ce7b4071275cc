"""A module's state dict as a training stage stores it: one array per parameter under `weights/<module>/` of the
store's zarr group (written by `tasks.training_stage.TrainingStage.write_run`)."""

from __future__ import annotations

import numpy as np
import torch
import zarr


def read_state(group: zarr.Group, module: str, where: object = "") -> dict[str, torch.Tensor]:
    """The state dict of `module` in `group` (a training store's root group); KeyError naming `where` (the store's
    path, for the message) when it holds none."""
    prefix = f"weights/{module}"
    sub = group.get(prefix)
    state = {} if not isinstance(sub, zarr.Group) else {
        name: torch.from_numpy(np.asarray(arr[...]).copy()) for name, arr in sub.members(max_depth=None)
        if isinstance(arr, zarr.Array)}
    if not state:
        raise KeyError(f"{where or 'the store'} holds no weights of module {module!r}")
    return state

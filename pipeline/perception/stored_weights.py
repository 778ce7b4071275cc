"""A module's state dict as a training stage stores it: one array per parameter under `weights/<module>/` of the
store's zarr group (written by `tasks.training_stage.TrainingStage.write_run`), and the perception network with the
forward settings it was trained with (`network_spec` is what the store's meta records, `perception_network` reads
it back)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, replace
from typing import Any

import numpy as np
import torch
import zarr

from models.perception_net import PerceptionNet
from pipeline.perception.forward import ForwardConfig


def weight_arrays(modules: Mapping[str, torch.nn.Module]) -> dict[str, np.ndarray]:
    """Every module's state dict as the arrays a training store holds, by name `weights/<module>/<key>` (what
    `read_state` reads back)."""
    return {f"weights/{module}/{key}": t.detach().cpu().numpy() for module, m in modules.items()
            for key, t in m.state_dict().items()}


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


def network_spec(net: PerceptionNet, cfg: ForwardConfig) -> dict[str, Any]:
    """What a perception store's meta records of its network beside the weights: the shape (feature_dim,
    levels) and the forward path's settings, so that inference builds the same network and takes the same path
    (`perception_network`)."""
    return {"feature_dim": int(net.feature_dim), "levels": int(net.levels), "forward": asdict(cfg)}


def perception_network(group: zarr.Group, meta: Mapping[str, Any], where: object = "",
                       device: str | torch.device = "cpu") -> tuple[PerceptionNet, ForwardConfig]:
    """The trained network of a perception store (root group `group`, stage meta `meta`), in eval mode on
    `device`, and the forward settings it was trained with, for inference: every proposal kept
    (`max_proposals` None). Stores written before the meta held `levels` / `forward` get the defaults."""
    net = PerceptionNet(int(meta.get("feature_dim", 16)), int(meta.get("levels", 7)))
    net.load_state_dict(read_state(group, "net", where))
    fields = {k: v for k, v in dict(meta.get("forward") or {}).items() if k in ForwardConfig.__dataclass_fields__}
    return net.to(device).eval(), replace(ForwardConfig(**fields), max_proposals=None)


_NETS: dict[tuple[str, str], tuple[PerceptionNet, ForwardConfig]] = {}


def cached_network(perception_path: str, meta: Mapping[str, Any], device: str | torch.device = "cpu"
                   ) -> tuple[PerceptionNet, ForwardConfig]:
    """`perception_network` of the committed perception store at `perception_path` (its stage verified it before
    the items started), read once per process, store and device: what a per-item function (an episode, an evaluated
    object) uses in a worker."""
    key = (perception_path, str(device))
    got = _NETS.get(key)
    if got is None:
        got = perception_network(zarr.open_group(perception_path, mode="r"), meta, perception_path, device)
        _NETS[key] = got
    return got

"""The episodes of the two learned baselines of Table 2 (docs/conventions.md §12, §13): `where2act` (the trained
Where2act network as an interactive policy, `interaction.interactive_episode`) and `maniskill` (the behaviour-cloned
point-cloud policy, closed loop, `imitation.bc_episode`), each network read once per process and store."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import zarr
from torch import nn

from models.where2act_net import Where2actNet
from pipeline.imitation.bc_episode import run_bc_episode
from pipeline.imitation.bc_training import BCConfig, policy_net
from pipeline.interaction.interactive_episode import run_interactive_episode
from pipeline.interaction.where2act_policy import where2act_policy
from pipeline.manipulation.episode import Episode, EpisodeResult
from pipeline.manipulation.success import SuccessRule
from pipeline.perception.stored_weights import read_state

_NETS: dict[tuple[str, str], nn.Module] = {}


def policy_network(method: str, path: str, meta: Mapping[str, Any]) -> nn.Module:
    """The trained network of a learned baseline's store at `path` (its stage meta's shape fields `meta`), in eval
    mode, read once per process and store."""
    key = (method, path)
    if key not in _NETS:
        if method == "where2act":
            net: nn.Module = Where2actNet(int(meta["feature_dim"]), int(meta["levels"]), int(meta["proposals"]))
        elif method == "maniskill":
            net = policy_net(BCConfig(width=int(meta["width"])))
        else:
            raise ValueError(f"{method!r} is not a learned baseline (where2act, maniskill)")
        net.load_state_dict(read_state(zarr.open_group(path, mode="r"), "net", path))
        _NETS[key] = net.eval()
    return _NETS[key]


def learned_episode(ep: Episode, method: str, path: str, meta: Mapping[str, Any], n_points: int,
                    rule: SuccessRule) -> EpisodeResult:
    """One episode of `method` ('where2act' or 'maniskill') with its network from the store at `path`, on
    `n_points` observed points a decision, in the oracle's scene (`ep.placement`)."""
    net = policy_network(method, path, meta)
    if method == "where2act":
        assert isinstance(net, Where2actNet)
        return run_interactive_episode(ep, where2act_policy(net, float(meta["voxel"]), ep.task, n_points, ep.seed),
                                       rule)
    return run_bc_episode(ep, net, n_points, rule)  # type: ignore[arg-type]

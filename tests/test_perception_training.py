"""The assembled network on real smoke views (the input contract, the batch of labels): a few optimisation steps
lower the total loss, with ScoreNet and the NPCS head switched on."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

import stores
from models.perception_net import PerceptionNet
from pipeline.perception.batch_losses import Batch, batch_losses
from pipeline.perception.forward import ForwardConfig
from pipeline.perception.inputs import network_input


@pytest.fixture(scope="module")
def smoke_views(smoke_data: Path) -> Batch:
    root = smoke_data  # read only
    p, a = stores.open("points", root=root), stores.open("annotate", root=root)
    views = [v for v in np.flatnonzero(a.read("view_has_part"))[:4]]
    iv, ii, ic = a.read("inst_view"), a.read("inst_index"), a.read("inst_class")
    parts: dict[str, list[torch.Tensor]] = {k: [] for k in ("xyz", "rgb", "batch", "sem", "ins", "npcs")}
    classes: list[int] = []
    for b, v in enumerate(views):
        xyz, rgb = network_input(p["xyz"][v], p["rgb"][v], p["center"][v], float(p["radius"][v]))
        ins = a["ins"][v]
        parts["xyz"].append(torch.from_numpy(xyz))
        parts["rgb"].append(torch.from_numpy(rgb))
        parts["batch"].append(torch.full((len(xyz),), b))
        parts["sem"].append(torch.from_numpy(a["sem"][v].astype(np.int64)))
        parts["ins"].append(torch.from_numpy(np.where(ins >= 0, ins + len(classes), -1).astype(np.int64)))
        parts["npcs"].append(torch.from_numpy(a["npcs"][v]))
        classes += [int(c) for c in ic[iv == v][np.argsort(ii[iv == v])]]
    return Batch(**{k: torch.cat(v) for k, v in parts.items()}, ins_class=torch.tensor(classes))


def test_a_few_steps_lower_the_loss(smoke_views: Batch) -> None:
    """Warm-up on the point heads (as training does), then every head: the total falls, and ScoreNet and the NPCS
    head receive proposals from the network's own predictions."""
    torch.manual_seed(0)
    net = PerceptionNet(feature_dim=16, levels=4)
    opt = torch.optim.Adam(net.parameters(), lr=1e-2)
    totals, npcs_terms = [], []
    cfg = ForwardConfig(radius=0.06, min_points=3, max_proposals=64)
    for step in range(30):
        warm = step >= 20
        terms = batch_losses(net, smoke_views, warm, cfg)
        total = sum(terms.values())
        opt.zero_grad()
        total.backward()
        opt.step()
        totals.append(float(total.detach()))
        if warm:
            npcs_terms.append(float(terms["npcs"].detach()))
    assert set(terms) == {"sem", "offset_l1", "offset_dir", "score", "npcs"}
    assert all(np.isfinite(float(t.detach())) for t in terms.values())
    assert np.mean(totals[18:20]) < 0.8 * np.mean(totals[:2]), totals
    assert float(terms["score"].detach()) > 0 and max(npcs_terms) > 0, ("ScoreNet and the NPCS head were trained", npcs_terms)


def _shell(n: int, seed: int = 0) -> torch.Tensor:
    """(n,3) a partial view's worth of surface in the unit ball: the front half of a sphere of radius 0.9."""
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d[:, 2] = -np.abs(d[:, 2])
    return torch.from_numpy((0.9 * d).astype(np.float32))


@pytest.mark.parametrize("name", ["smoke", "quick", "paper"])
def test_the_deepest_unet_level_is_not_degenerate(name: str) -> None:
    """The profile's UNet depth at its voxel size leaves more than a handful of voxels per view at the deepest
    level (quick's voxel 0.03 with the seed's 7 levels left one; at paper's 0.02 the seed's seventh level holds
    6-8 on real views, 4 here)."""
    from pipeline.perception.voxels import voxelize
    from schemas.profile import get_profile

    p = get_profile(name)
    xyz = _shell(p.n_points)
    idx, _, _ = voxelize(xyz, xyz, p.voxel_size)
    deepest = len(torch.unique(idx[:, 1:].long() // 2 ** (p.unet_levels - 1), dim=0))
    assert deepest >= 12, deepest
    assert len(torch.unique(idx[:, 1:].long() // 2 ** 6, dim=0)) < 16, "the seed's depth would be degenerate"


def test_a_batch_of_one_view_trains(smoke_views: Batch) -> None:
    """A last batch holding one view (246 % 4 need not be 2) takes a training step with every head on."""
    from pipeline.perception.perception_training import total_loss
    from schemas.profile import get_profile

    one = smoke_views.batch == 0
    ids = torch.unique(smoke_views.ins[one & (smoke_views.ins >= 0)])
    x = Batch(smoke_views.xyz[one], smoke_views.rgb[one], smoke_views.batch[one], smoke_views.sem[one],
              smoke_views.ins[one], smoke_views.npcs[one], smoke_views.ins_class)
    assert len(ids) > 0
    torch.manual_seed(0)
    net = PerceptionNet(16, get_profile("smoke").unet_levels).train()
    loss = total_loss(batch_losses(net, x, True, ForwardConfig(fg_threshold=0.0, max_proposals=16)), 0.0)
    loss.backward()
    assert np.isfinite(float(loss.detach()))

"""spconv on the CPU equals dense 3D convolution, values and gradients, for submanifold, strided and inverse
convolutions at a realistic size (about 40k active voxels) with 2 threads, where spconv's own CPU scatter-add
races (`models/spconv_cpu.py`); the torch convolution loop equals spconv's own CPU loop bit for bit."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
import torch
import torch.nn.functional as F

from models import spconv_cpu
from models.spconv_cpu import sparse_tensor, spconv, spconv_reference

GRID = (40, 40, 40)
C_IN, C_OUT = 4, 6


@pytest.fixture()
def two_threads() -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def _voxels(seed: int = 0) -> tuple[torch.Tensor, torch.Tensor]:
    """(M,4) int64 indices (batch, z, y, x), column-major as `torch.nonzero(...).T.T` gives them, and (M,C) float64
    features: about 60 % of a 40^3 grid, i.e. ~38k voxels."""
    g = torch.Generator().manual_seed(seed)
    occupied = torch.rand(GRID, generator=g) < 0.6
    zyx = torch.nonzero(occupied)
    idx = torch.cat([torch.zeros(len(zyx), 1, dtype=torch.int64), zyx], 1).T.contiguous().T  # column-major
    return idx, torch.randn(len(idx), C_IN, generator=g, dtype=torch.float64)


def _dense(features: torch.Tensor, idx: torch.Tensor, shape: tuple[int, ...]) -> torch.Tensor:
    out = torch.zeros(1, features.shape[1], *shape, dtype=features.dtype)
    z, y, x = idx[:, 1].long(), idx[:, 2].long(), idx[:, 3].long()
    out[0, :, z, y, x] = features.T
    return out


def _at(dense: torch.Tensor, idx: torch.Tensor) -> torch.Tensor:
    return dense[0, :, idx[:, 1].long(), idx[:, 2].long(), idx[:, 3].long()].T


def _dense_weight(conv: torch.nn.Module) -> torch.Tensor:
    """spconv's (out, kz, ky, kx, in) weight as torch's (out, in, kz, ky, kx)."""
    return conv.weight.permute(0, 4, 1, 2, 3)


def test_indices_are_made_contiguous_int32() -> None:
    idx, feats = _voxels()
    assert idx.dtype == torch.int64 and not idx.is_contiguous()
    x = sparse_tensor(feats, idx, GRID, 1)
    assert x.indices.dtype == torch.int32 and x.indices.is_contiguous()
    with pytest.raises(ValueError, match="indices must be"):
        sparse_tensor(feats, idx[:, :3], GRID, 1)


def test_subm_strided_and_inverse_equal_dense_convolution(two_threads: None) -> None:
    torch.manual_seed(0)
    idx, feats = _voxels()
    assert 35_000 < len(idx) < 45_000
    feats.requires_grad_(True)
    subm = spconv.SubMConv3d(C_IN, C_OUT, 3, bias=False, indice_key="s").double()
    down = spconv.SparseConv3d(C_OUT, C_OUT, 2, stride=2, bias=False, indice_key="d").double()
    up = spconv.SparseInverseConv3d(C_OUT, C_IN, 2, bias=False, indice_key="d").double()
    x = sparse_tensor(feats, idx, GRID, 1)
    s = subm(x)
    d = down(s)
    u = up(d)

    dense_in = _dense(feats, idx, GRID)
    ds = F.conv3d(dense_in, _dense_weight(subm), padding=1)
    mask = _dense(torch.ones(len(idx), 1, dtype=torch.float64), idx, GRID)
    ds = ds * mask  # submanifold: outputs only at the input's active sites
    torch.testing.assert_close(s.features, _at(ds, idx), rtol=1e-10, atol=1e-10)
    dd = F.conv3d(ds, _dense_weight(down), stride=2)
    torch.testing.assert_close(d.features, _at(dd, d.indices), rtol=1e-10, atol=1e-10)
    assert len(d.indices) == int((F.max_pool3d(mask, 2, 2) > 0).sum()), "strided output at every covered cell"
    du = F.conv_transpose3d(dd, up.weight.permute(4, 0, 1, 2, 3), stride=2)
    torch.testing.assert_close(u.features, _at(du, idx), rtol=1e-10, atol=1e-10)

    # gradients, through all three, against the dense chain
    grad_out = torch.randn_like(u.features)
    weights = [subm.weight, down.weight, up.weight]
    sparse_grads = torch.autograd.grad(u.features, [feats, *weights], grad_out)
    dense_feats = feats.detach().clone().requires_grad_(True)
    dense_weights = [w.detach().clone().requires_grad_(True) for w in weights]
    chain = F.conv3d(_dense(dense_feats, idx, GRID), dense_weights[0].permute(0, 4, 1, 2, 3), padding=1) * mask
    chain = F.conv3d(chain, dense_weights[1].permute(0, 4, 1, 2, 3), stride=2)
    chain = F.conv_transpose3d(chain, dense_weights[2].permute(4, 0, 1, 2, 3), stride=2)
    dense_grads = torch.autograd.grad(_at(chain, idx), [dense_feats, *dense_weights], grad_out)
    for sg, dg in zip(sparse_grads, dense_grads, strict=True):
        torch.testing.assert_close(sg, dg, rtol=1e-9, atol=1e-9)


def test_the_torch_loop_is_spconvs_cpu_loop_bit_for_bit(two_threads: None) -> None:
    """`indice_conv` / `indice_conv_backward` (the torch gather-mm-scatter loop) against spconv's own CPU loop
    (`spconv_reference`): the same float32 values and gradients to the bit, for a submanifold convolution (whose
    offsets past the centre hold the mirrored offset's pair count), a strided one and its inverse; and the torch
    loop is what the layers call outside the reference block."""
    ops = spconv_cpu.ops
    assert (ops.indice_conv, ops.indice_conv_backward) == (spconv_cpu.indice_conv, spconv_cpu.indice_conv_backward)
    torch.manual_seed(0)
    idx, feats64 = _voxels(1)
    feats = feats64.float()
    subm = spconv.SubMConv3d(C_IN, C_OUT, 3, bias=False, indice_key="s")
    down = spconv.SparseConv3d(C_OUT, C_OUT, 2, stride=2, bias=False, indice_key="d")
    up = spconv.SparseInverseConv3d(C_OUT, C_IN, 2, bias=False, indice_key="d")
    grad_out = torch.randn(len(idx), C_IN)
    calls = []

    def run() -> list[torch.Tensor]:
        x = feats.clone().requires_grad_(True)
        out = up(down(subm(sparse_tensor(x, idx, GRID, 1))))
        weights = [subm.weight, down.weight, up.weight]
        return [out.features.detach(), *torch.autograd.grad(out.features, [x, *weights], grad_out)]

    def counting(*args: object, **kw: object) -> torch.Tensor:
        calls.append(1)
        return spconv_cpu.indice_conv(*args, **kw)  # type: ignore[arg-type]

    with spconv_reference():
        reference = run()
    fast = run()
    for r, f in zip(reference, fast, strict=True):
        assert torch.equal(r, f)
    assert reference[1].abs().sum() > 0
    before = ops.indice_conv
    try:
        ops.indice_conv = counting
        run()
    finally:
        ops.indice_conv = before
    assert len(calls) == 3, "the layers call the torch loop"

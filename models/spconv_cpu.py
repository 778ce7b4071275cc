"""spconv 2.3.8 made safe to run on the CPU: import `spconv.pytorch` from here, never directly.

spconv's CPU path has three traps, only the first of them loud:

1. its backward (and the hash table) asks `torch.cuda.current_stream()`, which a CPU build of torch cannot answer:
   `get_current_stream` is replaced, where `spconv.pytorch` imported it (cppcore, ops, hash, utils), by one that
   returns the null stream when CUDA is not available;
2. indices must be contiguous int32 (`torch.nonzero` returns int64, and its transposes are column-major):
   `sparse_tensor` makes them so;
3. its CPU scatter-add races when torch runs more than one thread and then sums wrongly (it looked like "float64 is
   wrong"): `SpconvOps.scatter_add_cpu`, as `spconv.pytorch.ops` calls it, is replaced by `torch.index_add_`.

Beside the traps, a speed-up: on the CPU spconv convolves by gather → matrix product → scatter-add per kernel
offset, reaching the memory through its own tensor views (a NumPy view and an int64 copy of the indices per offset
and call). `indice_conv` / `indice_conv_backward` below run the very same loop in torch (`index_select`, `torch.mm`,
`index_add_` on int64 pairs converted once per pair table), which gives bit-identical values and gradients in less
time; spconv's own loop stays as the slow reference (`spconv_reference`, `tests/test_spconv_cpu.py`, `python -m
bench perception`). CUDA tensors, bias / activation fusion and other dtypes go to spconv's code unchanged.

`tests/test_spconv_cpu.py` compares SubM, strided and inverse sparse convolutions with dense 3D convolutions,
values and gradients, at about 40k voxels with 2 threads, where the race shows, and the torch loop with spconv's.
"""

from __future__ import annotations

import contextlib
import weakref
from collections.abc import Iterator
from typing import Any

import numpy as np
import spconv.pytorch as spconv
import torch
from cumm import tensorview as tv
from spconv.core_cc.csrc.sparse.all import SpconvOps
from spconv.pytorch import cppcore, hash, ops, utils

__all__ = ["spconv", "sparse_tensor", "spconv_reference"]


def _current_stream() -> int:
    """The CUDA stream spconv passes to its kernels; 0 (the null stream) when there is no CUDA."""
    if torch.cuda.is_available():
        return int(torch.cuda.current_stream().cuda_stream)
    return 0


class _SafeSpconvOps:
    """`SpconvOps` with a race-free CPU scatter-add; every other operation is spconv's own."""

    def __getattr__(self, name: str) -> Any:
        return getattr(SpconvOps, name)

    @staticmethod
    def scatter_add_cpu(out: Any, buffer: Any, indices: Any) -> None:
        """out[indices[j]] += buffer[j] for j < len(indices) (tv tensors viewing torch memory, rows of features)."""
        idx = torch.from_numpy(np.ascontiguousarray(indices.numpy_view())).long()
        dst = torch.from_numpy(out.numpy_view())
        src = torch.from_numpy(buffer.numpy_view())[: len(idx)]
        dst.index_add_(0, idx, src)


_SPCONV_CONV, _SPCONV_BACKWARD = ops.indice_conv, ops.indice_conv_backward
_LONG_PAIRS: dict[int, tuple[weakref.ref[torch.Tensor], torch.Tensor]] = {}


def _long_pairs(pairs: torch.Tensor) -> torch.Tensor:
    """`pairs` (2,K,N) int32 as int64 (torch's index_add_ is ~3x slower with int32 indices), converted once per
    pair table: a layer's submanifold convolutions and their backward passes share one (its `indice_key`)."""
    key = id(pairs)
    hit = _LONG_PAIRS.get(key)
    if hit is not None and hit[0]() is pairs:
        return hit[1]
    if len(_LONG_PAIRS) > 256:
        _LONG_PAIRS.clear()
    converted = pairs.long()
    _LONG_PAIRS[key] = (weakref.ref(pairs), converted)
    return converted


def _native(features: torch.Tensor, filters: torch.Tensor) -> bool:
    return not features.is_cuda and features.dtype in (torch.float32, torch.float64) and filters.dim() >= 3


def _offsets(pair_num: torch.Tensor, subm: bool) -> Iterator[tuple[int, int]]:
    """(kernel offset, pair count) of every offset spconv's CPU loop visits: a submanifold convolution's centre is a
    plain product, and its offsets past the centre hold the mirrored offset's count."""
    nums = pair_num.tolist()
    kv = len(nums)
    for i, n in enumerate(nums):
        if subm and i == kv // 2:
            continue
        n = nums[kv - i - 1] if subm and i > kv // 2 else n
        if n > 0:
            yield i, n


def indice_conv(features: torch.Tensor, filters: torch.Tensor, indice_pairs: torch.Tensor,
                indice_pair_num: torch.Tensor, num_activate_out: int, inverse: bool = False, subm: bool = False,
                **kw: Any) -> torch.Tensor:
    """spconv's `ops.indice_conv` (features (N,Ci), filters (Co,kz,ky,kx,Ci), pairs (2,K,P) int32, counts (K,)) ->
    (num_activate_out,Co): on the CPU its gather-mm-scatter loop in torch, else spconv's own."""
    fused = kw.get("bias") is not None or kw.get("act_type", tv.gemm.Activation.None_) != tv.gemm.Activation.None_
    if fused or not _native(features, filters):
        return _SPCONV_CONV(features, filters, indice_pairs, indice_pair_num, num_activate_out, inverse, subm, **kw)
    features = features.contiguous()
    f = filters.reshape(filters.shape[0], -1, filters.shape[-1])  # (Co, K, Ci)
    kv = f.shape[1]
    out = torch.mm(features, f[:, kv // 2].T) if subm else features.new_zeros(num_activate_out, f.shape[0])
    if kv == 1 and subm:
        return out
    pairs = _long_pairs(indice_pairs)
    p_in, p_out = pairs[int(inverse)], pairs[int(not inverse)]
    for i, n in _offsets(indice_pair_num, subm):
        out.index_add_(0, p_out[i, :n], torch.mm(features.index_select(0, p_in[i, :n]), f[:, i].T))
    return out


def indice_conv_backward(features: torch.Tensor, filters: torch.Tensor, out_bp: torch.Tensor,
                         indice_pairs: torch.Tensor, indice_pair_num: torch.Tensor, inverse: bool = False,
                         subm: bool = False, **kw: Any) -> tuple[torch.Tensor, torch.Tensor]:
    """spconv's `ops.indice_conv_backward`: (d features (N,Ci), d filters (Co,kz,ky,kx,Ci)) from out_bp (M,Co)."""
    if not _native(features, filters):
        return _SPCONV_BACKWARD(features, filters, out_bp, indice_pairs, indice_pair_num, inverse, subm, **kw)
    features, out_bp = features.contiguous(), out_bp.contiguous()
    f = filters.reshape(filters.shape[0], -1, filters.shape[-1])
    kv = f.shape[1]
    d_filters = torch.zeros_like(f)
    if subm:
        torch.mm(out_bp.T, features, out=d_filters[:, kv // 2])
        d_features = torch.mm(out_bp, f[:, kv // 2])
    else:
        d_features = torch.zeros_like(features)
    if kv == 1 and subm:
        return d_features, d_filters.reshape(filters.shape)
    pairs = _long_pairs(indice_pairs)
    p_in, p_out = pairs[int(inverse)], pairs[int(not inverse)]
    for i, n in _offsets(indice_pair_num, subm):
        rows = p_in[i, :n]
        inp, grad = features.index_select(0, rows), out_bp.index_select(0, p_out[i, :n])
        torch.mm(grad.T, inp, out=d_filters[:, i])
        d_features.index_add_(0, rows, torch.mm(grad, f[:, i]))
    return d_features, d_filters.reshape(filters.shape)


@contextlib.contextmanager
def spconv_reference() -> Iterator[None]:
    """Within the block, spconv's own CPU convolution loop (the reference of `indice_conv` and its backward)."""
    before = ops.indice_conv, ops.indice_conv_backward
    ops.indice_conv, ops.indice_conv_backward = _SPCONV_CONV, _SPCONV_BACKWARD  # type: ignore[attr-defined]
    try:
        yield
    finally:
        ops.indice_conv, ops.indice_conv_backward = before  # type: ignore[attr-defined]


for _module in (cppcore, ops, hash, utils):
    if hasattr(_module, "get_current_stream"):
        _module.get_current_stream = _current_stream  # type: ignore[attr-defined]
ops.SpconvOps = _SafeSpconvOps()  # type: ignore[attr-defined]
ops.indice_conv, ops.indice_conv_backward = indice_conv, indice_conv_backward  # type: ignore[attr-defined]


def sparse_tensor(features: torch.Tensor, indices: torch.Tensor, spatial_shape: list[int] | tuple[int, ...],
                  batch_size: int) -> spconv.SparseConvTensor:
    """A `SparseConvTensor` from features (M,C) and indices (M,4) (batch, z, y, x) of any integer dtype and layout:
    the indices are made contiguous int32, as spconv requires."""
    if indices.ndim != 2 or indices.shape[1] != 4 or len(indices) != len(features):
        raise ValueError(f"indices must be (M,4) for (M,C) features, got {tuple(indices.shape)} and "
                         f"{tuple(features.shape)}")
    return spconv.SparseConvTensor(features, indices.to(torch.int32).contiguous(), list(spatial_shape), batch_size)

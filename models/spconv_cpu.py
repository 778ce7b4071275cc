"""spconv 2.3.8 made safe to run on the CPU: import `spconv.pytorch` from here, never directly.

spconv's CPU path has three traps, only the first of them loud:

1. its backward (and the hash table) asks `torch.cuda.current_stream()`, which a CPU build of torch cannot answer:
   `get_current_stream` is replaced, where `spconv.pytorch` imported it (cppcore, ops, hash, utils), by one that
   returns the null stream when CUDA is not available;
2. indices must be contiguous int32 (`torch.nonzero` returns int64, and its transposes are column-major):
   `sparse_tensor` makes them so;
3. its CPU scatter-add races when torch runs more than one thread and then sums wrongly (it looked like "float64 is
   wrong"): `SpconvOps.scatter_add_cpu`, as `spconv.pytorch.ops` calls it, is replaced by `torch.index_add_`.

`tests/test_spconv_cpu.py` compares SubM, strided and inverse sparse convolutions with dense 3D convolutions,
values and gradients, at about 40k voxels with 2 threads, where the race shows.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import spconv.pytorch as spconv
import torch
from spconv.core_cc.csrc.sparse.all import SpconvOps
from spconv.pytorch import cppcore, hash, ops, utils

__all__ = ["spconv", "sparse_tensor"]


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


for _module in (cppcore, ops, hash, utils):
    if hasattr(_module, "get_current_stream"):
        _module.get_current_stream = _current_stream  # type: ignore[attr-defined]
ops.SpconvOps = _SafeSpconvOps()  # type: ignore[attr-defined]


def sparse_tensor(features: torch.Tensor, indices: torch.Tensor, spatial_shape: list[int] | tuple[int, ...],
                  batch_size: int) -> spconv.SparseConvTensor:
    """A `SparseConvTensor` from features (M,C) and indices (M,4) (batch, z, y, x) of any integer dtype and layout:
    the indices are made contiguous int32, as spconv requires."""
    if indices.ndim != 2 or indices.shape[1] != 4 or len(indices) != len(features):
        raise ValueError(f"indices must be (M,4) for (M,C) features, got {tuple(indices.shape)} and "
                         f"{tuple(features.shape)}")
    return spconv.SparseConvTensor(features, indices.to(torch.int32).contiguous(), list(spatial_shape), batch_size)

"""Connected components of a radius graph through a grid of cells (docs/conventions.md §10, "Clustering through
cells"): the fast kernel of `clustering.ball_components`, exact, whose cost follows the number of occupied cells
instead of the number of linked pairs.

The offset-shifted point set of dual-set clustering gathers an instance's points near its centre: a trained
network's offsets put thousands of points within one radius of each other, and a k-d tree's pair list grows with
the square of that (about 20 million pairs in a view whose offsets are the true ones plus 0.01 of noise). Here:

- The cells have side s = r / (2√3) (a hair less): any two points of one cell, or of two cells whose offset o
  (in cells) has Σ(|o_i| + 1)² ≤ 12, are within r of each other, so such cells are linked without looking at a
  point (the cells at the 32 offsets of the 5³ neighbourhood that qualify).
- Cells whose offset has Σ max(|o_i| - 1, 0)² > 12 hold no pair within r.
- The offsets in between are undecided; a pair of cells at such an offset is tested point against point (squared
  distance at most r², as the k-d tree tests it) only when the decided links have not joined them already.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

SHRINK = 1.0 - 1e-6
"""the cell side is r / (2√3) times this, so the decided bounds hold with a margin far above rounding"""
REACH = 4
"""the largest offset per axis (in cells) that can hold a pair within r"""
CHUNK = 1 << 21
"""point pairs tested at once (memory)"""


def _offsets() -> tuple[np.ndarray, np.ndarray]:
    """(near (K1,3), undecided (K2,3)) int64 cell offsets, one of each ± pair (the lexicographically positive)."""
    r = np.arange(-REACH, REACH + 1)
    o = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    positive = (o[:, 0] > 0) | ((o[:, 0] == 0) & (o[:, 1] > 0)) | ((o[:, 0] == 0) & (o[:, 1] == 0) & (o[:, 2] > 0))
    near = ((np.abs(o) + 1) ** 2).sum(1) <= 12
    far = (np.maximum(np.abs(o) - 1, 0) ** 2).sum(1) > 12
    return o[positive & near], o[positive & ~near & ~far]


NEAR, UNDECIDED = _offsets()


def _neighbours(code: np.ndarray, offsets: np.ndarray, strides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairs (i, j) of occupied cells (indices into the sorted unique `code`) at any of `offsets`."""
    a, b = [], []
    for d in (offsets @ strides).tolist():
        pos = np.searchsorted(code, code + d)
        hit = pos < len(code)
        hit[hit] = code[pos[hit]] == code[hit] + d
        a.append(np.flatnonzero(hit))
        b.append(pos[hit])
    return np.concatenate(a), np.concatenate(b)


def _linked(p: np.ndarray, order: np.ndarray, start: np.ndarray, count: np.ndarray, i: np.ndarray, j: np.ndarray,
            r2: float) -> np.ndarray:
    """(len(i),) bool: whether cells i and j hold a pair of points within sqrt(r2); p (N,3), the points of cell c
    are order[start[c]:start[c] + count[c]]."""
    out = np.zeros(len(i), bool)
    start_i, start_j, count_j = start[i], start[j], count[j]
    work = count[i] * count_j
    edges = np.concatenate([[0], np.cumsum(work)])
    lo = 0
    while lo < len(i):  # chunks of whole cell pairs, about CHUNK point pairs each
        hi = max(lo + 1, int(np.searchsorted(edges, edges[lo] + CHUNK, side="right")) - 1)
        hi = min(hi, len(i))
        w = work[lo:hi]
        pair = np.repeat(np.arange(lo, hi), w)
        k = np.arange(int(w.sum())) - np.repeat(edges[lo:hi] - edges[lo], w)
        nb = count_j[pair]
        pa = p[order[start_i[pair] + k // nb]]
        pb = p[order[start_j[pair] + k % nb]]
        d = pa - pb
        near = d[:, 0] * d[:, 0] + d[:, 1] * d[:, 1] + d[:, 2] * d[:, 2] <= r2
        out[lo:hi] = np.bincount(pair[near] - lo, minlength=hi - lo) > 0
        lo = hi
    return out


def _cells(p: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The occupied cells of p (N,3): their sorted codes (M,), each point's cell (N,) and the code strides (3,)."""
    side = radius / (2.0 * np.sqrt(3.0)) * SHRINK
    key = np.floor((p - p.min(0)) / side).astype(np.int64) + REACH
    extent = key.max(0) + REACH + 1
    strides = np.array([extent[1] * extent[2], extent[2], 1], dtype=np.int64)
    code, cell = np.unique(key @ strides, return_inverse=True)
    return code, cell.reshape(-1), strides


def occupancy(points: np.ndarray, radius: float, grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
              ) -> float:
    """Mean points per occupied cell of `points` (N,3) on the grid `cell_components` uses for `radius`. `grid`:
    `cell_grid(points, radius)` when the caller has it already."""
    p = np.asarray(points, dtype=np.float64)
    if not len(p):
        return 0.0
    code = (grid if grid is not None else _cells(p, radius))[0]
    return len(p) / max(1, len(code))


def cell_grid(points: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The grid `cell_components` links `points` (N,3) through for `radius`: the occupied cells' sorted codes (M,),
    each point's cell (N,) and the code strides (3,); M / N is the inverse of the occupancy."""
    return _cells(np.asarray(points, dtype=np.float64), radius)


def cell_components(points: np.ndarray, radius: float,
                    grid: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Component label (N,) int64 of every point of `points` (N,3) float64 in the graph linking points within
    `radius` (same units); labels are 0..K-1 in no particular order. `grid`: `cell_grid(points, radius)` when the
    caller has it already."""
    p = np.asarray(points, dtype=np.float64)
    if len(p) == 0:
        return np.zeros(0, np.int64)
    code, cell, strides = grid if grid is not None else _cells(p, radius)
    m = len(code)
    a, b = _neighbours(code, NEAR, strides)
    n, comp = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m)), directed=False)
    if n > 1:
        i, j = _neighbours(code, UNDECIDED, strides)
        keep = comp[i] != comp[j]
        i, j = i[keep], j[keep]
        if len(i):
            order = np.argsort(cell, kind="stable")
            count = np.bincount(cell, minlength=m)
            start = np.concatenate([[0], np.cumsum(count)[:-1]])
            hit = _linked(p, order, start, count, i, j, radius * radius)
            a, b = np.concatenate([a, i[hit]]), np.concatenate([b, j[hit]])
            n, comp = connected_components(coo_matrix((np.ones(len(a)), (a, b)), shape=(m, m)), directed=False)
    return comp[cell].astype(np.int64)

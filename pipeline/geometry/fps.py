"""Exact farthest point sampling: fpsample's bucket FPS (QuickFPS) with a correct start index, and a slow reference.

fpsample 1.0.2 builds its kd-tree by partitioning the points in place and then reads `start_idx` as a position in
that *reordered* array, so `start_idx=s` does not start at point s. `tree_order` reproduces the tree build exactly
(widest-span split dimension, float32 mean as split value, Hoare partition, leaves at height h) so that we can pass
the tree position of our start point. The result is checked (its first index must be `start`); if the check ever
fails, the exact vanilla FPS of fpsample (which reads `start_idx` correctly) is used instead, with a warning on this
module's logger (23x slower; the tests fail on it).

fpsample computes float32 squared distances and breaks exact ties by its kd-tree order; `fps_reference` does the
same in plain numpy, so the two give identical indices (tests/test_geometry.py checks it on a lattice full of ties).
"""

from __future__ import annotations

import logging

import numpy as np

log = logging.getLogger(__name__)

DEFAULT_HEIGHT = 7


def fps_reference(points: np.ndarray, n: int, start: int = 0, height: int = DEFAULT_HEIGHT) -> np.ndarray:
    """Slow, obviously correct FPS with `fps`'s exact arithmetic and tie rule: (N,3) points (any unit) -> (n,) int64
    indices in selection order, starting at `start`.

    Points are taken as float32 (as `fps` does); each next point is the one farthest from those chosen so far by
    float32 squared Euclidean distance, dx*dx + dy*dy + dz*dz summed left to right; exact ties go to the point that
    comes first in fpsample's kd-tree order (`tree_order(points, height)`, the order fpsample scans its buckets in),
    not to the lowest index. `height` is clamped as in `fps`."""
    p = np.ascontiguousarray(points, dtype=np.float32)
    _check(p, n, start)
    order = tree_order(p, max(1, min(height, int(np.log2(len(p))))))
    q = p[order]  # points in tree order: argmax's first maximum is then the tie rule
    pos = np.empty(len(p), dtype=np.int64)
    pos[order] = np.arange(len(p))
    chosen = np.empty(n, dtype=np.int64)
    chosen[0] = pos[start]
    d = np.full(len(q), np.inf, dtype=np.float32)
    for i in range(1, n):
        diff = q - q[chosen[i - 1]]
        d = np.minimum(d, diff[:, 0] * diff[:, 0] + diff[:, 1] * diff[:, 1] + diff[:, 2] * diff[:, 2])
        chosen[i] = int(np.argmax(d))
    return order[chosen].astype(np.int64)


def _check(points: np.ndarray, n: int, start: int) -> None:
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must be (N, 3), got {points.shape}")
    if not 0 < n <= len(points):
        raise ValueError(f"cannot sample {n} of {len(points)} points")
    if not 0 <= start < len(points):
        raise ValueError(f"start {start} outside [0, {len(points)})")
    if not np.all(np.isfinite(points)):
        raise ValueError("points contain NaN or inf")


def tree_order(points: np.ndarray, height: int = DEFAULT_HEIGHT) -> np.ndarray:
    """(N,) permutation: position -> original index of fpsample's kd-line tree after its in-place build."""
    pp = np.array(points, dtype=np.float32, order="C")  # permuted in place alongside `order`
    order = np.arange(len(pp))
    stack = [(0, len(pp), 0)]
    while stack:
        left, right, depth = stack.pop()
        count = right - left
        if depth == height or count == 1:
            continue
        coords = pp[left:right]
        span = coords.max(0) - coords.min(0)
        dim = 0
        best = np.float32(0)
        for d in range(3):  # first strictly largest span, as findSplitDim
            if span[d] > best:
                dim, best = d, span[d]
        col = coords[:, dim]
        acc = np.add.accumulate(col, dtype=np.float32)[-1]  # sequential float32 sum, as std::accumulate here
        split = np.float32(np.float64(acc) / count)
        lt = col < split
        m = int(np.count_nonzero(lt))
        wrong_left = np.flatnonzero(~lt[:m])
        if len(wrong_left):
            wrong_right = np.flatnonzero(lt[m:])[::-1] + m
            seg = order[left:right]
            a, b = seg[wrong_left], seg[wrong_right]
            seg[wrong_left], seg[wrong_right] = b, a
            ca, cb = coords[wrong_left], coords[wrong_right]
            coords[wrong_left], coords[wrong_right] = cb, ca
        lim = m
        if m == 0:
            lim = 1
        elif m == count:
            lim = count - 1
        stack.append((left, left + lim, depth + 1))
        stack.append((left + lim, right, depth + 1))
    return order


def fps(points: np.ndarray, n: int, start: int = 0, height: int = DEFAULT_HEIGHT) -> np.ndarray:
    """Exact farthest point sampling. points (N,3) float (any unit; taken as float32) -> (n,) int64 indices into
    points, in selection order, starting at `start`; 1 <= n <= N, 0 <= start < N, finite points. Same indices as
    `fps_reference` (float32 distances, exact ties to the first point in kd-tree order)."""
    import fpsample

    p = np.ascontiguousarray(points, dtype=np.float32)
    _check(p, n, start)
    if n == 1:
        return np.array([start], dtype=np.int64)
    height = max(1, min(height, int(np.log2(len(p)))))  # fpsample needs 2**height <= N
    order = tree_order(p, height)
    pos = int(np.flatnonzero(order == start)[0])
    out = np.asarray(fpsample.bucket_fps_kdline_sampling(p, n, h=height, start_idx=pos), dtype=np.int64)
    if out[0] != start:  # pragma: no cover - only if fpsample's tree build changes
        log.warning("fpsample's tree order did not match (started at %d, not %d); using vanilla FPS", out[0], start)
        out = np.asarray(fpsample.fps_sampling(p, n, start_idx=start), dtype=np.int64)
    return out

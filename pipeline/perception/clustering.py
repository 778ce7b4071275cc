"""Dual-set clustering of part instances (PointGroup) and point-set NMS (docs/conventions.md §10).

Points of one predicted class are linked when they lie within `radius` of each other; connected components with at
least `min_points` points are proposals. Clustering runs twice, on the coordinates and on the coordinates shifted by
the predicted offsets (towards the instance centre), and the proposals of both sets are kept. Lengths are in the
unit-ball frame (radius 0.03 there, after the seed).
"""

from __future__ import annotations

from collections import deque

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from pipeline.perception.cell_components import cell_components, cell_grid, occupancy


def _check(points: np.ndarray, labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    p, lab = np.asarray(points, dtype=np.float64), np.asarray(labels)
    if p.ndim != 2 or p.shape[1] != 3 or lab.shape != (len(p),):
        raise ValueError(f"points must be (N,3) and labels (N,), got {p.shape} and {lab.shape}")
    return p, lab


DENSE_OCCUPANCY = 2.0
"""points per occupied cell (`cell_components.occupancy`) from which `ball_components` links through cells
instead of a k-d tree's pair list (both exact; on `quick`'s views the cells are 4-300x faster from 2 points a cell
up, the tree 2-8x faster below it: docs/conventions.md §10)"""


def _kdtree_components(p: np.ndarray, radius: float) -> np.ndarray:
    """(N,) component labels of the radius graph of p (N,3) from a k-d tree's list of pairs within `radius`."""
    pairs = cKDTree(p).query_pairs(radius, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(p),) * 2)
    return connected_components(graph, directed=False)[1].astype(np.int64)


def ball_components(points: np.ndarray, labels: np.ndarray, radius: float, min_points: int,
                    ignore: tuple[int, ...] = (0,), dense_occupancy: float = DENSE_OCCUPANCY) -> list[np.ndarray]:
    """Connected components of the graph linking points of the same label within `radius` (unit-ball units).

    points (N,3), labels (N,) int (labels in `ignore`, e.g. 0 = others, are never clustered). Returns the
    components with at least `min_points` points, each a sorted (K,) int64 array of point indices, ordered by their
    smallest index. Per label the graph is linked through cells (`cell_components`) when its points fill their
    cells at `dense_occupancy` or more (inf: never, the k-d tree alone; 0: always), else through a k-d tree."""
    p, lab = _check(points, labels)
    out: list[np.ndarray] = []
    for c in np.unique(lab):
        if int(c) in ignore:
            continue
        members = np.flatnonzero(lab == c)
        q = p[members]
        grid = cell_grid(q, radius)
        dense = len(q) > 1 and occupancy(q, radius, grid) >= dense_occupancy
        comp = cell_components(q, radius, grid) if dense else _kdtree_components(q, radius)
        sizes = np.bincount(comp)
        groups = np.split(members[np.argsort(comp, kind="stable")], np.cumsum(sizes)[:-1])
        out += [g for g in groups if len(g) >= min_points]
    return sorted(out, key=lambda m: int(m[0]))


def ball_components_reference(points: np.ndarray, labels: np.ndarray, radius: float, min_points: int,
                              ignore: tuple[int, ...] = (0,)) -> list[np.ndarray]:
    """The slow, obviously correct `ball_components`: breadth-first search over all pairs."""
    p, lab = _check(points, labels)
    seen = np.zeros(len(p), bool)
    out = []
    for start in range(len(p)):
        if seen[start] or int(lab[start]) in ignore:
            continue
        seen[start] = True
        queue, comp = deque([start]), [start]
        while queue:
            i = queue.popleft()
            near = np.flatnonzero((np.linalg.norm(p - p[i], axis=1) <= radius) & (lab == lab[i]) & ~seen)
            seen[near] = True
            queue.extend(near.tolist())
            comp += near.tolist()
        if len(comp) >= min_points:
            out.append(np.sort(np.asarray(comp, dtype=np.int64)))
    return sorted(out, key=lambda m: int(m[0]))


def dual_set_proposals(xyz: np.ndarray, offsets: np.ndarray, labels: np.ndarray, radius: float = 0.03,
                       min_points: int = 5) -> list[np.ndarray]:
    """Proposals from both point sets: `ball_components` on xyz (N,3) and on xyz + offsets (N,3), same predicted
    label (N,) only. Returns the union of both lists (duplicates are left to NMS)."""
    shifted = np.asarray(xyz, dtype=np.float64) + np.asarray(offsets, dtype=np.float64)
    return ball_components(xyz, labels, radius, min_points) + ball_components(shifted, labels, radius, min_points)


def mask_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(P,Q) IoU of boolean point masks a (P,N) and b (Q,N)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    inter = a @ b.T
    union = a.sum(1)[:, None] + b.sum(1)[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1), 0.0)


def nms(masks: np.ndarray, scores: np.ndarray, iou_threshold: float = 0.3) -> np.ndarray:
    """Greedy non-maximum suppression of point-set proposals: masks (P,N) bool, scores (P,). Keeps, in descending
    score (ties: the lower index first), every proposal whose IoU with each kept one is at most `iou_threshold`.
    Returns the kept indices in that order."""
    masks, scores = np.asarray(masks, bool), np.asarray(scores, dtype=np.float64)
    if masks.ndim != 2 or scores.shape != (len(masks),):
        raise ValueError(f"masks must be (P,N) and scores (P,), got {masks.shape} and {scores.shape}")
    iou = mask_iou(masks, masks)
    kept: list[int] = []
    for i in np.argsort(-scores, kind="stable"):
        if all(iou[i, j] <= iou_threshold for j in kept):
            kept.append(int(i))
    return np.asarray(kept, dtype=np.int64)

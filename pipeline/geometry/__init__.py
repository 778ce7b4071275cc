"""Geometry kernels (shapes and units in each docstring): back-projection, exact FPS, NPCS, boxes, kinematics.

The public functions other stages and tests call:
    backproject(depth, K) -> (H,W,3)      fps(points, n, start=0) -> (n,) int64      npcs(points, R, t, size) -> (N,3)
    umeyama(src, dst) -> (s, R, t)        ransac_similarity(src, dst, threshold, iterations, seed) -> (s, R, t, inliers)
    (dst ≈ s·R·src + t, column vectors)
"""

from pipeline.geometry.camera import backproject
from pipeline.geometry.fps import fps
from pipeline.geometry.npcs import npcs
from pipeline.geometry.similarity import ransac_similarity, umeyama

__all__ = ["backproject", "fps", "npcs", "ransac_similarity", "umeyama"]

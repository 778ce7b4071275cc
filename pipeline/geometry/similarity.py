"""Similarity transforms between point sets (docs/conventions.md §9, "Pose from NPCS"): Umeyama's closed form and
RANSAC over minimal samples with a real inlier threshold.

Column-vector convention throughout: dst ≈ s · R · src + t, src and dst (N,3), s > 0, R (3,3) proper rotation.
"""

from __future__ import annotations

import numpy as np

MIN_SAMPLE = 4
"""points per RANSAC hypothesis (3 determine a similarity; a fourth rejects most degenerate triples)"""


def umeyama(src: np.ndarray, dst: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """The least-squares similarity from src (N,3) to dst (N,3), N ≥ 3 (Umeyama 1991): returns s (float, dst
    units per src unit), R (3,3) with det +1 and t (3,) in dst units, minimising Σ‖dst − (s R src + t)‖².
    Raises ValueError on mismatched shapes, fewer than 3 points or a degenerate (collinear) src."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise ValueError(f"src and dst must both be (N,3), got {src.shape} and {dst.shape}")
    if len(src) < 3:
        raise ValueError(f"a similarity needs at least 3 points, got {len(src)}")
    mu_s, mu_d = src.mean(0), dst.mean(0)
    a, b = src - mu_s, dst - mu_d
    var_s = float((a * a).sum() / len(src))
    if var_s <= 1e-18:
        raise ValueError("src points coincide: the similarity is undefined")
    cov = b.T @ a / len(src)
    U, D, Vt = np.linalg.svd(cov)
    E = np.eye(3)
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        E[2, 2] = -1.0
    if D[1] <= 1e-12 * max(D[0], 1e-300):
        raise ValueError("src or dst points are collinear: the rotation is undefined")
    R = U @ E @ Vt
    s = float(np.trace(np.diag(D) @ E) / var_s)
    t = mu_d - s * R @ mu_s
    return s, R, t


def residuals(src: np.ndarray, dst: np.ndarray, s: float, R: np.ndarray, t: np.ndarray) -> np.ndarray:
    """(N,) distances ‖dst − (s R src + t)‖ in dst units."""
    return np.linalg.norm(dst - (s * src @ R.T + t), axis=1)


def ransac_similarity(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 200, seed: int = 0
                      ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """A similarity from src (N,3) to dst (N,3) robust to gross outliers: `iterations` hypotheses, each Umeyama on
    `MIN_SAMPLE` points drawn with numpy's generator seeded by `seed`; the hypothesis with the most inliers
    (residual < `threshold`, in dst units; ties: the smaller summed inlier residual) is refit on its inliers, and
    the inliers are recounted under the refit. Returns (s, R, t, inliers (N,) bool). Raises ValueError when
    N < 3 or no hypothesis has 3 inliers."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise ValueError(f"src and dst must both be (N,3), got {src.shape} and {dst.shape}")
    if threshold <= 0 or iterations < 1:
        raise ValueError(f"threshold must be > 0 and iterations >= 1, got {threshold}, {iterations}")
    n = len(src)
    if n < 3:
        raise ValueError(f"a similarity needs at least 3 points, got {n}")
    rng = np.random.default_rng(seed)
    k = min(MIN_SAMPLE, n)
    best: tuple[int, float, np.ndarray] | None = None
    for _ in range(iterations):
        pick = rng.choice(n, k, replace=False)
        try:
            s, R, t = umeyama(src[pick], dst[pick])
        except ValueError:
            continue
        r = residuals(src, dst, s, R, t)
        inl = r < threshold
        score = (int(inl.sum()), -float(r[inl].sum()))
        if best is None or score > (best[0], best[1]):
            best = (score[0], score[1], inl)
    if best is None or best[0] < 3:
        raise ValueError("RANSAC found no hypothesis with 3 inliers")
    inliers = best[2]
    for _ in range(3):  # refit on the inliers, recount; stop when the set no longer changes
        s, R, t = umeyama(src[inliers], dst[inliers])
        again = residuals(src, dst, s, R, t) < threshold
        if again.sum() < 3 or np.array_equal(again, inliers):
            break
        inliers = again
    return s, R, t, inliers

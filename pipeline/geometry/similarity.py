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


def umeyama_batch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`umeyama` for B point sets at once: src, dst (B,k,3), k ≥ 3. Returns s (B,), R (B,3,3), t (B,3) and valid
    (B,) bool (False where `umeyama` would raise: coincident or collinear points; those entries are undefined)."""
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    mu_s, mu_d = src.mean(1, keepdims=True), dst.mean(1, keepdims=True)
    a, b = src - mu_s, dst - mu_d
    k = src.shape[1]
    var_s = (a * a).sum((1, 2)) / k
    cov = np.einsum("bki,bkj->bij", b, a) / k
    U, D, Vt = np.linalg.svd(cov)
    sign = np.where(np.linalg.det(U) * np.linalg.det(Vt) < 0, -1.0, 1.0)
    E = np.ones((len(src), 3))
    E[:, 2] = sign
    R = np.einsum("bij,bj,bjk->bik", U, E, Vt)
    valid = (var_s > 1e-18) & (D[:, 1] > 1e-12 * np.maximum(D[:, 0], 1e-300))
    s = (D * E).sum(1) / np.where(valid, var_s, 1.0)
    t = mu_d[:, 0] - s[:, None] * np.einsum("bij,bj->bi", R, mu_s[:, 0])
    return s, R, t, valid


def ransac_similarity(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 200, seed: int = 0
                      ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """A similarity from src (N,3) to dst (N,3) robust to gross outliers: `iterations` hypotheses, each Umeyama on
    `MIN_SAMPLE` points drawn with numpy's generator seeded by `seed` (all hypotheses solved at once,
    `umeyama_batch`); the hypothesis with the most inliers (residual < `threshold`, in dst units; ties: the smaller
    summed inlier residual, then the earlier hypothesis) is refit on its inliers, and the inliers are recounted under
    the refit. Returns (s, R, t, inliers (N,) bool). Raises ValueError when N < 3 or no hypothesis has 3 inliers.
    `ransac_similarity_reference` is the same, one hypothesis at a time."""
    src, dst, n = _check_ransac(src, dst, threshold, iterations)
    samples = _samples(n, iterations, seed)
    s, R, t, valid = umeyama_batch(src[samples], dst[samples])
    pred = s[:, None, None] * np.einsum("bij,nj->bni", R, src) + t[:, None, :]
    r = np.linalg.norm(dst[None] - pred, axis=2)  # (B,N)
    inl = (r < threshold) & valid[:, None]
    count = inl.sum(1)
    spent = np.where(inl, r, 0.0).sum(1)
    best = best_hypothesis(count, spent)
    if not valid[best] or count[best] < 3:
        raise ValueError("RANSAC found no hypothesis with 3 inliers")
    return _refit(src, dst, inl[best], threshold)


def best_hypothesis(count: np.ndarray, spent: np.ndarray) -> int:
    """The hypothesis RANSAC keeps: the most inliers (count (B,)); ties: the smaller summed inlier residual
    (spent (B,)), then the earlier."""
    return int(np.lexsort((np.arange(len(count)), spent, -count))[0])


def ransac_similarity_reference(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int = 200,
                                seed: int = 0) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """The slow, plain `ransac_similarity`: the same samples, one `umeyama` per hypothesis."""
    src, dst, n = _check_ransac(src, dst, threshold, iterations)
    best: tuple[int, float, np.ndarray] | None = None
    for pick in _samples(n, iterations, seed):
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
    return _refit(src, dst, best[2], threshold)


def _check_ransac(src: np.ndarray, dst: np.ndarray, threshold: float, iterations: int
                  ) -> tuple[np.ndarray, np.ndarray, int]:
    src, dst = np.asarray(src, np.float64), np.asarray(dst, np.float64)
    if src.ndim != 2 or src.shape[1] != 3 or src.shape != dst.shape:
        raise ValueError(f"src and dst must both be (N,3), got {src.shape} and {dst.shape}")
    if threshold <= 0 or iterations < 1:
        raise ValueError(f"threshold must be > 0 and iterations >= 1, got {threshold}, {iterations}")
    if len(src) < 3:
        raise ValueError(f"a similarity needs at least 3 points, got {len(src)}")
    return src, dst, len(src)


def _samples(n: int, iterations: int, seed: int) -> np.ndarray:
    """(iterations, min(MIN_SAMPLE, n)) distinct point indices per hypothesis, from `seed`."""
    rng = np.random.default_rng(seed)
    k = min(MIN_SAMPLE, n)
    return np.argsort(rng.random((iterations, n)), axis=1)[:, :k] if n <= 64 else np.stack(
        [rng.choice(n, k, replace=False) for _ in range(iterations)])


def _refit(src: np.ndarray, dst: np.ndarray, inliers: np.ndarray, threshold: float
           ) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Refit on the inliers and recount, until the set no longer changes (at most 3 rounds)."""
    s, R, t = umeyama(src[inliers], dst[inliers])
    for _ in range(3):
        again = residuals(src, dst, s, R, t) < threshold
        if again.sum() < 3 or np.array_equal(again, inliers):
            break
        inliers = again
        s, R, t = umeyama(src[inliers], dst[inliers])
    return s, R, t, inliers

"""The PointNet++ encoder's geometry on the CPU, compiled (numba): farthest-point sampling and the three
nearest neighbours of feature propagation.

:func:`farthest_point_indices` does the torch loop's arithmetic (float32 squared distances summed x, y, then z;
the first index of the maximum wins), so the samples are identical, in a third of the time of the vectorised
numpy loop it replaced (the loop over samples is sequential, and numpy paid its call overhead at every step).
:func:`three_nearest` keeps a running top three per query instead of sorting a full distance matrix (3 ms of
``topk`` for 2048 × 512 in torch, 1 ms here); its distances are exact differences, not the matrix
expansion ``|a|² + |b|² − 2 a·b``, so near-ties may resolve differently from the torch path (weights agree to
float32 rounding).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def farthest_point_indices(xyz: np.ndarray, npoint: int) -> np.ndarray:
    """Indices ``(B, npoint)`` int64 of farthest-point samples of ``xyz (B, N, 3)`` float32, from point 0."""
    b, n = xyz.shape[0], xyz.shape[1]
    idx = np.empty((b, npoint), np.int64)
    dist = np.empty(n, np.float32)
    for batch in range(b):
        pts = xyz[batch]
        for j in range(n):
            dist[j] = np.inf
        far = 0
        for i in range(npoint):
            idx[batch, i] = far
            cx, cy, cz = pts[far, 0], pts[far, 1], pts[far, 2]
            best = np.float32(-1.0)
            best_j = 0
            for j in range(n):
                dx = pts[j, 0] - cx
                dy = pts[j, 1] - cy
                dz = pts[j, 2] - cz
                d = (dx * dx + dy * dy) + dz * dz
                if d < dist[j]:
                    dist[j] = d
                if dist[j] > best:
                    best = dist[j]
                    best_j = j
            far = best_j
    return idx


@njit(cache=True, nogil=True)
def three_nearest(xyz: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices (B, N, 3) int64, squared distances (B, N, 3) float32), nearest first, of the three points of
    ``known (B, M, 3)`` nearest to each of ``xyz (B, N, 3)`` (float32, M ≥ 3)."""
    b, n, m = xyz.shape[0], xyz.shape[1], known.shape[1]
    idx = np.empty((b, n, 3), np.int64)
    dist = np.empty((b, n, 3), np.float32)
    for batch in range(b):
        kp = known[batch]
        for q in range(n):
            x, y, z = xyz[batch, q, 0], xyz[batch, q, 1], xyz[batch, q, 2]
            d0 = d1 = d2 = np.float32(np.inf)
            i0 = i1 = i2 = 0
            for j in range(m):
                dx = kp[j, 0] - x
                dy = kp[j, 1] - y
                dz = kp[j, 2] - z
                d = (dx * dx + dy * dy) + dz * dz
                if d < d2:
                    if d < d1:
                        d2, i2 = d1, i1
                        if d < d0:
                            d1, i1 = d0, i0
                            d0, i0 = d, j
                        else:
                            d1, i1 = d, j
                    else:
                        d2, i2 = d, j
            idx[batch, q, 0], idx[batch, q, 1], idx[batch, q, 2] = i0, i1, i2
            dist[batch, q, 0], dist[batch, q, 1], dist[batch, q, 2] = d0, d1, d2
    return idx, dist


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) both kernels on a toy cloud, so that no query pays for
    compilation (about a second, once per machine)."""
    pts = np.random.default_rng(0).random((1, 16, 3), dtype=np.float32)
    farthest_point_indices(pts, 4)
    three_nearest(pts, np.ascontiguousarray(pts[:, :4]))

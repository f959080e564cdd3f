"""The PointNet++ encoder's geometry on the CPU, compiled (numba): the three nearest neighbours of feature
propagation (farthest-point sampling is :func:`contact_geometry.sampling.farthest_point_indices`, which does the
torch loop's float32 arithmetic, so the samples are identical).

:func:`three_nearest` keeps a running top three per query instead of sorting a full distance matrix (3 ms of
``topk`` for 2048 × 512 in torch, 1 ms here); its distances are exact differences, not the matrix
expansion ``|a|² + |b|² − 2 a·b``, so near-ties may resolve differently from the torch path (weights agree to
float32 rounding).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from contact_geometry.sampling import farthest_point_indices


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
    """Compile (or load from numba's on-disk cache) the encoder's kernels (this one and farthest-point sampling)
    on a toy cloud, so that no query pays for compilation (about a second, once per machine)."""
    pts = np.random.default_rng(0).random((1, 16, 3), dtype=np.float32)
    farthest_point_indices(pts, 4)
    three_nearest(pts, np.ascontiguousarray(pts[:, :4]))

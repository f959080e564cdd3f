"""The numba-compiled inner loops of this layer, for callers that are compiled themselves (a jitted function can
call these; it cannot call numpy-vectorised code such as :func:`contact_geometry.rotations.quaternion_to_matrix`).

- :func:`quaternion_to_matrix_into`: one unit quaternion (x, y, z, w; not re-normalised) → a 3x3 buffer, the
  same arithmetic as :func:`~contact_geometry.rotations.quaternion_to_matrix` with ``normalize=False``;
- :func:`farthest_point_kernel`: farthest-point sampling of a batch of clouds, behind
  :func:`contact_geometry.sampling.farthest_point_indices`.

Compiled on first use (``cache=True``: once per machine, kept in numba's on-disk cache).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def quaternion_to_matrix_into(qx, qy, qz, qw, r):
    """Write the rotation matrix of the unit quaternion ``(qx, qy, qz, qw)`` into ``r`` (3x3 float64)."""
    r[0, 0] = 1.0 - 2.0 * (qy * qy + qz * qz)
    r[0, 1] = 2.0 * (qx * qy - qz * qw)
    r[0, 2] = 2.0 * (qx * qz + qy * qw)
    r[1, 0] = 2.0 * (qx * qy + qz * qw)
    r[1, 1] = 1.0 - 2.0 * (qx * qx + qz * qz)
    r[1, 2] = 2.0 * (qy * qz - qx * qw)
    r[2, 0] = 2.0 * (qx * qz - qy * qw)
    r[2, 1] = 2.0 * (qy * qz + qx * qw)
    r[2, 2] = 1.0 - 2.0 * (qx * qx + qy * qy)


@njit(cache=True, nogil=True)
def farthest_point_kernel(xyz, npoint, start):
    """Indices ``(B, npoint)`` int64 of farthest-point samples of ``xyz (B, N, 3)``, each from point ``start``.

    Squared distances in the input's precision (float32 input: float32 sums ``(dx² + dy²) + dz²``, the torch
    loop's order), running minimum per point, the first index of the maximum wins.
    """
    b, n = xyz.shape[0], xyz.shape[1]
    idx = np.empty((b, npoint), np.int64)
    dist = np.empty(n, xyz.dtype)
    for batch in range(b):
        pts = xyz[batch]
        for j in range(n):
            dist[j] = np.inf
        far = start
        for i in range(npoint):
            idx[batch, i] = far
            cx, cy, cz = pts[far, 0], pts[far, 1], pts[far, 2]
            best = -1.0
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

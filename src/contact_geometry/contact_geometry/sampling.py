"""Farthest-point sampling: the one implementation every stage uses (cloud thinning in perception, surface
sampling and hand clouds in data synthesis, the PointNet++ encoder's centroids).

Deterministic: the same cloud, count and start give the same indices on every machine; a seeded start
(``start=rng``) draws the first index from the generator. Compiled (numba, :mod:`contact_geometry.kernels`):
about 1.4 ms for 512 of 2048 points.
"""

from __future__ import annotations

import numpy as np

from contact_geometry.kernels import farthest_point_kernel


def farthest_point_indices(points: np.ndarray, n: int, start: int | np.random.Generator = 0) -> np.ndarray:
    """Indices of ``n`` farthest-point samples of ``points``: ``(N, 3)`` → ``(n,)``, or ``(B, N, 3)`` → ``(B, n)``.

    The first sample is ``start`` (an index, or drawn from a ``numpy.random.Generator``); each next one is the
    point farthest (Euclidean) from all chosen so far, ties to the lowest index. float32 input is sampled with
    float32 distances (what the torch encoder does), anything else as float64. ``ValueError`` when ``n`` is
    negative or exceeds the number of points, or the cloud is not ``(..., N, 3)``.
    """
    pts = np.asarray(points)
    if pts.ndim not in (2, 3) or pts.shape[-1] != 3:
        raise ValueError(f"farthest_point_indices needs (N, 3) or (B, N, 3) points, got shape {pts.shape}")
    dtype = np.float32 if pts.dtype == np.float32 else np.float64
    batch = np.ascontiguousarray(pts if pts.ndim == 3 else pts[None], dtype=dtype)
    count = batch.shape[1]
    n = int(n)
    if n < 0 or n > count:
        raise ValueError(f"farthest_point_indices: {n} samples asked from {count} points")
    if isinstance(start, np.random.Generator):
        start = int(start.integers(count)) if count else 0
    start = int(start)
    if n and not 0 <= start < count:
        raise ValueError(f"farthest_point_indices: start {start} is not an index of {count} points")
    idx = farthest_point_kernel(batch, n, start)
    return idx if pts.ndim == 3 else idx[0]

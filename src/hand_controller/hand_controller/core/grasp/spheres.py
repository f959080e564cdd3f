"""Collision spheres of a hand's links, fitted from each link's visual meshes.

A link's surface points (area-weighted samples of its meshes, in the link frame) are expressed in their
principal axes. A plate-like link (second extent > 2.5 × the thinnest) gets one layer of spheres of radius half
its thickness on a grid over its two long axes; a rod-like link gets one row along its long axis with the
radius of its mean half-width. Grid cells holding no surface points are dropped, and the spacing (1.5 r) grows
until at most ``max_spheres`` remain. The spheres sit on the link's mid-plane (mid-line), so they approximate
the link from inside: they cover its bulk, not its corners. Metres, link frames.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LinkSpheres:
    link: str
    centres: np.ndarray  # (m, 3) in the link frame [m]
    radii: np.ndarray  # (m,) [m]


def fit_spheres(points: np.ndarray, max_spheres: int = 8, min_radius: float = 0.005,
                max_radius: float = 0.03) -> tuple[np.ndarray, np.ndarray]:
    """(centres (m, 3), radii (m,)) approximating the solid whose surface samples are ``points (P, 3)``."""
    pts = np.asarray(points, dtype=np.float64)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    _, _, vt = np.linalg.svd(pts - pts.mean(axis=0), full_matrices=False)
    local = (pts - centre) @ vt.T
    lo, hi = local.min(axis=0), local.max(axis=0)
    mid = 0.5 * (lo + hi)
    ext = hi - lo
    plate = ext[1] > 2.5 * ext[2]
    radius = float(np.clip(0.5 * ext[2] if plate else 0.25 * (ext[1] + ext[2]), min_radius, max_radius))
    axes = 2 if plate else 1
    spacing = 1.5 * radius
    while True:
        counts = [max(1, int(np.ceil((ext[a] - 2 * radius) / spacing)) + 1) if ext[a] > 2 * radius else 1
                  for a in range(axes)]
        cells = []
        for a in range(axes):
            span = max(ext[a] - 2 * radius, 0.0)
            cells.append(mid[a] + (np.linspace(-span / 2, span / 2, counts[a]) if counts[a] > 1 else np.zeros(1)))
        grid = np.stack(np.meshgrid(*cells, indexing="ij"), axis=-1).reshape(-1, axes)
        # Keep the grid points with surface points within 1.5 r of them in the long axes.
        d = np.linalg.norm(local[None, :, :axes] - grid[:, None, :], axis=2)
        keep = (d < spacing).any(axis=1)
        grid = grid[keep]
        if len(grid) <= max_spheres:
            break
        spacing *= 1.2
    full = np.tile(mid, (len(grid), 1))
    full[:, :axes] = grid
    return full @ vt + centre, np.full(len(grid), radius)


def sample_link_points(meshes: list, n: int = 1500, seed: int = 0) -> np.ndarray:
    """Area-weighted surface samples (n, 3) of a link's meshes (deterministic)."""
    import trimesh

    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    pts, _ = trimesh.sample.sample_surface(mesh, n, seed=seed)
    return np.asarray(pts, dtype=np.float64)

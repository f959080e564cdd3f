"""Mass properties of closed triangle meshes and of the convex hull of a point cloud (uniform density).

A closed, outward-oriented mesh is split into tetrahedra from a reference point to each face; volume, centroid
and second moments are sums over them (exact for any closed mesh, convex or not). Units follow the input
(metres → m³, m, and inertia per unit density in m⁵; times a density in kg/m³ gives kg·m²). Inertias are
3x3 tensors in the input's frame axes.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import ConvexHull, QhullError

__all__ = ["hull_centroid_inertia", "hull_inertia", "hull_mass_properties", "mesh_mass_properties",
           "parallel_axis"]

_MIN_VOLUME = 1e-12  # m³; a hull below this is treated as flat


def mesh_mass_properties(vertices: np.ndarray, faces: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(volume, centroid (3,), inertia about the centroid per unit density (3, 3)) of a closed mesh whose
    triangles ``faces (M, 3)`` are counter-clockwise seen from outside. ``ValueError`` when the volume is not
    positive (an open mesh, or faces pointing inward)."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    ref = v[np.unique(f)].mean(axis=0) if len(f) else np.zeros(3)  # near the body: small, well-conditioned sums
    tri = v[f] - ref  # (M, 3, 3)
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 x signed volume of the tetrahedron (ref, a, b, c)
    volume = float(det.sum()) / 6.0
    if not volume > 0.0:
        raise ValueError("mesh has no positive volume (open, or faces point inward)")
    s = a + b + c
    centroid = (det[:, None] * s).sum(axis=0) / (24.0 * volume)
    # Second moments of each tetrahedron (ref, a, b, c): det/120 * (sum x_i x_iᵀ + (sum x)(sum x)ᵀ).
    cov = np.einsum("i,ij,ik->jk", det, s, s) + sum(np.einsum("i,ij,ik->jk", det, x, x) for x in (a, b, c))
    cov /= 120.0
    cov -= volume * np.outer(centroid, centroid)
    return volume, centroid + ref, np.trace(cov) * np.eye(3) - cov


def hull_mass_properties(points: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """:func:`mesh_mass_properties` of the convex hull of ``points (N, 3)`` (qhull, facets turned outward).
    ``ValueError`` when the hull is degenerate (fewer than 4 points, flat or collinear clouds)."""
    pts = np.asarray(points, dtype=np.float64)
    try:
        hull = ConvexHull(pts)
    except (QhullError, ValueError) as exc:
        raise ValueError(f"the points have no convex hull with volume: {' '.join(str(exc).split()[:12])}") from None
    if hull.volume <= _MIN_VOLUME:
        raise ValueError(f"the convex hull is flat (volume {hull.volume:.3g} m³)")
    faces = hull.simplices.copy()
    tri = pts[faces]
    outward = np.einsum("ij,ij->i", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), hull.equations[:, :3])
    faces[outward < 0] = faces[outward < 0][:, ::-1]
    return mesh_mass_properties(pts, faces)


def parallel_axis(inertia_c: np.ndarray, mass: float, offset: np.ndarray) -> np.ndarray:
    """Inertia about a point from the inertia about the centre of mass, ``offset`` = centre of mass − point
    (Steiner: ``I_c + m (|d|² 1 − d dᵀ)``)."""
    d = np.asarray(offset, dtype=np.float64)
    return np.asarray(inertia_c, dtype=np.float64) + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))


def hull_centroid_inertia(points: np.ndarray, mass: float) -> tuple[np.ndarray, np.ndarray]:
    """(centre of mass, inertia about it) of the uniform convex hull of ``points`` with ``mass`` [kg].

    A degenerate hull (flat or collinear clouds, fewer than 4 points) falls back to the points as equal point
    masses about their mean, plus 1e-9 kg·m² on the diagonal so that the tensor stays invertible.
    """
    pts = np.asarray(points, dtype=np.float64)
    try:
        volume, centre, inertia = hull_mass_properties(pts)
    except ValueError:
        centre = pts.mean(axis=0)
        r = pts - centre
        return centre, mass / len(pts) * (np.einsum("ij,ij->", r, r) * np.eye(3) - r.T @ r) + 1e-9 * np.eye(3)
    return centre, inertia * (mass / volume)


def hull_inertia(points: np.ndarray, mass: float) -> np.ndarray:
    """Inertia (3x3) about the frame origin of the uniform convex hull of ``points`` with ``mass`` [kg]
    (:func:`hull_centroid_inertia`, moved to the origin by :func:`parallel_axis`)."""
    centre, inertia = hull_centroid_inertia(points, mass)
    return parallel_axis(inertia, mass, centre)

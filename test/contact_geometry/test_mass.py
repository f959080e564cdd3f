"""contact_geometry.mass: closed-mesh and convex-hull mass properties against analytic solids and trimesh."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contact_geometry.mass import (
    hull_centroid_inertia,
    hull_inertia,
    hull_mass_properties,
    mesh_mass_properties,
    parallel_axis,
)
from contact_geometry.rotations import quaternion_to_matrix, random_quaternions

FEW = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
sizes = st.tuples(*[st.floats(0.01, 2.0)] * 3).map(np.array)


def box_corners(size: np.ndarray) -> np.ndarray:
    return np.array([[sx, sy, sz] for sx in (-0.5, 0.5) for sy in (-0.5, 0.5) for sz in (-0.5, 0.5)]) * size


def box_inertia(size: np.ndarray, mass: float) -> np.ndarray:
    x, y, z = size
    return mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])


@FEW
@given(size=sizes, seed=st.integers(0, 2**16), mass=st.floats(0.1, 10.0))
def test_hull_of_a_box_has_the_analytic_inertia(size: np.ndarray, seed: int, mass: float) -> None:
    rng = np.random.default_rng(seed)
    r = quaternion_to_matrix(random_quaternions(rng, 1)[0])
    t = rng.uniform(-1, 1, 3)
    inside = rng.uniform(-0.5, 0.5, (50, 3)) * size  # interior points change nothing
    pts = np.vstack([box_corners(size), inside]) @ r.T + t
    volume, centroid, per_density = hull_mass_properties(pts)
    assert volume == pytest.approx(np.prod(size), rel=1e-9)
    assert np.allclose(centroid, t, atol=1e-9 * max(1.0, np.abs(t).max()))
    expected = r @ box_inertia(size, mass) @ r.T
    centre, inertia = hull_centroid_inertia(pts, mass)
    assert np.allclose(centre, centroid) and np.allclose(inertia, expected, rtol=1e-7, atol=1e-12 * mass)
    assert np.allclose(per_density * mass / volume, expected, rtol=1e-7, atol=1e-12 * mass)
    about_origin = hull_inertia(pts, mass)
    assert np.allclose(about_origin, parallel_axis(expected, mass, t), rtol=1e-7, atol=1e-12 * mass)


def test_closed_meshes_match_trimesh() -> None:
    for mesh in (trimesh.creation.icosphere(3, radius=0.2), trimesh.creation.annulus(0.05, 0.1, 0.03),
                 trimesh.creation.capsule(0.2, 0.05)):
        mesh.apply_translation([0.4, -0.1, 0.7])
        volume, centroid, inertia = mesh_mass_properties(mesh.vertices, mesh.faces)  # the annulus is not convex
        assert volume == pytest.approx(mesh.volume, rel=1e-9)
        assert np.allclose(centroid, mesh.center_mass, atol=1e-12)
        mesh.density = 1.0
        assert np.allclose(inertia, mesh.moment_inertia, rtol=1e-9, atol=1e-15)
    inward = trimesh.creation.box([1, 1, 1])
    with pytest.raises(ValueError, match="no positive volume"):
        mesh_mass_properties(inward.vertices, inward.faces[:, ::-1])


def test_flat_clouds_fall_back_to_point_masses() -> None:
    rng = np.random.default_rng(1)
    flat = np.c_[rng.uniform(size=(100, 2)), np.zeros(100)]
    with pytest.raises(ValueError, match="hull"):
        hull_mass_properties(flat)
    centre, inertia = hull_centroid_inertia(flat, 2.0)
    r = flat - flat.mean(axis=0)
    expected = 2.0 / 100 * ((r * r).sum() * np.eye(3) - r.T @ r) + 1e-9 * np.eye(3)
    assert np.allclose(centre, flat.mean(axis=0)) and np.allclose(inertia, expected, atol=1e-15)
    # about the origin, the fallback is the point masses' inertia about the origin (Steiner is exact for them)
    p = flat
    assert np.allclose(hull_inertia(flat, 2.0), 2.0 / 100 * ((p * p).sum() * np.eye(3) - p.T @ p) + 1e-9 * np.eye(3),
                       atol=1e-12)

"""contact_net.core.surface: sensor-like clouds (on the surface, outward normals, deterministic), K-means regions,
geodesic contact heatmaps (peaks at the contacts, no leak through thin walls) and force maps (no overwrite,
largest norm 1, zeros without contacts)."""

from __future__ import annotations

import numpy as np
import pytest

from contact_net.core import surface
from contact_net.core.synthesis import objects

MUG = {"family": "mug", "params": {"radius": 0.4, "height": 1.0, "wall": 0.06, "bottom": 0.08,
                                   "handle_radius": 0.25, "handle_thickness": 0.05}, "seed": 0}


@pytest.fixture(scope="module")
def mug():
    mesh = objects.build_mesh(MUG, 0.15)
    scene = surface.MeshScene(mesh)
    points, normals = surface.sample_surface(mesh, np.random.default_rng(3), scene=scene)
    return mesh, scene, points, normals


def test_cloud_is_on_the_surface_with_outward_unit_normals(mug):
    _, scene, points, normals = mug
    assert points.shape == (surface.N_POINTS, 3) and normals.shape == points.shape
    assert points.dtype == np.float32 and normals.dtype == np.float32
    assert len(np.unique(points, axis=0)) == surface.N_POINTS
    assert np.max(np.abs(scene.signed_distance(points))) < 5e-5  # float32 ray casting
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-5)
    eps = 5e-4
    assert np.mean(scene.signed_distance(points + eps * normals) > 0) > 0.99
    assert np.mean(scene.signed_distance(points - eps * normals) < 0) > 0.99
    # Farthest-point sampling spreads the points: no two closer than a small fraction of the mean spacing.
    from scipy.spatial import cKDTree

    nn = cKDTree(points).query(points, k=2)[0][:, 1]
    assert nn.min() > 0.2 * np.median(nn)


def test_cloud_is_deterministic_under_the_seed(mug):
    mesh, scene, points, normals = mug
    again = surface.sample_surface(mesh, np.random.default_rng(3), scene=scene)
    assert np.array_equal(points, again[0]) and np.array_equal(normals, again[1])
    other = surface.sample_surface(mesh, np.random.default_rng(4), scene=scene)
    assert not np.array_equal(points, other[0])


def test_regions_are_32_seeded_clusters(mug):
    _, _, points, normals = mug
    regions = surface.compute_regions(points, normals, seed=5)
    assert regions.dtype == np.int16 and set(np.unique(regions)) == set(range(surface.N_REGIONS))
    assert np.array_equal(regions, surface.compute_regions(points, normals, seed=5))
    graph = surface.knn_graph(points, normals)
    adjacency = surface.region_adjacency(regions, graph)
    assert np.array_equal(adjacency, adjacency.T) and adjacency.diagonal().all()
    mask = surface.region_mask(regions, adjacency, np.array([10, 500]))
    assert mask.dtype == np.uint8 and mask[10] == 1 and mask[500] == 1 and 0 < mask.mean() < 1
    assert surface.region_mask(regions, adjacency, np.array([], dtype=np.int64)).all()


def test_heatmap_peaks_at_the_contacts_and_decays_with_geodesic_distance(mug):
    _, _, points, normals = mug
    graph = surface.knn_graph(points, normals)
    sigma = surface.heatmap_sigma(points)
    assert sigma == pytest.approx(0.15 / 25, rel=0.05)
    contacts = np.array([0, 1000])
    kernels = surface.contact_kernels(graph, contacts, sigma)
    heat = surface.heatmap_from_kernels(kernels, len(points))
    assert heat.dtype == np.float32 and heat.min() >= 0.0 and heat.max() <= 1.0
    assert np.allclose(heat[contacts], 1.0)
    d = surface.geodesic_distances(graph, contacts[:1])[0]
    near, far = d < sigma, d > 4 * sigma
    assert heat[near].min() > 0.5 and np.all(kernels[0][far] < np.exp(-8) + 1e-6)
    assert np.array_equal(heat, np.maximum(kernels[0], kernels[1]).astype(np.float32))


def test_heat_does_not_leak_through_a_thin_wall():
    slab = objects.build_mesh({"family": "box", "params": {"x": 1.0, "y": 1.0, "z": 0.03}, "seed": 0}, 0.2)
    points, normals = surface.sample_surface(slab, np.random.default_rng(0))
    top = np.flatnonzero(normals[:, 2] > 0.99)
    bottom = np.flatnonzero(normals[:, 2] < -0.99)
    contact = top[np.argmin(np.linalg.norm(points[top, :2], axis=1))]  # the centre of the top face
    below = bottom[np.argmin(np.linalg.norm(points[bottom, :2] - points[contact, :2], axis=1))]
    assert np.linalg.norm(points[below] - points[contact]) < 0.01  # 6 mm apart through the slab
    graph = surface.knn_graph(points, normals)
    kernels = surface.contact_kernels(graph, np.array([contact]), surface.heatmap_sigma(points))
    heat = surface.heatmap_from_kernels(kernels, len(points))
    assert heat[contact] == 1.0 and heat[below] < 1e-3


def test_forcemap_uses_the_dominant_contact_and_is_never_nan(mug):
    _, _, points, normals = mug
    graph = surface.knn_graph(points, normals)
    contacts = np.array([0, 1000])
    kernels = surface.contact_kernels(graph, contacts, surface.heatmap_sigma(points))
    forces = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 0.0]])
    fmap = surface.forcemap_from_kernels(kernels, forces, len(points))
    assert fmap.dtype == np.float32 and np.isfinite(fmap).all()
    assert np.max(np.linalg.norm(fmap, axis=1)) == pytest.approx(1.0)
    assert np.allclose(fmap[0], [0, 0, 1])  # the larger force, at its own contact: norm 1
    assert np.allclose(fmap[1000], [0.5, 0, 0])  # the other contact keeps its own force (no overwrite)
    dominant = np.argmax(kernels, axis=0)
    support = kernels.max(axis=0) > 1e-3
    direction = fmap[support] / np.linalg.norm(fmap[support], axis=1, keepdims=True)
    expected = forces[dominant[support]] / np.linalg.norm(forces[dominant[support]], axis=1, keepdims=True)
    assert np.allclose(direction, expected, atol=1e-5)
    empty = surface.forcemap_from_kernels(np.zeros((0, len(points))), np.zeros((0, 3)), len(points))
    assert empty.shape == (len(points), 3) and not empty.any()
    zero = surface.forcemap_from_kernels(kernels, np.zeros((2, 3)), len(points))
    assert np.isfinite(zero).all() and not zero.any()
    assert not surface.heatmap_from_kernels(np.zeros((0, len(points))), len(points)).any()

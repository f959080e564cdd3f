"""Object surface clouds and the ground-truth maps defined on them.

Sensor model (what the reference's ObjectModel does, docs/REFERENCE.md §2.1): ``n_cameras`` virtual cameras on a
randomly rotated sphere around the object, each casting ``rays_per_camera`` rays spread uniformly over the
cone that just covers the object's bounding sphere; the first hits, thinned by farthest-point sampling to
2048 points, with the outward face normals of the hit triangles. Parts that no camera sees (deep inside a
mug) stay unsampled, as with a real sensor. Rays are cast with Open3D's ``RaycastingScene`` (Embree):
measured here ~17 ms for 98k rays against 5k triangles on one thread, where trimesh's rtree ray caster took
~1.9 s for 16k rays (trimesh's pyembree backend is not installed).

Regions: K-means (32 clusters, seeded) on the reference's features ``[50 x, n, 10 normalise(x × n)]`` with
``x`` the points divided by the cloud's longest bounding-box edge.

Heatmaps: for each contact a Gaussian ``exp(-½ (d/σ)²)`` of the graph-geodesic distance ``d`` over a k-NN
graph of the cloud (edges between points whose normals differ by more than 120° are dropped, so heat does not
leak through thin walls), σ = longest bounding-box edge / 25; the contact heatmap is the max over contacts
(in [0, 1], 1 at each contact). Force map: at each point the force of the contact whose kernel is largest
there, times that kernel value; normalised to a largest norm of 1; all zero without contacts (never NaN).

Everything is in the object frame, metres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import sparse
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from contact_geometry.sampling import farthest_point_indices

N_POINTS = 2048
N_REGIONS = 32
KNN = 10
SIGMA_FRACTION = 1.0 / 25.0  # heatmap σ as a fraction of the longest bounding-box edge
MIN_NORMAL_DOT = -0.5  # k-NN edges between points whose normals are further apart than 120° are dropped


class SamplingError(ValueError):
    """The virtual sensor saw too little of the object to sample a cloud."""


@dataclass(frozen=True)
class SensorConfig:
    """The virtual sensor: cameras on a sphere of radius ``distance_factor × U(radius_range)`` × bounding
    radius around the centre of the bounding box."""

    n_cameras: int = 6
    rays_per_camera: int = 16384
    distance_factor: float = 2.0
    radius_range: tuple[float, float] = (0.75, 1.25)


class MeshScene:
    """A mesh in an Open3D ray-casting scene: first hits and (for watertight meshes) signed distances (metres).

    ``nthreads``: Open3D worker threads per query; 1 by default, since data synthesis runs one worker per core
    (0 = all cores).
    """

    def __init__(self, mesh, nthreads: int = 1) -> None:
        import open3d as o3d

        self.nthreads = int(nthreads)
        self._o3c = o3d.core
        self.scene = o3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, dtype=np.float32)),
                                 o3d.core.Tensor(np.asarray(mesh.faces, dtype=np.uint32)))
        self.face_normals = np.asarray(mesh.face_normals, dtype=np.float64)

    def cast(self, origins: np.ndarray, directions: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First hits: (hit mask (R,), triangle index (R,), -1 where missed) and distances along the rays."""
        rays = np.concatenate([origins, directions], axis=1).astype(np.float32)
        ans = self.scene.cast_rays(self._o3c.Tensor(rays), nthreads=self.nthreads)
        t_hit = ans["t_hit"].numpy().astype(np.float64)
        tri = ans["primitive_ids"].numpy().astype(np.int64)
        hit = np.isfinite(t_hit)
        tri[~hit] = -1
        return tri, t_hit

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distance (m) of each point to the surface: negative inside."""
        pts = np.ascontiguousarray(points, dtype=np.float32).reshape(-1, 3)
        if len(pts) == 0:
            return np.zeros(0)
        return self.scene.compute_signed_distance(self._o3c.Tensor(pts), nthreads=self.nthreads).numpy().astype(
            np.float64)


def camera_rays(center: np.ndarray, bounding_radius: float, rng: np.random.Generator,
                config: SensorConfig = SensorConfig()) -> tuple[np.ndarray, np.ndarray]:
    """Ray origins and unit directions (R, 3) of the virtual cameras (see the module docstring)."""
    rot = Rotation.random(random_state=rng)
    axes = np.concatenate([np.eye(3), -np.eye(3)])
    dirs_cam = rot.apply(axes)
    if config.n_cameras > 6:
        dirs_cam = np.concatenate([dirs_cam, Rotation.random(config.n_cameras - 6, random_state=rng).apply([0, 0, 1])])
    origins, directions = [], []
    for view in dirs_cam[: config.n_cameras]:
        distance = bounding_radius * config.distance_factor * rng.uniform(*config.radius_range)
        eye = center + view * distance
        half_angle = np.arcsin(min(bounding_radius / distance, 1.0))
        # Uniform over the cone's solid angle: cos θ uniform in [cos half_angle, 1], φ uniform.
        cos_t = rng.uniform(np.cos(half_angle), 1.0, config.rays_per_camera)
        sin_t = np.sqrt(1.0 - cos_t**2)
        phi = rng.uniform(0.0, 2 * np.pi, config.rays_per_camera)
        local = np.stack([sin_t * np.cos(phi), sin_t * np.sin(phi), cos_t], axis=1)
        # A frame whose z looks from the eye to the centre.
        frame = Rotation.align_vectors([-view], [[0.0, 0.0, 1.0]])[0]
        directions.append(frame.apply(local))
        origins.append(np.broadcast_to(eye, (config.rays_per_camera, 3)))
    return np.concatenate(origins), np.concatenate(directions)


def sample_surface(mesh, rng: np.random.Generator, n_points: int = N_POINTS, config: SensorConfig = SensorConfig(),
                   scene: MeshScene | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``n_points`` sensor-like surface points (float32 (N, 3), m) and their outward unit normals.

    Raises :class:`SamplingError` when the cameras see fewer than ``n_points`` distinct points.
    """
    scene = MeshScene(mesh) if scene is None else scene
    lo, hi = mesh.bounds
    center = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo) / 2)
    origins, dirs = camera_rays(center, radius, rng, config)
    tri, t_hit = scene.cast(origins, dirs)
    hit = tri >= 0
    pts = origins[hit] + dirs[hit] * t_hit[hit, None]
    normals = scene.face_normals[tri[hit]]
    # Distinct hits only (a repeated hit adds nothing), then a random 8x-denser subset: FPS is
    # O(n·N) and all ~50k hits would make it the slowest step.
    pts, keep = np.unique(np.round(pts, 7), axis=0, return_index=True)
    normals = normals[keep]
    if len(pts) <= n_points:
        raise SamplingError(f"the virtual cameras saw only {len(pts)} points (< {n_points})")
    if len(pts) > 8 * n_points:
        sub = np.sort(rng.choice(len(pts), 8 * n_points, replace=False))
        pts, normals = pts[sub], normals[sub]
    # In the cloud's own order (as the stored training data was made), not in the order of picking.
    idx = np.sort(farthest_point_indices(pts, n_points, start=int(rng.integers(len(pts)))))
    return pts[idx].astype(np.float32), normals[idx].astype(np.float32)


# ------------------------------------------------------------------------------------------------ regions


def region_features(points: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """The reference's K-means features ``[50 x, n, 10 normalise(x × n)]``, x in units of the longest bbox edge."""
    pts = np.asarray(points, dtype=np.float64)
    x = (pts - pts.mean(axis=0)) / max(float(np.ptp(pts, axis=0).max()), 1e-12)
    n = np.asarray(normals, dtype=np.float64)
    c = np.cross(x, n)
    c /= np.maximum(np.linalg.norm(c, axis=1, keepdims=True), 1e-9)
    return np.concatenate([50.0 * x, n, 10.0 * c], axis=1)


def compute_regions(points: np.ndarray, normals: np.ndarray, n_regions: int = N_REGIONS, seed: int = 0,
                    iterations: int = 50) -> np.ndarray:
    """K-means region of each point (int16 (N,), 0..n_regions-1), deterministic under ``seed``.

    k-means++ seeding and Lloyd iterations in numpy: 2048 x 32 is small, and sklearn's threaded KMeans took
    ~0.8 s here against ~20 ms for this loop on a shared 2-core machine.
    """
    x = region_features(points, normals)
    rng = np.random.default_rng(int(seed))
    centres = np.empty((n_regions, x.shape[1]))
    centres[0] = x[rng.integers(len(x))]
    d2 = np.sum((x - centres[0]) ** 2, axis=1)
    for i in range(1, n_regions):
        total = d2.sum()
        j = rng.choice(len(x), p=d2 / total) if total > 0 else rng.integers(len(x))
        centres[i] = x[j]
        np.minimum(d2, np.sum((x - centres[i]) ** 2, axis=1), out=d2)
    labels = np.full(len(x), -1)
    xx = np.sum(x * x, axis=1)[:, None]
    for _ in range(iterations):
        dist = xx - 2.0 * x @ centres.T + np.sum(centres * centres, axis=1)[None, :]
        new = np.argmin(dist, axis=1)
        if np.array_equal(new, labels):
            break
        labels = new
        counts = np.bincount(labels, minlength=n_regions)
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, x)
        filled = counts > 0
        centres[filled] = sums[filled] / counts[filled, None]
        # An empty cluster takes the point farthest from its centre (keeps exactly n_regions regions).
        for c in np.flatnonzero(~filled):
            far = int(np.argmax(np.min(dist, axis=1)))
            centres[c] = x[far]
            labels[far] = c
    # Relabel in order of first appearance: the same partition always gets the same ids.
    _, first = np.unique(labels, return_index=True)
    order = np.argsort(first)
    remap = np.empty(n_regions, dtype=np.int64)
    remap[np.unique(labels)[order]] = np.arange(len(order))
    return remap[labels].astype(np.int16)


def region_adjacency(region_id: np.ndarray, graph: sparse.csr_matrix, min_edges: int = 3) -> np.ndarray:
    """(R, R) bool: regions joined by at least ``min_edges`` edges of the k-NN graph (diagonal True)."""
    n_regions = int(region_id.max()) + 1
    coo = graph.tocoo()
    a, b = region_id[coo.row], region_id[coo.col]
    counts = np.zeros((n_regions, n_regions), dtype=np.int64)
    np.add.at(counts, (a, b), 1)
    adj = (counts + counts.T) >= min_edges
    np.fill_diagonal(adj, True)
    return adj


def region_mask(region_id: np.ndarray, adjacency: np.ndarray, contacts: np.ndarray) -> np.ndarray:
    """uint8 (N,): 1 on the regions containing the contacts and on the regions next to them."""
    contacts = np.asarray(contacts, dtype=np.int64)
    contacts = contacts[contacts >= 0]
    if len(contacts) == 0:
        return np.ones(len(region_id), dtype=np.uint8)
    selected = np.any(adjacency[region_id[contacts]], axis=0)
    return selected[region_id].astype(np.uint8)


# -------------------------------------------------------------------------------------- heat and force maps


def knn_graph(points: np.ndarray, normals: np.ndarray, k: int = KNN) -> sparse.csr_matrix:
    """Symmetric k-NN graph (N, N), edge weights = Euclidean lengths (m); edges across thin walls (normals
    more than 120° apart) are dropped."""
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    dist, idx = cKDTree(pts).query(pts, k=k + 1)
    rows = np.repeat(np.arange(len(pts)), k)
    cols = idx[:, 1:].ravel()
    w = dist[:, 1:].ravel()
    keep = np.einsum("ij,ij->i", nrm[rows], nrm[cols]) > MIN_NORMAL_DOT
    rows, cols, w = rows[keep], cols[keep], np.maximum(w[keep], 1e-9)
    g = sparse.coo_matrix((w, (rows, cols)), shape=(len(pts), len(pts))).tocsr()
    return g.maximum(g.T).tocsr()


def geodesic_distances(graph: sparse.csr_matrix, sources: np.ndarray) -> np.ndarray:
    """Graph-geodesic distances (len(sources), N), metres; inf where unreachable."""
    from scipy.sparse.csgraph import dijkstra

    sources = np.asarray(sources, dtype=np.int64)
    if len(sources) == 0:
        return np.zeros((0, graph.shape[0]))
    return np.atleast_2d(dijkstra(graph, directed=False, indices=sources))


def contact_kernels(graph: sparse.csr_matrix, contacts: np.ndarray, sigma: float) -> np.ndarray:
    """Per-contact Gaussian kernels (k, N) of geodesic distance, each 1 at its contact, in [0, 1]."""
    d = geodesic_distances(graph, contacts)
    with np.errstate(over="ignore", invalid="ignore"):
        kern = np.exp(-0.5 * (d / sigma) ** 2)
    kern[~np.isfinite(d)] = 0.0
    return kern


def heatmap_from_kernels(kernels: np.ndarray, n_points: int) -> np.ndarray:
    """The contact heatmap (N,) float32 in [0, 1]: max over contacts; zeros without contacts."""
    if len(kernels) == 0:
        return np.zeros(n_points, dtype=np.float32)
    return kernels.max(axis=0).astype(np.float32)


def forcemap_from_kernels(kernels: np.ndarray, forces: np.ndarray, n_points: int) -> np.ndarray:
    """The force map (N, 3) float32: the force of the contact with the largest kernel at each point, times that
    kernel, normalised to a largest norm of 1; zeros without contacts or forces (never NaN)."""
    out = np.zeros((n_points, 3), dtype=np.float64)
    if len(kernels) == 0:
        return out.astype(np.float32)
    forces = np.asarray(forces, dtype=np.float64).reshape(-1, 3)
    best = np.argmax(kernels, axis=0)
    value = kernels[best, np.arange(n_points)]
    out = forces[best] * value[:, None]
    peak = float(np.max(np.linalg.norm(out, axis=1)))
    if not np.isfinite(peak) or peak <= 0.0:
        return np.zeros((n_points, 3), dtype=np.float32)
    return (out / peak).astype(np.float32)


def heatmap_sigma(points: np.ndarray) -> float:
    """σ of the heatmap kernel: longest bounding-box edge / 25 (m)."""
    return float(np.ptp(np.asarray(points), axis=0).max()) * SIGMA_FRACTION

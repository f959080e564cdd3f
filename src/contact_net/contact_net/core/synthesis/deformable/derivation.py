"""The shared derivation of a deformable :class:`~contact_net.core.example.Example` (numpy; no simulation).

Fixed surface points (area-uniform candidates thinned by farthest-point sampling, as barycentric
coordinates on the rest mesh), interpolated vertex normals, and the contacts, heatmap and force map of
the grasped points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contact_geometry.sampling import farthest_point_indices
from contact_net.core import surface
from contact_net.core.example import MAX_CONTACTS, Example
from contact_net.core.record import Record
from contact_net.core.synthesis.deformable.common import HANDS


@dataclass(frozen=True)
class SurfaceSample:
    """``N_POINTS`` fixed points on a triangle mesh: triangle ``face`` and barycentric ``bary`` per point."""

    face: np.ndarray  # (N,) int64 triangle indices
    bary: np.ndarray  # (N, 3) float64

    def interpolate(self, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
        tri = vertices[faces[self.face]]  # (N, 3, 3)
        return np.einsum("nk,nkd->nd", self.bary, tri)

    def dominant_nodes(self, faces: np.ndarray) -> np.ndarray:
        """The mesh node with the largest barycentric weight of each point."""
        return faces[self.face, np.argmax(self.bary, axis=1)]


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int) -> SurfaceSample:
    """Area-uniform candidates (4n), thinned to ``n`` by farthest-point sampling: an even, seeded cover."""
    rng = np.random.default_rng(seed)
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    m = 4 * n
    face = rng.choice(len(faces), size=m, p=area / area.sum())
    u, v = rng.random(m), rng.random(m)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    bary = np.column_stack([1.0 - u - v, u, v])
    candidates = np.einsum("nk,nkd->nd", bary, tri[face])
    keep = farthest_point_indices(candidates, n)
    return SurfaceSample(face[keep], bary[keep])


def contact_maps(points: np.ndarray, normals: np.ndarray, contacts: np.ndarray,
                 forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(heatmap (N,), forcemap (N, 3)) of contact point indices and their force vectors, by the rigid
    generator's definitions (:mod:`contact_net.core.surface`, docs/REFERENCE.md §2.6): graph-geodesic Gaussian
    kernels, σ = longest bounding-box edge / 25, max over contacts; dominant contact's force × kernel,
    largest norm 1, never NaN."""
    n = len(points)
    graph = surface.knn_graph(points, normals)
    kernels = surface.contact_kernels(graph, np.asarray(contacts, dtype=np.int64), surface.heatmap_sigma(points))
    return surface.heatmap_from_kernels(kernels, n), surface.forcemap_from_kernels(kernels, forces, n)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 × area: area weighting
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def check_nodes(record: Record, n: int) -> None:
    for name in ("nodes_initial", "nodes_final"):
        if record.arrays[name].shape != (n, 3):
            raise ValueError(f"{record.kind} record: {name} has shape {record.arrays[name].shape}, its mesh {n} nodes")


def build_example(kind: str, meta: dict, points: np.ndarray, normals: np.ndarray, motion: np.ndarray,
             physics: np.ndarray, grasp_points: np.ndarray, displacement: np.ndarray,
             region_id: np.ndarray | None) -> Example:
    """Contacts = the cloud points nearest to the grasped points (deduplicated, ≤ 4); maps from them."""
    contacts: list[int] = []
    forces: list[np.ndarray] = []
    for gp, dv in zip(grasp_points[:MAX_CONTACTS], displacement[:MAX_CONTACTS]):
        i = int(np.argmin(np.sum((points - gp) ** 2, axis=1)))
        if i not in contacts:
            contacts.append(i)
            forces.append(np.asarray(dv, dtype=np.float64))
    idx = np.full(MAX_CONTACTS, -1, dtype=np.int32)
    idx[: len(contacts)] = contacts
    cf = np.zeros((MAX_CONTACTS, 3), dtype=np.float32)
    cf[: len(forces)] = forces
    heatmap, forcemap = contact_maps(points, normals, np.asarray(contacts), np.asarray(forces).reshape(-1, 3))
    n = len(points)
    return Example(
        object_type=kind,
        hand=meta.get("hand", HANDS[kind]),
        points=points.astype(np.float32),
        normals=normals.astype(np.float32),
        region_id=(np.full(n, -1, np.int16) if region_id is None else region_id.astype(np.int16)),
        region_mask=np.ones(n, np.uint8),
        motion=motion.astype(np.float32),
        physics=physics,
        contact_indices=idx,
        contact_forces=cf,
        heatmap=heatmap,
        forcemap=forcemap,
        wrench=np.zeros(6, np.float32),
        source=f"{kind}:{meta['object_id']}:{meta['seed']}",
    )

"""Procedural meshes for the simulated worlds: surfaces of revolution, tubes, prisms, cloth sheets, tet volumes.

Pure numpy; nothing here touches pybullet.  Meshes are written into a content-addressed cache
(:func:`cached_file`): a file's name carries the hash of its bytes, so pybullet's per-filename mesh
cache can never serve stale geometry, and processes building the same scene at once never write
half a file another one reads.

Conventions: metres; triangles counter-clockwise seen from outside (outward normals); a profile for
:func:`revolve` is a sequence of ``(r, z)`` points, revolved about the z axis.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contact_geometry import io

__all__ = [
    "Mesh",
    "TetMesh",
    "cache_dir",
    "cached_file",
    "connected_components",
    "grid_sheet",
    "point_in_polygon",
    "prism",
    "revolve",
    "tet_block",
    "tube",
]


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh: ``vertices`` (N, 3) float64, ``faces`` (M, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray

    def obj_text(self, name: str = "mesh") -> str:
        lines = [f"o {name}"]
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in self.vertices]
        lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in self.faces]
        return "\n".join(lines) + "\n"

    def merged(self, other: Mesh) -> Mesh:
        return Mesh(
            np.vstack([self.vertices, other.vertices]),
            np.vstack([self.faces, other.faces + len(self.vertices)]),
        )


@dataclass(frozen=True)
class TetMesh:
    """A tetrahedral volume: ``points`` (N, 3), ``tets`` (M, 4), each tet positively oriented."""

    points: np.ndarray
    tets: np.ndarray

    def vtk_text(self, title: str = "tet mesh") -> str:
        # pybullet's reader wants one point per line and a "4 a b c d" line per cell.
        lines = ["# vtk DataFile Version 2.0", title, "ASCII", "DATASET UNSTRUCTURED_GRID"]
        lines.append(f"POINTS {len(self.points)} double")
        lines += [f"{x:.6f} {y:.6f} {z:.6f}" for x, y, z in self.points]
        lines.append(f"CELLS {len(self.tets)} {5 * len(self.tets)}")
        lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in self.tets]
        lines.append(f"CELL_TYPES {len(self.tets)}")
        lines += ["10"] * len(self.tets)  # VTK_TETRA
        return "\n".join(lines) + "\n"

    def volumes(self) -> np.ndarray:
        a, b, c, d = (self.points[self.tets[:, i]] for i in range(4))
        return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


# ---------------------------------------------------------------------------------------------------------------
# Cache
# ---------------------------------------------------------------------------------------------------------------


CACHE_ENV = "CONTACT_SIM_CACHE"


def cache_dir() -> Path:
    """``$CONTACT_SIM_CACHE``, else ``$XDG_CACHE_HOME/contact_manipulation/sim_assets`` (``~/.cache`` by default)."""
    return io.cache_dir("contact_manipulation/sim_assets", env=CACHE_ENV)


def cached_file(text: str, stem: str, suffix: str, directory: Path | None = None) -> Path:
    """``text`` written once to ``<dir>/<stem>_<hash><suffix>`` (default dir: :func:`cache_dir`); its path."""
    return io.content_addressed_file(directory if directory is not None else cache_dir(), text, suffix, stem)


# ---------------------------------------------------------------------------------------------------------------
# Surface meshes
# ---------------------------------------------------------------------------------------------------------------


def revolve(profile: Sequence[Sequence[float]], segments: int = 32) -> Mesh:
    """Revolve a closed ``(r, z)`` polyline about z into a closed surface.

    The profile runs so that the solid lies to its left in the (r, z) half-plane (e.g. up the
    outside of a cup wall, down its inside); points with ``r == 0`` become single pole vertices.
    """
    prof = np.asarray(profile, dtype=np.float64)
    if prof.ndim != 2 or prof.shape[1] != 2 or len(prof) < 3:
        raise ValueError("profile must be at least three (r, z) points")
    theta = np.linspace(0.0, 2 * np.pi, segments, endpoint=False)
    cos, sin = np.cos(theta), np.sin(theta)
    vertices: list[np.ndarray] = []
    rings: list[list[int]] = []  # vertex index per angle, one list per profile point
    for r, z in prof:
        if r <= 1e-12:
            rings.append([len(vertices)] * segments)
            vertices.append(np.array([0.0, 0.0, z]))
        else:
            start = len(vertices)
            vertices.extend(np.column_stack([r * cos, r * sin, np.full(segments, z)]))
            rings.append(list(range(start, start + segments)))
    faces = []
    n = len(prof)
    for i in range(n):
        lower, upper = rings[i], rings[(i + 1) % n]
        for k in range(segments):
            k1 = (k + 1) % segments
            a, b, c, d = lower[k], lower[k1], upper[k1], upper[k]
            # Going along the profile with the solid on the left, (a, b, c) faces outward.
            for tri in ((a, b, c), (a, c, d)):
                if len(set(tri)) == 3:
                    faces.append(tri)
    return Mesh(np.asarray(vertices), np.asarray(faces, dtype=np.int64))


def tube(path: Sequence[Sequence[float]], radius: float, sides: int = 12) -> Mesh:
    """A tube of circular section along an open 3-D polyline, capped at both ends."""
    pts = np.asarray(path, dtype=np.float64)
    if len(pts) < 2:
        raise ValueError("a tube needs at least two path points")
    tangents = np.gradient(pts, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    ref = np.array([0.0, 0.0, 1.0]) if abs(tangents[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    phi = np.linspace(0.0, 2 * np.pi, sides, endpoint=False)
    rings = []
    normal = np.cross(ref, tangents[0])
    for t in tangents:
        normal = normal - t * (normal @ t)  # parallel transport: no twist along the path
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(np.outer(np.cos(phi), normal) + np.outer(np.sin(phi), binormal))
    vertices = np.vstack([p + radius * ring for p, ring in zip(pts, rings)])
    faces = []
    for i in range(len(pts) - 1):
        for k in range(sides):
            a, b = i * sides + k, i * sides + (k + 1) % sides
            c, d = b + sides, a + sides
            faces += [(a, b, c), (a, c, d)]
    first, last = len(vertices), len(vertices) + 1
    vertices = np.vstack([vertices, pts[0], pts[-1]])
    end = (len(pts) - 1) * sides
    for k in range(sides):
        faces.append((first, (k + 1) % sides, k))
        faces.append((last, end + k, end + (k + 1) % sides))
    return Mesh(vertices, np.asarray(faces, dtype=np.int64))


def prism(outline: Sequence[Sequence[float]], z0: float, z1: float) -> Mesh:
    """A convex polygon (x, y, counter-clockwise) extruded from ``z0`` to ``z1``."""
    poly = np.asarray(outline, dtype=np.float64)
    n = len(poly)
    if n < 3:
        raise ValueError("an outline needs at least three points")
    bottom = np.column_stack([poly, np.full(n, z0)])
    top = np.column_stack([poly, np.full(n, z1)])
    faces = []
    for i in range(1, n - 1):
        faces.append((0, i + 1, i))  # bottom, facing -z
        faces.append((n, n + i, n + i + 1))  # top, facing +z
    for i in range(n):
        j = (i + 1) % n
        faces += [(i, j, n + j), (i, n + j, n + i)]
    return Mesh(np.vstack([bottom, top]), np.asarray(faces, dtype=np.int64))


# ---------------------------------------------------------------------------------------------------------------
# Cloth sheets
# ---------------------------------------------------------------------------------------------------------------


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of (N, 2) points against a closed (K, 2) polygon."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = polygon[:, 0][None, :], polygon[:, 1][None, :]
    x1, y1 = np.roll(polygon[:, 0], -1)[None, :], np.roll(polygon[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


def grid_sheet(outline: Sequence[Sequence[float]], spacing: float) -> Mesh:
    """A flat (z = 0) triangulated grid of the square cells whose centres lie inside ``outline``.

    Only vertices used by a kept cell are kept, so the sheet has the outline's shape to within one
    cell; vertices are centred on their mean so the mesh frame is the sheet's centre.
    """
    poly = np.asarray(outline, dtype=np.float64)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    nx = max(1, round((hi[0] - lo[0]) / spacing))
    ny = max(1, round((hi[1] - lo[1]) / spacing))
    xs = np.linspace(lo[0], hi[0], nx + 1)
    ys = np.linspace(lo[1], hi[1], ny + 1)
    cx, cy = np.meshgrid((xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2, indexing="ij")
    inside = point_in_polygon(np.column_stack([cx.ravel(), cy.ravel()]), poly).reshape(nx, ny)
    vid = -np.ones((nx + 1, ny + 1), dtype=np.int64)
    for i, j in zip(*np.nonzero(inside)):
        for di in (0, 1):
            for dj in (0, 1):
                vid[i + di, j + dj] = 0
    used = np.argwhere(vid == 0)
    vid[used[:, 0], used[:, 1]] = np.arange(len(used))
    vertices = np.column_stack([xs[used[:, 0]], ys[used[:, 1]], np.zeros(len(used))])
    faces = []
    for i, j in zip(*np.nonzero(inside)):
        a, b, c, d = vid[i, j], vid[i + 1, j], vid[i + 1, j + 1], vid[i, j + 1]
        # Alternate the diagonal so the sheet has no preferred shear direction.
        faces += [(a, b, c), (a, c, d)] if (i + j) % 2 == 0 else [(a, b, d), (b, c, d)]
    vertices[:, :2] -= vertices[:, :2].mean(axis=0)
    return Mesh(vertices, np.asarray(faces, dtype=np.int64))


def connected_components(faces: np.ndarray, n_vertices: int) -> int:
    """Number of connected components of a mesh's vertex graph (isolated vertices count)."""
    parent = np.arange(n_vertices)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    for tri in np.asarray(faces):
        roots = [find(int(v)) for v in tri]
        for r in roots[1:]:
            parent[find(r)] = find(roots[0])
    return len({find(i) for i in range(n_vertices)})


# ---------------------------------------------------------------------------------------------------------------
# Tetrahedral volumes
# ---------------------------------------------------------------------------------------------------------------

# Kuhn's subdivision of a cube into six tetrahedra along its main diagonal: neighbouring cubes
# split their shared faces the same way, so the whole grid is conforming.
_KUHN = (
    ((0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (0, 1, 1), (1, 1, 1)),
)


def tet_block(size: Sequence[float], nodes_per_axis: int, roundness: float = 0.0) -> TetMesh:
    """A box of ``size`` (x, y, z) as a Kuhn-subdivided node grid, centred at the origin.

    ``roundness`` in [0, 1] blends the box towards the ellipsoid inscribed in it (a lump of
    plasticine rather than a brick); the node count is ``nodes_per_axis ** 3``.
    """
    n = int(nodes_per_axis)
    if n < 2:
        raise ValueError("nodes_per_axis must be at least 2")
    if not 0.0 <= roundness <= 1.0:
        raise ValueError("roundness must be in [0, 1]")
    g = np.linspace(-1.0, 1.0, n)
    u = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)  # index (i * n + j) * n + k
    # Cube → ball (the standard area-preserving-ish map), then blend.
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    ball = u * np.column_stack(
        [
            np.sqrt(np.clip(1 - y**2 / 2 - z**2 / 2 + y**2 * z**2 / 3, 0, None)),
            np.sqrt(np.clip(1 - z**2 / 2 - x**2 / 2 + z**2 * x**2 / 3, 0, None)),
            np.sqrt(np.clip(1 - x**2 / 2 - y**2 / 2 + x**2 * y**2 / 3, 0, None)),
        ]
    )
    points = ((1 - roundness) * u + roundness * ball) * (np.asarray(size, dtype=np.float64) / 2)

    def index(i: int, j: int, k: int) -> int:
        return (i * n + j) * n + k

    tets = []
    for i in range(n - 1):
        for j in range(n - 1):
            for k in range(n - 1):
                for corners in _KUHN:
                    tets.append([index(i + a, j + b, k + c) for a, b, c in corners])
    tets = np.asarray(tets, dtype=np.int64)
    mesh = TetMesh(points, tets)
    flip = mesh.volumes() < 0
    tets[flip, 1], tets[flip, 2] = tets[flip, 2].copy(), tets[flip, 1].copy()
    mesh = TetMesh(points, tets)
    if np.any(mesh.volumes() <= 0):
        raise ValueError("roundness too high: degenerate tetrahedra")
    return mesh

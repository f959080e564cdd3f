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

from contact_geometry import io, meshes

__all__ = [
    "Mesh",
    "TetMesh",
    "cache_dir",
    "cached_file",
    "grid_sheet",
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
        return meshes.tet_volumes(self.points, self.tets)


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


def grid_sheet(outline: Sequence[Sequence[float]], spacing: float) -> Mesh:
    """:func:`contact_geometry.meshes.grid_sheet` of ``outline``, its vertices centred on their mean so that the
    mesh frame is the sheet's centre."""
    vertices, faces = meshes.grid_sheet(np.asarray(outline, dtype=np.float64), spacing)
    vertices[:, :2] -= vertices[:, :2].mean(axis=0)
    return Mesh(vertices, faces)


# ---------------------------------------------------------------------------------------------------------------
# Tetrahedral volumes
# ---------------------------------------------------------------------------------------------------------------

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
    points = meshes.cube_to_ball(n, roundness) * (np.asarray(size, dtype=np.float64) / 2)
    mesh = TetMesh(points, meshes.orient_tets(points, meshes.kuhn_tets(n)))
    if np.any(mesh.volumes() <= 0):
        raise ValueError("roundness too high: degenerate tetrahedra")
    return mesh

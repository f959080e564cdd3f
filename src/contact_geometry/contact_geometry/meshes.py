"""Procedural mesh pieces shared by the simulator's soft bodies and the deformable data synthesis: the even-odd
point-in-polygon test, flat triangulated sheets of an outline, Kuhn-subdivided tetrahedral node grids (with the
cube-to-ball map that rounds a box into a lump), tetrahedron volumes and mesh connectivity. Metres; triangles
counter-clockwise seen from +z (outward), tetrahedra positively oriented once :func:`orient_tets` has run.
"""

from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components as _graph_components

__all__ = ["KUHN", "connected_components", "cube_to_ball", "grid_sheet", "kuhn_tets", "orient_tets",
           "point_in_polygon", "tet_volumes"]

# Kuhn's subdivision of a cube into six tetrahedra along its main diagonal: neighbouring cubes split their shared
# faces the same way, so a whole grid of cubes is conforming.
KUHN = (
    ((0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (0, 1, 1), (1, 1, 1)),
)


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """Even-odd test of ``(N, 2)`` points against a closed ``(K, 2)`` polygon → ``(N,)`` bool."""
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = polygon[:, 0][None, :], polygon[:, 1][None, :]
    x1, y1 = np.roll(polygon[:, 0], -1)[None, :], np.roll(polygon[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


def grid_sheet(outline: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) at z = 0, faces (m, 3)): a flat triangulated grid of the square cells (side about
    ``spacing``) whose centres lie inside the ``(K, 2)`` ``outline``, in outline coordinates.

    Only vertices of kept cells are kept (in grid order), so the sheet has the outline's shape to within one cell;
    the cells' diagonals alternate (no preferred shear direction). The order of vertices and faces is part of the
    contract: stored cloth records refer to faces by index.
    """
    outline = np.asarray(outline, dtype=np.float64)
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    nx = max(1, round((hi[0] - lo[0]) / spacing))
    ny = max(1, round((hi[1] - lo[1]) / spacing))
    xs = np.linspace(lo[0], hi[0], nx + 1)
    ys = np.linspace(lo[1], hi[1], ny + 1)
    cx, cy = np.meshgrid((xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2, indexing="ij")
    inside = point_in_polygon(np.column_stack([cx.ravel(), cy.ravel()]), outline).reshape(nx, ny)
    used = np.zeros((nx + 1, ny + 1), dtype=bool)
    ci, cj = np.nonzero(inside)
    for di in (0, 1):
        for dj in (0, 1):
            used[ci + di, cj + dj] = True
    vid = -np.ones((nx + 1, ny + 1), dtype=np.int64)
    ui, uj = np.nonzero(used)
    vid[ui, uj] = np.arange(len(ui))
    vertices = np.column_stack([xs[ui], ys[uj], np.zeros(len(ui))])
    a, b, c, d = vid[ci, cj], vid[ci + 1, cj], vid[ci + 1, cj + 1], vid[ci, cj + 1]
    even = (ci + cj) % 2 == 0
    faces = np.concatenate([
        np.column_stack([a, b, c])[even], np.column_stack([a, c, d])[even],
        np.column_stack([a, b, d])[~even], np.column_stack([b, c, d])[~even],
    ])
    return vertices, faces


def connected_components(faces: np.ndarray, n_vertices: int) -> int:
    """Number of connected components of a mesh's vertex graph (isolated vertices count)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    rows = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    cols = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n_vertices, n_vertices))
    return int(_graph_components(graph, directed=False)[0])


def cube_to_ball(n: int, roundness: float) -> np.ndarray:
    """The ``n³`` nodes of a grid over [-1, 1]³ (index ``(i n + j) n + k``), blended by ``roundness`` in [0, 1]
    towards their image under the cube-to-ball map (0: the cube, 1: the inscribed ball)."""
    g = np.linspace(-1.0, 1.0, n)
    u = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    ball = u * np.column_stack([
        np.sqrt(np.clip(1 - y**2 / 2 - z**2 / 2 + y**2 * z**2 / 3, 0, None)),
        np.sqrt(np.clip(1 - z**2 / 2 - x**2 / 2 + z**2 * x**2 / 3, 0, None)),
        np.sqrt(np.clip(1 - x**2 / 2 - y**2 / 2 + x**2 * y**2 / 3, 0, None)),
    ])
    return (1 - roundness) * u + roundness * ball


def kuhn_tets(n: int) -> np.ndarray:
    """``(6 (n-1)³, 4)`` node indices of the Kuhn tetrahedra of an ``n³`` node grid (as :func:`cube_to_ball`
    numbers it), :data:`KUHN` pattern by pattern, cubes in grid order within each; not yet oriented."""
    index = np.arange(n**3).reshape(n, n, n)
    return np.concatenate([
        np.column_stack([index[a:n - 1 + a, b:n - 1 + b, c:n - 1 + c].ravel() for a, b, c in corners])
        for corners in KUHN
    ])


def tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes ``(T,)`` of tetrahedra ``(a, b, c, d)``: positive when ``d`` is on the side of ``(a, b, c)``
    that its counter-clockwise normal points to."""
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def orient_tets(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """``tets`` with the second and third node of every negative one swapped (a copy): all positively oriented
    (degenerate ones stay at volume 0)."""
    tets = np.array(tets, dtype=np.int64)
    flip = tet_volumes(points, tets) < 0
    tets[flip, 1], tets[flip, 2] = tets[flip, 2].copy(), tets[flip, 1].copy()
    return tets

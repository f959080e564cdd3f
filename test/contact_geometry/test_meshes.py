"""contact_geometry.meshes: outline sheets, Kuhn tetrahedral grids, the polygon test and connectivity."""

from __future__ import annotations

import numpy as np
import pytest

from contact_geometry.mass import mesh_mass_properties
from contact_geometry.meshes import (
    connected_components,
    cube_to_ball,
    grid_sheet,
    kuhn_tets,
    orient_tets,
    point_in_polygon,
    tet_volumes,
)

SQUARE = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
L_SHAPE = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.0], [1.0, 1.0], [1.0, 2.0], [0.0, 2.0]])


def test_point_in_polygon_is_the_even_odd_rule() -> None:
    pts = np.array([[0.5, 0.5], [1.5, 0.5], [1.5, 1.5], [0.5, 1.5], [-0.1, 0.5], [2.1, 0.5]])
    assert point_in_polygon(pts, L_SHAPE).tolist() == [True, True, False, True, False, False]


def test_grid_sheet_covers_the_outline_with_consistent_triangles() -> None:
    vertices, faces = grid_sheet(L_SHAPE, 0.1)
    assert np.all(vertices[:, 2] == 0.0) and faces.shape == (2 * 300, 3)  # 3 of the 4 unit squares: 300 cells
    tri = vertices[faces]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])[:, 2]
    assert np.all(cross > 0)  # counter-clockwise seen from +z
    assert 0.5 * cross.sum() == pytest.approx(3.0)  # the area of the L
    assert len(np.unique(faces)) == len(vertices)  # no unused vertex
    assert connected_components(faces, len(vertices)) == 1
    again = grid_sheet(L_SHAPE, 0.1)
    assert np.array_equal(again[0], vertices) and np.array_equal(again[1], faces)  # the order is the contract


def test_connected_components_counts_isolated_vertices() -> None:
    _, faces = grid_sheet(SQUARE, 0.5)
    assert connected_components(faces, 9) == 1
    assert connected_components(faces, 11) == 3
    assert connected_components(np.zeros((0, 3), int), 4) == 4


@pytest.mark.parametrize("roundness", [0.0, 0.5, 1.0])
def test_kuhn_grids_fill_the_box_or_the_lump(roundness: float) -> None:
    n = 5
    points = cube_to_ball(n, roundness)
    tets = orient_tets(points, kuhn_tets(n))
    assert tets.shape == (6 * (n - 1) ** 3, 4) and len(points) == n**3
    vol = tet_volumes(points, tets)
    assert np.all(vol > 0)
    # conforming: every interior triangle is shared by exactly two tetrahedra, the boundary is a closed surface
    tri = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [0, 3, 2]], tets[:, [1, 2, 3]]])
    _, inverse, counts = np.unique(np.sort(tri, axis=1), axis=0, return_inverse=True, return_counts=True)
    assert set(counts.tolist()) == {1, 2}
    boundary = tri[counts[inverse.ravel()] == 1]
    volume, _, _ = mesh_mass_properties(points, boundary)
    assert volume == pytest.approx(vol.sum(), rel=1e-9)
    if roundness == 0.0:
        assert vol.sum() == pytest.approx(8.0)  # the cube [-1, 1]³
    if roundness == 1.0:
        assert np.linalg.norm(points, axis=1).max() == pytest.approx(1.0)  # inside the unit ball, touching it

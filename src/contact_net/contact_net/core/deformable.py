"""Deformable examples: cloth (2-D), plasticine (3-D) and rope (1-D), simulated in pybullet.

Each kind has the generator API of ``contact_net.core.rigid``: ``generate(task) -> GenResult`` with a task
``{"kind": "cloth" | "plasticine" | "rope", "recipe": {...}, "seed": int, "count": int}`` and
``derive(record) -> Example``.

What is simulated (seed paper, section II.B and II.C; docs/REFERENCE.md §2)
----------------------------------------------------------------------
- **Cloth**: a square/towel or a T-shirt outline as a triangulated grid sheet (≤ 3500 vertices, one
  connected component), a pybullet mass-spring soft body. It is dropped flat onto the table from a few
  centimetres (the initial state); then one or two keypoints are grasped and either dragged along a random
  lifted path or folded across one of the garment's fold lines. Recorded: density, friction, stretch,
  bend and damping stiffness.
- **Plasticine**: a soft lump (a rounded, tapered, bent box) as a neo-Hookean tetrahedral volume. Its
  2048 surface points are K-means-clustered into 100 clusters; one cluster is pulled along one random
  displacement. ``applyExternalForce`` does nothing on soft bodies, so the cluster's mesh nodes are
  anchored to a kinematic gripper body that is moved. Recorded: friction, Young's modulus, Poisson ratio
  (and density). 100 examples per object by default.
- **Rope**: a chain of capsules joined by point-to-point constraints, laid on the table along a random
  smooth curve; one or two segments are grasped and moved (lifted, carried, put down).

The gripper follows a smooth (smoothstep-timed) polyline; the example's state is read while it is held
at its last waypoint after a short hold. Self-collision is off (a folded layer may sink through the layer
below onto the table; the motion field is unaffected in the plane).

What is stored (a :class:`~contact_net.core.record.Record`)
-----------------------------------------------------------
The recipe, seed, physical parameters and action in ``meta``; in ``arrays`` the simulated state at the
level of the simulation mesh, which is what makes the derivation cheap and exact:

====================  ===========================================================  ================
array                 content                                                      dtype
====================  ===========================================================  ================
``nodes_initial``     cloth/plasticine mesh nodes, initial state, world frame      int16 (n, 3)
``nodes_final``       the same after the action                                    int16 (n, 3)
``grasp_nodes``       grasped (anchored) mesh nodes                                int32 (g,)
``segments_*``        rope segment ``pos`` (int16 (s, 3)) and ``quat`` (int16 (s, 4))
                      for ``initial`` and ``final``
``grasp_segments``    grasped rope segments                                        int32 (g,)
``gripper_displacement``  per gripper, final minus initial position, metres        float32 (m, 3)
====================  ===========================================================  ================

Positions are fixed point with step :data:`POSITION_STEP_M` = 2⁻¹⁴ m (61 µm, range ±2 m, exact in float32);
quaternions (x, y, z, w) with step 1/32767. A cloth of 300 nodes stores 3.6 kB, a plasticine lump of 125
nodes 1.5 kB, a rope of 24 segments 0.7 kB, plus a few hundred bytes of JSON.

How an :class:`Example` is derived (deterministic, no simulation)
-----------------------------------------------------------------
The recipe rebuilds the mesh (or the rope's capsules); 2048 surface points are fixed per recipe as
barycentric coordinates on the rest mesh (area-uniform candidates, then farthest-point sampling) and
interpolated on the initial and final node positions: ``points`` = initial, ``motion`` = final − initial.
The object frame is the world frame (z up, table at z = 0) translated to the initial state's centre of
mass (area centroid of the sheet, volume centroid of the tets, mean of the equal-mass segments). Normals
are interpolated vertex normals (up for a flat cloth, outward for the volume, radial for the rope).
Contacts are the cloud points nearest to the grasped points (up to 4); ``contact_forces`` are their
grippers' displacements (metres). Heatmap and force map are those of the rigid examples
(:mod:`contact_net.core.surface`: graph-geodesic Gaussian per contact on the k-NN graph, σ = longest
bounding-box edge / 25, max over contacts; each point gets its dominant contact's displacement times that
kernel, scaled to a largest norm of 1, never NaN). Region mask: all ones; ``region_id``: the 100 K-means
clusters for plasticine (``surface.compute_regions`` on the rest shape), -1 (none) otherwise. Surface
samples and clusters depend only on the recipe and are cached in memory per process.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import itertools
import json
import math
import os
import sys
from collections.abc import Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from contact_net.core.example import MAX_CONTACTS, N_POINTS, Example, physics_vector
from contact_net.core.record import GenResult, Record

__all__ = [
    "DERIVE_VERSION",
    "HANDS",
    "KINDS",
    "POSITION_STEP_M",
    "ClothPhysics",
    "PlasticinePhysics",
    "RopePhysics",
    "derive",
    "generate",
    "recipe_key",
    "sample_recipes",
]

DERIVE_VERSION = "deformable-1"  # bump when generate() or derive() change what a record means
KINDS = ("cloth", "plasticine", "rope")
HANDS = {"cloth": "kg3_gripper", "plasticine": "leap_hand", "rope": "leap_hand"}  # as in the reference's data
TIMESTEP_S = 1.0 / 240.0
POSITION_STEP_M = 2.0**-14
QUATERNION_STEP = 1.0 / 32767.0
MAX_CLOTH_VERTICES = 3500
PLASTICINE_CLUSTERS = 100
PLASTICINE_EXAMPLES_PER_OBJECT = 100
MIN_MOTION_M = 0.01  # an example whose largest point displacement is below this is rejected
_MAX_ATTEMPT_FACTOR = 3  # attempts per requested example before a task gives up


# ---------------------------------------------------------------------------------------------------------------
# Physical parameters
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class ClothPhysics:
    """A pybullet mass-spring cloth. Stiffnesses are pybullet's spring constants (N/m per spring)."""

    density_kg_m2: float
    friction: float
    stretch_stiffness: float  # springElasticStiffness
    bend_stiffness: float  # springBendingStiffness
    damping: float = 0.1  # springDampingStiffness (without damping the sheet explodes)
    collision_margin_m: float = 0.005

    @staticmethod
    def sample(rng: np.random.Generator) -> ClothPhysics:
        return ClothPhysics(
            density_kg_m2=_r(rng.uniform(0.08, 0.35)),  # tissue to denim
            friction=_r(rng.uniform(0.2, 1.0)),
            stretch_stiffness=_r(math.exp(rng.uniform(math.log(20.0), math.log(120.0)))),
            bend_stiffness=_r(math.exp(rng.uniform(math.log(0.2), math.log(5.0)))),
        )


@dataclass(frozen=True)
class PlasticinePhysics:
    """A neo-Hookean volume. pybullet is stable at 240 Hz for about 2 kPa ≤ μ and λ ≤ 32 kPa (measured)."""

    youngs_modulus_pa: float
    poisson_ratio: float
    friction: float
    density_kg_m3: float
    damping: float = 0.05
    collision_margin_m: float = 0.002

    @property
    def lame_mu_pa(self) -> float:
        return self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda_pa(self) -> float:
        e, nu = self.youngs_modulus_pa, self.poisson_ratio
        return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @staticmethod
    def sample(rng: np.random.Generator) -> PlasticinePhysics:
        e = math.exp(rng.uniform(math.log(6.0e3), math.log(3.0e4)))
        nu = rng.uniform(0.15, 0.45)
        # Cap ν where λ would leave the stable range: λ(ν) is increasing, so bisect for λ = 32 kPa.
        lo, hi = 0.0, nu
        if e * nu / ((1 + nu) * (1 - 2 * nu)) > 3.2e4:
            for _ in range(40):
                mid = (lo + hi) / 2
                lo, hi = (mid, hi) if e * mid / ((1 + mid) * (1 - 2 * mid)) < 3.2e4 else (lo, mid)
            nu = lo
        return PlasticinePhysics(
            youngs_modulus_pa=_r(e, 1),
            poisson_ratio=_r(nu),
            friction=_r(rng.uniform(0.3, 1.2)),
            density_kg_m3=_r(rng.uniform(1200.0, 2000.0), 1),
        )


@dataclass(frozen=True)
class RopePhysics:
    """Capsules with point-to-point joints; a little rolling friction keeps a straight chain from rolling away."""

    friction: float
    mass_per_length_kg_m: float
    rolling_friction: float = 1e-4
    joint_max_force_n: float = 50.0

    @staticmethod
    def sample(rng: np.random.Generator) -> RopePhysics:
        return RopePhysics(friction=_r(rng.uniform(0.3, 1.2)), mass_per_length_kg_m=_r(rng.uniform(0.03, 0.12)))


# ---------------------------------------------------------------------------------------------------------------
# Recipes
# ---------------------------------------------------------------------------------------------------------------


def _r(x: float, digits: int = 4) -> float:
    """Recipe and parameter values are rounded: they are the source of truth and must stay short in JSON."""
    return float(round(float(x), digits))


def recipe_key(kind: str, recipe: dict[str, Any]) -> str:
    """A stable 16-hex-digit hash of a deformable recipe."""
    text = kind + ":" + json.dumps(recipe, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _seed_of(*parts: Any) -> int:
    return int(hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:8], 16)


def sample_recipes(kind: str, rng: np.random.Generator, n: int) -> list[dict[str, Any]]:
    """``n`` object recipes of a deformable ``kind`` (each a JSON-able dict that rebuilds its mesh)."""
    sampler = {"cloth": _sample_cloth_recipe, "plasticine": _sample_plasticine_recipe, "rope": _sample_rope_recipe}
    if kind not in sampler:
        raise KeyError(f"unknown deformable kind {kind!r}; kinds are {KINDS}")
    return [sampler[kind](rng) for _ in range(n)]


def _sample_cloth_recipe(rng: np.random.Generator) -> dict[str, Any]:
    target_nodes = rng.uniform(180, 360)  # soft-body contact cost grows faster than the node count
    for _ in range(20):
        if rng.random() < 0.5:
            w = rng.uniform(0.3, 0.7)
            params = {"width_m": _r(w), "height_m": _r(w * rng.uniform(0.6, 1.0))}
            recipe: dict[str, Any] = {"shape": "square", "params": params}
        else:
            bw = rng.uniform(0.36, 0.52)
            length = rng.uniform(0.5, 0.72)
            params = {
                "body_width_m": _r(bw),
                "length_m": _r(length),
                "sleeve_span_m": _r(bw * rng.uniform(1.45, 1.8)),
                "sleeve_width_m": _r(length * rng.uniform(0.22, 0.32)),
                "neck_width_m": _r(bw * rng.uniform(0.3, 0.42)),
                "neck_depth_m": _r(length * rng.uniform(0.07, 0.12)),
            }
            recipe = {"shape": "tshirt", "params": params}
        area = _polygon_area(_cloth_outline(recipe))
        recipe["spacing_m"] = _r(math.sqrt(area / target_nodes), 3)
        try:
            _cloth_geometry(json.dumps(recipe, sort_keys=True))
        except ValueError:
            continue
        return recipe
    raise RuntimeError("could not sample a valid cloth recipe in 20 tries")


def _sample_plasticine_recipe(rng: np.random.Generator) -> dict[str, Any]:
    for _ in range(20):
        size = sorted(rng.uniform(0.04, 0.12, size=3), reverse=True)
        recipe = {
            "size_m": [_r(size[0]), _r(size[1]), _r(min(size[2], 0.8 * size[1]))],
            "roundness": _r(rng.uniform(0.2, 0.85)),
            "taper": _r(rng.uniform(0.0, 0.4)),
            "bend": _r(rng.uniform(-0.4, 0.4)),
            "nodes_per_axis": 5,  # 125 nodes: about 270 steps/s here; 6 (216 nodes) halves that
        }
        try:
            _volume_geometry(json.dumps(recipe, sort_keys=True))
        except ValueError:
            continue
        return recipe
    raise RuntimeError("could not sample a valid plasticine recipe in 20 tries")


def _sample_rope_recipe(rng: np.random.Generator) -> dict[str, Any]:
    radius = rng.uniform(0.005, 0.01)
    return {
        "segments": int(rng.integers(16, 33)),
        "segment_length_m": _r(max(rng.uniform(0.02, 0.035), 2.5 * radius)),
        "radius_m": _r(radius),
    }


# ---------------------------------------------------------------------------------------------------------------
# Geometry: sheets, tet volumes, surface samples (numpy; FPS and K-means of contact_net.core.surface)
# ---------------------------------------------------------------------------------------------------------------


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _cloth_outline(recipe: dict[str, Any]) -> np.ndarray:
    """The sheet's outline, counter-clockwise (x across, y up the garment; T-shirt hem at y = 0)."""
    p = recipe["params"]
    if recipe["shape"] == "square":
        w, h = p["width_m"], p["height_m"]
        return np.array([(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)])
    if recipe["shape"] != "tshirt":
        raise ValueError(f"unknown cloth shape {recipe['shape']!r}")
    bw, length, span, sw = p["body_width_m"] / 2, p["length_m"], p["sleeve_span_m"] / 2, p["sleeve_width_m"]
    nw, nd = p["neck_width_m"] / 2, p["neck_depth_m"]
    if not (0 < bw < span and 0 < sw < length and 0 < nw < bw and 0 < nd < length - sw):
        raise ValueError("tshirt: need body width < sleeve span, sleeve width < length, the neck inside the body")
    neck = [(nw * math.cos(t), length - nd * math.sin(t)) for t in np.linspace(0.0, math.pi, 9)]
    right = [(bw, 0.0), (bw, length - sw), (span, length - sw), (span, length)]
    left = [(-span, length), (-span, length - sw), (-bw, length - sw), (-bw, 0.0)]
    return np.array([*right, *neck, *left])


def _cloth_keypoints(recipe: dict[str, Any]) -> dict[str, tuple[float, float]]:
    """Named keypoints in outline coordinates (corners, edge midpoints; hem, cuffs, shoulders for a T-shirt)."""
    p = recipe["params"]
    if recipe["shape"] == "square":
        w, h = p["width_m"], p["height_m"]
        return {
            "c00": (0.0, 0.0), "c10": (w, 0.0), "c11": (w, h), "c01": (0.0, h),
            "m_bottom": (w / 2, 0.0), "m_right": (w, h / 2), "m_top": (w / 2, h), "m_left": (0.0, h / 2),
        }
    bw, length, span, sw = p["body_width_m"] / 2, p["length_m"], p["sleeve_span_m"] / 2, p["sleeve_width_m"]
    nw = p["neck_width_m"] / 2
    return {
        "hem_r": (bw, 0.0), "hem_l": (-bw, 0.0),
        "cuff_br": (span, length - sw), "cuff_tr": (span, length),
        "cuff_bl": (-span, length - sw), "cuff_tl": (-span, length),
        "shoulder_r": ((bw + nw) / 2, length), "shoulder_l": (-(bw + nw) / 2, length),
        "armpit_r": (bw, length - sw), "armpit_l": (-bw, length - sw),
    }


def _cloth_folds(recipe: dict[str, Any]) -> list[tuple[str, tuple[float, float], tuple[float, float], list[str]]]:
    """Fold lines ``(name, point, direction, moving keypoints)`` in outline coordinates."""
    p = recipe["params"]
    if recipe["shape"] == "square":
        w, h = p["width_m"], p["height_m"]
        return [
            ("half_left_over_right", (w / 2, 0.0), (0.0, 1.0), ["c00", "c01"]),
            ("half_right_over_left", (w / 2, 0.0), (0.0, 1.0), ["c10", "c11"]),
            ("half_bottom_up", (0.0, h / 2), (1.0, 0.0), ["c00", "c10"]),
            ("half_top_down", (0.0, h / 2), (1.0, 0.0), ["c01", "c11"]),
            ("diagonal", (0.0, 0.0), (w, h), ["c10"]),
            ("anti_diagonal", (w, 0.0), (-w, h), ["c11"]),
        ]
    bw, length = p["body_width_m"] / 2, p["length_m"]
    return [
        ("sleeve_right_in", (bw, 0.0), (0.0, 1.0), ["cuff_br", "cuff_tr"]),
        ("sleeve_left_in", (-bw, 0.0), (0.0, 1.0), ["cuff_bl", "cuff_tl"]),
        ("half_right_over_left", (0.0, 0.0), (0.0, 1.0), ["hem_r", "shoulder_r"]),
        ("half_left_over_right", (0.0, 0.0), (0.0, 1.0), ["hem_l", "shoulder_l"]),
        ("hem_up", (0.0, length / 2), (1.0, 0.0), ["hem_r", "hem_l"]),
    ]


def _point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    x, y = points[:, 0][:, None], points[:, 1][:, None]
    x0, y0 = polygon[:, 0][None, :], polygon[:, 1][None, :]
    x1, y1 = np.roll(polygon[:, 0], -1)[None, :], np.roll(polygon[:, 1], -1)[None, :]
    crosses = (y0 > y) != (y1 > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_at = x0 + (y - y0) * (x1 - x0) / (y1 - y0)
    return np.count_nonzero(crosses & (x < x_at), axis=1) % 2 == 1


def _grid_sheet(outline: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """A flat triangulated grid of the square cells whose centres lie inside ``outline`` (outline coordinates)."""
    lo, hi = outline.min(axis=0), outline.max(axis=0)
    nx = max(1, round((hi[0] - lo[0]) / spacing))
    ny = max(1, round((hi[1] - lo[1]) / spacing))
    xs = np.linspace(lo[0], hi[0], nx + 1)
    ys = np.linspace(lo[1], hi[1], ny + 1)
    cx, cy = np.meshgrid((xs[:-1] + xs[1:]) / 2, (ys[:-1] + ys[1:]) / 2, indexing="ij")
    inside = _point_in_polygon(np.column_stack([cx.ravel(), cy.ravel()]), outline).reshape(nx, ny)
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
    even = (ci + cj) % 2 == 0  # alternate the diagonal: no preferred shear direction
    faces = np.concatenate([
        np.column_stack([a, b, c])[even], np.column_stack([a, c, d])[even],
        np.column_stack([a, b, d])[~even], np.column_stack([b, c, d])[~even],
    ])
    return vertices, faces


def _components(faces: np.ndarray, n: int) -> int:
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    rows = np.concatenate([faces[:, 0], faces[:, 1], faces[:, 2]])
    cols = np.concatenate([faces[:, 1], faces[:, 2], faces[:, 0]])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
    return int(connected_components(graph, directed=False)[0])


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


def _sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int, seed: int) -> SurfaceSample:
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
    keep = _fps(candidates, n)
    return SurfaceSample(face[keep], bary[keep])


def contact_maps(points: np.ndarray, normals: np.ndarray, contacts: np.ndarray,
                 forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(heatmap (N,), forcemap (N, 3)) of contact point indices and their force vectors, by the rigid
    generator's definitions (:mod:`contact_net.core.surface`, docs/REFERENCE.md §2.6): graph-geodesic Gaussian
    kernels, σ = longest bounding-box edge / 25, max over contacts; dominant contact's force × kernel,
    largest norm 1, never NaN."""
    from contact_net.core import surface

    n = len(points)
    graph = surface.knn_graph(points, normals)
    kernels = surface.contact_kernels(graph, np.asarray(contacts, dtype=np.int64), surface.heatmap_sigma(points))
    return surface.heatmap_from_kernels(kernels, n), surface.forcemap_from_kernels(kernels, forces, n)


def _fps(points: np.ndarray, n: int) -> np.ndarray:
    from contact_net.core import surface

    return surface.farthest_point_sampling(points, n)


def _vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    tri = vertices[faces]
    fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 × area: area weighting
    vn = np.zeros_like(vertices)
    for i in range(3):
        np.add.at(vn, faces[:, i], fn)
    return vn / np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


@dataclass(frozen=True)
class ClothGeometry:
    vertices: np.ndarray  # (n, 3) rest sheet, z = 0, centred on the vertex mean
    faces: np.ndarray  # (m, 3) counter-clockwise seen from +z
    offset: np.ndarray  # (2,) outline coordinates minus this = rest coordinates
    keypoints: dict[str, int]  # name -> node
    sample: SurfaceSample


@functools.lru_cache(maxsize=64)
def _cloth_geometry(recipe_json: str) -> ClothGeometry:
    recipe = json.loads(recipe_json)
    spacing = float(recipe["spacing_m"])
    if spacing <= 0:
        raise ValueError("cloth: spacing_m must be positive")
    outline = _cloth_outline(recipe)
    vertices, faces = _grid_sheet(outline, spacing)
    if len(vertices) > MAX_CLOTH_VERTICES:
        raise ValueError(f"cloth: {len(vertices)} vertices, more than {MAX_CLOTH_VERTICES}")
    if _components(faces, len(vertices)) != 1:
        raise ValueError("cloth: the sheet is not one connected component at this spacing")
    offset = vertices[:, :2].mean(axis=0)
    vertices[:, :2] -= offset
    keypoints = {}
    for name, xy in _cloth_keypoints(recipe).items():
        keypoints[name] = int(np.argmin(np.sum((vertices[:, :2] - (np.asarray(xy) - offset)) ** 2, axis=1)))
    sample = _sample_surface(vertices, faces, N_POINTS, _seed_of("cloth-sample", recipe_json))
    return ClothGeometry(vertices, faces, offset, keypoints, sample)


# Kuhn's subdivision of a cube into six tetrahedra along its main diagonal (conforming across cubes).
_KUHN = (
    ((0, 0, 0), (1, 0, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (1, 0, 0), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (1, 1, 0), (1, 1, 1)),
    ((0, 0, 0), (0, 1, 0), (0, 1, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (1, 0, 1), (1, 1, 1)),
    ((0, 0, 0), (0, 0, 1), (0, 1, 1), (1, 1, 1)),
)


def _tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


@dataclass(frozen=True)
class VolumeGeometry:
    points: np.ndarray  # (n, 3) rest nodes, centred at the origin
    tets: np.ndarray  # (t, 4) positively oriented
    faces: np.ndarray  # (m, 3) boundary triangles, outward
    sample: SurfaceSample
    clusters: np.ndarray  # (N_POINTS,) int16 K-means cluster of each sample point (on the rest shape)


@functools.lru_cache(maxsize=64)
def _volume_geometry(recipe_json: str) -> VolumeGeometry:
    from contact_net.core import surface

    recipe = json.loads(recipe_json)
    n = int(recipe["nodes_per_axis"])
    size = np.asarray(recipe["size_m"], dtype=np.float64)
    roundness, taper, bend = float(recipe["roundness"]), float(recipe["taper"]), float(recipe["bend"])
    if n < 2 or np.any(size <= 0) or not 0.0 <= roundness <= 1.0:
        raise ValueError("plasticine: need nodes_per_axis >= 2, positive sizes and roundness in [0, 1]")
    g = np.linspace(-1.0, 1.0, n)
    u = np.stack(np.meshgrid(g, g, g, indexing="ij"), axis=-1).reshape(-1, 3)
    x, y, z = u[:, 0], u[:, 1], u[:, 2]
    ball = u * np.column_stack([
        np.sqrt(np.clip(1 - y**2 / 2 - z**2 / 2 + y**2 * z**2 / 3, 0, None)),
        np.sqrt(np.clip(1 - z**2 / 2 - x**2 / 2 + z**2 * x**2 / 3, 0, None)),
        np.sqrt(np.clip(1 - x**2 / 2 - y**2 / 2 + x**2 * y**2 / 3, 0, None)),
    ])
    q = ((1 - roundness) * u + roundness * ball)
    s = 1.0 - taper * (q[:, 0] + 1.0) / 2.0  # thinner towards +x
    q[:, 1] *= s
    q[:, 2] *= s
    q *= size / 2
    q[:, 2] += bend * size[2] * (2.0 * q[:, 0] / size[0]) ** 2  # a banana: ends up (bend > 0) or down
    index = np.arange(n**3).reshape(n, n, n)
    tets = []
    for corners in _KUHN:
        cols = [index[a:n - 1 + a, b:n - 1 + b, c:n - 1 + c].ravel() for a, b, c in corners]
        tets.append(np.column_stack(cols))
    tets = np.concatenate(tets)
    vol = _tet_volumes(q, tets)
    tets[vol < 0, 1], tets[vol < 0, 2] = tets[vol < 0, 2].copy(), tets[vol < 0, 1].copy()
    vol = _tet_volumes(q, tets)
    if np.any(vol <= 1e-12 * np.prod(size)):
        raise ValueError("plasticine: degenerate tetrahedra (roundness, taper or bend too high)")
    centroid = (vol[:, None] * q[tets].mean(axis=1)).sum(axis=0) / vol.sum()
    q -= centroid
    # Boundary triangles: faces of exactly one tet, wound outward for a positive tet (a, b, c, d).
    tri = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [0, 3, 2]], tets[:, [1, 2, 3]]])
    key = np.sort(tri, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    faces = tri[counts[inverse.ravel()] == 1]
    seed = _seed_of("plasticine-sample", recipe_json)
    sample = _sample_surface(q, faces, N_POINTS, seed)
    normals = _unit(sample.interpolate(_vertex_normals(q, faces), faces))
    clusters = surface.compute_regions(sample.interpolate(q, faces), normals, PLASTICINE_CLUSTERS, seed)
    return VolumeGeometry(q, tets, faces, sample, clusters)


@dataclass(frozen=True)
class RopeGeometry:
    """``N_POINTS`` fixed points on the capsules, in their segments' frames (capsule axis = local z)."""

    segment: np.ndarray  # (N,) int64
    local: np.ndarray  # (N, 3)
    normal: np.ndarray  # (N, 3)


@functools.lru_cache(maxsize=64)
def _rope_geometry(recipe_json: str) -> RopeGeometry:
    recipe = json.loads(recipe_json)
    n, pitch, r = int(recipe["segments"]), float(recipe["segment_length_m"]), float(recipe["radius_m"])
    if n < 2 or pitch <= r or r <= 0:
        raise ValueError("rope: need segments >= 2 and segment_length_m > radius_m > 0")
    rng = np.random.default_rng(_seed_of("rope-sample", recipe_json))
    # Each segment covers joint to joint (±pitch/2); the end segments also their free hemispherical tips.
    lo = np.full(n, -pitch / 2)
    hi = np.full(n, pitch / 2)
    lo[0] -= r / 2
    hi[-1] += r / 2
    m = 4 * N_POINTS
    seg = rng.choice(n, size=m, p=(hi - lo) / (hi - lo).sum())
    zs = lo[seg] + rng.random(m) * (hi[seg] - lo[seg])
    theta = rng.random(m) * 2 * np.pi
    ring = np.column_stack([np.cos(theta), np.sin(theta), np.zeros(m)])
    hz = (pitch - r) / 2  # the cylinder's half-height; beyond it the capsule is a hemisphere
    centre = np.column_stack([np.zeros(m), np.zeros(m), np.clip(zs, -hz, hz)])
    direction = _unit(r * ring + np.column_stack([np.zeros((m, 2)), zs - centre[:, 2]]))
    local = centre + r * direction
    straight = local + np.column_stack([np.zeros((m, 2)), (seg - (n - 1) / 2) * pitch])  # the straight rope
    keep = _fps(straight, N_POINTS)
    return RopeGeometry(seg[keep], local[keep], direction[keep])


# ---------------------------------------------------------------------------------------------------------------
# Quantisation
# ---------------------------------------------------------------------------------------------------------------


def quantise_positions(x: np.ndarray) -> np.ndarray:
    """Metres → int16 fixed point (step 2⁻¹⁴ m); raises ValueError outside ±2 m."""
    q = np.round(np.asarray(x, dtype=np.float64) / POSITION_STEP_M)
    if np.any(np.abs(q) > 32767):
        raise ValueError("position outside the ±2 m range of the int16 encoding")
    return q.astype(np.int16)


def dequantise_positions(q: np.ndarray) -> np.ndarray:
    return q.astype(np.float64) * POSITION_STEP_M


def quantise_quaternions(q: np.ndarray) -> np.ndarray:
    return np.round(np.clip(np.asarray(q, dtype=np.float64), -1, 1) / QUATERNION_STEP).astype(np.int16)


def dequantise_quaternions(q: np.ndarray) -> np.ndarray:
    return _unit(q.astype(np.float64) * QUATERNION_STEP)


# ---------------------------------------------------------------------------------------------------------------
# Simulation helpers
# ---------------------------------------------------------------------------------------------------------------


class Rejected(Exception):
    """An attempt produced no usable example; ``reason`` names the rejection counter."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


@contextlib.contextmanager
def _quiet_stdout() -> Iterator[None]:
    """Silence pybullet's C++ prints on soft-body loads (``Nodes: 125`` ...)."""
    sys.stdout.flush()
    try:
        saved = os.dup(1)
    except OSError:
        yield
        return
    try:
        with open(os.devnull, "wb") as devnull:
            os.dup2(devnull.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _cached_mesh_file(text: str, suffix: str) -> Path:
    """Write ``text`` to a content-addressed file under the cache (pybullet caches meshes by file name)."""
    from contact_net.core.shards import atomic_write, cache_dir

    data = text.encode()
    path = cache_dir() / "soft_meshes" / f"{hashlib.sha1(data).hexdigest()[:16]}{suffix}"
    if not path.exists():
        atomic_write(path, data)
    return path


def _obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def _vtk_text(points: np.ndarray, tets: np.ndarray) -> str:
    lines = ["# vtk DataFile Version 2.0", "plasticine", "ASCII", "DATASET UNSTRUCTURED_GRID"]
    lines.append(f"POINTS {len(points)} double")
    lines += [f"{x:.7f} {y:.7f} {z:.7f}" for x, y, z in points]
    lines.append(f"CELLS {len(tets)} {5 * len(tets)}")
    lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in tets]
    lines.append(f"CELL_TYPES {len(tets)}")
    lines += ["10"] * len(tets)  # VTK_TETRA
    return "\n".join(lines) + "\n"


class _World:
    """One pybullet DIRECT client for a task; :meth:`reset` gives an empty world with a table-top ground."""

    def __init__(self) -> None:
        import pybullet as pb

        self.pb = pb
        self.client = pb.connect(pb.DIRECT)
        self.steps = 0

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.pb.disconnect(self.client)

    def reset(self, deformable: bool) -> None:
        pb, c = self.pb, self.client
        pb.resetSimulation(pb.RESET_USE_DEFORMABLE_WORLD if deformable else 0, physicsClientId=c)
        pb.setTimeStep(TIMESTEP_S, physicsClientId=c)
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        # A thick box, not GEOM_PLANE: soft bodies blow up against pybullet's plane shape (measured).
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[3.0, 3.0, 0.5], physicsClientId=c)
        ground = pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, -0.5], physicsClientId=c)
        pb.changeDynamics(ground, -1, lateralFriction=1.0, physicsClientId=c)
        self.steps = 0

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.pb.stepSimulation(physicsClientId=self.client)
        self.steps += n

    def nodes(self, body: int) -> np.ndarray:
        _, x = self.pb.getMeshData(body, -1, flags=self.pb.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(x, dtype=np.float64)

    def kinematic_gripper(self, position: np.ndarray) -> int:
        """A massless, non-colliding sphere that soft-body nodes are anchored to and that is teleported each step."""
        pb, c = self.pb, self.client
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.002, physicsClientId=c)
        body = pb.createMultiBody(0.0, shape, basePosition=list(map(float, position)), physicsClientId=c)
        pb.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
        return body

    def move(self, body: int, position: np.ndarray) -> None:
        self.pb.resetBasePositionAndOrientation(body, list(map(float, position)), [0, 0, 0, 1],
                                                physicsClientId=self.client)


def _path_positions(waypoints: np.ndarray, speed_m_s: float, min_duration_s: float = 0.3) -> np.ndarray:
    """Per-step gripper positions (steps, g, 3) along polylines ``waypoints`` (w, g, 3), smoothstep-timed.

    All grippers share one clock: the longest path sets the duration at ``speed_m_s``.
    """
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=2)  # (w-1, g)
    cum = np.vstack([np.zeros((1, waypoints.shape[1])), np.cumsum(seg, axis=0)])  # (w, g)
    duration = max(min_duration_s, float(cum[-1].max()) / speed_m_s)
    steps = max(2, round(duration / TIMESTEP_S))
    s = np.linspace(0.0, 1.0, steps + 1)[1:]
    s = 3 * s**2 - 2 * s**3
    out = np.empty((steps, waypoints.shape[1], 3))
    for j in range(waypoints.shape[1]):
        total = cum[-1, j]
        if total <= 0:
            out[:, j] = waypoints[0, j]
            continue
        t = s * total
        for d in range(3):
            out[:, j, d] = np.interp(t, cum[:, j], waypoints[:, j, d])
    return out


def _check_state(final: np.ndarray, initial: np.ndarray) -> None:
    if not np.all(np.isfinite(final)):
        raise Rejected("unstable", "non-finite node positions")
    if np.max(np.abs(final)) > 1.9 or np.max(np.linalg.norm(final - initial, axis=1)) > 1.5:
        raise Rejected("unstable", "nodes flew away")
    if np.min(final[:, 2]) < -0.01:
        raise Rejected("penetration", f"a node is {-np.min(final[:, 2]):.3f} m below the table")


def _yaw_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]


# ---------------------------------------------------------------------------------------------------------------
# Cloth
# ---------------------------------------------------------------------------------------------------------------


def _simulate_cloth(world: _World, recipe: dict, seed: int) -> Record:
    pb, c = world.pb, world.client
    rng = np.random.default_rng(seed)
    recipe_json = json.dumps(recipe, sort_keys=True)
    geo = _cloth_geometry(recipe_json)
    phys = ClothPhysics.sample(rng)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    drop = float(rng.uniform(0.01, 0.04))
    area = _polygon_area(_cloth_outline(recipe))
    path = _cached_mesh_file(_obj_text(geo.vertices, geo.faces), ".obj")

    world.reset(deformable=True)
    with _quiet_stdout():
        body = pb.loadSoftBody(
            str(path), basePosition=[0.0, 0.0, drop], baseOrientation=_yaw_quaternion(yaw), scale=1.0,
            mass=phys.density_kg_m2 * area, useNeoHookean=0, useMassSpring=1, useBendingSprings=1,
            springElasticStiffness=phys.stretch_stiffness, springDampingStiffness=phys.damping,
            springDampingAllDirections=1, springBendingStiffness=phys.bend_stiffness, useSelfCollision=0,
            frictionCoeff=phys.friction, useFaceContact=0, collisionMargin=phys.collision_margin_m,
            physicsClientId=c,
        )
    world.step(round(0.45 / TIMESTEP_S))  # fall (≤ 0.09 s) and settle
    initial = world.nodes(body)
    if len(initial) != len(geo.vertices):
        raise RuntimeError(f"pybullet made {len(initial)} nodes of a {len(geo.vertices)}-vertex sheet")
    _check_state(initial, initial)
    if np.ptp(initial[:, 2]) > 0.015 or initial[:, 2].max() > 0.03:
        raise Rejected("not_flat", "the dropped sheet did not land flat")

    # Rest → world: the yaw and the settled centre (the sheet slides a little while it settles).
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot2 = np.array([[cy, -sy], [sy, cy]])
    shift = initial[:, :2].mean(axis=0) - rot2 @ geo.vertices[:, :2].mean(axis=0)

    def to_world(xy: tuple[float, float]) -> np.ndarray:
        return rot2 @ (np.asarray(xy) - geo.offset) + shift

    action: dict[str, Any]
    if rng.random() < 0.5:
        name, point, direction, moving = _cloth_folds(recipe)[int(rng.integers(len(_cloth_folds(recipe))))]
        chosen = moving if (len(moving) == 1 or rng.random() < 0.6) else [moving[int(rng.integers(len(moving)))]]
        grasp = list(dict.fromkeys(geo.keypoints[k] for k in chosen))
        p0 = to_world(point)
        dvec = _unit(rot2 @ np.asarray(direction, dtype=np.float64))
        start = initial[grasp]
        rel = start[:, :2] - p0
        mirrored = p0 + 2 * (rel @ dvec)[:, None] * dvec - rel  # reflection across the fold line
        end = np.column_stack([mirrored, np.full(len(grasp), 2 * phys.collision_margin_m + 0.004)])
        lift = float(rng.uniform(0.3, 0.6)) * float(np.max(np.linalg.norm(end[:, :2] - start[:, :2], axis=1)))
        up = np.array([0.0, 0.0, lift])
        waypoints = np.stack([start, start + up, end + up, end])
        action = {"type": "fold", "fold": name, "keypoints": chosen, "lift_m": _r(lift)}
    else:
        names = sorted(geo.keypoints)
        if rng.random() < 0.7:
            chosen = [names[int(rng.integers(len(names)))]]
            grasp = [geo.keypoints[chosen[0]]]
        else:  # an arbitrary node: not only keypoints get grasped
            chosen = []
            grasp = [int(rng.integers(len(geo.vertices)))]
        if rng.random() < 0.2:  # a two-handed drag: a second keypoint moves along
            extra = geo.keypoints[names[int(rng.integers(len(names)))]]
            if extra not in grasp:
                grasp.append(extra)
        heading = float(rng.uniform(0.0, 2 * np.pi))
        distance = float(rng.uniform(0.05, 0.35))
        lift = float(rng.uniform(0.02, 0.12))
        final_height = float(rng.uniform(0.0, lift))
        start = initial[grasp]
        shift_xy = distance * np.array([math.cos(heading), math.sin(heading), 0.0])
        up = np.array([0.0, 0.0, lift])
        end = start + shift_xy + np.array([0.0, 0.0, final_height])
        waypoints = np.stack([start, start + up, start + shift_xy + up, end])
        action = {"type": "drag", "keypoints": chosen, "distance_m": _r(distance), "lift_m": _r(lift),
                  "final_height_m": _r(final_height)}

    grippers = [world.kinematic_gripper(p) for p in start]
    for node, g in zip(grasp, grippers):
        pb.createSoftBodyAnchor(body, int(node), g, -1, physicsClientId=c)
    positions = _path_positions(waypoints, speed_m_s=0.5)
    for step in positions:
        for g, p in zip(grippers, step):
            world.move(g, p)
        world.step()
    world.step(round(0.25 / TIMESTEP_S))  # hold
    final = world.nodes(body)
    _check_state(final, initial)
    if np.max(np.linalg.norm(final[grasp] - positions[-1], axis=1)) > 0.02:
        raise Rejected("anchor_slip", "a grasped node is more than 2 cm from its gripper")
    if np.max(np.linalg.norm(final - initial, axis=1)) < MIN_MOTION_M:
        raise Rejected("small_motion")
    return Record(
        kind="cloth",
        meta={
            "generator": DERIVE_VERSION, "object_id": recipe_key("cloth", recipe), "recipe": recipe, "seed": seed,
            "hand": HANDS["cloth"], "physics": asdict(phys), "action": action,
            "drop_m": _r(drop), "yaw_rad": _r(yaw), "n_nodes": len(initial), "sim_steps": world.steps,
        },
        arrays={
            "nodes_initial": quantise_positions(initial),
            "nodes_final": quantise_positions(final),
            "grasp_nodes": np.asarray(grasp, dtype=np.int32),
            "gripper_displacement": (positions[-1] - start).astype(np.float32),
        },
    )


def _derive_cloth(record: Record) -> Example:
    meta = record.meta
    geo = _cloth_geometry(json.dumps(meta["recipe"], sort_keys=True))
    initial = dequantise_positions(record.arrays["nodes_initial"])
    final = dequantise_positions(record.arrays["nodes_final"])
    _check_nodes(record, len(geo.vertices))
    tri = initial[geo.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    origin = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()  # centre of mass of a uniform sheet
    points = geo.sample.interpolate(initial, geo.faces)
    motion = geo.sample.interpolate(final, geo.faces) - points
    vn = _vertex_normals(initial, geo.faces)
    normals = _unit(geo.sample.interpolate(vn, geo.faces))
    grasp_points = initial[record.arrays["grasp_nodes"]]
    p = meta["physics"]
    physics = physics_vector(friction=p["friction"], stretch_stiffness=p["stretch_stiffness"],
                             bend_stiffness=p["bend_stiffness"])
    return _example("cloth", meta, points - origin, normals, motion, physics, grasp_points - origin,
                    record.arrays["gripper_displacement"], region_id=None)


# ---------------------------------------------------------------------------------------------------------------
# Plasticine
# ---------------------------------------------------------------------------------------------------------------


def _simulate_plasticine(world: _World, recipe: dict, seed: int) -> Record:
    pb, c = world.pb, world.client
    rng = np.random.default_rng(seed)
    geo = _volume_geometry(json.dumps(recipe, sort_keys=True))
    phys = PlasticinePhysics.sample(rng)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    path = _cached_mesh_file(_vtk_text(geo.points, geo.tets), ".vtk")
    volume = float(_tet_volumes(geo.points, geo.tets).sum())

    world.reset(deformable=True)
    height = -geo.points[:, 2].min() + phys.collision_margin_m + 0.001
    with _quiet_stdout():
        body = pb.loadSoftBody(
            str(path), basePosition=[0.0, 0.0, height], baseOrientation=_yaw_quaternion(yaw), scale=1.0,
            mass=phys.density_kg_m3 * volume, useNeoHookean=1, NeoHookeanMu=phys.lame_mu_pa,
            NeoHookeanLambda=phys.lame_lambda_pa, NeoHookeanDamping=phys.damping, useSelfCollision=0,
            frictionCoeff=phys.friction, collisionMargin=phys.collision_margin_m, physicsClientId=c,
        )
    world.step(round(0.4 / TIMESTEP_S))  # settle under gravity
    initial = world.nodes(body)
    if len(initial) != len(geo.points):
        raise RuntimeError(f"pybullet made {len(initial)} nodes of a {len(geo.points)}-node volume")
    _check_state(initial, initial)

    cluster = int(rng.integers(PLASTICINE_CLUSTERS))
    members = np.flatnonzero(geo.clusters == cluster)
    dominant = geo.sample.dominant_nodes(geo.faces)[members]
    nodes, counts = np.unique(dominant, return_counts=True)
    anchored = nodes[np.lexsort((nodes, -counts))]  # most-used first, ties by index: deterministic
    start = initial[anchored].mean(axis=0)
    direction = rng.normal(size=3)
    direction[2] = abs(direction[2]) if rng.random() < 0.75 else -0.5 * abs(direction[2])
    direction = _unit(direction)
    extent = float(np.ptp(initial, axis=0).max())
    displacement = float(rng.uniform(0.15, 0.5)) * extent * direction
    # Never drive an anchored node into the table.
    floor = phys.collision_margin_m + 0.003 - float(initial[anchored, 2].min())
    displacement[2] = max(displacement[2], floor)

    gripper = world.kinematic_gripper(start)
    for node in anchored:
        pb.createSoftBodyAnchor(body, int(node), gripper, -1, physicsClientId=c)
    positions = _path_positions(np.stack([start, start + displacement])[:, None, :], speed_m_s=0.1)
    for step in positions:
        world.move(gripper, step[0])
        world.step()
    world.step(round(0.25 / TIMESTEP_S))
    final = world.nodes(body)
    _check_state(final, initial)
    slip = np.linalg.norm((final[anchored] - initial[anchored]) - displacement, axis=1)
    if np.max(slip) > 0.01:
        raise Rejected("anchor_slip", "an anchored node is more than 1 cm off its gripper")
    if np.max(np.linalg.norm(final - initial, axis=1)) < MIN_MOTION_M:
        raise Rejected("small_motion")
    return Record(
        kind="plasticine",
        meta={
            "generator": DERIVE_VERSION, "object_id": recipe_key("plasticine", recipe), "recipe": recipe,
            "seed": seed, "hand": HANDS["plasticine"],
            "physics": {**asdict(phys), "lame_mu_pa": _r(phys.lame_mu_pa, 1),
                        "lame_lambda_pa": _r(phys.lame_lambda_pa, 1)},
            "action": {"type": "pull", "cluster": cluster, "displacement_m": [_r(v) for v in displacement]},
            "yaw_rad": _r(yaw), "n_nodes": len(initial), "sim_steps": world.steps,
        },
        arrays={
            "nodes_initial": quantise_positions(initial),
            "nodes_final": quantise_positions(final),
            "grasp_nodes": anchored.astype(np.int32),
            "gripper_displacement": displacement[None].astype(np.float32),
        },
    )


def _derive_plasticine(record: Record) -> Example:
    meta = record.meta
    geo = _volume_geometry(json.dumps(meta["recipe"], sort_keys=True))
    _check_nodes(record, len(geo.points))
    initial = dequantise_positions(record.arrays["nodes_initial"])
    final = dequantise_positions(record.arrays["nodes_final"])
    vol = _tet_volumes(initial, geo.tets)
    origin = (vol[:, None] * initial[geo.tets].mean(axis=1)).sum(axis=0) / vol.sum()
    points = geo.sample.interpolate(initial, geo.faces)
    motion = geo.sample.interpolate(final, geo.faces) - points
    normals = _unit(geo.sample.interpolate(_vertex_normals(initial, geo.faces), geo.faces))
    anchored = record.arrays["grasp_nodes"][:MAX_CONTACTS]  # most-used nodes first
    displacement = np.repeat(record.arrays["gripper_displacement"][:1], len(anchored), axis=0)
    p = meta["physics"]
    physics = physics_vector(friction=p["friction"], youngs_modulus=p["youngs_modulus_pa"],
                             poisson_ratio=p["poisson_ratio"])
    return _example("plasticine", meta, points - origin, normals, motion, physics, initial[anchored] - origin,
                    displacement, region_id=geo.clusters)


# ---------------------------------------------------------------------------------------------------------------
# Rope
# ---------------------------------------------------------------------------------------------------------------


def _rope_curve(rng: np.random.Generator, n: int, pitch: float, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Segment centres (n, 3) and headings (n,) of a random smooth planar curve without self-contact."""
    for _ in range(50):
        sigma = rng.uniform(0.05, 0.3)
        heading = rng.uniform(0.0, 2 * np.pi) + np.cumsum(rng.normal(0.0, sigma, size=n))
        steps = pitch * np.column_stack([np.cos(heading), np.sin(heading)])
        joints = np.vstack([np.zeros(2), np.cumsum(steps, axis=0)])
        centres = (joints[:-1] + joints[1:]) / 2
        d = np.linalg.norm(centres[:, None] - centres[None], axis=2)
        far = np.abs(np.arange(n)[:, None] - np.arange(n)[None]) >= 2
        if np.all(d[far] >= pitch + 2.2 * radius):  # axes then stay ≥ 2.2 r apart: no overlapping capsules
            centres -= centres.mean(axis=0)
            return np.column_stack([centres, np.full(n, radius + 0.0005)]), heading
    raise Rejected("bad_initial", "no self-avoiding rope curve in 50 tries")


def _segment_quaternions(heading: np.ndarray) -> np.ndarray:
    """Quaternions (x, y, z, w) turning a capsule's axis (local z) onto the heading in the table plane."""
    from scipy.spatial.transform import Rotation

    base = Rotation.from_matrix(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))  # z → x
    return (Rotation.from_euler("z", np.asarray(heading)[:, None]) * base).as_quat()


def _rope_state(world: _World, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    poses = [world.pb.getBasePositionAndOrientation(b, physicsClientId=world.client) for b in bodies]
    return np.array([p for p, _ in poses], dtype=np.float64), np.array([q for _, q in poses], dtype=np.float64)


def _simulate_rope(world: _World, recipe: dict, seed: int) -> Record:
    from scipy.spatial.transform import Rotation

    pb, c = world.pb, world.client
    rng = np.random.default_rng(seed)
    n, pitch, r = int(recipe["segments"]), float(recipe["segment_length_m"]), float(recipe["radius_m"])
    phys = RopePhysics.sample(rng)
    centres, heading = _rope_curve(rng, n, pitch, r)
    quats = _segment_quaternions(heading)

    world.reset(deformable=False)
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=r, height=pitch - r, physicsClientId=c)
    mass = phys.mass_per_length_kg_m * pitch
    bodies = [pb.createMultiBody(mass, shape, basePosition=list(p), baseOrientation=list(q), physicsClientId=c)
              for p, q in zip(centres, quats)]
    for a, b in itertools.pairwise(bodies):
        cid = pb.createConstraint(a, -1, b, -1, pb.JOINT_POINT2POINT, [0, 0, 0], [0, 0, pitch / 2],
                                  [0, 0, -pitch / 2], physicsClientId=c)
        pb.changeConstraint(cid, maxForce=phys.joint_max_force_n, physicsClientId=c)
        pb.setCollisionFilterPair(a, b, -1, -1, 0, physicsClientId=c)
    for b in bodies:
        pb.changeDynamics(b, -1, lateralFriction=phys.friction, rollingFriction=phys.rolling_friction,
                          spinningFriction=phys.rolling_friction, physicsClientId=c)
    world.step(round(0.3 / TIMESTEP_S))
    pos0, quat0 = _rope_state(world, bodies)
    _check_state(pos0, pos0)
    if pos0[:, 2].max() > r + 0.01:
        raise Rejected("not_flat", "the rope did not settle on the table")

    grasp = [int(rng.integers(n))]
    if rng.random() < 0.25:
        other = int(rng.integers(n))
        if abs(other - grasp[0]) >= 3:
            grasp.append(other)
    start = pos0[grasp]
    distance = float(rng.uniform(0.05, 0.3))
    heading_move = float(rng.uniform(0.0, 2 * np.pi))
    turn = float(rng.uniform(-0.6, 0.6)) if len(grasp) > 1 else 0.0
    centre = start[:, :2].mean(axis=0)
    rot = np.array([[math.cos(turn), -math.sin(turn)], [math.sin(turn), math.cos(turn)]])
    end_xy = (start[:, :2] - centre) @ rot.T + centre + distance * np.array([math.cos(heading_move),
                                                                              math.sin(heading_move)])
    lift = float(rng.uniform(0.02, 0.08))
    put_down = bool(rng.random() < 0.7)
    end = np.column_stack([end_xy, start[:, 2] + (0.0 if put_down else lift)])
    up = np.array([0.0, 0.0, lift])
    waypoints = np.stack([start, start + up, np.column_stack([end_xy, start[:, 2] + lift]), end])
    constraints = [pb.createConstraint(bodies[i], -1, -1, -1, pb.JOINT_POINT2POINT, [0, 0, 0], [0, 0, 0],
                                       list(map(float, p)), physicsClientId=c) for i, p in zip(grasp, start)]
    positions = _path_positions(waypoints, speed_m_s=0.3)
    for step in positions:
        for cid, p in zip(constraints, step):
            pb.changeConstraint(cid, jointChildPivot=list(map(float, p)), maxForce=20.0, physicsClientId=c)
        world.step()
    world.step(round(0.3 / TIMESTEP_S))
    pos1, quat1 = _rope_state(world, bodies)
    _check_state(pos1, pos0)
    # The chain must stay intact: neighbouring capsule ends coincide.
    rot1 = Rotation.from_quat(quat1)
    tips = pos1 + rot1.apply(np.array([0.0, 0.0, pitch / 2]))
    tails = pos1 + rot1.apply(np.array([0.0, 0.0, -pitch / 2]))
    if np.max(np.linalg.norm(tips[:-1] - tails[1:], axis=1)) > 0.5 * r:
        raise Rejected("unstable", "the rope's joints came apart")
    if np.max(np.linalg.norm(pos1 - pos0, axis=1)) < MIN_MOTION_M:
        raise Rejected("small_motion")
    return Record(
        kind="rope",
        meta={
            "generator": DERIVE_VERSION, "object_id": recipe_key("rope", recipe), "recipe": recipe, "seed": seed,
            "hand": HANDS["rope"], "physics": asdict(phys),
            "action": {"type": "move", "distance_m": _r(distance), "turn_rad": _r(turn), "lift_m": _r(lift),
                       "put_down": put_down},
            "n_segments": n, "sim_steps": world.steps,
        },
        arrays={
            "segments_initial_pos": quantise_positions(pos0),
            "segments_initial_quat": quantise_quaternions(quat0),
            "segments_final_pos": quantise_positions(pos1),
            "segments_final_quat": quantise_quaternions(quat1),
            "grasp_segments": np.asarray(grasp, dtype=np.int32),
            "gripper_displacement": (pos1[grasp] - start).astype(np.float32),
        },
    )


def _derive_rope(record: Record) -> Example:
    from scipy.spatial.transform import Rotation

    meta = record.meta
    recipe = meta["recipe"]
    geo = _rope_geometry(json.dumps(recipe, sort_keys=True))
    a = record.arrays
    pos0, pos1 = dequantise_positions(a["segments_initial_pos"]), dequantise_positions(a["segments_final_pos"])
    rot0 = Rotation.from_quat(dequantise_quaternions(a["segments_initial_quat"])[geo.segment])
    rot1 = Rotation.from_quat(dequantise_quaternions(a["segments_final_quat"])[geo.segment])
    if len(pos0) != int(recipe["segments"]):
        raise ValueError(f"rope record has {len(pos0)} segments, its recipe {recipe['segments']}")
    origin = pos0.mean(axis=0)  # equal-mass segments
    points = rot0.apply(geo.local) + pos0[geo.segment]
    motion = rot1.apply(geo.local) + pos1[geo.segment] - points
    normals = rot0.apply(geo.normal)
    # Grasped from above: the contact is the top of the grasped segment.
    grasp_points = pos0[a["grasp_segments"]] + np.array([0.0, 0.0, float(recipe["radius_m"])])
    physics = physics_vector(friction=meta["physics"]["friction"])
    return _example("rope", meta, points - origin, normals, motion, physics, grasp_points - origin,
                    a["gripper_displacement"], region_id=None)


# ---------------------------------------------------------------------------------------------------------------
# Shared derivation
# ---------------------------------------------------------------------------------------------------------------


def _check_nodes(record: Record, n: int) -> None:
    for name in ("nodes_initial", "nodes_final"):
        if record.arrays[name].shape != (n, 3):
            raise ValueError(f"{record.kind} record: {name} has shape {record.arrays[name].shape}, its mesh {n} nodes")


def _example(kind: str, meta: dict, points: np.ndarray, normals: np.ndarray, motion: np.ndarray,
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


# ---------------------------------------------------------------------------------------------------------------
# The generator API
# ---------------------------------------------------------------------------------------------------------------

_SEED_TAG = {"cloth": 1, "plasticine": 2, "rope": 3}
_SIMULATE = {"cloth": _simulate_cloth, "plasticine": _simulate_plasticine, "rope": _simulate_rope}
_DERIVE = {"cloth": _derive_cloth, "plasticine": _derive_plasticine, "rope": _derive_rope}


def generate(task: dict[str, Any]) -> GenResult:
    """Simulate ``task["count"]`` examples of one deformable object (``task["recipe"]``).

    Attempt ``i`` is seeded by ``(task["seed"], i)``; attempts stop at ``count`` kept examples or after
    ``3 × count`` attempts, so a task's output depends on the task alone. ``stats`` counts ``attempted``,
    ``kept`` and each rejection reason (``unstable``, ``not_flat``, ``penetration``, ``anchor_slip``,
    ``small_motion``, ``out_of_range``, ``bad_initial``).
    """
    kind = task["kind"]
    if kind not in _SIMULATE:
        raise KeyError(f"deformable.generate: unknown kind {kind!r}; kinds are {KINDS}")
    count = int(task["count"])
    stats: dict[str, int] = {"attempted": 0, "kept": 0}
    records: list[Record] = []
    world = _World()
    try:
        for attempt in range(_MAX_ATTEMPT_FACTOR * count):
            if len(records) == count:
                break
            seed = int(np.random.SeedSequence([int(task["seed"]), _SEED_TAG[kind], attempt]).generate_state(1)[0])
            stats["attempted"] += 1
            try:
                record = _SIMULATE[kind](world, task["recipe"], seed)
            except Rejected as exc:
                stats[exc.reason] = stats.get(exc.reason, 0) + 1
                continue
            except ValueError as exc:  # the int16 encoding's range
                if "±2 m" not in str(exc):
                    raise
                stats["out_of_range"] = stats.get("out_of_range", 0) + 1
                continue
            record.meta["task_seed"] = int(task["seed"])
            record.meta["attempt"] = attempt
            records.append(record)
            stats["kept"] += 1
    finally:
        world.close()
    return GenResult(records, stats)


def derive(record: Record) -> Example:
    """The full :class:`Example` of a deformable record (deterministic; no simulation)."""
    if record.kind not in _DERIVE:
        raise KeyError(f"deformable.derive: unknown kind {record.kind!r}; kinds are {KINDS}")
    return _DERIVE[record.kind](record)

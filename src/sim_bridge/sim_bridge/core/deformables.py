"""Deformable objects: mass-spring cloth (a square and a T-shirt), a neo-Hookean tet volume
(plasticine) and a rope made of rigid capsules held by point-to-point constraints.

Cloth and volumes are pybullet soft bodies and need a world made with
``resetSimulation(RESET_USE_DEFORMABLE_WORLD)``; their node positions come from
``getMeshData(..., flags=MESH_DATA_SIMULATION_MESH)``.  ``applyExternalForce`` does nothing on soft
bodies: move them through anchors to a moving body.  The rope is rigid bodies only and runs in
either world.  Parameters measured to keep these stable at 240 Hz: cloth as a mass-spring
grid with damping (without damping it explodes), a volume with ``mu >= 2000`` and ``lambda`` about
``2.5 mu`` at about 125 nodes, capsules with a little rolling friction (without it a straight chain
rolls off the table as one piece).

Soft-body contact is the expensive part: a cloth resting on a table costs more than linearly in its
node count (measured here: 64 nodes 1,800 steps/s, 225 nodes 310, 625 nodes 90; in the air 225
nodes run at 9,000), hence the coarse default meshes.
"""

from __future__ import annotations

import contextlib
import itertools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contact_geometry.io import quiet_stdout
from contact_geometry.meshes import connected_components
from contact_geometry.rotations import matrix_to_pose
from sim_bridge.core.meshes import Mesh, TetMesh, cached_file, grid_sheet, tet_block

RGBA = tuple[float, float, float, float]

__all__ = [
    "ClothParams",
    "PlasticineParams",
    "RopeParams",
    "SheetParams",
    "TshirtParams",
    "build_rope",
    "cloth_mesh",
    "load_cloth",
    "load_volume",
    "plasticine_mesh",
    "rope_segment_offset",
    "tshirt_outline",
]

MAX_CLOTH_VERTICES = 3500


@dataclass(frozen=True)
class SheetParams:
    """What every mass-spring cloth has: its grid and its springs."""

    spacing_m: float = 0.036  # grid spacing of the sheet's nodes
    mass_kg: float = 0.03
    elastic_stiffness: float = 40.0  # springElasticStiffness
    damping_stiffness: float = 0.1
    bending_stiffness: float = 2.0
    friction: float = 0.5
    collision_margin_m: float = 0.005
    self_collision: bool = False
    rgba: RGBA = (0.80, 0.25, 0.25, 1.0)


@dataclass(frozen=True)
class ClothParams(SheetParams):
    """A rectangular cloth: by default a dish towel, 0.4 m x 0.4 m, 30 g (about 190 g/m²), 12 x 12 nodes."""

    size_m: tuple[float, float] = (0.4, 0.4)


@dataclass(frozen=True)
class TshirtParams(SheetParams):
    """An adult T-shirt laid flat, as one sheet: hem to shoulder ``length_m``, ``sleeve_span_m`` cuff to cuff."""

    body_width_m: float = 0.46
    length_m: float = 0.62
    sleeve_span_m: float = 0.78
    sleeve_width_m: float = 0.18  # cuff opening, along the length
    neck_width_m: float = 0.18
    neck_depth_m: float = 0.06
    spacing_m: float = 0.035  # about 300 nodes
    mass_kg: float = 0.15
    rgba: RGBA = (0.20, 0.45, 0.80, 1.0)


@dataclass(frozen=True)
class PlasticineParams:
    """A lump of modelling clay as a neo-Hookean tet volume.

    Real plasticine is far stiffer (shear modulus ~0.1 MPa) and plastic; pybullet's deformable solver
    is stable at 240 Hz with ``mu`` of a few kPa, which keeps the lump's shape under its weight.
    """

    size_m: tuple[float, float, float] = (0.06, 0.06, 0.045)
    nodes_per_axis: int = 5  # 125 nodes, 384 tets
    roundness: float = 0.5  # 0 = a box, 1 = the inscribed ellipsoid
    density_kg_m3: float = 1700.0
    mu_pa: float = 3000.0
    lambda_pa: float = 7500.0
    damping: float = 0.05
    friction: float = 0.8
    collision_margin_m: float = 0.002
    rgba: RGBA = (0.90, 0.55, 0.15, 1.0)


@dataclass(frozen=True)
class RopeParams:
    """A cotton rope, 8 mm radius: ``segments`` capsules ``segment_length_m`` apart (0.6 m, 40 g)."""

    segments: int = 20
    segment_length_m: float = 0.03  # joint to joint
    radius_m: float = 0.008
    mass_kg: float = 0.04
    friction: float = 0.8
    rolling_friction: float = 1e-4
    joint_max_force_n: float = 50.0
    rgba: RGBA = (0.85, 0.80, 0.65, 1.0)


# ---------------------------------------------------------------------------------------------------------------
# Meshes
# ---------------------------------------------------------------------------------------------------------------


def tshirt_outline(p: TshirtParams) -> np.ndarray:
    """The T outline, counter-clockwise, x across the chest, y from the hem (0) to the shoulders."""
    bw, L, span, sw = p.body_width_m / 2, p.length_m, p.sleeve_span_m / 2, p.sleeve_width_m
    nw, nd = p.neck_width_m / 2, p.neck_depth_m
    if not (0 < bw < span and 0 < sw < L and 0 < nw < bw and 0 < nd < L - sw):
        raise ValueError("tshirt: need body_width < sleeve_span, sleeve_width < length, neck inside the body")
    neck = [(nw * math.cos(t), L - nd * math.sin(t)) for t in np.linspace(0.0, math.pi, 9)]
    right = [(bw, 0.0), (bw, L - sw), (span, L - sw), (span, L)]
    left = [(-span, L), (-span, L - sw), (-bw, L - sw), (-bw, 0.0)]
    return np.array([*right, *neck, *left])


def cloth_mesh(p: ClothParams | TshirtParams) -> Mesh:
    """The cloth's sheet (z = 0, centred): a rectangle, or the T outline for :class:`TshirtParams`."""
    if isinstance(p, TshirtParams):
        outline = tshirt_outline(p)
    else:
        sx, sy = p.size_m
        if sx <= 0 or sy <= 0:
            raise ValueError("cloth: size_m must be positive")
        outline = np.array([(0.0, 0.0), (sx, 0.0), (sx, sy), (0.0, sy)])
    if p.spacing_m <= 0:
        raise ValueError("cloth: spacing_m must be positive")
    mesh = grid_sheet(outline, p.spacing_m)
    if len(mesh.vertices) > MAX_CLOTH_VERTICES:
        raise ValueError(f"cloth: {len(mesh.vertices)} vertices, more than {MAX_CLOTH_VERTICES}: raise spacing_m")
    if connected_components(mesh.faces, len(mesh.vertices)) != 1:
        raise ValueError("cloth: the sheet falls apart into pieces at this spacing_m: lower it")
    return mesh


def plasticine_mesh(p: PlasticineParams) -> TetMesh:
    if min(p.size_m) <= 0:
        raise ValueError("plasticine: size_m must be positive")
    return tet_block(p.size_m, p.nodes_per_axis, p.roundness)


# ---------------------------------------------------------------------------------------------------------------
# Loading into pybullet
# ---------------------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _loading(path: Path) -> Iterator[None]:
    import pybullet as pb

    try:
        yield
    except pb.error as exc:
        raise RuntimeError(f"pybullet could not load the soft body mesh {path}: {exc}") from None


def load_cloth(client: int, p: ClothParams | TshirtParams, T_world: np.ndarray, cache: Path | None = None) -> int:
    import pybullet as pb

    stem = "tshirt" if isinstance(p, TshirtParams) else "cloth"
    path = cached_file(cloth_mesh(p).obj_text(stem), stem, ".obj", cache)
    pos, orn = matrix_to_pose(T_world)
    with _loading(path), quiet_stdout():
        body = pb.loadSoftBody(
            str(path),
            basePosition=pos,
            baseOrientation=orn,
            scale=1.0,
            mass=p.mass_kg,
            useNeoHookean=0,
            useMassSpring=1,
            useBendingSprings=1,
            springElasticStiffness=p.elastic_stiffness,
            springDampingStiffness=p.damping_stiffness,
            springDampingAllDirections=1,
            springBendingStiffness=p.bending_stiffness,
            useSelfCollision=int(p.self_collision),
            frictionCoeff=p.friction,
            useFaceContact=0,
            collisionMargin=p.collision_margin_m,
            physicsClientId=client,
        )
    pb.changeVisualShape(body, -1, rgbaColor=list(p.rgba), flags=pb.VISUAL_SHAPE_DOUBLE_SIDED, physicsClientId=client)
    return body


def load_volume(client: int, p: PlasticineParams, T_world: np.ndarray, cache: Path | None = None) -> int:
    import pybullet as pb

    mesh = plasticine_mesh(p)
    path = cached_file(mesh.vtk_text("plasticine"), "plasticine", ".vtk", cache)
    pos, orn = matrix_to_pose(T_world)
    with _loading(path), quiet_stdout():
        body = pb.loadSoftBody(
            str(path),
            basePosition=pos,
            baseOrientation=orn,
            scale=1.0,
            mass=float(p.density_kg_m3 * mesh.volumes().sum()),
            useNeoHookean=1,
            NeoHookeanMu=p.mu_pa,
            NeoHookeanLambda=p.lambda_pa,
            NeoHookeanDamping=p.damping,
            useSelfCollision=0,
            frictionCoeff=p.friction,
            collisionMargin=p.collision_margin_m,
            physicsClientId=client,
        )
    pb.changeVisualShape(body, -1, rgbaColor=list(p.rgba), physicsClientId=client)
    return body


def build_rope(client: int, p: RopeParams, T_world: np.ndarray) -> tuple[list[int], list[int]]:
    """Capsules along the rope frame's x axis, centred on its origin; returns (bodies, constraints).

    Neighbouring capsules overlap by one radius at each joint (no gaps when the rope bends) and do
    not collide with each other.
    """
    import pybullet as pb

    n, pitch, r = p.segments, p.segment_length_m, p.radius_m
    if n < 2 or pitch <= r or r <= 0:
        raise ValueError("rope: need segments >= 2 and segment_length_m > radius_m > 0")
    seg_mass = p.mass_kg / n
    shape = pb.createCollisionShape(pb.GEOM_CAPSULE, radius=r, height=pitch - r, physicsClientId=client)
    visual = pb.createVisualShape(
        pb.GEOM_CAPSULE, radius=r, length=pitch - r, rgbaColor=list(p.rgba), physicsClientId=client
    )
    bodies = []
    for i in range(n):
        pos, orn = matrix_to_pose(T_world @ rope_segment_offset(p, i))
        bodies.append(
            pb.createMultiBody(seg_mass, shape, visual, basePosition=pos, baseOrientation=orn, physicsClientId=client)
        )
    constraints = []
    for a, b in itertools.pairwise(bodies):
        cid = pb.createConstraint(
            a, -1, b, -1, pb.JOINT_POINT2POINT, [0, 0, 0], [0, 0, pitch / 2], [0, 0, -pitch / 2], physicsClientId=client
        )
        pb.changeConstraint(cid, maxForce=p.joint_max_force_n, physicsClientId=client)
        pb.setCollisionFilterPair(a, b, -1, -1, 0, physicsClientId=client)
        constraints.append(cid)
    for b in bodies:
        pb.changeDynamics(
            b,
            -1,
            lateralFriction=p.friction,
            rollingFriction=p.rolling_friction,
            spinningFriction=p.rolling_friction,
            physicsClientId=client,
        )
    return bodies, constraints


def rope_segment_offset(p: RopeParams, index: int) -> np.ndarray:
    """``T_rope_segment`` of segment ``index`` in the straight rope as built."""
    T = np.eye(4)
    T[:3, :3] = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])  # a capsule's axis (z) along x
    T[0, 3] = (index - (p.segments - 1) / 2) * p.segment_length_m
    return T

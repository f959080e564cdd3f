"""Plasticine: a soft lump as a neo-Hookean tetrahedral volume; one K-means cluster of its surface is pulled."""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from contact_geometry.io import quiet_stdout
from contact_geometry.meshes import cube_to_ball, kuhn_tets, orient_tets, tet_volumes
from contact_net.core import surface
from contact_net.core.example import MAX_CONTACTS, N_POINTS, Example, physics_vector
from contact_net.core.record import Record
from contact_net.core.synthesis.deformable.common import (
    dequantise_positions,
    node_arrays,
    record_meta,
    rounded,
    seed_of,
    unit,
)
from contact_net.core.synthesis.deformable.derivation import (
    SurfaceSample,
    build_example,
    check_nodes,
    sample_surface,
    vertex_normals,
)
from contact_net.core.synthesis.deformable.simulation import (
    TIMESTEP_S,
    Rejected,
    World,
    cached_mesh_file,
    check_motion,
    check_state,
    path_positions,
    vtk_text,
    yaw_quaternion,
)

PLASTICINE_CLUSTERS = 100
PLASTICINE_EXAMPLES_PER_OBJECT = 100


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
            youngs_modulus_pa=rounded(e, 1),
            poisson_ratio=rounded(nu),
            friction=rounded(rng.uniform(0.3, 1.2)),
            density_kg_m3=rounded(rng.uniform(1200.0, 2000.0), 1),
        )


def sample_recipe(rng: np.random.Generator) -> dict[str, Any]:
    for _ in range(20):
        size = sorted(rng.uniform(0.04, 0.12, size=3), reverse=True)
        recipe = {
            "size_m": [rounded(size[0]), rounded(size[1]), rounded(min(size[2], 0.8 * size[1]))],
            "roundness": rounded(rng.uniform(0.2, 0.85)),
            "taper": rounded(rng.uniform(0.0, 0.4)),
            "bend": rounded(rng.uniform(-0.4, 0.4)),
            "nodes_per_axis": 5,  # 125 nodes: about 270 steps/s here; 6 (216 nodes) halves that
        }
        try:
            volume_geometry(json.dumps(recipe, sort_keys=True))
        except ValueError:
            continue
        return recipe
    raise RuntimeError("could not sample a valid plasticine recipe in 20 tries")


@dataclass(frozen=True)
class VolumeGeometry:
    points: np.ndarray  # (n, 3) rest nodes, centred at the origin
    tets: np.ndarray  # (t, 4) positively oriented
    faces: np.ndarray  # (m, 3) boundary triangles, outward
    sample: SurfaceSample
    clusters: np.ndarray  # (N_POINTS,) int16 K-means cluster of each sample point (on the rest shape)


@functools.lru_cache(maxsize=64)
def volume_geometry(recipe_json: str) -> VolumeGeometry:
    recipe = json.loads(recipe_json)
    n = int(recipe["nodes_per_axis"])
    size = np.asarray(recipe["size_m"], dtype=np.float64)
    roundness, taper, bend = float(recipe["roundness"]), float(recipe["taper"]), float(recipe["bend"])
    if n < 2 or np.any(size <= 0) or not 0.0 <= roundness <= 1.0:
        raise ValueError("plasticine: need nodes_per_axis >= 2, positive sizes and roundness in [0, 1]")
    q = cube_to_ball(n, roundness)
    s = 1.0 - taper * (q[:, 0] + 1.0) / 2.0  # thinner towards +x
    q[:, 1] *= s
    q[:, 2] *= s
    q *= size / 2
    q[:, 2] += bend * size[2] * (2.0 * q[:, 0] / size[0]) ** 2  # a banana: ends up (bend > 0) or down
    tets = orient_tets(q, kuhn_tets(n))
    vol = tet_volumes(q, tets)
    if np.any(vol <= 1e-12 * np.prod(size)):
        raise ValueError("plasticine: degenerate tetrahedra (roundness, taper or bend too high)")
    centroid = (vol[:, None] * q[tets].mean(axis=1)).sum(axis=0) / vol.sum()
    q -= centroid
    # Boundary triangles: faces of exactly one tet, wound outward for a positive tet (a, b, c, d).
    tri = np.concatenate([tets[:, [0, 2, 1]], tets[:, [0, 1, 3]], tets[:, [0, 3, 2]], tets[:, [1, 2, 3]]])
    key = np.sort(tri, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    faces = tri[counts[inverse.ravel()] == 1]
    seed = seed_of("plasticine-sample", recipe_json)
    sample = sample_surface(q, faces, N_POINTS, seed)
    normals = unit(sample.interpolate(vertex_normals(q, faces), faces))
    clusters = surface.compute_regions(sample.interpolate(q, faces), normals, PLASTICINE_CLUSTERS, seed)
    return VolumeGeometry(q, tets, faces, sample, clusters)


def simulate(world: World, recipe: dict, seed: int) -> Record:
    pb, c = world.pb, world.client
    rng = np.random.default_rng(seed)
    geo = volume_geometry(json.dumps(recipe, sort_keys=True))
    phys = PlasticinePhysics.sample(rng)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    path = cached_mesh_file(vtk_text(geo.points, geo.tets), ".vtk")
    volume = float(tet_volumes(geo.points, geo.tets).sum())

    world.reset(deformable=True)
    height = -geo.points[:, 2].min() + phys.collision_margin_m + 0.001
    with quiet_stdout():
        body = pb.loadSoftBody(
            str(path), basePosition=[0.0, 0.0, height], baseOrientation=yaw_quaternion(yaw), scale=1.0,
            mass=phys.density_kg_m3 * volume, useNeoHookean=1, NeoHookeanMu=phys.lame_mu_pa,
            NeoHookeanLambda=phys.lame_lambda_pa, NeoHookeanDamping=phys.damping, useSelfCollision=0,
            frictionCoeff=phys.friction, collisionMargin=phys.collision_margin_m, physicsClientId=c,
        )
    world.step(round(0.4 / TIMESTEP_S))  # settle under gravity
    initial = world.nodes(body)
    if len(initial) != len(geo.points):
        raise RuntimeError(f"pybullet made {len(initial)} nodes of a {len(geo.points)}-node volume")
    check_state(initial, initial)

    cluster = int(rng.integers(PLASTICINE_CLUSTERS))
    members = np.flatnonzero(geo.clusters == cluster)
    dominant = geo.sample.dominant_nodes(geo.faces)[members]
    nodes, counts = np.unique(dominant, return_counts=True)
    anchored = nodes[np.lexsort((nodes, -counts))]  # most-used first, ties by index: deterministic
    start = initial[anchored].mean(axis=0)
    direction = rng.normal(size=3)
    direction[2] = abs(direction[2]) if rng.random() < 0.75 else -0.5 * abs(direction[2])
    direction = unit(direction)
    extent = float(np.ptp(initial, axis=0).max())
    displacement = float(rng.uniform(0.15, 0.5)) * extent * direction
    # Never drive an anchored node into the table.
    floor = phys.collision_margin_m + 0.003 - float(initial[anchored, 2].min())
    displacement[2] = max(displacement[2], floor)

    gripper = world.kinematic_gripper(start)
    for node in anchored:
        pb.createSoftBodyAnchor(body, int(node), gripper, -1, physicsClientId=c)
    positions = path_positions(np.stack([start, start + displacement])[:, None, :], speed_m_s=0.1)
    for step in positions:
        world.move(gripper, step[0])
        world.step()
    world.step(round(0.25 / TIMESTEP_S))
    final = world.nodes(body)
    check_state(final, initial)
    slip = np.linalg.norm((final[anchored] - initial[anchored]) - displacement, axis=1)
    if np.max(slip) > 0.01:
        raise Rejected("anchor_slip", "an anchored node is more than 1 cm off its gripper")
    check_motion(final, initial)
    physics = {**asdict(phys), "lame_mu_pa": rounded(phys.lame_mu_pa, 1),
               "lame_lambda_pa": rounded(phys.lame_lambda_pa, 1)}
    action = {"type": "pull", "cluster": cluster, "displacement_m": [rounded(v) for v in displacement]}
    meta = record_meta("plasticine", recipe, seed, physics, action, yaw_rad=rounded(yaw), n_nodes=len(initial),
                       sim_steps=world.steps)
    return Record(kind="plasticine", meta=meta, arrays=node_arrays(initial, final, anchored, displacement[None]))


def derive(record: Record) -> Example:
    meta = record.meta
    geo = volume_geometry(json.dumps(meta["recipe"], sort_keys=True))
    check_nodes(record, len(geo.points))
    initial = dequantise_positions(record.arrays["nodes_initial"])
    final = dequantise_positions(record.arrays["nodes_final"])
    vol = tet_volumes(initial, geo.tets)
    origin = (vol[:, None] * initial[geo.tets].mean(axis=1)).sum(axis=0) / vol.sum()
    points = geo.sample.interpolate(initial, geo.faces)
    motion = geo.sample.interpolate(final, geo.faces) - points
    normals = unit(geo.sample.interpolate(vertex_normals(initial, geo.faces), geo.faces))
    anchored = record.arrays["grasp_nodes"][:MAX_CONTACTS]  # most-used nodes first
    displacement = np.repeat(record.arrays["gripper_displacement"][:1], len(anchored), axis=0)
    p = meta["physics"]
    physics = physics_vector(friction=p["friction"], youngs_modulus=p["youngs_modulus_pa"],
                             poisson_ratio=p["poisson_ratio"])
    return build_example("plasticine", meta, points - origin, normals, motion, physics, initial[anchored] - origin,
                    displacement, region_id=geo.clusters)

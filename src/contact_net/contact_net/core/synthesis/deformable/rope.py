"""Rope: a chain of capsules joined by point-to-point constraints; one or two segments are grasped and moved."""

from __future__ import annotations

import functools
import itertools
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from contact_geometry.sampling import farthest_point_indices
from contact_net.core.example import N_POINTS, Example, physics_vector
from contact_net.core.record import Record
from contact_net.core.synthesis.deformable.common import (
    dequantise_positions,
    dequantise_quaternions,
    quantise_positions,
    quantise_quaternions,
    record_meta,
    rounded,
    seed_of,
    unit,
)
from contact_net.core.synthesis.deformable.derivation import build_example
from contact_net.core.synthesis.deformable.simulation import (
    TIMESTEP_S,
    Rejected,
    World,
    check_motion,
    check_state,
    path_positions,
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
        return RopePhysics(friction=rounded(rng.uniform(0.3, 1.2)),
                           mass_per_length_kg_m=rounded(rng.uniform(0.03, 0.12)))


def sample_recipe(rng: np.random.Generator) -> dict[str, Any]:
    radius = rng.uniform(0.005, 0.01)
    return {
        "segments": int(rng.integers(16, 33)),
        "segment_length_m": rounded(max(rng.uniform(0.02, 0.035), 2.5 * radius)),
        "radius_m": rounded(radius),
    }


@dataclass(frozen=True)
class RopeGeometry:
    """``N_POINTS`` fixed points on the capsules, in their segments' frames (capsule axis = local z)."""

    segment: np.ndarray  # (N,) int64
    local: np.ndarray  # (N, 3)
    normal: np.ndarray  # (N, 3)


@functools.lru_cache(maxsize=64)
def rope_geometry(recipe_json: str) -> RopeGeometry:
    recipe = json.loads(recipe_json)
    n, pitch, r = int(recipe["segments"]), float(recipe["segment_length_m"]), float(recipe["radius_m"])
    if n < 2 or pitch <= r or r <= 0:
        raise ValueError("rope: need segments >= 2 and segment_length_m > radius_m > 0")
    rng = np.random.default_rng(seed_of("rope-sample", recipe_json))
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
    direction = unit(r * ring + np.column_stack([np.zeros((m, 2)), zs - centre[:, 2]]))
    local = centre + r * direction
    straight = local + np.column_stack([np.zeros((m, 2)), (seg - (n - 1) / 2) * pitch])  # the straight rope
    keep = farthest_point_indices(straight, N_POINTS)
    return RopeGeometry(seg[keep], local[keep], direction[keep])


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
    base = Rotation.from_matrix(np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]]))  # z → x
    return (Rotation.from_euler("z", np.asarray(heading)[:, None]) * base).as_quat()


def _rope_state(world: World, bodies: list[int]) -> tuple[np.ndarray, np.ndarray]:
    poses = [world.pb.getBasePositionAndOrientation(b, physicsClientId=world.client) for b in bodies]
    return np.array([p for p, _ in poses], dtype=np.float64), np.array([q for _, q in poses], dtype=np.float64)


def simulate(world: World, recipe: dict, seed: int) -> Record:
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
    check_state(pos0, pos0)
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
    positions = path_positions(waypoints, speed_m_s=0.3)
    for step in positions:
        for cid, p in zip(constraints, step):
            pb.changeConstraint(cid, jointChildPivot=list(map(float, p)), maxForce=20.0, physicsClientId=c)
        world.step()
    world.step(round(0.3 / TIMESTEP_S))
    pos1, quat1 = _rope_state(world, bodies)
    check_state(pos1, pos0)
    # The chain must stay intact: neighbouring capsule ends coincide.
    rot1 = Rotation.from_quat(quat1)
    tips = pos1 + rot1.apply(np.array([0.0, 0.0, pitch / 2]))
    tails = pos1 + rot1.apply(np.array([0.0, 0.0, -pitch / 2]))
    if np.max(np.linalg.norm(tips[:-1] - tails[1:], axis=1)) > 0.5 * r:
        raise Rejected("unstable", "the rope's joints came apart")
    check_motion(pos1, pos0)
    action = {"type": "move", "distance_m": rounded(distance), "turn_rad": rounded(turn), "lift_m": rounded(lift),
              "put_down": put_down}
    return Record(
        kind="rope",
        meta=record_meta("rope", recipe, seed, asdict(phys), action, n_segments=n, sim_steps=world.steps),
        arrays={
            "segments_initial_pos": quantise_positions(pos0),
            "segments_initial_quat": quantise_quaternions(quat0),
            "segments_final_pos": quantise_positions(pos1),
            "segments_final_quat": quantise_quaternions(quat1),
            "grasp_segments": np.asarray(grasp, dtype=np.int32),
            "gripper_displacement": (pos1[grasp] - start).astype(np.float32),
        },
    )


def derive(record: Record) -> Example:
    meta = record.meta
    recipe = meta["recipe"]
    geo = rope_geometry(json.dumps(recipe, sort_keys=True))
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
    return build_example("rope", meta, points - origin, normals, motion, physics, grasp_points - origin,
                    a["gripper_displacement"], region_id=None)

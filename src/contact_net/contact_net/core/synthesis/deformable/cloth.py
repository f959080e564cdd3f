"""Cloth: a square/towel or T-shirt grid sheet, a pybullet mass-spring soft body, dragged or folded."""

from __future__ import annotations

import functools
import json
import math
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from contact_geometry.io import quiet_stdout
from contact_geometry.meshes import connected_components, grid_sheet
from contact_net.core.example import N_POINTS, Example, physics_vector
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
    obj_text,
    path_positions,
    yaw_quaternion,
)

MAX_CLOTH_VERTICES = 3500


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
            density_kg_m2=rounded(rng.uniform(0.08, 0.35)),  # tissue to denim
            friction=rounded(rng.uniform(0.2, 1.0)),
            stretch_stiffness=rounded(math.exp(rng.uniform(math.log(20.0), math.log(120.0)))),
            bend_stiffness=rounded(math.exp(rng.uniform(math.log(0.2), math.log(5.0)))),
        )


def sample_recipe(rng: np.random.Generator) -> dict[str, Any]:
    target_nodes = rng.uniform(180, 360)  # soft-body contact cost grows faster than the node count
    for _ in range(20):
        if rng.random() < 0.5:
            w = rng.uniform(0.3, 0.7)
            params = {"width_m": rounded(w), "height_m": rounded(w * rng.uniform(0.6, 1.0))}
            recipe: dict[str, Any] = {"shape": "square", "params": params}
        else:
            bw = rng.uniform(0.36, 0.52)
            length = rng.uniform(0.5, 0.72)
            params = {
                "body_width_m": rounded(bw),
                "length_m": rounded(length),
                "sleeve_span_m": rounded(bw * rng.uniform(1.45, 1.8)),
                "sleeve_width_m": rounded(length * rng.uniform(0.22, 0.32)),
                "neck_width_m": rounded(bw * rng.uniform(0.3, 0.42)),
                "neck_depth_m": rounded(length * rng.uniform(0.07, 0.12)),
            }
            recipe = {"shape": "tshirt", "params": params}
        area = _polygon_area(_cloth_outline(recipe))
        recipe["spacing_m"] = rounded(math.sqrt(area / target_nodes), 3)
        try:
            cloth_geometry(json.dumps(recipe, sort_keys=True))
        except ValueError:
            continue
        return recipe
    raise RuntimeError("could not sample a valid cloth recipe in 20 tries")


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


@dataclass(frozen=True)
class ClothGeometry:
    vertices: np.ndarray  # (n, 3) rest sheet, z = 0, centred on the vertex mean
    faces: np.ndarray  # (m, 3) counter-clockwise seen from +z
    offset: np.ndarray  # (2,) outline coordinates minus this = rest coordinates
    keypoints: dict[str, int]  # name -> node
    sample: SurfaceSample


@functools.lru_cache(maxsize=64)
def cloth_geometry(recipe_json: str) -> ClothGeometry:
    recipe = json.loads(recipe_json)
    spacing = float(recipe["spacing_m"])
    if spacing <= 0:
        raise ValueError("cloth: spacing_m must be positive")
    outline = _cloth_outline(recipe)
    vertices, faces = grid_sheet(outline, spacing)
    if len(vertices) > MAX_CLOTH_VERTICES:
        raise ValueError(f"cloth: {len(vertices)} vertices, more than {MAX_CLOTH_VERTICES}")
    if connected_components(faces, len(vertices)) != 1:
        raise ValueError("cloth: the sheet is not one connected component at this spacing")
    offset = vertices[:, :2].mean(axis=0)
    vertices[:, :2] -= offset
    keypoints = {}
    for name, xy in _cloth_keypoints(recipe).items():
        keypoints[name] = int(np.argmin(np.sum((vertices[:, :2] - (np.asarray(xy) - offset)) ** 2, axis=1)))
    sample = sample_surface(vertices, faces, N_POINTS, seed_of("cloth-sample", recipe_json))
    return ClothGeometry(vertices, faces, offset, keypoints, sample)


def _drop_sheet(world: World, geo: ClothGeometry, phys: ClothPhysics, mass: float, yaw: float,
                drop: float) -> tuple[int, np.ndarray]:
    """Load the sheet ``drop`` metres above the table, let it fall and settle; its body and settled nodes."""
    pb, c = world.pb, world.client
    path = cached_mesh_file(obj_text(geo.vertices, geo.faces), ".obj")
    world.reset(deformable=True)
    with quiet_stdout():
        body = pb.loadSoftBody(
            str(path), basePosition=[0.0, 0.0, drop], baseOrientation=yaw_quaternion(yaw), scale=1.0,
            mass=mass, useNeoHookean=0, useMassSpring=1, useBendingSprings=1,
            springElasticStiffness=phys.stretch_stiffness, springDampingStiffness=phys.damping,
            springDampingAllDirections=1, springBendingStiffness=phys.bend_stiffness, useSelfCollision=0,
            frictionCoeff=phys.friction, useFaceContact=0, collisionMargin=phys.collision_margin_m,
            physicsClientId=c,
        )
    world.step(round(0.45 / TIMESTEP_S))  # fall (≤ 0.09 s) and settle
    initial = world.nodes(body)
    if len(initial) != len(geo.vertices):
        raise RuntimeError(f"pybullet made {len(initial)} nodes of a {len(geo.vertices)}-vertex sheet")
    check_state(initial, initial)
    if np.ptp(initial[:, 2]) > 0.015 or initial[:, 2].max() > 0.03:
        raise Rejected("not_flat", "the dropped sheet did not land flat")
    return body, initial


@dataclass(frozen=True)
class _Action:
    """What the grippers do: the grasped nodes, the grippers' polylines (w, g, 3) and the record's description."""

    grasp: list[int]
    waypoints: np.ndarray
    meta: dict[str, Any]


def _fold_action(rng: np.random.Generator, recipe: dict, geo: ClothGeometry, phys: ClothPhysics,
                 initial: np.ndarray, yaw: float) -> _Action:
    """Grasp the moving keypoints of a random fold line and lay them down mirrored across it."""
    # Rest → world: the yaw and the settled centre (the sheet slides a little while it settles).
    cy, sy = math.cos(yaw), math.sin(yaw)
    rot2 = np.array([[cy, -sy], [sy, cy]])
    shift = initial[:, :2].mean(axis=0) - rot2 @ geo.vertices[:, :2].mean(axis=0)

    def to_world(xy: tuple[float, float]) -> np.ndarray:
        return rot2 @ (np.asarray(xy) - geo.offset) + shift

    name, point, direction, moving = _cloth_folds(recipe)[int(rng.integers(len(_cloth_folds(recipe))))]
    chosen = moving if (len(moving) == 1 or rng.random() < 0.6) else [moving[int(rng.integers(len(moving)))]]
    grasp = list(dict.fromkeys(geo.keypoints[k] for k in chosen))
    p0 = to_world(point)
    dvec = unit(rot2 @ np.asarray(direction, dtype=np.float64))
    start = initial[grasp]
    rel = start[:, :2] - p0
    mirrored = p0 + 2 * (rel @ dvec)[:, None] * dvec - rel  # reflection across the fold line
    end = np.column_stack([mirrored, np.full(len(grasp), 2 * phys.collision_margin_m + 0.004)])
    lift = float(rng.uniform(0.3, 0.6)) * float(np.max(np.linalg.norm(end[:, :2] - start[:, :2], axis=1)))
    up = np.array([0.0, 0.0, lift])
    waypoints = np.stack([start, start + up, end + up, end])
    return _Action(grasp, waypoints, {"type": "fold", "fold": name, "keypoints": chosen, "lift_m": rounded(lift)})


def _drag_action(rng: np.random.Generator, geo: ClothGeometry, initial: np.ndarray) -> _Action:
    """Grasp a keypoint (or any node, sometimes a second keypoint too), lift, carry and put it down."""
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
    return _Action(grasp, waypoints, {"type": "drag", "keypoints": chosen, "distance_m": rounded(distance),
                                      "lift_m": rounded(lift), "final_height_m": rounded(final_height)})


def _carry_out(world: World, body: int, action: _Action) -> tuple[np.ndarray, np.ndarray]:
    """Anchor the grasped nodes to kinematic grippers, move them along the action's path and hold.

    Returns the grippers' last positions (g, 3) and the sheet's final nodes.
    """
    grippers = [world.kinematic_gripper(p) for p in action.waypoints[0]]
    for node, g in zip(action.grasp, grippers):
        world.pb.createSoftBodyAnchor(body, int(node), g, -1, physicsClientId=world.client)
    positions = path_positions(action.waypoints, speed_m_s=0.5)
    for step in positions:
        for g, p in zip(grippers, step):
            world.move(g, p)
        world.step()
    world.step(round(0.25 / TIMESTEP_S))  # hold
    return positions[-1], world.nodes(body)


def simulate(world: World, recipe: dict, seed: int) -> Record:
    """One cloth example: drop the sheet flat, then fold it or drag it (half the time each)."""
    rng = np.random.default_rng(seed)
    geo = cloth_geometry(json.dumps(recipe, sort_keys=True))
    phys = ClothPhysics.sample(rng)
    yaw = float(rng.uniform(0.0, 2 * np.pi))
    drop = float(rng.uniform(0.01, 0.04))
    mass = phys.density_kg_m2 * _polygon_area(_cloth_outline(recipe))
    body, initial = _drop_sheet(world, geo, phys, mass, yaw, drop)
    if rng.random() < 0.5:
        action = _fold_action(rng, recipe, geo, phys, initial, yaw)
    else:
        action = _drag_action(rng, geo, initial)
    start = initial[action.grasp]
    last, final = _carry_out(world, body, action)
    check_state(final, initial)
    if np.max(np.linalg.norm(final[action.grasp] - last, axis=1)) > 0.02:
        raise Rejected("anchor_slip", "a grasped node is more than 2 cm from its gripper")
    check_motion(final, initial)
    meta = record_meta("cloth", recipe, seed, asdict(phys), action.meta, drop_m=rounded(drop), yaw_rad=rounded(yaw),
                       n_nodes=len(initial), sim_steps=world.steps)
    return Record(kind="cloth", meta=meta, arrays=node_arrays(initial, final, action.grasp, last - start))


def derive(record: Record) -> Example:
    meta = record.meta
    geo = cloth_geometry(json.dumps(meta["recipe"], sort_keys=True))
    initial = dequantise_positions(record.arrays["nodes_initial"])
    final = dequantise_positions(record.arrays["nodes_final"])
    check_nodes(record, len(geo.vertices))
    tri = initial[geo.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    origin = (area[:, None] * tri.mean(axis=1)).sum(axis=0) / area.sum()  # centre of mass of a uniform sheet
    points = geo.sample.interpolate(initial, geo.faces)
    motion = geo.sample.interpolate(final, geo.faces) - points
    vn = vertex_normals(initial, geo.faces)
    normals = unit(geo.sample.interpolate(vn, geo.faces))
    grasp_points = initial[record.arrays["grasp_nodes"]]
    p = meta["physics"]
    physics = physics_vector(friction=p["friction"], stretch_stiffness=p["stretch_stiffness"],
                             bend_stiffness=p["bend_stiffness"])
    return build_example("cloth", meta, points - origin, normals, motion, physics, grasp_points - origin,
                    record.arrays["gripper_displacement"], region_id=None)

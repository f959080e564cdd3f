"""Seeded synthetic planning problems: object clouds and scene clouds sampled on surfaces, for tests and
``bench/planner.py``.

Objects (2048 points, object frame at the object's centre): ``box`` 0.10 × 0.06 × 0.14 m, ``cylinder``
r 0.035 × 0.12 m (axis z), ``mug`` (open cylinder r 0.04 × 0.10 m with a bottom and a handle on +x).

Scenes (planning frame z up, table top at z = 0; points spread uniformly over all surfaces):

- ``wall`` (20k points): a 0.6 m wide, 0.4 m high, 2 cm thick wall across the way from start to goal;
- ``shelf`` (40k): a cabinet with an 11 cm high slot; the goal lies in the slot, the object lying down;
- ``microwave`` (60k): a box with an open front and its door swung open; the goal is inside;
- ``table`` (100k): a table with 20 random boxes and cylinders between start and goal;
- ``passage`` (30k): a wall across the workspace with one window 6 cm larger than the object's cross-section,
  away from the straight line between start and goal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contact_geometry.rotations import axis_angle_to_quaternion, quaternion_multiply, quaternion_to_matrix

OBJECTS = ("box", "cylinder", "mug")
SCENES = ("wall", "shelf", "microwave", "table", "passage")
SCENE_POINTS = {"wall": 20_000, "shelf": 40_000, "microwave": 60_000, "table": 100_000, "passage": 30_000}
BOX_SIZE = np.array([0.10, 0.06, 0.14])
LYING = axis_angle_to_quaternion(np.array([np.pi / 2, 0.0, 0.0]))  # object z → planning −y


# ----------------------------------------------------------------------------------------- surface sampling


@dataclass(frozen=True)
class Box:
    center: tuple[float, float, float]
    size: tuple[float, float, float]

    def area(self) -> float:
        x, y, z = self.size
        return 2 * (x * y + y * z + x * z)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        size = np.asarray(self.size)
        faces = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
        axis = rng.choice(3, n, p=faces / faces.sum())
        p = (rng.random((n, 3)) - 0.5) * size
        p[np.arange(n), axis] = rng.choice([-0.5, 0.5], n) * size[axis]
        return p + np.asarray(self.center)


@dataclass(frozen=True)
class Cylinder:  # axis along z
    center: tuple[float, float, float]
    radius: float
    height: float
    caps: tuple[bool, bool] = (True, True)  # bottom, top

    def area(self) -> float:
        return 2 * np.pi * self.radius * self.height + np.pi * self.radius**2 * sum(self.caps)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        side = 2 * np.pi * self.radius * self.height
        cap = np.pi * self.radius**2
        weights = np.array([side, cap * self.caps[0], cap * self.caps[1]])
        kind = rng.choice(3, n, p=weights / weights.sum())
        phi = rng.random(n) * 2 * np.pi
        rad = np.where(kind == 0, self.radius, self.radius * np.sqrt(rng.random(n)))
        z = np.where(kind == 0, (rng.random(n) - 0.5) * self.height, np.where(kind == 1, -0.5, 0.5) * self.height)
        return np.c_[rad * np.cos(phi), rad * np.sin(phi), z] + np.asarray(self.center)


@dataclass(frozen=True)
class Handle:  # half torus in the x-z plane on the +x side of a mug
    center: tuple[float, float, float]
    radius: float
    tube: float

    def area(self) -> float:
        return np.pi * self.radius * 2 * np.pi * self.tube

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        a = (rng.random(n) - 0.5) * np.pi  # half circle facing +x
        b = rng.random(n) * 2 * np.pi
        ring = np.c_[np.cos(a), np.zeros(n), np.sin(a)]
        centre = self.radius * ring
        normal_a = ring
        normal_b = np.tile([0.0, 1.0, 0.0], (n, 1))
        p = centre + self.tube * (np.cos(b)[:, None] * normal_a + np.sin(b)[:, None] * normal_b)
        return p + np.asarray(self.center)


def sample_surfaces(rng: np.random.Generator, parts, n: int) -> np.ndarray:
    """``n`` points spread over the surfaces of ``parts`` by area."""
    areas = np.array([p.area() for p in parts])
    counts = rng.multinomial(n, areas / areas.sum())
    return np.concatenate([p.sample(rng, int(k)) for p, k in zip(parts, counts) if k])


def object_cloud(kind: str, n: int = 2048, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    if kind == "box":
        parts = [Box((0, 0, 0), tuple(BOX_SIZE))]
    elif kind == "cylinder":
        parts = [Cylinder((0, 0, 0), 0.035, 0.12)]
    elif kind == "mug":
        parts = [Cylinder((0, 0, 0), 0.04, 0.10, caps=(True, False)), Handle((0.04, 0, 0), 0.028, 0.007)]
    else:
        raise ValueError(f"unknown object {kind!r}; known: {OBJECTS}")
    return sample_surfaces(rng, parts, n)


# ----------------------------------------------------------------------------------------- scenes


@dataclass
class Problem:
    scene: str
    object_kind: str
    object_points: np.ndarray
    scene_points: np.ndarray
    start: np.ndarray  # (7,)
    waypoints: np.ndarray  # (W, 7)
    bounds_lo: np.ndarray
    bounds_hi: np.ndarray


def _yaw(rng: np.random.Generator, spread: float) -> np.ndarray:
    return axis_angle_to_quaternion(np.array([0.0, 0.0, rng.uniform(-spread, spread)]))


def _pose(xyz, quat) -> np.ndarray:
    return np.concatenate([np.asarray(xyz, dtype=np.float64), np.asarray(quat, dtype=np.float64)])


def _extent(points: np.ndarray, quat: np.ndarray) -> np.ndarray:
    return np.ptp(points @ quaternion_to_matrix(quat, normalize=False).T, axis=0)


def make_problem(scene: str, object_kind: str, seed: int, n_object_points: int = 2048,
                 n_scene_points: int | None = None) -> Problem:
    """A seeded problem of one scene with one object (start and goal jittered by the seed)."""
    rng = np.random.default_rng(seed)
    obj = object_cloud(object_kind, n_object_points, seed=seed + 1000)
    n = n_scene_points or SCENE_POINTS[scene]
    table = Box((0.0, 0.0, -0.01), (1.2, 1.2, 0.02))
    j = lambda s: rng.uniform(-s, s)  # noqa: E731 - jitter
    if scene == "wall":
        parts = [table, Box((0.0, 0.0, 0.2), (0.02, 0.6, 0.4))]
        lo, hi = np.array([-0.45, -0.45, 0.08]), np.array([0.45, 0.45, 0.6])
        start = _pose([-0.25 + j(0.03), j(0.1), 0.15 + j(0.03)], _yaw(rng, 0.4))
        goal = _pose([0.25 + j(0.03), j(0.1), 0.15 + j(0.03)], _yaw(rng, 0.4))
    elif scene == "shelf":
        gap, z0, x0, depth, width = 0.11, 0.25, 0.10, 0.35, 0.6
        t = 0.015
        parts = [
            table,
            Box((x0 + depth / 2, 0, z0 - t / 2), (depth, width, t)),  # slot floor
            Box((x0 + depth / 2, 0, z0 + gap + t / 2), (depth, width, t)),  # slot ceiling
            Box((x0 + depth / 2, 0, 0.6), (depth, width, t)),  # top
            Box((x0 + depth + t / 2, 0, 0.3), (t, width, 0.6)),  # back
            Box((x0 + depth / 2, width / 2 + t / 2, 0.3), (depth, t, 0.6)),  # sides
            Box((x0 + depth / 2, -width / 2 - t / 2, 0.3), (depth, t, 0.6)),
        ]
        lo, hi = np.array([-0.4, -0.4, 0.06]), np.array([0.4, 0.4, 0.7])
        start = _pose([-0.2 + j(0.03), j(0.1), 0.3 + j(0.05)], _yaw(rng, 0.3))
        goal = _pose([x0 + 0.2 + j(0.02), j(0.1), z0 + gap / 2], quaternion_multiply(_yaw(rng, 0.2), LYING))
    elif scene == "microwave":
        t = 0.015
        x0, x1, w, h = 0.05, 0.45, 0.5, 0.3
        parts = [
            table,
            Box(((x0 + x1) / 2, 0, t / 2), (x1 - x0, w, t)),  # floor
            Box(((x0 + x1) / 2, 0, h - t / 2), (x1 - x0, w, t)),  # ceiling
            Box((x1 - t / 2, 0, h / 2), (t, w, h)),  # back
            Box(((x0 + x1) / 2, w / 2 - t / 2, h / 2), (x1 - x0, t, h)),  # sides
            Box(((x0 + x1) / 2, -w / 2 + t / 2, h / 2), (x1 - x0, t, h)),
            Box((x0 - 0.2, -w / 2 - t / 2, h / 2), (0.4, t, h)),  # door, swung open by 90°
        ]
        lo, hi = np.array([-0.45, -0.4, 0.09]), np.array([0.4, 0.4, 0.55])
        start = _pose([-0.25 + j(0.03), 0.1 + j(0.08), 0.2 + j(0.04)], _yaw(rng, 0.3))
        goal = _pose([0.27 + j(0.02), j(0.06), 0.1 + j(0.01)], _yaw(rng, 0.3))
    elif scene == "table":
        parts = [table]
        start_xy, goal_xy = np.array([-0.4, j(0.2)]), np.array([0.4, j(0.2)])
        while len(parts) < 21:
            xy = rng.uniform(-0.32, 0.32, 2)
            if min(np.linalg.norm(xy - start_xy), np.linalg.norm(xy - goal_xy)) < 0.2:
                continue
            height = rng.uniform(0.05, 0.3)
            if rng.random() < 0.5:
                size = (rng.uniform(0.04, 0.15), rng.uniform(0.04, 0.15), height)
                parts.append(Box((xy[0], xy[1], height / 2), size))
            else:
                parts.append(Cylinder((xy[0], xy[1], height / 2), rng.uniform(0.02, 0.06), height))
        lo, hi = np.array([-0.5, -0.5, 0.09]), np.array([0.5, 0.5, 0.45])
        start = _pose([start_xy[0], start_xy[1], 0.12 + j(0.02)], _yaw(rng, 0.4))
        goal = _pose([goal_xy[0], goal_xy[1], 0.12 + j(0.02)], _yaw(rng, 0.4))
    elif scene == "passage":
        q = _yaw(rng, 0.1)
        ext = _extent(obj, q)
        wy, wz = ext[1] + 0.06, ext[2] + 0.06
        cy, cz = -0.1 + j(0.03), 0.22 + j(0.03)
        thick, ymin, ymax, zmax = 0.03, -0.5, 0.5, 0.65
        parts = [
            table,
            Box((0, (ymin + cy - wy / 2) / 2, zmax / 2), (thick, cy - wy / 2 - ymin, zmax)),  # left of window
            Box((0, (cy + wy / 2 + ymax) / 2, zmax / 2), (thick, ymax - cy - wy / 2, zmax)),  # right
            Box((0, cy, (cz - wz / 2) / 2), (thick, wy, cz - wz / 2)),  # below
            Box((0, cy, (cz + wz / 2 + zmax) / 2), (thick, wy, zmax - cz - wz / 2)),  # above
        ]
        lo, hi = np.array([-0.4, -0.4, 0.09]), np.array([0.4, 0.4, 0.55])
        start = _pose([-0.25 + j(0.03), 0.25 + j(0.05), 0.4 + j(0.05)], q)
        goal = _pose([0.25 + j(0.03), 0.25 + j(0.05), 0.4 + j(0.05)], _yaw(rng, 0.1))
    else:
        raise ValueError(f"unknown scene {scene!r}; known: {SCENES}")
    points = sample_surfaces(rng, parts, n)
    return Problem(scene, object_kind, obj, points, start, goal[None], lo, hi)

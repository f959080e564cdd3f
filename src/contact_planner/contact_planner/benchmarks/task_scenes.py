"""Perceived scenes for the task decomposer (tests, benchmarks): the sim's object sizes (sim_bridge.core.objects) and
the poses of config/scenes/*.yaml (base frame = the scene's world frame here; the robot works from -x)."""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial.transform import Rotation

from contact_planner.core.task.scene import Perceived, Scene

TABLE_Z = 0.75


def yaw(deg: float) -> np.ndarray:
    return Rotation.from_euler("z", deg, degrees=True).as_quat()


def box(id_, label, xyz, size, yaw_deg=0.0, points=None) -> Perceived:
    return Perceived(id_, label, np.r_[xyz, yaw(yaw_deg)], np.asarray(size, dtype=float), points)


def kitchen(door_open_deg: float = 0.0, with_handles: bool = True, extra=()) -> list[Perceived]:
    """The kitchen scene as the ground-truth segmentation would give it: objects, plus the doors and handles."""
    objs = [
        box("obj_0", "microwave", (0.17, 0.42, TABLE_Z + 0.15), (0.38, 0.50, 0.30), 180.0),
        box("obj_3", "fridge", (0.075, -1.15, 0.85), (0.65, 0.60, 1.70), 180.0),
        box("obj_5", "toaster", (0.22, -0.35, TABLE_Z + 0.10), (0.28, 0.16, 0.20), 90.0),
        box("obj_6", "plate", (-0.12, 0.05, TABLE_Z + 0.01), (0.25, 0.25, 0.02)),
        box("obj_7", "bread", (-0.12, 0.05, TABLE_Z + 0.02 + 0.008), (0.11, 0.10, 0.016), 20.0),
        box("obj_8", "cup", (-0.16, -0.22, TABLE_Z + 0.0475), (0.11, 0.08, 0.095), -90.0),
        box("obj_9", "milk box", (0.10, -0.04, TABLE_Z + 0.10), (0.07, 0.07, 0.20), 10.0),
    ]
    # microwave door: hinged on the left seen from the front (+y), 0.38 wide, on the -x face
    a = math.radians(door_open_deg)
    hinge = np.array([-0.02, 0.48 + 0.19, 0.0])
    free = np.array([-math.sin(a), -math.cos(a), 0.0])  # hinge -> free edge, opening towards -x
    centre = hinge + free * 0.19 + np.array([-0.01 * math.cos(a), 0.01 * math.sin(a), TABLE_Z + 0.15])
    objs.append(box("obj_1", "microwave door", centre, (0.02, 0.38, 0.30), 180.0 - door_open_deg))
    # fridge door: hinged on the right seen from the front (-y), handle near its left (+y) edge
    objs.append(box("obj_4", "fridge door", (-0.265, -1.15, 0.85), (0.03, 0.60, 1.70), 180.0))
    if with_handles:
        handle = hinge + free * (0.38 - 0.035) + np.array([-0.045 * math.cos(a), 0.045 * math.sin(a),
                                                            TABLE_Z + 0.15])
        objs.append(box("obj_2", "the handle of the microwave door", handle, (0.015, 0.015, 0.16),
                        180.0 - door_open_deg))
        objs.append(box("obj_10", "fridge door handle", (-0.325, -0.90, 1.05), (0.015, 0.015, 0.35), 180.0))
    return objs + list(extra)


def rope(yaw_deg: float = 90.0, n: int = 400) -> list[Perceived]:
    t = np.linspace(-0.3, 0.3, n)
    d = np.array([math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))])
    rng = np.random.default_rng(0)
    pts = np.c_[t * d[0], t * d[1], np.full(n, TABLE_Z + 0.01)] + rng.normal(0, 0.003, (n, 3))
    return [box("rope_0", "rope", (0.0, 0.0, TABLE_Z + 0.01), (0.6, 0.02, 0.02), yaw_deg, pts)]


def cloth() -> list[Perceived]:
    return [box("c0", "towel", (0.0, 0.4, TABLE_Z + 0.003), (0.5, 0.4, 0.006)),
            box("c1", "tshirt", (0.0, -0.22, TABLE_Z + 0.003), (0.7, 0.5, 0.006), 90.0)]


def scene(objs) -> Scene:
    return Scene(list(objs))

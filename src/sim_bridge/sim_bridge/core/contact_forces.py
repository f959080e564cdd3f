"""Pushing a rigid object with forces at points for a while and reporting its pose change: the simulator's test
of predicted contact forces."""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from contact_common.errors import ContactError
from contact_geometry.rotations import matrix_to_rotation_vector, pose_matrix
from sim_bridge.core.scene import Scene


def _com_frame(scene: Scene, body: int, link: int) -> np.ndarray:
    import pybullet as p

    if link < 0:
        return scene._root_frame(body)
    state = p.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=scene.client)
    return pose_matrix(state[0], state[1])


def apply_contact_forces(
    scene: Scene,
    object_name: str,
    points_world: Iterable,
    forces_world: Iterable,
    duration_s: float,
    link: str | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Push an object with forces at points for ``duration_s`` of simulation; return its pose change.

    ``points_world`` (K, 3) are attached to the object where they are at the start and move with it;
    ``forces_world`` (K, 3) keep their world direction (as predicted for the current pose).  They go
    to the base (or to ``link``); for a rope each point goes to its nearest segment.  The whole world
    steps meanwhile (gravity, contacts, other objects).  Returns ``(dp, dR)``: the object frame's
    (or the link frame's) translation, and the rotation vector of ``R_end @ R_start.T``, both in the
    world frame.  pybullet clears external forces after every step, hence they are re-applied each
    step.
    """
    import pybullet as p

    obj = scene.object(object_name)
    if obj.soft:
        raise ContactError(
            "UNSUPPORTED",
            f"{object_name} is a soft body: applyExternalForce does nothing on it; "
            "pull it through an anchored body instead",
        )
    points = np.asarray(points_world, dtype=np.float64)
    forces = np.asarray(forces_world, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3 or forces.shape != points.shape:
        raise ContactError(
            "INVALID_INPUT", f"points and forces must both be (K, 3); got {points.shape} and {forces.shape}"
        )
    if not (np.all(np.isfinite(points)) and np.all(np.isfinite(forces))):
        raise ContactError("INVALID_INPUT", "points and forces must be finite")
    if not math.isfinite(duration_s) or duration_s < 0:
        raise ContactError("INVALID_INPUT", f"duration_s must be >= 0, got {duration_s}")
    steps = round(duration_s / scene.timestep_s)

    def frame() -> np.ndarray:
        return scene.link_pose(object_name, link) if link is not None else scene.get_pose(object_name)

    if link is not None:
        targets = [obj.link(link)] * len(points)
    elif len(obj.bodies) > 1:
        centres = np.array([scene._root_frame(b)[:3, 3] for b in obj.bodies])
        nearest = np.argmin(np.linalg.norm(points[:, None, :] - centres[None], axis=2), axis=1)
        targets = [(obj.bodies[i], -1) for i in nearest]
    else:
        targets = [(obj.root, -1)] * len(points)
    local = [np.linalg.inv(_com_frame(scene, b, ln)) @ np.append(pt, 1.0) for (b, ln), pt in zip(targets, points)]

    T0 = frame()
    for _ in range(steps):
        frames = {key: _com_frame(scene, *key) for key in set(targets)}
        for key, r, f in zip(targets, local, forces):
            at = frames[key] @ r
            p.applyExternalForce(
                key[0], key[1], f.tolist(), at[:3].tolist(), p.WORLD_FRAME, physicsClientId=scene.client
            )
        scene.step(1)
    T1 = frame()
    return T1[:3, 3] - T0[:3, 3], matrix_to_rotation_vector(T1[:3, :3] @ T0[:3, :3].T)

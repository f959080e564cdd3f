"""Semantic checks of a decomposition against the scene, whoever made it (the rules or a language model).

Schema checks are pydantic's (:mod:`.model`); these are the ones a schema cannot state: every object id is a
perceived one and its label matches, rigid and articulated steps carry waypoints and deformable ones point
targets, quaternions are unit, every waypoint and target lies in the workspace, and consecutive poses of one
object (starting from where it is) are steps of plausible size.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from contact_planner.core.task.model import DEFORMABLE_TYPES, Decomposition
from contact_planner.core.task.scene import Scene


@dataclass(frozen=True)
class Limits:
    """What a plausible decomposition looks like."""

    quaternion_tolerance: float = 1e-3  # | |q| - 1 |
    max_step_m: float = 1.0  # between consecutive poses of one object [m]
    max_step_rad: float = math.radians(100.0)  # between consecutive orientations [rad]
    max_subtasks: int = 20
    max_waypoints: int = 50
    max_point_targets: int = 2000


def problems(decomposition: Decomposition, scene: Scene, limits: Limits = Limits()) -> list[str]:
    """Everything wrong with ``decomposition`` in ``scene`` (empty: it is valid), one sentence each."""
    out: list[str] = []
    ws = scene.workspace
    if len(decomposition.subtasks) > limits.max_subtasks:
        out.append(f"{len(decomposition.subtasks)} sub-tasks; at most {limits.max_subtasks} are plausible")
    last: dict[str, np.ndarray] = {}
    known = ", ".join(f"{o.id} ({o.label})" for o in scene.by_id.values())
    for i, step in enumerate(decomposition.subtasks, start=1):
        where = f"sub-task {i} ({step.instruction!r})"
        obj = scene.by_id.get(step.object_id)
        if obj is None:
            out.append(f"{where}: object_id {step.object_id!r} is not a perceived object (known: {known})")
            continue
        if step.object_label.strip().lower() != obj.label.strip().lower():
            out.append(f"{where}: object_label {step.object_label!r} is not the label of {obj.id} ({obj.label!r})")
        deformable = step.object_type in DEFORMABLE_TYPES
        if deformable:
            if step.waypoints:
                out.append(f"{where}: a {step.object_type} step moves points (point_targets), not poses (waypoints)")
            if not step.point_targets and not step.target_shape:
                out.append(f"{where}: a {step.object_type} step needs point_targets or a target_shape")
        else:
            if not step.waypoints:
                out.append(f"{where}: a {step.object_type} step needs at least one waypoint")
            if step.point_targets:
                out.append(f"{where}: a {step.object_type} step moves poses (waypoints), not point_targets")
        if len(step.waypoints) > limits.max_waypoints:
            out.append(f"{where}: {len(step.waypoints)} waypoints; at most {limits.max_waypoints} are plausible")
        if len(step.point_targets) > limits.max_point_targets:
            out.append(f"{where}: {len(step.point_targets)} point targets; at most {limits.max_point_targets}")
        previous = last.get(obj.id, obj.frame_pose)
        for k, w in enumerate(step.waypoints, start=1):
            pose = np.asarray(w, dtype=float)
            if not np.all(np.isfinite(pose)):
                out.append(f"{where}: waypoint {k} is not finite")
                continue
            norm = float(np.linalg.norm(pose[3:]))
            if abs(norm - 1.0) > limits.quaternion_tolerance:
                out.append(f"{where}: waypoint {k} has a quaternion of norm {norm:.4f}, not a unit quaternion")
                continue
            if not ws.contains(pose[:3]):
                out.append(f"{where}: waypoint {k} at {np.round(pose[:3], 3).tolist()} is outside the workspace "
                           f"{np.round(ws.lo, 3).tolist()}..{np.round(ws.hi, 3).tolist()}")
            step_m = float(np.linalg.norm(pose[:3] - previous[:3]))
            step_rad = float((Rotation.from_quat(previous[3:]).inv() * Rotation.from_quat(pose[3:])).magnitude())
            if step_m > limits.max_step_m:
                out.append(f"{where}: waypoint {k} is {step_m:.2f} m from the pose before it (at most "
                           f"{limits.max_step_m} m per step)")
            if step_rad > limits.max_step_rad + 1e-9:
                out.append(f"{where}: waypoint {k} turns {math.degrees(step_rad):.0f} deg from the pose before it "
                           f"(at most {math.degrees(limits.max_step_rad):.0f} deg per step)")
            previous = pose
        if step.waypoints:
            last[obj.id] = previous
        targets = np.asarray(step.point_targets, dtype=float).reshape(-1, 3)
        if len(targets) and not np.all(np.isfinite(targets)):
            out.append(f"{where}: point targets are not finite")
        elif len(targets):
            outside = [k for k, p in enumerate(targets, start=1) if not ws.contains(p)]
            if outside:
                out.append(f"{where}: {len(outside)} point targets lie outside the workspace (first: target "
                           f"{outside[0]} at {np.round(targets[outside[0] - 1], 3).tolist()})")
    return out

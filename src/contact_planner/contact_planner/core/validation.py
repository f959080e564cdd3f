"""The planning problem as arrays, and the checks that turn a malformed one into ``INVALID_INPUT``.

What is refused (``ContactError("INVALID_INPUT", ...)``, message naming the field):
- an object cloud that is empty, not ``(N, 3)``, or holds a non-finite point (perception never emits one);
- an obstacle cloud with no finite point (non-finite points are dropped: depth cameras emit NaN for no return),
  or an empty one unless ``allow_empty_scene``;
- a start or waypoint with a non-finite value or a quaternion whose norm is off 1 by more than
  ``QUATERNION_NORM_TOLERANCE``;
- zero waypoints;
- workspace bounds that are not finite or not ``min < max`` on every axis;
- a start outside the bounds; a waypoint farther outside them than the repair may move it;
- a negative or non-finite budget or output resolution.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contact_common.errors import ContactError

QUATERNION_NORM_TOLERANCE = 1e-3
# The finest dense output a request may ask for (0 = the default): finer steps only multiply the poses (a request
# of 1e-9 m asked for ~5e8 poses and ran the node out of memory).
MIN_TRANSLATION_STEP_M = 1e-4
MIN_ROTATION_STEP_RAD = 1e-4
# The longest budget a request may ask for: the node serves one request at a time, so a request of 1e300 s for an
# infeasible problem (found by fuzzing) held the planner, and every client behind it, for good.
MAX_PLANNING_TIME_S = 60.0
# The farthest an object point may be from the object frame's origin. Motion checks advance by clearance / object
# radius: a single point at 3e38 m (found by fuzzing) made every step vanish and the check never ended.
MAX_OBJECT_REACH_M = 5.0


@dataclass
class PlanningProblem:
    """One request: everything in the planning frame except ``object_points`` (object frame)."""

    object_points: np.ndarray  # (N, 3)
    start: np.ndarray  # (7,) [x, y, z, qx, qy, qz, qw]
    waypoints: np.ndarray  # (W, 7); the last is the goal
    scene_points: np.ndarray  # (M, 3)
    bounds_lo: np.ndarray  # (3,) bounds of the object frame's position
    bounds_hi: np.ndarray  # (3,)
    planning_time_s: float = 0.0  # 0: the planner's default
    max_translation_step_m: float = 0.0  # 0: 0.01
    max_rotation_step_rad: float = 0.0  # 0: 0.087


def _fail(message: str) -> ContactError:
    return ContactError("INVALID_INPUT", message)


def _check_pose(name: str, pose: np.ndarray) -> np.ndarray:
    if not np.isfinite(pose).all():
        raise _fail(f"{name} has a non-finite value: {pose.tolist()}")
    norm = float(np.linalg.norm(pose[3:]))
    if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
        raise _fail(f"{name} has a non-unit quaternion (norm {norm:.6g}; tolerance {QUATERNION_NORM_TOLERANCE})")
    out = pose.astype(np.float64).copy()
    out[3:] /= norm
    return out


def outside_distance(position: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Euclidean distance [m] from a position to the bounds box (0 inside)."""
    return float(np.linalg.norm(np.maximum(lo - position, 0.0) + np.maximum(position - hi, 0.0)))


def validate(problem: PlanningProblem, *, max_repair_translation_m: float, allow_empty_scene: bool = False
             ) -> tuple[PlanningProblem, int]:
    """A cleaned copy of ``problem`` (unit quaternions, finite scene points), and how many scene points were dropped.

    Raises ``ContactError(INVALID_INPUT)`` for everything listed in the module docstring.
    """
    obj = np.asarray(problem.object_points, dtype=np.float64)
    if obj.ndim != 2 or obj.shape[1] != 3:
        raise _fail(f"object_cloud must be (N, 3) x, y, z points, got shape {obj.shape}")
    if len(obj) == 0:
        raise _fail("object_cloud is empty")
    bad = int((~np.isfinite(obj).all(axis=1)).sum())
    if bad:
        raise _fail(f"object_cloud has {bad} of {len(obj)} points that are NaN or infinite")
    reach = float(np.linalg.norm(obj, axis=1).max())
    if reach > MAX_OBJECT_REACH_M:
        raise _fail(f"object_cloud reaches {reach:.4g} m from the object frame's origin (at most "
                    f"{MAX_OBJECT_REACH_M:g} m): give it in metres, in the object's own frame")

    scene = np.asarray(problem.scene_points, dtype=np.float64)
    if scene.ndim != 2 or scene.shape[1] != 3:
        raise _fail(f"obstacle_cloud must be (M, 3) x, y, z points, got shape {scene.shape}")
    finite = np.isfinite(scene).all(axis=1)
    dropped = int(len(scene) - finite.sum())
    if dropped:
        scene = scene[finite]
    if len(scene) == 0:
        if dropped:
            raise _fail(f"obstacle_cloud has no finite point (all {dropped} are NaN or infinite)")
        if not allow_empty_scene:
            raise _fail("obstacle_cloud is empty (set allow_empty_scene to plan in free space)")

    lo = np.asarray(problem.bounds_lo, dtype=np.float64).reshape(3)
    hi = np.asarray(problem.bounds_hi, dtype=np.float64).reshape(3)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()) or np.any(lo >= hi):
        raise _fail(f"workspace bounds must be finite with min < max on every axis, got min {lo.tolist()} "
                    f"max {hi.tolist()}")

    start = _check_pose("start_pose", np.asarray(problem.start, dtype=np.float64).reshape(7))
    gap = outside_distance(start[:3], lo, hi)
    if gap > 0:
        raise _fail(f"start_pose position {start[:3].tolist()} is {gap:.4g} m outside the workspace bounds")

    wps = np.asarray(problem.waypoints, dtype=np.float64)
    if wps.size == 0:
        raise _fail("waypoints is empty: give at least the goal pose")
    wps = wps.reshape(-1, 7)
    cleaned = []
    for i, wp in enumerate(wps):
        name = "the goal (last waypoint)" if i == len(wps) - 1 else f"waypoint {i}"
        pose = _check_pose(name, wp)
        gap = outside_distance(pose[:3], lo, hi)
        if gap > max_repair_translation_m:
            raise _fail(f"{name} is {gap:.4g} m outside the workspace bounds (a repair moves at most "
                        f"{max_repair_translation_m:g} m)")
        cleaned.append(pose)

    for name, value in (("planning_time", problem.planning_time_s),
                        ("max_translation_step", problem.max_translation_step_m),
                        ("max_rotation_step", problem.max_rotation_step_rad)):
        if not (math.isfinite(value) and value >= 0):
            raise _fail(f"{name} must be a finite number ≥ 0 (0 = default), got {value}")
    if problem.planning_time_s > MAX_PLANNING_TIME_S:
        raise _fail(f"planning_time must be at most {MAX_PLANNING_TIME_S:g} s, got {problem.planning_time_s:g}")
    for name, value, floor, unit in (("max_translation_step", problem.max_translation_step_m, MIN_TRANSLATION_STEP_M,
                                      "m"),
                                     ("max_rotation_step", problem.max_rotation_step_rad, MIN_ROTATION_STEP_RAD,
                                      "rad")):
        if 0 < value < floor:
            raise _fail(f"{name} must be 0 (default) or at least {floor:g} {unit}, got {value:g}")

    out = PlanningProblem(
        object_points=obj, start=start, waypoints=np.array(cleaned), scene_points=scene, bounds_lo=lo, bounds_hi=hi,
        planning_time_s=float(problem.planning_time_s), max_translation_step_m=float(problem.max_translation_step_m),
        max_rotation_step_rad=float(problem.max_rotation_step_rad),
    )
    return out, dropped

"""ROS ↔ the planner core: node parameters → :class:`PlannerConfig`, ``PlanObjectTrajectory`` request →
:class:`PlanningProblem`, :class:`PlanResult` → response and ``nav_msgs/Path`` (no rclpy; message packages only).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path

from contact_common.conversions import array_to_pose_array, cloud_to_points, pose_array_to_array, to_stamp
from contact_common.errors import ContactError
from contact_planner.core.pipeline import PlannerConfig, PlanResult
from contact_planner.core.timing import MotionLimits
from contact_planner.core.validation import PlanningProblem


def config_from_parameters(p: dict) -> PlannerConfig:
    """The node's parameters → :class:`PlannerConfig` (raises ``ValueError`` for unusable values)."""
    limits = MotionLimits(
        max_linear_velocity=float(p["max_linear_velocity"]),
        max_angular_velocity=float(p["max_angular_velocity"]),
        max_linear_acceleration=float(p["max_linear_acceleration"]),
        max_angular_acceleration=float(p["max_angular_acceleration"]),
    )
    return PlannerConfig(
        margin_m=float(p["margin_m"]),
        default_planning_time_s=float(p["default_planning_time_s"]),
        seed=int(p["seed"]),
        collision_backend=str(p["collision_backend"]),
        n_spheres=int(p["n_spheres"]),
        motion_resolution_fraction=float(p["motion_resolution_fraction"]),
        max_scene_points=int(p["max_scene_points"]),
        allow_empty_scene=bool(p["allow_empty_scene"]),
        repair_max_translation_m=float(p["repair_max_translation_m"]),
        repair_max_rotation_rad=float(p["repair_max_rotation_rad"]),
        simplify=bool(p["simplify"]),
        search_checker=str(p["search_checker"]),
        geodesic_first=bool(p["geodesic_first"]),
        rrt_range_m=float(p["rrt_range_m"]),
        limits=limits,
    )


def problem_from_request(request: Any) -> PlanningProblem:
    """Request message → :class:`PlanningProblem`; the planning frame must be named and the parts' frames agree
    with it (no TF here; a part with an empty frame is taken to be in it), clouds must parse."""
    frame = request.header.frame_id
    if not frame.strip():
        raise ContactError("UNKNOWN_FRAME", "header.frame_id is empty: name the planning frame every pose, bound "
                           "and the obstacle cloud are in (e.g. 'world')")
    for name, header in (("obstacle_cloud", request.obstacle_cloud.header), ("waypoints", request.waypoints.header)):
        if header.frame_id and header.frame_id != frame:
            raise ContactError("UNKNOWN_FRAME", f"{name} is in {header.frame_id!r} but the request plans in "
                               f"{frame!r}; transform it first")
    clouds = []
    for name, cloud in (("object_cloud", request.object_cloud), ("obstacle_cloud", request.obstacle_cloud)):
        try:
            clouds.append(cloud_to_points(cloud, remove_nans=False))  # the core decides what NaN means
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", f"{name} cannot be read: {exc}") from None
    object_points, scene_points = clouds
    s = request.start_pose
    start = np.array([s.position.x, s.position.y, s.position.z,
                      s.orientation.x, s.orientation.y, s.orientation.z, s.orientation.w])
    lo, hi = request.workspace_min, request.workspace_max
    return PlanningProblem(
        object_points=np.asarray(object_points, dtype=np.float64).reshape(-1, 3),
        start=start,
        waypoints=pose_array_to_array(request.waypoints),
        scene_points=np.asarray(scene_points, dtype=np.float64).reshape(-1, 3),
        bounds_lo=np.array([lo.x, lo.y, lo.z]),
        bounds_hi=np.array([hi.x, hi.y, hi.z]),
        planning_time_s=float(request.planning_time),
        max_translation_step_m=float(request.max_translation_step),
        max_rotation_step_rad=float(request.max_rotation_step),
    )


def fill_response(response: Any, result: PlanResult, frame: str, stamp: Any) -> Any:
    """Write a plan into a ``PlanObjectTrajectory`` response (poses in ``frame``, stamped ``stamp``)."""
    response.trajectory = array_to_pose_array(result.poses, frame, stamp)
    response.time_from_start = result.times.tolist()
    response.waypoint_indices = [int(i) for i in result.waypoint_indices]
    response.reached_waypoints = array_to_pose_array(result.reached, frame, stamp)
    response.waypoint_repaired = [bool(b) for b in result.repaired]
    response.planning_time = float(result.planning_time_s)
    return response


def path_message(poses: Any, frame: str, stamp: Any) -> Path:
    """A ``geometry_msgs/PoseArray`` as ``nav_msgs/Path`` (for viewing)."""
    path = Path()
    path.header.frame_id = frame
    path.header.stamp = to_stamp(stamp)
    path.poses = [PoseStamped(header=path.header, pose=p) for p in poses.poses]
    return path

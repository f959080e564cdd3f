"""object_planner_node: sparse object waypoints → dense, collision-free, timed object trajectory (a service).

The object is planned as a rigid body through a scene seen only as points (``contact_planner.core.pipeline``:
OMPL RRT-Connect in SE(3), collision between the object's cloud and the obstacle cloud with a margin, waypoint
repair, OMPL's simplifier, interpolation, re-check, time parameterisation). Each request is answered with the
project's error convention; a bad request never stops the node. The last trajectory is also published, latched,
as ``nav_msgs/Path`` for viewing.
"""

from __future__ import annotations

import threading
import time

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from rclpy.node import Node

from contact_common.conversions import array_to_pose_array, cloud_to_points, pose_array_to_array, to_stamp
from contact_common.errors import ContactError, fill_error, fill_ok
from contact_common.node import Endpoint, NodeInterface, NodeStartError, Param, declare_parameters, main_for
from contact_common.qos import LATCHED
from contact_interfaces.srv import PlanObjectTrajectory
from contact_planner.core.pipeline import ObjectTrajectoryPlanner, PlannerConfig
from contact_planner.core.timing import MotionLimits
from contact_planner.core.validation import PlanningProblem

INTERFACE = NodeInterface(
    package="contact_planner",
    executable="object_planner_node",
    node_name="object_planner",
    summary="object-centric RRT-Connect (OMPL, SE(3)) over point clouds: waypoints -> dense timed trajectory",
    parameters=(
        Param("margin_m", 0.005, "every object point stays at least this far from every obstacle point [m]"),
        Param("default_planning_time_s", 2.0, "budget [s] when a request's planning_time is 0"),
        Param("seed", 1, "seed of OMPL's and the repair's random numbers: equal requests give equal answers"),
        Param("collision_backend", "grid", "grid (sphere tree vs scene cell grid, compiled, exact near obstacles) "
              "or fcl"),
        Param("n_spheres", 64, "size of the sphere set fitted to the object cloud"),
        Param("motion_resolution_fraction", 0.01, "motion-validation resolution as a fraction of the object size"),
        Param("max_scene_points", 300_000, "larger obstacle clouds (after cropping) are voxel-downsampled"),
        Param("allow_empty_scene", False, "accept an empty obstacle cloud (plan in free space)"),
        Param("repair_max_translation_m", 0.1, "farthest an infeasible waypoint may be moved [m]"),
        Param("repair_max_rotation_rad", 0.5, "farthest an infeasible waypoint may be turned [rad]"),
        Param("simplify", True, "run OMPL's path simplifier on searched segments"),
        Param("search_checker", "spheres", "spheres (search on the sphere tree's conservative clearance, exact "
              "only if that fails) or exact"),
        Param("geodesic_first", True, "search first with the orientation on the start-goal geodesic"),
        Param("rrt_range_m", 0.1, "RRT-Connect extension range [m of displacement] (0 = OMPL's default)"),
        Param("max_linear_velocity", 0.25, "time parameterisation: linear speed limit [m/s]"),
        Param("max_angular_velocity", 1.0, "time parameterisation: angular speed limit [rad/s]"),
        Param("max_linear_acceleration", 0.5, "time parameterisation: linear acceleration limit [m/s^2]"),
        Param("max_angular_acceleration", 2.0, "time parameterisation: angular acceleration limit [rad/s^2]"),
    ),
    publications=(
        Endpoint("~/trajectory", "nav_msgs/Path", "the last planned trajectory, for viewing", "latched"),
    ),
    services=(
        Endpoint("plan_object_trajectory", "contact_interfaces/srv/PlanObjectTrajectory",
                 "plan the object through its waypoints", "-"),
    ),
)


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


def problem_from_request(request) -> PlanningProblem:
    """Request message → :class:`PlanningProblem`; frames must agree (no TF here), clouds must parse."""
    frame = request.header.frame_id
    for name, header in (("obstacle_cloud", request.obstacle_cloud.header), ("waypoints", request.waypoints.header)):
        if frame and header.frame_id and header.frame_id != frame:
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


class ObjectPlannerNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        p = {param.name: self.get_parameter(param.name).value for param in INTERFACE.parameters}
        try:
            self.planner = ObjectTrajectoryPlanner(config_from_parameters(p))
        except ValueError as exc:
            raise NodeStartError(str(exc)) from None
        self._lock = threading.Lock()  # one request at a time: the planner keeps per-request state
        self._path_pub = self.create_publisher(Path, INTERFACE.publications[0].name, LATCHED)
        self.create_service(PlanObjectTrajectory, INTERFACE.services[0].name, self._on_request)
        self.requests = 0

    def _on_request(self, request, response):
        self.requests += 1
        t0 = time.perf_counter()
        with self._lock:
            try:
                result = self.planner.plan(problem_from_request(request))
            except ContactError as exc:
                self.get_logger().warning(f"request {self.requests} refused: {exc}")
                response.planning_time = time.perf_counter() - t0
                return fill_error(response, exc)
            except Exception as exc:  # noqa: BLE001 - answered as INTERNAL_ERROR; the node keeps serving
                self.get_logger().error(f"request {self.requests} failed: {type(exc).__name__}: {exc}")
                response.planning_time = time.perf_counter() - t0
                return fill_error(response, exc)
        frame, stamp = request.header.frame_id, request.header.stamp
        response.trajectory = array_to_pose_array(result.poses, frame, stamp)
        response.time_from_start = result.times.tolist()
        response.waypoint_indices = [int(i) for i in result.waypoint_indices]
        response.reached_waypoints = array_to_pose_array(result.reached, frame, stamp)
        response.waypoint_repaired = [bool(b) for b in result.repaired]
        response.planning_time = float(result.planning_time_s)
        self._publish_path(response.trajectory, frame, stamp)
        self.get_logger().info(f"request {self.requests}: {result.message}")
        return fill_ok(response, result.message)

    def _publish_path(self, poses, frame: str, stamp) -> None:
        path = Path()
        path.header.frame_id = frame
        path.header.stamp = to_stamp(stamp)
        path.poses = [PoseStamped(header=path.header, pose=p) for p in poses.poses]
        self._path_pub.publish(path)


main = main_for(ObjectPlannerNode)


if __name__ == "__main__":
    raise SystemExit(main())

"""object_planner_node: sparse object waypoints → dense, collision-free, timed object trajectory (a service).

The object is planned as a rigid body through a scene seen only as points (``contact_planner.core.pipeline``:
OMPL RRT-Connect in SE(3), collision between the object's cloud and the obstacle cloud with a margin, waypoint
repair, OMPL's simplifier, interpolation, re-check, time parameterisation). Each request is answered with the
project's error convention; a bad request never stops the node. The last trajectory is also published, latched,
as ``nav_msgs/Path`` for viewing.
"""

from __future__ import annotations

import threading

from nav_msgs.msg import Path
from rclpy.node import Node

from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    declared_publisher,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_interfaces.srv import PlanObjectTrajectory
from contact_planner.core.pipeline import ObjectTrajectoryPlanner
from contact_planner.messages import config_from_parameters, fill_response, path_message, problem_from_request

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


class ObjectPlannerNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        try:
            self.planner = ObjectTrajectoryPlanner(config_from_parameters(read_parameters(self, INTERFACE)))
        except ValueError as exc:
            raise NodeStartError(str(exc)) from None
        self.requests = 0
        self._path_pub = declared_publisher(self, INTERFACE, "~/trajectory", Path)
        # One request at a time: the planner keeps per-request state.
        serve = guarded_service(self._plan, self.get_logger(), label=lambda: f"request {self.requests}",
                                lock=threading.Lock(), log_refusals=True, elapsed_field="planning_time")
        self.create_service(PlanObjectTrajectory, INTERFACE.service("plan_object_trajectory").name, serve)

    def _plan(self, request, response) -> str:
        self.requests += 1
        result = self.planner.plan(problem_from_request(request))
        frame, stamp = request.header.frame_id, request.header.stamp
        fill_response(response, result, frame, stamp)
        self._path_pub.publish(path_message(response.trajectory, frame, stamp))
        self.get_logger().info(f"request {self.requests}: {result.message}")
        return result.message


main = main_for(ObjectPlannerNode)


if __name__ == "__main__":
    raise SystemExit(main())

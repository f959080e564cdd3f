"""grasp_executor_node: the ``execute_grasp`` action — a refined grasp and an object trajectory become the arm and
hand trajectories of ``hand_controller.core.arm.execution``, run phase by phase on the drivers' actions.

Start state: the latest ``joint_states``; scene: the goal's ``scene_cloud``, else the ``scene_cloud`` topic (no object).
A phase sends the arm and hand trajectories together (times shifted by ``start_delay_s``), waits for both;
``dry_run`` returns them unsent. Position-controlled drivers: grasp torques go only with ``send_efforts``."""

from __future__ import annotations

import time
from typing import Any

from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient, ActionServer
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2

from contact_common.conversions import cloud_to_points
from contact_common.errors import ContactError, fill_error, fill_ok
from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    declared_subscription,
    main_for,
    read_parameters,
)
from contact_interfaces.action import ExecuteGrasp
from hand_controller.core.arm.execution import ExecutionConfig, GraspExecutionPlanner
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.messages import (
    execution_request_from_goal,
    fill_execution_result,
    follow_joint_trajectory_goal,
)

INTERFACE = NodeInterface(
    package="hand_controller",
    executable="grasp_executor_node",
    node_name="grasp_executor",
    summary="execute_grasp: a refined grasp + an object trajectory → arm/hand trajectories, run on the drivers",
    parameters=(
        Param("robot", "flexiv_leap", "robot of config/robots the drivers serve; a goal's robot must be it or empty"),
        Param("drivers_namespace", "", "prefix of the drivers' <controller>/follow_joint_trajectory; empty: ours"),
        Param("velocity_scale", 0.5, "fraction of the URDF joint velocity limits the trajectories use"),
        Param("arm_acceleration", 2.0, "arm joint acceleration limit [rad/s^2] (URDFs give none)"),
        Param("seed", 0, "seed of the IK's random restarts"),
        Param("start_delay_s", 0.05, "every phase's times are shifted by this much [s]"),
        Param("send_efforts", False, "send the grasp torques as efforts (the position-controlled drivers refuse)"),
        Param("preshape_fraction", 0.0, "approach/release hand posture: open + fraction (grasp - open); 0 = open"),
        Param("squeeze_rad", 0.0, "close target beyond the refined joints towards the object [rad]"),
        Param("torque_squeeze_rad", 0.0, "goals with joint_torques: close target this far along the torques [rad]"),
    ),
    subscriptions=(
        Endpoint("joint_states", "sensor_msgs/JointState", "the drivers' joints: the start state"),
        Endpoint("scene_cloud", "sensor_msgs/PointCloud2", "scene without the object, base frame", "sensor_data"),
    ),
    clients=(Endpoint("<controller>/follow_joint_trajectory", "control_msgs/action/FollowJointTrajectory",
                      "the drivers: the arm's and the hand's group", "-"),),
    actions=(Endpoint("execute_grasp", "contact_interfaces/action/ExecuteGrasp",
                      "plan and (unless dry_run) run a grasp; feedback per phase", "-"),),
    extra_usage=__doc__.split("\n\n", 1)[1] if __doc__ else "",
)


class GraspExecutorNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.p = read_parameters(self, INTERFACE)
        self.config = ExecutionConfig(**{k: float(self.p[k]) for k in (
            "velocity_scale", "arm_acceleration", "preshape_fraction", "squeeze_rad", "torque_squeeze_rad")})
        self.planners: dict[str, GraspExecutionPlanner] = {}
        try:
            self.planner("")  # the robot loads (and fails) at start, not at the first goal
        except (KeyError, FileNotFoundError, ValueError, ContactError) as exc:
            raise NodeStartError(f"robot {self.p['robot']!r}: {exc}") from None
        self.state, self.scene = {}, None
        robot, prefix = self.planners[""].kin.robot, str(self.p["drivers_namespace"]).rstrip("/")
        topic = "{}/follow_joint_trajectory" if not prefix else prefix + "/{}/follow_joint_trajectory"
        self.fjt_clients = {c: ActionClient(self, FollowJointTrajectory, topic.format(c))
                            for c in (*robot.end_effectors, *robot.fingertips)}
        declared_subscription(self, INTERFACE, "joint_states", JointState,
                              lambda msg: self.state.update(zip(msg.name, msg.position, strict=False)))
        declared_subscription(self, INTERFACE, "scene_cloud", PointCloud2, self._on_scene)
        self.server = ActionServer(self, ExecuteGrasp, "execute_grasp", execute_callback=self._execute,  # results
                                   result_timeout=60)  # kept 60 s, not 900 s: 2000 goals had grown the node 79 MiB

    def planner(self, arm: str) -> GraspExecutionPlanner:
        if arm not in self.planners:
            self.planners[arm] = GraspExecutionPlanner(ArmKinematics(str(self.p["robot"]), arm), self.config)
        return self.planners[arm]

    def _on_scene(self, msg: PointCloud2) -> None:
        try:
            self.scene = cloud_to_points(msg)
        except ValueError as exc:
            self.get_logger().warning(f"scene_cloud ignored: {exc}")

    async def _execute(self, handle: Any) -> Any:
        result = ExecuteGrasp.Result()
        try:
            request = execution_request_from_goal(handle.request)
            if request.robot and request.robot != self.p["robot"]:
                raise ContactError("INVALID_INPUT", f"this executor drives {self.p['robot']}, not {request.robot!r}")
            planner = self.planner(request.arm)
            if not request.dry_run and not self.state:
                raise ContactError("EXECUTION_FAILED", "no joint_states from the drivers yet")
            plan = planner.plan(request, dict(self.state), self.scene, seed=int(self.p["seed"]))  # goal's clouds first
            fill_execution_result(result, plan, request.frame_id)
            if not request.dry_run:
                t0 = time.monotonic()
                for phase in plan.phases:
                    handle.publish_feedback(ExecuteGrasp.Feedback(phase=phase.name, progress=0.0))
                    await self._run_phase(phase)
                    handle.publish_feedback(ExecuteGrasp.Feedback(phase=phase.name, progress=1.0))
                result.execution_time = time.monotonic() - t0
            fill_ok(result, "; ".join(plan.notes))
        except Exception as exc:  # noqa: BLE001 - every failure is the goal's answer; the node keeps serving
            fill_error(result, exc)
            result.execution_time = 0.0
        (handle.succeed if result.success else handle.abort)()
        return result

    async def _run_phase(self, phase: Any) -> None:
        sent = []
        for traj in (t for t in (phase.arm, phase.hand) if t is not None):
            client = self.fjt_clients[traj.controller]
            if not client.server_is_ready():
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: no driver serves {traj.controller}")
            goal = follow_joint_trajectory_goal(phase, traj, time_offset_s=float(self.p["start_delay_s"]),
                                                with_efforts=bool(self.p["send_efforts"]))
            sent.append((traj.controller, client.send_goal_async(goal)))
        for controller, future in sent:
            goal_handle = await future
            if not goal_handle.accepted:
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: the {controller} driver rejected the goal")
            answer = (await goal_handle.get_result_async()).result
            if answer.error_code != FollowJointTrajectory.Result.SUCCESSFUL:
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: {controller} failed ({answer.error_code}): "
                                   f"{answer.error_string}")


main = main_for(GraspExecutorNode)
if __name__ == "__main__":  # python -m hand_controller.nodes.grasp_executor
    raise SystemExit(main())

"""grasp_executor_node: the ``execute_grasp`` action — a refined grasp and an object trajectory become the arm and
hand trajectories of ``hand_controller.core.arm.execution``, run phase by phase on the drivers' actions (the rest:
``grasp_executor_interface.USAGE``)."""

from __future__ import annotations

import time
from typing import Any

from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionClient, ActionServer, CancelResponse
from rclpy.node import Node
from sensor_msgs.msg import JointState, PointCloud2

from contact_common.conversions import cloud_to_points
from contact_common.errors import ContactError, fill_error, fill_ok
from contact_common.node import NodeStartError, declare_parameters, declared_subscription, main_for, read_parameters
from contact_interfaces.action import ExecuteGrasp
from hand_controller.core.arm.execution import ExecutionConfig, GraspExecutionPlanner
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.messages import (
    driver_trajectories,
    execution_request_from_goal,
    fill_execution_result,
    follow_joint_trajectory_goal,
)
from hand_controller.nodes.grasp_executor_interface import INTERFACE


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
        self._driver_goals: list[Any] = []  # the running phase's driver goal handles (cancelled with the goal)
        # Results kept 60 s, not 900 s: 2000 goals had grown the node 79 MiB.
        self.server = ActionServer(self, ExecuteGrasp, "execute_grasp", execute_callback=self._execute,
                                   cancel_callback=self._on_cancel, result_timeout=60)

    def planner(self, arm: str) -> GraspExecutionPlanner:
        if arm not in self.planners:
            self.planners[arm] = GraspExecutionPlanner(ArmKinematics(str(self.p["robot"]), arm), self.config)
        return self.planners[arm]

    def _on_scene(self, msg: PointCloud2) -> None:
        try:
            self.scene = cloud_to_points(msg)
        except ValueError as exc:
            self.get_logger().warning(f"scene_cloud ignored: {exc}")

    def _on_cancel(self, _handle: Any) -> CancelResponse:
        for goal_handle in list(self._driver_goals):  # the drivers stop and hold; the phase then ends
            goal_handle.cancel_goal_async()
        return CancelResponse.ACCEPT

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
                    if handle.is_cancel_requested:
                        raise ContactError("EXECUTION_FAILED", f"canceled before {phase.name}")
                    handle.publish_feedback(ExecuteGrasp.Feedback(phase=phase.name, progress=0.0))
                    await self._run_phase(phase, handle)
                    handle.publish_feedback(ExecuteGrasp.Feedback(phase=phase.name, progress=1.0))
                result.execution_time = time.monotonic() - t0
            fill_ok(result, "; ".join(plan.notes))
        except Exception as exc:  # noqa: BLE001 - every failure is the goal's answer; the node keeps serving
            fill_error(result, exc)
            result.execution_time = 0.0
        finally:
            self._driver_goals = []
        if handle.is_cancel_requested and not result.success:
            handle.canceled()
        else:
            (handle.succeed if result.success else handle.abort)()
        return result

    async def _run_phase(self, phase: Any, handle: Any) -> None:
        sent = []
        for traj in driver_trajectories(phase):
            client = self.fjt_clients[traj.controller]
            if not client.server_is_ready():
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: no driver serves {traj.controller}")
            goal = follow_joint_trajectory_goal(phase, traj, time_offset_s=float(self.p["start_delay_s"]),
                                                with_efforts=bool(self.p["send_efforts"]))
            sent.append((traj.controller, client.send_goal_async(goal)))
        handles = []
        for controller, future in sent:
            goal_handle = await future
            if not goal_handle.accepted:
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: the {controller} driver rejected the goal")
            handles.append((controller, goal_handle))
        self._driver_goals = [h for _, h in handles]
        if handle.is_cancel_requested:  # cancelled while the goals were on their way: _on_cancel saw none of them
            self._on_cancel(handle)
        for controller, goal_handle in handles:
            answer = (await goal_handle.get_result_async()).result
            if answer.error_code != FollowJointTrajectory.Result.SUCCESSFUL:
                raise ContactError("EXECUTION_FAILED", f"{phase.name}: {controller} failed ({answer.error_code}): "
                                   f"{answer.error_string}")


main = main_for(GraspExecutorNode)
if __name__ == "__main__":  # python -m hand_controller.nodes.grasp_executor
    raise SystemExit(main())

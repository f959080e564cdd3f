"""ROS ↔ hand_controller's cores (no rclpy; message packages only).

- ``contact_interfaces/action/ExecuteGrasp`` goal → :class:`~hand_controller.core.arm.execution.GraspExecutionRequest`
  (:func:`execution_request_from_goal`), :class:`~hand_controller.core.arm.execution.ExecutionPlan` → the result's
  ``phases`` / ``arm_trajectories`` / ``hand_trajectories`` (:func:`fill_execution_result`).
- :class:`~hand_controller.core.arm.execution.JointTrajectoryData` ↔ ``trajectory_msgs/JointTrajectory``
  (:func:`joint_trajectory_message`, :func:`joint_trajectory_from_message`): names, positions, velocities,
  efforts and ``time_from_start`` point by point.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from contact_common.conversions import pose_array_to_array
from contact_common.errors import ContactError
from hand_controller.core.arm.execution import ExecutionPlan, GraspExecutionRequest, JointTrajectoryData


def pose_message_to_array(pose: Any) -> np.ndarray:
    """``geometry_msgs/Pose`` → ``[x, y, z, qx, qy, qz, qw]`` as given (the core checks the quaternion)."""
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)


def execution_request_from_goal(goal: Any) -> GraspExecutionRequest:
    """``ExecuteGrasp`` goal → core request. Frames must agree (no TF here)."""
    frame = goal.header.frame_id
    traj_frame = goal.object_trajectory.header.frame_id
    if frame and traj_frame and traj_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"object_trajectory is in {traj_frame!r} but the goal is in {frame!r}; "
                           "transform it first")
    names = [str(n) for n in goal.hand_joints.name]
    positions = [float(v) for v in goal.hand_joints.position]
    if len(names) != len(positions):
        raise ContactError("INVALID_INPUT", f"hand_joints has {len(names)} names and {len(positions)} positions")
    if len(set(names)) != len(names):
        raise ContactError("INVALID_INPUT", "hand_joints names a joint more than once")
    poses = pose_array_to_array(goal.object_trajectory) if goal.object_trajectory.poses else np.zeros((0, 7))
    return GraspExecutionRequest(
        robot=str(goal.robot),
        arm=str(goal.arm),
        palm_pose=pose_message_to_array(goal.palm_pose),
        hand_joints=dict(zip(names, positions, strict=True)),
        joint_torques=np.asarray(list(goal.joint_torques), dtype=float),
        object_start_pose=pose_message_to_array(goal.object_start_pose),
        object_trajectory=np.asarray(poses, dtype=float).reshape(-1, 7),
        time_from_start=np.asarray(list(goal.time_from_start), dtype=float),
        approach_distance_m=float(goal.approach_distance),
        retreat_distance_m=float(goal.retreat_distance),
        dry_run=bool(goal.dry_run),
        frame_id=str(frame),
    )


def seconds_to_duration(t: float) -> Duration:
    sec = math.floor(t)
    nanosec = round((t - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Duration(sec=int(sec), nanosec=nanosec)


def joint_trajectory_message(traj: JointTrajectoryData | None, frame_id: str = "", *, time_offset_s: float = 0.0,
                             with_efforts: bool = True) -> JointTrajectory:
    """Core trajectory → ``trajectory_msgs/JointTrajectory`` (header stamp 0 = start on receipt; None → empty);
    ``time_offset_s`` is added to every point's time, ``with_efforts=False`` leaves the efforts out."""
    msg = JointTrajectory()
    msg.header.frame_id = frame_id
    if traj is None:
        return msg
    msg.joint_names = list(traj.joint_names)
    for i in range(len(traj.times)):
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in traj.positions[i]]
        point.velocities = [float(v) for v in traj.velocities[i]]
        if with_efforts and traj.efforts is not None and not np.isnan(traj.efforts[i]).all():
            point.effort = [float(v) for v in traj.efforts[i]]
        point.time_from_start = seconds_to_duration(float(traj.times[i]) + time_offset_s)
        msg.points.append(point)
    return msg


def joint_trajectory_from_message(msg: JointTrajectory, controller: str = "") -> JointTrajectoryData:
    """``trajectory_msgs/JointTrajectory`` → core trajectory (a point without velocities gets zeros)."""
    names = tuple(msg.joint_names)
    n = len(names)
    times = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in msg.points])
    positions = np.array([list(p.positions) for p in msg.points], dtype=float).reshape(-1, n)
    velocities = np.array([list(p.velocities) if len(p.velocities) else [0.0] * n for p in msg.points],
                          dtype=float).reshape(-1, n)
    efforts = None
    if any(len(p.effort) for p in msg.points):
        efforts = np.array([list(p.effort) if len(p.effort) else [math.nan] * n for p in msg.points], dtype=float)
    return JointTrajectoryData(controller, names, times, positions, velocities, efforts)


def fill_execution_result(result: Any, plan: ExecutionPlan, frame_id: str = "") -> Any:
    """Write a plan's phases into an ``ExecuteGrasp`` result (success fields are the caller's)."""
    result.phases = plan.phase_names
    result.arm_trajectories = [joint_trajectory_message(p.arm, frame_id) for p in plan.phases]
    result.hand_trajectories = [joint_trajectory_message(p.hand, frame_id) for p in plan.phases]
    return result

"""ROS ↔ hand_controller's cores (no rclpy; message packages only).

- ``contact_interfaces/srv/RefineGrasp`` request → :class:`~hand_controller.core.grasp.api.GraspRequest`
  (:func:`grasp_request_from_message`; the proposal's contacts, heat and wrench unless explicit ones are given),
  :class:`~hand_controller.core.grasp.api.GraspResult` → the response (:func:`fill_grasp_response`).

- ``contact_interfaces/action/ExecuteGrasp`` goal → :class:`~hand_controller.core.arm.execution.GraspExecutionRequest`
  (:func:`execution_request_from_goal`), :class:`~hand_controller.core.arm.execution.ExecutionPlan` → the result's
  ``phases`` / ``arm_trajectories`` / ``hand_trajectories`` (:func:`fill_execution_result`).
- :class:`~hand_controller.core.arm.execution.JointTrajectoryData` ↔ ``trajectory_msgs/JointTrajectory``
  (:func:`joint_trajectory_message`, :func:`joint_trajectory_from_message`): names, positions, velocities,
  efforts and ``time_from_start`` point by point.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from contact_common.conversions import (
    array_to_point_msgs,
    array_to_vector3_msgs,
    cloud_to_points,
    cloud_xyz_normals,
    from_sequence,
    matrix_to_pose,
    point_msgs_to_array,
    pose_array_to_array,
    vector3_msgs_to_array,
    wrench_to_array,
)
from contact_common.errors import ContactError
from hand_controller.core.arm.execution import (
    GRASPING_PHASES,
    ExecutionPlan,
    GraspExecutionRequest,
    JointTrajectoryData,
    Phase,
)
from hand_controller.core.grasp.api import GraspRequest, GraspResult


def pose_message_to_array(pose: Any) -> np.ndarray:
    """``geometry_msgs/Pose`` → ``[x, y, z, qx, qy, qz, qw]`` as given (the core checks the quaternion)."""
    p, o = pose.position, pose.orientation
    return np.array([p.x, p.y, p.z, o.x, o.y, o.z, o.w], dtype=float)


def execution_request_from_goal(goal: Any) -> GraspExecutionRequest:
    """``ExecuteGrasp`` goal → core request. Frames must agree (no TF here)."""
    frame = goal.header.frame_id
    if not frame.strip():
        raise ContactError("UNKNOWN_FRAME", "header.frame_id is empty: name the frame of palm_pose and "
                           "object_trajectory (the robot's base frame)")
    traj_frame = goal.object_trajectory.header.frame_id
    if traj_frame and traj_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"object_trajectory is in {traj_frame!r} but the goal is in {frame!r}; "
                           "transform it first")
    names = [str(n) for n in goal.hand_joints.name]
    positions = [float(v) for v in goal.hand_joints.position]
    if len(names) != len(positions):
        raise ContactError("INVALID_INPUT", f"hand_joints has {len(names)} names and {len(positions)} positions")
    if len(set(names)) != len(names):
        raise ContactError("INVALID_INPUT", "hand_joints names a joint more than once")
    poses = pose_array_to_array(goal.object_trajectory) if goal.object_trajectory.poses else np.zeros((0, 7))
    clouds = {}
    for name in ("object_cloud", "scene_cloud"):
        cloud = getattr(goal, name)
        if not cloud.width * cloud.height:
            clouds[name] = None
            continue
        if frame and cloud.header.frame_id and cloud.header.frame_id != frame:
            raise ContactError("UNKNOWN_FRAME", f"{name} is in {cloud.header.frame_id!r} but the goal is in "
                               f"{frame!r}; transform it first")
        try:
            clouds[name] = cloud_to_points(cloud).astype(np.float64)
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", f"{name}: {exc}") from None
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
        hold=bool(goal.hold),
        frame_id=str(frame),
        object_points=clouds["object_cloud"],
        scene_points=clouds["scene_cloud"],
    )


def seconds_to_duration(t: float) -> Duration:
    sec = math.floor(t)
    nanosec = round((t - sec) * 1e9)
    if nanosec >= 1_000_000_000:
        sec, nanosec = sec + 1, nanosec - 1_000_000_000
    return Duration(sec=int(sec), nanosec=nanosec)


ARM_GOAL_TOLERANCE_RAD = 0.02  # goal position tolerance of the arm in pre_grasp, approach, release, retreat


def driver_trajectories(phase: Phase) -> list[JointTrajectoryData]:
    """The trajectories of a phase that go to the drivers: the arm's and the hand's, except a hand that only holds
    its grasp in a grasping phase (follow: one constant target, where the close phase ended). The hand's driver
    keeps the close goal's last target; a new goal to the same target would fail its start check wherever the
    object stopped a finger short of it (the mean velocity from where the finger is to the first point within the
    start delay is over the joint's limit), and the hand would let go."""
    hand = phase.hand
    if hand is None or (phase.name == "follow" and bool(np.all(np.ptp(hand.positions, axis=0) < 1e-9))):
        return [phase.arm]
    return [phase.arm, hand]


def follow_joint_trajectory_goal(phase: Phase, traj: JointTrajectoryData, *, time_offset_s: float = 0.0,
                                 with_efforts: bool = True) -> Any:
    """The ``FollowJointTrajectory`` goal of one controller's trajectory in a phase (the trajectory as
    :func:`joint_trajectory_message` makes it): the hand's goal in the
    grasping phases (``GRASPING_PHASES``) erases the goal position and stopped-velocity tolerances (-1) of its
    joints, since fingers pressing on the object stop short of their targets and keep trembling; the arm's goal in
    the other phases has a position tolerance of ``ARM_GOAL_TOLERANCE_RAD`` per joint."""
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance

    trajectory = joint_trajectory_message(traj, time_offset_s=time_offset_s, with_efforts=with_efforts)
    goal = FollowJointTrajectory.Goal(trajectory=trajectory)
    if phase.name in GRASPING_PHASES and phase.hand is not None and traj is phase.hand:
        goal.goal_tolerance = [JointTolerance(name=n, position=-1.0, velocity=-1.0) for n in traj.joint_names]
    elif phase.name not in GRASPING_PHASES and traj is phase.arm:
        # A free-space arm motion that stops short (blocked by an obstacle) fails where it happened, not as an
        # unreachable start of the next phase.
        goal.goal_tolerance = [JointTolerance(name=n, position=ARM_GOAL_TOLERANCE_RAD) for n in traj.joint_names]
    return goal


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


# ------------------------------------------------------------------------------------------- refine_grasp


def grasp_request_from_message(request: Any, defaults: Mapping[str, Any]) -> GraspRequest:
    """``RefineGrasp`` request → core request (everything in ``header.frame_id``). ``defaults``: the node's
    ``friction``, ``max_iterations``, ``seed`` for the request's unset (0 / negative) fields."""
    frame = request.header.frame_id
    if not frame:
        raise ContactError("UNKNOWN_FRAME", "header.frame_id is empty: name the frame of the cloud and contacts")
    cloud_frame = request.object_cloud.header.frame_id
    if cloud_frame and cloud_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"object_cloud is in {cloud_frame!r} but the request is in {frame!r}")
    try:
        points, normals = cloud_xyz_normals(request.object_cloud, remove_nans=False)
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"object_cloud: {exc}") from None
    scene_frame = request.scene_cloud.header.frame_id
    if scene_frame and scene_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"scene_cloud is in {scene_frame!r} but the request is in {frame!r}")
    try:
        scene = cloud_to_points(request.scene_cloud) if request.scene_cloud.width * request.scene_cloud.height else None
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"scene_cloud: {exc}") from None
    proposal = request.proposal
    explicit = len(request.contact_points) > 0
    contacts = point_msgs_to_array(request.contact_points if explicit else proposal.contact_points)
    forces_msgs = request.contact_forces if explicit else proposal.contact_forces
    forces = vector3_msgs_to_array(forces_msgs) if len(forces_msgs) else None
    if forces is not None and len(forces) != len(contacts):
        raise ContactError("INVALID_CONTACTS", f"{len(forces)} contact forces for {len(contacts)} contacts")
    wrench = wrench_to_array(request.target_wrench)
    if not np.any(wrench):
        wrench = wrench_to_array(proposal.target_wrench)
    heat = from_sequence(proposal.contact, np.float64) if not explicit and len(proposal.contact) else None
    friction = float(request.friction) if request.friction != 0 else float(defaults["friction"])
    return GraspRequest(
        points=points, normals=normals, hand=str(request.hand), contact_points=contacts,
        target_wrench=wrench if np.any(wrench) else None, contact_forces=forces, heat=heat, friction=friction,
        method=str(request.method) or "wbr",
        max_iterations=int(request.max_iterations) or int(defaults["max_iterations"]),
        seed=int(request.seed) if request.seed >= 0 else int(defaults["seed"]),
        length_scale=float(proposal.object_scale) if not explicit and proposal.object_scale > 0 else None,
        scene_points=None if scene is None else scene.astype(np.float64),
    )


def fill_grasp_response(response: Any, result: GraspResult) -> Any:
    """Core result → ``RefineGrasp`` response fields (success and the error fields are the caller's)."""
    # The palm link, not the hand URDF's root frame: the robots' hand root link, what ExecuteGrasp.palm_pose wants.
    response.palm_pose = matrix_to_pose(result.palm_link_pose)
    response.hand_joints.name = list(result.joint_names)
    response.hand_joints.position = [float(v) for v in result.joint_positions]
    response.fingertip_points = array_to_point_msgs(result.fingertip_points)
    response.fingertip_forces = array_to_vector3_msgs(result.fingertip_forces)
    response.fingers = list(result.fingers)
    response.joint_torques = [float(v) for v in result.joint_torques]
    response.wrench_residual = float(result.wrench_residual)
    response.max_penetration = float(result.max_penetration)
    response.iterations = int(result.iterations)
    response.solve_time = float(result.solve_time)
    return response


def grasp_summary(result: GraspResult) -> str:
    return (f"{result.method}: {result.status}, fingers {', '.join(result.fingers)}, residual "
            f"{result.wrench_residual:.3f}, penetration {result.max_penetration * 1e3:.1f} mm, "
            f"{result.iterations} iterations, {result.solve_time * 1e3:.0f} ms")

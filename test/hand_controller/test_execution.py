"""Grasp execution plans (hand_controller.core.arm.execution) and their ExecuteGrasp / JointTrajectory mapping
(hand_controller.messages): phases continuous and at rest at their ends, within the velocity limits, accepted by
validate_trajectory, the grasp held relative to the object along the follow phase, errors with their codes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import Pose

from contact_common.conversions import array_to_pose_array
from contact_common.errors import ContactError, error_code
from contact_interfaces.action import ExecuteGrasp
from hand_controller.core.arm.execution import (
    PHASES,
    ExecutionConfig,
    GraspExecutionPlanner,
    GraspExecutionRequest,
    matrix_to_pose,
    pose_to_matrix,
    time_parameterise,
)
from hand_controller.core.arm.ik import ArmKinematics
from hand_controller.core.trajectory import validate_trajectory
from hand_controller.messages import (
    driver_trajectories,
    execution_request_from_goal,
    fill_execution_result,
    joint_trajectory_from_message,
    joint_trajectory_message,
)

GRASP_ARM = {"flexiv_leap": [0.0, -0.6, 0.0, 1.6, 0.0, 0.8, 0.0],
             "movo": [-1.071, 1.039, -2.171, -1.8, 0.301, 1.0, 0.585]}


def scenario(kin: ArmKinematics, arm_q, *, lift=0.1, shift=0.05, n=21, duration=2.0, torques=False):
    """A grasp at the palm pose of ``arm_q``, the object 6-8 cm in front of the palm, lifted and shifted."""
    q = kin.configuration({}, arm_q)
    palm = kin.palm_pose(q)
    obj0 = palm.copy()
    obj0[:3, 3] += palm[:3, :3] @ np.array([0.05, -0.03, -0.06])
    poses = []
    for k in range(n):
        t = obj0.copy()
        t[2, 3] += lift * k / (n - 1)
        t[0, 3] += shift * k / (n - 1)
        poses.append(matrix_to_pose(t))
    hand = {name: 0.3 for name in kin.hand_joint_names}
    tau = np.full(len(hand), 0.1) if torques else np.array([])
    return GraspExecutionRequest(kin.robot.name, kin.arm_group, matrix_to_pose(palm), hand, tau, matrix_to_pose(obj0),
                                 np.array(poses), np.linspace(0.0, duration, n))


@pytest.fixture(scope="module", params=[("flexiv_leap", ""), ("movo", "right")], ids=["rizon", "movo-right"])
def planner(request) -> GraspExecutionPlanner:
    robot, arm = request.param
    return GraspExecutionPlanner(ArmKinematics(robot, arm))


@pytest.fixture(scope="module")
def rizon() -> GraspExecutionPlanner:
    return GraspExecutionPlanner(ArmKinematics("flexiv_leap"))


def start_state(planner: GraspExecutionPlanner) -> dict[str, float]:
    return {n: 0.0 for n in planner.kin.joint_names} if planner.kin.robot.name == "flexiv_leap" else {}


def test_phases_continuous_within_limits_and_valid(planner):
    kin = planner.kin
    request = scenario(kin, GRASP_ARM[kin.robot.name], torques=True)
    state = start_state(planner)
    plan = planner.plan(request, state)
    assert plan.phase_names == list(PHASES)
    q0 = kin.configuration(state)
    np.testing.assert_allclose(plan.phases[0].arm.positions[0], kin.arm_positions(q0), atol=1e-12)
    limits = kin.robot.limits
    scale = planner.config.velocity_scale
    for prev, phase in zip([None, *plan.phases[:-1]], plan.phases, strict=True):
        for side in ("arm", "hand"):
            traj = getattr(phase, side)
            vmax = np.array([limits[n].velocity for n in traj.joint_names])
            assert np.all(np.abs(traj.velocities) <= vmax * scale + 1e-9), (phase.name, side)
            np.testing.assert_array_equal(traj.velocities[0], 0.0)
            np.testing.assert_array_equal(traj.velocities[-1], 0.0)
            assert traj.times[0] == 0.0 and np.all(np.diff(traj.times) > 0)
            start = dict(zip(traj.joint_names, traj.positions[0], strict=True))
            validate_trajectory(traj.joint_names, traj.points(), limits, kin.robot.groups[traj.controller], start)
            if prev is not None:
                np.testing.assert_allclose(traj.positions[0], getattr(prev, side).positions[-1], atol=1e-12,
                                           err_msg=f"{phase.name} {side} does not start where {prev.name} ended")
        assert phase.arm.duration_s == pytest.approx(phase.hand.duration_s), phase.name
    close = plan.phase("close").hand
    np.testing.assert_allclose(close.positions[-1], 0.3)
    np.testing.assert_allclose(close.efforts[-1], 0.1)
    assert np.isnan(close.efforts[0]).all()
    np.testing.assert_allclose(plan.phase("follow").hand.efforts, 0.1)
    np.testing.assert_allclose(plan.phase("release").hand.positions[-1], planner.open_hand)


def test_grasp_held_relative_to_the_object_along_follow(planner):
    kin = planner.kin
    request = scenario(kin, GRASP_ARM[kin.robot.name])
    plan = planner.plan(request, start_state(planner))
    follow = plan.phase("follow").arm
    rel = np.linalg.inv(pose_to_matrix(request.object_start_pose)) @ pose_to_matrix(request.palm_pose)
    assert len(follow.waypoint_indices) == len(request.object_trajectory)
    for pose, index in zip(request.object_trajectory, follow.waypoint_indices, strict=True):
        want = pose_to_matrix(pose) @ rel
        got = kin.palm_pose(kin.configuration({}, follow.positions[index]))
        assert np.linalg.norm(got[:3, 3] - want[:3, 3]) <= 2e-3
        cos = (np.trace(got[:3, :3].T @ want[:3, :3]) - 1) / 2
        assert math.acos(min(1.0, cos)) <= math.radians(1.0)
    assert follow.duration_s >= request.time_from_start[-1] - 1e-9  # never faster than the planned object motion
    # approach: the palm ends at the grasp pose, starts approach distance back along the approach direction
    approach = plan.phase("approach").arm
    end = kin.palm_pose(kin.configuration({}, approach.positions[-1]))
    start = kin.palm_pose(kin.configuration({}, approach.positions[0]))
    palm = pose_to_matrix(request.palm_pose)
    assert np.linalg.norm(end[:3, 3] - palm[:3, 3]) <= 2e-3
    expected = palm[:3, 3] - planner.config.default_approach_distance_m * (palm[:3, :3] @ plan.approach_direction)
    assert np.linalg.norm(start[:3, 3] - expected) <= 2e-3


def test_empty_object_trajectory_lifts(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    request = GraspExecutionRequest(**{**request.__dict__, "object_trajectory": np.zeros((0, 7)),
                                       "time_from_start": np.zeros(0)})
    plan = rizon.plan(request, start_state(rizon))
    follow = plan.phase("follow").arm
    a = rizon.kin.palm_pose(rizon.kin.configuration({}, follow.positions[0]))
    b = rizon.kin.palm_pose(rizon.kin.configuration({}, follow.positions[-1]))
    np.testing.assert_allclose(b[:3, 3] - a[:3, 3], [0.0, 0.0, rizon.config.lift_height_m], atol=2e-3)


def test_hold_ends_with_the_object_in_the_hand(rizon):
    """A pick-up (``hold``): the plan ends with follow, the hand still closed on the object with its efforts; the
    goal field maps to it."""
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"], torques=True)
    held = rizon.plan(GraspExecutionRequest(**{**request.__dict__, "hold": True}), start_state(rizon))
    assert held.phase_names == ["pre_grasp", "approach", "close", "follow"]
    full = rizon.plan(request, start_state(rizon))
    np.testing.assert_allclose(held.phase("follow").arm.positions, full.phase("follow").arm.positions)
    np.testing.assert_allclose(held.phases[-1].hand.positions[-1], full.phase("close").hand.positions[-1])
    np.testing.assert_allclose(held.phases[-1].hand.efforts[-1], 0.1)
    goals = [ExecuteGrasp.Goal(hold=hold) for hold in (True, False)]
    for goal in goals:
        goal.header.frame_id = "base_link"
    assert [execution_request_from_goal(goal).hold for goal in goals] == [True, False]


def test_the_hand_holding_its_grasp_gets_no_new_driver_goal(rizon):
    """follow: only the arm's trajectory goes to the drivers (the hand keeps the close goal's target; a new goal
    there fails the start check of a finger the object stopped short); every other phase sends both."""
    plan = rizon.plan(scenario(rizon.kin, GRASP_ARM["flexiv_leap"], torques=True), start_state(rizon))
    sent = {phase.name: [t.controller for t in driver_trajectories(phase)] for phase in plan.phases}
    assert sent.pop("follow") == ["arm_controller"]
    assert all(v == ["arm_controller", "hand_controller"] for v in sent.values()), sent
    np.testing.assert_allclose(plan.phase("follow").hand.positions, plan.phase("close").hand.positions[-1:]
                               .repeat(len(plan.phase("follow").hand.positions), axis=0))


def test_unfollowable_path_names_the_waypoint(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"], shift=3.0, n=301, duration=10.0)
    with pytest.raises(ContactError) as err:
        rizon.plan(request, start_state(rizon))
    assert err.value.code == error_code("TRAJECTORY_INFEASIBLE")
    assert "follow: waypoint" in err.value.message
    index = int(err.value.message.split("follow: waypoint ")[1].split(":")[0])
    assert 0 < index < 301


def test_unreachable_grasp_and_bad_input(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    far = request.palm_pose.copy()
    far[:3] += [3.0, 0.0, 0.0]
    with pytest.raises(ContactError) as err:
        rizon.plan(GraspExecutionRequest(**{**request.__dict__, "palm_pose": far}), start_state(rizon))
    assert err.value.code == error_code("ARM_UNREACHABLE")
    bad = [
        {"hand_joints": {n: 0.3 for n in rizon.kin.hand_joint_names[1:]}},
        {"hand_joints": {**request.hand_joints, "bogus": 0.0}},
        {"hand_joints": {**request.hand_joints, "0": 99.0}},
        {"joint_torques": np.ones(3)},
        {"joint_torques": np.full(16, 1e4)},
        {"joint_torques": np.full(16, np.nan)},
        {"palm_pose": np.r_[request.palm_pose[:3], 0.0, 0.0, 0.0, 2.0]},
        {"object_start_pose": np.full(7, np.nan)},
        {"time_from_start": np.zeros(2)},
        {"approach_distance_m": -0.1},
        {"approach_distance_m": 1e300},  # overflowed the Cartesian interpolation (an INTERNAL_ERROR)
        {"retreat_distance_m": 1.5},
    ]
    for change in bad:
        with pytest.raises(ContactError) as err:
            rizon.plan(GraspExecutionRequest(**{**request.__dict__, **change}), start_state(rizon))
        assert err.value.code == error_code("INVALID_INPUT"), change


def test_torques_over_the_effort_limits_are_scaled_down_together(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"], torques=True)
    tau = np.linspace(0.1, 3.0, len(request.joint_torques))  # the last ones over the LEAP's 0.95 N m
    plan = rizon.plan(GraspExecutionRequest(**{**request.__dict__, "joint_torques": tau}), start_state(rizon))
    effort = plan.phase("close").hand.efforts[-1]
    limits = np.array([rizon.kin.robot.limits[n].effort for n in rizon.kin.hand_joint_names])
    assert np.all(np.abs(effort) <= limits + 1e-12) and np.isclose(np.max(np.abs(effort) / limits), 1.0)
    np.testing.assert_allclose(effort / np.linalg.norm(effort), tau / np.linalg.norm(tau))  # the direction kept


def test_approach_into_the_scene_is_in_collision(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    palm = pose_to_matrix(request.palm_pose)
    wall = palm[:3, 3] + np.random.default_rng(0).normal(scale=0.01, size=(200, 3))  # around the grasp palm
    with pytest.raises(ContactError) as err:
        rizon.plan(request, start_state(rizon), scene_points=wall)
    assert err.value.code == error_code("IN_COLLISION")
    rizon.kin.set_scene(None)


def test_pre_grasp_through_the_object_is_in_collision(rizon):
    """The object's own cloud (object_points) blocks the pre-grasp line; the later phases, which touch the object,
    are not checked against it."""
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    palm = pose_to_matrix(request.palm_pose)
    pre = palm[:3, 3] - 0.10 * (palm[:3, :3] @ rizon.approach_direction(np.full(16, 0.3)))
    blob = pre + np.random.default_rng(0).normal(scale=0.01, size=(200, 3))  # where the open hand waits
    rizon.plan(request, start_state(rizon))  # without the object cloud the same request plans
    with pytest.raises(ContactError) as err:
        rizon.plan(request, start_state(rizon), object_points=blob)
    assert err.value.code == error_code("IN_COLLISION") and "pre_grasp" in err.value.message
    far = blob + np.array([0.0, 0.0, 2.0])
    assert rizon.plan(request, start_state(rizon), object_points=far).phase_names == list(PHASES)
    rizon.kin.set_scene(None)


def test_approach_into_the_object_is_in_collision(rizon):
    """A pre-shaped finger that would run into the object on the way in (and push it away before the hand closes)
    makes the approach IN_COLLISION; the object where the fingertips end (within approach_contact_m) does not."""
    import pinocchio as pin

    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    kin, hand_q = rizon.kin, np.full(16, 0.3)
    q = kin.configuration({}, GRASP_ARM["flexiv_leap"])
    q[rizon._hand_iq] = rizon.preshape(hand_q)
    pin.framesForwardKinematics(kin.model, kin.data, q)
    tips = np.array([kin.data.oMf[kin.model.getFrameId(t)].translation for t in kin.robot.fingertips[kin.hand_group]])
    direction = pose_to_matrix(request.palm_pose)[:3, :3] @ rizon.approach_direction(hand_q)
    rng = np.random.default_rng(0)
    on_the_way = tips.mean(axis=0) - 0.05 * direction + rng.normal(scale=0.004, size=(100, 3))
    with pytest.raises(ContactError) as err:
        rizon.plan(request, start_state(rizon), object_points=on_the_way)
    assert err.value.code == error_code("IN_COLLISION") and "approach: waypoint" in err.value.message
    beyond = tips.mean(axis=0) + 0.04 * direction + rng.normal(scale=0.004, size=(100, 3))  # past the tips
    assert rizon.plan(request, start_state(rizon), object_points=beyond).phase_names == list(PHASES)
    rizon.kin.set_scene(None)


def test_time_parameterisation_respects_limits():
    waypoints = np.array([[0.0, 0.0], [0.4, -0.2], [1.0, 0.3], [1.0, 0.3], [0.5, 0.5]])
    vmax, amax = np.array([0.5, 0.8]), np.array([1.0, 2.0])
    times, pos, vel, at = time_parameterise(waypoints, vmax, amax, 0.01)
    assert np.all(np.abs(vel) <= vmax + 1e-9)
    np.testing.assert_allclose(pos[at], waypoints, atol=1e-9)
    acc = np.diff(vel, axis=0) / np.diff(times)[:, None]
    assert np.all(np.abs(acc) <= amax * 1.05)
    assert times[-1] >= 1.5 / 0.5 - 1e-9  # joint 0 travels 0.4 + 0.6 + 0.5 rad at <= 0.5 rad/s


def test_execute_grasp_goal_and_result_mapping(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"], torques=True)
    goal = ExecuteGrasp.Goal()
    goal.header.frame_id = "base_link"
    goal.robot, goal.arm = "flexiv_leap", ""

    def pose_msg(p):
        m = Pose()
        m.position.x, m.position.y, m.position.z = map(float, p[:3])
        m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = map(float, p[3:])
        return m

    goal.palm_pose = pose_msg(request.palm_pose)
    goal.object_start_pose = pose_msg(request.object_start_pose)
    goal.hand_joints.name = list(request.hand_joints)
    goal.hand_joints.position = list(request.hand_joints.values())
    goal.joint_torques = request.joint_torques.tolist()
    goal.object_trajectory = array_to_pose_array(request.object_trajectory, "base_link", 0)
    goal.time_from_start = request.time_from_start.tolist()
    goal.dry_run = True
    core = execution_request_from_goal(goal)
    np.testing.assert_allclose(core.palm_pose, request.palm_pose)
    np.testing.assert_allclose(np.abs(core.object_trajectory[:, 3:]), np.abs(request.object_trajectory[:, 3:]),
                               atol=1e-12)
    assert core.dry_run and core.hand_joints == request.hand_joints and core.frame_id == "base_link"
    plan = rizon.plan(core, start_state(rizon))
    result = fill_execution_result(ExecuteGrasp.Result(), plan, "base_link")
    assert result.phases == list(PHASES)
    assert len(result.arm_trajectories) == len(result.hand_trajectories) == len(PHASES)
    for phase, msg in zip(plan.phases, result.arm_trajectories, strict=True):
        back = joint_trajectory_from_message(msg, phase.arm.controller)
        np.testing.assert_allclose(back.times, phase.arm.times, atol=1e-9)
        np.testing.assert_allclose(back.positions, phase.arm.positions)
        np.testing.assert_allclose(back.velocities, phase.arm.velocities)
        validate_trajectory(msg.joint_names, msg.points, rizon.kin.robot.limits,
                            rizon.kin.robot.groups["arm_controller"])
    close = joint_trajectory_message(plan.phase("close").hand)
    assert len(close.points[0].effort) == 0 and list(close.points[-1].effort) == pytest.approx([0.1] * 16)
    goal.object_trajectory.header.frame_id = "world"
    with pytest.raises(ContactError) as err:
        execution_request_from_goal(goal)
    assert err.value.code == error_code("UNKNOWN_FRAME")
    goal.object_trajectory.header.frame_id = ""
    goal.header.frame_id = ""  # the poses' frame unnamed: refused, not taken for the base frame
    with pytest.raises(ContactError) as err:
        execution_request_from_goal(goal)
    assert err.value.code == error_code("UNKNOWN_FRAME") and "frame_id is empty" in err.value.message


def test_config_slower_velocity_scale_gives_slower_phases(rizon):
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    slow = GraspExecutionPlanner(rizon.kin, ExecutionConfig(velocity_scale=0.25))
    fast_plan = rizon.plan(request, start_state(rizon))
    slow_plan = slow.plan(request, start_state(rizon))
    slow_pre, fast_pre = slow_plan.phase("pre_grasp").arm, fast_plan.phase("pre_grasp").arm
    assert slow_pre.duration_s > fast_pre.duration_s * 1.3  # half the velocity, the same acceleration
    vmax = np.array([rizon.kin.robot.limits[n].velocity for n in slow_pre.joint_names])
    assert np.all(np.abs(slow_pre.velocities) <= 0.25 * vmax + 1e-9)
    assert np.abs(fast_pre.velocities / vmax).max() > 0.25  # the fast plan does use more


def test_execute_grasp_goal_carries_the_object_and_the_scene(rizon):
    from contact_common.conversions import points_to_cloud

    goal = ExecuteGrasp.Goal()
    goal.header.frame_id = "base_link"
    goal.palm_pose.orientation.w = 1.0
    goal.object_start_pose.orientation.w = 1.0
    assert execution_request_from_goal(goal).object_points is None  # empty clouds: not given
    assert execution_request_from_goal(goal).scene_points is None
    obj = np.random.default_rng(0).uniform(-0.03, 0.03, (50, 3)) + np.array([0.5, 0.0, 0.05])
    scene = np.random.default_rng(1).uniform(-0.3, 0.3, (80, 3))
    goal.object_cloud = points_to_cloud(obj.astype(np.float32), "base_link")
    goal.scene_cloud = points_to_cloud(scene.astype(np.float32), "")  # no frame: the goal's
    core = execution_request_from_goal(goal)
    np.testing.assert_allclose(core.object_points, obj, atol=1e-6)
    np.testing.assert_allclose(core.scene_points, scene, atol=1e-6)
    goal.scene_cloud.header.frame_id = "camera_color_optical_frame"
    with pytest.raises(ContactError, match="scene_cloud is in") as err:
        execution_request_from_goal(goal)
    assert err.value.code == error_code("UNKNOWN_FRAME")


def test_free_space_arm_goals_have_a_goal_tolerance(rizon):
    from hand_controller.messages import ARM_GOAL_TOLERANCE_RAD, follow_joint_trajectory_goal

    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"])
    plan = rizon.plan(request, start_state(rizon))
    for phase in plan.phases:
        arm = follow_joint_trajectory_goal(phase, phase.arm).goal_tolerance
        hand = follow_joint_trajectory_goal(phase, phase.hand).goal_tolerance
        if phase.name in ("close", "follow"):  # in contact: the hand stops short; the arm is pushed
            assert not len(arm) and [t.position for t in hand] == [-1.0] * len(phase.hand.joint_names)
        else:  # an arm that stops short of a free-space goal fails in that phase
            assert [t.position for t in arm] == [ARM_GOAL_TOLERANCE_RAD] * len(phase.arm.joint_names)
            assert not len(hand)


def test_close_target_along_the_grasp_torques(rizon):
    """With torques and torque_squeeze_rad the close target is hand_q + size · τ / max|τ| (joint limits kept);
    without torques, or with torque_squeeze_rad 0, it is the squeeze along pre-shape → grasp."""
    names = rizon.kin.hand_joint_names
    cfg = ExecutionConfig(preshape_fraction=0.5, squeeze_rad=0.2, torque_squeeze_rad=0.1)
    planner = GraspExecutionPlanner(rizon.kin, cfg)
    hand_q = np.full(len(names), 0.4)
    preshape = planner.preshape(hand_q)
    tau = np.zeros(len(names))
    tau[names.index("1")], tau[names.index("2")], tau[names.index("13")] = 0.3, -0.15, 0.06
    target = planner.squeezed(hand_q, preshape, tau)
    assert target == pytest.approx(hand_q + 0.1 * tau / 0.3)
    assert planner.squeezed(hand_q, preshape) == pytest.approx(hand_q + 0.2)  # along pre-shape → grasp
    old = GraspExecutionPlanner(rizon.kin, ExecutionConfig(preshape_fraction=0.5, squeeze_rad=0.2))
    assert old.squeezed(hand_q, preshape, tau) == pytest.approx(hand_q + 0.2)
    lim = rizon.kin.robot.limits["1"]
    at_limit = hand_q.copy()
    at_limit[names.index("1")] = lim.upper
    assert planner.squeezed(at_limit, preshape, tau)[names.index("1")] == pytest.approx(lim.upper)
    # The plan's close phase ends there and the follow phase holds it.
    request = scenario(rizon.kin, GRASP_ARM["flexiv_leap"], torques=True)
    plan = planner.plan(request, start_state(rizon))
    q = np.array([request.hand_joints[n] for n in names])
    expected = planner.squeezed(q, planner.preshape(q), np.full(len(names), 0.1))
    assert plan.phase("close").hand.positions[-1] == pytest.approx(expected)
    assert plan.phase("follow").hand.positions[0] == pytest.approx(expected)
    # On the way the hand passes through the refined joints (every fingertip at its contact at once), also when
    # they are not on the line from the pre-shape to the close target.
    plan = planner.plan(GraspExecutionRequest(**{**request.__dict__, "joint_torques": tau}), start_state(rizon))
    close = plan.phase("close").hand.positions
    assert close[-1] == pytest.approx(planner.squeezed(q, planner.preshape(q), tau))
    assert np.abs(close - q).max(axis=1).min() < 1e-9

"""grasp_executor_node across processes, against ``driver_node backend:=fake`` (the drivers' interface with mock
joints, the same DriverInterface as sim_node): a dry run returns the phases, a real run moves the mock joints to
the retreat pose through every phase, bad goals get their codes and the node keeps serving."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from contact_common.errors import error_code
from hand_controller.core.arm.execution import PHASES, matrix_to_pose
from hand_controller.core.arm.ik import ArmKinematics, IKConfig

pytestmark = pytest.mark.dds

TIMEOUT = 60.0
ARM_Q = [0.0, -0.6, 0.0, 1.6, 0.0, 0.8, 0.0]


def pose_msg(p):
    from geometry_msgs.msg import Pose

    m = Pose()
    m.position.x, m.position.y, m.position.z = map(float, p[:3])
    m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w = map(float, p[3:])
    return m


def grasp_goal(dry_run: bool, shift_m: float = 0.0):
    from contact_interfaces.action import ExecuteGrasp

    kin = ArmKinematics("flexiv_leap", config=IKConfig(self_collision_samples=0))
    palm = kin.palm_pose(kin.configuration({}, ARM_Q))
    obj = palm.copy()
    obj[:3, 3] += palm[:3, :3] @ np.array([0.05, -0.03, -0.06])
    goal = ExecuteGrasp.Goal()
    goal.header.frame_id = "base_link"
    goal.robot = "flexiv_leap"
    palm[0, 3] += shift_m
    goal.palm_pose = pose_msg(matrix_to_pose(palm))
    goal.object_start_pose = pose_msg(matrix_to_pose(obj))
    goal.hand_joints.name = list(kin.hand_joint_names)
    goal.hand_joints.position = [0.3] * len(kin.hand_joint_names)
    goal.dry_run = dry_run  # empty object trajectory: grasp and lift
    return goal


@pytest.fixture(scope="module")
def cell(request):
    from contact_interfaces.action import ExecuteGrasp

    ros = request.getfixturevalue("ros")
    launch = request.getfixturevalue("launch_module")
    driver = launch("driver_node", params={"backend": "fake", "robot": "flexiv_leap"}, remap={"__ns": "/cell"})
    executor = launch(sys.executable, "-m", "hand_controller.nodes.grasp_executor",
                      params={"robot": "flexiv_leap", "start_delay_s": 0.1}, remap={"__ns": "/cell"})
    client = ros.action_client(ExecuteGrasp, "/cell/execute_grasp")
    assert client.wait_for_server(timeout_sec=TIMEOUT), executor.output() + driver.output()
    yield ros, client, executor, driver
    ros.destroy(client)


def run(ros, client, goal, timeout: float = TIMEOUT):
    feedback = []
    handle = ros.in_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback.append))
    assert handle.accepted
    return ros.in_executor(handle.get_result_async, timeout).result, feedback


def test_dry_run_returns_the_phases(cell):
    ros, client, executor, _ = cell
    result, feedback = run(ros, client, grasp_goal(dry_run=True))
    assert result.success, result.message + executor.output()
    assert list(result.phases) == list(PHASES)
    assert [t.joint_names[0] for t in result.arm_trajectories] == ["joint1"] * len(PHASES)
    assert result.execution_time == 0.0 and not feedback


def test_execution_runs_every_phase_on_the_drivers(cell):
    from sensor_msgs.msg import JointState

    ros, client, executor, _ = cell
    result, feedback = run(ros, client, grasp_goal(dry_run=False), timeout=120.0)
    assert result.success, result.message + executor.output()
    assert [f.feedback.phase for f in feedback if f.feedback.progress == 1.0] == list(PHASES)
    assert result.execution_time > sum(t.points[-1].time_from_start.sec for t in result.arm_trajectories)
    states = ros.subscribe(JointState, "/cell/joint_states", qos=50)
    msg = states.wait_for(1)[-1]
    ros.unsubscribe(states)
    index = {n: i for i, n in enumerate(msg.name)}
    retreat = result.arm_trajectories[-1]
    actual = [msg.position[index[j]] for j in retreat.joint_names]
    np.testing.assert_allclose(actual, retreat.points[-1].positions, atol=5e-3)


def test_bad_goals_get_their_codes_and_the_node_keeps_serving(cell):
    ros, client, executor, _ = cell
    result, _ = run(ros, client, grasp_goal(dry_run=True, shift_m=3.0))
    assert not result.success and result.error_code == error_code("ARM_UNREACHABLE"), result.message
    goal = grasp_goal(dry_run=True)
    goal.robot = "movo"
    result, _ = run(ros, client, goal)
    assert result.error_code == error_code("INVALID_INPUT") and "flexiv_leap" in result.message
    goal = grasp_goal(dry_run=True)
    goal.hand_joints.position = goal.hand_joints.position[:-1]
    result, _ = run(ros, client, goal)
    assert result.error_code == error_code("INVALID_INPUT")
    result, _ = run(ros, client, grasp_goal(dry_run=True))
    assert result.success, result.message + executor.output()


def test_a_cancelled_goal_stops_the_drivers_and_ends_canceled(cell):
    # A long carry (the object 0.3 m along x over 60 s): cancelled once it runs, the goal must end CANCELED well
    # before the carry would (the fuzzer's 200 s goals kept running after their cancels until preempted).
    import time

    from action_msgs.msg import GoalStatus
    from geometry_msgs.msg import PoseArray

    ros, client, executor, _ = cell
    goal = grasp_goal(dry_run=False)
    start = np.array([goal.object_start_pose.position.x, goal.object_start_pose.position.y,
                      goal.object_start_pose.position.z])
    q = goal.object_start_pose.orientation
    goal.object_trajectory = PoseArray()
    goal.object_trajectory.header.frame_id = "base_link"
    times = np.linspace(0.0, 60.0, 61)
    for t in times:
        lift = np.array([0.0, 0.0, 0.05 * t / 60.0])
        goal.object_trajectory.poses.append(pose_msg(np.r_[start + lift, q.x, q.y, q.z, q.w]))
    goal.time_from_start = [float(t) for t in times]
    feedback = []
    handle = ros.in_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback.append))
    assert handle.accepted
    deadline = time.monotonic() + TIMEOUT
    while not any(f.feedback.phase == "follow" for f in feedback) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert any(f.feedback.phase == "follow" for f in feedback), executor.output()
    t0 = time.monotonic()
    cancel = ros.in_executor(handle.cancel_goal_async)
    assert len(cancel.goals_canceling) == 1  # accepted (it was refused before)
    result = ros.in_executor(handle.get_result_async, TIMEOUT)
    assert result.status == GoalStatus.STATUS_CANCELED, result.result.message
    assert time.monotonic() - t0 < 10.0  # not the 60 s carry
    assert not result.result.success and "cancel" in result.result.message
    again, _ = run(ros, client, grasp_goal(dry_run=True))  # and it keeps serving
    assert again.success, again.message

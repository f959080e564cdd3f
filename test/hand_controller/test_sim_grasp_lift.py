"""Refine → execute in pybullet, across processes: sim_node (Flexiv Rizon 4s + LEAP, gravity on, a 6×6×12 cm,
0.1 kg box free on the table, no camera), wbr_node and grasp_executor_node. The test takes the box's
ground-truth pose from ``get_object_states`` and its cloud from its known geometry (box frame, with normals),
asks ``refine_grasp`` for a thumb-opposition grasp holding the box's weight, chooses the cloud frame's yaw the
arm can execute (sim_bridge.testing.grasp_lift: the table as the scene, the box as the object), sends
``execute_grasp`` (not a dry run, with the refined joint torques, so the close target lies along them) with a
10 cm lift then 10 cm sideways, and samples the box during execution.

"Ends" means the end of the follow phase (the first sample after the executor reports it done): the release
phase opens the hand and drops the box by design, so the pose after the release says nothing about the carry.
"""

from __future__ import annotations

import sys
import time

import numpy as np
import pytest

from contact_common.conversions import (
    array_to_point_msgs,
    array_to_pose_array,
    array_to_wrench,
    matrix_to_pose,
    points_to_cloud,
    pose_to_matrix,
)
from hand_controller.core.arm.execution import ExecutionConfig, GraspExecutionPlanner
from hand_controller.core.arm.ik import ArmKinematics
from sim_bridge.core.world import DEFAULT_MOUNTS
from sim_bridge.testing import grasp_lift as gl

pytestmark = [pytest.mark.dds, pytest.mark.slow]

NS = "/lift"
SIZE, MASS, LIFT, SHIFT = (0.06, 0.06, 0.12), 0.1, 0.10, 0.10
YAWS = (270, 0, 90, 45, 135, 315, 180, 225)


def box_centre(ros) -> np.ndarray:
    """The box centre (box frame) in the robot base frame, from the sim's ground truth."""
    from contact_interfaces.srv import GetObjectStates

    res = ros.call(GetObjectStates, f"{NS}/sim/get_object_states", GetObjectStates.Request(names=["box"]))
    assert res.success, res.message
    T_wb = np.eye(4)
    T_wb[:3, 3] = DEFAULT_MOUNTS["flexiv_leap"]["xyz"]  # rpy 0
    return np.linalg.inv(T_wb) @ pose_to_matrix(res.objects[0].pose) @ gl.centre_offset(SIZE)


@pytest.fixture(scope="module")
def carried(request, tmp_path_factory):
    """Runs the whole scenario once: (result, samples [(time, phase, 4×4 base-frame box centre)], the pose at the
    end of follow, the request, the start pose)."""
    from sensor_msgs.msg import JointState, PointCloud2

    from contact_interfaces.action import ExecuteGrasp
    from contact_interfaces.srv import RefineGrasp

    ros = request.getfixturevalue("ros")
    launch = request.getfixturevalue("launch_module")
    scene = tmp_path_factory.mktemp("scene") / "box_lift.yaml"
    scene.write_text(gl.scene_yaml(SIZE, MASS, -0.2))
    ns = {"__ns": NS}
    # use_sim_time: the sim's drivers sample the trajectories on the simulated clock, so a loaded machine that
    # holds the physics back slows the motion down instead of making the arm's targets jump (which shook the box
    # in the grasp: 10-48 deg in one of four runs on the wall clock, at a load average of 9-15).
    sim = launch(sys.executable, "-m", "sim_bridge.nodes.sim", remap=ns,
                 params={"robot": "flexiv_leap", "scene": str(scene), "camera_enabled": False, "use_sim_time": True})
    wbr = launch(sys.executable, "-m", "hand_controller.nodes.wbr", remap=ns)
    executor = launch(sys.executable, "-m", "hand_controller.nodes.grasp_executor", remap=ns,
                      params={"robot": "flexiv_leap", "start_delay_s": 0.1, "preshape_fraction": gl.PRESHAPE_FRACTION,
                              "squeeze_rad": gl.SQUEEZE_RAD, "torque_squeeze_rad": gl.TORQUE_SQUEEZE_RAD})
    logs = lambda: sim.output()[-3000:] + wbr.output()[-2000:] + executor.output()[-3000:]  # noqa: E731
    client = ros.action_client(ExecuteGrasp, f"{NS}/execute_grasp")
    assert client.wait_for_server(timeout_sec=120.0), logs()

    c0 = box_centre(ros)
    pts, nrm = gl.box_cloud(SIZE, 2048, np.random.default_rng(0))
    req = RefineGrasp.Request(hand="leap_hand", method="wbr", friction=0.5)
    req.header.frame_id = "object"
    req.object_cloud = points_to_cloud(pts, "object", normals=nrm)
    req.contact_points = array_to_point_msgs(gl.contacts(pts, SIZE, 0.03))
    req.target_wrench = array_to_wrench(np.array([0.0, 0.0, MASS * 9.81, 0.0, 0.0, 0.0]))  # hold the weight
    res = ros.call(RefineGrasp, f"{NS}/refine_grasp", req, timeout=120.0)
    assert res.success, res.message + logs()

    states = ros.subscribe(JointState, f"{NS}/joint_states")
    msg = states.wait_for(1, 30.0)[-1]
    ros.unsubscribe(states)
    planner = GraspExecutionPlanner(ArmKinematics("flexiv_leap"), ExecutionConfig(
        preshape_fraction=gl.PRESHAPE_FRACTION, squeeze_rad=gl.SQUEEZE_RAD, torque_squeeze_rad=gl.TORQUE_SQUEEZE_RAD))
    table = gl.table_cloud(DEFAULT_MOUNTS["flexiv_leap"]["xyz"][2], c0[:2, 3], SIZE)
    joints = dict(zip(res.hand_joints.name, res.hand_joints.position, strict=True))
    yaw, plan_req, plan, reasons = gl.choose_yaw(planner, pose_to_matrix(res.palm_pose), joints, c0, pts, table,
                                                 dict(zip(msg.name, msg.position, strict=False)), YAWS, LIFT, SHIFT,
                                                 res.joint_torques)
    assert plan is not None, "\n".join(reasons)

    # The executor plans against the same table (its scene_cloud), so it finds the plan checked here.
    from rclpy.qos import qos_profile_sensor_data

    pub = ros.publisher(PointCloud2, f"{NS}/scene_cloud", qos_profile_sensor_data)
    ros.wait_for_subscribers(f"{NS}/scene_cloud", 1, 30.0)
    for _ in range(5):
        pub.publish(points_to_cloud(table, "base_link"))
        time.sleep(0.2)

    goal = ExecuteGrasp.Goal(robot="flexiv_leap", dry_run=False, joint_torques=list(res.joint_torques))
    goal.header.frame_id = "base_link"
    goal.palm_pose = matrix_to_pose(gl.yawed(c0, yaw) @ pose_to_matrix(res.palm_pose))
    goal.hand_joints = res.hand_joints
    goal.object_start_pose = matrix_to_pose(gl.yawed(c0, yaw))
    goal.object_trajectory = array_to_pose_array(plan_req.object_trajectory, "base_link")
    goal.time_from_start = [float(t) for t in plan_req.time_from_start]
    feedback = []
    handle = ros.in_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback.append))
    assert handle.accepted
    future = ros.on_executor(handle.get_result_async)
    samples, follow_end, t0 = [], None, time.monotonic()
    while not future.done() and time.monotonic() - t0 < 300.0:
        phase = feedback[-1].feedback.phase if feedback else ""
        follow_done = any(f.feedback.phase == "follow" and f.feedback.progress == 1.0 for f in feedback)
        T = box_centre(ros)
        samples.append((time.monotonic() - t0, phase, T))
        if follow_done and follow_end is None:
            follow_end = T
        time.sleep(0.05)
    assert future.done(), "execute_grasp did not finish in 300 s" + logs()
    result = future.result().result
    ros.destroy(client)
    yield result, samples, follow_end, plan_req, gl.yawed(c0, yaw), logs()


def test_the_grasp_executes_on_the_drivers(carried):
    result, _, follow_end, *_, logs = carried
    assert result.success, result.message + logs
    assert follow_end is not None


def test_the_box_is_lifted_while_grasped(carried):
    _, samples, _, _, start, _ = carried
    rises = [T[2, 3] - start[2, 3] for _, phase, T in samples if phase == "follow"]
    assert rises and max(rises) >= 0.8 * LIFT, f"the box rose at most {max(rises, default=0.0):.3f} m of {LIFT} m"


def test_the_box_ends_within_2_cm_and_10_deg_of_the_goal(carried):
    _, _, follow_end, plan_req, _, _ = carried
    err, angle = gl.pose_error(follow_end, plan_req.object_trajectory[-1])
    assert err <= 0.02 and angle <= 10.0, f"the box ends {err * 100:.1f} cm / {angle:.1f} deg from the goal"

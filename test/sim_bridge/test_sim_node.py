"""sim_node across processes: the drivers' interface (joint states, trajectory actions, e-stop),
the camera topics, the simulation-only services, and bad requests answered without dying."""

from __future__ import annotations

import time

import numpy as np
import pytest

pytestmark = pytest.mark.dds

SIM_PARAMS = {"camera_width": 160, "camera_height": 120, "camera_rate_hz": 5.0}


def send_goal(ros, controller: str, joints, targets, duration_s: float = 1.5, timeout: float = 60.0, ns: str = ""):
    """FollowJointTrajectory goal → (accepted, result)."""
    from control_msgs.action import FollowJointTrajectory
    from trajectory_msgs.msg import JointTrajectoryPoint

    client = ros.action_client(FollowJointTrajectory, f"{ns}/{controller}/follow_joint_trajectory")
    try:
        assert client.wait_for_server(timeout_sec=30.0), f"no action server {controller}"
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = list(joints)
        point = JointTrajectoryPoint()
        point.positions = [float(v) for v in targets]
        point.velocities = [0.0] * len(joints)
        point.time_from_start.sec = int(duration_s)
        point.time_from_start.nanosec = int((duration_s % 1) * 1e9)
        goal.trajectory.points = [point]
        handle = ros.in_executor(lambda: client.send_goal_async(goal), timeout)
        if not handle.accepted:
            return False, None
        return True, ros.in_executor(handle.get_result_async, timeout).result
    finally:
        ros.destroy(client)


def latest_positions(ros, names, timeout=10.0, ns: str = ""):
    from sensor_msgs.msg import JointState

    buf = ros.subscribe(JointState, f"{ns}/joint_states")
    try:
        msg = buf.wait_for(1, timeout)[-1]
    finally:
        ros.unsubscribe(buf)
    index = {n: i for i, n in enumerate(msg.name)}
    return np.array([msg.position[index[n]] for n in names])


@pytest.fixture(scope="module")
def flexiv_sim(request):
    """One sim_node (flexiv_leap in the kitchen) for the module's tests."""
    launch = request.getfixturevalue("launch_module")
    ros = request.getfixturevalue("ros")
    proc = launch("sim_node", params={"robot": "flexiv_leap", "scene": "kitchen", **SIM_PARAMS})
    ros.wait_for_publishers("joint_states", timeout=60)
    return proc


def test_camera_topics_and_ground_truth_tables(flexiv_sim, ros):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import CameraInfo, Image
    from tf2_msgs.msg import TFMessage

    from contact_common.conversions import camera_info_to_intrinsics, depth_to_meters, image_to_array
    from contact_common.qos import SENSOR_DATA
    from contact_interfaces.msg import SegmentationTable

    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    color = ros.subscribe(Image, "camera/color/image_raw", SENSOR_DATA)
    depth = ros.subscribe(Image, "camera/aligned_depth_to_color/image_raw", SENSOR_DATA)
    info = ros.subscribe(CameraInfo, "camera/color/camera_info", SENSOR_DATA)
    seg = ros.subscribe(Image, "camera/segmentation", SENSOR_DATA)
    table = ros.subscribe(SegmentationTable, "sim/segmentation_table", latched)
    tf = ros.subscribe(TFMessage, "/tf_static", latched)

    rgb = image_to_array(color.wait_for(2, 60)[-1])
    assert rgb.shape == (120, 160, 3) and rgb.std() > 5  # a rendered scene, not a blank image
    d = depth.wait_for(1, 30)[-1]
    assert d.encoding == "16UC1"
    metres = depth_to_meters(d)
    assert np.nanmedian(metres) > 0.5
    intr = camera_info_to_intrinsics(info.wait_for(1, 30)[-1])
    assert (intr.width, intr.height) == (160, 120) and intr.frame_id == "camera_color_optical_frame"

    entries = {e.id: (e.object, e.link) for e in table.wait_for(1, 30)[-1].entries}
    assert ("microwave", "door") in entries.values() and ("microwave", "handle") in entries.values()
    ids = np.unique(image_to_array(seg.wait_for(1, 30)[-1]))
    seen = {entries[i][0] for i in ids if i in entries}
    assert {"table", "microwave"} <= seen, seen
    assert all(i in entries or i < 0 for i in ids), "every segmentation id is in the table"

    frames = {(t.header.frame_id, t.child_frame_id) for t in tf.wait_for(1, 30)[-1].transforms}
    assert frames == {("world", "base_link"), ("base_link", "camera_color_optical_frame")}


def renderer_in_use(ros, node: str) -> str:
    from rcl_interfaces.srv import GetParameters

    reply = ros.call(GetParameters, f"{node}/get_parameters", GetParameters.Request(names=["renderer"]), timeout=30)
    return reply.values[0].string_value


def test_the_camera_renderer_reads_back(flexiv_sim, ros):
    # auto: OpenGL through EGL wherever EGL starts (make setup installs Mesa's), else TinyRenderer.
    running = renderer_in_use(ros, "/sim")
    assert running in ("opengl", "tiny")
    assert ("camera renderer: " + running) in flexiv_sim.output()


def test_without_egl_the_node_runs_on_tinyrenderer(ros, launch):
    from sensor_msgs.msg import Image

    from contact_common.conversions import image_to_array
    from contact_common.qos import SENSOR_DATA

    ns = "/noegl"  # the module's simulator is still running on this domain
    proc = launch("sim_node", params={"robot": "flexiv_leap", "scene": "tabletop", **SIM_PARAMS},
                  remap={"__ns": ns}, env={"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"})
    color = ros.subscribe(Image, f"{ns}/camera/color/image_raw", SENSOR_DATA)
    try:
        rgb = image_to_array(color.wait_for(1, 90)[-1])
    finally:
        ros.unsubscribe(color)
    assert rgb.shape == (120, 160, 3) and rgb.std() > 5
    assert renderer_in_use(ros, f"{ns}/sim") == "tiny"
    lines = [line for line in proc.output().splitlines() if "camera renderer" in line]
    assert len(lines) == 1 and "OpenGL through EGL did not start" in lines[0] and "TinyRenderer" in lines[0], lines
    assert proc.alive()


def test_arm_and_hand_follow_trajectories(flexiv_sim, ros):
    from contact_description import load_robot

    robot = load_robot("flexiv_leap")
    for controller, offset in (("arm_controller", 0.15), ("hand_controller", 0.3)):
        joints = robot.groups[controller]
        start = latest_positions(ros, joints)
        lim = robot.limits
        target = np.array([np.clip(q + offset, lim[j].lower + 0.05, lim[j].upper - 0.05)
                           for j, q in zip(joints, start, strict=True)])
        accepted, result = send_goal(ros, controller, joints, target, duration_s=1.5)
        assert accepted
        assert result.error_code == 0, result.error_string
        reached = latest_positions(ros, joints)
        assert np.max(np.abs(reached - target)) < 0.05, (controller, reached - target)


def test_out_of_limit_goal_is_refused_with_an_error(flexiv_sim, ros):
    from control_msgs.action import FollowJointTrajectory

    from contact_description import load_robot

    robot = load_robot("flexiv_leap")
    joints = robot.groups["arm_controller"]
    target = [robot.limits[j].upper + 0.5 for j in joints]
    accepted, result = send_goal(ros, "arm_controller", joints, target)
    assert not accepted or result.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    if accepted:
        assert "limit" in result.error_string


def test_scene_services(flexiv_sim, ros):
    from geometry_msgs.msg import Point, Pose, Vector3

    from contact_interfaces import srv
    from contact_interfaces.msg import ErrorCode

    states = ros.call(srv.GetObjectStates, "/sim/get_object_states", srv.GetObjectStates.Request())
    assert states.success, states.message
    names = {o.name for o in states.objects}
    assert {"microwave", "fridge", "cup", "milk", "toaster"} <= names

    req = srv.SetJointPositions.Request(object="microwave", joint_names=["door_hinge"], positions=[1.2])
    assert ros.call(srv.SetJointPositions, "/sim/set_joint_positions", req).success
    microwave = ros.call(srv.GetObjectStates, "/sim/get_object_states",
                         srv.GetObjectStates.Request(names=["microwave"])).objects[0]
    assert microwave.joint_positions[microwave.joint_names.index("door_hinge")] == pytest.approx(1.2, abs=0.05)

    bad = ros.call(srv.SetJointPositions, "/sim/set_joint_positions",
                   srv.SetJointPositions.Request(object="microwave", joint_names=["lid"], positions=[0.1]))
    assert (bad.success, bad.error_code) == (False, ErrorCode.UNKNOWN_JOINT)
    missing = ros.call(srv.GetObjectStates, "/sim/get_object_states", srv.GetObjectStates.Request(names=["robot9"]))
    assert (missing.success, missing.error_code) == (False, ErrorCode.UNKNOWN_OBJECT)

    # A box resting on the floor away from everything, gravity (so its normal force and friction) off
    # for the push: 0.2 N through its centre for 0.5 s moves it F T^2 / (2 m), without turning it.
    # (Scene models have their frame at the centre of their footprint: the centre is size/2 above.)
    from sim_bridge.core.objects import BoxParams

    pose = Pose()
    pose.position.x, pose.position.y, pose.position.z = 0.0, 1.5, 0.0
    request = srv.SpawnObject.Request(name="probe", model="box", pose=pose)
    spawn = ros.call(srv.SpawnObject, "/sim/spawn_object", request)
    assert spawn.success, spawn.message
    centre = Point(x=0.0, y=1.5, z=BoxParams().size_m[2] / 2)
    push = srv.ApplyContactForces.Request(object="probe", points=[centre],
                                          forces=[Vector3(x=0.2)], duration=0.5, disable_gravity=True)
    moved = ros.call(srv.ApplyContactForces, "/sim/apply_contact_forces", push)
    assert moved.success, moved.message
    expected = 0.2 * 0.5**2 / (2 * BoxParams().mass_kg)
    assert moved.translation.x == pytest.approx(expected, rel=0.05)
    assert abs(moved.translation.z) < 0.01 * expected and np.linalg.norm(
        [moved.rotation.x, moved.rotation.y, moved.rotation.z]) < 0.02  # resting contact: a little
    assert ros.call(srv.RemoveObject, "/sim/remove_object", srv.RemoveObject.Request(name="probe")).success
    again = ros.call(srv.RemoveObject, "/sim/remove_object", srv.RemoveObject.Request(name="probe"))
    assert again.error_code == ErrorCode.UNKNOWN_OBJECT

    bad_push = ros.call(srv.ApplyContactForces, "/sim/apply_contact_forces",
                        srv.ApplyContactForces.Request(object="cup", points=[Point()], forces=[], duration=0.1))
    assert (bad_push.success, bad_push.error_code) == (False, ErrorCode.INVALID_INPUT)
    no_scene = ros.call(srv.ResetScene, "/sim/reset_scene", srv.ResetScene.Request(scene="no_such_scene", seed=-1))
    assert (no_scene.success, no_scene.error_code) == (False, ErrorCode.SCENE_NOT_FOUND)
    # Still serving after the bad requests:
    assert ros.call(srv.GetObjectStates, "/sim/get_object_states", srv.GetObjectStates.Request()).success


def test_estop_refuses_goals_until_enabled(flexiv_sim, ros):
    from std_srvs.srv import Trigger

    from contact_description import load_robot

    joints = load_robot("flexiv_leap").groups["arm_controller"]
    assert ros.call(Trigger, "/sim/estop", Trigger.Request()).success
    accepted, result = send_goal(ros, "arm_controller", joints, latest_positions(ros, joints))
    assert not accepted or result.error_code != 0
    assert ros.call(Trigger, "/sim/enable", Trigger.Request()).success
    accepted, result = send_goal(ros, "arm_controller", joints, latest_positions(ros, joints), duration_s=0.5)
    assert accepted and result.error_code == 0, result.error_string


def test_reset_and_soft_body_nodes_on_the_rope_scene(flexiv_sim, ros):
    from rosgraph_msgs.msg import Clock

    from contact_common.conversions import cloud_to_points
    from contact_interfaces import srv

    def seconds(t):
        return t.sec + t.nanosec * 1e-9

    clock = ros.subscribe(Clock, "/clock")
    deadline = time.monotonic() + 60
    while seconds(clock.wait_for(len(clock) + 1, 30)[-1].clock) < 5.0 and time.monotonic() < deadline:
        pass  # a clock that has run a while: restarting at 0 would silence /clock for as long
    before = clock.wait_for(len(clock), 30)[-1].clock
    reset = ros.call(srv.ResetScene, "/sim/reset_scene", srv.ResetScene.Request(scene="rope", seed=3), timeout=120)
    assert reset.success, reset.message
    assert "rope" in reset.objects
    # Simulated time goes on across a reset: the new world's clock restarted at 0, so /clock was silent until it
    # had caught up with the old one, and every node on simulated time (the drivers' joint_states) stalled.
    n = len(clock)
    after = clock.wait_for(n + 3, 3.0)[-1].clock
    assert seconds(after) > seconds(before)
    nodes = ros.call(srv.GetSoftBodyNodes, "/sim/get_soft_body_nodes", srv.GetSoftBodyNodes.Request(object="rope"))
    # The rope is a capsule chain (rigid bodies), not a pybullet soft body: the service says so.
    if not nodes.success:
        assert "soft" in nodes.message
    else:
        assert len(cloud_to_points(nodes.nodes)) > 0
    back = ros.call(srv.ResetScene, "/sim/reset_scene", srv.ResetScene.Request(scene="kitchen", seed=0), timeout=120)
    assert back.success and "microwave" in back.objects


@pytest.mark.slow
def test_movo_arms_torso_and_grippers(ros, launch):
    from contact_description import load_robot

    # In its own namespace: the module's flexiv simulator is still running on this domain.
    ns = "/movo"
    proc = launch("sim_node", params={"robot": "movo", "scene": "kitchen", "camera_enabled": False},
                  remap={"__ns": ns})
    ros.wait_for_publishers(f"{ns}/joint_states", timeout=60)
    robot = load_robot("movo")
    assert {"left_arm_controller", "right_arm_controller", "torso_controller"} <= set(robot.groups)
    for controller in ("right_arm_controller", "left_arm_controller", "torso_controller", "right_gripper_controller",
                       "left_gripper_controller"):
        joints = robot.groups[controller]
        start = latest_positions(ros, joints, ns=ns)
        lim = robot.limits
        target = np.array([np.clip(q + 0.1, lim[j].lower + 0.02, lim[j].upper - 0.02)
                           for j, q in zip(joints, start, strict=True)])
        accepted, result = send_goal(ros, controller, joints, target, duration_s=1.5, ns=ns)
        assert accepted and result.error_code == 0, (controller, result.error_string)
        assert np.max(np.abs(latest_positions(ros, joints, ns=ns) - target)) < 0.05
    assert proc.alive()


def test_clock_advances_with_simulated_time(flexiv_sim, ros):
    from rosgraph_msgs.msg import Clock

    from contact_common.conversions import stamp_to_sec

    clock = ros.subscribe(Clock, "/clock")
    try:
        first = clock.wait_for(1, 30)[0]
        clock.wait_for(len(clock) + 50, 30)
        last = clock.messages[-1]
    finally:
        ros.unsubscribe(clock)
    sim = stamp_to_sec(last.clock) - stamp_to_sec(first.clock)
    assert sim > 0.2
    # real_time_factor 1: simulated time keeps pace with the wall clock (loosely; the machine is shared).
    span = (clock.stamps_ns[-1] - clock.stamps_ns[0]) / 1e9
    assert 0.5 * span < sim < 1.5 * span + 0.05, (sim, span)

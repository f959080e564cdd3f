"""task_decomposer_node across processes: decompose_task over DDS with the kitchen objects as ObjectClouds —
sub-tasks with waypoints in the request's frame, codes for what it cannot do, the llm's fallback to the rules,
and the node still serving afterwards."""

from __future__ import annotations

import socket
import sys

import numpy as np
import pytest

from contact_common.errors import error_code
from contact_planner.benchmarks.task_scenes import kitchen, rope

pytestmark = pytest.mark.dds

SERVICE = "decompose_task"
MODULE = "contact_planner.nodes.task_decomposer"


def request_for(instruction, objects, frame="base_link", robot="flexiv_leap"):
    from contact_common.conversions import points_to_cloud
    from contact_interfaces.msg import ObjectCloud
    from contact_interfaces.srv import DecomposeTask

    req = DecomposeTask.Request()
    req.instruction = instruction
    req.robot = robot
    req.objects.header.frame_id = frame
    for p in objects:
        o = ObjectCloud()
        o.header.frame_id = frame
        o.id, o.label, o.score = p.id, p.label, 1.0
        o.pose.position.x, o.pose.position.y, o.pose.position.z = (float(v) for v in p.pose[:3])
        o.pose.orientation.x, o.pose.orientation.y, o.pose.orientation.z, o.pose.orientation.w = (
            float(v) for v in p.pose[3:])
        o.size.x, o.size.y, o.size.z = (float(v) for v in p.size)
        pts = p.points if p.points is not None else np.zeros((0, 3))
        o.cloud = points_to_cloud(np.asarray(pts, dtype=np.float32), frame)
        req.objects.objects.append(o)
    return req


def call(ros, req, service=SERVICE):
    from contact_interfaces.srv import DecomposeTask

    return ros.call(DecomposeTask, service, req, timeout=60.0)


@pytest.fixture(scope="module")
def decomposer_node(request):
    launch = request.getfixturevalue("launch_module")
    ros = request.getfixturevalue("ros")
    proc = launch(sys.executable, "-m", MODULE)
    ros.wait_for_node("task_decomposer", timeout=60.0)
    return proc


def test_decompose_task_over_dds(decomposer_node, ros):
    from contact_common.conversions import pose_array_to_array

    res = call(ros, request_for("please put the mug in the oven", kitchen()))
    assert res.success, res.message
    assert res.error_code == 0 and res.backend_used == "rules"
    assert [s.object_id for s in res.subtasks] == ["obj_1", "obj_8"]
    door, cup = res.subtasks
    assert door.object_type == "articulated" and door.object_label == "microwave door"
    assert cup.end_action == "release" and cup.waypoints.header.frame_id == "base_link"
    last = pose_array_to_array(cup.waypoints)[-1]
    assert 0.0 < last[0] < 0.34 and 0.29 < last[1] < 0.67  # inside the microwave's box
    assert "hinge" in res.reasoning
    res = call(ros, request_for("rearrange the rope into the letter S", rope(), robot="movo"))
    assert res.success, res.message
    (step,) = res.subtasks
    assert step.target_shape == "S" and len(step.point_targets) == 60 and len(step.waypoints.poses) == 0


def test_codes_for_what_it_cannot_do_and_the_node_keeps_serving(decomposer_node, ros):
    cases = [
        ("juggle three oranges", kitchen(), "flexiv_leap", "TASK_NOT_UNDERSTOOD"),
        ("put the banana in the microwave", kitchen(), "flexiv_leap", "UNKNOWN_TASK_OBJECT"),
        ("put the cup in the microwave", [], "flexiv_leap", "UNKNOWN_TASK_OBJECT"),
        ("put the cup in the microwave", kitchen(), "r2d2", "INVALID_INPUT"),
    ]
    for instruction, objs, robot, code in cases:
        res = call(ros, request_for(instruction, objs, robot=robot))
        assert not res.success and res.error_code == error_code(code), (instruction, res.error_code, res.message)
        assert res.message
    assert decomposer_node.alive()
    assert call(ros, request_for("open the fridge", kitchen())).success


def test_an_unreachable_llm_falls_back_to_the_rules(launch, ros):
    from contact_common.testing import unique_node_name

    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    name = unique_node_name("task_decomposer_llm")
    launch(sys.executable, "-m", MODULE, node_name=name, remap={SERVICE: f"{name}/{SERVICE}"},
           params={"backend": "llm", "llm_base_url": f"http://127.0.0.1:{port}/v1", "llm_fallback": "rules",
                   "llm_timeout_s": 2.0})
    ros.wait_for_node(name, timeout=60.0)
    res = call(ros, request_for("open the microwave door", kitchen()), service=f"{name}/{SERVICE}")
    assert res.success, res.message
    assert res.backend_used == "rules" and "llm failed" in res.message

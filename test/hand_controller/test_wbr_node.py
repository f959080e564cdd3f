"""wbr_node across processes: refine_grasp answers a good request with a grasp that realises the wrench, every
bad request with its code and a message, and keeps serving."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contact_common.conversions import array_to_point_msgs, array_to_wrench, points_to_cloud, pose_to_matrix
from contact_common.errors import code_name
from contact_common.testing import unique_node_name

from .test_wbr import BOX, BOX_CONTACTS, LIFT, table_points

pytestmark = pytest.mark.dds


@pytest.fixture(scope="module")
def wbr(launch_module):
    name = unique_node_name("wbr")
    launch_module("wbr_node", node_name=name)
    return name


def good_request(**changes):
    from contact_interfaces.srv import RefineGrasp

    req = RefineGrasp.Request(hand="leap_hand", method="wbr")
    req.header.frame_id = "object"
    req.object_cloud = points_to_cloud(BOX[0], "object", normals=BOX[1])
    req.contact_points = array_to_point_msgs(BOX_CONTACTS)
    req.target_wrench = array_to_wrench(LIFT)
    for key, value in changes.items():
        setattr(req, key, value)
    return req


def refine(ros, req):
    from contact_interfaces.srv import RefineGrasp

    return ros.call(RefineGrasp, "refine_grasp", req, timeout=60.0)


def test_a_good_request_is_refined_into_a_grasp(ros, wbr):
    res = refine(ros, good_request())
    assert res.success, res.message
    assert code_name(res.error_code) == "SUCCESS"
    assert res.wrench_residual <= 0.05 and res.max_penetration <= 0.001
    assert len(res.fingers) == len(res.fingertip_points) == len(res.fingertip_forces) == 3
    assert len(res.hand_joints.name) == len(res.hand_joints.position) == len(res.joint_torques) == 16
    forces = np.array([[f.x, f.y, f.z] for f in res.fingertip_forces])
    assert np.allclose(forces.sum(axis=0), LIFT[:3], atol=0.1)  # 1 N up, in newtons
    palm = pose_to_matrix(res.palm_pose)
    assert abs(np.linalg.det(palm[:3, :3]) - 1.0) < 1e-6 and np.linalg.norm(palm[:3, 3]) < 0.3
    assert res.iterations >= 0 and res.solve_time > 0


@pytest.mark.parametrize("change, code", [
    ({"hand": "shadow_hand"}, "UNKNOWN_HAND"),
    ({"method": "magic"}, "INVALID_INPUT"),
    ({"friction": math.nan}, "INVALID_INPUT"),
    ({"friction": -0.3}, "INVALID_INPUT"),
    ({"contact_points": array_to_point_msgs(np.tile(BOX_CONTACTS, (2, 1))[:5])}, "INVALID_CONTACTS"),
    ({"contact_points": array_to_point_msgs(BOX_CONTACTS + np.array([0.0, 0.0, 0.2]))}, "INVALID_CONTACTS"),
    ({"object_cloud": points_to_cloud(np.zeros((0, 3)), "object", normals=np.zeros((0, 3)))}, "INVALID_INPUT"),
    ({"object_cloud": points_to_cloud(BOX[0], "object")}, "INVALID_INPUT"),  # no normals
    ({"object_cloud": points_to_cloud(BOX[0], "camera", normals=BOX[1])}, "UNKNOWN_FRAME"),
    ({"scene_cloud": points_to_cloud(BOX[0] + 1.0, "camera")}, "UNKNOWN_FRAME"),
])
def test_bad_requests_get_their_code_and_the_node_keeps_serving(ros, wbr, change, code):
    res = refine(ros, good_request(**change))
    assert not res.success and code_name(res.error_code) == code and res.message
    assert refine(ros, good_request(max_iterations=5)).error_code in (0, 410)  # still answering


def test_the_scene_cloud_keeps_the_hand_out_of_the_table(ros, wbr):
    # The box on a table 1 cm below it (the core test's case, over DDS): no hand sphere ends inside the table.
    from hand_controller.core.grasp.api import palm_in_root
    from hand_controller.core.grasp.cloud import Obstacles
    from hand_controller.core.grasp.model import grasp_hand

    table = table_points(-0.04)
    res = refine(ros, good_request(scene_cloud=points_to_cloud(table, "object")))
    assert res.success, res.message
    hand = grasp_hand("leap_hand")
    joints = dict(zip(res.hand_joints.name, res.hand_joints.position, strict=True))
    q = hand.pose_q(pose_to_matrix(res.palm_pose) @ np.linalg.inv(palm_in_root(hand)),
                    np.array([joints[n] for n in hand.joint_names]))
    clear, _ = Obstacles(table).clearance(hand.sphere_centres(q))
    assert (clear - hand.spheres.radius).min() >= -0.001


def test_an_empty_frame_is_refused(ros, wbr):
    req = good_request()
    req.header.frame_id = ""
    res = refine(ros, req)
    assert code_name(res.error_code) == "UNKNOWN_FRAME" and "frame_id" in res.message

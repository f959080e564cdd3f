"""heatmap_node across processes: a valid request answered with one ContactHeatmap per sample on the request's
points (contacts, forces, residual), the best proposal latched on ~/best_heatmap, every bad input of issue 7
answered with its code, a node without a shipped checkpoint still serving (CHECKPOINT_UNAVAILABLE), and the
node alive afterwards. Runs an untrained compact checkpoint and a stand-in hand cloud from hand_cloud_dir."""

from __future__ import annotations

import math

import numpy as np
import pytest

from contact_common.errors import error_code
from contact_net.core.synthesis.synthetic import box_cloud

from .conftest import HAND

pytestmark = pytest.mark.dds

SERVICE = "predict_contacts"


@pytest.fixture(scope="module")
def node(request, tmp_path_factory):
    launch = request.getfixturevalue("launch_module")
    ros = request.getfixturevalue("ros")
    ckpt = request.getfixturevalue("compact_checkpoint")
    hands = tmp_path_factory.mktemp("hands")
    np.save(hands / f"{HAND}.npy", request.getfixturevalue("hand_cloud"))
    proc = launch("heatmap_node", params={"checkpoint": str(ckpt), "hand_cloud_dir": str(hands), "threads": 1,
                                          "num_samples": 3})
    ros.wait_for_node("heatmap", timeout=60.0)
    return proc


def make_request(n=600, *, points=None, normals=None, motion="default", mask=None, hand=HAND, frame="world",
                 object_type="", friction=0.5, num_samples=0, max_contacts=0, seed=-1, pose_delta=None):
    from contact_common.conversions import points_to_cloud, to_sequence
    from contact_interfaces.srv import PredictContacts

    pts, nrm = box_cloud(np.array([0.05, 0.04, 0.03]), n, np.random.default_rng(0))
    pts = pts if points is None else points
    nrm = nrm if normals is None else normals
    req = PredictContacts.Request()
    req.header.frame_id = frame
    req.object_cloud = points_to_cloud(pts, frame, normals=nrm)
    req.hand = hand
    if isinstance(motion, str):
        motion = np.tile([0.02, 0.0, 0.0], (len(pts), 1))
    if motion is not None:
        req.point_motion = to_sequence(motion, "float32")
    if pose_delta is not None:
        req.target_pose_delta = pose_delta
    if mask is not None:
        req.region_mask = to_sequence(mask, "uint8")
    req.object_type = object_type
    req.friction = friction
    req.youngs_modulus = math.nan
    req.num_samples, req.max_contacts, req.seed = num_samples, max_contacts, seed
    return req


def call(ros, req, timeout=60.0):
    from contact_interfaces.srv import PredictContacts

    return ros.call(PredictContacts, SERVICE, req, timeout=timeout)


def test_valid_request_is_answered_per_sample(node, ros):
    from sensor_msgs.msg import PointCloud2

    from contact_common.conversions import cloud_to_points, from_sequence, point_msgs_to_array
    from contact_common.qos import LATCHED

    req = make_request(n=600, max_contacts=3)
    res = call(ros, req)
    assert res.success, res.message
    assert res.error_code == 0 and len(res.heatmaps) == 3 and res.inference_time > 0
    pts = cloud_to_points(req.object_cloud)
    for hm in res.heatmaps:
        assert hm.header.frame_id == "world"
        assert len(hm.contact) == 600 and len(hm.force) == 3 * 600
        idx = from_sequence(hm.contact_indices)
        assert 1 <= len(idx) <= 3 and idx.max() < 600
        assert np.allclose(point_msgs_to_array(hm.contact_points), pts[idx], atol=1e-6)
        assert len(hm.contact_forces) == len(idx)
        assert 0.0 <= hm.wrench_residual <= 1.0 and hm.object_scale == pytest.approx(0.05, rel=0.15)
        assert hm.target_wrench.force.x > 0.9  # pushing along +x
    assert [hm.score for hm in res.heatmaps] == sorted((hm.score for hm in res.heatmaps), reverse=True)
    again = call(ros, req)
    assert list(again.heatmaps[0].contact) == list(res.heatmaps[0].contact)  # same seed, same answer
    best = ros.subscribe(PointCloud2, "/heatmap/best_heatmap", LATCHED)
    try:
        cloud = best.wait_for(1, timeout=15.0)[-1]
    finally:
        ros.unsubscribe(best)
    got = cloud_to_points(cloud, ("x", "y", "z", "contact", "fx", "fy", "fz"))
    assert got.shape == (600, 7)
    assert np.allclose(got[:, 3], np.asarray(res.heatmaps[0].contact), atol=1e-6)


def test_pose_delta_and_deformables(node, ros):
    from geometry_msgs.msg import Pose

    delta = Pose()
    delta.position.x = 0.03
    res = call(ros, make_request(motion=None, pose_delta=delta, num_samples=1))
    assert res.success, res.message
    assert res.heatmaps[0].target_wrench.force.x > 0.9
    res = call(ros, make_request(object_type="rope", num_samples=2, friction=0.0))
    assert res.success, res.message
    assert all(math.isnan(hm.wrench_residual) for hm in res.heatmaps)


def test_bad_inputs_are_answered_with_codes_and_the_node_keeps_serving(node, ros):
    invalid = error_code("INVALID_INPUT")
    _, nrm = box_cloud(np.array([0.05, 0.04, 0.03]), 600, np.random.default_rng(0))
    nan_normals = nrm.copy()
    nan_normals[3] = np.nan
    cases = [
        ("fewer than 16 points", dict(n=10), invalid),
        ("NaN normals", dict(normals=nan_normals), invalid),
        ("unknown hand", dict(hand="octopus"), error_code("UNKNOWN_HAND")),
        ("mismatched mask length", dict(mask=np.ones(100, np.uint8)), invalid),
        ("all-zero motion", dict(motion=np.zeros((600, 3))), invalid),
        ("identity pose delta and no motion", dict(motion=None), invalid),
        ("unknown object type", dict(object_type="jelly"), invalid),
        ("frame mismatch", dict(frame="map"), None),
        ("too many contacts", dict(max_contacts=9), invalid),
    ]
    for name, kw, code in cases:
        req = make_request(**kw)
        if name == "frame mismatch":
            req.object_cloud.header.frame_id = "camera"
            code = error_code("UNKNOWN_FRAME")
        res = call(ros, req)
        assert not res.success, name
        assert res.error_code == code, f"{name}: {res.error_code} {res.message}"
        assert res.message, name
    assert node.alive()
    assert call(ros, make_request(num_samples=1)).success


def test_default_checkpoint_serves_or_the_node_says_why(launch, ros, tmp_path):
    """An explicitly configured missing checkpoint or an unknown selection refuses to start; the default (shipped)
    one serves a real hand's request, or, where none is shipped, the node starts and answers
    CHECKPOINT_UNAVAILABLE."""
    from contact_interfaces.srv import PredictContacts
    from contact_net.core.network.predictor import shipped_checkpoint

    bad = launch("heatmap_node", params={"checkpoint": str(tmp_path / "missing.safetensors")},
                 node_name="heatmap_missing")
    assert bad.wait(60) == 2, bad.output()
    assert "no checkpoint" in bad.output()
    unknown = launch("heatmap_node", params={"selection": "hottest"}, node_name="heatmap_bad_selection")
    assert unknown.wait(60) == 2, unknown.output()
    assert "selection must be" in unknown.output()
    default = launch("heatmap_node", node_name="heatmap_default", remap={SERVICE: "predict_contacts_default"})
    if shipped_checkpoint().exists():  # the shipped network answers for a real hand, unseen in training
        res = ros.call(PredictContacts, "predict_contacts_default", make_request(hand="allegro_hand"), timeout=120.0)
        assert res.success, res.message
        assert len(res.heatmaps) >= 1 and len(res.heatmaps[0].contact_indices) >= 1
        assert default.alive()
        return
    res = ros.call(PredictContacts, "predict_contacts_default", make_request(), timeout=60.0)
    assert not res.success and res.error_code == error_code("CHECKPOINT_UNAVAILABLE"), res.message
    assert "contact_net train" in res.message and default.alive()

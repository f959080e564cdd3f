"""segmentation_node's set-up and frame handling without DDS: parameters → detector, cloud parameters and camera
pose (core.detectors), and the latest synchronised frame with the reason when there is none (latest_frame)."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.conversions import Intrinsics, array_to_image, intrinsics_to_camera_info
from contact_common.errors import ContactError, error_code
from contact_perception.core.detectors import camera_pose, cloud_params, make_backend
from contact_perception.core.geometric import GeometricBackend
from contact_perception.core.ground_truth import GroundTruthBackend
from contact_perception.latest_frame import LatestFrame
from contact_perception.nodes.segmentation_interface import INTERFACE, TOPICS

PARAMS = {p.name: p.default for p in INTERFACE.parameters}


def test_the_declared_defaults_make_a_geometric_backend():
    assert isinstance(make_backend(PARAMS), GeometricBackend)
    assert isinstance(make_backend({**PARAMS, "detector": "ground_truth"}), GroundTruthBackend)
    assert cloud_params(PARAMS).num_points == 2048 and cloud_params(PARAMS).up_axis == (0.0, 0.0, 1.0)
    assert cloud_params({**PARAMS, "up_axis": [0.0]}).up_axis is None


@pytest.mark.parametrize("change, message", [
    ({"detector": "magic"}, "detector must be one of geometric, ground_truth, open_vocab"),
    ({"table_height_range_m": [0.0, 1.0, 2.0]}, "table_height_range_m needs [min, max]"),
    ({"detector": "ground_truth", "link_parents": ["handle"]}, "handle"),
])
def test_unusable_parameters_say_which(change, message):
    with pytest.raises(ValueError, match=message.replace("[", r"\[")):
        make_backend({**PARAMS, **change})


def test_camera_pose_parameter():
    assert camera_pose([0.0]) is None
    T = camera_pose([1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(T, [[1, 0, 0, 1], [0, 1, 0, 2], [0, 0, 1, 3], [0, 0, 0, 1]])
    with pytest.raises(ValueError, match="camera_pose needs 7 numbers"):
        camera_pose([1.0, 2.0])
    with pytest.raises(ValueError, match="camera_pose: "):
        camera_pose([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


def frame_messages(frame_id="camera_color_optical_frame"):
    intr = Intrinsics.from_fov(8, 6, np.deg2rad(60.0))
    color = array_to_image(np.zeros((6, 8, 3), np.uint8), "rgb8", frame_id, 0)
    depth = array_to_image(np.ones((6, 8), np.float32), "32FC1", frame_id, 0)
    return color, depth, intrinsics_to_camera_info(intr, 0)


def latest(fixed_pose=None, with_segmentation=False):
    topics = [INTERFACE.subscription(t).name for t in TOPICS]
    return LatestFrame(topics, "base_link", (0.1, 4.0), fixed_pose, with_segmentation)


def test_no_frame_says_what_never_arrived():
    store = latest()
    with pytest.raises(ContactError, match=r"nothing received on camera/color/image_raw, "
                                           r"camera/aligned_depth_to_color/image_raw, camera/color/camera_info$"):
        store.frame()
    feed = store.counted("colour", lambda msg: None)
    feed(object())
    with pytest.raises(ContactError, match=r"nothing received on .*camera_info \(received 1 colour\)"):
        store.frame()
    for key in ("depth", "camera_info"):
        store.counted(key, lambda msg: None)(object())
    with pytest.raises(ContactError, match="1 colour, 1 depth, 1 camera_info received, but their stamps never"):
        store.frame()
    assert "segmentation" in latest(with_segmentation=True).not_ready_reason()


def test_a_frame_is_converted_once_and_needs_a_camera_pose():
    store = latest()
    msgs = frame_messages()
    store.set(msgs)
    with pytest.raises(ContactError) as missing:
        store.frame()
    assert missing.value.code == error_code("NOT_READY") and "set camera_pose" in missing.value.message
    from geometry_msgs.msg import TransformStamped

    t = TransformStamped()
    t.header.frame_id, t.child_frame_id = "base_link", "camera_color_optical_frame"
    t.transform.rotation.w = 1.0
    bad = TransformStamped()
    bad.header.frame_id = bad.child_frame_id = "x"
    bad.transform.rotation.w = 1.0
    problems = store.add_transforms([t, bad])
    assert len(problems) == 1 and "two different" in problems[0]
    frame = store.frame()
    assert frame.rgb.shape == (6, 8, 3) and frame.base_frame == "base_link"
    assert store.frame() is frame  # the same colour message: not converted again
    store.set(frame_messages())
    assert store.frame() is not frame
    assert latest(fixed_pose=np.eye(4)).camera_pose("anything") is not None

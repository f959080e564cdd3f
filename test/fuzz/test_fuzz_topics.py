"""Malformed camera topics into rgbd_to_cloud_node and segmentation_node: wrong steps, unknown encodings, sizes
that disagree with the camera info, all-zero camera info, truncated data, duplicated and out-of-order stamps. Each
node must keep running, warn (throttled: fewer warning lines than bad frames), and process the next good frame."""

from __future__ import annotations

import array
import copy

import numpy as np
import pytest

from contact_common.conversions import Intrinsics, array_to_image, intrinsics_to_camera_info, to_stamp

pytestmark = pytest.mark.dds

W, H = 160, 120
T0 = 1_700_000_000 * 10**9
TOPICS = {"color": "/camera/color/image_raw", "depth": "/camera/aligned_depth_to_color/image_raw",
          "info": "/camera/color/camera_info"}


def good_frame(stamp_ns: int) -> dict:
    """A table at 0.8 m with a 6 cm box on it, as colour (rgb8), depth (16UC1 mm) and camera info."""
    intr = Intrinsics.from_fov(W, H, np.deg2rad(55.0), frame_id="camera_color_optical_frame")
    depth = np.full((H, W), 800, np.uint16)
    depth[50:70, 70:90] = 740
    rgb = np.full((H, W, 3), 180, np.uint8)
    rgb[50:70, 70:90] = (200, 30, 30)
    frame = "camera_color_optical_frame"
    return {"color": array_to_image(rgb, "rgb8", frame, stamp_ns), "depth": array_to_image(depth, "16UC1", frame,
                                                                                            stamp_ns),
            "info": intrinsics_to_camera_info(intr, stamp_ns)}


def bad_frames() -> list[tuple[str, dict]]:
    """(what, frame) for every defect; each frame has its own, later stamp except the stamp defects."""
    out = []
    stamp = T0

    def next_frame() -> dict:
        nonlocal stamp
        stamp += 100_000_000
        return good_frame(stamp)

    f = next_frame()
    f["color"].step = W * 3 - 7
    out.append(("colour step too small", f))
    f = next_frame()
    f["color"].encoding = "yuv422"
    out.append(("unknown colour encoding", f))
    f = next_frame()
    f["color"].encoding = ""
    out.append(("empty colour encoding", f))
    f = next_frame()
    f["depth"].encoding = "8UC1"
    out.append(("depth encoding disagrees with its data", f))
    f = next_frame()
    f["depth"].data = array.array("B", bytes(f["depth"].data)[: W * 2 * 10])
    out.append(("truncated depth", f))
    f = next_frame()
    f["info"].width, f["info"].height = 2 * W, 2 * H
    out.append(("camera info size disagrees with the images", f))
    f = next_frame()
    zero = type(f["info"])()
    zero.header = f["info"].header
    f["info"] = zero
    out.append(("all-zero camera info", f))
    f = next_frame()
    f["info"].k = np.full(9, np.nan)
    out.append(("NaN intrinsics", f))
    f = next_frame()
    f["color"].height, f["color"].width = 1, 0
    f["color"].data = array.array("B")
    out.append(("empty colour image", f))
    f = next_frame()
    f["depth"].width, f["depth"].height, f["depth"].step = 2**31, 1, 2**32 - 1
    out.append(("huge depth width", f))
    dup = next_frame()
    out.append(("a good frame", dup))
    out.append(("the same stamp again", copy.deepcopy(dup)))
    out.append(("an older stamp", good_frame(T0)))
    return out


def publish(ros, pubs, frame: dict) -> None:
    for key in ("info", "depth", "color"):
        pubs[key].publish(frame[key])


@pytest.fixture
def camera(ros):
    from sensor_msgs.msg import CameraInfo, Image

    from contact_common.qos import SENSOR_DATA

    pubs = {"color": ros.publisher(Image, TOPICS["color"], SENSOR_DATA),
            "depth": ros.publisher(Image, TOPICS["depth"], SENSOR_DATA),
            "info": ros.publisher(CameraInfo, TOPICS["info"], SENSOR_DATA)}
    yield pubs
    for p in pubs.values():
        ros.destroy(p)


def warnings_in(output: str) -> int:
    return sum(1 for line in output.splitlines() if "[WARN]" in line or "[ERROR]" in line)


def test_rgbd_to_cloud_survives_malformed_frames_and_takes_the_next_good_one(ros, launch, camera):
    import time

    from sensor_msgs.msg import PointCloud2

    from contact_common.qos import SENSOR_DATA

    node = launch("rgbd_to_cloud_node", params={"organized": False})
    for topic in TOPICS.values():
        ros.wait_for_subscribers(topic, timeout=30)
    clouds = ros.subscribe(PointCloud2, "/camera/depth/color/points", SENSOR_DATA)
    ros.wait_for_publishers("/camera/depth/color/points", timeout=30)
    bad = bad_frames()
    for _what, frame in bad:
        publish(ros, camera, frame)
        time.sleep(0.05)
    good = good_frame(T0 + 10**10)
    deadline = time.monotonic() + 20
    while time.monotonic() < deadline and not any(c.header.stamp == to_stamp(T0 + 10**10) for c in clouds.messages):
        publish(ros, camera, good)  # sensor-data QoS: a frame may be dropped, the next one must be taken
        time.sleep(0.3)
    ros.unsubscribe(clouds)
    assert node.alive(), node.output()[-3000:]
    stamps = [c.header.stamp for c in clouds.messages]
    assert to_stamp(T0 + 10**10) in stamps, f"the good frame after the bad ones gave no cloud: {node.output()[-2000:]}"
    cloud = next(c for c in clouds.messages if c.header.stamp == to_stamp(T0 + 10**10))
    assert cloud.width * cloud.height == W * H
    assert warnings_in(node.output()) < len(bad), node.output()[-3000:]


def test_segmentation_node_survives_malformed_frames_and_segments_the_next_good_one(ros, launch, camera):
    import time

    from contact_interfaces.msg import ErrorCode
    from contact_interfaces.srv import SegmentObjects

    node = launch("segmentation_node", params={"detector": "geometric", "prompts": ["*"],
                                               "camera_pose": [0.0, 0.0, 0.8, 1.0, 0.0, 0.0, 0.0],
                                               "publish_objects": False})
    for topic in TOPICS.values():
        ros.wait_for_subscribers(topic, timeout=30)
    bad = bad_frames()
    for _what, frame in bad:
        publish(ros, camera, frame)
        time.sleep(0.05)
        assert node.alive(), f"died on {_what}: {node.output()[-3000:]}"
    good = good_frame(T0 + 10**10)
    deadline = time.monotonic() + 20
    while True:
        publish(ros, camera, good)
        time.sleep(0.3)
        res = ros.call(SegmentObjects, "/segment_objects", SegmentObjects.Request(prompts=["*"]), timeout=20)
        if res.error_code not in (ErrorCode.NOT_READY, ErrorCode.SENSOR_DATA_INVALID) or time.monotonic() > deadline:
            break
    assert node.alive(), node.output()[-3000:]
    assert res.error_code not in (ErrorCode.NOT_READY, ErrorCode.SENSOR_DATA_INVALID), res.message
    if res.success:
        assert res.objects.header.stamp == to_stamp(T0 + 10**10), "answered from another frame than the good one"
    assert warnings_in(node.output()) < len(bad), node.output()[-3000:]

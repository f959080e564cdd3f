"""segmentation_node across processes, driven by replaying bags recorded in the simulator's topic layout.

The bags are rendered here with the simulator core (``sim_bridge.testing.simdata``: exactly what ``sim_node``
publishes: RealSense topics, ``camera/segmentation``, the latched ``sim/segmentation_table`` and
``/tf_static``) and replayed with ``contact_bag play`` into the node.  Bad input — mismatched image sizes,
missing camera info, all-invalid depth, an unknown prompt, an empty scene — must each give a clear error or an
empty result with a message, and the node must keep running.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.dds

WIDTH, HEIGHT = 320, 240
EMPTY_SCENE = """\
scene: empty
description: a bare table
table: {size_m: [0.8, 1.2], height_m: 0.75}
view: {eye: [0.9, 0.0, 1.35], target: [0.0, 0.0, 0.75], fov_deg: 55}
"""


def _visible_centroid(sim, frame, ids) -> np.ndarray:
    k = sim.intrinsics
    rows, cols = np.nonzero(np.isin(frame.segmentation, ids) & np.isfinite(frame.depth_clean_m))
    z = frame.depth_clean_m[rows, cols].astype(np.float64)
    pc = np.stack([(cols - k.cx) / k.fx * z, (rows - k.cy) / k.fy * z, z], axis=1)
    return (pc @ sim.T_base_optical[:3, :3].T + sim.T_base_optical[:3, 3]).mean(axis=0)


@pytest.fixture(scope="module")
def bags(tmp_path_factory) -> dict:
    """Every bag of the module, and the ground-truth centroids the checks need."""
    from sim_bridge.testing.simdata import SimCamera, render_frames, write_bag

    root = tmp_path_factory.mktemp("bags")
    out: dict = {}
    t0 = 1_700_000_000 * 10**9
    with SimCamera("kitchen", width=2 * WIDTH, height=2 * HEIGHT) as sim:  # the cup's handle: ~60 pixels
        frames = render_frames(sim, 3, t0_ns=t0)
        out["kitchen"] = write_bag(root / "kitchen", sim, frames)
        out["kitchen_truth"] = {
            "cup": _visible_centroid(sim, frames[-1], sim.segment_ids("cup")),
            "microwave door": _visible_centroid(sim, frames[-1], sim.segment_ids("microwave", "door")),
            "cup handle": _visible_centroid(sim, frames[-1], sim.segment_ids("cup", "handle")),
        }
    with SimCamera("tabletop", width=WIDTH, height=HEIGHT) as sim:
        frames = render_frames(sim, 3, t0_ns=t0 + 10**9)
        out["tabletop"] = write_bag(root / "tabletop", sim, frames)
        out["mug"] = _visible_centroid(sim, frames[-1], sim.segment_ids("mug"))
        out["T_base_optical"] = sim.T_base_optical
        later = render_frames(sim, 3, t0_ns=t0 + 2 * 10**9)
        out["no_info"] = write_bag(root / "no_info", sim, later, include=("color", "depth", "tf_static"))
        later = render_frames(sim, 3, t0_ns=t0 + 3 * 10**9)
        out["mismatched"] = write_bag(
            root / "mismatched", sim, later, include=("color", "depth", "info", "tf_static"), color_size=(160, 120)
        )
        later = render_frames(sim, 3, t0_ns=t0 + 4 * 10**9)
        out["no_depth"] = write_bag(
            root / "no_depth", sim, later, include=("color", "depth", "info", "tf_static"),
            depth_override=np.zeros((HEIGHT, WIDTH), np.uint16),
        )
        later = render_frames(sim, 3, t0_ns=t0 + 6 * 10**9)
        out["tabletop_late"] = write_bag(root / "tabletop_late", sim, later, include=("color", "depth", "info",
                                                                                        "tf_static"))
    scene = root / "empty.yaml"
    scene.write_text(EMPTY_SCENE)
    with SimCamera(str(scene), width=WIDTH, height=HEIGHT, view=((0.9, 0.0, 1.35), (0.0, 0.0, 0.75), 55.0)) as sim:
        frames = render_frames(sim, 3, t0_ns=t0 + 5 * 10**9)
        out["empty"] = write_bag(root / "empty", sim, frames, include=("color", "depth", "info", "tf_static"))
    return out


def play(launch, bag: Path, topics: tuple[str, ...] = ()) -> None:
    """Replay a bag into the graph and wait until the player is done."""
    args = ["play", str(bag), "--wait-for-subscribers", "20"]
    if topics:
        args += ["--topics", *topics]
    player = launch("contact_bag", *args)
    assert player.wait(60) == 0, player.output()


def segment(ros, prompts, max_per_prompt: int = 1):
    from contact_interfaces.srv import SegmentObjects

    request = SegmentObjects.Request(prompts=list(prompts), max_per_prompt=max_per_prompt)
    return ros.call(SegmentObjects, "/segment_objects", request, timeout=30.0)


def segment_until(ros, prompts, done, timeout: float = 30.0):
    """Ask until the answer satisfies ``done`` (the node may still be taking the bag's last frames in)."""
    deadline = time.monotonic() + timeout
    while True:
        response = segment(ros, prompts)
        if done(response) or time.monotonic() > deadline:
            return response
        time.sleep(0.2)


def check_cloud(obj) -> None:
    from contact_common.conversions import cloud_xyz_normals

    pts, normals = cloud_xyz_normals(obj.cloud)
    assert pts.shape == (2048, 3) and normals.shape == (2048, 3)
    assert obj.header.frame_id == "base_link" and obj.cloud.header.frame_id == "base_link"
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0, atol=1e-3)
    assert 0.0 < obj.score <= 1.0
    assert min(obj.size.x, obj.size.y, obj.size.z) > 0.0


def centroid(obj) -> np.ndarray:
    return np.array([obj.pose.position.x, obj.pose.position.y, obj.pose.position.z])


def test_ground_truth_objects_and_parts_from_a_kitchen_bag(bags, ros, launch):
    from contact_common.qos import RELIABLE
    from contact_interfaces.msg import ErrorCode, ObjectCloudArray

    objects = ros.subscribe(ObjectCloudArray, "/objects", RELIABLE)
    node = launch(
        "segmentation_node", params={"detector": "ground_truth", "prompts": ["cup", "microwave door"]}
    )
    ros.wait_for_publishers("/objects", timeout=30)
    play(launch, bags["kitchen"])
    msg = objects.wait_for(1, timeout=60)[-1]
    ros.unsubscribe(objects)
    labels = [o.label for o in msg.objects]
    assert labels == ["cup", "microwave door"], labels
    for obj in msg.objects:
        check_cloud(obj)
    truth = bags["kitchen_truth"]
    assert np.linalg.norm(centroid(msg.objects[0]) - truth["cup"]) < 0.01
    assert np.linalg.norm(centroid(msg.objects[1]) - truth["microwave door"]) < 0.01

    response = segment(ros, ["door handle", "the handle of the cup", "unicorn"])
    assert response.success and response.error_code == ErrorCode.SUCCESS, response.message
    found = {o.label: o for o in response.objects.objects}
    assert set(found) == {"door handle", "the handle of the cup"}, response.message
    assert found["door handle"].id in ("microwave/handle", "fridge/handle")
    assert found["the handle of the cup"].id == "cup/handle"
    assert np.linalg.norm(centroid(found["the handle of the cup"]) - truth["cup handle"]) < 0.01
    assert "unicorn" in response.message and "no object or part" in response.message
    assert node.alive()


def test_geometric_backend_on_a_tabletop_bag(bags, ros, launch):
    from contact_common.qos import RELIABLE
    from contact_interfaces.msg import ObjectCloudArray

    objects = ros.subscribe(ObjectCloudArray, "/objects", RELIABLE)
    node = launch("segmentation_node", params={"detector": "geometric", "prompts": ["*"]})
    ros.wait_for_publishers("/objects", timeout=30)
    play(launch, bags["tabletop"], topics=("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                                           "/camera/color/camera_info", "/tf_static"))
    msg = objects.wait_for(1, timeout=60)[-1]
    ros.unsubscribe(objects)
    assert len(msg.objects) == 5, [o.label for o in msg.objects]
    for obj in msg.objects:
        check_cloud(obj)
    assert len({o.id for o in msg.objects}) == 5

    response = segment(ros, ["red mug"])
    assert response.success, response.message
    (mug,) = response.objects.objects
    assert mug.label == "red mug"
    assert np.linalg.norm(centroid(mug) - bags["mug"]) < 0.01
    assert node.alive()


def test_bad_input_is_answered_and_the_node_keeps_running(bags, ros, launch):
    from contact_interfaces.msg import ErrorCode

    topics = ("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw", "/camera/color/camera_info",
              "/tf_static")
    node = launch("segmentation_node", params={"detector": "geometric", "prompts": ["*"]})

    # Nothing yet.
    response = segment(ros, ["cup"])
    assert response.error_code == ErrorCode.NOT_READY and "nothing received" in response.message

    # Missing camera info: colour and depth arrive, no frame can be synchronised.
    play(launch, bags["no_info"], topics=("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                                          "/tf_static"))
    response = segment_until(ros, ["cup"], lambda r: "camera_info" in r.message)
    assert response.error_code == ErrorCode.NOT_READY, response.message
    assert "camera/color/camera_info" in response.message and not response.success

    # Colour and depth of different sizes.
    play(launch, bags["mismatched"], topics=topics)
    response = segment_until(ros, ["cup"], lambda r: r.error_code == ErrorCode.SENSOR_DATA_INVALID)
    assert response.error_code == ErrorCode.SENSOR_DATA_INVALID, response.message
    assert "colour is 160x120 but depth is 320x240" in response.message

    # Depth with no valid pixel.
    play(launch, bags["no_depth"], topics=topics)
    response = segment_until(ros, ["cup"], lambda r: "no valid pixel" in r.message)
    assert response.error_code == ErrorCode.SENSOR_DATA_INVALID, response.message
    assert "depth has no valid pixel" in response.message

    # An empty table: an empty result that says so.
    play(launch, bags["empty"], topics=topics)
    response = segment_until(ros, ["*"], lambda r: r.success)
    assert response.success and response.error_code == ErrorCode.SUCCESS, response.message
    assert len(response.objects.objects) == 0 and "nothing stands on the table" in response.message

    # A good frame again: the node still serves, and right.
    play(launch, bags["tabletop_late"], topics=topics)
    response = segment_until(ros, ["red mug"], lambda r: r.success and len(r.objects.objects) == 1)
    assert response.success and len(response.objects.objects) == 1, response.message

    # A prompt the backend cannot ground: empty, with what it does understand.
    response = segment(ros, ["unicorn"])
    assert response.success and len(response.objects.objects) == 0, response.message
    assert "cannot ground 'unicorn'" in response.message
    assert node.alive(), node.output()
    assert "Traceback" not in node.output()


def test_camera_pose_from_parameters_and_a_missing_model(bags, ros, launch):
    """A calibrated camera pose given as a parameter replaces /tf_static; open_vocab without weights answers
    MODEL_UNAVAILABLE (and keeps running) instead of dying."""
    from contact_geometry.rotations import matrix_to_quaternion
    from contact_interfaces.msg import ErrorCode

    T = bags["T_base_optical"]
    pose = [*T[:3, 3].tolist(), *matrix_to_quaternion(T[:3, :3]).tolist()]
    node = launch("segmentation_node", params={"detector": "geometric", "prompts": ["*"], "camera_pose": pose})
    play(launch, bags["tabletop"], topics=("/camera/color/image_raw", "/camera/aligned_depth_to_color/image_raw",
                                           "/camera/color/camera_info"))  # no /tf_static
    response = segment_until(ros, ["red mug"], lambda r: r.success and len(r.objects.objects) == 1)
    assert response.success and len(response.objects.objects) == 1, response.message
    assert np.linalg.norm(centroid(response.objects.objects[0]) - bags["mug"]) < 0.01
    node.stop()

    node = launch("segmentation_node", params={"detector": "open_vocab", "detector_model": ""})
    response = segment(ros, ["red mug"])
    assert response.error_code == ErrorCode.MODEL_UNAVAILABLE and not response.success
    assert "detector_model is not set" in response.message or "needs transformers" in response.message
    assert node.alive() and "Traceback" not in node.output()

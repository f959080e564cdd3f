"""Prompts, attributes, the ground-truth backend on a synthetic table, the static transform tree, messages."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.conversions import Intrinsics
from contact_perception.core.cloud import RgbdFrame, StageTimer
from contact_perception.core.ground_truth import GroundTruthBackend, parse_link_parents
from contact_perception.core.pipeline import Perception
from contact_perception.core.prompts import (
    COLOURS,
    Candidate,
    colour_names,
    name_words,
    parse_prompt,
    rank_scores,
)
from contact_perception.core.transforms import StaticTransforms


def test_prompts_split_into_names_and_attributes():
    p = parse_prompt("the handle of the cup")
    assert p.words == ("handle", "cup") and not p.has_attributes
    p = parse_prompt("Small red mug on the left")
    assert p.words == ("cup",) and p.colours == ("red",) and p.size == "small" and p.positions == ("left",)
    p = parse_prompt("the biggest grey box")
    assert p.rank == ("volume", True) and p.colours == ("grey",) and p.words == ("box",)
    assert parse_prompt("the thing").generic and parse_prompt("*").everything
    assert name_words("milk_box") == {"milk", "box"} and name_words("blob_607") == {"blob"}
    assert name_words("baseLink") == {"body", "link"}  # "base" is a synonym of "body"


def test_colour_names_of_plain_and_shaded_colours():
    rgb = np.array([
        [200, 30, 30], [230, 120, 20], [230, 220, 30], [40, 170, 60], [40, 80, 200], [120, 40, 170],
        [240, 130, 200], [120, 80, 40], [235, 235, 235], [130, 130, 130], [15, 15, 15],
    ], np.uint8)
    assert [COLOURS[i] for i in colour_names(rgb)] == list(COLOURS)


def test_position_words_rank_within_the_candidates_that_fit():
    def cand(u, colour):
        return Candidate(key=f"{colour}{u}", label="", pixels=100, centre_px=(u, 50.0), depth_m=1.0,
                         colours={colour: 1.0})

    cands = [cand(10, "white"), cand(50, "red"), cand(90, "white"), cand(130, "red")]
    p = parse_prompt("white cup on the right")
    base = np.array([1.0, 0.05, 1.0, 0.05])  # colour fit
    scores = rank_scores(p, cands, base) * base
    assert int(np.argmax(scores)) == 2  # the rightmost *white* one, not the rightmost of all


# ----------------------------------------------------------------------------------------------- ground truth

BODY, LINK = 1, 1 << 24


def seg_id(body: int, link: int) -> int:
    return body | ((link + 1) << 24)


TABLE = [
    (seg_id(1, -1), "microwave", "body"), (seg_id(1, 0), "microwave", "door"), (seg_id(1, 1), "microwave", "handle"),
    (seg_id(2, -1), "cup", "body"), (seg_id(2, 0), "cup", "handle"),
    (seg_id(3, -1), "fridge", "body"), (seg_id(3, 0), "fridge", "door"), (seg_id(3, 1), "fridge", "handle"),
    (seg_id(4, -1), "robot", "base_link"), (seg_id(5, -1), "table", "body"),
]  # fmt: skip


@pytest.fixture
def gt_frame() -> RgbdFrame:
    """Blocks of ids on a 120x160 image at 1 m; the fridge's handle is not in view."""
    seg = np.full((120, 160), seg_id(5, -1), np.int32)
    blocks = {
        (seg_id(1, -1)): (slice(10, 50), slice(10, 60)),
        (seg_id(1, 0)): (slice(50, 90), slice(10, 60)),
        (seg_id(1, 1)): (slice(60, 80), slice(62, 66)),
        (seg_id(2, -1)): (slice(60, 90), slice(100, 120)),
        (seg_id(2, 0)): (slice(65, 80), slice(121, 126)),
        (seg_id(3, -1)): (slice(0, 30), slice(130, 160)),
        (seg_id(4, -1)): (slice(100, 120), slice(0, 40)),
    }
    depth = np.full((120, 160), 1.2, np.float32)
    rgb = np.full((120, 160, 3), 120, np.uint8)
    for value, (rs, cs) in blocks.items():
        seg[rs, cs] = value
        depth[rs, cs] = 1.0
    rgb[seg == seg_id(2, -1)] = (30, 60, 200)  # a blue cup
    intr = Intrinsics.from_fov(160, 120, np.deg2rad(50.0))
    return RgbdFrame(rgb, depth, intr, np.eye(4), segmentation=seg)


def gt_backend() -> GroundTruthBackend:
    backend = GroundTruthBackend(parse_link_parents(["handle:door"]))
    backend.set_table(TABLE)
    return backend


def test_ground_truth_parts_resolve_through_link_names_and_parents(gt_frame):
    backend = gt_backend()
    seg = gt_frame.segmentation
    prompts = [parse_prompt(t) for t in ("microwave door", "door handle", "the handle of the cup", "mug")]
    result = backend.segment(gt_frame, prompts, 1, StageTimer())
    got = {d.prompt: d for d in result.detections}
    assert got["microwave door"].key == "microwave/door"
    door = got["microwave door"].region.full(seg.shape)
    # The door carries its handle (a child link), not the body.
    assert door[seg == seg_id(1, 0)].all() and door[seg == seg_id(1, 1)].all() and not door[seg == seg_id(1, -1)].any()
    assert got["door handle"].key == "microwave/handle"  # the fridge's handle is out of view; the cup's is not a door's
    assert got["the handle of the cup"].key == "cup/handle"
    assert got["mug"].key == "cup"  # a synonym
    cup = got["mug"].region.full(seg.shape)
    assert cup[seg == seg_id(2, 0)].all()  # an object is all of its links


def test_ground_truth_unknown_invisible_excluded_and_everything(gt_frame):
    backend = gt_backend()
    prompts = [parse_prompt(t) for t in ("unicorn", "fridge handle", "robot", "*", "blue thing")]
    result = backend.segment(gt_frame, prompts, 1, StageTimer())
    assert "no object or part of that name" in result.unmatched["unicorn"]
    assert "microwave" in result.unmatched["unicorn"]  # the message lists what there is
    assert "not visible" in result.unmatched["fridge handle"]
    assert "robot" in result.unmatched  # excluded objects are never returned
    everything = sorted(d.key for d in result.detections if d.prompt == "*")
    assert everything == ["cup", "fridge", "microwave", "table"]
    (blue,) = [d for d in result.detections if d.prompt == "blue thing"]
    assert blue.key == "cup"


def test_ground_truth_needs_its_table_and_the_pipeline_says_so(gt_frame):
    from contact_common.errors import ContactError

    perception = Perception(GroundTruthBackend())
    with pytest.raises(ContactError) as err:
        perception.run(gt_frame, ["cup"])
    assert err.value.code == 4 and "segmentation table" in err.value.message  # NOT_READY
    perception = Perception(gt_backend())
    result = perception.run(gt_frame, ["cup", "unicorn"], max_per_prompt=2)
    assert [o.label for o in result.objects] == ["cup"]
    assert "no match for 'unicorn'" in result.message
    with pytest.raises(ContactError):
        perception.run(gt_frame, ["  "])
    with pytest.raises(ValueError):
        parse_link_parents(["handle"])


# ----------------------------------------------------------------------------------------------- transforms


def _T(x=0.0, y=0.0, z=0.0, yaw=0.0) -> np.ndarray:
    T = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    T[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    T[:3, 3] = (x, y, z)
    return T


def test_static_transforms_chain_and_invert():
    tf = StaticTransforms()
    tf.set("world", "base_link", _T(-0.6, 0, 0.75))
    tf.set("base_link", "camera", _T(0.1, 0.2, 0.5, 0.3))
    tf.set("world", "table", _T(0, 0, 0.7))
    assert np.allclose(tf.lookup("base_link", "camera"), _T(0.1, 0.2, 0.5, 0.3))
    assert np.allclose(tf.lookup("camera", "base_link"), np.linalg.inv(_T(0.1, 0.2, 0.5, 0.3)))
    assert np.allclose(tf.lookup("table", "camera"), np.linalg.inv(_T(0, 0, 0.7)) @ _T(-0.6, 0, 0.75)
                       @ _T(0.1, 0.2, 0.5, 0.3))
    assert tf.lookup("base_link", "elsewhere") is None
    tf.set("base_link", "camera", _T(0.0, 0.0, 1.0))  # a newer transform replaces the old one
    assert np.allclose(tf.lookup("base_link", "/camera"), _T(0, 0, 1.0))
    with pytest.raises(ValueError):
        tf.set("a", "a", np.eye(4))


# ----------------------------------------------------------------------------------------------- messages


def test_messages_round_trip_and_bad_images():
    from contact_common.conversions import array_to_image, cloud_xyz_normals, intrinsics_to_camera_info
    from contact_common.errors import ContactError
    from contact_perception.core.cloud import CloudParams
    from contact_perception.messages import frame_from_messages, object_cloud_array

    intr = Intrinsics.from_fov(160, 120, np.deg2rad(50.0), frame_id="cam")
    rgb = np.zeros((120, 160, 3), np.uint8)
    rgb[..., 2] = 255  # blue in RGB
    depth = np.full((120, 160), 1000, np.uint16)
    color = array_to_image(rgb[..., ::-1].copy(), "bgr8", "cam", 5)
    frame = frame_from_messages(color, array_to_image(depth, "16UC1", "cam", 5), intrinsics_to_camera_info(intr, 5),
                                np.eye(4), "base_link", (0.1, 4.0))
    assert frame.rgb[0, 0].tolist() == [0, 0, 255] and np.allclose(frame.depth_m, 1.0) and frame.stamp_ns == 5
    with pytest.raises(ContactError) as err:
        frame_from_messages(array_to_image(depth, "mono16", "cam"), array_to_image(depth, "16UC1", "cam"),
                            intrinsics_to_camera_info(intr), np.eye(4), "base_link", (0.1, 4.0))
    assert "colour encoding" in err.value.message
    info = intrinsics_to_camera_info(intr)
    info.k = [0.0] * 9
    with pytest.raises(ContactError) as err:
        frame_from_messages(color, array_to_image(depth, "16UC1", "cam"), info, np.eye(4), "base_link", (0.1, 4.0))
    assert "camera info" in err.value.message and "not calibrated" in err.value.message

    seg = np.zeros((120, 160), np.int32)
    seg[40:80, 50:100] = 7
    frame.segmentation = seg
    frame.depth_m[seg == 7] = 0.8
    backend = GroundTruthBackend()
    backend.set_table([(7, "box", "body")])
    result = Perception(backend, CloudParams(num_points=300)).run(frame, ["box"])
    msg = object_cloud_array(result.objects, "base_link", color.header.stamp)
    (obj,) = msg.objects
    assert obj.label == "box" and obj.id == "box" and 0 < obj.score <= 1
    pts, normals = cloud_xyz_normals(obj.cloud)
    assert pts.shape == (300, 3) and obj.cloud.header.frame_id == "base_link"
    assert np.allclose(normals, (0, 0, -1), atol=0.05)  # a plane facing the camera
    assert msg.header.stamp.nanosec == 5
    assert obj.size.x > 0.1 and obj.size.z >= 0.0


def test_request_prompts_blank_only_is_refused_not_answered_for_the_standing_prompts():
    from contact_common.errors import ContactError, error_code
    from contact_perception.messages import request_prompts

    assert request_prompts([], ["cup"]) == ["cup"]
    assert request_prompts(["mug", " ", ""], ["cup"]) == ["mug"]
    for blank in ([""], [" ", "\t"]):  # found by fuzzing: these were answered with the standing prompts' objects
        with pytest.raises(ContactError) as info:
            request_prompts(blank, ["cup"])
        assert info.value.code == error_code("INVALID_INPUT") and "every prompt is blank" in info.value.message

"""ROS messages ↔ the perception core: images in, ``ObjectCloudArray`` out (no rclpy; message packages only).

Used by ``segmentation_node`` and by the benches, so both time the same conversions.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from contact_common.conversions import (
    camera_info_to_intrinsics,
    depth_to_meters,
    image_to_array,
    matrix_to_pose,
    points_to_cloud,
)
from contact_common.errors import ContactError
from contact_perception.core.cloud import RgbdFrame
from contact_perception.core.pipeline import LabelledCloud
from contact_perception.core.projection import clip_depth


def frame_from_messages(
    color: Any,
    depth: Any,
    info: Any,
    T_base_camera: np.ndarray,
    base_frame: str,
    depth_range_m: tuple[float, float],
    segmentation: Any | None = None,
) -> RgbdFrame:
    """Colour (rgb8/bgr8/rgba8/bgra8), aligned depth (16UC1 mm, 32FC1 m), camera info (and the simulator's 32SC1
    segmentation) → :class:`RgbdFrame`; raises ``ContactError(SENSOR_DATA_INVALID)`` saying what is wrong."""
    from contact_common.conversions import stamp_to_ns

    try:
        intrinsics = camera_info_to_intrinsics(info)
    except ValueError as exc:
        raise ContactError("SENSOR_DATA_INVALID", f"camera info: {exc}") from None
    try:
        rgb = image_to_array(color)
    except ValueError as exc:
        raise ContactError("SENSOR_DATA_INVALID", f"colour image: {exc}") from None
    encoding = color.encoding
    if encoding in ("bgr8", "bgra8"):
        rgb = rgb[..., 2::-1]
    elif encoding not in ("rgb8", "rgba8"):
        raise ContactError("SENSOR_DATA_INVALID", f"colour encoding {encoding!r} is not rgb8, bgr8, rgba8 or bgra8")
    try:
        depth_m = clip_depth(depth_to_meters(depth), *depth_range_m)
    except ValueError as exc:
        raise ContactError("SENSOR_DATA_INVALID", f"depth image: {exc}") from None
    seg = None
    if segmentation is not None:
        if segmentation.encoding != "32SC1":
            raise ContactError("SENSOR_DATA_INVALID", f"segmentation must be 32SC1, got {segmentation.encoding!r}")
        seg = image_to_array(segmentation)
    return RgbdFrame(
        rgb=np.ascontiguousarray(rgb[..., :3]),
        depth_m=depth_m,
        intrinsics=intrinsics,
        T_base_camera=np.asarray(T_base_camera, dtype=np.float64),
        stamp_ns=stamp_to_ns(color.header.stamp),
        base_frame=base_frame,
        segmentation=seg,
    )


def object_cloud_array(objects: Sequence[LabelledCloud], frame_id: str, stamp: Any) -> Any:
    """Labelled clouds → ``contact_interfaces/ObjectCloudArray`` (every cloud, pose and size in ``frame_id``)."""
    from geometry_msgs.msg import Vector3

    from contact_interfaces.msg import ObjectCloud, ObjectCloudArray

    out = ObjectCloudArray()
    out.header.frame_id = frame_id
    out.header.stamp = stamp
    for obj in objects:
        c = obj.cloud
        msg = ObjectCloud()
        msg.header = out.header
        msg.id = obj.id
        msg.label = obj.label
        msg.score = float(np.clip(obj.score, 0.0, 1.0))
        msg.cloud = points_to_cloud(c.points, frame_id, stamp, normals=c.normals)
        msg.pose = matrix_to_pose(c.pose)
        sx, sy, sz = (float(v) for v in c.size)
        msg.size = Vector3(x=sx, y=sy, z=sz)
        out.objects.append(msg)
    return out


def objects_cloud(objects: Sequence[LabelledCloud], frame_id: str, stamp: Any) -> Any:
    """Every labelled cloud in one PointCloud2 for viewers (Foxglove, RViz): x, y, z, normal_x/y/z and ``object``,
    the index of the cloud's object in ``objects`` (as float32; colour by it). No objects: an empty cloud."""
    points = [obj.cloud.points for obj in objects]
    normals = [obj.cloud.normals for obj in objects]
    index = [np.full(len(p), i, np.float32) for i, p in enumerate(points)]
    if not points:
        points, normals, index = [np.zeros((0, 3), np.float32)], [np.zeros((0, 3), np.float32)], [np.zeros(0)]
    return points_to_cloud(np.concatenate(points), frame_id, stamp, normals=np.concatenate(normals),
                           object=np.concatenate(index))


def request_prompts(prompts: Sequence[str], standing: Sequence[str]) -> list[str]:
    """A ``segment_objects`` request's prompts: none = the standing prompts; blank ones are dropped, and a request
    of blank prompts only is refused (it would otherwise be answered, silently, for the standing prompts)."""
    given = [str(x) for x in prompts]
    kept = [x for x in given if x.strip()]
    if given and not kept:
        raise ContactError("INVALID_INPUT", f"every prompt is blank ({given!r}); send no prompts for the standing "
                           f"prompts {list(standing)}")
    return kept or list(standing)

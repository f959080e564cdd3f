"""rgbd_to_cloud_node: registered RGB-D + camera info → coloured PointCloud2.

The stack's counterpart of depth_image_proc's ``point_cloud_xyzrgb``: colour, aligned depth
and the colour camera info (published with every frame, as RealSense does) are grouped by
stamp, the depth back-projected with that frame's intrinsics, and every point coloured by its
pixel.  Frames that cannot be used (no camera info yet,
sizes that disagree, an unknown encoding) are skipped with a throttled warning and
counted; the node keeps running.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2

from contact_common.conversions import (
    camera_info_to_intrinsics,
    depth_to_meters,
    image_to_array,
    pack_rgb,
    points_to_cloud,
)
from contact_common.node import (
    Endpoint,
    NodeInterface,
    Param,
    declare_parameters,
    declared_publisher,
    declared_subscription,
    main_for,
    read_parameters,
)
from contact_common.sync import ApproximateSync
from contact_perception.core.projection import backproject, clip_depth

INTERFACE = NodeInterface(
    package="contact_perception",
    executable="rgbd_to_cloud_node",
    node_name="rgbd_to_cloud",
    summary="registered RGB-D + camera info -> x,y,z,rgb PointCloud2 in the colour optical frame",
    parameters=(
        Param("slop_s", 0.01, "largest stamp difference [s] between the colour, depth and info of one frame"),
        Param("queue_size", 10, "frames kept per input while waiting for its partner"),
        Param("organized", True, "publish an organised (H x W) cloud with NaN for missing depth; else only valid"),
        Param("min_depth_m", 0.05, "depth below this [m] is treated as no return"),
        Param("max_depth_m", 10.0, "depth beyond this [m] is treated as no return"),
    ),
    subscriptions=(
        Endpoint("camera/color/image_raw", "sensor_msgs/Image", "colour image (rgb8 or bgr8)", "sensor_data"),
        Endpoint(
            "camera/aligned_depth_to_color/image_raw",
            "sensor_msgs/Image",
            "depth aligned to colour (16UC1 mm or 32FC1 m)",
            "sensor_data",
        ),
        Endpoint(
            "camera/color/camera_info",
            "sensor_msgs/CameraInfo",
            "intrinsics of the colour camera, with every frame",
            "sensor_data",
        ),
    ),
    publications=(
        Endpoint("camera/depth/color/points", "sensor_msgs/PointCloud2", "x,y,z,rgb float32 points", "sensor_data"),
    ),
)


class RgbdToCloudNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        p = read_parameters(self, INTERFACE)
        self._organized = bool(p["organized"])
        self._depth_range = (float(p["min_depth_m"]), float(p["max_depth_m"]))
        self.frames_published = 0
        self.frames_skipped = 0

        self._sync = ApproximateSync(3, self._on_frame, slop_s=float(p["slop_s"]), queue_size=int(p["queue_size"]))
        for index, (topic, kind) in enumerate(
            (("camera/color/image_raw", Image), ("camera/aligned_depth_to_color/image_raw", Image),
             ("camera/color/camera_info", CameraInfo))
        ):
            declared_subscription(self, INTERFACE, topic, kind, self._sync.input(index))
        self._pub = declared_publisher(self, INTERFACE, "camera/depth/color/points", PointCloud2)

    def _skip(self, why: str) -> None:
        self.frames_skipped += 1
        self.get_logger().warning(f"frame skipped: {why}", throttle_duration_sec=2.0)

    def _on_frame(self, color: Image, depth: Image, info: CameraInfo) -> None:
        try:
            intrinsics = camera_info_to_intrinsics(info)
            rgb = image_to_array(color)
            depth_m = clip_depth(depth_to_meters(depth), *self._depth_range)
        except ValueError as exc:
            self._skip(str(exc))
            return
        if color.encoding.startswith("bgr"):
            rgb = rgb[..., 2::-1]
        elif color.encoding not in ("rgb8", "rgba8"):
            self._skip(f"colour encoding {color.encoding!r} is not rgb8/bgr8")
            return
        if rgb.shape[:2] != depth_m.shape:
            self._skip(f"colour is {rgb.shape[1]}x{rgb.shape[0]} but depth is {depth_m.shape[1]}x{depth_m.shape[0]}")
            return
        try:
            points = backproject(depth_m, intrinsics)
        except ValueError as exc:
            self._skip(str(exc))
            return
        packed = pack_rgb(np.ascontiguousarray(rgb[..., :3]).reshape(-1, 3)).reshape(depth_m.shape)
        if not self._organized:
            valid = np.isfinite(depth_m)
            points, packed = points[valid], packed[valid]
        cloud = points_to_cloud(points, color.header.frame_id, color.header.stamp, rgb=packed)
        self._pub.publish(cloud)
        self.frames_published += 1


main = main_for(RgbdToCloudNode)


if __name__ == "__main__":
    raise SystemExit(main())

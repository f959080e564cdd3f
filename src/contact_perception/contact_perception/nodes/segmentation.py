"""segmentation_node: RGB-D + text prompts → one labelled point cloud per object or object part.

Colour, aligned depth and camera info (and, for the ``ground_truth`` backend, the simulator's
``camera/segmentation``) are grouped by stamp with the stack's approximate-time synchroniser.  Each
synchronised frame is segmented for the standing prompts (parameter ``prompts``) and published on ``objects``;
``segment_objects`` answers other prompts on the latest synchronised frame.  Every object: 2048 points with
outward normals in ``base_frame``, the object frame (centroid + principal axes) and its box size.  The last
answer's clouds are also latched on ``~/clouds`` as one PointCloud2 (field ``object``: the index) for viewers.

The camera's pose in ``base_frame`` comes from ``/tf_static`` (``sim_node`` publishes ``world`` → ``base_link``
→ ``camera_color_optical_frame``; a real cell's calibration can be published there too) unless ``camera_pose``
gives it (``[x, y, z, qx, qy, qz, qw]`` of the colour optical frame in ``base_frame``, from a hand-eye
calibration), which then wins.

Frames that cannot be used (no camera info, sizes that disagree, no valid depth, no camera pose yet) are
skipped with a throttled warning and answered with an error by the service; the node keeps running.
"""

from __future__ import annotations

from typing import Any

from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, Image, PointCloud2
from tf2_msgs.msg import TFMessage

from contact_common.errors import ContactError
from contact_common.node import (
    NodeStartError,
    declare_parameters,
    declared_publisher,
    declared_subscription,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_common.sync import ApproximateSync
from contact_interfaces.msg import ObjectCloudArray, SegmentationTable
from contact_interfaces.srv import SegmentObjects
from contact_perception.core.detectors import camera_pose, cloud_params, make_backend
from contact_perception.core.pipeline import Perception
from contact_perception.latest_frame import LatestFrame
from contact_perception.messages import object_cloud_array, objects_cloud, request_prompts
from contact_perception.nodes.segmentation_interface import INTERFACE, TOPICS


class SegmentationNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        p = read_parameters(self, INTERFACE)
        try:
            self.cloud_params = cloud_params(p)
            fixed_pose = camera_pose(p["camera_pose"])
            self.backend, self.backend_error = make_backend(p), None
        except ValueError as exc:
            raise NodeStartError(str(exc)) from None
        except ContactError as exc:  # the node runs; the service answers with the reason
            self.backend, self.backend_error = None, exc
            self.get_logger().error(f"{p['detector']} backend unavailable: {exc.message}")
        self.perception = Perception(self.backend, self.cloud_params) if self.backend is not None else None
        self.base_frame = str(p["base_frame"])
        self.prompts = [str(x) for x in p["prompts"] if str(x).strip()]
        self.max_per_prompt = max(1, int(p["max_per_prompt"]))
        self.needs_segmentation = p["detector"] == "ground_truth"
        self.latest = LatestFrame([INTERFACE.subscription(t).name for t in TOPICS], self.base_frame,
                                  (float(p["min_depth_m"]), float(p["max_depth_m"])), fixed_pose,
                                  self.needs_segmentation)
        self.frames_processed = 0
        self.frames_skipped = 0

        inputs = list(zip(TOPICS, (Image, Image, CameraInfo, Image), self.latest.inputs, strict=False))
        self._sync = ApproximateSync(len(inputs), self._on_frame, slop_s=float(p["slop_s"]),
                                     queue_size=int(p["queue_size"]))
        for index, (topic, kind, key) in enumerate(inputs):
            declared_subscription(self, INTERFACE, topic, kind, self.latest.counted(key, self._sync.input(index)))
        if self.needs_segmentation:
            declared_subscription(self, INTERFACE, "sim/segmentation_table", SegmentationTable, self._on_table)
        if fixed_pose is None:
            declared_subscription(self, INTERFACE, "/tf_static", TFMessage, self._on_tf)
        self._pub = declared_publisher(self, INTERFACE, "objects", ObjectCloudArray)
        self._clouds = declared_publisher(self, INTERFACE, "~/clouds", PointCloud2)
        serve = guarded_service(self._segment, self.get_logger(), label="segment_objects")
        self.create_service(SegmentObjects, INTERFACE.service("segment_objects").name, serve)
        self.get_logger().info(
            f"detector {p['detector']}, standing prompts {self.prompts}, clouds in {self.base_frame}, camera pose "
            + ("from camera_pose" if fixed_pose is not None else "from /tf_static")
        )

    def _on_table(self, msg: Any) -> None:
        self.backend.set_table([(e.id, e.object, e.link) for e in msg.entries])
        self.get_logger().info(f"segmentation table: {len(msg.entries)} ids")

    def _on_tf(self, msg: Any) -> None:
        for problem in self.latest.add_transforms(msg.transforms):
            self.get_logger().warning(f"/tf_static: {problem}", throttle_duration_sec=5.0)

    def _on_frame(self, *msgs: Any) -> None:
        self.latest.set(msgs)
        if not (self.prompts and self.perception is not None and self.get_parameter("publish_objects").value):
            return
        try:
            result = self.perception.run(self.latest.frame(), self.prompts, self.max_per_prompt)
        except ContactError as exc:
            self.frames_skipped += 1
            self.get_logger().warning(f"frame skipped: {exc.message}", throttle_duration_sec=2.0)
            return
        except Exception as exc:  # noqa: BLE001 - a bug must not take the node down; it is reported
            self.frames_skipped += 1
            self.get_logger().error(f"frame failed: {type(exc).__name__}: {exc}", throttle_duration_sec=2.0)
            return
        self._pub.publish(object_cloud_array(result.objects, self.base_frame, msgs[0].header.stamp))
        self._clouds.publish(objects_cloud(result.objects, self.base_frame, msgs[0].header.stamp))
        self.frames_processed += 1
        if result.unmatched:
            self.get_logger().info(result.message, throttle_duration_sec=5.0)

    def _segment(self, request: Any, response: Any) -> str:
        if self.backend_error is not None:
            raise self.backend_error
        prompts = request_prompts(request.prompts, self.prompts)
        result = self.perception.run(self.latest.frame(), prompts, int(request.max_per_prompt) or 1)
        response.objects = object_cloud_array(result.objects, self.base_frame, self.latest.stamp)
        self._clouds.publish(objects_cloud(result.objects, self.base_frame, self.latest.stamp))
        return result.message


main = main_for(SegmentationNode)


if __name__ == "__main__":
    raise SystemExit(main())

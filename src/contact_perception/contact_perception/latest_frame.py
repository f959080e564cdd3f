"""The latest synchronised RGB-D messages of ``segmentation_node`` as an :class:`RgbdFrame` (no rclpy).

The messages are converted once per frame (the result, or the error saying why the frame cannot be used, is kept
for that frame); the camera pose comes from a fixed calibration or from what ``/tf_static`` said.  When there is
no frame, :meth:`LatestFrame.frame` says why: which inputs never arrived, or that their stamps never agreed.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from contact_common.conversions import transform_to_matrix
from contact_common.errors import ContactError, error_code
from contact_perception.core.cloud import RgbdFrame, check_frame
from contact_perception.core.transforms import StaticTransforms
from contact_perception.messages import frame_from_messages

INPUTS = ("colour", "depth", "camera_info", "segmentation")


class LatestFrame:
    """``topics``: the input topics in the order of :data:`INPUTS` (named in the reasons for no frame)."""

    def __init__(self, topics: Sequence[str], base_frame: str, depth_range_m: tuple[float, float],
                 fixed_pose: np.ndarray | None, with_segmentation: bool) -> None:
        self.inputs = INPUTS if with_segmentation else INPUTS[:3]
        self.topics = dict(zip(INPUTS, topics, strict=True))
        self.base_frame = base_frame
        self.depth_range_m = depth_range_m
        self.fixed_pose = fixed_pose
        self.tf = StaticTransforms()
        self.received = dict.fromkeys(INPUTS, 0)
        self._lock = threading.Lock()
        self._latest: tuple[Any, ...] | None = None
        self._converted: Any = None  # (colour message, its RgbdFrame or ContactError)

    def counted(self, key: str, feed: Callable[[Any], None]) -> Callable[[Any], None]:
        """``feed`` (the synchroniser's input of ``key``), counting what arrives for :meth:`not_ready_reason`."""

        def callback(msg: Any) -> None:
            self.received[key] += 1
            feed(msg)

        return callback

    def set(self, msgs: tuple[Any, ...]) -> None:
        """A synchronised (colour, depth, camera info[, segmentation]) tuple, the newest."""
        with self._lock:
            self._latest = msgs

    @property
    def stamp(self) -> Any:
        """The stamp of the latest colour image."""
        return self._latest[0].header.stamp

    def add_transforms(self, transforms: Sequence[Any]) -> list[str]:
        """``geometry_msgs/TransformStamped`` s of ``/tf_static``; returns why any could not be used."""
        problems = []
        for t in transforms:
            try:
                self.tf.set(t.header.frame_id, t.child_frame_id, transform_to_matrix(t))
            except ValueError as exc:
                problems.append(str(exc))
        return problems

    def camera_pose(self, camera_frame: str) -> np.ndarray:
        if self.fixed_pose is not None:
            return self.fixed_pose
        T = self.tf.lookup(self.base_frame, camera_frame)
        if T is None:
            known = ", ".join(sorted(self.tf.frames)) or "none yet"
            raise ContactError(
                "NOT_READY",
                f"no transform {self.base_frame} -> {camera_frame!r} on /tf_static (frames: {known}); publish "
                "the camera's calibration there or set camera_pose",
            )
        return T

    def frame(self) -> RgbdFrame:
        """The latest synchronised frame as an RgbdFrame (converted once per frame), or raise why there is none."""
        with self._lock:
            latest = self._latest
        if latest is None:
            raise ContactError("NOT_READY", self.not_ready_reason())
        key = latest[0]  # the colour message itself (held, so no other message can take its place)
        if self._converted is not None and self._converted[0] is key:
            cached = self._converted[1]
            if isinstance(cached, ContactError):
                raise cached
            return cached
        color, depth, info = latest[:3]
        seg = latest[3] if len(latest) > 3 else None
        try:
            T = self.camera_pose(color.header.frame_id or info.header.frame_id)
            frame = frame_from_messages(color, depth, info, T, self.base_frame, self.depth_range_m, seg)
            check_frame(frame.rgb, frame.depth_m, frame.intrinsics, frame.segmentation)
        except ContactError as exc:
            if exc.code != error_code("NOT_READY"):  # no camera pose yet: not this frame's fault, not cached
                self._converted = (key, exc)
            raise
        self._converted = (key, frame)
        return frame

    def not_ready_reason(self) -> str:
        r, inputs = self.received, self.inputs
        missing = [k for k in inputs if r[k] == 0]
        if missing:
            return "no synchronised frame yet: nothing received on " + ", ".join(self.topics[k] for k in missing) + (
                " (received " + ", ".join(f"{r[k]} {k}" for k in inputs if r[k]) + ")" if len(missing) < len(inputs)
                else "")
        return (f"no synchronised frame yet: {', '.join(f'{r[k]} {k}' for k in inputs)} received, but their stamps "
                f"never agreed within slop_s")

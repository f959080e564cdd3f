"""ROS ↔ the simulated cell (``sim_bridge.core.cell``): ``sim_node`` parameters → world and camera settings;
camera frames, static transforms, the segmentation table, object states and push results → messages (no rclpy;
message packages only).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from geometry_msgs.msg import TransformStamped, Twist
from rosgraph_msgs.msg import Clock
from tf2_msgs.msg import TFMessage

from contact_common.conversions import (
    Intrinsics,
    array_to_image,
    intrinsics_to_camera_info,
    matrix_to_pose,
    matrix_to_transform,
    point_msgs_to_array,
    to_stamp,
    vector3_msgs_to_array,
)
from contact_interfaces.msg import ObjectState, SegmentationEntry, SegmentationTable
from sim_bridge.core.camera import depth_to_millimetres
from sim_bridge.core.cell import OPTICAL_FRAME, CameraSettings, PushResult
from sim_bridge.core.cell import ObjectState as CellObjectState
from sim_bridge.core.world import WorldSpec


def _triple(p: Mapping[str, Any], name: str) -> tuple[float, float, float] | None:
    """A parameter of three numbers, or of one element for the default (``None``)."""
    value = list(p[name])
    if len(value) == 1:
        return None
    if len(value) != 3:
        raise ValueError(f"{name} needs 3 numbers (or one for the default), got {value}")
    return tuple(float(v) for v in value)


def world_spec(p: Mapping[str, Any]) -> WorldSpec:
    """``sim_node`` parameters → the world to build (``ValueError`` for unusable values)."""
    if p["depth_format"] not in ("16UC1", "32FC1"):
        raise ValueError(f"depth_format must be 16UC1 or 32FC1, got {p['depth_format']!r}")
    return WorldSpec(robot=p["robot"], scene=p["scene"], seed=int(p["seed"]),
                     robot_xyz=_triple(p, "robot_base_xyz"), robot_rpy=_triple(p, "robot_base_rpy"))


def camera_settings(p: Mapping[str, Any]) -> CameraSettings:
    return CameraSettings(int(p["camera_width"]), int(p["camera_height"]), float(p["camera_fov_deg"]),
                          _triple(p, "camera_eye"), _triple(p, "camera_target"),
                          float(p["depth_noise_std_m"]), float(p["depth_dropout"]),
                          str(p["publish_segmentation"]), str(p["renderer"]), int(p["render_mesh_budget"]))


def clock_message(time_s: float) -> Clock:
    msg = Clock()
    msg.clock = to_stamp(round(time_s * 1e9))
    return msg


def camera_messages(rgb: np.ndarray, depth_m: np.ndarray, segmentation: np.ndarray | None, intrinsics: Intrinsics,
                    depth_format: str, stamp: Any) -> dict[str, Any]:
    """One rendered frame → its messages by role: ``info``, ``color``, ``depth`` (16UC1 mm or 32FC1 m, NaN = 0)
    and, given ``segmentation``, ``segmentation`` (32SC1), all in the colour optical frame."""
    if depth_format == "16UC1":
        depth = array_to_image(depth_to_millimetres(depth_m), "16UC1", OPTICAL_FRAME, stamp)
    else:
        depth = array_to_image(np.nan_to_num(depth_m, nan=0.0), "32FC1", OPTICAL_FRAME, stamp)
    out = {
        "info": intrinsics_to_camera_info(intrinsics, stamp),
        "color": array_to_image(rgb, "rgb8", OPTICAL_FRAME, stamp),
        "depth": depth,
    }
    if segmentation is not None:
        out["segmentation"] = array_to_image(segmentation, "32SC1", OPTICAL_FRAME, stamp)
    return out


def static_transforms(world_frame: str, base_frame: str, T_world_base: np.ndarray,
                      T_world_optical: np.ndarray) -> TFMessage:
    """``world`` → ``base_link`` → ``camera_color_optical_frame``, stamped 0 (static)."""
    transforms = []
    for parent, child, T in (
        (world_frame, base_frame, T_world_base),
        (base_frame, OPTICAL_FRAME, np.linalg.inv(T_world_base) @ T_world_optical),
    ):
        msg = TransformStamped()
        msg.header.frame_id, msg.child_frame_id = parent, child
        msg.header.stamp = to_stamp(0)
        msg.transform = matrix_to_transform(T)
        transforms.append(msg)
    return TFMessage(transforms=transforms)


def segmentation_table(table: dict[int, tuple[str, str]]) -> SegmentationTable:
    """Segmentation ids → (object, link), sorted by id."""
    return SegmentationTable(
        entries=[SegmentationEntry(id=int(k), object=obj, link=link) for k, (obj, link) in sorted(table.items())]
    )


def object_state(state: CellObjectState) -> ObjectState:
    msg = ObjectState(name=state.name, body_id=state.body_id)
    msg.pose = matrix_to_pose(state.T_world_object)
    twist = Twist()
    twist.linear.x, twist.linear.y, twist.linear.z = state.linear
    twist.angular.x, twist.angular.y, twist.angular.z = state.angular
    msg.twist = twist
    msg.link_names = list(state.link_names)
    msg.joint_names = list(state.joints)
    msg.joint_positions = list(state.joints.values())
    return msg


def push_inputs(request: Any) -> tuple[np.ndarray, np.ndarray]:
    """An ``ApplyContactForces`` request's points and forces as (N, 3) arrays (world frame)."""
    return point_msgs_to_array(request.points), vector3_msgs_to_array(request.forces)


def fill_push_response(response: Any, push: PushResult) -> Any:
    """An ``ApplyContactForces`` response: start and end pose, translation, rotation vector."""
    response.start_pose = matrix_to_pose(push.T_start)
    response.end_pose = matrix_to_pose(push.T_end)
    response.translation.x, response.translation.y, response.translation.z = (float(v) for v in push.translation)
    response.rotation.x, response.rotation.y, response.rotation.z = (float(v) for v in push.rotation)
    return response

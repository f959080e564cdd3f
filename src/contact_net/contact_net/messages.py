"""ROS messages ↔ the contact network's core: ``PredictContacts`` requests in, ``ContactHeatmap`` s out.

No rclpy here (message packages only); ``heatmap_node`` is the only user.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from contact_common.conversions import (
    array_to_point_msgs,
    array_to_vector3_msgs,
    array_to_wrench,
    cloud_xyz_normals,
    from_sequence,
    points_to_cloud,
    pose_to_matrix,
    to_sequence,
)
from contact_common.errors import ContactError
from contact_interfaces.msg import ContactHeatmap
from contact_net.core.example import physics_vector
from contact_net.core.network.predictor import ContactQuery

_PHYSICS_FIELDS = ("friction", "youngs_modulus", "poisson_ratio", "stretch_stiffness", "bend_stiffness")


def physics_from_request(request: Any) -> np.ndarray:
    """The request's properties → the (6,) physics vector; NaN or 0 (the unset default) = absent."""
    values = {}
    for name in _PHYSICS_FIELDS:
        v = float(getattr(request, name))
        if math.isfinite(v) and v != 0.0:
            values[name] = v
        elif math.isinf(v):
            raise ContactError("INVALID_INPUT", f"{name} is infinite")
    return physics_vector(**values)


def query_from_request(request: Any) -> ContactQuery:
    """Request message → :class:`~contact_net.core.network.predictor.ContactQuery` (metres, the request's frame)."""
    frame = request.header.frame_id
    cloud_frame = request.object_cloud.header.frame_id
    if frame and cloud_frame and cloud_frame != frame:
        raise ContactError("UNKNOWN_FRAME", f"object_cloud is in {cloud_frame!r} but the request is in {frame!r}; "
                           "transform it first")
    try:
        points, normals = cloud_xyz_normals(request.object_cloud, remove_nans=False)  # the core decides on NaN
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"object_cloud cannot be read: {exc}") from None
    motion = from_sequence(request.point_motion, np.float64)
    pose_delta = None
    if motion.size == 0:
        motion = None
        try:
            pose_delta = pose_to_matrix(request.target_pose_delta)
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", f"target_pose_delta: {exc}") from None
    return ContactQuery(
        points=points, normals=normals, hand=request.hand, motion=motion, target_pose_delta=pose_delta,
        region_mask=from_sequence(request.region_mask, np.uint8),
        object_type=request.object_type or "rigid", physics=physics_from_request(request),
    )


def heatmap_message(proposal: Any, prediction: Any, header: Any) -> ContactHeatmap:
    """One proposal of a prediction → ``contact_interfaces/ContactHeatmap`` (on the request's points)."""
    msg = ContactHeatmap()
    msg.header = header
    msg.contact = to_sequence(proposal.contact, "float32")
    msg.force = to_sequence(proposal.force, "float32")
    msg.contact_indices = to_sequence(proposal.contact_indices, "int32")
    msg.contact_points = array_to_point_msgs(proposal.contact_points)
    msg.contact_forces = array_to_vector3_msgs(proposal.contact_forces)
    if prediction.target_wrench is not None:
        msg.target_wrench = array_to_wrench(prediction.target_wrench)
    msg.wrench_residual = float(proposal.wrench_residual)
    msg.object_scale = float(prediction.object_scale)
    msg.score = float(proposal.score)
    return msg


def heatmap_cloud(points: np.ndarray, proposal: Any, header: Any) -> Any:
    """A proposal as a viewable PointCloud2: x, y, z, contact, fx, fy, fz (the request's frame and stamp)."""
    force = proposal.force.astype(np.float32)
    return points_to_cloud(points, header.frame_id, header.stamp, contact=proposal.contact,
                           fx=force[:, 0], fy=force[:, 1], fz=force[:, 2])


def prediction_summary(prediction: Any) -> str:
    """The success message of a request: proposals, the best one's contacts and residual, inference time."""
    best = prediction.best
    residual = "" if math.isnan(best.wrench_residual) else f", wrench residual {best.wrench_residual:.3g}"
    return (f"{len(prediction.proposals)} proposals, best with {len(best.contact_indices)} contacts"
            f"{residual} ({1e3 * prediction.inference_time_s:.0f} ms)")

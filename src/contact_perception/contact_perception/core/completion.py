"""Completing a single-view object cloud by symmetry, for grasping what the camera cannot see.

One camera sees the front of an object: a hand that holds it from behind meets a surface the cloud does not
have, and every method that judges contact or penetration by the nearest cloud point (grasp refinement) then
counts fingers behind the object as inside it. Most household objects standing on a support look the same
turned half a turn about their vertical axis (boxes at any yaw, cans, bottles, cups but for the handle), so the
hidden half is estimated as the visible half turned 180° about the vertical line through the object's footprint
centre (the symmetry assumption of Bohg et al., "Mind the gap", ICRA 2011, with the half-turn instead of a
mirror plane so that a box seen at any yaw is completed onto itself):

* the axis is vertical (the up axis) through the centre of the smallest rectangle around the visible points'
  footprint. For a camera that looks down on the object (both cells of this project, and the usual table-top
  set-up) the top or the far rim is in view, so the footprint is the object's whole footprint; a camera level
  with the object sees only its front, its footprint centre lies too near the camera, and the completed object
  is shallower than the real one (never deeper);
* turned normals are the visible normals turned the same way (the front face's, towards the camera, becomes the
  back face's, away from it);
* **free-space carving**: a turned point that the camera sees through — it projects onto a pixel whose measured
  depth lies behind it by more than ``margin_m`` — contradicts the measurement and is dropped (a cup's handle
  turned onto its visible side, a point beyond the object's silhouette). Points out of the image or on pixels
  without depth are kept: nothing was measured there.

All in the base frame, metres. ROS-free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contact_common.conversions import Intrinsics

COMPLETIONS = ("none", "symmetric")


@dataclass(frozen=True)
class HalfTurn:
    """The rotation by 180° about the line through ``point`` along the unit ``axis`` (base frame)."""

    point: np.ndarray  # (3,) [m]
    axis: np.ndarray  # (3,) unit

    def _matrix(self) -> np.ndarray:
        return 2.0 * np.outer(self.axis, self.axis) - np.eye(3)

    def points(self, points: np.ndarray) -> np.ndarray:
        return (points - self.point) @ self._matrix().T + self.point

    def vectors(self, vectors: np.ndarray) -> np.ndarray:
        return vectors @ self._matrix().T


def footprint_axis(box_center: np.ndarray, up: np.ndarray) -> HalfTurn:
    """The half-turn about the vertical line (along ``up``) through ``box_center`` (3,), the centre of the box
    of the visible points whose z axis is ``up`` (``cloud.object_frame``)."""
    up = np.asarray(up, dtype=np.float64)
    return HalfTurn(np.asarray(box_center, dtype=np.float64), up / np.linalg.norm(up))


def seen_through(points: np.ndarray, depth_m: np.ndarray, intrinsics: Intrinsics, T_base_camera: np.ndarray,
                 margin_m: float) -> np.ndarray:
    """(N,) True where the camera measured a depth more than ``margin_m`` behind a point (base frame) at its
    pixel: that point would have hidden what was measured, so nothing is there."""
    T_camera_base = np.linalg.inv(T_base_camera)
    pc = points @ T_camera_base[:3, :3].T + T_camera_base[:3, 3]
    z = pc[:, 2]
    out = np.zeros(len(points), dtype=bool)
    front = z > 1e-6
    u = np.full(len(points), -1, dtype=np.int64)
    r = np.full(len(points), -1, dtype=np.int64)
    # Pixel centres at integer coordinates (contact_common.conversions.Intrinsics).
    u[front] = np.rint(intrinsics.fx * pc[front, 0] / z[front] + intrinsics.cx).astype(np.int64)
    r[front] = np.rint(intrinsics.fy * pc[front, 1] / z[front] + intrinsics.cy).astype(np.int64)
    h, w = depth_m.shape
    inside = front & (u >= 0) & (u < w) & (r >= 0) & (r < h)
    measured = np.full(len(points), np.nan)
    measured[inside] = depth_m[r[inside], u[inside]]
    out[inside] = np.isfinite(measured[inside]) & (measured[inside] > z[inside] + margin_m)
    return out

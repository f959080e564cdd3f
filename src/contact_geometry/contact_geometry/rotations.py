"""Rotations and rigid transforms: quaternions, roll-pitch-yaw, rotation vectors, 4x4 homogeneous matrices.

Conventions, everywhere in the stack:

- quaternions are ``(x, y, z, w)`` — ROS's (geometry_msgs/Quaternion), pybullet's and scipy's order, scalar last;
- roll-pitch-yaw is URDF's: fixed axes x, y, z, i.e. ``R = Rz(yaw) Ry(pitch) Rx(roll)``, angles in radians;
- rotation vectors are axis × angle (rad);
- a transform ``T_parent_child`` is a 4x4 float64 matrix with ``p_parent = T @ p_child``; lengths in metres.

Every function takes a single value or a stack (leading axes) where the shape says ``(..., k)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

__all__ = [
    "axis_angle_to_quaternion",
    "invert_transform",
    "matrix_to_pose",
    "matrix_to_quaternion",
    "matrix_to_rotation_vector",
    "matrix_to_rpy",
    "pose_matrix",
    "quaternion_multiply",
    "quaternion_to_matrix",
    "random_quaternions",
    "rotation_angle",
    "rotation_vector_to_matrix",
    "rpy_to_matrix",
    "transform_points",
    "xyz_rpy_matrix",
]


def quaternion_to_matrix(q: Sequence[float] | np.ndarray, normalize: bool = True) -> np.ndarray:
    """Quaternion(s) ``(..., 4)`` (x, y, z, w) → rotation matrices ``(..., 3, 3)``.

    ``normalize=True`` divides by the norm first and raises ``ValueError`` for a zero, NaN or infinite
    quaternion; ``normalize=False`` takes unit quaternions as they are (no check, no division: the planner's
    hot path, whose poses are normalised where they are made).
    """
    qa = np.asarray(q, dtype=np.float64)
    if qa.ndim < 1 or qa.shape[-1] != 4:
        raise ValueError(f"quaternion needs shape (..., 4) as (x, y, z, w), got {qa.shape}")
    if normalize:
        norm = np.linalg.norm(qa, axis=-1, keepdims=True)
        if not (np.isfinite(qa).all() and np.all(norm > 1e-12)):
            raise ValueError(f"quaternion is zero or not finite: {qa.tolist()}")
        qa = qa / norm
    x, y, z, w = np.moveaxis(qa, -1, 0)
    r = np.empty((*qa.shape[:-1], 3, 3))
    r[..., 0, 0] = 1.0 - 2.0 * (y * y + z * z)
    r[..., 0, 1] = 2.0 * (x * y - z * w)
    r[..., 0, 2] = 2.0 * (x * z + y * w)
    r[..., 1, 0] = 2.0 * (x * y + z * w)
    r[..., 1, 1] = 1.0 - 2.0 * (x * x + z * z)
    r[..., 1, 2] = 2.0 * (y * z - x * w)
    r[..., 2, 0] = 2.0 * (x * z - y * w)
    r[..., 2, 1] = 2.0 * (y * z + x * w)
    r[..., 2, 2] = 1.0 - 2.0 * (x * x + y * y)
    return r


def matrix_to_quaternion(r: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` (or homogeneous ``(..., 4, 4)``) → unit quaternions (x, y, z, w), w ≥ 0.

    Shepperd's method: of 4w², 4x², 4y², 4z² (all linear in the matrix entries) the largest is taken as the
    pivot, so no division by a small number happens for any rotation, including 180° ones. The input is not
    re-orthonormalised; the result is normalised. A non-finite matrix raises ``ValueError``.
    """
    m = np.asarray(r, dtype=np.float64)
    if m.ndim < 2 or m.shape[-2:] not in ((3, 3), (4, 4)):
        raise ValueError(f"matrix_to_quaternion needs shape (..., 3, 3) or (..., 4, 4), got {m.shape}")
    if not np.isfinite(m).all():
        raise ValueError("matrix_to_quaternion: matrix is not finite")
    m = m[..., :3, :3]
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    trace = m00 + m11 + m22
    pivots = np.stack([1.0 + trace, 1.0 + 2.0 * m00 - trace, 1.0 + 2.0 * m11 - trace, 1.0 + 2.0 * m22 - trace])
    which = np.argmax(pivots, axis=0)
    s = 2.0 * np.sqrt(np.maximum(np.take_along_axis(pivots, which[None], axis=0)[0], 1e-300))  # = 4 * pivot comp.
    # Each candidate row is (x, y, z, w) computed with its own pivot; only the selected one is kept.
    cands = np.stack(
        [
            np.stack([(m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s], axis=-1),
            np.stack([0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s], axis=-1),
            np.stack([(m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s], axis=-1),
            np.stack([(m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s], axis=-1),
        ]
    )
    q = np.take_along_axis(cands, which[None, ..., None], axis=0)[0]
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0.0, -q, q)


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a ⊗ b`` of ``(..., 4)`` quaternions (x, y, z, w): the rotation ``b`` first, then ``a``."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ],
        axis=-1,
    )


def axis_angle_to_quaternion(rotvec: np.ndarray) -> np.ndarray:
    """Rotation vectors ``(..., 3)`` (axis × angle, rad) → unit quaternions ``(..., 4)`` (x, y, z, w)."""
    v = np.asarray(rotvec, dtype=np.float64)
    angle = np.linalg.norm(v, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(half)/angle → 1/2 as angle → 0
    scale = np.where(angle > 1e-9, np.sin(half) / np.maximum(angle, 1e-300), 0.5)
    return np.concatenate([v * scale, np.cos(half)], axis=-1)


def rotation_angle(qa: np.ndarray, qb: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation between unit quaternions ``(..., 4)``, the shorter way (accurate for tiny
    angles too)."""
    qa, qb = np.asarray(qa, dtype=np.float64), np.asarray(qb, dtype=np.float64)
    sign = np.where(np.sum(qa * qb, axis=-1, keepdims=True) < 0.0, -1.0, 1.0)
    qb = qb * sign
    # For unit quaternions at angle φ on S³: |qa − qb| = 2 sin(φ/2), |qa + qb| = 2 cos(φ/2); rotation angle = 2φ.
    return 4.0 * np.arctan2(np.linalg.norm(qa - qb, axis=-1), np.linalg.norm(qa + qb, axis=-1))


def random_quaternions(rng: np.random.Generator, n: int) -> np.ndarray:
    """``n`` uniformly distributed unit quaternions ``(n, 4)`` (x, y, z, w) (Shoemake), from ``rng``."""
    u1, u2, u3 = rng.random((3, n))
    a, b = np.sqrt(1.0 - u1), np.sqrt(u1)
    t2, t3 = 2 * np.pi * u2, 2 * np.pi * u3
    return np.stack([a * np.sin(t2), a * np.cos(t2), b * np.sin(t3), b * np.cos(t3)], axis=1)


def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw [rad] (fixed axes x, y, z) → rotation matrix ``Rz(yaw) Ry(pitch) Rx(roll)``."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(matrix: np.ndarray) -> tuple[float, float, float]:
    """Rotation matrix → URDF (roll, pitch, yaw) [rad], pitch in [-π/2, π/2]; at gimbal lock the yaw goes into
    the roll (yaw = 0)."""
    m = np.asarray(matrix, dtype=float)
    pitch = math.atan2(-m[2, 0], math.hypot(m[0, 0], m[1, 0]))
    if math.cos(pitch) < 1e-9:
        return math.atan2(-m[1, 2], m[1, 1]), pitch, 0.0
    return math.atan2(m[2, 1], m[2, 2]), pitch, math.atan2(m[1, 0], m[0, 0])


def rotation_vector_to_matrix(rotvec: Sequence[float]) -> np.ndarray:
    """Rodrigues: one rotation vector (axis × angle, rad) → rotation matrix."""
    v = np.asarray(rotvec, dtype=np.float64)
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.eye(3)
    k = v / angle
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def matrix_to_rotation_vector(r: np.ndarray) -> np.ndarray:
    """One rotation matrix → its rotation vector (axis × angle, angle in [0, π])."""
    q = matrix_to_quaternion(r)
    s = np.linalg.norm(q[:3])
    if s < 1e-12:
        return np.zeros(3)
    return q[:3] / s * (2.0 * math.atan2(s, q[3]))


def pose_matrix(xyz: Sequence[float], quaternion: Sequence[float]) -> np.ndarray:
    """Position [m] + quaternion (x, y, z, w; normalised here) → 4x4 ``T``."""
    t = np.eye(4)
    t[:3, :3] = quaternion_to_matrix(quaternion)
    t[:3, 3] = xyz
    return t


def xyz_rpy_matrix(xyz: Sequence[float], rpy: Sequence[float]) -> np.ndarray:
    """A URDF origin (xyz [m], rpy [rad]) → 4x4 ``T``."""
    t = np.eye(4)
    t[:3, :3] = rpy_to_matrix(rpy)
    t[:3, 3] = np.asarray(list(xyz), dtype=float)
    return t


def matrix_to_pose(t: np.ndarray) -> tuple[list[float], list[float]]:
    """4x4 ``T`` → (position [m], quaternion x, y, z, w with w ≥ 0) as lists (what pybullet takes)."""
    t = np.asarray(t, dtype=np.float64)
    return t[:3, 3].tolist(), matrix_to_quaternion(t[:3, :3]).tolist()


def invert_transform(t: np.ndarray) -> np.ndarray:
    """Inverse of rigid transforms ``(..., 4, 4)``: ``[Rᵀ, -Rᵀ p]`` (exact for rotations, no general inverse)."""
    t = np.asarray(t, dtype=np.float64)
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def transform_points(t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Points ``(N, 3)`` in the child frame → the parent frame of one 4x4 ``T`` (``R p + t``)."""
    t = np.asarray(t, dtype=np.float64)
    return np.asarray(points, dtype=np.float64) @ t[:3, :3].T + t[:3, 3]

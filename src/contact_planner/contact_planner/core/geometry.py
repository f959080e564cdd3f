"""SE(3) poses as ``[x, y, z, qx, qy, qz, qw]`` rows: rotations, interpolation, distances, displacement bounds.

The interpolation is OMPL's ``SE3StateSpace::interpolate`` (linear in position, slerp along the shorter arc in
rotation), so a motion this module samples is the motion OMPL's planner and simplifier reason about.

Displacement bound: along such a motion every point ``p`` of the body (body frame) moves at most
``|Δt| + |p| · θ`` (θ = rotation angle between the ends), uniformly in the interpolation parameter. The motion
validator and the output resolution both use :func:`displacement_bound` with the object's radius ``ρ = max |p|``.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from contact_geometry.rotations import quaternion_to_matrix, rotation_angle


def as_poses(poses: np.ndarray) -> np.ndarray:
    """Any ``(7,)`` or ``(N, 7)`` input → a float64 ``(N, 7)`` array (a view where possible)."""
    a = np.asarray(poses, dtype=np.float64)
    return a.reshape(1, 7) if a.shape == (7,) else a


def displacement_bound(a: np.ndarray, b: np.ndarray, radius_m: float) -> np.ndarray:
    """Largest distance any body point within ``radius_m`` of the body origin travels from pose ``a`` to ``b``."""
    a, b = as_poses(a), as_poses(b)
    return np.linalg.norm(b[:, :3] - a[:, :3], axis=1) + radius_m * rotation_angle(a[:, 3:], b[:, 3:])


def interpolate(a: np.ndarray, b: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Poses at fractions ``u`` (shape ``(M,)``) of the motion ``a → b`` (two ``(7,)`` poses) → ``(M, 7)``.

    Position linear, rotation slerp along the shorter arc (OMPL's SE(3) interpolation).
    """
    a = np.asarray(a, dtype=np.float64).reshape(7)
    b = np.asarray(b, dtype=np.float64).reshape(7)
    u = np.asarray(u, dtype=np.float64).reshape(-1, 1)
    out = np.empty((u.shape[0], 7))
    out[:, :3] = a[:3] + u * (b[:3] - a[:3])
    qa, qb = a[3:], b[3:]
    dot = float(np.dot(qa, qb))
    if dot < 0.0:
        qb, dot = -qb, -dot
    theta = math.acos(min(dot, 1.0))
    if theta < 1e-9:
        q = qa + u * (qb - qa)
    else:
        s = math.sin(theta)
        q = (np.sin((1.0 - u) * theta) / s) * qa + (np.sin(u * theta) / s) * qb
    out[:, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return out


def steps_for(a: np.ndarray, b: np.ndarray, max_translation_step: float, max_rotation_step: float) -> int:
    """Number of equal sub-steps of ``a → b`` so each moves at most the given translation [m] and rotation [rad]."""
    a, b = np.asarray(a).reshape(7), np.asarray(b).reshape(7)
    dt = float(np.linalg.norm(b[:3] - a[:3]))
    dr = float(rotation_angle(a[3:], b[3:]))
    return max(1, math.ceil(max(dt / max_translation_step, dr / max_rotation_step) - 1e-9))


def densify(poses: np.ndarray, max_translation_step: float, max_rotation_step: float) -> tuple[np.ndarray, np.ndarray]:
    """Insert poses so consecutive ones differ by at most the given steps.

    Returns the dense ``(M, 7)`` poses and, for every input pose, its index in the output (input poses are kept
    exactly).
    """
    poses = as_poses(poses)
    if len(poses) == 0:
        return poses.copy(), np.zeros(0, dtype=np.int64)
    chunks = [poses[:1]]
    index = [0]
    count = 1
    for a, b in itertools.pairwise(poses):
        n = steps_for(a, b, max_translation_step, max_rotation_step)
        seg = interpolate(a, b, np.arange(1, n + 1) / n)
        seg[-1] = b
        chunks.append(seg)
        count += n
        index.append(count - 1)
    return np.concatenate(chunks), np.asarray(index, dtype=np.int64)


def transform_points(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Body-frame points ``(N, 3)`` → planning frame at one pose ``(7,)``."""
    pose = np.asarray(pose, dtype=np.float64).reshape(7)
    return points @ quaternion_to_matrix(pose[3:], normalize=False).T + pose[:3]

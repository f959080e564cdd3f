"""contact_geometry.rotations: quaternions (x, y, z, w), roll-pitch-yaw, rotation vectors, rigid transforms."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from contact_geometry.rotations import (
    axis_angle_to_quaternion,
    invert_transform,
    matrix_to_pose,
    matrix_to_quaternion,
    matrix_to_rotation_vector,
    matrix_to_rpy,
    pose_matrix,
    quaternion_multiply,
    quaternion_to_matrix,
    random_quaternions,
    rotation_angle,
    rotation_vector_to_matrix,
    rpy_to_matrix,
    transform_points,
    xyz_rpy_matrix,
)
from contact_geometry.testing import rotate, same_rotation, translations, unit_quaternions

PROPERTY = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
FEW = settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])


angles = st.floats(-math.pi, math.pi)


@PROPERTY
@given(q=unit_quaternions, v=translations)
def test_quaternion_matrix_round_trip(q: np.ndarray, v: np.ndarray) -> None:
    r = quaternion_to_matrix(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-12) and np.linalg.det(r) == pytest.approx(1.0)
    assert np.allclose(r @ v, rotate(q, v), atol=1e-9)  # Hamilton convention, x, y, z, w order
    back = matrix_to_quaternion(r)
    assert back[3] >= 0.0 and np.linalg.norm(back) == pytest.approx(1.0)
    assert same_rotation(back, q)
    assert np.allclose(matrix_to_quaternion(np.block([[r, v[:, None]], [np.zeros((1, 3)), np.ones((1, 1))]])), back)
    # unit input: the unnormalised path is the same matrix; a scaled quaternion normalises to it
    assert np.allclose(quaternion_to_matrix(q, normalize=False), r, atol=1e-15)
    assert np.allclose(quaternion_to_matrix(3.5 * q), r, atol=1e-12)


@FEW
@given(qs=st.lists(unit_quaternions, min_size=0, max_size=6))
def test_quaternion_conversions_batch(qs: list[np.ndarray]) -> None:
    q = np.array(qs).reshape(-1, 4)
    r = quaternion_to_matrix(q)
    assert r.shape == (len(qs), 3, 3)
    for i, qi in enumerate(qs):
        assert np.array_equal(r[i], quaternion_to_matrix(qi))
    back = matrix_to_quaternion(r)
    assert back.shape == (len(qs), 4)
    for i, qi in enumerate(qs):
        assert same_rotation(back[i], qi)


@PROPERTY
@given(a=unit_quaternions, b=unit_quaternions, v=translations)
def test_product_composes_rotations_and_angle_is_the_relative_one(a, b, v) -> None:
    ab = quaternion_multiply(a, b)
    assert np.allclose(quaternion_to_matrix(ab), quaternion_to_matrix(a) @ quaternion_to_matrix(b), atol=1e-12)
    assert np.allclose(rotate(ab, v), rotate(a, rotate(b, v)), atol=1e-9)
    rel = quaternion_to_matrix(a).T @ quaternion_to_matrix(b)
    expected = math.acos(min(1.0, max(-1.0, (np.trace(rel) - 1.0) / 2.0)))
    assert rotation_angle(a, b) == pytest.approx(expected, abs=1e-6)
    assert rotation_angle(a, -a) == pytest.approx(0.0, abs=1e-12)  # q and -q: the same rotation


@PROPERTY
@given(v=st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3).map(np.array))
def test_rotation_vectors_agree_with_quaternions(v: np.ndarray) -> None:
    r = rotation_vector_to_matrix(v)
    assert np.allclose(r, quaternion_to_matrix(axis_angle_to_quaternion(v)), atol=1e-12)
    back = matrix_to_rotation_vector(r)
    assert np.allclose(rotation_vector_to_matrix(back), r, atol=1e-9)
    assert np.linalg.norm(back) <= math.pi + 1e-12


@PROPERTY
@given(roll=angles, pitch=st.floats(-1.5, 1.5), yaw=angles)
def test_rpy_is_urdf_fixed_axes_and_round_trips(roll: float, pitch: float, yaw: float) -> None:
    def about(axis: int, angle: float) -> np.ndarray:
        v = np.zeros(3)
        v[axis] = angle
        return rotation_vector_to_matrix(v)

    r = rpy_to_matrix([roll, pitch, yaw])
    assert np.allclose(r, about(2, yaw) @ about(1, pitch) @ about(0, roll), atol=1e-12)
    assert np.allclose(rpy_to_matrix(matrix_to_rpy(r)), r, atol=1e-9)


def test_rpy_at_gimbal_lock_puts_the_yaw_into_the_roll() -> None:
    r = rpy_to_matrix([0.3, math.pi / 2, 0.2])
    roll, pitch, yaw = matrix_to_rpy(r)
    assert yaw == 0.0 and pitch == pytest.approx(math.pi / 2)
    assert np.allclose(rpy_to_matrix([roll, pitch, yaw]), r, atol=1e-9)


@PROPERTY
@given(q=unit_quaternions, t=translations, pts=st.lists(translations, min_size=1, max_size=5))
def test_rigid_transforms(q: np.ndarray, t: np.ndarray, pts: list[np.ndarray]) -> None:
    big_t = pose_matrix(t, q)
    points = np.array(pts)
    moved = transform_points(big_t, points)
    assert np.allclose(moved, [rotate(q, p) + t for p in points], atol=1e-9)
    assert np.allclose(transform_points(invert_transform(big_t), moved), points, atol=1e-8)
    assert np.allclose(invert_transform(big_t) @ big_t, np.eye(4), atol=1e-12)
    position, quat = matrix_to_pose(big_t)
    assert np.allclose(position, t) and same_rotation(np.array(quat), q) and quat[3] >= 0.0
    rpy = matrix_to_rpy(big_t[:3, :3])
    assert np.allclose(xyz_rpy_matrix(t, rpy), big_t, atol=1e-9)
    stack = np.stack([big_t, np.eye(4)])
    assert np.allclose(invert_transform(stack)[0], invert_transform(big_t))


def test_random_quaternions_are_seeded_unit_and_uniform() -> None:
    a = random_quaternions(np.random.default_rng(4), 20_000)
    assert np.array_equal(a, random_quaternions(np.random.default_rng(4), 20_000))
    assert np.allclose(np.linalg.norm(a, axis=1), 1.0)
    # uniform rotations: every body axis is uniform on the sphere, so its mean is ~0 and each coordinate² ~1/3
    z_axes = quaternion_to_matrix(a)[:, :, 2]
    assert np.all(np.abs(z_axes.mean(axis=0)) < 0.02)
    assert np.allclose((z_axes**2).mean(axis=0), 1 / 3, atol=0.01)


def test_errors() -> None:
    with pytest.raises(ValueError, match=r"\(\.\.\., 4\)"):
        quaternion_to_matrix([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="quaternion is zero or not finite"):
        quaternion_to_matrix([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="not finite"):
        matrix_to_quaternion(np.full((3, 3), math.nan))
    with pytest.raises(ValueError, match=r"\(\.\.\., 3, 3\)"):
        matrix_to_quaternion(np.eye(2))

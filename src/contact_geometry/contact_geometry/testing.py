"""Test fixtures (hypothesis strategies and independent references) for code that handles rotations; not used at
run time. The references are written out without :mod:`contact_geometry.rotations`, so a test that compares
against them can fail."""

from __future__ import annotations

import numpy as np
from hypothesis import strategies as st


def hamilton(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (x, y, z, w) quaternions, written out independently of the module."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` rotated by the unit quaternion ``q`` (x, y, z, w) as ``q v q*``."""
    conj = np.array([-q[0], -q[1], -q[2], q[3]])
    return hamilton(hamilton(q, np.array([*v, 0.0])), conj)[:3]


def same_rotation(q1: np.ndarray, q2: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether two unit quaternions are the same rotation (``q`` and ``-q`` are)."""
    return bool(np.allclose(q1, q2, atol=tol) or np.allclose(q1, -q2, atol=tol))


@st.composite
def _unit_quaternions(draw: st.DrawFn) -> np.ndarray:
    kind = draw(st.sampled_from(["random", "half_turn", "axis"]))
    if kind == "axis":  # exact identity and 180° turns about the axes (Shepperd's hard cases)
        return np.array(draw(st.sampled_from([(0, 0, 0, 1), (1, 0, 0, 0), (0, 1, 0, 0), (0, 0, 1, 0)])), float)
    q = np.array(draw(st.lists(st.floats(-1, 1), min_size=4, max_size=4)))
    if kind == "half_turn":
        q[3] = 0.0
    norm = np.linalg.norm(q)
    if norm < 0.1:
        q, norm = np.array([0.3, -0.2, 0.5, 0.8]), np.linalg.norm([0.3, -0.2, 0.5, 0.8])
    return q / norm


unit_quaternions = _unit_quaternions()  # unit (x, y, z, w), with the identity and half turns drawn often
translations = st.lists(st.floats(-100, 100), min_size=3, max_size=3).map(np.array)  # metres

"""hand_controller.core.arm.motion: the straight line when it is free, RRT-Connect (OMPL) around what blocks it,
every returned step free and short, determinism, and the errors."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.errors import ContactError, error_code
from hand_controller.core.arm.motion import densify, free_joint_path, line_collision

LOWER, UPPER = np.full(3, -2.0), np.full(3, 2.0)


def wall(q: np.ndarray) -> bool:
    """Free unless in a slab across the straight line between the ends used below (|q0| < 0.2, q1 < 1)."""
    return not (abs(q[0]) < 0.2 and q[1] < 1.0)


def test_a_free_line_is_returned_as_is():
    path = free_joint_path(lambda q: True, np.zeros(3), np.ones(3), LOWER, UPPER)
    np.testing.assert_array_equal(path, [np.zeros(3), np.ones(3)])


def test_a_blocked_line_is_planned_around():
    a, b = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.5])
    assert line_collision(wall, a, b, 0.05) is not None
    path = free_joint_path(wall, a, b, LOWER, UPPER, resolution_rad=0.05, seed=3)
    np.testing.assert_array_equal(path[0], a)
    np.testing.assert_array_equal(path[-1], b)
    assert np.abs(np.diff(path, axis=0)).max() <= 0.05 + 1e-9
    assert all(wall(q) for q in path)
    assert (path >= LOWER - 1e-9).all() and (path <= UPPER + 1e-9).all()
    assert path[:, 1].max() >= 1.0  # it went over the wall


def test_planning_is_deterministic_for_a_seed():
    a, b = np.array([-1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.5])
    p1 = free_joint_path(wall, a, b, LOWER, UPPER, seed=7)
    p2 = free_joint_path(wall, a, b, LOWER, UPPER, seed=7)
    np.testing.assert_array_equal(p1, p2)


@pytest.mark.parametrize("end", ["start", "goal"])
def test_a_colliding_end_is_in_collision(end):
    a, b = np.array([-1.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0])
    if end == "start":
        a, b = b, a
    with pytest.raises(ContactError) as err:
        free_joint_path(wall, a, b, LOWER, UPPER)
    assert err.value.code == error_code("IN_COLLISION") and end in err.value.message


def test_no_path_within_the_budget_is_in_collision():
    def enclosed(q):  # the goal sits in a closed box: no path exists
        return not (np.abs(q - 1.0).max() < 0.5 and np.abs(q - 1.0).max() > 0.3)

    with pytest.raises(ContactError) as err:
        free_joint_path(enclosed, np.zeros(3), np.ones(3), LOWER, UPPER, time_s=0.3)
    assert err.value.code == error_code("IN_COLLISION") and "RRT-Connect" in err.value.message


def test_densify_bounds_the_steps():
    path = densify(np.array([[0.0, 0.0], [1.0, 0.1], [1.0, -0.5]]), 0.1)
    assert np.abs(np.diff(path, axis=0)).max() <= 0.1 + 1e-12
    assert len(path) == 1 + 10 + 6

"""The ROS-free trajectory controller core: limits, validation, sampling, tolerances, watchdog, mock joints."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from contact_common.errors import ContactError, error_code
from contact_description import JointLimit, assembly, joint_limits, limit_array
from hand_controller.core.backend import FirstOrderJoints
from hand_controller.core.trajectory import (
    GOAL_TOLERANCE_VIOLATED,
    INVALID_GOAL,
    INVALID_JOINTS,
    PATH_TOLERANCE_VIOLATED,
    SUCCESSFUL,
    JointTolerance,
    ToleranceMonitor,
    Tolerances,
    Trajectory,
    TrajectoryError,
    TrajectorySampler,
    Watchdog,
    cap_efforts,
    resolve_tolerances,
    validate_trajectory,
)

URDF = Path(__file__).parent / "fixtures" / "two_group_robot.urdf"
ARM = ["arm_joint1", "arm_joint2", "arm_slide"]


@dataclass
class Point:
    """A trajectory_msgs/JointTrajectoryPoint stand-in (time_from_start in seconds)."""

    positions: list[float]
    time_from_start: float
    velocities: list[float] = field(default_factory=list)
    accelerations: list[float] = field(default_factory=list)
    effort: list[float] = field(default_factory=list)


@dataclass
class Tol:
    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@pytest.fixture(scope="module")
def limits() -> dict[str, JointLimit]:
    return joint_limits(assembly.parse_urdf(URDF))


def rejected(fjt_code: int, *fragments: str):
    """Context manager: a TrajectoryError with this FollowJointTrajectory code whose message has the fragments."""

    class _Check:
        def __enter__(self):
            self._raises = pytest.raises(TrajectoryError)
            self.info = self._raises.__enter__()
            return self.info

        def __exit__(self, *exc):
            handled = self._raises.__exit__(*exc)
            err = self.info.value
            assert err.fjt_code == fjt_code, str(err)
            for fragment in fragments:
                assert fragment in err.message, (fragment, err.message)
            return handled

    return _Check()


# ------------------------------------------------------------------------------------------------ limits


def test_the_description_limits_of_the_fixture_robot(limits):
    """The trajectory checks take contact_description's limits (test/description tests the parser itself)."""
    assert list(limits) == ["arm_joint1", "arm_joint2", "arm_slide", "finger_a", "finger_b"]  # no fixed joint
    assert limits["arm_joint1"] == JointLimit(-2.0, 2.0, 1.5, 40.0)
    assert (limits["arm_joint2"].lower, limits["arm_joint2"].upper) == (-math.inf, math.inf)  # continuous
    np.testing.assert_array_equal(limit_array(limits, ["finger_a", "unknown"], "velocity"), [4.0, math.inf])


# ------------------------------------------------------------------------------------------------ validation


def test_valid_trajectory_is_reordered_to_the_controller(limits):
    traj = validate_trajectory(
        ["arm_slide", "arm_joint1", "arm_joint2"],
        [Point([0.1, 0.5, 1.0], 1.0), Point([0.2, 1.0, 2.0], 2.0)],
        limits,
        ARM,
    )
    assert traj.joint_names == tuple(ARM)
    np.testing.assert_allclose(traj.positions, [[0.5, 1.0, 0.1], [1.0, 2.0, 0.2]])
    np.testing.assert_allclose(traj.times, [1.0, 2.0])
    assert traj.velocities is None and traj.duration_s == 2.0


def test_rejection_is_a_contact_error_with_both_codes(limits):
    with pytest.raises(TrajectoryError) as info:
        validate_trajectory(["nope"], [Point([0.0], 1.0)], limits, ARM)
    err = info.value
    assert isinstance(err, ContactError)
    assert err.code == error_code("TRAJECTORY_REJECTED")
    assert err.fjt_code == INVALID_JOINTS and err.fjt_code_name == "INVALID_JOINTS"
    assert str(err).startswith("INVALID_JOINTS: ")


@pytest.mark.parametrize(
    ("names", "fragments"),
    [
        (["arm_joint1", "arm_joint2", "bogus"], ("does not have", "bogus")),
        (["arm_joint1", "arm_joint2"], ("missing", "arm_slide")),
        (["arm_joint1", "arm_joint1", "arm_slide"], ("more than once", "arm_joint1")),
        ([], ("no joints",)),
    ],
)
def test_joint_name_errors_are_invalid_joints(limits, names, fragments):
    with rejected(INVALID_JOINTS, *fragments):
        validate_trajectory(names, [Point([0.0] * len(names), 1.0)], limits, ARM)


@pytest.mark.parametrize(
    ("points", "fragments"),
    [
        ([], ("empty trajectory",)),
        ([Point([0, 0, 0], 1.0), Point([0, 0, 0], 1.0)], ("increase strictly", "point 1")),
        ([Point([0, 0, 0], 2.0), Point([0, 0, 0], 1.0)], ("increase strictly",)),
        ([Point([0, 0, 0], -1.0)], ("negative",)),
        ([Point([0, 0], 1.0)], ("positions has 2 values for 3 joints",)),
        ([Point([0, 0, 0], 1.0, velocities=[0, 0])], ("velocities has 2 values",)),
        ([Point([0, math.nan, 0], 1.0)], ("positions[1]", "not finite")),
        ([Point([0, 0, 0], 1.0, velocities=[0, math.inf, 0])], ("velocities[1]",)),
        ([Point([2.5, 0, 0], 10.0)], ("arm_joint1 position 2.5", "outside its limits")),
        ([Point([0, 0, 0.31], 10.0)], ("arm_slide position 0.31",)),
        (
            [Point([0, 0, 0], 1.0, velocities=[0, 3.5, 0]), Point([0, 0, 0], 2.0, velocities=[0, 0, 0])],
            ("arm_joint2 velocity 3.5 exceeds its limit 3",),
        ),
        ([Point([0, 0, 0], 1.0), Point([1.9, 0, 0], 2.0)], ("arm_joint1 must move 1.9", "over its velocity limit")),
        ([Point([0, 0, 0], 1.0, velocities=[0, 0.5, 0])], ("must come to rest", "arm_joint2")),
        ([Point([0, 0, 0], 1.0, effort=[50, 0, 0])], ("arm_joint1 effort 50 exceeds",)),
    ],
)
def test_bad_trajectories_are_invalid_goal(limits, points, fragments):
    with rejected(INVALID_GOAL, *fragments):
        validate_trajectory(ARM, points, limits, ARM)


def accepted(trajectory, names, times, positions, velocities=None):
    """Assert what validate_trajectory returned: the controller's joint order, the times and values as given."""
    assert isinstance(trajectory, Trajectory)
    assert trajectory.joint_names == tuple(names)
    assert trajectory.times.tolist() == pytest.approx(times)
    assert trajectory.positions.tolist() == [pytest.approx(row) for row in positions]
    if velocities is None:
        assert trajectory.velocities is None
    else:
        assert trajectory.velocities.tolist() == [pytest.approx(row) for row in velocities]
    assert trajectory.efforts is None
    return trajectory


def test_continuous_joints_have_no_position_limit(limits):
    accepted(validate_trajectory(ARM, [Point([0, 100.0, 0], 100.0)], limits, ARM), ARM, [100.0], [[0, 100.0, 0]])


def test_limit_exactly_reached_passes(limits):
    accepted(validate_trajectory(ARM, [Point([2.0, 0, 0.3], 10.0)], limits, ARM), ARM, [10.0], [[2.0, 0, 0.3]])
    # 1.5 rad/s exactly over the first segment from the start state
    accepted(validate_trajectory(ARM, [Point([1.5, 0, 0], 1.0)], limits, ARM, start_state=dict.fromkeys(ARM, 0.0)),
             ARM, [1.0], [[1.5, 0, 0]])


def test_start_state_checks(limits):
    start = {"arm_joint1": -1.0, "arm_joint2": 0.0, "arm_slide": 0.0}
    with rejected(INVALID_GOAL, "from the current state", "arm_joint1"):
        validate_trajectory(ARM, [Point([1.0, 0, 0], 1.0)], limits, ARM, start_state=start)  # 2 rad in 1 s
    with rejected(INVALID_GOAL, "time_from_start 0", "arm_joint1"):
        validate_trajectory(ARM, [Point([0.0, 0, 0], 0.0), Point([0.1, 0, 0], 1.0)], limits, ARM, start_state=start)
    # A first point at time 0 where the joints are: accepted as given.
    accepted(validate_trajectory(ARM, [Point([-1.0, 0, 0], 0.0), Point([0.0, 0, 0], 1.0)], limits, ARM,
                                 start_state=start),
             ARM, [0.0, 1.0], [[-1.0, 0, 0], [0.0, 0, 0]])
    # A non-zero final velocity, where allowed, is kept.
    accepted(validate_trajectory(ARM, [Point([0, 0, 0], 1.0, velocities=[0, 0.5, 0])], limits, ARM,
                                 allow_nonzero_end_velocity=True),
             ARM, [1.0], [[0, 0, 0]], velocities=[[0, 0.5, 0]])


def test_joints_are_returned_in_the_controller_order(limits):
    order = [ARM[2], ARM[0], ARM[1]]
    point = Point([0.1, 0.2, 0.3], 2.0, velocities=[0.0, 0.0, 0.0])
    accepted(validate_trajectory(order, [point], limits, ARM), ARM, [2.0], [[0.2, 0.3, 0.1]],
             velocities=[[0.0, 0.0, 0.0]])


def test_no_limits_means_only_structure_is_checked():
    accepted(validate_trajectory(["a"], [Point([1e6], 1e-3)], None, ["a"]), ["a"], [1e-3], [[1e6]])
    with rejected(INVALID_GOAL, "not finite"):
        validate_trajectory(["a"], [Point([math.nan], 1.0)], None, ["a"])


# ------------------------------------------------------------------------------------------------ sampling


def traj(times, positions, velocities=None, accelerations=None, names=("a",)) -> Trajectory:
    as_2d = lambda x: None if x is None else np.asarray(x, dtype=float).reshape(len(times), len(names))  # noqa: E731
    return Trajectory(tuple(names), np.asarray(times, float), as_2d(positions), as_2d(velocities), as_2d(accelerations))


def test_linear_segments_and_hold():
    s = TrajectorySampler(traj([1.0, 3.0], [1.0, 3.0]), start_positions=[0.0], start_time_s=10.0)
    assert s.end_time_s == 13.0
    before = s.sample(9.0)
    assert before.before_start and before.positions[0] == 0.0 and before.segment == -1
    mid = s.sample(10.5)  # first segment: from the start state to point 0
    assert mid.segment == 0
    np.testing.assert_allclose([mid.positions[0], mid.velocities[0], mid.accelerations[0]], [0.5, 1.0, 0.0])
    np.testing.assert_allclose(s.sample(12.0).positions, [2.0])
    after = s.sample(20.0)
    assert after.after_end and after.positions[0] == 3.0 and after.velocities[0] == 0.0


def test_first_point_at_time_zero_skips_the_start_segment():
    s = TrajectorySampler(traj([0.0, 1.0], [5.0, 6.0]), start_positions=[0.0])
    np.testing.assert_allclose(s.sample(0.0).positions, [5.0])
    np.testing.assert_allclose(s.sample(0.5).positions, [5.5])


def test_cubic_when_velocities_are_given():
    # From rest at 0 to rest at 1 in 1 s: the cubic smoothstep 3t^2 - 2t^3, peak velocity 1.5.
    s = TrajectorySampler(traj([1.0], [1.0], velocities=[0.0]), start_positions=[0.0])
    half = s.sample(0.5)
    np.testing.assert_allclose([half.positions[0], half.velocities[0], half.accelerations[0]], [0.5, 1.5, 0.0])
    np.testing.assert_allclose(s.sample(0.25).positions, [3 * 0.25**2 - 2 * 0.25**3])


def test_quintic_when_accelerations_are_given():
    # Rest to rest with zero accelerations: 10t^3 - 15t^4 + 6t^5.
    s = TrajectorySampler(traj([1.0], [1.0], velocities=[0.0], accelerations=[0.0]), start_positions=[0.0])
    t = 0.3
    np.testing.assert_allclose(s.sample(t).positions, [10 * t**3 - 15 * t**4 + 6 * t**5])
    np.testing.assert_allclose(s.sample(0.5).velocities, [1.875])


def test_lower_order_segment_where_a_point_lacks_velocities():
    velocities = np.array([[0.0], [np.nan], [0.0]])  # the middle point gives none
    s = TrajectorySampler(
        Trajectory(("a",), np.array([1.0, 2.0, 3.0]), np.array([[1.0], [2.0], [4.0]]), velocities),
        start_positions=[0.0],
    )
    np.testing.assert_allclose(s.sample(1.5).positions, [1.5])  # linear into the middle point
    np.testing.assert_allclose(s.sample(2.5).positions, [3.0])  # linear out of it


def test_start_velocity_shapes_the_first_segment():
    s = TrajectorySampler(traj([1.0], [1.0], velocities=[0.0]), start_positions=[0.0], start_velocities=[2.0])
    np.testing.assert_allclose(s.sample(0.0).velocities, [2.0])


finite = st.floats(-3.0, 3.0, allow_nan=False)


@st.composite
def random_trajectories(draw):
    n_points = draw(st.integers(1, 6))
    n_joints = draw(st.integers(1, 3))
    gaps = draw(st.lists(st.floats(0.05, 2.0), min_size=n_points, max_size=n_points))
    times = np.cumsum(gaps)
    positions = np.array(draw(st.lists(finite, min_size=n_points * n_joints, max_size=n_points * n_joints)))
    kind = draw(st.sampled_from(["linear", "cubic", "quintic"]))
    vel = acc = None
    if kind in ("cubic", "quintic"):
        vel = np.array(draw(st.lists(finite, min_size=n_points * n_joints, max_size=n_points * n_joints)))
    if kind == "quintic":
        acc = np.array(draw(st.lists(finite, min_size=n_points * n_joints, max_size=n_points * n_joints)))
    names = tuple(f"j{i}" for i in range(n_joints))
    start = np.array(draw(st.lists(finite, min_size=n_joints, max_size=n_joints)))
    return traj(times, positions, vel, acc, names), start


@settings(max_examples=200, deadline=None)
@given(random_trajectories())
def test_points_are_reached_exactly(case):
    trajectory, start = case
    s = TrajectorySampler(trajectory, start_positions=start, start_time_s=0.0)
    np.testing.assert_allclose(s.sample(0.0).positions, start, atol=1e-9)
    for i, t in enumerate(trajectory.times):
        np.testing.assert_allclose(s.sample(float(t)).positions, trajectory.positions[i], atol=1e-9)
        if trajectory.velocities is not None and i < len(trajectory) - 1:
            np.testing.assert_allclose(s.sample(float(t)).velocities, trajectory.velocities[i], atol=1e-9)
    np.testing.assert_allclose(s.sample(trajectory.duration_s + 5.0).positions, trajectory.positions[-1])


@settings(max_examples=200, deadline=None)
@given(random_trajectories(), st.floats(0.0, 1.0))
def test_positions_are_continuous(case, fraction):
    trajectory, start = case
    s = TrajectorySampler(trajectory, start_positions=start)
    t = fraction * trajectory.duration_s
    eps = 1e-7
    p0, p1 = s.sample(t).positions, s.sample(t + eps).positions
    # Bounded slope: no jump anywhere, knots included (the hold after the end is continuous too).
    assert np.all(np.abs(p1 - p0) <= 1e4 * eps + 1e-9)


# ------------------------------------------------------------------------------------------------ tolerances


def defaults() -> Tolerances:
    tol = JointTolerance(position=0.1, velocity=0.5)
    return Tolerances(dict.fromkeys(ARM, tol), dict.fromkeys(ARM, JointTolerance(position=0.01)), 1.0)


def test_joint_tolerance_semantics():
    resolved = resolve_tolerances(
        ARM,
        defaults(),
        path_tolerance=[Tol("arm_joint1", position=0.0, velocity=-1.0), Tol("arm_slide", position=0.2)],
        goal_tolerance=[Tol("arm_joint2", position=-1)],
        goal_time_tolerance_s=0.0,
    )
    assert resolved.path["arm_joint1"] == JointTolerance(position=0.1, velocity=0.0)  # 0 keeps, -1 erases
    assert resolved.path["arm_slide"] == JointTolerance(position=0.2, velocity=0.5)
    assert resolved.goal["arm_joint2"].position == 0.0
    assert resolved.goal_time_s == 1.0  # 0 keeps the default
    assert resolve_tolerances(ARM, defaults(), goal_time_tolerance_s=2.5).goal_time_s == 2.5


def test_bad_tolerances():
    with rejected(INVALID_JOINTS, "bogus"):
        resolve_tolerances(ARM, defaults(), path_tolerance=[Tol("bogus", 0.1)])
    with rejected(INVALID_GOAL, "only -1"):
        resolve_tolerances(ARM, defaults(), goal_tolerance=[Tol("arm_slide", -0.5)])
    with rejected(INVALID_GOAL, "negative"):
        resolve_tolerances(ARM, defaults(), goal_time_tolerance_s=-1.0)


def monitor(goal_time_s=1.0) -> tuple[ToleranceMonitor, TrajectorySampler]:
    s = TrajectorySampler(traj([1.0], [1.0]), start_positions=[0.0])
    tol = Tolerances(
        {"a": JointTolerance(position=0.1)}, {"a": JointTolerance(position=0.01, velocity=0.05)}, goal_time_s
    )
    return ToleranceMonitor(["a"], tol, s.end_time_s), s


def test_path_tolerance_violation_aborts():
    m, s = monitor()
    assert not m.update(0.5, s.sample(0.5), [0.45]).done
    status = m.update(0.5, s.sample(0.5), [0.3])
    assert status.state == "aborted" and status.code == PATH_TOLERANCE_VIOLATED
    assert "a position error 0.2 > tolerance 0.1" in status.error_string


def test_goal_tolerance_success_and_timeout():
    m, s = monitor(goal_time_s=0.5)
    assert m.update(1.0, s.sample(1.0), [0.95]).state == "executing"  # still within goal_time
    assert m.update(1.2, s.sample(1.2), [0.995], [0.0]).state == "succeeded"
    assert m.update(1.2, s.sample(1.2), [0.995], [0.2]).state == "executing"  # still moving: not yet
    late = m.update(1.6, s.sample(1.6), [0.95])
    assert late.state == "aborted" and late.code == GOAL_TOLERANCE_VIOLATED
    assert "0.600 s after the trajectory end" in late.error_string and "a position error" in late.error_string


def test_goal_time_zero_waits_indefinitely():
    m, s = monitor(goal_time_s=0.0)
    assert m.update(1e6, s.sample(1e6), [0.5]).state == "executing"
    assert m.update(1e6, s.sample(1e6), [1.0]).code == SUCCESSFUL


# ------------------------------------------------------------------------------------------------ helpers


def test_watchdog():
    now = [0.0]
    w = Watchdog(0.5, clock=lambda: now[0])
    assert w.enabled and not w.armed and not w.expired()
    w.kick()
    now[0] = 0.4
    assert not w.expired()
    now[0] = 0.6
    assert w.expired()
    w.disarm()
    assert not w.expired()
    assert not Watchdog(0.0).enabled


def test_cap_efforts(limits):
    capped, names = cap_efforts(["finger_a", "arm_joint1", "unknown"], [-2.0, 10.0, 1e9], limits)
    np.testing.assert_allclose(capped, [-0.95, 10.0, 1e9])
    assert names == ["finger_a"]


def test_first_order_joints_lag_and_determinism(limits):
    def run():
        now = [0.0]
        joints = FirstOrderJoints(
            ARM, limits, initial_positions={"arm_joint1": 0.5}, time_constant_s=0.1, clock=lambda: now[0]
        )
        assert joints.read().position[0] == 0.5
        states = []
        for k in range(1, 301):  # follow a 1 rad/s ramp for 3 s at 100 Hz
            now[0] = k * 0.01
            joints.command({"arm_joint2": k * 0.01})
            states.append(joints.read().position.copy())
        return np.array(states)

    a, b = run(), run()
    np.testing.assert_array_equal(a, b)
    # steady-state lag of a first-order system behind a ramp: velocity * time constant
    assert a[-1, 1] == pytest.approx(3.0 - 0.1, abs=0.02)
    assert a[-1, 0] == 0.5


def test_first_order_joints_respect_limits_and_hold(limits):
    now = [0.0]
    joints = FirstOrderJoints(["arm_slide"], limits, time_constant_s=0.0, clock=lambda: now[0])
    joints.command({"arm_slide": 5.0})
    now[0] = 10.0
    assert joints.read().position[0] == pytest.approx(0.3)  # clipped to the upper limit
    joints.command({"arm_slide": 0.0})
    now[0] = 10.2  # velocity limit 0.5 m/s: 0.1 m in 0.2 s
    assert joints.read().position[0] == pytest.approx(0.2)
    joints.hold()
    now[0] = 20.0
    assert joints.read().position[0] == pytest.approx(0.2)

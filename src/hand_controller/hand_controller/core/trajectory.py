"""Joint trajectories as ros2_control's joint_trajectory_controller (JTC) treats them, without ROS.

Shared by every driver and by the simulator (through ``hand_controller.driver_interface``):

- joint limits are the robot description's (:func:`contact_description.joint_limits`: a mapping joint name →
  :class:`~contact_description.JointLimit`); a joint missing from it is unlimited.
- :func:`validate_trajectory`: everything JTC (and a careful driver) refuses, raised as a
  :class:`TrajectoryError` that carries both this project's code (``TRAJECTORY_REJECTED``) and the
  ``FollowJointTrajectory`` result code (``INVALID_JOINTS`` / ``INVALID_GOAL``) with a message that
  names the joint, the point and the numbers.
- :class:`TrajectorySampler`: the desired state at time t. Per segment, like JTC: quintic when both
  ends have velocities and accelerations, cubic Hermite when both have velocities, linear otherwise;
  a first segment from the state at acceptance to the first point when its ``time_from_start`` > 0;
  before the start the start state, after the end the last point held (velocity and acceleration 0).
- :class:`ToleranceMonitor`: path and goal tolerances and ``goal_time_tolerance`` with the semantics of
  ``control_msgs/JointTolerance`` (0 = use the default, -1 = no tolerance) and of JTC for the goal
  time (0 = wait for the goal tolerance indefinitely).
- :class:`Watchdog` (hold when commands stop arriving) and :func:`cap_efforts`.

Units: radians or metres (per joint type), seconds; arrays are float64 in the order of the
trajectory's joint names, which :func:`validate_trajectory` makes the controller's order.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contact_common.errors import ContactError
from contact_description import JointLimit

# FollowJointTrajectory result codes (control_msgs/action/FollowJointTrajectory.action). Kept here so the
# core needs neither rclpy nor control_msgs.
SUCCESSFUL = 0
INVALID_GOAL = -1
INVALID_JOINTS = -2
OLD_HEADER_TIMESTAMP = -3
PATH_TOLERANCE_VIOLATED = -4
GOAL_TOLERANCE_VIOLATED = -5
FJT_CODE_NAMES = {
    SUCCESSFUL: "SUCCESSFUL",
    INVALID_GOAL: "INVALID_GOAL",
    INVALID_JOINTS: "INVALID_JOINTS",
    OLD_HEADER_TIMESTAMP: "OLD_HEADER_TIMESTAMP",
    PATH_TOLERANCE_VIOLATED: "PATH_TOLERANCE_VIOLATED",
    GOAL_TOLERANCE_VIOLATED: "GOAL_TOLERANCE_VIOLATED",
}

# Slack on limit checks: a trajectory planned exactly at a limit must pass despite float rounding.
_LIMIT_EPS = 1e-9


class TrajectoryError(ContactError):
    """A trajectory (or its tolerances) this controller will not execute.

    ``code`` is this project's ``ErrorCode.TRAJECTORY_REJECTED``; ``fjt_code`` the
    ``FollowJointTrajectory`` result code a ros2_control JTC client expects (``INVALID_JOINTS`` or
    ``INVALID_GOAL``), ``fjt_code_name`` its name.
    """

    def __init__(self, fjt_code: int, message: str):
        super().__init__("TRAJECTORY_REJECTED", message)
        self.fjt_code = int(fjt_code)
        self.fjt_code_name = FJT_CODE_NAMES.get(self.fjt_code, str(fjt_code))
        self.args = (f"{self.fjt_code_name}: {message}",)

    def __str__(self) -> str:
        return f"{self.fjt_code_name}: {self.message}"


# ---------------------------------------------------------------------------------------------------------------
# Trajectories and their validation
# ---------------------------------------------------------------------------------------------------------------


def duration_to_s(value: Any) -> float:
    """``builtin_interfaces/Duration`` (``sec``/``nanosec``), an ``rclpy`` Duration or plain seconds → float s."""
    if hasattr(value, "sec") and hasattr(value, "nanosec"):
        return int(value.sec) + int(value.nanosec) * 1e-9
    ns = getattr(value, "nanoseconds", None)
    if isinstance(ns, int):
        return ns * 1e-9
    return float(value)


@dataclass(frozen=True)
class Trajectory:
    """A validated joint trajectory: ``N`` points of ``J`` joints, times relative to its start.

    ``velocities`` / ``accelerations`` / ``efforts`` are ``None`` when no point gives them, else
    ``(N, J)`` with NaN rows for points that do not (the sampler then uses a lower-order segment).
    """

    joint_names: tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray | None = None
    accelerations: np.ndarray | None = None
    efforts: np.ndarray | None = None

    @property
    def duration_s(self) -> float:
        return float(self.times[-1])

    def __len__(self) -> int:
        return len(self.times)


def _vector(point_index: int, field_name: str, values: Any, n_joints: int, *, optional: bool) -> np.ndarray | None:
    arr = np.asarray([] if values is None else list(values), dtype=float)
    if arr.size == 0 and optional:
        return None
    if arr.shape != (n_joints,):
        what = "must give one value per joint" if not optional else "must be empty or give one value per joint"
        raise TrajectoryError(
            INVALID_GOAL, f"point {point_index}: {field_name} has {arr.size} values for {n_joints} joints ({what})"
        )
    if not np.all(np.isfinite(arr)):
        bad = int(np.flatnonzero(~np.isfinite(arr))[0])
        raise TrajectoryError(INVALID_GOAL, f"point {point_index}: {field_name}[{bad}] is {arr[bad]} (not finite)")
    return arr


def _stack(rows: list[np.ndarray | None], n_joints: int) -> np.ndarray | None:
    if all(r is None for r in rows):
        return None
    return np.stack([np.full(n_joints, np.nan) if r is None else r for r in rows])


def validate_trajectory(
    joint_names: Sequence[str],
    points: Sequence[Any],
    limits: Mapping[str, JointLimit] | None,
    controller_joints: Sequence[str],
    start_state: Mapping[str, float] | None = None,
    *,
    allow_nonzero_end_velocity: bool = False,
    start_tolerance: float = 1e-3,
) -> Trajectory:
    """Check a trajectory for a controller and return it in the controller's joint order.

    ``points`` are ``trajectory_msgs/JointTrajectoryPoint``-like objects (``positions``, ``velocities``,
    ``accelerations``, ``effort``, ``time_from_start`` as a Duration or float seconds). ``start_state``
    (joint name → position) enables the checks that need the current state: the first segment's implied
    velocity, and a first point at time 0 that must then be where the joints are (within
    ``start_tolerance``).

    Raises :class:`TrajectoryError` with ``fjt_code`` INVALID_JOINTS for unknown, missing or duplicate
    joint names and INVALID_GOAL for everything else: no points, sizes that do not match, NaN/inf,
    ``time_from_start`` negative or not strictly increasing, positions outside the limits, velocities
    given or implied by finite differences (the mean velocity of a segment, which no interpolation can
    lower) over the limit, efforts over the limit, and a non-zero final velocity unless allowed.
    """
    names = [str(n) for n in joint_names]
    controller = [str(n) for n in controller_joints]
    _check_joint_names(names, controller)
    if len(points) == 0:
        raise TrajectoryError(INVALID_GOAL, "empty trajectory: no points")
    times, positions, velocities, accelerations, efforts = _read_points(points, len(names))

    # Reorder every column to the controller's joint order.
    order = [names.index(c) for c in controller]
    positions = positions[:, order]
    velocities = None if velocities is None else velocities[:, order]
    accelerations = None if accelerations is None else accelerations[:, order]
    efforts = None if efforts is None else efforts[:, order]
    names = controller

    if limits is not None:
        vmax = _check_point_limits(names, positions, velocities, efforts, limits)
        _check_mean_velocities(names, times, positions, vmax, start_state)
    if start_state is not None and times[0] == 0.0:
        _check_starts_at_state(names, positions[0], start_state, start_tolerance)
    if velocities is not None and not allow_nonzero_end_velocity:
        _check_ends_at_rest(names, velocities[-1])
    return Trajectory(tuple(names), times, positions, velocities, accelerations, efforts)


def _check_joint_names(names: list[str], controller: list[str]) -> None:
    """INVALID_JOINTS unless ``names`` are the controller's joints, each once, in any order."""
    if not names:
        raise TrajectoryError(INVALID_JOINTS, "the trajectory names no joints")
    seen: set[str] = set()
    duplicates: set[str] = set()
    for name in names:
        (duplicates if name in seen else seen).add(name)
    if duplicates:
        raise TrajectoryError(INVALID_JOINTS, f"joints named more than once: {', '.join(sorted(duplicates))}")
    unknown = [n for n in names if n not in controller]
    if unknown:
        raise TrajectoryError(
            INVALID_JOINTS,
            f"joints this controller does not have: {', '.join(unknown)} (controller joints: {', '.join(controller)})",
        )
    missing = [n for n in controller if n not in seen]
    if missing:
        raise TrajectoryError(
            INVALID_JOINTS, f"the trajectory must command every joint of the controller; missing: {', '.join(missing)}"
        )


def _read_points(points: Sequence[Any], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None,
                                                          np.ndarray | None, np.ndarray | None]:
    """``(times, positions, velocities, accelerations, efforts)`` of the points, in the trajectory's joint order;
    times finite, non-negative and strictly increasing; an optional field is None when no point has it."""
    times = np.empty(len(points))
    pos_rows, vel_rows, acc_rows, eff_rows = [], [], [], []
    for i, point in enumerate(points):
        t = duration_to_s(getattr(point, "time_from_start", 0.0))
        if not math.isfinite(t) or t < 0.0:
            raise TrajectoryError(INVALID_GOAL, f"point {i}: time_from_start {t} s is negative or not finite")
        if i > 0 and t <= times[i - 1]:
            raise TrajectoryError(
                INVALID_GOAL,
                f"time_from_start must increase strictly: point {i} at {t:.6f} s, "
                f"point {i - 1} at {times[i - 1]:.6f} s",
            )
        times[i] = t
        pos_rows.append(_vector(i, "positions", getattr(point, "positions", None), n, optional=False))
        vel_rows.append(_vector(i, "velocities", getattr(point, "velocities", None), n, optional=True))
        acc_rows.append(_vector(i, "accelerations", getattr(point, "accelerations", None), n, optional=True))
        eff_rows.append(_vector(i, "effort", getattr(point, "effort", None), n, optional=True))
    return times, np.stack(pos_rows), _stack(vel_rows, n), _stack(acc_rows, n), _stack(eff_rows, n)


def _check_point_limits(names: Sequence[str], positions: np.ndarray, velocities: np.ndarray | None,
                        efforts: np.ndarray | None, limits: Mapping[str, JointLimit]) -> np.ndarray:
    """INVALID_GOAL for a point's position, velocity or effort outside its joint's limits; returns the
    velocity limits (a joint without limits is unbounded)."""
    lower = np.array([limits[j].lower if j in limits else -math.inf for j in names])
    upper = np.array([limits[j].upper if j in limits else math.inf for j in names])
    vmax = np.array([limits[j].velocity if j in limits else math.inf for j in names])
    emax = np.array([limits[j].effort if j in limits else math.inf for j in names])
    for i in range(len(positions)):
        below = positions[i] < lower - _LIMIT_EPS
        above = positions[i] > upper + _LIMIT_EPS
        if below.any() or above.any():
            j = int(np.flatnonzero(below | above)[0])
            raise TrajectoryError(
                INVALID_GOAL,
                f"point {i}: {names[j]} position {positions[i, j]:.6g} is outside its limits "
                f"[{lower[j]:.6g}, {upper[j]:.6g}]",
            )
        if velocities is not None and not np.isnan(velocities[i]).all():
            over = np.abs(velocities[i]) > vmax + _LIMIT_EPS
            if over.any():
                j = int(np.flatnonzero(over)[0])
                raise TrajectoryError(
                    INVALID_GOAL,
                    f"point {i}: {names[j]} velocity {velocities[i, j]:.6g} exceeds its limit {vmax[j]:.6g}",
                )
        if efforts is not None and not np.isnan(efforts[i]).all():
            over = np.abs(efforts[i]) > emax + _LIMIT_EPS
            if over.any():
                j = int(np.flatnonzero(over)[0])
                raise TrajectoryError(
                    INVALID_GOAL,
                    f"point {i}: {names[j]} effort {efforts[i, j]:.6g} exceeds its limit {emax[j]:.6g}",
                )
    return vmax


def _check_mean_velocities(names: Sequence[str], times: np.ndarray, positions: np.ndarray, vmax: np.ndarray,
                           start_state: Mapping[str, float] | None) -> None:
    """INVALID_GOAL when a segment's mean velocity (a lower bound on its peak velocity) is over a limit; the
    first segment starts at the current state when it is known and the first point is later than 0."""
    segments = [(i - 1, i) for i in range(1, len(times))]
    if start_state is not None and times[0] > 0.0:
        segments.insert(0, (-1, 0))
    start = _start_positions(names, start_state) if start_state is not None else None
    for a, b in segments:
        qa = start if a < 0 else positions[a]
        ta = 0.0 if a < 0 else times[a]
        mean_v = np.abs(positions[b] - qa) / (times[b] - ta)
        over = mean_v > vmax * (1.0 + 1e-6) + _LIMIT_EPS
        if over.any():
            j = int(np.flatnonzero(over)[0])
            origin = "the current state" if a < 0 else f"point {a}"
            raise TrajectoryError(
                INVALID_GOAL,
                f"{names[j]} must move {abs(positions[b, j] - qa[j]):.6g} from {origin} to point {b} in "
                f"{times[b] - ta:.6g} s: {mean_v[j]:.6g}/s, over its velocity limit {vmax[j]:.6g}",
            )


def _check_starts_at_state(names: Sequence[str], first: np.ndarray, start_state: Mapping[str, float],
                           start_tolerance: float) -> None:
    """INVALID_GOAL when a first point at time 0 is not where the joints are."""
    offset = np.abs(first - _start_positions(names, start_state))
    if (offset > start_tolerance).any():
        j = int(np.argmax(offset))
        raise TrajectoryError(
            INVALID_GOAL,
            f"the first point has time_from_start 0 but {names[j]} is {offset[j]:.6g} away from its current "
            f"position (more than {start_tolerance:g}); give the first point a time_from_start > 0",
        )


def _check_ends_at_rest(names: Sequence[str], last: np.ndarray) -> None:
    """INVALID_GOAL when the last point's given velocities are not zero."""
    if not np.isnan(last).all() and (np.abs(last) > 1e-9).any():
        j = int(np.flatnonzero(np.abs(last) > 1e-9)[0])
        raise TrajectoryError(
            INVALID_GOAL,
            f"the last point must come to rest: {names[j]} velocity {last[j]:.6g} (non-zero end velocity "
            "is not allowed by this controller)",
        )


def _start_positions(names: Sequence[str], start_state: Mapping[str, float]) -> np.ndarray:
    missing = [n for n in names if n not in start_state]
    if missing:
        raise TrajectoryError(INVALID_JOINTS, f"no current state for {', '.join(missing)}")
    return np.array([float(start_state[n]) for n in names])


# ---------------------------------------------------------------------------------------------------------------
# Sampling (the interpolation of JTC's trajectory.cpp)
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TrajectorySample:
    """The desired state at one time. ``segment`` is the index of the point being approached (-1 before the
    start, ``N`` after the end)."""

    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    segment: int
    before_start: bool = False
    after_end: bool = False


def _linear(p0, p1, duration, t):
    s = t / duration
    return p0 + (p1 - p0) * s, (p1 - p0) / duration, np.zeros_like(p0)


def _cubic(p0, v0, p1, v1, duration, t):
    T = duration
    a0, a1 = p0, v0
    a2 = (3.0 * (p1 - p0) - (2.0 * v0 + v1) * T) / T**2
    a3 = (2.0 * (p0 - p1) + (v0 + v1) * T) / T**3
    pos = a0 + a1 * t + a2 * t**2 + a3 * t**3
    vel = a1 + 2.0 * a2 * t + 3.0 * a3 * t**2
    acc = 2.0 * a2 + 6.0 * a3 * t
    return pos, vel, acc


def _quintic(p0, v0, acc0, p1, v1, acc1, duration, t):
    T = duration
    c0, c1, c2 = p0, v0, 0.5 * acc0
    c3 = (20.0 * (p1 - p0) - (8.0 * v1 + 12.0 * v0) * T - (3.0 * acc0 - acc1) * T**2) / (2.0 * T**3)
    c4 = (30.0 * (p0 - p1) + (14.0 * v1 + 16.0 * v0) * T + (3.0 * acc0 - 2.0 * acc1) * T**2) / (2.0 * T**4)
    c5 = (12.0 * (p1 - p0) - 6.0 * (v1 + v0) * T - (acc0 - acc1) * T**2) / (2.0 * T**5)
    pos = c0 + c1 * t + c2 * t**2 + c3 * t**3 + c4 * t**4 + c5 * t**5
    vel = c1 + 2.0 * c2 * t + 3.0 * c3 * t**2 + 4.0 * c4 * t**3 + 5.0 * c5 * t**4
    acc = 2.0 * c2 + 6.0 * c3 * t + 12.0 * c4 * t**2 + 20.0 * c5 * t**3
    return pos, vel, acc


class TrajectorySampler:
    """The desired state of a :class:`Trajectory` started at ``start_time_s`` from ``start_positions``.

    ``start_velocities`` (default 0) is the velocity at acceptance; the state before the first point
    counts as having velocities and accelerations (0), as JTC's state from its state interfaces does, so
    the first segment is cubic/quintic when the first point gives velocities/accelerations.
    """

    def __init__(
        self,
        trajectory: Trajectory,
        start_positions: Sequence[float],
        start_velocities: Sequence[float] | None = None,
        start_time_s: float = 0.0,
    ):
        self.trajectory = trajectory
        n = len(trajectory.joint_names)
        self.start_positions = np.asarray(start_positions, dtype=float).reshape(n)
        self.start_velocities = (
            np.zeros(n) if start_velocities is None else np.asarray(start_velocities, dtype=float).reshape(n)
        )
        self.start_time_s = float(start_time_s)

    @property
    def end_time_s(self) -> float:
        return self.start_time_s + self.trajectory.duration_s

    def _point(self, i: int) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        tr = self.trajectory
        if i < 0:
            zeros = np.zeros_like(self.start_positions)
            return self.start_positions, self.start_velocities, zeros
        vel = None if tr.velocities is None or np.isnan(tr.velocities[i]).any() else tr.velocities[i]
        acc = None if tr.accelerations is None or np.isnan(tr.accelerations[i]).any() else tr.accelerations[i]
        return tr.positions[i], vel, acc

    def sample(self, t_s: float) -> TrajectorySample:
        tr = self.trajectory
        t = float(t_s) - self.start_time_s
        zeros = np.zeros(len(tr.joint_names))
        if t < 0.0:
            return TrajectorySample(self.start_positions.copy(), zeros, zeros.copy(), -1, before_start=True)
        if t >= tr.times[-1]:
            return TrajectorySample(tr.positions[-1].copy(), zeros, zeros.copy(), len(tr), after_end=True)
        b = int(np.searchsorted(tr.times, t, side="right"))  # the point being approached: times[b-1] <= t < times[b]
        a = b - 1
        t_a = 0.0 if a < 0 else tr.times[a]
        duration = tr.times[b] - t_a
        p0, v0, acc0 = self._point(a)
        p1, v1, acc1 = self._point(b)
        tau = t - t_a
        if v0 is not None and v1 is not None and acc0 is not None and acc1 is not None:
            pos, vel, acc = _quintic(p0, v0, acc0, p1, v1, acc1, duration, tau)
        elif v0 is not None and v1 is not None:
            pos, vel, acc = _cubic(p0, v0, p1, v1, duration, tau)
        else:
            pos, vel, acc = _linear(p0, p1, duration, tau)
        return TrajectorySample(pos, vel, acc, b)


# ---------------------------------------------------------------------------------------------------------------
# Tolerances (control_msgs/JointTolerance semantics)
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class JointTolerance:
    """Resolved tolerances of one joint: a value > 0 is checked, 0 is not."""

    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class Tolerances:
    """Path and goal tolerances by joint name, and the goal time tolerance [s] (0: wait indefinitely)."""

    path: Mapping[str, JointTolerance] = field(default_factory=dict)
    goal: Mapping[str, JointTolerance] = field(default_factory=dict)
    goal_time_s: float = 0.0


def _resolve_value(requested: float, default: float, what: str) -> float:
    # control_msgs/JointTolerance: 0 = "unspecified, keep the default", -1 = "erased, no tolerance".
    requested = float(requested)
    if not math.isfinite(requested):
        raise TrajectoryError(INVALID_GOAL, f"{what} tolerance {requested} is not finite")
    if requested == 0.0:
        return default
    if requested == -1.0:
        return 0.0
    if requested < 0.0:
        raise TrajectoryError(INVALID_GOAL, f"{what} tolerance {requested}: only -1 (no tolerance) may be negative")
    return requested


def resolve_tolerances(
    controller_joints: Sequence[str],
    defaults: Tolerances,
    path_tolerance: Iterable[Any] = (),
    goal_tolerance: Iterable[Any] = (),
    goal_time_tolerance_s: float = 0.0,
) -> Tolerances:
    """Merge a goal's tolerances (``control_msgs/JointTolerance``-like: ``name``, ``position``, ``velocity``,
    ``acceleration``) into the controller's defaults. A tolerance for a joint the controller lacks is an
    INVALID_JOINTS error; a negative value other than -1 is INVALID_GOAL. ``goal_time_tolerance_s`` 0 keeps
    the default."""
    joints = list(controller_joints)

    def merge(kind: str, given: Iterable[Any], base: Mapping[str, JointTolerance]) -> dict[str, JointTolerance]:
        merged = {j: base.get(j, JointTolerance()) for j in joints}
        for tol in given:
            name = str(tol.name)
            if name not in merged:
                raise TrajectoryError(INVALID_JOINTS, f"{kind} tolerance for {name!r}, which this controller lacks")
            old = merged[name]
            merged[name] = JointTolerance(
                position=_resolve_value(tol.position, old.position, f"{kind} position ({name})"),
                velocity=_resolve_value(tol.velocity, old.velocity, f"{kind} velocity ({name})"),
                acceleration=_resolve_value(tol.acceleration, old.acceleration, f"{kind} acceleration ({name})"),
            )
        return merged

    goal_time = float(goal_time_tolerance_s)
    if not math.isfinite(goal_time) or goal_time < 0.0:
        raise TrajectoryError(INVALID_GOAL, f"goal_time_tolerance {goal_time} s is negative")
    return Tolerances(
        path=merge("path", path_tolerance, defaults.path),
        goal=merge("goal", goal_tolerance, defaults.goal),
        goal_time_s=goal_time if goal_time > 0.0 else defaults.goal_time_s,
    )


@dataclass(frozen=True)
class MonitorStatus:
    """``state`` is ``"executing"``, ``"succeeded"`` or ``"aborted"``; ``code`` a FollowJointTrajectory code."""

    state: str
    code: int = SUCCESSFUL
    error_string: str = ""

    @property
    def done(self) -> bool:
        return self.state != "executing"


EXECUTING = MonitorStatus("executing")


class ToleranceMonitor:
    """Path tolerances while the trajectory runs, goal tolerances from its end, as JTC checks them.

    Before the end time every checked path tolerance must hold (else PATH_TOLERANCE_VIOLATED). From the end
    time on the goal tolerances are checked against the last point; success as soon as they hold, and
    GOAL_TOLERANCE_VIOLATED once ``goal_time_s`` (> 0) has passed beyond the end without them holding.
    Velocity and acceleration tolerances are checked only where the actual values are given.
    """

    def __init__(self, joint_names: Sequence[str], tolerances: Tolerances, end_time_s: float):
        self.joint_names = list(joint_names)
        self.tolerances = tolerances
        self.end_time_s = float(end_time_s)

        def arrays(table: Mapping[str, JointTolerance]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            rows = [table.get(j, JointTolerance()) for j in self.joint_names]
            return (
                np.array([r.position for r in rows]),
                np.array([r.velocity for r in rows]),
                np.array([r.acceleration for r in rows]),
            )

        self._path = arrays(tolerances.path)
        self._goal = arrays(tolerances.goal)

    def _violation(self, tol, desired, actual) -> str | None:
        for kind, limit, want, have in zip(("position", "velocity", "acceleration"), tol, desired, actual, strict=True):
            if have is None or want is None:
                continue
            err = np.abs(np.asarray(have, dtype=float) - np.asarray(want, dtype=float))
            bad = (limit > 0.0) & (err > limit)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                return f"{self.joint_names[j]} {kind} error {err[j]:.4g} > tolerance {limit[j]:.4g}"
        return None

    def update(
        self,
        t_s: float,
        desired: TrajectorySample,
        actual_positions: Sequence[float],
        actual_velocities: Sequence[float] | None = None,
        actual_accelerations: Sequence[float] | None = None,
    ) -> MonitorStatus:
        actual = (actual_positions, actual_velocities, actual_accelerations)
        if t_s < self.end_time_s:
            what = self._violation(self._path, (desired.positions, desired.velocities, desired.accelerations), actual)
            if what:
                return MonitorStatus(
                    "aborted",
                    PATH_TOLERANCE_VIOLATED,
                    f"path tolerance violated {self.end_time_s - t_s:.3f} s before the trajectory end: {what}",
                )
            return EXECUTING
        what = self._violation(self._goal, (desired.positions, desired.velocities, desired.accelerations), actual)
        if what is None:
            return MonitorStatus("succeeded", SUCCESSFUL, "")
        late = t_s - self.end_time_s
        if self.tolerances.goal_time_s > 0.0 and late > self.tolerances.goal_time_s:
            return MonitorStatus(
                "aborted",
                GOAL_TOLERANCE_VIOLATED,
                f"goal tolerance violated {late:.3f} s after the trajectory end "
                f"(goal_time_tolerance {self.tolerances.goal_time_s:g} s): {what}",
            )
        return EXECUTING


# ---------------------------------------------------------------------------------------------------------------
# Watchdog and effort capping
# ---------------------------------------------------------------------------------------------------------------


class Watchdog:
    """Expires when :meth:`kick` has not been called for ``timeout_s`` (``timeout_s`` <= 0: never).

    Not armed until the first kick, so a driver that was never commanded does not "time out";
    :meth:`disarm` after acting on an expiry (holding position) so it fires once.
    """

    def __init__(self, timeout_s: float, clock: Callable[[], float] = time.monotonic):
        self.timeout_s = float(timeout_s)
        self._clock = clock
        self._last: float | None = None

    @property
    def enabled(self) -> bool:
        return self.timeout_s > 0.0

    @property
    def armed(self) -> bool:
        return self._last is not None

    def kick(self, now: float | None = None) -> None:
        self._last = self._clock() if now is None else float(now)

    def disarm(self) -> None:
        self._last = None

    def expired(self, now: float | None = None) -> bool:
        if not self.enabled or self._last is None:
            return False
        now = self._clock() if now is None else float(now)
        return now - self._last > self.timeout_s


def cap_efforts(
    joint_names: Sequence[str], efforts: Sequence[float], limits: Mapping[str, JointLimit]
) -> tuple[np.ndarray, list[str]]:
    """Clip efforts to ``±limit`` per joint; returns the capped values and the names of the joints capped."""
    values = np.asarray(efforts, dtype=float).copy()
    capped = []
    for i, name in enumerate(joint_names):
        limit = limits[name].effort if name in limits else math.inf
        if abs(values[i]) > limit:
            values[i] = math.copysign(limit, values[i])
            capped.append(name)
    return values, capped

"""The ROS face of every robot driver of the stack, and of the pybullet stand-ins: one class, embedded.

:class:`DriverInterface` is not a node: a real driver node (LEAP Hand, Rizon 4s, MOVO) or the
simulator's ``sim_node`` creates it on itself with its joint groups, joint limits and a backend
(:class:`hand_controller.core.backend.DriverBackend`), and gets the interface of ros2_control's
``joint_state_broadcaster`` + ``joint_trajectory_controller`` (JTC):

| name (relative to the node) | type | what |
|---|---|---|
| ``joint_states`` | sensor_msgs/JointState (reliable) | every backend joint at ``joint_state_rate_hz`` |
| ``<controller>/follow_joint_trajectory`` | control_msgs/action/FollowJointTrajectory | one per group |
| ``<controller>/joint_trajectory`` | trajectory_msgs/JointTrajectory (sub) | streamed commands, watchdog-guarded |
| ``~/estop`` | std_srvs/Trigger | hold every joint, abort all goals, refuse new ones |
| ``~/enable`` | std_srvs/Trigger | release the e-stop |
| ``~/estopped`` | std_msgs/Bool (latched) | the e-stop state |

Semantics (JTC's, where JTC has them):

- A goal must name every joint of its controller, in any order. Invalid goals, and every goal while
  e-stopped, are *accepted and aborted at once* with ``error_code`` (INVALID_JOINTS, INVALID_GOAL,
  OLD_HEADER_TIMESTAMP) and an ``error_string`` saying why: a rejected ROS 2 goal carries no result, so
  rejecting would hide the reason from the client. An invalid goal never disturbs the running one.
- A valid goal preempts the running goal of its controller: that one ends CANCELED with INVALID_GOAL and
  "preempted by a new goal", and the new trajectory starts from the measured state (header stamp 0: now;
  else at the stamp; ending in the past: OLD_HEADER_TIMESTAMP).
- Path tolerances abort with PATH_TOLERANCE_VIOLATED, goal tolerances + ``goal_time_tolerance`` decide
  SUCCESSFUL / GOAL_TOLERANCE_VIOLATED (:class:`hand_controller.core.trajectory.ToleranceMonitor`);
  an abort holds the group's joints at their measured positions; a cancel holds them and ends CANCELED.
- Topic trajectories replace the running one like goals do; while one runs, messages must keep arriving
  within ``watchdog_timeout_s`` (> 0) or the group holds position (a dead teleop must not leave the arm
  following its last, long trajectory). An empty trajectory on the topic holds the group.
- ``~/estop`` and ``~/enable`` are two Triggers rather than one SetBool so that stopping needs no
  argument and a repeated or stale "true" cannot re-enable the robot.
- A backend exception is a hardware fault: every goal aborts with its message and the driver stays
  e-stopped until ``~/enable``.

Two optional backend capabilities (duck-typed; a backend without them behaves as before):

- ``recover()``: called by ``~/enable`` while e-stopped, before the backend is read (a bus driver
  reconnects there). An exception leaves the driver e-stopped and is the service's answer.
- ``follow(controller, trajectory, tolerances, stamp_s) -> RemoteExecution`` (:class:`PassThroughBackend`):
  the robot has trajectory controllers of its own (MOVO behind ros1_bridge). A validated goal or topic
  trajectory is then handed over whole instead of being sampled here: the control timer polls the
  :class:`RemoteExecution` for the outcome and publishes feedback (desired: this interface's sampling,
  actual: the backend's state), and a cancel, preemption, abort, e-stop or shutdown cancels the remote
  execution (the robot's controller holds). Validation, the e-stop gate and the watchdog stay here.

Execution model: no thread of our own and no blocking callback. A control timer at ``control_rate_hz``
reads the backend, samples each active trajectory, checks tolerances, sends one ``command`` for all groups
and finishes goals; the action's execute callback is a coroutine that awaits a future the control timer
completes. That works under the SingleThreadedExecutor of ``contact_common.node.run_node`` (rclpy resumes
a pending coroutine once per executor wake-up, i.e. at the timers' rate, without busy-waiting), so
``joint_states`` keeps its rate during execution. A lock makes it safe under a MultiThreadedExecutor too.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from contact_common.conversions import stamp_to_sec, to_stamp
from contact_common.qos import LATCHED, RELIABLE
from contact_description import JointLimit
from hand_controller.core.backend import DriverBackend, FirstOrderJoints, JointStateSample
from hand_controller.core.trajectory import (
    INVALID_GOAL,
    INVALID_JOINTS,
    OLD_HEADER_TIMESTAMP,
    SUCCESSFUL,
    JointTolerance,
    MonitorStatus,
    ToleranceMonitor,
    Tolerances,
    Trajectory,
    TrajectoryError,
    TrajectorySampler,
    Watchdog,
    resolve_tolerances,
    validate_trajectory,
)

__all__ = [
    "DriverBackend",
    "DriverConfig",
    "DriverInterface",
    "FirstOrderJoints",
    "JointStateSample",
    "PassThroughBackend",
    "RemoteExecution",
]


@runtime_checkable
class RemoteExecution(Protocol):
    """A trajectory handed to the robot's own controller by a :class:`PassThroughBackend`."""

    def poll(self) -> MonitorStatus:
        """``executing`` while the robot runs it, then its final state (``succeeded``/``aborted``), code and
        message. Non-blocking: called by the control timer."""
        ...

    def cancel(self) -> None:
        """Ask the robot to stop it (its controller holds); a no-op once finished. Best effort, never raises."""
        ...


@runtime_checkable
class PassThroughBackend(DriverBackend, Protocol):
    """A backend whose robot executes whole trajectories itself (see the module docstring)."""

    def follow(
        self, controller: str, trajectory: Trajectory, tolerances: Tolerances, stamp_s: float
    ) -> RemoteExecution:
        """Start ``trajectory`` (validated, in the controller's joint order) on ``controller``'s joints at
        ``stamp_s`` (0: now, the header-stamp convention) with ``tolerances`` (resolved; 0 = not checked
        here). Raises TrajectoryError to refuse the goal; any other exception is a hardware fault."""
        ...


@dataclass(frozen=True)
class DriverConfig:
    """Rates, defaults and names of a :class:`DriverInterface` (the embedding node maps its parameters here).

    Tolerance defaults follow ``control_msgs/JointTolerance``: > 0 is checked, 0 is not; a goal's own
    tolerances override them per joint. ``goal_time_tolerance_s`` 0 waits indefinitely for the goal
    tolerance (JTC); the default 1 s makes a robot that cannot get there fail instead of hang.
    """

    joint_state_rate_hz: float = 100.0
    control_rate_hz: float = 100.0
    feedback_rate_hz: float = 20.0
    watchdog_timeout_s: float = 0.5
    path_position_tolerance: float = 0.0
    goal_position_tolerance: float = 0.0
    stopped_velocity_tolerance: float = 0.01
    goal_time_tolerance_s: float = 1.0
    allow_nonzero_end_velocity: bool = False
    joint_states_topic: str = "joint_states"

    def __post_init__(self) -> None:
        for name in ("joint_state_rate_hz", "control_rate_hz", "feedback_rate_hz"):
            if not getattr(self, name) > 0.0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")

    def default_tolerances(self, joints: Sequence[str]) -> Tolerances:
        path = JointTolerance(position=self.path_position_tolerance)
        goal = JointTolerance(position=self.goal_position_tolerance, velocity=self.stopped_velocity_tolerance)
        return Tolerances({j: path for j in joints}, {j: goal for j in joints}, self.goal_time_tolerance_s)


# The ROS parameters of a node that embeds a DriverInterface, one per DriverConfig field (except the
# topic name). Nodes take these and add their own; ``driver_parameters`` lets them change defaults and
# descriptions, ``driver_config`` maps the declared values back.
_DRIVER_PARAMETER_TEXT = {
    "joint_state_rate_hz": "rate of joint_states [Hz]",
    "control_rate_hz": "rate of the trajectory control loop [Hz]",
    "feedback_rate_hz": "rate of FollowJointTrajectory feedback [Hz]",
    "watchdog_timeout_s": "hold when a streamed joint_trajectory stops for this long [s]; 0: off",
    "path_position_tolerance": "default path tolerance [rad or m]; 0: not checked",
    "goal_position_tolerance": "default goal tolerance [rad or m]; 0: not checked",
    "stopped_velocity_tolerance": "default goal velocity tolerance [rad/s or m/s]; 0: not checked",
    "goal_time_tolerance_s": "default time after the end to reach the goal tolerance [s]; 0: forever",
    "allow_nonzero_end_velocity": "accept trajectories whose last point still moves",
}


def driver_parameters(defaults: Mapping[str, Any] | None = None, notes: Mapping[str, str] | None = None) -> tuple:
    """``contact_common.node.Param`` s for every DriverConfig setting (``defaults``/``notes`` override)."""
    from contact_common.node import Param

    base = DriverConfig()
    defaults, notes = dict(defaults or {}), dict(notes or {})
    return tuple(
        Param(name, defaults.get(name, getattr(base, name)), notes.get(name, text))
        for name, text in _DRIVER_PARAMETER_TEXT.items()
    )


def driver_config(values: Mapping[str, Any]) -> DriverConfig:
    """The DriverConfig of a node's declared parameter values (settings not given keep their default)."""
    base = DriverConfig()
    return DriverConfig(
        **{name: type(getattr(base, name))(values[name]) for name in _DRIVER_PARAMETER_TEXT if name in values}
    )


@dataclass
class _Outcome:
    """What a goal's execute coroutine waits for: ``done`` completes once ``result`` is final."""

    done: Future = field(default_factory=Future)
    result: Any = None
    abort_on_return: bool = False  # rejected before it ran: the execute callback aborts it


@dataclass
class _Run:
    """One trajectory being executed on one controller (from a goal, or streamed on the topic)."""

    controller: str
    joints: list[str]
    sampler: TrajectorySampler
    monitor: ToleranceMonitor
    goal_handle: Any = None  # None for a topic trajectory
    outcome: _Outcome = field(default_factory=_Outcome)
    remote: RemoteExecution | None = None  # a pass-through backend executes it
    last_feedback_s: float = -math.inf


class DriverInterface:
    """Joint states, FollowJointTrajectory servers, e-stop and watchdog for ``backend`` on ``node``.

    ``groups`` maps controller names (``hand_controller``, ``arm_controller``...) to their joints; a joint
    belongs to at most one group, and every grouped joint must be one the backend reports. ``limits`` are
    used to validate trajectories (joints without an entry are unlimited).
    """

    def __init__(
        self,
        node: Any,
        groups: Mapping[str, Sequence[str]],
        limits: Mapping[str, JointLimit] | None,
        backend: DriverBackend,
        config: DriverConfig | None = None,
    ):
        self._node = node
        self._backend = backend
        self._pass_through = callable(getattr(backend, "follow", None))
        self._limits = dict(limits or {})
        self.config = config or DriverConfig()
        self._log = node.get_logger()
        self._lock = threading.RLock()
        self.groups = {str(c): [str(j) for j in joints] for c, joints in groups.items()}
        self._check_groups()

        self._estopped = False
        self._estop_reason = ""
        self._active: dict[str, _Run | None] = {c: None for c in self.groups}
        self._stream_watchdogs = {c: Watchdog(self.config.watchdog_timeout_s, clock=self._now) for c in self.groups}
        self._outcomes: dict[bytes, _Outcome] = {}  # goal id -> what its execute coroutine awaits

        self._joint_state_pub = node.create_publisher(JointState, self.config.joint_states_topic, RELIABLE)
        self._estopped_pub = node.create_publisher(Bool, "~/estopped", LATCHED)
        self._action_servers = []
        self._subscriptions = []
        for controller in self.groups:
            self._action_servers.append(
                ActionServer(
                    node,
                    FollowJointTrajectory,
                    f"{controller}/follow_joint_trajectory",
                    execute_callback=self._execute,
                    goal_callback=lambda _goal: GoalResponse.ACCEPT,  # validated in handle_accepted (see module doc)
                    handle_accepted_callback=lambda handle, c=controller: self._on_goal_accepted(c, handle),
                    cancel_callback=lambda _handle: CancelResponse.ACCEPT,
                )
            )
            self._subscriptions.append(
                node.create_subscription(
                    JointTrajectory,
                    f"{controller}/joint_trajectory",
                    lambda msg, c=controller: self._on_trajectory_topic(c, msg),
                    RELIABLE,
                )
            )
        self._services = [
            node.create_service(Trigger, "~/estop", self._on_estop),
            node.create_service(Trigger, "~/enable", self._on_enable),
        ]
        self._timers = [
            node.create_timer(1.0 / self.config.joint_state_rate_hz, self._publish_joint_states),
            node.create_timer(1.0 / self.config.control_rate_hz, self._control_step),
        ]
        self._publish_estopped()

    # ------------------------------------------------------------------ set-up

    def _check_groups(self) -> None:
        if not self.groups:
            raise ValueError("no controller groups")
        owner: dict[str, str] = {}
        for controller, joints in self.groups.items():
            if not controller or controller.startswith("/") or not joints:
                raise ValueError(f"controller {controller!r}: needs a relative name and at least one joint")
            for joint in joints:
                if joint in owner:
                    raise ValueError(f"joint {joint!r} is in both {owner[joint]!r} and {controller!r}")
                owner[joint] = controller
        sample = self._backend.read()
        missing = sorted(set(owner) - set(sample.names))
        if missing:
            raise ValueError(f"the backend has no joint(s) {', '.join(missing)} (it has {', '.join(sample.names)})")

    def close(self) -> None:
        """Finish every goal (aborted: shutting down) and destroy what was created on the node."""
        with self._lock:
            for controller, run in self._active.items():
                if run is not None:
                    self._finish(run, MonitorStatus("aborted", INVALID_GOAL, "the driver is shutting down"))
                    self._active[controller] = None
        for timer in self._timers:
            self._node.destroy_timer(timer)
        for server in self._action_servers:
            server.destroy()
        for sub in self._subscriptions:
            self._node.destroy_subscription(sub)
        for srv in self._services:
            self._node.destroy_service(srv)

    # ------------------------------------------------------------------ helpers

    def _now(self) -> float:
        return self._node.get_clock().now().nanoseconds * 1e-9

    @property
    def estopped(self) -> bool:
        return self._estopped

    def _read(self) -> JointStateSample | None:
        try:
            sample = self._backend.read()
        except Exception as exc:  # noqa: BLE001 - any backend failure is a hardware fault, reported below
            self._fault(f"backend read failed: {type(exc).__name__}: {exc}")
            return None
        return sample

    def _fault(self, message: str) -> None:
        with self._lock:
            if self._estopped:  # already holding; the joint-state timer would repeat this at its rate
                return
            self._log.error(f"{message}; holding and e-stopping until ~/enable")
            self._engage_estop(message)

    def _hold_run(self, run: _Run, sample: JointStateSample | None) -> None:
        """Hold a run's joints; a pass-through run's robot holds when its execution is cancelled (_finish)."""
        if run.remote is None:
            self._hold_group(run.joints, sample)

    def _hold_group(self, joints: Sequence[str], sample: JointStateSample | None) -> None:
        """Hold some joints where they are measured (the others keep their trajectories)."""
        if sample is None:
            return
        positions = sample.positions_of(joints)
        try:
            self._backend.command(
                {j: float(q) for j, q in zip(joints, positions, strict=True)}, {j: 0.0 for j in joints}
            )
        except Exception as exc:  # noqa: BLE001
            self._fault(f"backend command failed while holding: {type(exc).__name__}: {exc}")

    def _publish_estopped(self) -> None:
        self._estopped_pub.publish(Bool(data=self._estopped))

    # ------------------------------------------------------------------ joint states

    def _publish_joint_states(self) -> None:
        sample = self._read()
        if sample is None:
            return
        msg = JointState()
        msg.header.stamp = self._node.get_clock().now().to_msg() if sample.stamp is None else to_stamp(sample.stamp)
        msg.name = list(sample.names)
        msg.position = np.asarray(sample.position, dtype=float).tolist()
        msg.velocity = np.asarray(sample.velocity, dtype=float).tolist()
        msg.effort = np.asarray(sample.effort, dtype=float).tolist()
        self._joint_state_pub.publish(msg)

    # ------------------------------------------------------------------ starting trajectories

    def _make_run(
        self,
        controller: str,
        trajectory: JointTrajectory,
        goal: Any,
        goal_handle: Any,
        sample: JointStateSample,
    ) -> _Run:
        """Validate and build a run; raises TrajectoryError with the FollowJointTrajectory code."""
        if self._estopped:
            raise TrajectoryError(INVALID_GOAL, f"e-stop active ({self._estop_reason}); call ~/enable first")
        joints = self.groups[controller]
        if goal is not None and len(goal.multi_dof_trajectory.points) > 0:
            raise TrajectoryError(INVALID_GOAL, "multi-DOF trajectories are not supported by this driver")
        current = dict(zip(sample.names, np.asarray(sample.position, dtype=float).tolist(), strict=True))
        validated = validate_trajectory(
            trajectory.joint_names,
            trajectory.points,
            self._limits,
            joints,
            start_state=current,
            allow_nonzero_end_velocity=self.config.allow_nonzero_end_velocity,
        )
        if validated.efforts is not None:
            raise TrajectoryError(INVALID_GOAL, "trajectories with effort are not supported (position control)")
        defaults = self.config.default_tolerances(joints)
        if goal is not None:
            if len(goal.component_path_tolerance) or len(goal.component_goal_tolerance):
                raise TrajectoryError(
                    INVALID_JOINTS, "component tolerances name multi-DOF joints; this driver has none"
                )
            tolerances = resolve_tolerances(
                joints,
                defaults,
                goal.path_tolerance,
                goal.goal_tolerance,
                goal.goal_time_tolerance.sec + goal.goal_time_tolerance.nanosec * 1e-9,
            )
        else:
            tolerances = defaults
        now = self._now()
        stamp_s = stamp_to_sec(trajectory.header.stamp)
        start_s = now if stamp_s == 0.0 else stamp_s
        if start_s + validated.duration_s < now:
            raise TrajectoryError(
                OLD_HEADER_TIMESTAMP,
                f"the trajectory ended {now - start_s - validated.duration_s:.3f} s ago (header stamp {stamp_s:.3f})",
            )
        sampler = TrajectorySampler(
            validated, sample.positions_of(joints), sample.velocities_of(joints), start_time_s=start_s
        )
        monitor = ToleranceMonitor(joints, tolerances, sampler.end_time_s)
        run = _Run(controller, joints, sampler, monitor, goal_handle)
        if self._pass_through:
            try:
                run.remote = self._backend.follow(controller, validated, tolerances, stamp_s)
            except TrajectoryError:
                raise
            except Exception as exc:  # noqa: BLE001 - a hardware fault, and this goal cannot run
                self._fault(f"backend follow failed: {type(exc).__name__}: {exc}")
                raise TrajectoryError(INVALID_GOAL, f"the backend failed: {type(exc).__name__}: {exc}") from None
        return run

    def _replace_run(self, controller: str, run: _Run | None, reason: str) -> None:
        old = self._active[controller]
        if old is not None:
            self._finish(old, MonitorStatus("preempted", INVALID_GOAL, reason))
        self._active[controller] = run

    def _on_goal_accepted(self, controller: str, goal_handle: Any) -> None:
        goal = goal_handle.request
        with self._lock:
            sample = self._read()
            try:
                if sample is None:
                    raise TrajectoryError(  # a failed read has e-stopped the driver (_fault)
                        INVALID_GOAL, f"e-stop active ({self._estop_reason}); call ~/enable once the hardware answers"
                    )
                run = self._make_run(controller, goal.trajectory, goal, goal_handle, sample)
            except TrajectoryError as exc:
                self._log.warning(f"{controller}: goal refused: {exc}")
                outcome = _Outcome(abort_on_return=True)
                outcome.result = FollowJointTrajectory.Result(error_code=exc.fjt_code, error_string=exc.message)
                outcome.done.set_result(True)
                self._outcomes[_goal_id(goal_handle)] = outcome
                goal_handle.execute()  # ABORT is only legal from EXECUTING
                return
            # Registered before execute(): under a MultiThreadedExecutor the coroutine may start at once.
            self._outcomes[_goal_id(goal_handle)] = run.outcome
            goal_handle.execute()
            self._replace_run(controller, run, "preempted by a new goal")
            self._log.info(
                f"{controller}: executing a {len(run.sampler.trajectory)}-point trajectory of "
                f"{run.sampler.trajectory.duration_s:.3f} s"
            )

    def _on_trajectory_topic(self, controller: str, msg: JointTrajectory) -> None:
        with self._lock:
            sample = self._read()
            if sample is None:
                return
            if len(msg.points) == 0:
                self._replace_run(controller, None, "stopped by an empty trajectory on the topic")
                self._hold_group(self.groups[controller], sample)
                self._stream_watchdogs[controller].disarm()
                return
            try:
                run = self._make_run(controller, msg, None, None, sample)
            except TrajectoryError as exc:
                self._log.warning(f"{controller}/joint_trajectory: ignored: {exc}", throttle_duration_sec=1.0)
                return
            self._replace_run(controller, run, "preempted by a trajectory on the joint_trajectory topic")
            self._stream_watchdogs[controller].kick()

    # ------------------------------------------------------------------ action execution

    async def _execute(self, goal_handle: Any) -> Any:
        with self._lock:
            outcome = self._outcomes.get(_goal_id(goal_handle))
        if outcome is None:  # cannot happen: every accepted goal is registered in _on_goal_accepted
            goal_handle.abort()
            return FollowJointTrajectory.Result(error_code=INVALID_GOAL, error_string="internal: unknown goal")
        await outcome.done  # completed by the control timer, a preemption, a cancel or the e-stop
        with self._lock:
            self._outcomes.pop(_goal_id(goal_handle), None)
            if outcome.abort_on_return and goal_handle.is_active:
                goal_handle.abort()
        return outcome.result

    def _finish(self, run: _Run, status: MonitorStatus) -> None:
        """End a run: set the goal's terminal state and result (caller holds the lock)."""
        if run.outcome.done.done():
            return
        if run.remote is not None and status.state != "succeeded":
            try:
                run.remote.cancel()  # a no-op when the robot ended it itself
            except Exception as exc:  # noqa: BLE001 - the contract says it does not raise; stopping anyway
                self._log.error(f"{run.controller}: cancelling the robot's execution failed: {exc}")
        run.outcome.result = FollowJointTrajectory.Result(error_code=status.code, error_string=status.error_string)
        handle = run.goal_handle
        if handle is not None and handle.is_active:
            if status.state == "succeeded":
                handle.succeed()
            elif status.state in ("canceled", "preempted"):
                _cancel(handle)
            else:
                handle.abort()
        if status.state != "succeeded":
            # One call site per severity: rclpy refuses a call site that changes its severity (ValueError), which
            # killed the control timer at the first abort after a preemption.
            text = f"{run.controller}: {status.state}: {status.error_string or 'done'}"
            if status.state in ("canceled", "preempted"):
                self._log.info(text)
            else:
                self._log.warning(text)
        run.outcome.done.set_result(True)

    # ------------------------------------------------------------------ control loop

    def _control_step(self) -> None:
        with self._lock:
            if not any(self._active.values()):
                return
            sample = self._read()
            if sample is None:
                return
            now = self._now()
            positions: dict[str, float] = {}
            velocities: dict[str, float] = {}
            for controller, run in list(self._active.items()):
                if run is None:
                    continue
                handle = run.goal_handle
                if handle is not None and handle.is_cancel_requested:
                    self._hold_run(run, sample)
                    self._finish(run, MonitorStatus("canceled", SUCCESSFUL, "canceled; holding position"))
                    self._active[controller] = None
                    continue
                if handle is None and self._stream_watchdogs[controller].expired(now):
                    self._log.warning(
                        f"{controller}: no trajectory on {controller}/joint_trajectory for "
                        f"{self.config.watchdog_timeout_s:g} s: holding position"
                    )
                    self._stream_watchdogs[controller].disarm()
                    self._hold_run(run, sample)
                    self._finish(run, MonitorStatus("aborted", INVALID_GOAL, "watchdog: the command stream stopped"))
                    self._active[controller] = None
                    continue
                desired = run.sampler.sample(now)
                actual_q = sample.positions_of(run.joints)
                actual_v = sample.velocities_of(run.joints)
                if run.remote is None:
                    status = run.monitor.update(now, desired, actual_q, actual_v)
                else:
                    status = run.remote.poll()
                if handle is not None and now - run.last_feedback_s >= 1.0 / self.config.feedback_rate_hz:
                    run.last_feedback_s = now
                    handle.publish_feedback(_feedback(run.joints, desired, actual_q, actual_v, self._node))
                if status.state == "aborted":
                    self._hold_run(run, sample)
                    self._finish(run, status)
                    self._active[controller] = None
                    continue
                if run.remote is None:
                    for j, q, v in zip(run.joints, desired.positions, desired.velocities, strict=True):
                        positions[j] = float(q)
                        velocities[j] = float(v)
                if status.state == "succeeded":
                    self._finish(run, status)
                    self._active[controller] = None
            if positions:
                try:
                    self._backend.command(positions, velocities)
                except Exception as exc:  # noqa: BLE001
                    self._fault(f"backend command failed: {type(exc).__name__}: {exc}")

    # ------------------------------------------------------------------ e-stop

    def _engage_estop(self, reason: str) -> None:
        self._estopped = True
        self._estop_reason = reason
        for controller, run in self._active.items():
            if run is not None:
                self._finish(run, MonitorStatus("aborted", INVALID_GOAL, f"e-stop: {reason}"))
                self._active[controller] = None
        try:
            self._backend.hold()
        except Exception as exc:  # noqa: BLE001 - already stopping; report and stay e-stopped
            self._log.error(f"backend hold failed during e-stop: {type(exc).__name__}: {exc}")
        self._publish_estopped()

    def _on_estop(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            self._engage_estop("~/estop called")
        self._log.warning("e-stop: holding every joint; goals are refused until ~/enable")
        response.success = True
        response.message = "e-stopped: holding position; call ~/enable to accept goals again"
        return response

    def _on_enable(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        with self._lock:
            was = self._estopped
            recover = getattr(self._backend, "recover", None)
            if was and callable(recover):
                try:
                    recover()  # e.g. reconnect a bus
                except Exception as exc:  # noqa: BLE001 - reported to the caller; stays e-stopped
                    response.success = False
                    response.message = f"cannot enable: backend recovery failed: {type(exc).__name__}: {exc}"
                    return response
            try:
                self._backend.read()  # the hardware must answer before goals are taken
            except Exception as exc:  # noqa: BLE001 - reported to the caller; stays e-stopped
                response.success = False
                response.message = f"cannot enable: backend read failed: {type(exc).__name__}: {exc}"
                return response
            self._estopped = False
            self._estop_reason = ""
            self._publish_estopped()
        if was:
            self._log.info("enabled: accepting goals")
        response.success = True
        response.message = "enabled" if was else "already enabled"
        return response


def _goal_id(handle: Any) -> bytes:
    return bytes(handle.goal_id.uuid)


def _cancel(handle: Any) -> None:
    """End an executing goal CANCELED, also without a cancel request (a preemption, as JTC does)."""
    from rclpy.action.server import GoalEvent

    if not handle.is_cancel_requested:
        # EXECUTING -> CANCELING is the transition a cancel request makes; rclpy has no public call for it.
        handle._update_state(GoalEvent.CANCEL_GOAL)
    handle.canceled()


def _point(positions, velocities=None, t_s: float = 0.0) -> JointTrajectoryPoint:
    point = JointTrajectoryPoint()
    point.positions = np.asarray(positions, dtype=float).tolist()
    if velocities is not None:
        point.velocities = np.asarray(velocities, dtype=float).tolist()
    sec = math.floor(t_s)
    point.time_from_start = Duration(sec=int(sec), nanosec=int((t_s - sec) * 1e9))
    return point


def _feedback(joints, desired, actual_q, actual_v, node) -> Any:
    feedback = FollowJointTrajectory.Feedback()
    feedback.header.stamp = node.get_clock().now().to_msg()
    feedback.joint_names = list(joints)
    feedback.desired = _point(desired.positions, desired.velocities)
    feedback.actual = _point(actual_q, actual_v)
    error_v = None if actual_v is None else np.asarray(desired.velocities) - np.asarray(actual_v)
    feedback.error = _point(np.asarray(desired.positions) - np.asarray(actual_q), error_v)
    return feedback

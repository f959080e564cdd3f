"""The driver_node backends without DDS: Flexiv's RDK adapter (against a fake ``flexivrdk``), the LEAP backend
(against the emulated bus, clock frozen) and the MOVO bridge's goal conversion and remote-goal state."""

from __future__ import annotations

import dataclasses
import math
import sys
import time
import types
from enum import Enum
from typing import ClassVar

import numpy as np
import pytest

from hand_controller.core.trajectory import (
    EXECUTING,
    INVALID_GOAL,
    JointTolerance,
    Tolerances,
    Trajectory,
)

# ---------------------------------------------------------------------------------------------------------------
# Flexiv RDK: a FAKE of the flexivrdk API surface (RDK 1.6 Python API), not Flexiv's code. It records calls so
# that the tests check what the adapter asks of the RDK; its behaviour is only what the documentation states.


class FakeMode(Enum):
    IDLE = 0
    NRT_JOINT_POSITION = 1
    NRT_PRIMITIVE_EXECUTION = 2


class FakeRobot:
    """Stands in for ``flexivrdk.Robot``: the calls the adapter makes, with state a test can set."""

    DOF = 7

    def __init__(self, serial, network_interface_whitelist):
        self.serial, self.whitelist = serial, list(network_interface_whitelist)
        self.calls: list[tuple] = []
        self.is_connected, self.has_fault, self.clears_fault = True, False, True
        self.operational_after = 3  # operational() turns true after this many polls once enabled
        self.enabled, self._polls, self._mode = False, 0, FakeMode.IDLE
        self.q = [0.1 * (i + 1) for i in range(self.DOF)]
        self.dtheta = [0.01 * i for i in range(self.DOF)]
        self.tau = [1.0 + i for i in range(self.DOF)]
        FakeRdk.robots.append(self)

    def info(self):
        return types.SimpleNamespace(DoF=self.DOF, q_min=[-2.8] * self.DOF, q_max=[2.8] * self.DOF,
                                     dq_max=[2.0] * self.DOF)

    def connected(self):
        return self.is_connected

    def fault(self):
        return self.has_fault

    def ClearFault(self, timeout_sec=30):  # the RDK's names
        self.calls.append(("ClearFault", timeout_sec))
        if self.clears_fault:
            self.has_fault = False
        return not self.has_fault

    def Enable(self):
        self.calls.append(("Enable",))
        self.enabled, self._polls = True, 0

    def operational(self, verbose=True):
        if self.enabled and not self.has_fault:
            self._polls += 1
        return self.enabled and not self.has_fault and self._polls > self.operational_after

    def SwitchMode(self, mode):
        self.calls.append(("SwitchMode", mode))
        self._mode = mode

    def mode(self):
        return self._mode

    def states(self):
        return types.SimpleNamespace(q=list(self.q), dtheta=list(self.dtheta), tau=list(self.tau))

    def SendJointPosition(self, positions, velocities, accelerations, max_vel, max_acc):
        self.calls.append(("SendJointPosition", positions, velocities, accelerations, max_vel, max_acc))

    def Stop(self):
        self.calls.append(("Stop",))
        self._mode = FakeMode.IDLE


class FakeRdk(types.ModuleType):
    robots: ClassVar[list[FakeRobot]] = []

    def __init__(self):
        super().__init__("flexivrdk")
        self.Mode = FakeMode
        self.Robot = FakeRobot
        FakeRdk.robots = []


ARM = [f"joint{i}" for i in range(1, 8)]


@pytest.fixture
def rdk(monkeypatch):
    fake = FakeRdk()
    monkeypatch.setitem(sys.modules, "flexivrdk", fake)
    return fake


def make_arm(rdk, **kwargs):
    from hand_controller.drivers.flexiv_backend import RdkArm

    clock = [0.0]

    def sleep(dt):
        clock[0] += dt

    return RdkArm(rdk, "Rizon4s-123456", ["192.168.2.100"], sleep=sleep, clock=lambda: clock[0], **kwargs)


def test_import_flexivrdk_finds_the_module_or_says_how_to_install_it(rdk, monkeypatch):
    from hand_controller.drivers.flexiv_backend import BackendUnavailable, import_flexivrdk

    assert import_flexivrdk() is rdk
    monkeypatch.setitem(sys.modules, "flexivrdk", None)  # import raises ImportError
    with pytest.raises(BackendUnavailable, match=r"flexivrdk.*pip install flexivrdk") as info:
        import_flexivrdk()
    assert "\n" not in str(info.value)


def test_rdk_arm_clears_the_fault_enables_and_switches_to_nrt_joint_position(rdk):
    arm = make_arm(rdk)
    robot = rdk.robots[0]
    assert (robot.serial, robot.whitelist) == ("Rizon4s-123456", ["192.168.2.100"])
    assert arm.dof == 7
    robot.has_fault = True
    arm.start()
    assert [c[0] for c in robot.calls] == ["ClearFault", "Enable", "SwitchMode"]
    assert robot.calls[-1] == ("SwitchMode", FakeMode.NRT_JOINT_POSITION)
    assert arm.problem() is None


def test_rdk_arm_start_fails_clearly(rdk):
    arm = make_arm(rdk, timeout_s=2.0)
    robot = rdk.robots[0]
    robot.operational_after = 10**9  # e-stop pressed, say
    with pytest.raises(RuntimeError, match=r"did not become operational within 2 s.*e-stop"):
        arm.start()
    robot.has_fault, robot.clears_fault = True, False
    with pytest.raises(RuntimeError, match="fault cannot be cleared"):
        arm.start()


def test_flexiv_backend_streams_named_joints_in_rdk_order(rdk):
    from hand_controller.drivers.flexiv_backend import DEFAULT_MAX_ACC_RAD_S2, FlexivArmBackend

    arm = make_arm(rdk)
    robot = rdk.robots[0]
    backend = FlexivArmBackend(arm, ARM, max_velocities=[2.0, 2.0, 2.4, 2.4, 4.0, 4.0, math.inf])
    sample = backend.read()
    assert sample.names == tuple(ARM)
    np.testing.assert_allclose(sample.position, robot.q)
    np.testing.assert_allclose(sample.velocity, robot.dtheta)
    np.testing.assert_allclose(sample.effort, robot.tau)

    robot.calls.clear()
    backend.command({"joint3": 1.0, "joint1": -0.5}, {"joint3": 0.2})
    backend.command({"joint7": 0.7})
    (_, q, dq, acc, vmax, amax), (_, q2, dq2, *_rest) = robot.calls
    assert q == pytest.approx([-0.5, 0.2, 1.0, 0.4, 0.5, 0.6, 0.7])  # unnamed joints at the measured start
    assert dq == pytest.approx([0, 0, 0.2, 0, 0, 0, 0]) and acc == [0.0] * 7
    assert vmax == pytest.approx([2.0, 2.0, 2.4, 2.4, 4.0, 4.0, 2.0])  # no URDF limit: the RDK examples' 2 rad/s
    assert amax == [DEFAULT_MAX_ACC_RAD_S2] * 7
    assert q2 == pytest.approx([-0.5, 0.2, 1.0, 0.4, 0.5, 0.6, 0.7]) and dq2[2] == 0.0  # last set-points kept


def test_flexiv_backend_faults_hold_and_recover(rdk):
    from hand_controller.drivers.flexiv_backend import FlexivArmBackend

    arm = make_arm(rdk)
    robot = rdk.robots[0]
    backend = FlexivArmBackend(arm, ARM)
    robot.q = [0.3] * 7
    robot.calls.clear()
    backend.hold()
    assert robot.calls[-1][1] == [0.3] * 7 and robot.calls[-1][2] == [0.0] * 7

    robot.has_fault = True
    with pytest.raises(RuntimeError, match="reports a fault"):
        backend.read()
    with pytest.raises(RuntimeError, match="reports a fault"):
        backend.command({"joint1": 0.0})
    robot.calls.clear()
    backend.hold()  # nothing is sent to a faulted robot
    assert robot.calls == []
    backend.recover()
    assert [c[0] for c in robot.calls] == ["ClearFault", "Enable", "SwitchMode"]
    assert backend.read().names == tuple(ARM)

    robot.is_connected = False
    with pytest.raises(RuntimeError, match="connection to Rizon4s-123456 is lost"):
        backend.read()
    robot.is_connected = True
    robot.SwitchMode(FakeMode.IDLE)  # someone switched it in Flexiv Elements
    with pytest.raises(RuntimeError, match="left the NRT_JOINT_POSITION mode"):
        backend.read()
    backend.close()
    assert robot.calls[-1] == ("Stop",)


def test_flexiv_backend_refuses_a_description_with_other_joints(rdk):
    from hand_controller.drivers.flexiv_backend import FlexivArmBackend

    with pytest.raises(ValueError, match="has 7 joints"):
        FlexivArmBackend(make_arm(rdk), ARM[:6])


# ---------------------------------------------------------------------------------------------------------------
# LEAP: the backend over the emulated bus (clock frozen: motion only on bus.step)


@pytest.fixture
def leap():
    from contact_common.testing import repo_root
    from hand_controller.drivers.dynamixel_hand import DynamixelHand, HandConfig
    from hand_controller.drivers.leap_backend import LeapHandBackend
    from hand_controller.testing.dxl_emulator import LATENCY_TIMER_MS, EmulatedBus

    config = HandConfig.from_yaml(repo_root() / "config" / "hands" / "leap_hand_dynamixel.yaml")
    # Slack for the emulator thread of this process on a loaded machine (see hand_controller.testing.dxl_emulator).
    config = dataclasses.replace(config, latency_timer_ms=LATENCY_TIMER_MS)
    bus = EmulatedBus(realtime=False)
    backend = LeapHandBackend(DynamixelHand(bus.port_name, config), poll_rate_hz=200.0)
    yield bus, backend
    backend.close()
    bus.close()


def wait_until(predicate, timeout=5.0, what="condition"):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.002)


def read_error(backend) -> str:
    """The message of the HandBusError a read raises now, '' when it succeeds."""
    from hand_controller.drivers.dynamixel_hand import HandBusError

    try:
        backend.read()
    except HandBusError as exc:
        return str(exc)
    return ""


def test_leap_read_is_served_by_the_poll_thread(leap):
    from hand_controller.testing.dxl_emulator import INST_SYNC_READ

    bus, backend = leap
    start = backend.polls
    wait_until(lambda: backend.polls >= start + 5, what="polls")
    bus.set_present(2, position_ticks=2048 + 300)
    wait_until(lambda: abs(backend.read().positions_of(["2"])[0] - 300 * 2 * math.pi / 4096) < 1e-9,
               what="the poll to see the new position")
    bus.clear_log()
    polls = backend.polls
    for _ in range(200):
        backend.read()
    reads_on_bus = len(bus.instructions(INST_SYNC_READ))
    assert reads_on_bus <= backend.polls - polls + 1  # read() itself puts nothing on the bus
    assert backend.effort_limits_A == {str(i): 0.35 for i in range(16)}


def test_leap_poll_rate_must_be_at_least_100_hz(leap):
    from hand_controller.drivers.leap_backend import LeapHandBackend

    _bus, backend = leap
    with pytest.raises(ValueError, match=">= 100"):
        LeapHandBackend(backend.hand, poll_rate_hz=50.0)


def test_leap_command_writes_goal_positions_by_name(leap):
    bus, backend = leap
    backend.command({"5": 0.5, "12": 0.25})
    wait_until(lambda: bus.register(5, "goal_position") == 2048 + round(0.5 / (2 * math.pi / 4096)), what="write")
    assert bus.register(12, "goal_position") == 2048 + round(0.25 / (2 * math.pi / 4096))


def test_leap_command_never_waits_for_a_read_in_flight(leap):
    # The control loop commands at its rate while the bus thread polls: a command that waited for the poll's reply
    # (a slow bus: up to the reply deadline) held the driver's control step, and a watchdog's hold with it. The
    # command is queued and goes out as soon as the read ends, before the next poll.
    from hand_controller.testing.dxl_emulator import INST_SYNC_READ, INST_SYNC_WRITE

    bus, backend = leap
    with bus._lock:  # the emulated motors cannot answer while the test holds their lock: the poll's read waits
        bus.clear_log()

        def reading() -> bool:
            if backend.hand._lock.acquire(blocking=False):
                backend.hand._lock.release()
                return False
            return True

        wait_until(reading, what="the poll thread to wait for a reply")
        polls = backend.polls
        backend.command({"5": 0.5})
        assert backend.polls == polls and reading(), "command() returned only after the read in flight ended"
    target = 2048 + round(0.5 / (2 * math.pi / 4096))
    wait_until(lambda: bus.register(5, "goal_position") == target, what="the queued write")
    # The write goes out before the next poll: at most the read in flight precedes it (on a loaded machine the
    # poll thread can still hold the hand's lock over a reply it got before the log was cleared).
    log = [p.instruction for p in bus.instructions()]
    assert INST_SYNC_WRITE in log and log[:log.index(INST_SYNC_WRITE)].count(INST_SYNC_READ) <= 1, log
    assert backend.writes >= 1


def test_leap_silent_bus_latches_until_recover_reconnects(leap):
    from hand_controller.drivers.dynamixel_hand import HandBusError
    from hand_controller.testing.dxl_emulator import INST_PING

    bus, backend = leap
    bus.disconnect("silent")
    # The poll thread's bus timeout latches the disconnect. A read may fail earlier, as stale, and on a loaded
    # machine also between the hand marking itself disconnected and the poll thread latching its error: wait for
    # the latched error itself.
    wait_until(lambda: "no status packet" in read_error(backend), what="the timeout to latch")
    assert not backend.hand.connected
    with pytest.raises(HandBusError, match=f"{bus.port_name}.*no status packet"):
        backend.read()
    with pytest.raises(HandBusError, match="no status packet"):  # the latched error, not a new one
        backend.command({"0": 0.1})
    backend.hold()  # nothing can be sent: a no-op, not an error
    with pytest.raises(HandBusError):
        backend.recover()  # still silent: reconnecting fails, the driver stays e-stopped
    bus.reconnect()
    bus.clear_log()
    backend.recover()
    assert backend.hand.connected and {p.dxl_id for p in bus.instructions(INST_PING)} == set(range(16))
    polls = backend.polls
    wait_until(lambda: backend.polls > polls + 3, what="polling to resume")
    assert len(backend.read().names) == 16


def test_leap_corruption_retried_or_latched_without_reconnect(leap):
    from hand_controller.drivers.dynamixel_hand import HandBusError
    from hand_controller.testing.dxl_emulator import INST_PING

    bus, backend = leap
    bus.corrupt_next(1)
    polls = backend.polls
    wait_until(lambda: backend.polls > polls + 3, what="polls after one corrupted reply")
    backend.read()  # retried: no error
    bus.corrupt_next(10**9)
    wait_until(lambda: "corrupted status packet" in read_error(backend), what="persistent corruption to latch")
    with bus._lock:
        bus._corrupt = 0  # EmulatedBus has no public "stop corrupting"
    with pytest.raises(HandBusError, match="corrupted status packet"):
        backend.read()
    assert backend.hand.connected
    bus.clear_log()
    backend.recover()
    assert bus.instructions(INST_PING) == []  # still connected: no reconnect, just a fresh read
    backend.read()


# ---------------------------------------------------------------------------------------------------------------
# MOVO bridge: what goes to the robot, and how its answers become outcomes


def test_trajectory_goal_carries_the_validated_trajectory_and_tolerances():
    from hand_controller.drivers.movo_bridge import trajectory_goal

    nan = math.nan
    trajectory = Trajectory(("a", "b"), np.array([0.5, 1.25]), np.array([[0.1, 0.2], [0.3, 0.4]]),
                            np.array([[nan, nan], [0.0, 0.0]]), None)
    tolerances = Tolerances({"a": JointTolerance(position=0.05)}, {"a": JointTolerance(0.01, 0.02)}, 1.5)
    goal = trajectory_goal(trajectory, tolerances, 0.0)
    assert list(goal.trajectory.joint_names) == ["a", "b"]
    assert (goal.trajectory.header.stamp.sec, goal.trajectory.header.stamp.nanosec) == (0, 0)  # start now
    p0, p1 = goal.trajectory.points
    assert list(p0.positions) == [0.1, 0.2] and list(p0.velocities) == [] and list(p0.accelerations) == []
    assert list(p1.velocities) == [0.0, 0.0]
    assert (p0.time_from_start.sec, p0.time_from_start.nanosec) == (0, 500_000_000)
    assert (p1.time_from_start.sec, p1.time_from_start.nanosec) == (1, 250_000_000)
    assert [(t.name, t.position) for t in goal.path_tolerance] == [("a", 0.05)]
    assert [(t.name, t.position, t.velocity) for t in goal.goal_tolerance] == [("a", 0.01, 0.02)]
    assert (goal.goal_time_tolerance.sec, goal.goal_time_tolerance.nanosec) == (1, 500_000_000)
    stamped = trajectory_goal(trajectory, tolerances, 12.5)
    assert (stamped.trajectory.header.stamp.sec, stamped.trajectory.header.stamp.nanosec) == (12, 500_000_000)


class FakeHandle:
    """A ClientGoalHandle stand-in: rclpy Futures completed by the test."""

    def __init__(self, accepted=True):
        from rclpy.task import Future

        self.accepted = accepted
        self.result_future = Future()
        self.cancels = 0

    def get_result_async(self):
        return self.result_future

    def cancel_goal_async(self):
        self.cancels += 1


class FakeClient:
    def __init__(self):
        from rclpy.task import Future

        self.goal_future = Future()
        self.goals = []

    def send_goal_async(self, goal):
        self.goals.append(goal)
        return self.goal_future


def remote_goal(clock=None):
    from hand_controller.drivers.movo_bridge import RemoteGoal

    client = FakeClient()
    goal = RemoteGoal(client, "/movo/right_arm_controller/follow_joint_trajectory", 2.0,
                      clock or time.monotonic)
    goal.send(object())
    return client, goal


def wrapped_result(status, code=0, message=""):
    from control_msgs.action import FollowJointTrajectory

    return types.SimpleNamespace(status=status,
                                 result=FollowJointTrajectory.Result(error_code=code, error_string=message))


def test_remote_goal_success_and_abort_come_from_the_robot():
    from action_msgs.msg import GoalStatus

    client, goal = remote_goal()
    assert goal.poll() is EXECUTING
    handle = FakeHandle()
    client.goal_future.set_result(handle)
    assert goal.poll() is EXECUTING
    handle.result_future.set_result(wrapped_result(GoalStatus.STATUS_SUCCEEDED))
    assert goal.poll().state == "succeeded"
    goal.cancel()  # after the end: nothing sent
    assert handle.cancels == 0

    client, goal = remote_goal()
    handle = FakeHandle()
    client.goal_future.set_result(handle)
    handle.result_future.set_result(wrapped_result(GoalStatus.STATUS_ABORTED, -4, "path tolerance violated"))
    status = goal.poll()
    assert (status.state, status.code) == ("aborted", -4)
    assert "right_arm_controller" in status.error_string and "path tolerance violated" in status.error_string


def test_remote_goal_rejected_unanswered_or_cancelled():
    from action_msgs.msg import GoalStatus

    client, goal = remote_goal()
    client.goal_future.set_result(FakeHandle(accepted=False))
    assert (goal.poll().state, goal.poll().code) == ("aborted", INVALID_GOAL) and "rejected" in goal.poll().error_string

    now = [0.0]
    client, goal = remote_goal(lambda: now[0])
    now[0] = 2.5
    assert "did not answer the goal within 2 s" in goal.poll().error_string

    client, goal = remote_goal()
    goal.cancel()  # before the robot answered: cancelled as soon as it accepts
    handle = FakeHandle()
    client.goal_future.set_result(handle)
    assert handle.cancels == 1 and goal.poll().state == "aborted"

    client, goal = remote_goal()
    handle = FakeHandle()
    client.goal_future.set_result(handle)
    goal.cancel()
    assert handle.cancels == 1
    handle.result_future.set_result(wrapped_result(GoalStatus.STATUS_CANCELED))  # the robot confirms later
    assert goal.poll().error_string == "canceled by the driver"

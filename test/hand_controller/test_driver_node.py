"""driver_node across processes, one backend at a time.

- LEAP (``backend:=leap_dynamixel``): an emulated Dynamixel bus on a pty in this process, behind a symlink
  (as ``/dev/serial/by-id/...`` is behind udev's), with a hand config whose motor IDs are shuffled, so that
  every check by joint name also checks the joint → motor mapping. Goals move the emulated motors; an
  unplugged bus e-stops the driver, which names the port, until the bus is back and ``~/enable`` reconnects.
- Flexiv (``backend:=flexiv_rdk``): ``flexivrdk`` is not installable here; the node must say so in one line.
- MOVO (``backend:=movo_bridge``): ``sim_node robot:=movo`` in ``/movo_robot`` plays the robot behind
  ros1_bridge; the driver in ``/movo`` forwards goals to it and mirrors its joint states.

Every wait is for matching or for a state, with a timeout; never a fixed sleep.
"""

from __future__ import annotations

import math
import os
import random
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml

pytestmark = pytest.mark.dds

ROOT = Path(__file__).resolve().parents[2]
HAND_CONFIG = ROOT / "config" / "hands" / "leap_hand_dynamixel.yaml"
TIMEOUT = 15.0


# ----------------------------------------------------------------------------------------------- helpers


def wait_future(future, timeout: float = TIMEOUT):
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f"no answer within {timeout} s")
    return future.result()


def in_executor(ros, make_future, timeout: float = TIMEOUT):
    """``await make_future()`` on the harness's executor (see ``RosHarness.in_executor``)."""
    return ros.in_executor(make_future, timeout)


def trajectory_goal(joints, targets, duration_s: float):
    from control_msgs.action import FollowJointTrajectory
    from trajectory_msgs.msg import JointTrajectoryPoint

    goal = FollowJointTrajectory.Goal()
    goal.trajectory.joint_names = list(joints)
    point = JointTrajectoryPoint(positions=[float(q) for q in targets], velocities=[0.0] * len(joints))
    point.time_from_start.sec = int(duration_s)
    point.time_from_start.nanosec = round((duration_s % 1) * 1e9)
    goal.trajectory.points = [point]
    return goal


class Driver:
    """Clients of one driver_node's interface (``ns``, node name ``driver``) on the harness node."""

    def __init__(self, ros, proc, ns: str, controllers):
        from control_msgs.action import FollowJointTrajectory
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Bool

        from contact_common.qos import LATCHED

        self.ros, self.proc, self.ns = ros, proc, ns
        self.clients = {c: ros.action_client(FollowJointTrajectory, f"{ns}/{c}/follow_joint_trajectory")
                        for c in controllers}
        for name, client in self.clients.items():
            assert client.wait_for_server(timeout_sec=TIMEOUT), f"{name} server not up\n{proc.output()}"
        self.states = ros.subscribe(JointState, f"{ns}/joint_states", qos=50)
        self.estopped = ros.subscribe(Bool, f"{ns}/driver/estopped", qos=LATCHED)
        self.states.wait_for(1)
        assert self.estopped.wait_for(1)[-1].data is False

    def close(self) -> None:
        for client in self.clients.values():
            self.ros.destroy(client)
        self.ros.unsubscribe(self.states)
        self.ros.unsubscribe(self.estopped)

    def run(self, controller: str, goal, timeout: float = TIMEOUT):
        """Send a goal and wait for its result (the driver accepts every goal and aborts invalid ones)."""
        handle = in_executor(self.ros, lambda: self.clients[controller].send_goal_async(goal))
        assert handle.accepted
        return in_executor(self.ros, handle.get_result_async, timeout).result

    def positions(self, joints) -> np.ndarray:
        msg = self.next_state()
        index = {n: i for i, n in enumerate(msg.name)}
        return np.array([msg.position[index[j]] for j in joints])

    def next_state(self):
        return self.states.wait_for(len(self.states) + 1)[-1]

    def trigger(self, service: str):
        from std_srvs.srv import Trigger

        return self.ros.call(Trigger, f"{self.ns}/driver/{service}", Trigger.Request())

    def wait_estopped(self, value: bool, timeout: float = TIMEOUT) -> None:
        self.ros.wait_until(lambda: self.estopped.messages[-1].data is value, timeout, f"estopped = {value}")


# ----------------------------------------------------------------------------------------------- LEAP


@pytest.fixture(scope="module")
def leap(request, tmp_path_factory):
    """An emulated LEAP bus (shuffled motor IDs) and a driver_node on it, for the LEAP tests in order."""
    from hand_controller.drivers.dynamixel_hand import HandConfig
    from hand_controller.testing.dxl_emulator import LATENCY_TIMER_MS, EmulatedBus

    ros = request.getfixturevalue("ros")
    launch = request.getfixturevalue("launch_module")
    tmp = tmp_path_factory.mktemp("leap")
    data = yaml.safe_load(HAND_CONFIG.read_text())
    # The emulator answers from a thread of this process, which a loaded machine can starve past a USB
    # adapter's reply window: the driver allows the emulator's (a real bus needs no such slack).
    data["latency_timer_ms"] = LATENCY_TIMER_MS
    ids = list(range(16))
    random.Random(7).shuffle(ids)
    for joint, motor_id in zip(data["joints"], ids, strict=True):
        data["joints"][joint]["id"] = motor_id
    (tmp / "hand.yaml").write_text(yaml.safe_dump(data))
    config = HandConfig.from_dict(data)

    bus = EmulatedBus()  # real-time motor model
    port = tmp / "ttyLEAP"
    port.symlink_to(bus.port_name)
    proc = launch("driver_node", params={"backend": "leap_dynamixel", "port": str(port),
                                         "hand_config": str(tmp / "hand.yaml"), "robot": "flexiv_leap"},
                  remap={"__ns": "/leap"})
    driver = Driver(ros, proc, "/leap", ["hand_controller"])
    driver.bus, driver.port, driver.config = bus, port, config
    yield driver
    driver.close()
    bus.close()


def hand_target(config, fraction: float) -> dict[str, float]:
    """Distinct in-limit targets, one per joint."""
    return {m.joint: m.lower_rad + (m.upper_rad - m.lower_rad) * (fraction + 0.02 * i)
            for i, m in enumerate(config.motors)}


def emulated_angles(leap, register: str) -> dict[str, float]:
    return {m.joint: m.angle(leap.bus.register(m.id, register)) for m in leap.config.motors}


def test_leap_driver_serves_the_hand_and_the_motors_cap_the_effort(leap):
    # The hand's joints only (flexiv_leap's hand_controller group): the arm is not on this bus.
    assert sorted(leap.next_state().name, key=int) == [str(i) for i in range(16)]
    for m in leap.config.motors:
        assert leap.bus.register(m.id, "operating_mode") == 5  # current-based position control
        assert leap.bus.register(m.id, "goal_current") == m.goal_current_mA == 350
        assert leap.bus.register(m.id, "current_limit") == m.current_limit_mA == 550
        assert leap.bus.register(m.id, "torque_enable") == 1
    assert "effort capped by the motors at 350 mA (limit 550 mA)" in leap.proc.output()


def test_leap_goal_moves_the_emulated_motors_by_joint_name(leap):
    target = hand_target(leap.config, 0.3)
    joints = list(target)
    result = leap.run("hand_controller", trajectory_goal(joints, target.values(), 1.0))
    assert result.error_code == 0, result.error_string
    goal = emulated_angles(leap, "goal_position")
    for joint, q in target.items():
        assert goal[joint] == pytest.approx(q, abs=1.5 * 2 * math.pi / 4096), joint  # commanded to this motor
    leap.ros.wait_until(
        lambda: max(abs(emulated_angles(leap, "present_position")[j] - q) for j, q in target.items()) < 0.01,
        TIMEOUT, "the emulated motors to reach the goal")
    np.testing.assert_allclose(leap.positions(joints), list(target.values()), atol=0.01)


def test_leap_out_of_limit_goal_is_refused(leap):
    from control_msgs.action import FollowJointTrajectory

    before = emulated_angles(leap, "goal_position")
    target = hand_target(leap.config, 0.5)
    target["1"] = leap.config.motor("1").upper_rad + 0.5
    result = leap.run("hand_controller", trajectory_goal(list(target), target.values(), 1.0))
    assert result.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert "1 position" in result.error_string and "limits" in result.error_string, result.error_string
    assert emulated_angles(leap, "goal_position") == before  # nothing reached the bus


def test_leap_corrupted_replies(leap):
    # One corrupted status packet: the driver retries; nothing visible.
    leap.bus.corrupt_next(1)
    target = hand_target(leap.config, 0.2)
    result = leap.run("hand_controller", trajectory_goal(list(target), target.values(), 0.5))
    assert result.error_code == 0, result.error_string
    assert all(m.data is False for m in leap.estopped.messages)
    # Every reply corrupted (for as long as it takes): a fault, named, until ~/enable (no reconnect needed).
    # Corrupting "until reported" rather than a fixed count: on a loaded machine the driver's drain of a
    # failed reply can end before the emulator has sent the rest of it, and a count would then run out
    # across attempts. EmulatedBus has no public call to stop corrupting, hence its counter, under its lock.
    leap.bus.corrupt_next(10**9)
    leap.wait_estopped(True)
    with leap.bus._lock:
        leap.bus._corrupt = 0
    assert "corrupted status packet" in leap.proc.output()
    assert leap.proc.alive()
    enable = leap.trigger("enable")
    assert enable.success, enable.message
    leap.wait_estopped(False)
    result = leap.run("hand_controller", trajectory_goal(list(target), hand_target(leap.config, 0.4).values(), 0.5))
    assert result.error_code == 0, result.error_string


def test_leap_unplugged_bus_estops_and_enable_reconnects(leap):
    from control_msgs.action import FollowJointTrajectory

    port = str(leap.port)
    leap.bus.disconnect()  # the pty vanishes, as an unplugged U2D2
    leap.wait_estopped(True)
    log = leap.proc.output()
    assert f"LEAP hand bus on {port}" in log and "e-stopping until ~/enable" in log, log[-2000:]
    target = hand_target(leap.config, 0.6)
    refused = leap.run("hand_controller", trajectory_goal(list(target), target.values(), 0.5))
    assert refused.error_code == FollowJointTrajectory.Result.INVALID_GOAL
    assert "e-stop active" in refused.error_string and port in refused.error_string, refused.error_string
    still_out = leap.trigger("enable")
    assert not still_out.success and port in still_out.message, still_out.message

    # Plugged in again: a new pty, and the symlink follows it (udev's by-id link does the same).
    new_name = leap.bus.reconnect()
    os.unlink(port)
    os.symlink(new_name, port)
    enable = leap.trigger("enable")
    assert enable.success, enable.message
    leap.wait_estopped(False)
    result = leap.run("hand_controller", trajectory_goal(list(target), target.values(), 0.8))
    assert result.error_code == 0, result.error_string
    leap.ros.wait_until(
        lambda: max(abs(emulated_angles(leap, "present_position")[j] - q) for j, q in target.items()) < 0.01,
        TIMEOUT, "the motors to move after the reconnect")
    assert leap.proc.alive()


# ----------------------------------------------------------------------------------------------- Flexiv


def test_flexiv_without_the_rdk_fails_at_start_in_one_line(launch):
    proc = launch("driver_node", params={"backend": "flexiv_rdk", "robot_serial": "Rizon4s-123456"})
    assert proc.wait(30) == 2
    lines = [line for line in proc.output().splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert "flexivrdk" in lines[0] and "pip install flexivrdk" in lines[0] and "Traceback" not in lines[0]


# ----------------------------------------------------------------------------------------------- MOVO


def test_movo_bridge_forwards_goals_to_the_robot_and_mirrors_its_joint_states(ros, launch):
    from control_msgs.action import FollowJointTrajectory
    from sensor_msgs.msg import JointState

    from contact_description import load_robot

    robot = load_robot("movo")
    sim = launch("sim_node", params={"robot": "movo", "scene": "tabletop", "camera_enabled": False},
                 remap={"__ns": "/movo_robot"})
    ros.wait_for_publishers("/movo_robot/joint_states", timeout=60)
    proc = launch("driver_node", params={"backend": "movo_bridge", "robot": "movo", "remote_namespace": "/movo_robot"},
                  remap={"__ns": "/movo"})
    driver = Driver(ros, proc, "/movo", ["right_arm_controller", "torso_controller"])
    remote = ros.subscribe(JointState, "/movo_robot/joint_states", qos=50)
    try:
        def remote_positions(joints):
            msg = remote.wait_for(len(remote) + 1)[-1]
            index = {n: i for i, n in enumerate(msg.name)}
            return np.array([msg.position[index[j]] for j in joints])

        arm = list(robot.groups["right_arm_controller"])
        start = remote_positions(arm)
        lim = robot.limits
        target = np.array([np.clip(q + 0.15, lim[j].lower + 0.02, lim[j].upper - 0.02) for j, q in zip(arm, start)])
        result = driver.run("right_arm_controller", trajectory_goal(arm, target, 1.0))
        assert result.error_code == 0, result.error_string
        np.testing.assert_allclose(remote_positions(arm), target, atol=0.05)  # the robot moved
        ros.wait_until(lambda: np.max(np.abs(driver.positions(arm) - remote_positions(arm))) < 1e-3, TIMEOUT,
                       "/movo/joint_states to mirror /movo_robot/joint_states")
        assert set(driver.next_state().name) >= set(robot.joint_names)

        # Out of limits: refused here with the code; the robot never sees it.
        before = remote_positions(arm)
        bad = target.copy()
        bad[0] = lim[arm[0]].upper + 0.5
        refused = driver.run("right_arm_controller", trajectory_goal(arm, bad, 1.0))
        assert refused.error_code == FollowJointTrajectory.Result.INVALID_GOAL
        assert "limits" in refused.error_string, refused.error_string
        np.testing.assert_allclose(remote_positions(arm), before, atol=1e-3)

        # Cancel is forwarded: the robot's goal ends and its arm stops part-way.
        from action_msgs.msg import GoalStatus

        feedback: list = []
        far = np.array([np.clip(q - 0.6, lim[j].lower + 0.02, lim[j].upper - 0.02) for j, q in zip(arm, before)])
        client = driver.clients["right_arm_controller"]
        handle = in_executor(ros, lambda: client.send_goal_async(trajectory_goal(arm, far, 3.0),
                                                                 feedback_callback=feedback.append))
        ros.wait_until(lambda: np.max(np.abs(remote_positions(arm) - before)) > 0.02, TIMEOUT, "the robot to move")
        in_executor(ros, handle.cancel_goal_async)
        assert in_executor(ros, handle.get_result_async).status == GoalStatus.STATUS_CANCELED
        assert feedback, "feedback during the forwarded goal"
        ros.wait_until(lambda: np.max(np.abs(remote_positions(arm) - remote_positions(arm))) < 1e-3, TIMEOUT,
                       "the robot to hold")
        stopped = remote_positions(arm)
        assert np.max(np.abs(stopped - far)) > 0.1, "stopped part-way, not at the target"
        assert "right_arm_controller: canceled" in sim.output()  # the robot's controller ended it

        # The robot goes away: the driver reports it, e-stops and refuses goals.
        sim.stop()
        driver.wait_estopped(True)
        assert "the robot (or its ros1_bridge) is gone" in proc.output()
        refused = driver.run("torso_controller", trajectory_goal(["linear_joint"], [0.2], 1.0))
        assert refused.error_code == FollowJointTrajectory.Result.INVALID_GOAL
        assert "e-stop active" in refused.error_string and "/movo_robot/joint_states" in refused.error_string
        assert not driver.trigger("enable").success
        assert proc.alive()
    finally:
        ros.unsubscribe(remote)
        driver.close()

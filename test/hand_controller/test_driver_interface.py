"""DriverInterface across processes: driver_node backend:=fake (a mock robot) driven like a ros2_control JTC.

Each test starts its own driver_node in its own namespace (so a stopped node from an earlier test
can never answer) on the session's isolated domain, with a two-group robot, and waits for matching —
never for fixed times.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.dds

FIXTURES = Path(__file__).parent / "fixtures"
ROBOT = FIXTURES / "two_group_robot.yaml"  # two_group_robot.urdf: arm_controller (ARM), hand_controller (HAND)
ARM = ["arm_joint1", "arm_joint2", "arm_slide"]
HAND = ["finger_a", "finger_b"]
# The settings fake_driver_node had before it became driver_node's fake backend.
MOCK = {"backend": "fake", "goal_position_tolerance": 0.01, "stopped_velocity_tolerance": 0.01}
TIMEOUT = 15.0


def wait_future(future, timeout: float = TIMEOUT):
    done = threading.Event()
    future.add_done_callback(lambda _f: done.set())
    if not done.wait(timeout):
        raise TimeoutError(f"no answer within {timeout} s")
    return future.result()


def point(positions: Sequence[float], t_s: float, velocities: Sequence[float] | None = None):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectoryPoint

    p = JointTrajectoryPoint(positions=[float(q) for q in positions])
    if velocities is not None:
        p.velocities = [float(v) for v in velocities]
    p.time_from_start = Duration(sec=int(t_s), nanosec=round((t_s - int(t_s)) * 1e9))
    return p


def goal(names, points, path_tolerance=(), goal_tolerance=(), goal_time_s: float = 0.0):
    from control_msgs.action import FollowJointTrajectory
    from control_msgs.msg import JointTolerance

    g = FollowJointTrajectory.Goal()
    g.trajectory.joint_names = list(names)
    g.trajectory.points = list(points)
    g.path_tolerance = [JointTolerance(name=n, position=p) for n, p in path_tolerance]
    g.goal_tolerance = [JointTolerance(name=n, position=p) for n, p in goal_tolerance]
    g.goal_time_tolerance.sec = int(goal_time_s)
    g.goal_time_tolerance.nanosec = int((goal_time_s - int(goal_time_s)) * 1e9)
    return g


class Driver:
    """A driver_node backend:=fake in namespace ``ns`` plus the clients of its interface on the harness node."""

    def __init__(self, ros, launch, ns: str, **params):
        from control_msgs.action import FollowJointTrajectory
        from sensor_msgs.msg import JointState

        self.ros, self.ns = ros, ns
        all_params = {**MOCK, "robot": str(ROBOT), "watchdog_timeout_s": 0.3, **params}
        self.proc = launch("driver_node", params=all_params, remap={"__ns": ns})
        self.states = ros.subscribe(JointState, f"{ns}/joint_states", qos=50)
        self.clients = {
            c: ros.action_client(FollowJointTrajectory, f"{ns}/{c}/follow_joint_trajectory")
            for c in ("arm_controller", "hand_controller")
        }
        for name, client in self.clients.items():
            assert client.wait_for_server(timeout_sec=TIMEOUT), f"{name} server not up\n{self.proc.output()}"
        ros.wait_for_publishers(f"{ns}/joint_states", timeout=TIMEOUT)
        self.states.wait_for(1)

    def close(self) -> None:
        for client in self.clients.values():
            self.ros.destroy(client)

    def send(self, controller: str, g, feedback: list | None = None):
        cb = None if feedback is None else (lambda fb: feedback.append(fb.feedback))
        handle = self.ros.in_executor(lambda: self.clients[controller].send_goal_async(g, feedback_callback=cb))
        assert handle.accepted  # the driver accepts and then aborts invalid goals, with the reason
        return handle

    def result(self, handle, timeout: float = TIMEOUT):
        return self.ros.in_executor(handle.get_result_async, timeout)

    def position(self, joint: str) -> float:
        msg = self.states.messages[-1]
        return msg.position[list(msg.name).index(joint)]

    def next_states(self, count: int) -> list:
        start = len(self.states)
        return self.states.wait_for(start + count)[start:]

    def call(self, service: str):
        from std_srvs.srv import Trigger

        return self.ros.call(Trigger, f"{self.ns}/driver/{service}", Trigger.Request())


@pytest.fixture
def driver(ros, launch, request):
    params = getattr(request, "param", {})
    d = Driver(ros, launch, f"/t_{request.node.name.split('[')[0]}", **params)
    yield d
    d.close()


def status_name(code: int) -> str:
    from action_msgs.msg import GoalStatus

    return {
        GoalStatus.STATUS_SUCCEEDED: "SUCCEEDED",
        GoalStatus.STATUS_ABORTED: "ABORTED",
        GoalStatus.STATUS_CANCELED: "CANCELED",
    }.get(code, str(code))


def test_goal_follows_the_trajectory_and_joint_states_keep_flowing(driver):
    # Rates and tracking lag depend on how busy the machine is; they are bench figures, not properties.
    # What holds on any machine: the goal succeeds no earlier than its last point's time, joint states keep
    # coming while it runs, feedback is consistent, and the arm ends at the target (the goal tolerance).
    from control_msgs.action import FollowJointTrajectory

    target = [0.8, -1.2, 0.15]
    g = goal(
        ARM,
        [point([0.4, -0.6, 0.08], 0.75), point(target, 1.5, velocities=[0, 0, 0])],
        goal_tolerance=[(j, 0.01) for j in ARM],
    )
    feedback: list = []
    before = len(driver.states)
    t0 = time.monotonic()
    handle = driver.send("arm_controller", g, feedback)
    res = driver.result(handle)
    elapsed = time.monotonic() - t0
    during = len(driver.states) - before

    assert status_name(res.status) == "SUCCEEDED", res.result.error_string
    assert res.result.error_code == FollowJointTrajectory.Result.SUCCESSFUL
    assert elapsed >= 1.5
    assert during >= 10
    # Feedback: desired/actual/error in the controller's joint order.
    assert len(feedback) >= 10
    assert list(feedback[-1].joint_names) == ARM
    for fb in feedback:
        np.testing.assert_allclose(
            np.subtract(fb.desired.positions, fb.actual.positions), fb.error.positions, atol=1e-9
        )
    state = driver.next_states(1)[-1]
    got = [state.position[list(state.name).index(j)] for j in ARM]
    np.testing.assert_allclose(got, target, atol=0.011)
    assert all(abs(state.position[list(state.name).index(j)]) < 1e-9 for j in HAND)  # the other group stayed


def test_invalid_goals_are_refused_with_code_and_reason(driver):
    from control_msgs.action import FollowJointTrajectory

    R = FollowJointTrajectory.Result
    cases = [
        (goal(ARM, [point([2.5, 0, 0], 3.0)]), R.INVALID_GOAL, "arm_joint1 position 2.5 is outside its limits"),
        (goal(ARM, [point([0.1, 0, 0], 0.01)]), R.INVALID_GOAL, "over its velocity limit"),
        (goal(["arm_joint1", "finger_a", "arm_slide"], [point([0, 0, 0], 1.0)]), R.INVALID_JOINTS, "finger_a"),
        (goal(ARM[:2], [point([0, 0], 1.0)]), R.INVALID_JOINTS, "missing: arm_slide"),
        (goal(ARM, []), R.INVALID_GOAL, "empty trajectory"),
        (goal(ARM, [point([0, 0, 0], 1.0)], path_tolerance=[("bogus", 0.1)]), R.INVALID_JOINTS, "bogus"),
    ]
    # A running goal is not disturbed by invalid ones.
    running = driver.send("hand_controller", goal(HAND, [point([0.5, 0.5], 1.0)]))
    for g, code, fragment in cases:
        res = driver.result(driver.send("arm_controller", g))
        assert status_name(res.status) == "ABORTED"
        assert res.result.error_code == code, res.result.error_string
        assert fragment in res.result.error_string
    res = driver.result(driver.send("hand_controller", goal(HAND, [point([9.0, 0.5], 1.0)])))
    assert res.result.error_code == R.INVALID_GOAL and "finger_a position 9" in res.result.error_string
    assert status_name(driver.result(running).status) == "SUCCEEDED"


@pytest.mark.parametrize("driver", [{"time_constant_s": 0.4}], indirect=True)
def test_path_tolerance_violation_aborts_and_holds(driver):
    from control_msgs.action import FollowJointTrajectory

    # 1.2 rad/s behind a 0.4 s lag: ~0.5 rad behind, far outside 0.05.
    g = goal(ARM, [point([1.2, 0, 0], 1.0), point([1.8, 0, 0], 1.5)], path_tolerance=[("arm_joint1", 0.05)])
    res = driver.result(driver.send("arm_controller", g))
    assert status_name(res.status) == "ABORTED"
    assert res.result.error_code == FollowJointTrajectory.Result.PATH_TOLERANCE_VIOLATED
    assert "arm_joint1 position error" in res.result.error_string
    held = [s.position[0] for s in driver.next_states(30)]
    assert max(held) - min(held) < 0.01  # holding, not drifting on towards the target
    assert held[-1] < 0.5


def test_estop_refuses_goals_until_enabled(driver):
    from std_msgs.msg import Bool

    estopped = driver.ros.subscribe(Bool, f"{driver.ns}/driver/estopped", qos=_latched())
    assert estopped.wait_for(1)[-1].data is False
    # e-stop during execution aborts the running goal
    long_goal = goal(ARM, [point([1.0, 0, 0], 3.0)])
    feedback: list = []
    handle = driver.send("arm_controller", long_goal, feedback)
    driver.ros.wait_until(lambda: len(feedback) > 0, TIMEOUT, "feedback")
    assert driver.call("estop").success
    res = driver.result(handle)
    assert status_name(res.status) == "ABORTED" and "e-stop" in res.result.error_string
    driver.ros.wait_until(lambda: estopped.messages[-1].data is True, TIMEOUT, "estopped = true")
    held = [s.position[0] for s in driver.next_states(20)]
    assert max(held) - min(held) < 1e-3 and held[-1] < 0.9

    refused = driver.result(driver.send("arm_controller", goal(ARM, [point([0.2, 0, 0], 0.5)])))
    assert status_name(refused.status) == "ABORTED" and "e-stop active" in refused.result.error_string
    assert "~/enable" in refused.result.error_string

    assert driver.call("enable").success
    driver.ros.wait_until(lambda: estopped.messages[-1].data is False, TIMEOUT, "estopped = false")
    ok = driver.result(driver.send("arm_controller", goal(ARM, [point([0.2, 0, 0], 0.5)])))
    assert status_name(ok.status) == "SUCCEEDED", ok.result.error_string


def test_cancel_holds_and_new_goal_preempts(driver):
    feedback: list = []
    first = driver.send("hand_controller", goal(HAND, [point([1.4, 1.4], 3.0)]), feedback)
    driver.ros.wait_until(lambda: len(feedback) >= 3, TIMEOUT, "feedback")
    # A new goal preempts the running one (CANCELED with a reason, as JTC does).
    second = driver.send("hand_controller", goal(HAND, [point([1.4, 1.4], 3.0)]), feedback)
    res = driver.result(first)
    assert status_name(res.status) == "CANCELED" and "preempted" in res.result.error_string
    feedback.clear()
    driver.ros.wait_until(lambda: len(feedback) >= 3, TIMEOUT, "feedback")
    cancel = wait_future(second.cancel_goal_async())
    assert len(cancel.goals_canceling) == 1
    res = driver.result(second)
    assert status_name(res.status) == "CANCELED"
    held = [s.position[list(s.name).index("finger_a")] for s in driver.next_states(30)]
    assert max(held) - min(held) < 1e-3
    assert 0.0 < held[-1] < 1.0  # stopped part-way


def test_watchdog_holds_when_the_stream_stops(driver):
    from trajectory_msgs.msg import JointTrajectory

    topic = f"{driver.ns}/arm_controller/joint_trajectory"
    pub = driver.ros.publisher(JointTrajectory, topic)
    driver.ros.wait_for_subscribers(topic, timeout=TIMEOUT)
    msg = JointTrajectory(joint_names=ARM, points=[point([1.5, 0, 0], 3.0)])
    pub.publish(msg)  # a 3 s trajectory, then silence: the 0.3 s watchdog stops it
    driver.ros.wait_until(lambda: driver.position("arm_joint1") > 0.01, TIMEOUT, "motion to start")
    states = driver.next_states(150)  # ~1.5 s
    final = [s.position[0] for s in states[-30:]]
    assert max(final) - min(final) < 1e-3  # holding
    assert final[-1] < 0.5  # 3 s at 0.5 rad/s would have reached 1.5
    driver.ros.destroy(pub)


def test_a_stream_that_stops_is_held_every_time_and_the_driver_keeps_serving(driver):
    """Teleop-like: several messages (each preempting the last), then silence, three times over. Each loss is
    held by the watchdog (not by the trajectory's end), and the driver lives on. (Once, the abort after the
    preemptions logged from the call site that had logged them at another severity: rclpy's ValueError stopped
    the control timer, and the next stream was never held.)"""
    import time

    from trajectory_msgs.msg import JointTrajectory

    topic = f"{driver.ns}/arm_controller/joint_trajectory"
    pub = driver.ros.publisher(JointTrajectory, topic)
    driver.ros.wait_for_subscribers(topic, timeout=TIMEOUT)
    held = "no trajectory on arm_controller/joint_trajectory for 0.3 s: holding position"
    for loss in range(3):
        for k in range(5):
            pub.publish(JointTrajectory(joint_names=ARM, points=[point([0.2 + 0.1 * loss + 0.01 * k, 0, 0], 30.0)]))
            time.sleep(0.02)
        driver.ros.wait_until(lambda n=loss: driver.proc.output().count(held) > n, TIMEOUT, f"hold {loss + 1}")
        assert driver.proc.alive(), driver.proc.output()
    assert "Traceback" not in driver.proc.output()
    states = driver.next_states(30)
    assert max(s.position[0] for s in states) - min(s.position[0] for s in states) < 1e-3  # holding
    driver.ros.destroy(pub)
    result = driver.result(driver.send("arm_controller", goal(ARM, [point([0.1, 0.0, 0.0], 0.5)])))
    assert result.result.error_code == 0, result.result.error_string  # still serving


def _latched():
    from contact_common.qos import LATCHED

    return LATCHED


def test_node_rejects_groups_naming_unknown_joints(launch, tmp_path):
    robot = tmp_path / "robot.yaml"
    robot.write_text(ROBOT.read_text().replace("[finger_a, finger_b]", "[finger_a, finger_b, nope]")
                     .replace("two_group_robot.urdf", str(FIXTURES / "two_group_robot.urdf")))
    proc = launch("driver_node", params={**MOCK, "robot": str(robot)})
    assert proc.wait(30) == 2
    assert "nope" in proc.output() and "Traceback" not in proc.output()

"""The test harness itself: isolation, cross-process matching, clean teardown."""

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from contact_common.testing import claim_domain_id, fastdds_shm_files, repo_root

TALKER = """
import rclpy, signal, sys
from std_msgs.msg import String
from rclpy.executors import ExternalShutdownException
rclpy.init()
node = rclpy.create_node("talker")
pub = node.create_publisher(String, "chatter", 10)
node.create_timer(0.05, lambda: pub.publish(String(data="hello")))
try:
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
"""


def test_domain_ids_are_exclusive():
    a, lock_a = claim_domain_id(start=7)
    b, lock_b = claim_domain_id(start=7)
    try:
        assert a != b
        assert 1 <= a <= 101 and 1 <= b <= 101
    finally:
        lock_a.close()
        lock_b.close()


@pytest.mark.dds
def test_subprocess_talks_to_harness(ros, launch, ros_domain):
    from std_msgs.msg import String

    assert os.environ["ROS_DOMAIN_ID"] == str(ros_domain)
    buf = ros.subscribe(String, "chatter")
    proc = launch(sys.executable, "-c", TALKER)
    ros.wait_for_publishers("chatter")
    msgs = buf.wait_for(3, timeout=10)
    assert msgs[0].data == "hello"
    assert proc.stop() in (0, -2, 130)  # rclpy.spin exits on SIGINT
    assert not proc.alive()


@pytest.mark.dds
def test_sigkilled_participant_leaves_no_shm_after_cleanup(ros, launch):
    import signal

    from std_msgs.msg import String

    from contact_common.testing import _paths_in_use, remove_stale_shm_files

    ros.subscribe(String, "chatter")
    existing = shm_files_by_inode()
    proc = launch(sys.executable, "-c", TALKER)
    ros.wait_for_publishers("chatter")
    proc.send(signal.SIGKILL)
    proc.wait(10)
    orphaned = set(shm_files_by_inode()) - set(existing)
    assert orphaned, "a SIGKILLed Fast DDS participant is expected to leave shared-memory files"
    remove_stale_shm_files()
    # Which call removed them does not matter (another test session's cleanup may run at the same
    # moment): what must hold is that none of the killed process's files is left unless in use.
    # Files are told apart by inode: a live participant that still writes to the killed one's port
    # until its lease expires re-creates the port's mutex (sem.fastrtps_port<N>_mutex) under the same
    # name, a new file that is not the killed process's.
    left = orphaned & set(shm_files_by_inode())
    assert left != orphaned, "none of the killed process's files were removed"
    # What is left of them is still mapped by a live participant (this test process opens
    # the port segments of its peers); the session-end cleanup takes those.
    in_use = _paths_in_use()
    for path, _inode in left:
        assert str(path) in in_use, path


def shm_files_by_inode() -> set[tuple[Path, int]]:
    found = set()
    for path in fastdds_shm_files():
        with contextlib.suppress(FileNotFoundError):
            found.add((path, path.stat().st_ino))
    return found


# --------------------------------------------------------------------------- harness threading


@pytest.mark.dds
def test_entities_made_and_destroyed_while_the_executor_spins_never_kill_it(ros_domain):
    # Action clients, clients, subscriptions and publishers come and go while the executor is busy
    # (a 1 ms timer keeps it building wait sets): made and destroyed on the executor thread, none can
    # be added to a wait set after it was destroyed ("action client pointer is invalid").
    from control_msgs.action import FollowJointTrajectory
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

    from contact_common.testing import RosHarness

    harness = RosHarness("harness_under_test")
    try:
        harness.on_executor(lambda: harness.node.create_timer(0.001, lambda: None))
        pub = harness.publisher(String, "harness_churn")
        for i in range(150):
            action = harness.action_client(FollowJointTrajectory, f"churn_{i % 7}/follow_joint_trajectory")
            client = harness.client(Trigger, f"churn_{i % 5}")
            buf = harness.subscribe(String, "harness_churn")
            harness.destroy(action)
            harness.destroy(client)
            harness.unsubscribe(buf)
        assert harness.died is None, harness.died
        buf = harness.subscribe(String, "harness_churn")
        harness.wait_for_subscribers("harness_churn")
        harness.wait_until(lambda: (pub.publish(String(data="still alive")), len(buf))[1] > 0, 10.0, "a message")
        assert buf.messages[0].data == "still alive"
    finally:
        harness.close()


@pytest.mark.dds
def test_a_dead_executor_fails_the_next_use_at_once(ros_domain):
    import time

    from std_msgs.msg import String

    from contact_common.testing import HarnessDied, RosHarness

    harness = RosHarness("harness_to_kill")
    try:
        buf = harness.subscribe(String, "nobody_publishes_here")

        def boom() -> None:
            raise RuntimeError("a callback failed")

        harness.on_executor(lambda: harness.node.create_timer(0.01, boom))
        harness.wait_until(lambda: harness.died is not None, 10.0, "the executor to die")
        start = time.monotonic()
        with pytest.raises(HarnessDied, match="a callback failed"):
            buf.wait_for(1, timeout=30.0)
        with pytest.raises(HarnessDied):
            harness.subscribe(String, "chatter")
        assert time.monotonic() - start < 5.0
    finally:
        harness.close()


def test_the_test_during_which_the_harness_died_fails(pytester):
    pytester.makeconftest('pytest_plugins = ["contact_common.testing"]\n')
    pytester.makepyfile(
        """
        import pytest

        def test_kills_it(ros):
            def boom():
                raise RuntimeError("a callback failed")
            ros.on_executor(lambda: ros.node.create_timer(0.01, boom))
            ros.wait_until(lambda: ros.died is not None, 10.0, "the executor to die")

        def test_later(ros):
            from std_msgs.msg import String
            ros.subscribe(String, "chatter")
        """
    )
    result = pytester.runpytest_subprocess("-p", "no:cacheprovider", "-p", "no:dash")
    result.assert_outcomes(failed=2)
    result.stdout.fnmatch_lines(["*HarnessDied: the ROS harness's executor thread died during this test*"])
    result.stdout.fnmatch_lines(["*HarnessDied: the harness executor thread died during *test_kills_it*"])


def test_wrongly_typed_message_fields_fail_loudly(ros_env):
    # Unchecked, this rclpy serialises an int in a float64 field as garbage (w = 1 arrives as 5e-324).
    code = "from geometry_msgs.msg import Quaternion\nq = Quaternion()\nq.w = 1\n"
    checked = subprocess.run([sys.executable, "-c", code], env=ros_env, capture_output=True, text=True, timeout=60)
    assert checked.returncode != 0 and "AssertionError" in checked.stderr
    sourced = subprocess.run(["bash", "-c", f". {repo_root()}/env.sh && echo $ROS_PYTHON_CHECK_FIELDS"],
                             env={k: v for k, v in os.environ.items() if k != "ROS_PYTHON_CHECK_FIELDS"},
                             capture_output=True, text=True, timeout=60)
    assert sourced.stdout.strip() == "1"

"""The node helpers of contact_common.node, without DDS: parameters, endpoints by name, guarded services."""

from __future__ import annotations

import sys
import threading
from types import SimpleNamespace

import pytest

from contact_common.errors import ContactError, error_code
from contact_common.node import (
    Endpoint,
    NodeInterface,
    Param,
    declared_publisher,
    declared_subscription,
    guarded_service,
    read_parameters,
)

IFACE = NodeInterface(
    package="pkg",
    executable="thing_node",
    node_name="thing",
    summary="a node for the tests",
    parameters=(Param("rate_hz", 10.0, "rate"), Param("name", "a", "a name")),
    subscriptions=(
        Endpoint("in", "std_msgs/String", "input", "sensor_data"),
        Endpoint("/tf_static", "tf2_msgs/TFMessage", "transforms", "latched"),
    ),
    publications=(Endpoint("out", "std_msgs/String", "output"),),
    services=(Endpoint("do", "std_srvs/Trigger", "do it", "-"),),
)


class FakeNode:
    """What the helpers use of an rclpy node, recorded."""

    def __init__(self, values):
        self.values = values
        self.made = []

    def get_parameter(self, name):
        return SimpleNamespace(value=self.values[name])

    def create_publisher(self, msg_type, topic, qos):
        self.made.append(("publisher", msg_type, topic, qos))

    def create_subscription(self, msg_type, topic, callback, qos):
        self.made.append(("subscription", msg_type, topic, qos))


class Log:
    def __init__(self):
        self.lines = []

    def warning(self, text):
        self.lines.append(("warning", text))

    def error(self, text):
        self.lines.append(("error", text))


def response():
    return SimpleNamespace(success=False, error_code=-1, message="", elapsed=0.0)


def test_read_parameters_reads_every_declared_parameter():
    node = FakeNode({"rate_hz": 5.0, "name": "b", "other": 1})
    assert read_parameters(node, IFACE) == {"rate_hz": 5.0, "name": "b"}


def test_endpoints_by_name():
    assert IFACE.subscription("/tf_static").qos == "latched"
    assert IFACE.publication("out").type == "std_msgs/String"
    assert IFACE.service("do").name == "do"
    with pytest.raises(KeyError, match=r"no subscription 'out' \(declared: in, /tf_static\)"):
        IFACE.subscription("out")
    with pytest.raises(KeyError, match="no publication"):
        IFACE.publication("in")


def test_declared_endpoints_take_the_qos_of_the_table():
    from contact_common.qos import LATCHED, RELIABLE, SENSOR_DATA

    node = FakeNode({})
    declared_publisher(node, IFACE, "out", str)
    declared_subscription(node, IFACE, "in", str, print)
    declared_subscription(node, IFACE, "/tf_static", int, print)
    assert node.made == [("publisher", str, "out", RELIABLE), ("subscription", str, "in", SENSOR_DATA),
                         ("subscription", int, "/tf_static", LATCHED)]
    with pytest.raises(KeyError):
        declared_publisher(node, IFACE, "nope", str)


def test_guarded_service_answers_success_with_the_handler_message():
    log = Log()
    serve = guarded_service(lambda req, res: f"did {req}", log, label="do")
    res = serve("it", response())
    assert (res.success, res.error_code, res.message) == (True, 0, "did it") and not log.lines

    def keeps_its_message(req, res):
        res.message = "set by the handler"

    res = guarded_service(keeps_its_message, log, label="do")(None, response())
    assert res.success and res.message == "set by the handler"
    assert guarded_service(lambda req, res: None, log, label="do")(None, response()).message == ""


def test_guarded_service_answers_failures_with_code_and_reason():
    log = Log()

    def refuse(req, res):
        raise ContactError("UNKNOWN_OBJECT", "no object 'x'")

    res = guarded_service(refuse, log, label="do")(None, response())
    assert (res.success, res.error_code, res.message) == (False, error_code("UNKNOWN_OBJECT"), "no object 'x'")
    assert not log.lines  # a refusal is the caller's business unless asked for
    guarded_service(refuse, log, label=lambda: "request 3", log_refusals=True)(None, response())
    assert log.lines == [("warning", f"request 3 refused: {ContactError('UNKNOWN_OBJECT', 'no object ' + repr('x'))}")]

    def crash(req, res):
        raise ZeroDivisionError("division by zero")

    res = guarded_service(crash, log, label="do", elapsed_field="elapsed")(None, response())
    assert (res.success, res.error_code) == (False, error_code("INTERNAL_ERROR"))
    assert res.message == "ZeroDivisionError: division by zero" and res.elapsed > 0
    assert log.lines[-1] == ("error", "do failed: ZeroDivisionError: division by zero")


def test_guarded_service_holds_the_lock_while_the_handler_runs():
    lock = threading.Lock()
    held = []
    guarded_service(lambda req, res: held.append(lock.locked()), Log(), label="do", lock=lock)(None, response())
    assert held == [True] and not lock.locked()


def test_the_module_imports_without_rclpy():
    import subprocess

    code = "import sys, contact_common.node; raise SystemExit('rclpy' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], timeout=60).returncode == 0


HUNG_TEARDOWN = """
import sys, time
from rclpy.node import Node
from contact_common.node import NodeInterface, run_node

class Hangs(Node):
    def __init__(self):
        super().__init__("hangs_on_destroy")
        print("up", flush=True)

    def destroy_node(self):  # a middleware teardown that never returns
        time.sleep(60)

sys.exit(run_node(Hangs, NodeInterface(package="contact_common", executable="x", node_name="hangs_on_destroy",
                                       summary="test"), ["x"]))
"""


def test_a_teardown_that_hangs_still_ends_the_process_after_a_stop(tmp_path):
    """SIGINT, then a destroy_node that never returns: the process exits 0 within TEARDOWN_S (not SIGKILLed by
    contact_launch after its SIGINT and SIGTERM graces) and names the step it hung in."""
    import signal
    import subprocess
    import time

    from contact_common.node import TEARDOWN_S

    proc = subprocess.Popen([sys.executable, "-c", HUNG_TEARDOWN], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        time.sleep(0.5)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        code = proc.wait(timeout=30)
        elapsed = time.monotonic() - t0
    finally:
        proc.kill()
    err = proc.stderr.read()
    assert code == 0, err
    assert "teardown hung for" in err and "destroy_node" in err
    assert TEARDOWN_S - 0.5 <= elapsed <= TEARDOWN_S + 10.0  # the deadline, plus the executor's own stop

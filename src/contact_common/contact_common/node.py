"""Declared node interfaces and the one way every node of this project is run.

A node class states its interface as data — parameters with defaults and descriptions,
topics, services and actions — in a :class:`NodeInterface`.  That table is used three
times: the constructor declares the parameters from it, ``--help`` prints it without
touching DDS, and the README's node table is checked against it by a test.  A node shell
reads its parameters with :func:`read_parameters`, makes its publishers and subscriptions by
their declared names (:func:`declared_publisher`, :func:`declared_subscription`: the QoS is the
table's), and wraps each service callback in :func:`guarded_service`, which answers every
failure with the project's error code and message.

:func:`run_node` owns the process life cycle that works with rclpy 7.1 (Jazzy): one
``SingleThreadedExecutor`` spun in a background thread (a ``MultiThreadedExecutor`` was measured
to stall a 100 Hz timer for 0.5-1 s in about one run in four, and one still spinning at
interpreter exit aborts the process), SIGINT/SIGTERM turned into an orderly shutdown
(executor, thread, node, context), and a non-zero exit code with a one-line message, not a
traceback, when the node cannot start.
"""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from typing import Any

from contact_common.errors import ContactError, fill_error, fill_ok

# Exit codes of a node process.
EXIT_OK = 0
EXIT_START_FAILED = 2  # bad parameters, missing model, unusable configuration
EXIT_CRASHED = 3  # an exception escaped while running
# The middleware's part of a stopping node's teardown (destroy_node, rclpy.shutdown) gets this long before the
# process exits anyway: one that hung (seen once on a loaded machine: a talker took SIGINT, ignored the SIGTERM
# that the handler here takes as a second stop request, and was SIGKILLed by contact_launch) must not turn an
# orderly stop into a killed node. The node's own close() (a recorder writing its queue) is not limited here.
TEARDOWN_S = 3.0


class NodeStartError(RuntimeError):
    """Raised by a node constructor when it cannot run with its configuration.

    The runner prints the message (no traceback) and exits with ``EXIT_START_FAILED``.
    """


@dataclass(frozen=True)
class Param:
    """A ROS parameter: name, default value (its type is the parameter's type) and meaning."""

    name: str
    default: Any
    description: str
    read_only: bool = False


@dataclass(frozen=True)
class Endpoint:
    """A topic, service or action the node offers or uses.

    ``name`` is relative (remappable) unless it starts with ``/`` or ``~``.
    ``qos`` is a short tag: ``sensor_data``, ``reliable``, ``latched``, or ``-`` for services.
    """

    name: str
    type: str
    description: str
    qos: str = "reliable"


@dataclass(frozen=True)
class NodeInterface:
    """What a node declares: the table a reader (and ``--help``) sees."""

    package: str
    executable: str
    node_name: str
    summary: str
    parameters: tuple[Param, ...] = ()
    subscriptions: tuple[Endpoint, ...] = ()
    publications: tuple[Endpoint, ...] = ()
    services: tuple[Endpoint, ...] = ()
    clients: tuple[Endpoint, ...] = ()
    actions: tuple[Endpoint, ...] = ()
    extra_usage: str = ""

    def param(self, name: str) -> Param:
        for p in self.parameters:
            if p.name == name:
                return p
        raise KeyError(name)

    def subscription(self, name: str) -> Endpoint:
        """The declared subscription called ``name`` (a ``KeyError`` naming the declared ones if none)."""
        return _by_name(self.subscriptions, name, "subscription", self.executable)

    def publication(self, name: str) -> Endpoint:
        """The declared publication called ``name``."""
        return _by_name(self.publications, name, "publication", self.executable)

    def service(self, name: str) -> Endpoint:
        """The declared service called ``name``."""
        return _by_name(self.services, name, "service", self.executable)

    def usage(self) -> str:
        """Help text: what ``<executable> --help`` prints."""
        lines = [
            f"usage: {self.executable} [--ros-args -p NAME:=VALUE --params-file FILE -r FROM:=TO ...]",
            "",
            f"{self.node_name} ({self.package}): {self.summary}",
        ]
        if self.extra_usage:
            lines += ["", self.extra_usage.rstrip()]

        def section(title: str, rows: Sequence[str]) -> None:
            if rows:
                lines.extend(["", f"{title}:"])
                lines.extend(f"  {r}" for r in rows)

        section(
            "parameters",
            [f"{p.name} ({type(p.default).__name__}, default {p.default!r}): {p.description}" for p in self.parameters],
        )
        for title, eps in (
            ("subscribes", self.subscriptions),
            ("publishes", self.publications),
            ("services", self.services),
            ("service clients", self.clients),
            ("actions", self.actions),
        ):
            section(title, [f"{e.name} [{e.type}] ({e.qos}): {e.description}" for e in eps])
        lines += [
            "",
            "environment: source env.sh first (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, Fast DDS profile).",
            "Stop with Ctrl-C (SIGINT) or SIGTERM.",
        ]
        return "\n".join(lines)


def _by_name(endpoints: Sequence[Endpoint], name: str, kind: str, executable: str) -> Endpoint:
    for e in endpoints:
        if e.name == name:
            return e
    declared = ", ".join(e.name for e in endpoints) or "none"
    raise KeyError(f"{executable} declares no {kind} {name!r} (declared: {declared})")


# The helpers below take an rclpy node; rclpy itself is imported inside them, because run_node must install
# its signal handlers before rclpy loads, and contact_launch / --help use this module without it.


def declare_parameters(node, interface: NodeInterface) -> None:
    """Declare every parameter of ``interface`` on ``node`` with its description."""
    from rcl_interfaces.msg import ParameterDescriptor

    for p in interface.parameters:
        node.declare_parameter(
            p.name,
            p.default,
            ParameterDescriptor(description=p.description, read_only=p.read_only),
        )


def read_parameters(node, interface: NodeInterface) -> dict[str, Any]:
    """The current value of every parameter of ``interface`` on ``node``, by name."""
    return {p.name: node.get_parameter(p.name).value for p in interface.parameters}


def declared_publisher(node, interface: NodeInterface, name: str, msg_type: Any):
    """A publisher on the declared publication ``name``, with the QoS its table states."""
    from contact_common.qos import profile

    endpoint = interface.publication(name)
    return node.create_publisher(msg_type, endpoint.name, profile(endpoint.qos))


def declared_subscription(node, interface: NodeInterface, name: str, msg_type: Any, callback: Callable[[Any], None]):
    """A subscription to the declared topic ``name``, with the QoS its table states."""
    from contact_common.qos import profile

    endpoint = interface.subscription(name)
    return node.create_subscription(msg_type, endpoint.name, callback, profile(endpoint.qos))


def guarded_service(
    handler: Callable[[Any, Any], str | None],
    logger: Any,
    *,
    label: str | Callable[[], str],
    lock: Any = None,
    log_refusals: bool = False,
    elapsed_field: str | None = None,
) -> Callable[[Any, Any], Any]:
    """A service callback that answers every failure in the response's error fields; the node keeps serving.

    ``handler(request, response)`` fills the response and returns its success message (``None``: the
    message the handler left in the response, empty by default).  A :class:`ContactError` is answered with its
    code and message (logged as a warning if ``log_refusals``); any other exception as ``INTERNAL_ERROR`` with
    its type and text, logged as an error.  ``lock`` is held while the handler runs.  ``elapsed_field`` names a
    response field that a failure sets to the seconds since the request arrived (a handler that succeeds sets
    it itself).  ``label`` (or what it returns) starts each log line.
    """

    def serve(request: Any, response: Any) -> Any:
        t0 = time.perf_counter()
        try:
            with lock if lock is not None else nullcontext():
                message = handler(request, response)
        except ContactError as exc:
            if log_refusals:
                logger.warning(f"{_text(label)} refused: {exc}")
            error: BaseException = exc
        except Exception as exc:  # noqa: BLE001 - answered as INTERNAL_ERROR, never fatal
            logger.error(f"{_text(label)} failed: {type(exc).__name__}: {exc}")
            error = exc
        else:
            return fill_ok(response, response.message if message is None else message)
        if elapsed_field is not None:
            setattr(response, elapsed_field, time.perf_counter() - t0)
        return fill_error(response, error)

    return serve


def _text(label: str | Callable[[], str]) -> str:
    return label() if callable(label) else label


def split_ros_args(argv: Sequence[str]) -> tuple[list[str], list[str]]:
    """``argv`` → (the command's own arguments, ``[argv[0], --ros-args ...]`` for rclpy).

    rclpy's ``remove_ros_args`` also takes a bare ``FROM:=TO`` outside ``--ros-args`` as a
    (deprecated) remap rule, which would eat ``--remap`` values and apply them a second time.
    """
    own: list[str] = []
    ros: list[str] = []
    inside = False
    for arg in argv[1:]:
        if arg == "--ros-args":
            inside = True
            ros.append(arg)
        elif inside and arg == "--":
            inside = False
            ros.append(arg)
        else:
            (ros if inside else own).append(arg)
    return own, [argv[0], *ros] if argv else ros


def parameter_text(value: Any) -> str:
    """A parameter value as ROS reads it after ``-p NAME:=`` (YAML, flow style)."""
    import yaml

    text = yaml.safe_dump(value, default_flow_style=True, width=1 << 20).strip()
    return text.removesuffix("...").strip()


def ros_arguments(
    *,
    node_name: str | None = None,
    namespace: str | None = None,
    params_file: str | os.PathLike | None = None,
    parameters: Mapping[str, Any] | None = None,
    remappings: Mapping[str, str] | None = None,
) -> list[str]:
    """The ``--ros-args`` tail of a node's command line (empty when there is nothing to say).

    The params file comes before ``-p``: rcl lets the later one win, so inline values and
    command-line overrides beat the file, as in ``ros2 launch``.
    """
    ros: list[str] = []
    if node_name:
        ros += ["-r", f"__node:={node_name}"]
    if namespace:
        ros += ["-r", f"__ns:={namespace}"]
    if params_file is not None:
        ros += ["--params-file", str(params_file)]
    for name, value in (parameters or {}).items():
        ros += ["-p", f"{name}:={parameter_text(value)}"]
    for src, dst in (remappings or {}).items():
        ros += ["-r", f"{src}:={dst}"]
    return ["--ros-args", *ros] if ros else []


def wants_help(argv: Sequence[str]) -> bool:
    user_args, _ = split_ros_args(argv)
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument("-h", "--help", action="store_true")
    known, _ = parser.parse_known_args(user_args)
    return bool(known.help)


READY_FD_ENV = "CONTACT_READY_FD"


def report_started() -> None:
    """Tell ``contact_launch`` that this process handles SIGINT/SIGTERM now (no-op outside it).

    The supervisor passes the write end of a pipe in ``CONTACT_READY_FD`` and does not signal a
    node before it has written to it (see :mod:`contact_common.supervisor`).  The variable is
    removed, so processes this one starts do not report for it.
    """
    fd = os.environ.pop(READY_FD_ENV, None)
    if fd is None:
        return
    try:
        os.write(int(fd), b"READY=1\n")
        os.close(int(fd))
    except (OSError, ValueError):
        pass  # not a pipe of ours (a stale variable): nothing to tell


class _TeardownDeadline:
    """Exits the process with ``code`` (the node was stopping: its own resources are closed) when the middleware's
    teardown has not ended within ``seconds``, after one line naming the step it hung in."""

    def __init__(self, name: str, code: int, seconds: float = TEARDOWN_S):
        self.step = "destroy_node"
        self._ended = threading.Event()
        self._name, self._code = name, code
        threading.Thread(target=self._watch, args=(seconds,), name=f"{name}-teardown", daemon=True).start()

    def _watch(self, seconds: float) -> None:
        if not self._ended.wait(seconds):
            print(f"[{self._name}] teardown hung for {seconds:g} s in {self.step}: exiting without it",
                  file=sys.stderr, flush=True)
            os._exit(self._code)

    def done(self) -> None:
        self._ended.set()


def run_node(
    factory: Callable[[], Any],
    interface: NodeInterface,
    argv: Sequence[str] | None = None,
    *,
    until: Callable[[Any], bool] | None = None,
    threads: int = 1,
) -> int:
    """Run one node in this process until SIGINT/SIGTERM (or ``until(node)`` is true).

    ``factory`` builds the node after ``rclpy.init``; it may raise :class:`NodeStartError`.
    ``threads`` > 1 spins a multi-threaded executor (a node whose callbacks wait for other nodes' answers, in a
    reentrant callback group). Returns the process exit code.
    """
    argv = list(sys.argv if argv is None else argv)
    if wants_help(argv):
        print(interface.usage())
        return EXIT_OK

    stop = threading.Event()

    def on_signal(signum, _frame):
        stop.set()

    # First of all: from here on a SIGINT/SIGTERM is an orderly stop, wherever it arrives (a signal
    # during the imports or the node's construction stops the node as soon as it is built).
    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    report_started()

    import rclpy
    from rclpy.executors import ExternalShutdownException, MultiThreadedExecutor, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    executor = None
    spin_thread = None
    crashed: list[BaseException] = []
    try:
        try:
            node = factory()
        except NodeStartError as exc:
            print(f"[{interface.node_name}] cannot start: {exc}", file=sys.stderr)
            return EXIT_START_FAILED
        executor = SingleThreadedExecutor() if threads <= 1 else MultiThreadedExecutor(num_threads=threads)
        executor.add_node(node)

        def spin() -> None:
            try:
                executor.spin()
            except ExternalShutdownException:
                pass
            except BaseException as exc:  # noqa: BLE001 - reported below, the process exits non-zero
                crashed.append(exc)
            finally:
                stop.set()

        spin_thread = threading.Thread(target=spin, name=f"{interface.node_name}-spin", daemon=True)
        spin_thread.start()
        while not stop.wait(0.1):
            if until is not None and until(node):
                break
    finally:
        if executor is not None:
            executor.shutdown(timeout_sec=2.0)
        if spin_thread is not None:
            spin_thread.join(timeout=2.0)
            if spin_thread.is_alive():
                print(f"[{interface.node_name}] the executor did not stop within 4 s", file=sys.stderr, flush=True)
        if node is not None:
            close = getattr(node, "close", None)
            if callable(close):
                close()
        deadline = _TeardownDeadline(interface.node_name, EXIT_CRASHED if crashed else EXIT_OK)
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            deadline.step = "rclpy.shutdown"
            rclpy.shutdown()
        deadline.done()
        for s, h in previous.items():
            signal.signal(s, h)
    if crashed:
        exc = crashed[0]
        print(f"[{interface.node_name}] crashed: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_CRASHED
    return EXIT_OK


def main_for(node_cls: type, interface: NodeInterface | None = None, threads: int = 1) -> Callable[[], int]:
    """Build the console-script entry point of ``node_cls`` (which has an ``INTERFACE``)."""
    iface = interface or node_cls.INTERFACE

    def main(argv: Sequence[str] | None = None) -> int:
        return run_node(node_cls, iface, argv, threads=threads)

    main.__doc__ = iface.summary
    return main

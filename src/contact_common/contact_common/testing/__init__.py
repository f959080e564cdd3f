"""pytest harness for tests that cross process boundaries over DDS.

Load it with ``pytest_plugins = ["contact_common.testing"]`` in a ``conftest.py``.

What it guarantees:

* **Isolation.** The session claims a ROS domain id (1-101) no other test session on
  this host holds (a lock file per id), forces ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``
  and the loopback Fast DDS profile, before anything initialises rclpy.
* **No fixed sleeps.** :class:`RosHarness` waits for publishers, subscribers, services and
  messages to *match*, with timeouts, and says what it waited for when it gives up.
* **Clean teardown.** Every process started with the ``launch`` fixture is stopped with
  SIGINT (then SIGTERM, then SIGKILL of its process group), its exit code is recorded, and
  at the end of the session ``/dev/shm`` Fast DDS files that no live process uses are
  removed (a SIGKILLed participant leaves them behind).
"""

from __future__ import annotations

import contextlib
import fcntl
import itertools
import os
import shlex
import signal
import subprocess
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import pytest

DOMAIN_LOCK_DIR = Path("/tmp")
DEFAULT_TIMEOUT_S = 15.0


# --------------------------------------------------------------------------- isolation


def claim_domain_id(start: int | None = None) -> tuple[int, Any]:
    """Claim a ROS domain id in 1..101 that no other process on this host holds.

    Returns the id and the open lock file (keep it open for as long as the id is used).
    """
    start = os.getpid() if start is None else start
    for offset in range(101):
        domain = (start + offset) % 101 + 1
        handle = open(DOMAIN_LOCK_DIR / f"contact_ros_domain_{domain}.lock", "w")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        handle.write(f"{os.getpid()}\n")
        handle.flush()
        return domain, handle
    raise RuntimeError("all ROS domain ids 1..101 are held by other test sessions on this host")


def repo_root() -> Path:
    """The repository root (the folder holding ``config/`` and ``src/``)."""
    env = os.environ.get("CONTACT_ROOT")
    if env:
        return Path(env)
    here = Path(__file__).resolve()
    for parent in here.parents:
        if (parent / "config" / "dds").is_dir() and (parent / "src").is_dir():
            return parent
    raise RuntimeError("cannot find the repository root; source env.sh (it sets CONTACT_ROOT)")


def isolated_env(domain_id: int, base: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment for ROS processes of one test session: own domain, loopback only."""
    env = dict(os.environ if base is None else base)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_STATIC_PEERS", None)
    profile = repo_root() / "config" / "dds" / "fastdds_localhost.xml"
    env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["FASTDDS_DEFAULT_PROFILES_FILE"] = str(profile)
    env["PYTHONUNBUFFERED"] = "1"
    env["ROS_PYTHON_CHECK_FIELDS"] = "1"  # a wrongly typed message field fails loudly (see env.sh)
    env.setdefault("RCUTILS_COLORIZED_OUTPUT", "0")
    return env


def fastdds_shm_files() -> list[Path]:
    shm = Path("/dev/shm")
    if not shm.is_dir():
        return []
    return sorted(p for p in shm.iterdir() if "fastrtps" in p.name or "fast_datasharing" in p.name)


def _paths_in_use() -> set[str]:
    used: set[str] = set()
    for proc in Path("/proc").iterdir():
        if not proc.name.isdigit():
            continue
        with contextlib.suppress(OSError):
            for fd in (proc / "fd").iterdir():
                with contextlib.suppress(OSError):
                    used.add(os.readlink(fd))
        with contextlib.suppress(OSError):
            for line in (proc / "maps").read_text().splitlines():
                parts = line.split(maxsplit=5)
                if len(parts) == 6 and parts[5].startswith("/dev/shm/"):
                    used.add(parts[5].replace(" (deleted)", ""))
    return used


def remove_stale_shm_files() -> list[Path]:
    """Remove Fast DDS shared-memory files that no live process has open or mapped."""
    used = _paths_in_use()
    removed = []
    for path in fastdds_shm_files():
        if str(path) not in used:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()
                removed.append(path)
    return removed


# --------------------------------------------------------------------------- processes


def ros_args(
    params: Mapping[str, Any] | None = None,
    remap: Mapping[str, str] | None = None,
    params_file: str | os.PathLike | None = None,
    node_name: str | None = None,
) -> list[str]:
    """``--ros-args`` tail for a node command line (see :func:`contact_common.node.ros_arguments`)."""
    from contact_common.node import ros_arguments

    return ros_arguments(node_name=node_name, params_file=params_file, parameters=params, remappings=remap)


class NodeProcess:
    """A node (or any command) in its own process group, its output in a log file."""

    def __init__(self, cmd: Sequence[str], env: Mapping[str, str], log_path: Path):
        self.cmd = list(cmd)
        self.log_path = log_path
        self._log = open(log_path, "wb")  # noqa: SIM115 - closed in stop()
        self.popen = subprocess.Popen(
            self.cmd,
            stdin=subprocess.DEVNULL,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            env=dict(env),
            start_new_session=True,
        )

    @property
    def pid(self) -> int:
        return self.popen.pid

    @property
    def returncode(self) -> int | None:
        return self.popen.poll()

    def alive(self) -> bool:
        return self.popen.poll() is None

    def output(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors="replace")

    def send(self, sig: int) -> None:
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.kill(self.pid, sig)

    def wait(self, timeout: float) -> int | None:
        try:
            return self.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            return None

    def stop(self, timeout: float = 10.0) -> int:
        """SIGINT, then SIGTERM, then SIGKILL of the whole group; returns the exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            if not self.alive():
                break
            self.send(sig)
            if self.wait(timeout) is not None:
                break
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.pid, signal.SIGKILL)
            self.popen.wait(timeout=timeout)
        # Children a node may have left in its group (a bring-up's nodes) go too.
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.pid, signal.SIGKILL)
        self._log.close()
        return self.popen.returncode

    def describe(self) -> str:
        return f"{shlex.join(self.cmd)} (pid {self.pid}, exit {self.returncode})"


# --------------------------------------------------------------------------- in-test ROS


class MessageBuffer:
    """Messages received on one subscription, with a blocking wait."""

    def __init__(self, check: Callable[[], None] | None = None) -> None:
        self.subscription: Any = None
        self._check = check  # raises when whatever delivers the messages has died
        self.messages: list[Any] = []
        self.stamps_ns: list[int] = []
        self._cond = threading.Condition()

    def __call__(self, msg: Any) -> None:
        with self._cond:
            self.messages.append(msg)
            self.stamps_ns.append(time.monotonic_ns())
            self._cond.notify_all()

    def __len__(self) -> int:
        with self._cond:
            return len(self.messages)

    def wait_for(self, count: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> list[Any]:
        deadline = time.monotonic() + timeout
        with self._cond:
            while len(self.messages) < count:
                if self._check is not None:
                    self._check()
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"received {len(self.messages)} of {count} messages in {timeout:.1f} s")
                self._cond.wait(min(left, 0.1))
            return list(self.messages)


class HarnessDied(RuntimeError):
    """The harness's executor thread has died; every later use of the harness raises this."""


class RosHarness:
    """One rclpy node in the test process, spun by a background executor.

    **Threading.** rclpy's executor gathers the node's entities and builds a wait set from them
    without holding a lock that creation or destruction from another thread would take, so an
    entity created or destroyed on the test thread can race it: a destroyed action client then
    fails ``add_to_wait_set`` ("action client pointer is invalid") and the executor thread dies,
    leaving every later subscription deaf.  So the harness creates and destroys every entity
    *on the executor thread* (:meth:`on_executor`), between two waits: use :meth:`subscribe`,
    :meth:`publisher`, :meth:`client`, :meth:`action_client` and :meth:`destroy`, never
    ``ros.node.create_*`` / ``destroy_*`` from a test.

    **A dead executor fails loudly.** If the executor thread ever dies, the exception is kept;
    every later call of the harness raises :class:`HarnessDied` with it, and the ``ros`` fixture
    fails the test during which it died (instead of letting later tests time out).
    """

    def __init__(self, name: str = "test_harness") -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor

        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.died: BaseException | None = None
        self.died_in: str | None = None  # the test during which it died (set by the pytest hook)
        self._closing = False
        self._thread = threading.Thread(target=self._spin, name="harness-spin", daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        from rclpy.executors import ExternalShutdownException, ShutdownException

        try:
            self.executor.spin()
        except (ExternalShutdownException, ShutdownException):
            pass
        except BaseException as exc:  # noqa: BLE001 - kept and raised in the test thread
            self.died = exc
        if not self._closing and self.died is None:
            self.died = RuntimeError("the harness executor stopped spinning")

    def check(self) -> None:
        """Raise :class:`HarnessDied` if the executor thread has died."""
        if self.died is not None:
            during = f" during {self.died_in}" if self.died_in else ""
            raise HarnessDied(
                f"the harness executor thread died{during}: {type(self.died).__name__}: {self.died}"
            ) from self.died

    def close(self) -> None:
        import rclpy

        self._closing = True
        self.executor.shutdown(timeout_sec=2.0)
        self._thread.join(timeout=5.0)
        self.node.destroy_node()
        if self.context.ok():
            rclpy.shutdown(context=self.context)

    # ---- running on the executor thread

    def on_executor(self, fn: Callable[[], Any], timeout: float = DEFAULT_TIMEOUT_S) -> Any:
        """Run ``fn()`` on the executor thread (between two waits) and return its result."""
        self.check()
        if threading.current_thread() is self._thread:
            return fn()
        task = self.executor.create_task(fn)
        return self._wait_task(task, timeout, "the executor did not run the call")

    def in_executor(self, make_future: Callable[[], Any], timeout: float = DEFAULT_TIMEOUT_S) -> Any:
        """Run ``await make_future()`` as a task of the harness's executor; return its result.

        For action clients: rclpy 7.1's ``ActionClient.send_goal_async`` sends a request before it
        registers it, so when called from the test thread the executor thread can take the response
        in between and drop it ("Ignoring unexpected goal response").  From the executor's own thread
        that cannot happen.
        """
        self.check()

        async def run() -> Any:
            return await make_future()

        return self._wait_task(self.executor.create_task(run), timeout, "no answer")

    def _wait_task(self, task: Any, timeout: float, what: str) -> Any:
        done = threading.Event()
        task.add_done_callback(lambda _t: done.set())
        self.executor.wake()
        deadline = time.monotonic() + timeout
        while not done.wait(min(0.1, max(deadline - time.monotonic(), 0.0))):
            self.check()
            if time.monotonic() >= deadline:
                raise TimeoutError(f"{what} within {timeout:.1f} s")
        return task.result()

    # ---- waiting

    def wait_until(self, predicate: Callable[[], bool], timeout: float, what: str, poll_s: float = 0.02) -> None:
        wait_until(predicate, timeout, what, poll_s, self.check)

    def wait_for_publishers(self, topic: str, count: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        self.wait_until(
            lambda: self.node.count_publishers(topic) >= count, timeout, f"{count} publisher(s) on {topic}"
        )

    def wait_for_subscribers(self, topic: str, count: int = 1, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        self.wait_until(
            lambda: self.node.count_subscribers(topic) >= count, timeout, f"{count} subscriber(s) on {topic}"
        )

    def wait_for_node(self, name: str, timeout: float = DEFAULT_TIMEOUT_S) -> None:
        self.wait_until(
            lambda: name in {n for n, _ns in self.node.get_node_names_and_namespaces()},
            timeout,
            f"node {name}",
        )

    # ---- endpoints (all made and destroyed on the executor thread)

    def service_servers(self, name: str) -> set[str]:
        """The DDS endpoint ids (hex) of the servers of service ``name`` in the graph. A server killed by SIGKILL
        stays listed until its participant's lease runs out (Fast DDS: 20 s), and a request sent then may reach
        only it: after a restart, wait for an id not seen before (:meth:`wait_for_new_service_server`)."""
        topic = "rq/" + name.lstrip("/") + "Request"
        infos = self.node.get_subscriptions_info_by_topic(topic, no_mangle=True)
        return {bytes(info.endpoint_gid).hex() for info in infos}

    def wait_for_new_service_server(self, name: str, old: set[str], timeout: float = DEFAULT_TIMEOUT_S) -> None:
        """Wait until service ``name`` has a server whose endpoint id is not in ``old``."""
        self.wait_until(lambda: bool(self.service_servers(name) - old), timeout, f"a new server of {name}")

    def subscribe(self, msg_type: Any, topic: str, qos: Any = 10) -> MessageBuffer:
        buf = MessageBuffer(self.check)
        buf.subscription = self.on_executor(lambda: self.node.create_subscription(msg_type, topic, buf, qos))
        return buf

    def unsubscribe(self, buf: MessageBuffer) -> None:
        """Drop a subscription made by :meth:`subscribe` (the harness node lives for the session)."""
        self.destroy(buf.subscription)

    def publisher(self, msg_type: Any, topic: str, qos: Any = 10) -> Any:
        return self.on_executor(lambda: self.node.create_publisher(msg_type, topic, qos))

    def client(self, srv_type: Any, name: str) -> Any:
        return self.on_executor(lambda: self.node.create_client(srv_type, name))

    def action_client(self, action_type: Any, name: str) -> Any:
        from rclpy.action import ActionClient

        return self.on_executor(lambda: ActionClient(self.node, action_type, name))

    def destroy(self, entity: Any) -> None:
        """Destroy a subscription, publisher, client or action client of the harness node."""
        from rclpy.action import ActionClient
        from rclpy.client import Client
        from rclpy.publisher import Publisher
        from rclpy.subscription import Subscription

        def run() -> None:
            if isinstance(entity, ActionClient):
                entity.destroy()
            elif isinstance(entity, Subscription):
                self.node.destroy_subscription(entity)
            elif isinstance(entity, Publisher):
                self.node.destroy_publisher(entity)
            elif isinstance(entity, Client):
                self.node.destroy_client(entity)
            else:
                raise TypeError(f"RosHarness.destroy: cannot destroy a {type(entity).__name__}")

        self.on_executor(run)

    def call(self, srv_type: Any, name: str, request: Any, timeout: float = DEFAULT_TIMEOUT_S) -> Any:
        """Call a service (waiting for it first) and return the response."""
        client = self.client(srv_type, name)
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                self.check()
                raise TimeoutError(f"service {name} not available after {timeout:.1f} s")
            return self._wait_task(client.call_async(request), timeout, f"service {name} did not answer")
        finally:
            if self.died is None:
                self.destroy(client)


_NODE_NAMES = itertools.count()


def unique_node_name(base: str) -> str:
    """``base`` made unique to this process and call: a node of the plain name from an earlier test can stay in
    the DDS graph until its participant's lease runs out (20 s when its goodbye was lost)."""
    return f"{base}_{os.getpid()}_{next(_NODE_NAMES)}"


def wait_until(predicate: Callable[[], bool], timeout: float, what: str, poll_s: float = 0.02,
               check: Callable[[], None] | None = None) -> None:
    """Poll ``predicate`` until it is true; TimeoutError naming ``what`` after ``timeout`` seconds."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if check is not None:
            check()
        if time.monotonic() > deadline:
            raise TimeoutError(f"timed out after {timeout:.1f} s waiting for {what}")
        time.sleep(poll_s)


# --------------------------------------------------------------------------- fixtures


@pytest.fixture(scope="session")
def ros_domain() -> Iterator[int]:
    """This session's ROS domain id; also exported to ``os.environ`` for in-process rclpy."""
    domain, lock = claim_domain_id()
    saved = {k: os.environ.get(k) for k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "ROS_PYTHON_CHECK_FIELDS",
                                            "FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")}
    os.environ.update({k: v for k, v in isolated_env(domain).items() if k in saved})
    try:
        yield domain
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
        lock.close()


@pytest.fixture(scope="session")
def ros_env(ros_domain: int) -> dict[str, str]:
    """Environment for subprocesses of this session."""
    return isolated_env(ros_domain)


@pytest.fixture(scope="session")
def ros(ros_domain: int) -> Iterator[RosHarness]:
    """An rclpy node in the test process on this session's domain."""
    harness = RosHarness()
    try:
        yield harness
    finally:
        harness.close()


@pytest.hookimpl(wrapper=True)
def pytest_runtest_call(item: pytest.Item) -> Iterator[None]:
    """Fail the test during which the ``ros`` harness's executor thread died (later tests then raise
    :class:`HarnessDied` at their first use of it instead of timing out)."""
    try:
        return (yield)
    finally:
        harness = getattr(item, "funcargs", {}).get("ros")
        if isinstance(harness, RosHarness) and harness.died is not None and harness.died_in is None:
            harness.died_in = item.nodeid
            raise HarnessDied(
                f"the ROS harness's executor thread died during this test: {type(harness.died).__name__}: "
                f"{harness.died}"
            ) from harness.died


@pytest.fixture(scope="session", autouse=True)
def _shm_cleanup() -> Iterator[None]:
    # Files of earlier, killed sessions first; ours at the end.  Segments this process
    # still maps at exit are left to the next run (or `make test`, which cleans after pytest).
    remove_stale_shm_files()
    yield
    remove_stale_shm_files()


class Launcher:
    """Starts commands as :class:`NodeProcess` es on the session's domain; ``stop_all()`` ends them."""

    def __init__(self, env: Mapping[str, str], log_dir: Path):
        self.env = dict(env)
        self.log_dir = log_dir
        self.started: list[NodeProcess] = []

    def __call__(
        self,
        executable: str,
        *args: str,
        params: Mapping[str, Any] | None = None,
        remap: Mapping[str, str] | None = None,
        params_file: str | os.PathLike | None = None,
        node_name: str | None = None,
        env: Mapping[str, str] | None = None,
    ) -> NodeProcess:
        cmd = [executable, *map(str, args), *ros_args(params, remap, params_file, node_name)]
        full_env = dict(self.env)
        full_env.update(env or {})
        log = self.log_dir / f"{len(self.started):02d}_{Path(executable).name}.log"
        proc = NodeProcess(cmd, full_env, log)
        self.started.append(proc)
        return proc

    def stop_all(self) -> list[str]:
        """Stop everything started; returns descriptions of processes that would not die."""
        leftovers = []
        for proc in self.started:
            proc.stop()
            if proc.alive():
                leftovers.append(proc.describe())
        return leftovers


class BenchSession:
    """A ROS session for a benchmark script (outside pytest): its own domain (exported to this process), a
    :class:`Launcher` logging under a fresh temporary ``log_dir`` and a :class:`RosHarness`. Use as a context
    manager; on exit the harness closes, every launched process stops (``leftovers``: those that would not) and
    the domain is released."""

    def __init__(self, name: str) -> None:
        import tempfile

        self.domain, self._lock = claim_domain_id()
        env = isolated_env(self.domain)
        os.environ.update({k: v for k, v in env.items() if k.startswith(("ROS_", "FAST"))})
        self.log_dir = Path(tempfile.mkdtemp(prefix=f"contact_{name}_"))
        self.launcher = Launcher(env, self.log_dir)
        self.ros = RosHarness(f"{name}_bench")
        self.leftovers: list[str] = []

    def __enter__(self) -> BenchSession:
        return self

    def __exit__(self, *_exc: object) -> None:
        try:
            self.ros.close()
            self.leftovers = self.launcher.stop_all()
        finally:
            self._lock.close()


@pytest.fixture
def launch(ros_env: dict[str, str], tmp_path: Path) -> Iterator[Launcher]:
    """Start node executables as subprocesses; all are stopped at teardown.

    ``launch("contact_bag", "play", "/tmp/bag", params={"rate": 2.0}, remap={"a": "b"})``
    """
    launcher = Launcher(ros_env, tmp_path)
    yield launcher
    leftovers = launcher.stop_all()
    assert not leftovers, f"processes still running after teardown: {leftovers}"


@pytest.fixture(scope="module")
def launch_module(ros_env: dict[str, str], tmp_path_factory: pytest.TempPathFactory) -> Iterator[Launcher]:
    """Like ``launch``, for processes shared by the tests of one module (e.g. one simulator)."""
    launcher = Launcher(ros_env, tmp_path_factory.mktemp("launch"))
    yield launcher
    leftovers = launcher.stop_all()
    assert not leftovers, f"processes still running after teardown: {leftovers}"

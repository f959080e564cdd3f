"""The process supervisor behind ``contact_launch``: start a graph's nodes, relay their output, stop them.

Each node runs in its own session and process group, so a Ctrl-C in the terminal reaches
only ``contact_launch``, which then stops the nodes in order: SIGINT to every node, up to
the shutdown timeout for them to exit, SIGTERM to those left, the timeout again, then
SIGKILL of their process groups.  Processes a node leaves behind in its group are killed
at the end.  A second SIGINT/SIGTERM while stopping skips the wait of the current step.

**No node is signalled while it is still starting.**  A SIGINT that reaches a Python
interpreter before its program runs (while ``site`` imports the installed ``.pth`` hooks, or
while the node module imports its libraries) ends it with a traceback and exit 1 — not a
clean stop, though nothing was wrong.  So each node gets a pipe whose write end is named by
``CONTACT_READY_FD`` in its environment; :func:`contact_common.node.run_node` (every node of
this project) writes ``READY=1`` to it as soon as its own signal handling is installed.  A
node counts as *started* once it has reported so, written its first line of output (for
programs that do not know the pipe), or run for ``start_grace_s``.  Stopping the graph first
waits (at most that long) until every node still running has started, then sends SIGINT; so a
graph whose required node ends at once still stops every other node cleanly, and the exit
codes are judged as usual.

**Respawn.**  A node marked ``respawn: true`` (:mod:`contact_common.graph`) that exits while the
graph runs is reported, the processes it left in its group are killed, and it is started again
with the same command line after its back-off (``respawn_delay_s``, doubling after each
restart); its log file is appended to and its pid file rewritten.  Once ``max_respawns``
restarts are used up, its next exit counts as that of a node without ``respawn`` (a required
node stops the graph).  A restart still waiting when the graph stops is dropped; a restart
that cannot be spawned is the node's final exit.

Everything runs on one thread: a selector loop reads every node's stdout and stderr
(relayed line by line as ``[name] line``, coloured when the output is a terminal), polls
for exits and acts on the signals that the handlers only record.  Having no other thread
also makes it safe to set, between fork and exec, the Linux parent-death signal that
SIGTERMs the nodes if ``contact_launch`` itself is killed.

The exit-code rules are those of :data:`contact_common.graph.EXIT_CODES_HELP`.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import selectors
import signal
import subprocess
import sys
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, TextIO

from contact_common.graph import EXIT_CANNOT_START, EXIT_NODE_FAILED, EXIT_OK, GraphSpec, NodeSpec, node_command
from contact_common.node import READY_FD_ENV

TAIL_LINES = 20  # lines of a failed node's output repeated with its exit message
POLL_S = 0.1  # how often exits and signals are looked at
KILL_WAIT_S = 5.0  # after SIGKILL only an uninterruptible sleep can delay the exit
START_GRACE_S = 10.0  # a node that neither reports its start nor prints counts as started after this
MAX_LINE_BYTES = 1 << 16  # a longer line without newline is relayed in pieces
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)
# A node stopped cleanly when it exited with 0 or because of the SIGINT it was sent
# (killed by it, or a shell's 128 + SIGINT).
CLEAN_STOP_CODES = frozenset({0, -signal.SIGINT, 128 + signal.SIGINT})
_COLOURS = ("36", "32", "33", "35", "34", "96", "92", "93", "95", "94")


def describe_exit(code: int) -> str:
    """``3 -> "exited with code 3"``, ``-9 -> "exited with code -9 (killed by SIGKILL)"``."""
    if code >= 0:
        return f"exited with code {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    return f"exited with code {code} (killed by {name})"


def group_members(pgid: int) -> list[int]:
    """Live processes in process group ``pgid`` other than its leader (read from /proc)."""
    members = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2 :].split()
        state, pgrp = fields[0], int(fields[2])
        if pgrp != pgid or state in ("Z", "X"):
            continue
        if int(entry.name) == pgid:
            # We reaped the leader, so a process with its pid is a newcomer that took
            # over the number: the group is no longer ours.
            return []
        members.append(int(entry.name))
    return members


def _parent_death_signal() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking Linux to SIGTERM the child when this process dies, even by SIGKILL."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None
    parent = os.getpid()
    pr_set_pdeathsig = 1

    def preexec() -> None:
        prctl(pr_set_pdeathsig, int(signal.SIGTERM))
        if os.getppid() != parent:  # the parent died before prctl took effect
            os.kill(os.getpid(), signal.SIGTERM)

    return preexec


class _SpawnError(RuntimeError):
    pass


@dataclass
class _Child:
    spec: NodeSpec
    popen: subprocess.Popen
    prefix: str
    log: IO[bytes] | None
    files: list[IO[bytes]] = field(default_factory=list)  # its stdout and stderr pipes still open
    partial: dict[int, bytes] = field(default_factory=dict)  # fd -> bytes after the last newline
    tail: deque[str] = field(default_factory=lambda: deque(maxlen=TAIL_LINES))
    ready: IO[bytes] | None = None  # read end of its start-up pipe while open
    started_at: float = field(default_factory=time.monotonic)
    started: bool = False  # reported READY, printed, or ran for the start grace
    reported: bool = False
    escalated: bool = False  # needed SIGTERM or SIGKILL to stop
    index: int = 0  # its place in the graph (colour, restarts replace it there)
    respawns: int = 0  # restarts done before this process
    respawn_at: float | None = None  # exited; to be restarted at this time.monotonic()

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def pid(self) -> int:
        return self.popen.pid

    def running(self) -> bool:
        return self.popen.poll() is None


class Supervisor:
    """Runs one graph until it ends; :meth:`run` returns contact_launch's exit code."""

    def __init__(
        self,
        graph: GraphSpec,
        *,
        log_dir: Path | None = None,
        shutdown_timeout_s: float = 5.0,
        start_grace_s: float = START_GRACE_S,
        stdout: TextIO | None = None,
        stderr: TextIO | None = None,
        colour: bool | None = None,
    ) -> None:
        self.graph = graph
        self.log_dir = log_dir
        self.shutdown_timeout_s = shutdown_timeout_s
        self.start_grace_s = start_grace_s
        self._out = stdout or sys.stdout
        self._err = stderr or sys.stderr
        self._colour = self._out.isatty() if colour is None else colour
        self._children: list[_Child] = []
        self._selector = selectors.DefaultSelector()
        self._signals: list[int] = []
        self._stopping = False
        self._unclean = False
        self._preexec: Callable[[], None] | None = None

    # ---- life cycle

    def run(self) -> int:
        previous = {s: signal.signal(s, self._on_signal) for s in STOP_SIGNALS}
        try:
            return self._run()
        finally:
            for s, handler in previous.items():
                signal.signal(s, handler)
            for child in self._children:
                for f in child.files:
                    f.close()
                if child.ready is not None:
                    child.ready.close()
                if child.log is not None:
                    child.log.close()
            self._selector.close()

    def _on_signal(self, signum: int, _frame: object) -> None:
        self._signals.append(signum)

    def _run(self) -> int:
        try:
            self._start_all()
        except _SpawnError as exc:
            self._say(str(exc))
            self._stop_all()
            self._say(f"graph {self.graph.name!r} could not start: exit {EXIT_CANNOT_START}")
            return EXIT_CANNOT_START
        result = None
        while result is None:
            self._pump(POLL_S)
            result = self._check()
        self._stop_all()
        if self._unclean:
            result = max(result, EXIT_NODE_FAILED)
        self._say(f"graph {self.graph.name!r} ended: exit {result}")
        return result

    def _start_all(self) -> None:
        self._preexec = _parent_death_signal()
        if self.log_dir is not None:
            try:
                self.log_dir.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise _SpawnError(f"cannot create the log folder {self.log_dir}: {exc.strerror}") from None
        for index, spec in enumerate(self.graph.nodes):
            if self._signals:
                return
            self._children.append(self._spawn(index, spec))

    def _spawn(self, index: int, spec: NodeSpec, respawns: int = 0) -> _Child:
        """Start one node (again, when ``respawns`` > 0: its log is appended to)."""
        cmd = node_command(spec)
        env = {**os.environ, **spec.env}
        env.setdefault("PYTHONUNBUFFERED", "1")  # lines now, not when a pipe buffer fills
        if self._colour:
            env.setdefault("RCUTILS_COLORIZED_OUTPUT", "1")
        log = None
        ready_r, ready_w = os.pipe()
        env[READY_FD_ENV] = str(ready_w)
        try:
            if self.log_dir is not None:
                log = open(self.log_dir / f"{spec.name}.log", "ab" if respawns else "wb")  # noqa: SIM115 - closed in run()
            popen = subprocess.Popen(
                cmd,
                stdin=subprocess.DEVNULL,
                stdout=subprocess.PIPE,
                stderr=subprocess.PIPE,
                env=env,
                start_new_session=True,
                pass_fds=(ready_w,),
                preexec_fn=self._preexec,  # safe: no other thread runs in this process
            )
        except OSError as exc:
            os.close(ready_r)
            if log is not None:
                log.close()
            raise _SpawnError(f"cannot start node {spec.name!r}: {cmd[0]}: {exc.strerror or exc}") from None
        finally:
            os.close(ready_w)
        prefix = f"[{spec.name}] "
        if self._colour:
            prefix = f"\033[{_COLOURS[index % len(_COLOURS)]}m[{spec.name}]\033[0m "
        child = _Child(spec=spec, popen=popen, prefix=prefix, log=log, ready=os.fdopen(ready_r, "rb", 0),
                       index=index, respawns=respawns)
        for f, is_stderr in ((popen.stdout, False), (popen.stderr, True)):
            os.set_blocking(f.fileno(), False)
            self._selector.register(f, selectors.EVENT_READ, (child, is_stderr))
            child.files.append(f)
        os.set_blocking(ready_r, False)
        self._selector.register(child.ready, selectors.EVENT_READ, (child, None))
        if self.log_dir is not None:
            (self.log_dir / f"{spec.name}.pid").write_text(f"{popen.pid}\n")
        again = f" again (respawn {respawns} of {spec.max_respawns})" if respawns else ""
        self._say(f"started node {spec.name!r}{again} (pid {popen.pid})")
        return child

    def _will_respawn(self, child: _Child) -> bool:
        return child.spec.respawn and child.respawns < child.spec.max_respawns and not self._stopping

    def _schedule_respawn(self, child: _Child) -> None:
        """After the exit of a node that will respawn: kill what it left in its group, close its pipes, and
        set the time of its restart."""
        members = group_members(child.pid)
        if members:
            self._say(f"node {child.name!r} left {len(members)} process(es) in its group: sending SIGKILL")
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(child.pid, signal.SIGKILL)
        for f in list(child.files):
            with contextlib.suppress(KeyError, ValueError):
                self._selector.unregister(f)
            f.close()
        child.files.clear()
        if child.ready is not None:
            with contextlib.suppress(KeyError, ValueError):
                self._selector.unregister(child.ready)
            child.ready.close()
            child.ready = None
        child.respawn_at = time.monotonic() + child.spec.respawn_delay(child.respawns)

    def _respawn_due(self) -> _Child | None:
        """Restart the nodes whose back-off has passed; a node that cannot be spawned again is returned (its
        final exit)."""
        now = time.monotonic()
        for i, child in enumerate(self._children):
            if child.respawn_at is None or child.respawn_at > now:
                continue
            if child.log is not None:
                child.log.close()
            try:
                self._children[i] = self._spawn(child.index, child.spec, child.respawns + 1)
            except _SpawnError as exc:
                self._say(f"{exc}: no more respawns")
                child.respawn_at = None
                return child
        return None

    def _check(self) -> int | None:
        """The exit code once the graph should end, else None."""
        ended_by = self._respawn_due()
        if ended_by is not None and not ended_by.spec.required:
            ended_by = None
        for child in self._children:
            if not child.reported and not child.running():
                self._report_exit(child)
                if self._will_respawn(child):
                    self._schedule_respawn(child)
                elif child.spec.required and ended_by is None:
                    ended_by = child
        if ended_by is not None:
            self._say(f"required node {ended_by.name!r} has ended: stopping the graph")
            return EXIT_OK if ended_by.popen.returncode == 0 else EXIT_NODE_FAILED
        if self._signals:
            self._say(f"{signal.Signals(self._signals[0]).name} received: stopping the graph")
            return EXIT_OK
        if all(child.reported and child.respawn_at is None for child in self._children):
            self._say("every node has exited")
            return EXIT_OK
        return None

    def _stop_all(self) -> None:
        """SIGINT, SIGTERM, SIGKILL of the group: each only to nodes the step before did not stop."""
        self._stopping = True
        for child in self._children:
            if child.respawn_at is not None:
                self._say(f"node {child.name!r} is not respawned: the graph is stopping")
                child.respawn_at = None
        self._wait_for_starts()
        waited_s = 0.0
        for sig, wait_s in (
            (signal.SIGINT, self.shutdown_timeout_s),
            (signal.SIGTERM, self.shutdown_timeout_s),
            (signal.SIGKILL, KILL_WAIT_S),
        ):
            alive = [child for child in self._children if child.running()]
            if not alive:
                break
            names = ", ".join(repr(child.name) for child in alive)
            if sig == signal.SIGINT:
                self._say(f"sending SIGINT to {names}")
            else:
                self._say(f"{names} still running after {waited_s:.1f} s: sending {sig.name}")
            for child in alive:
                child.escalated = sig != signal.SIGINT
                self._send(child, sig)
            self._wait_for_exits(wait_s)
            waited_s = wait_s
        for child in self._children:
            if not child.reported and not child.running():
                self._report_exit(child)
        for child in self._children:
            if child.running():  # even SIGKILL did not end it (uninterruptible sleep)
                self._unclean = True
                self._say(f"node {child.name!r} (pid {child.pid}) did not exit after SIGKILL")
            members = group_members(child.pid)
            if members:
                self._unclean = True
                self._say(
                    f"node {child.name!r} left {len(members)} process(es) in its group "
                    f"({', '.join(map(str, members))}): sending SIGKILL"
                )
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(child.pid, signal.SIGKILL)
        deadline = time.monotonic() + 1.0  # the last output of what was just killed
        while self._selector.get_map() and time.monotonic() < deadline:
            self._pump(0.05)

    def _has_started(self, child: _Child) -> bool:
        if not child.started and time.monotonic() - child.started_at >= self.start_grace_s:
            child.started = True
        return child.started

    def _wait_for_starts(self) -> None:
        """Wait until every running node has started (see the module docstring); at most the start grace."""
        starting = [c for c in self._children if c.running() and not self._has_started(c)]
        if not starting:
            return
        self._say(f"waiting for {', '.join(repr(c.name) for c in starting)} to finish starting before stopping")
        signals_seen = len(self._signals)
        while any(c.running() and not self._has_started(c) for c in starting):
            self._pump(0.05)
            if len(self._signals) > signals_seen:
                self._say(f"{signal.Signals(self._signals[-1]).name} received again: not waiting any longer")
                return

    def _wait_for_exits(self, wait_s: float) -> None:
        deadline = time.monotonic() + wait_s
        signals_seen = len(self._signals)
        while time.monotonic() < deadline:
            self._pump(min(0.05, max(deadline - time.monotonic(), 0.0)))
            for child in self._children:
                if not child.reported and not child.running():
                    self._report_exit(child)
            if all(child.reported for child in self._children):
                return
            if len(self._signals) > signals_seen:
                self._say(f"{signal.Signals(self._signals[-1]).name} received again: not waiting any longer")
                return

    @staticmethod
    def _send(child: _Child, sig: int) -> None:
        # poll() first: once reaped, the pid may already belong to another process.
        if child.popen.poll() is not None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            if sig == signal.SIGKILL:
                os.killpg(child.pid, sig)
            else:
                os.kill(child.pid, sig)

    def _report_exit(self, child: _Child) -> None:
        self._drain(child)
        child.reported = True
        code = child.popen.returncode
        message = f"node {child.name!r} {describe_exit(code)}"
        if self._stopping:
            if child.escalated or code not in CLEAN_STOP_CODES:
                self._unclean = True
            else:
                self._say(message)
                return
        elif self._will_respawn(child):
            delay = child.spec.respawn_delay(child.respawns)
            message += f" (respawn: starting it again in {delay:g} s, respawn {child.respawns + 1} of " \
                       f"{child.spec.max_respawns})"
        elif child.spec.respawn:
            message += f" (respawn: all {child.spec.max_respawns} respawns used: not started again)"
            if not child.spec.required:
                message += " (not required: the others keep running)"
        elif not child.spec.required:
            message += " (not required: the others keep running)"
        self._say(message)
        if code != 0 and child.tail:
            self._say(f"last {len(child.tail)} line(s) of {child.name!r}:")
            for line in child.tail:
                self._say(f"    {line}")

    # ---- output

    def _pump(self, timeout_s: float) -> None:
        if not self._selector.get_map():
            time.sleep(timeout_s)
            return
        for key, _events in self._selector.select(timeout_s):
            child, is_stderr = key.data
            if is_stderr is None:
                self._read_ready(child)
            else:
                self._read(child, key.fileobj, is_stderr)

    def _read_ready(self, child: _Child) -> None:
        """The node's start-up pipe: any byte means it has started; end of file closes it."""
        try:
            chunk = os.read(child.ready.fileno(), 64)
        except BlockingIOError:
            return
        except OSError:
            chunk = b""
        if chunk:
            child.started = True
            return
        self._selector.unregister(child.ready)
        child.ready.close()
        child.ready = None

    def _drain(self, child: _Child) -> None:
        """Relay what an exited node wrote; what its leftovers still write comes later."""
        for f in list(child.files):
            is_stderr = f is child.popen.stderr
            while self._read(child, f, is_stderr):
                pass

    def _read(self, child: _Child, f: IO[bytes], is_stderr: bool) -> bool:
        """Relay the complete lines available on ``f``; False when nothing more is there now."""
        if f not in child.files:
            return False
        fd = f.fileno()
        try:
            chunk = os.read(fd, 65536)
        except BlockingIOError:
            return False
        except OSError:
            chunk = b""
        if not chunk:  # every writer has closed it
            rest = child.partial.pop(fd, b"")
            if rest:
                self._emit(child, rest, is_stderr)
            self._selector.unregister(f)
            child.files.remove(f)
            f.close()
            return False
        if child.log is not None:
            child.log.write(chunk)
            child.log.flush()
        if b"\n" in chunk:
            child.started = True  # a program that writes a line of output is running its own code
        *lines, rest = (child.partial.get(fd, b"") + chunk).split(b"\n")
        for line in lines:
            self._emit(child, line, is_stderr)
        if len(rest) > MAX_LINE_BYTES:
            self._emit(child, rest, is_stderr)
            rest = b""
        child.partial[fd] = rest
        return True

    def _emit(self, child: _Child, raw: bytes, is_stderr: bool) -> None:
        text = raw.decode(errors="replace").rstrip("\r")
        child.tail.append(text)
        self._write(self._err if is_stderr else self._out, f"{child.prefix}{text}\n")

    def _say(self, message: str) -> None:
        tag = "\033[1m[contact_launch]\033[0m " if self._colour else "[contact_launch] "
        self._write(self._err, f"{tag}{message}\n")

    @staticmethod
    def _write(stream: TextIO, text: str) -> None:
        # A closed terminal or pipe must not stop the supervision of the nodes.
        with contextlib.suppress(OSError, ValueError):
            stream.write(text)
            stream.flush()

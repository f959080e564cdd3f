"""Command-stream loss → hold latency of the drivers' watchdog (``--trials`` losses per backend) and e-stop latency.

A streamed ``hand_controller/joint_trajectory`` (one long point, re-sent at ``--rate`` Hz as a teleop does) stops;
``driver_node``'s watchdog (``watchdog_timeout_s``, ``--timeout``) must then hold the hand where it is. Measured per
trial, from the moment the last message was published:

* ``decision``: until the driver logs "... holding position" (the hold is commanded in the same callback; rcutils'
  log stamp, the system clock, against this process's system clock) — every backend;
* ``bus``: until the hold's Goal Position write reaches the motors (``leap_dynamixel`` on the emulated Dynamixel
  bus of ``hand_controller.testing.dxl_emulator``: the last SYNC_WRITE of Goal Position after the stream stopped,
  by the monotonic clock, which all processes share). The emulated motors run in a process of their own, as real
  motors are hardware of their own: in this process their thread would share the interpreter with this loop
  and the bench's ROS executor, and the arrival time it stamps would include their waits for the GIL.

E-stop (``--estop-trials`` per backend): while such a stream runs, ``~/estop`` is called half a stream period
after a message, then the stream stops and ``~/enable`` is called. Measured from the call: ``decision`` (the
driver's "e-stop: holding every joint" log line), ``answer`` (the Trigger response is here) and, for
``leap_dynamixel``, ``bus`` (the hold's Goal Position write, as above).

Backends: ``fake`` (mock joints), ``leap_dynamixel`` (the LEAP backend and dynamixel-sdk over the emulated bus on a
pty) and ``sim`` (``sim_node``'s drivers, the same DriverInterface on pybullet's joints; e-stop only: its watchdog
timeout is not a parameter). The watchdog's latency includes the timeout itself; ``excess`` is the latency less
the timeout (transport, control-loop period, scheduling). Prints p50 / p99 / max per backend and measure, and a
JSON last line.

    python bench/watchdog.py --trials 100 --timeout 0.05                 # watchdog and e-stop, every backend
    python bench/watchdog.py --trials 100 --estop-trials 0 --backends fake leap_dynamixel
"""

from __future__ import annotations

import argparse
import json
import re
import struct
import time
from pathlib import Path

import numpy as np
import yaml

from contact_common.testing import BenchSession, Launcher, RosHarness, repo_root

HOLD_RE = re.compile(r"\[WARN\] \[(\d+)\.(\d+)\] \[[^\]]*\]: hand_controller: no trajectory on "
                     r"hand_controller/joint_trajectory for [0-9.e-]+ s: holding position")
ESTOP_RE = re.compile(r"\[WARN\] \[(\d+)\.(\d+)\] \[[^\]]*\]: e-stop: holding every joint")
GOAL_POSITION = struct.pack("<H", 116)  # X-series control table address of Goal Position
INST_SYNC_WRITE = 0x83


def hand_joints() -> list[str]:
    from contact_description import load_robot

    return list(load_robot("flexiv_leap").groups["hand_controller"])


def stream_message(joints: list[str], offset: float):
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    point = JointTrajectoryPoint(positions=[0.3 + offset] * len(joints), time_from_start=Duration(sec=3))
    return JointTrajectory(joint_names=joints, points=[point])


def _serve_bus(conn) -> None:
    """The emulated bus, in a child process: answers "writes SINCE" with the arrival times [s, monotonic] of the
    Goal Position SYNC_WRITEs logged since SINCE; "close" ends it."""
    from hand_controller.testing.dxl_emulator import EmulatedBus

    bus = EmulatedBus()
    conn.send(bus.port_name)
    try:
        while True:
            what, since = conn.recv()
            if what == "close":
                break
            conn.send([t for p, t in zip(list(bus.received), list(bus.received_at), strict=True)
                       if p.instruction == INST_SYNC_WRITE and p.params[:2] == GOAL_POSITION and t >= since])
    finally:
        bus.close()


class BusProcess:
    """:func:`_serve_bus` in a spawned process (this one runs rclpy's threads: no fork)."""

    def __init__(self) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve_bus, args=(child,), daemon=True)
        self._proc.start()
        if not self._conn.poll(60.0):
            raise RuntimeError("the emulated bus process did not start")
        self.port_name = self._conn.recv()

    def goal_writes_since(self, since: float) -> list[float]:
        self._conn.send(("writes", since))
        return self._conn.recv()

    def close(self) -> None:
        try:
            self._conn.send(("close", 0.0))
        except OSError:
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()


def log_stamps(pattern: re.Pattern, text: str) -> list[int]:
    """The system-clock stamps [ns] of the log lines ``pattern`` matches (rcutils' ``[sec.nsec]``)."""
    return [int(s) * 10**9 + int(ns.ljust(9, "0")[:9]) for s, ns in pattern.findall(text)]


def holds(text: str) -> list[int]:
    """The system-clock stamps [ns] of the driver's watchdog holds in its log."""
    return log_stamps(HOLD_RE, text)


def wait_for_log(proc, pattern: re.Pattern, seen: int, timeout: float, what: str) -> int:
    """The stamp [ns] of the (seen+1)-th line ``pattern`` matches in the node's log, once it is there."""
    deadline = time.monotonic() + timeout
    while True:
        stamps = log_stamps(pattern, proc.output())
        if len(stamps) > seen:
            return stamps[seen]
        if time.monotonic() > deadline or not proc.alive():
            raise RuntimeError(f"{what}:\n{proc.output()[-2000:]}")
        time.sleep(0.002)


def start_backend(name: str, args, launcher: Launcher, tmp: Path):
    """(process, node name, namespace, emulated bus or None) of one backend's driver."""
    bus = None
    ns = f"/wd_{name}"
    if name == "sim":  # sim_node's drivers: the same DriverInterface on pybullet's joints (its watchdog: 0.5 s)
        params = {"robot": "flexiv_leap", "scene": "tabletop", "camera_enabled": False}
        return launcher("sim_node", params=params, remap={"__ns": ns}), "sim", ns, None
    params = {"robot": "flexiv_leap", "watchdog_timeout_s": args.timeout, "controllers": "hand_controller"}
    if name == "fake":
        params.update(backend="fake", time_constant_s=0.05)
    else:
        from hand_controller.testing.dxl_emulator import LATENCY_TIMER_MS

        data = yaml.safe_load((repo_root() / "config" / "hands" / "leap_hand_dynamixel.yaml").read_text())
        data["latency_timer_ms"] = LATENCY_TIMER_MS  # the emulator's thread on a loaded machine
        (tmp / "hand.yaml").write_text(yaml.safe_dump(data))
        bus = BusProcess()
        params.update(backend="leap_dynamixel", port=bus.port_name, hand_config=str(tmp / "hand.yaml"))
    return launcher("driver_node", params=params, remap={"__ns": ns}), "driver", ns, bus


def run_backend(name: str, args, launcher: Launcher, ros: RosHarness, tmp: Path) -> dict:
    from std_srvs.srv import Trigger
    from trajectory_msgs.msg import JointTrajectory

    proc, node, ns, bus = start_backend(name, args, launcher, tmp)
    topic = f"{ns}/hand_controller/joint_trajectory"
    joints = hand_joints()
    out: dict = {"backend": name}
    try:
        ros.wait_for_node(node, timeout=60.0)
        pub = ros.publisher(JointTrajectory, topic)
        ros.wait_for_subscribers(topic, timeout=60.0)
        if name != "sim" and args.trials:
            out["watchdog"] = watchdog_trials(name, args, proc, pub, joints, bus)
        if args.estop_trials:
            estop = ros.client(Trigger, f"{ns}/{node}/estop")
            enable = ros.client(Trigger, f"{ns}/{node}/enable")
            if not (estop.wait_for_service(timeout_sec=60.0) and enable.wait_for_service(timeout_sec=60.0)):
                raise RuntimeError(f"{name}: no {ns}/{node}/estop or enable service")
            out["estop"] = estop_trials(name, args, proc, pub, joints, bus, estop, enable)
            ros.destroy(estop)
            ros.destroy(enable)
        ros.destroy(pub)
    finally:
        proc.stop()
        if bus is not None:
            bus.close()
    return out


def stream(pub, joints: list[str], trial: int, messages: int, period: float) -> tuple[int, float]:
    """Publish ``messages`` stream messages ``period`` apart; (system ns, monotonic s) of the last."""
    for k in range(messages):
        pub.publish(stream_message(joints, 0.02 * ((trial + k) % 5)))
        last = time.time_ns(), time.monotonic()
        if k + 1 < messages:
            time.sleep(period)
    return last


def last_goal_write(bus, since: float) -> float | None:
    """Seconds from ``since`` (monotonic) to the last Goal Position write on the bus after it, once quiet."""
    time.sleep(0.05)  # the hold's write, then silence on the bus's goal register
    writes = bus.goal_writes_since(since)
    return writes[-1] - since if writes else None


def watchdog_trials(name, args, proc, pub, joints, bus) -> dict:
    decision, on_bus = [], []
    for trial in range(args.trials):
        seen = len(holds(proc.output()))
        last_ns, last_mono = stream(pub, joints, trial, args.messages, 1.0 / args.rate)
        stamp = wait_for_log(proc, HOLD_RE, seen, args.timeout + 5.0, f"{name}: no watchdog hold in trial {trial}")
        decision.append((stamp - last_ns) / 1e9)
        if bus is not None and (t := last_goal_write(bus, last_mono)) is not None:
            on_bus.append(t)
        time.sleep(0.05)
    out = {"trials": len(decision), "decision": summary(decision, args.timeout)}
    if bus is not None:
        out["bus"] = summary(on_bus, args.timeout)
    return out


def estop_trials(name, args, proc, pub, joints, bus, estop, enable) -> dict:
    """Per trial: a stream runs (messages ``1/rate`` apart, shorter than the watchdog's timeout), ``~/estop`` is
    called right after a message, the stream stops; then ``~/enable``."""
    from std_srvs.srv import Trigger

    decision, answer, on_bus = [], [], []
    for trial in range(args.estop_trials):
        seen = len(log_stamps(ESTOP_RE, proc.output()))
        stream(pub, joints, trial, args.messages, 1.0 / args.rate)
        time.sleep(0.5 / args.rate)  # mid-stream: half a period after the last message
        t_ns, t_mono = time.time_ns(), time.monotonic()
        future = estop.call_async(Trigger.Request())
        while not future.done():
            if time.monotonic() - t_mono > 10.0:
                raise RuntimeError(f"{name}: ~/estop did not answer in trial {trial}")
            time.sleep(0.0005)
        answered = time.monotonic() - t_mono
        if not future.result().success:
            raise RuntimeError(f"{name}: ~/estop failed: {future.result().message}")
        stamp = wait_for_log(proc, ESTOP_RE, seen, 5.0, f"{name}: no e-stop log line in trial {trial}")
        decision.append((stamp - t_ns) / 1e9)
        answer.append(answered)
        if bus is not None and (t := last_goal_write(bus, t_mono)) is not None:
            on_bus.append(t)
        future = enable.call_async(Trigger.Request())
        deadline = time.monotonic() + 10.0
        while not future.done():
            if time.monotonic() > deadline:
                raise RuntimeError(f"{name}: ~/enable did not answer in trial {trial}")
            time.sleep(0.002)
        if not future.result().success:
            raise RuntimeError(f"{name}: ~/enable failed: {future.result().message}")
        time.sleep(0.05)
    out = {"trials": len(decision), "decision": summary(decision, 0.0), "answer": summary(answer, 0.0)}
    if bus is not None:
        out["bus"] = summary(on_bus, 0.0)
    return out


def summary(values: list[float], timeout: float) -> dict:
    a = np.asarray(values, dtype=float)
    if not len(a):
        return {"n": 0}
    return {"n": len(a), "p50_ms": round(float(np.percentile(a, 50)) * 1e3, 2),
            "p99_ms": round(float(np.percentile(a, 99)) * 1e3, 2), "max_ms": round(float(a.max()) * 1e3, 2),
            "excess_p99_ms": round((float(np.percentile(a, 99)) - timeout) * 1e3, 2)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=100, help="stream losses per backend (default 100)")
    parser.add_argument("--estop-trials", type=int, default=100, help="e-stops per backend (default 100; 0: none)")
    parser.add_argument("--timeout", type=float, default=0.05, help="the drivers' watchdog_timeout_s (default 0.05)")
    parser.add_argument("--rate", type=float, default=50.0, help="stream rate before each loss [Hz] (default 50)")
    parser.add_argument("--messages", type=int, default=5, help="messages streamed before each loss (default 5)")
    parser.add_argument("--backends", nargs="+", default=["fake", "leap_dynamixel", "sim"],
                        choices=["fake", "leap_dynamixel", "sim"])
    args = parser.parse_args()
    results = []
    with BenchSession("watchdog") as s:
        for name in args.backends:
            results.append(run_backend(name, args, s.launcher, s.ros, s.log_dir))
    print(f"watchdog_timeout_s {args.timeout:g} s; stream at {args.rate:g} Hz; watchdog: latency from the last "
          f"message (timeout included); e-stop: latency from the ~/estop call")
    print(f"{'backend':16s} {'what':8s} {'measure':9s} {'n':>4s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s}")
    for r in results:
        for what in ("watchdog", "estop"):
            for measure in ("decision", "answer", "bus"):
                s = r.get(what, {}).get(measure)
                if s and s.get("n"):
                    print(f"{r['backend']:16s} {what:8s} {measure:9s} {s['n']:4d} {s['p50_ms']:8.1f} "
                          f"{s['p99_ms']:8.1f} {s['max_ms']:8.1f}")
    print(json.dumps({"bench": "watchdog", "timeout_s": args.timeout, "rate_hz": args.rate, "results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

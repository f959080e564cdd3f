"""Command-stream loss → hold latency of the drivers' watchdog, over ``--trials`` stream losses per backend.

A streamed ``hand_controller/joint_trajectory`` (one long point, re-sent at ``--rate`` Hz as a teleop does) stops;
``driver_node``'s watchdog (``watchdog_timeout_s``, ``--timeout``) must then hold the hand where it is. Measured per
trial, from the moment the last message was published:

* ``decision``: until the driver logs "... holding position" (the hold is commanded in the same callback; rcutils'
  log stamp, the system clock, against this process's system clock) — every backend;
* ``bus``: until the hold's Goal Position write reaches the motors (``leap_dynamixel`` on the emulated Dynamixel
  bus of ``hand_controller.testing.dxl_emulator``, running in this process: the last SYNC_WRITE of Goal Position
  after the stream stopped, by this process's monotonic clock).

Backends: ``fake`` (mock joints, what sim_node's DriverInterface serves too) and ``leap_dynamixel`` (the LEAP
backend and dynamixel-sdk over the emulated bus on a pty). The latency includes the timeout itself; ``excess`` is
the latency less the timeout (transport, control-loop period, scheduling). Prints p50 / p99 / max per backend and
measure, and a JSON last line.

    python bench/watchdog.py --trials 100 --timeout 0.05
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


def holds(text: str) -> list[int]:
    """The system-clock stamps [ns] of the driver's watchdog holds in its log."""
    return [int(s) * 10**9 + int(ns.ljust(9, "0")[:9]) for s, ns in HOLD_RE.findall(text)]


def run_backend(name: str, args, launcher: Launcher, ros: RosHarness, tmp: Path) -> dict:
    bus = None
    params = {"robot": "flexiv_leap", "watchdog_timeout_s": args.timeout, "controllers": "hand_controller"}
    if name == "fake":
        params.update(backend="fake", time_constant_s=0.05)
    else:
        from hand_controller.testing.dxl_emulator import LATENCY_TIMER_MS, EmulatedBus

        data = yaml.safe_load((repo_root() / "config" / "hands" / "leap_hand_dynamixel.yaml").read_text())
        data["latency_timer_ms"] = LATENCY_TIMER_MS  # the emulator's thread on a loaded machine
        (tmp / "hand.yaml").write_text(yaml.safe_dump(data))
        bus = EmulatedBus()
        params.update(backend="leap_dynamixel", port=bus.port_name, hand_config=str(tmp / "hand.yaml"))
    ns = f"/wd_{name}"
    proc = launcher("driver_node", params=params, remap={"__ns": ns})
    from trajectory_msgs.msg import JointTrajectory

    topic = f"{ns}/hand_controller/joint_trajectory"
    joints = hand_joints()
    decision, on_bus = [], []
    try:
        ros.wait_for_node(f"{ns}/driver".rsplit("/", 1)[-1], timeout=60.0)
        pub = ros.publisher(JointTrajectory, topic)
        ros.wait_for_subscribers(topic, timeout=60.0)
        period = 1.0 / args.rate
        for trial in range(args.trials):
            seen = len(holds(proc.output()))
            for k in range(args.messages):
                pub.publish(stream_message(joints, 0.02 * ((trial + k) % 5)))
                last_ns, last_mono = time.time_ns(), time.monotonic()
                if k + 1 < args.messages:
                    time.sleep(period)
            deadline = time.monotonic() + args.timeout + 5.0
            while len(holds(proc.output())) <= seen:
                if time.monotonic() > deadline or not proc.alive():
                    raise RuntimeError(f"{name}: no watchdog hold in trial {trial}:\n{proc.output()[-2000:]}")
                time.sleep(0.002)
            decision.append((holds(proc.output())[seen] - last_ns) / 1e9)
            if bus is not None:
                time.sleep(0.05)  # the hold's write, then silence on the bus's goal register
                writes = [t for p, t in zip(list(bus.received), list(bus.received_at), strict=True)
                          if p.instruction == INST_SYNC_WRITE and p.params[:2] == GOAL_POSITION and t >= last_mono]
                if writes:
                    on_bus.append(writes[-1] - last_mono)
            time.sleep(0.05)
        ros.destroy(pub)
    finally:
        proc.stop()
        if bus is not None:
            bus.close()
    out = {"backend": name, "trials": len(decision), "decision": summary(decision, args.timeout)}
    if bus is not None:
        out["bus"] = summary(on_bus, args.timeout)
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
    parser.add_argument("--timeout", type=float, default=0.05, help="the drivers' watchdog_timeout_s (default 0.05)")
    parser.add_argument("--rate", type=float, default=50.0, help="stream rate before each loss [Hz] (default 50)")
    parser.add_argument("--messages", type=int, default=5, help="messages streamed before each loss (default 5)")
    parser.add_argument("--backends", nargs="+", default=["fake", "leap_dynamixel"], choices=["fake", "leap_dynamixel"])
    args = parser.parse_args()
    results = []
    with BenchSession("watchdog") as s:
        for name in args.backends:
            results.append(run_backend(name, args, s.launcher, s.ros, s.log_dir))
    print(f"watchdog_timeout_s {args.timeout:g} s; stream at {args.rate:g} Hz; latency from the last message")
    print(f"{'backend':16s} {'measure':9s} {'n':>4s} {'p50 ms':>8s} {'p99 ms':>8s} {'max ms':>8s} {'p99-timeout':>12s}")
    for r in results:
        for measure in ("decision", "bus"):
            s = r.get(measure)
            if s and s.get("n"):
                print(f"{r['backend']:16s} {measure:9s} {s['n']:4d} {s['p50_ms']:8.1f} {s['p99_ms']:8.1f} "
                      f"{s['max_ms']:8.1f} {s['excess_p99_ms']:12.1f}")
    print(json.dumps({"bench": "watchdog", "timeout_s": args.timeout, "rate_hz": args.rate, "results": results}))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

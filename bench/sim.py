#!/usr/bin/env python3
"""sim_node rates: RGB-D frames and joint states received by a second process, per camera renderer.

For each (robot, scene, resolution, segmentation subscriber or not) it starts ``sim_node`` once per
renderer (``renderer:=tiny``, ``renderer:=opengl``) and visual-mesh budget (``render_mesh_budget``: 0 = the full
meshes, and the default decimation) on a private ROS domain, waits until its topics match, then counts for
``--seconds`` what arrives: colour and depth images (sensor-data QoS), ``joint_states`` and, with
``--segmentation on``, ``camera/segmentation`` (subscribed, so ``publish_segmentation:=auto`` renders it).
While it counts, a trajectory goal runs on the arm so the rates are those of a working cell, not an idle one.
The renderer each node reports (its ``renderer`` parameter) is checked.

    python bench/sim.py [--seconds 8] [--robots flexiv_leap movo] [--scenes kitchen tabletop]
                        [--resolutions 640x480 320x240] [--renderers tiny opengl] [--budgets 0 2000]
                        [--segmentation off on]

Prints one line per (robot, scene, resolution, segmentation) with the configurations side by side, the ratio of
OpenGL's RGB-D rate to TinyRenderer's at the same budget, and ``default/tiny-full``: sim_node's defaults (OpenGL,
the default budget) against TinyRenderer on the full meshes (the camera before issue 18); one JSON line last.
Each configuration's CPU time per frame (the render worker's, from /proc) comes with it: on a machine shared with
other work the rates follow the load, the CPU cost per frame much less.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import threading
import time

import numpy as np


def cpu_seconds(pid: int) -> dict[int, float]:
    """CPU time (user + system, s) of a process and each of its descendants, from /proc (Linux)."""
    ticks = os.sysconf("SC_CLK_TCK")
    out, todo = {}, [pid]
    while todo:
        p = todo.pop()
        try:
            fields = open(f"/proc/{p}/stat").read().rsplit(")", 1)[1].split()  # noqa: SIM115
            out[p] = (int(fields[11]) + int(fields[12])) / ticks
            for task in os.listdir(f"/proc/{p}/task"):
                todo += [int(c) for c in open(f"/proc/{p}/task/{task}/children").read().split()]  # noqa: SIM115
        except (OSError, ValueError, IndexError):
            continue
    return out


def measure(robot: str, scene: str, width: int, height: int, renderer: str, budget: int, segmentation: bool,
            seconds: float, env: dict) -> dict:
    import rclpy
    from control_msgs.action import FollowJointTrajectory
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter_client import AsyncParameterClient
    from sensor_msgs.msg import Image, JointState
    from trajectory_msgs.msg import JointTrajectoryPoint

    from contact_common.qos import SENSOR_DATA
    from contact_description import load_robot

    cmd = [
        "sim_node",
        "--ros-args",
        "-p",
        f"robot:={robot}",
        "-p",
        f"scene:={scene}",
        "-p",
        f"camera_width:={width}",
        "-p",
        f"camera_height:={height}",
        "-p",
        "camera_rate_hz:=30.0",
        "-p",
        f"renderer:={renderer}",
        "-p",
        f"render_mesh_budget:={budget}",
    ]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("sim_bench", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    stamps: dict[str, list[float]] = {"color": [], "depth": [], "segmentation": [], "joint_states": []}
    # Images are only counted: taken serialized (raw), so that deserialising megabytes per frame does not
    # keep this process's executor from the joint states.
    images = [("color", "camera/color/image_raw"), ("depth", "camera/aligned_depth_to_color/image_raw")]
    for key, topic in images + ([("segmentation", "camera/segmentation")] if segmentation else []):
        node.create_subscription(
            Image, topic, lambda m, key=key: stamps[key].append(time.monotonic()), SENSOR_DATA, raw=True
        )
    node.create_subscription(JointState, "joint_states", lambda m: stamps["joint_states"].append(time.monotonic()), 10)
    description = load_robot(robot)
    arm = next(iter(description.groups))
    client = ActionClient(node, FollowJointTrajectory, f"{arm}/follow_joint_trajectory")
    try:
        t0 = time.monotonic()
        while not (stamps["color"] and stamps["joint_states"]) or not client.server_is_ready():
            if time.monotonic() - t0 > 120 or proc.poll() is not None:
                raise RuntimeError(f"sim_node ({robot}, {width}x{height}) did not come up")
            time.sleep(0.05)
        startup_s = time.monotonic() - t0
        params = AsyncParameterClient(node, "sim")
        if not params.wait_for_services(timeout_sec=30.0):
            raise RuntimeError("sim_node's parameter services did not come up")
        reply = params.get_parameters(["renderer"])
        deadline = time.monotonic() + 30.0
        while not reply.done() and time.monotonic() < deadline:
            time.sleep(0.05)
        running = reply.result().values[0].string_value if reply.done() else "?"
        if running != renderer:
            raise RuntimeError(f"sim_node asked for renderer {renderer} runs {running!r}")
        joints = list(description.groups[arm])
        goal = FollowJointTrajectory.Goal()
        goal.trajectory.joint_names = joints
        lim = description.limits
        for i, frac in enumerate((0.1, -0.1, 0.0)):
            point = JointTrajectoryPoint()
            point.positions = [float(np.clip(frac, lim[j].lower, lim[j].upper)) for j in joints]
            point.time_from_start.sec = 2 * (i + 1)
            goal.trajectory.points.append(point)
        client.send_goal_async(goal)
        for v in stamps.values():
            v.clear()
        cpu0 = cpu_seconds(proc.pid)
        start = time.monotonic()
        time.sleep(seconds)
        rates = {k: sum(1 for t in v if t >= start) / seconds for k, v in stamps.items()}
        cpu1 = cpu_seconds(proc.pid)
        used = {p: cpu1[p] - cpu0.get(p, 0.0) for p in cpu1}
        node_cpu = used.pop(proc.pid, 0.0)
        frames = max(rates["color"] * seconds, 1.0)
    finally:
        executor.shutdown(timeout_sec=2.0)
        spin.join(timeout=5)
        node.destroy_node()
        rclpy.shutdown(context=context)
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
    return {
        "robot": robot,
        "scene": scene,
        "resolution": f"{width}x{height}",
        "renderer": renderer,
        "render_mesh_budget": budget,
        "segmentation_subscribed": segmentation,
        "color_hz": rates["color"],
        "depth_hz": rates["depth"],
        "segmentation_hz": rates["segmentation"],
        "joint_states_hz": rates["joint_states"],
        "node_cpu_percent": 100.0 * node_cpu / seconds,
        "render_cpu_ms_per_frame": 1e3 * sum(used.values()) / frames,  # the render worker (the node's children)
        "startup_s": startup_s,
    }


def rgbd_hz(row: dict) -> float:
    return min(row["color_hz"], row["depth_hz"])


def main() -> int:
    from sim_bridge.core.render_meshes import DEFAULT_BUDGET

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--robots", nargs="+", default=["flexiv_leap", "movo"])
    parser.add_argument("--scenes", nargs="+", default=["kitchen", "tabletop"])
    parser.add_argument("--resolutions", nargs="+", default=["640x480", "320x240"])
    parser.add_argument("--renderers", nargs="+", default=["tiny", "opengl"], choices=["tiny", "opengl"])
    parser.add_argument("--budgets", nargs="+", type=int, default=[0, DEFAULT_BUDGET],
                        help="render_mesh_budget values (0 = full meshes)")
    parser.add_argument("--segmentation", nargs="+", default=["off", "on"], choices=["off", "on"],
                        help="without / with a camera/segmentation subscriber")
    args = parser.parse_args()

    from contact_common.testing import claim_domain_id, isolated_env

    domain, lock = claim_domain_id()
    env = isolated_env(domain)
    os.environ.update(
        {
            k: env[k]
            for k in (
                "ROS_DOMAIN_ID",
                "ROS_AUTOMATIC_DISCOVERY_RANGE",
                "FASTRTPS_DEFAULT_PROFILES_FILE",
                "FASTDDS_DEFAULT_PROFILES_FILE",
            )
        }
    )
    rows, pairs = [], []
    for robot in args.robots:
        for scene in args.scenes:
            for res in args.resolutions:
                w, h = (int(v) for v in res.split("x"))
                for seg in args.segmentation:
                    by = {(r, b): measure(robot, scene, w, h, r, b, seg == "on", args.seconds, env)
                          for b in args.budgets for r in args.renderers}
                    rows.extend(by.values())
                    cells = "  ".join(
                        f"{r}/{'full' if b == 0 else b} {rgbd_hz(row):5.1f} Hz"
                        f" (joints {row['joint_states_hz']:5.1f} Hz,"
                        f" render CPU {row['render_cpu_ms_per_frame']:4.0f} ms/frame)"
                        for (r, b), row in by.items()
                    )
                    pair = {"robot": robot, "scene": scene, "resolution": res, "segmentation": seg}
                    for b in args.budgets:
                        if ("tiny", b) in by and ("opengl", b) in by and rgbd_hz(by["tiny", b]) > 0:
                            pair[f"ratio_budget_{b}"] = rgbd_hz(by["opengl", b]) / rgbd_hz(by["tiny", b])
                            cells += f"  ratio@{'full' if b == 0 else b} {pair[f'ratio_budget_{b}']:.2f}x"
                    if ("tiny", 0) in by and ("opengl", DEFAULT_BUDGET) in by and rgbd_hz(by["tiny", 0]) > 0:
                        default, before = by["opengl", DEFAULT_BUDGET], by["tiny", 0]
                        pair["ratio_default_vs_tiny_full"] = rgbd_hz(default) / rgbd_hz(before)
                        cells += f"  default/tiny-full {pair['ratio_default_vs_tiny_full']:.2f}x"
                    pairs.append(pair)
                    print(f"{robot:<12} {scene:<8} {res:>7} seg {seg:<3} RGB-D: {cells}", flush=True)
    lock.close()
    load = os.getloadavg()[0]
    print(f"load average (1 min) at the end: {load:.1f} on {os.cpu_count()} cores", flush=True)
    print(
        json.dumps(
            {"bench": "sim", "cpu_cores": os.cpu_count(), "load_avg_1min": load, "results": rows, "ratios": pairs}
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())

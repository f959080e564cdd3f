"""The perception → planner → contact path under load: the camera streams at its full rate while clients call it.

``sim_node`` (the kitchen, its RGB-D camera at ``--width`` x ``--height`` and ``--camera-rate``), ``segmentation_node``
(ground-truth detector; standing prompts the cup, plate, toaster and milk), ``object_planner_node`` and
``heatmap_node`` run as processes on an isolated domain. After ``--warmup`` s of the camera alone, ``--clients``
threads each run ``--rounds`` rounds of the task runner's stages through ``contact_planner.graph_client.GraphClient``
(one client each, all at once): ``segment_objects`` → the perceived cup's ``plan_object_trajectory`` (a 10 cm lift
and 5 cm sideways, the other objects as obstacles) → ``predict_contacts`` for that motion. Every request is waited
for up to ``--timeout`` s: one not answered by then is *lost* (a slow answer is not: it shows in the answer times).
Measured: per service, requests, answers by code, lost, answer time p50 / p99 / max (queueing behind the other
clients included: each node serves one request at a time); the camera's frame rate as received here, alone and
under load.

    python bench/load.py --clients 4 --rounds 10

Prints a table, then a JSON last line; exits 1 when a request was lost.
"""

from __future__ import annotations

import argparse
import json
import threading
import time
from collections import Counter, defaultdict
from types import SimpleNamespace

import numpy as np

from contact_common.testing import BenchSession
from contact_common.testing.fuzz import segmentation_ready

SERVICES = ("segment_objects", "plan_object_trajectory", "predict_contacts")


class Camera:
    """Counts the colour frames received (sensor-data QoS, as the camera publishes)."""

    def __init__(self, ros) -> None:
        from sensor_msgs.msg import Image

        from contact_common.qos import SENSOR_DATA

        self.stamps: list[float] = []
        self._lock = threading.Lock()
        self._sub = ros.on_executor(lambda: ros.node.create_subscription(
            Image, "/camera/color/image_raw", self._on_frame, SENSOR_DATA))

    def _on_frame(self, _msg) -> None:
        with self._lock:
            self.stamps.append(time.monotonic())

    def rate(self, t0: float, t1: float) -> float:
        with self._lock:
            n = sum(1 for t in self.stamps if t0 <= t < t1)
        return n / max(t1 - t0, 1e-9)


def lift_subtask(obj) -> SimpleNamespace:
    """The sub-task a decomposer would give for "lift the cup a bit": one waypoint 10 cm up, 5 cm along y."""
    from geometry_msgs.msg import Pose, PoseArray

    goal = Pose()
    goal.position.x, goal.position.y, goal.position.z = (obj.pose.position.x, obj.pose.position.y + 0.05,
                                                         obj.pose.position.z + 0.10)
    goal.orientation = obj.pose.orientation
    waypoints = PoseArray(header=obj.header, poses=[goal])
    return SimpleNamespace(instruction=f"lift the {obj.label}", object_id=obj.id, object_label=obj.label, part="",
                           object_type="rigid", waypoints=waypoints, end_action="hold")


def client_loop(k: int, client, args, record) -> None:
    from contact_planner.core.runner import StageFailure

    def timed(service: str, fn, *fn_args):
        t = time.monotonic()
        try:
            out = fn(*fn_args)
        except TimeoutError:
            record(service, "LOST", time.monotonic() - t)
            return None
        except StageFailure as exc:
            record(service, exc.code, time.monotonic() - t, exc.message)
            return None
        record(service, "SUCCESS", time.monotonic() - t)
        return out

    for _ in range(args.rounds):
        objects = timed("segment_objects", client.segment, "", args.timeout)
        if objects is None:
            continue
        cups = [o for o in objects.objects if o.label == args.prompt]
        if not cups:
            record("segment_objects", f"no {args.prompt} perceived", 0.0)
            continue
        subtask = lift_subtask(cups[0])
        plan = timed("plan_object_trajectory", client.plan, subtask, objects, args.timeout)
        if plan is None:
            continue
        timed("predict_contacts", client.predict, subtask, objects, plan, args.timeout)


def summary(values: list[float]) -> dict:
    a = np.asarray(values, dtype=float)
    if not len(a):
        return {"n": 0}
    return {"n": len(a), "p50_s": round(float(np.percentile(a, 50)), 3), "p99_s": round(float(np.percentile(a, 99)), 3),
            "max_s": round(float(a.max()), 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--clients", type=int, default=4, help="concurrent clients (default 4)")
    parser.add_argument("--rounds", type=int, default=10, help="segment → plan → predict rounds per client")
    parser.add_argument("--timeout", type=float, default=120.0, help="a request unanswered this long is lost [s]")
    parser.add_argument("--width", type=int, default=640, help="camera width [px] (default 640)")
    parser.add_argument("--height", type=int, default=480, help="camera height [px] (default 480)")
    parser.add_argument("--camera-rate", type=float, default=10.0, help="sim_node camera_rate_hz (default 10)")
    parser.add_argument("--warmup", type=float, default=5.0, help="camera alone before the clients start [s]")
    parser.add_argument("--prompt", default="cup", help="the object each round plans for (default cup)")
    args = parser.parse_args()

    from contact_planner.graph_client import GraphClient, GraphClientConfig

    times: dict[str, list[float]] = defaultdict(list)
    codes: dict[str, Counter] = defaultdict(Counter)
    lock = threading.Lock()

    messages: dict[str, str] = {}

    def record(service: str, code: str, seconds: float, message: str = "") -> None:
        with lock:
            codes[service][code] += 1
            if message:
                messages.setdefault(f"{service} {code}", message)
            if code != "LOST":
                times[service].append(seconds)

    with BenchSession("load") as s:
        s.launcher("sim_node", params={"scene": "kitchen", "camera_width": args.width, "camera_height": args.height,
                                       "camera_rate_hz": args.camera_rate})
        s.ros.wait_for_node("sim", timeout=120.0)
        prompts = [args.prompt, *(o for o in ("plate", "toaster", "milk") if o != args.prompt)]  # the rest: obstacles
        s.launcher("segmentation_node", params={"detector": "ground_truth", "prompts": prompts})
        s.launcher("object_planner_node", params={"seed": 3})
        s.launcher("heatmap_node", params={"threads": 1, "num_samples": 2})
        for name in ("segmentation", "object_planner", "heatmap"):
            s.ros.wait_for_node(name, timeout=120.0)
        segmentation_ready(s.ros, timeout_s=120.0)
        camera = Camera(s.ros)
        config = GraphClientConfig(num_samples=2)
        clients = [s.ros.on_executor(lambda: GraphClient(s.ros.node, config)) for _ in range(args.clients)]
        time.sleep(args.warmup)
        t_load = time.monotonic()
        threads = [threading.Thread(target=client_loop, args=(k, c, args, record), daemon=True)
                   for k, c in enumerate(clients)]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        t_end = time.monotonic()
        alone, loaded = camera.rate(t_load - args.warmup, t_load), camera.rate(t_load, t_end)

    rows = {svc: {"requests": sum(c for k, c in codes[svc].items() if not k.startswith("no ")),
                  "codes": dict(codes[svc]), "lost": codes[svc]["LOST"], "answer": summary(times[svc])}
            for svc in SERVICES}
    lost = sum(r["lost"] for r in rows.values())
    print(f"{args.clients} clients x {args.rounds} rounds in {t_end - t_load:.1f} s; camera {args.width}x{args.height} "
          f"at camera_rate_hz {args.camera_rate:g}: {alone:.1f} Hz received alone, {loaded:.1f} Hz under load")
    print(f"{'service':24s} {'requests':>8s} {'lost':>5s} {'p50 s':>7s} {'p99 s':>7s} {'max s':>7s}  codes")
    for svc, r in rows.items():
        a = r["answer"]
        shown = f"{a['p50_s']:7.2f} {a['p99_s']:7.2f} {a['max_s']:7.2f}" if a["n"] else f"{'-':>7s} " * 3
        print(f"{svc:24s} {r['requests']:8d} {r['lost']:5d} {shown}  {r['codes']}")
    for what, message in messages.items():
        print(f"first {what}: {message[:300]}")
    print(json.dumps({"bench": "load", "clients": args.clients, "rounds": args.rounds,
                      "camera": {"width": args.width, "height": args.height, "rate_hz": args.camera_rate,
                                 "received_alone_hz": round(alone, 2), "received_under_load_hz": round(loaded, 2)},
                      "seconds": round(t_end - t_load, 1), "lost": lost, "services": rows}))
    return 0 if lost == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())

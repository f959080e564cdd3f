"""Instructions carried out end to end in the simulated cell: success, time to first motion, per-stage times.

For every seed: the task graph (``config/graphs/task.yaml``) is brought up with the simulator at that seed, and each
instruction runs twice through the ``execute_task`` action — once on the cold graph (first requests: models load,
kernels compile), then, after ``/sim/reset_scene`` put the scene back, on the warm graph. The warm run's figures
are a deployment's (a graph that has been up); the cold one's are a first ``contact_task``'s. Each run writes its
report as ``contact_task`` does (``--runs-dir``). Prints a line per run and a JSON last line: per instruction the
success rate over seeds (warm and cold), the median time to first motion (the first driver command after the goal
was sent) and median stage times, and the failures by stage.

    python bench/e2e.py ["pick up the milk box" ...] [--seeds 0 1 ...] [--robot flexiv_leap] [--scene kitchen]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from collections import Counter, defaultdict
from pathlib import Path

from contact_planner.task_cli import Graph, graph_command, run_goal

DEFAULT_TASKS = ("pick up the milk box", "put the cup in the microwave")


def reset_scene(scene: str, seed: int, timeout_s: float = 60.0) -> str:
    """``/sim/reset_scene`` to ``scene`` at ``seed``; '' when done, else why not."""
    import rclpy

    from contact_interfaces.srv import ResetScene

    rclpy.init()
    node = rclpy.create_node("bench_e2e_reset")
    try:
        client = node.create_client(ResetScene, "/sim/reset_scene")
        if not client.wait_for_service(timeout_sec=timeout_s):
            return "/sim/reset_scene is not available"
        future = client.call_async(ResetScene.Request(scene=scene, seed=seed))
        rclpy.spin_until_future_complete(node, future, timeout_sec=timeout_s)
        if not future.done():
            return f"/sim/reset_scene did not answer within {timeout_s:g} s"
        return "" if future.result().success else future.result().message
    finally:
        node.destroy_node()
        rclpy.shutdown()


def first_motion(run_dir: str) -> float | None:
    try:
        return json.loads((Path(run_dir) / "summary.json").read_text()).get("first_motion_s")
    except (OSError, ValueError):
        return None


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("tasks", nargs="*", default=list(DEFAULT_TASKS))
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    p.add_argument("--robot", default="flexiv_leap")
    p.add_argument("--scene", default="kitchen")
    p.add_argument("--backend", default="rules")
    p.add_argument("--runs-dir", default="runs/bench_e2e")
    p.add_argument("--timeout", type=float, default=300.0, help="per run [s] (the first includes bring-up)")
    args = p.parse_args(argv)
    graph_file = Path(__file__).resolve().parents[1] / "config" / "graphs" / "task.yaml"
    runs: list[dict] = []
    for seed in args.seeds:
        ns = argparse.Namespace(robot=args.robot, scene=args.scene, seed=seed, backend=args.backend,
                                runs_dir=args.runs_dir, dry_run=False, timeout=args.timeout)
        graph = Graph(graph_command(graph_file, ns), Path(args.runs_dir) / f"graph_seed{seed}.log")
        try:
            for warm in (False, True):
                for task in args.tasks:
                    if warm or task != args.tasks[0]:
                        why = reset_scene(args.scene, seed)
                        if why:
                            print(f"seed {seed}: {why}", file=sys.stderr)
                            break
                    ns.instruction = task
                    t0 = time.monotonic()
                    code, out = run_goal(ns, time.monotonic() + args.timeout, graph)
                    run = {"task": task, "seed": seed, "warm": warm, "success": bool(out.get("success")),
                           "failed_stage": out.get("failed_stage", ""), "error_code": out.get("error_code", ""),
                           "message": out.get("message", ""), "stages": out.get("stages", {}),
                           "first_motion_s": first_motion(out.get("run_dir", "")),
                           "wall_s": round(time.monotonic() - t0, 2)}
                    runs.append(run)
                    print(f"seed {seed} {'warm' if warm else 'cold'} {task!r}: "
                          f"{'ok' if run['success'] else 'FAILED ' + run['message'][:160]} "
                          f"(first motion {run['first_motion_s']}, {run['wall_s']} s)", flush=True)
                    if code == 3:
                        print(graph.tail(), file=sys.stderr)
        finally:
            graph.stop()
    print(json.dumps(summarise(runs, args.seeds)))
    return 0


def summarise(runs: list[dict], seeds: list[int]) -> dict:
    out: dict = {"seeds": seeds, "tasks": {}}
    for task in dict.fromkeys(r["task"] for r in runs):
        entry = {}
        for warm in (False, True):
            mine = [r for r in runs if r["task"] == task and r["warm"] == warm]
            stage_times = defaultdict(list)
            for r in mine:
                for stage, s in r["stages"].items():
                    stage_times[stage.split(" ")[0]].append(s)
            motions = [r["first_motion_s"] for r in mine if r["first_motion_s"] is not None]
            entry["warm" if warm else "cold"] = {
                "runs": len(mine),
                "success_rate": round(sum(r["success"] for r in mine) / len(mine), 3) if mine else None,
                "failed_at": dict(Counter(r["failed_stage"].split(" ")[0] for r in mine if not r["success"])),
                "first_motion_s_median": round(statistics.median(motions), 3) if motions else None,
                "stage_s_median": {k: round(statistics.median(v), 3) for k, v in stage_times.items()},
            }
        out["tasks"][task] = entry
    return out


if __name__ == "__main__":
    raise SystemExit(main())

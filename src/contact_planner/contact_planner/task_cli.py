"""``contact_task``: run one instruction on the robot cell and say how it went.

    contact_task "put the cup in the microwave" [--robot flexiv_leap|flexiv_allegro|movo] [--scene kitchen]
                 [--backend rules|llm] [--seed N] [--dry-run] [--attach] [--timeout S]

Without ``--attach`` it brings the whole graph up first (``contact_launch config/graphs/task.yaml``: the simulated
cell, perception, decomposer, planner, contact network, grasp refinement and execution, the task runner), runs
the task through the ``execute_task`` action, and shuts the graph down again; with ``--attach`` it sends the goal
to a graph that is already running (a real cell, or one started by hand). Progress is shown per stage; at the end
it prints the outcome, the stage times and where the run's report is, then one JSON line. Exit 0 on success,
1 when the task failed, 2 for bad arguments, 3 when the graph or the action did not come up.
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
from collections.abc import Sequence
from pathlib import Path

ROBOTS = ("flexiv_leap", "flexiv_allegro", "movo")


def graph_command(graph: Path, args: argparse.Namespace) -> list[str]:
    """The ``contact_launch`` command line that brings the task graph up for these arguments."""
    overrides = {"sim.robot": args.robot, "sim.scene": args.scene, "sim.seed": args.seed,
                 "task_decomposer.backend": args.backend, "task_runner.robot": args.robot,
                 "grasp_executor.robot": args.robot,
                 "task_runner.runs_dir": str(Path(args.runs_dir).resolve())}
    cmd = [sys.executable, "-m", "contact_common.bringup", str(graph)]
    for key, value in overrides.items():
        cmd += ["-p", f"{key}:={value}"]
    return cmd


def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    root = Path(os.environ.get("CONTACT_ROOT", Path.cwd()))
    p = argparse.ArgumentParser(prog="contact_task", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("instruction", help='e.g. "put the cup in the microwave"')
    p.add_argument("--robot", default="flexiv_leap", choices=ROBOTS)
    p.add_argument("--scene", default="kitchen", help="sim scene (config/scenes/<name>.yaml)")
    p.add_argument("--backend", default="rules", choices=("rules", "llm"))
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--dry-run", action="store_true", help="plan every stage, move nothing")
    p.add_argument("--attach", action="store_true", help="use the graph that is running (do not start one)")
    p.add_argument("--graph", type=Path, default=root / "config" / "graphs" / "task.yaml")
    p.add_argument("--runs-dir", default="runs", help="where the run folder is written")
    p.add_argument("--timeout", type=float, default=600.0, help="the whole task [s], bring-up included")
    p.add_argument("--log", type=Path, default=None, help="write the graph's output here (default: runs dir)")
    args = p.parse_args(argv)
    if args.timeout <= 0:
        p.error("--timeout must be > 0")
    if not args.attach and not args.graph.is_file():
        p.error(f"graph file {args.graph} does not exist")
    return args


class Graph:
    """The task graph as a ``contact_launch`` process group (stopped with SIGINT, as the launcher expects)."""

    def __init__(self, cmd: list[str], log_path: Path):
        log_path.parent.mkdir(parents=True, exist_ok=True)
        self.log_path, self._log = log_path, open(log_path, "w")  # noqa: SIM115 - closed in stop()
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, start_new_session=True)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self, timeout_s: float = 30.0) -> int:
        if self.alive():
            os.killpg(self.proc.pid, signal.SIGINT)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def tail(self, lines: int = 15) -> str:
        return "\n".join(self.log_path.read_text(errors="replace").splitlines()[-lines:])


def run_goal(args: argparse.Namespace, deadline: float, graph: Graph | None) -> tuple[int, dict]:
    import rclpy
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor
    from rich.progress import Progress

    from contact_common.errors import code_name
    from contact_interfaces.action import ExecuteTask

    rclpy.init()
    node = rclpy.create_node(f"contact_task_{os.getpid()}")
    # An executor of this call's own, shut down and joined at the end: bench/e2e.py calls this again and again in
    # one process, and with rclpy's global executor (shared with the previous call's spin thread, which may not
    # have ended yet) one such goal ran in the runner while its answer never reached this side.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        client = ActionClient(node, ExecuteTask, "execute_task")
        while not client.wait_for_server(timeout_sec=0.5):
            if time.monotonic() > deadline or (graph is not None and not graph.alive()):
                why = "the graph stopped" if graph is not None and not graph.alive() else "timed out"
                return 3, {"success": False, "message": f"execute_task is not available ({why})"}
        goal = ExecuteTask.Goal(instruction=args.instruction, robot=args.robot, backend=args.backend,
                                seed=args.seed, dry_run=args.dry_run)
        with Progress(transient=False) as bar:
            task = bar.add_task("start", total=1.0)

            def feedback(msg) -> None:
                bar.update(task, completed=msg.feedback.progress, description=msg.feedback.stage)

            handle = _wait(client.send_goal_async(goal, feedback_callback=feedback), deadline)
            if handle is None:
                return 3, {"success": False, "message": "execute_task did not answer the goal within the timeout"}
            if not handle.accepted:
                return 3, {"success": False, "message": "execute_task refused the goal (is another task running?)"}
            result = _wait(handle.get_result_async(), deadline)
            if result is None:
                handle.cancel_goal_async()
                return 1, {"success": False, "message": f"the task did not end within {args.timeout:g} s"}
            bar.update(task, completed=1.0, description="done")
        r = result.result
        out = {"success": r.success, "error_code": code_name(r.error_code), "message": r.message,
               "failed_stage": r.failed_stage, "run_dir": r.run_dir,
               "stages": dict(zip(r.stages, (round(t, 3) for t in r.stage_times)))}
        return (0 if r.success else 1), out
    finally:
        executor.shutdown()
        spin.join(timeout=5.0)
        node.destroy_node()
        rclpy.shutdown()


def _wait(future, deadline: float):
    while not future.done():
        if time.monotonic() > deadline:
            return None
        time.sleep(0.05)
    return future.result()


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    deadline = time.monotonic() + args.timeout
    graph = None
    if not args.attach:
        log = args.log or Path(args.runs_dir) / "graph.log"
        graph = Graph(graph_command(args.graph, args), log)
        print(f"contact_task: bringing up {args.graph.name} (robot {args.robot}, scene {args.scene}); log: {log}")
    try:
        code, out = run_goal(args, deadline, graph)
    except KeyboardInterrupt:
        code, out = 1, {"success": False, "message": "interrupted"}
    finally:
        if graph is not None:
            graph.stop()
    if code == 3 and graph is not None:
        print(graph.tail(), file=sys.stderr)
    print(("task succeeded: " if out.get("success") else "task failed: ") + out.get("message", ""))
    for stage, seconds in out.get("stages", {}).items():
        print(f"  {stage:<14} {seconds:8.3f} s")
    if out.get("run_dir"):
        print(f"report: {Path(out['run_dir']) / 'report.html'}")
    print(json.dumps(out))
    return code


if __name__ == "__main__":
    raise SystemExit(main())

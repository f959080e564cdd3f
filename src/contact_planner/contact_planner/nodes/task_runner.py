"""task_runner_node: the ``execute_task`` action — an instruction run end to end through the graph's services.

Each goal: segment → decompose → per sub-task plan → predict contacts → refine the grasp → execute → check
(``contact_planner.core.runner`` orders and times the stages; ``contact_planner.graph_client`` calls the nodes).
Feedback names the running stage. Every run writes ``<runs_dir>/<UTC time>/``: ``summary.json``, ``report.html``
and, with ``record_bag``, an MCAP bag of ``record_topics`` (``contact_bag record``, started before the first stage
and stopped after the last).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import replace
from pathlib import Path

from rclpy.action import ActionServer, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from contact_common.errors import error_code
from contact_common.node import declare_parameters, main_for, read_parameters
from contact_interfaces.action import ExecuteTask
from contact_planner.core.report import write_run
from contact_planner.core.runner import StageBudgets, TaskRunner
from contact_planner.graph_client import GraphClient, GraphClientConfig
from contact_planner.nodes.task_runner_interface import INTERFACE
from contact_planner.run_requests import save_requests


class TaskRunnerNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        self.params = read_parameters(self, INTERFACE)
        self.budgets = StageBudgets(**{s: self.params[f"budget_{s}_s"] for s in StageBudgets.__dataclass_fields__})
        self._busy = threading.Lock()
        self._clients_by_robot: dict[str, GraphClient] = {}
        self._client(self.params["robot"], self.params["seed"])  # the clients exist from the start (discoverable)
        self._server = ActionServer(self, ExecuteTask, INTERFACE.actions[0].name, self._execute,
                                    goal_callback=self._accept, callback_group=ReentrantCallbackGroup())

    def _accept(self, _goal) -> GoalResponse:
        return GoalResponse.REJECT if self._busy.locked() else GoalResponse.ACCEPT  # one task at a time

    def _client(self, robot: str, seed: int) -> GraphClient:
        if robot not in self._clients_by_robot:
            self._clients_by_robot[robot] = GraphClient(self, GraphClientConfig(
                robot=robot, sim_namespace=self.params["sim_namespace"]))
        client = self._clients_by_robot[robot]
        client.config = replace(client.config, seed=seed)
        return client

    def _execute(self, handle):
        goal, result = handle.request, ExecuteTask.Result()
        robot = goal.robot or self.params["robot"]
        seed = goal.seed if goal.seed >= 0 else self.params["seed"]
        with self._busy:
            run_dir = Path(self.params["runs_dir"]) / time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
            run_dir.mkdir(parents=True, exist_ok=True)
            recorder = self._record(run_dir)

            def progress(stage: str, index: int, fraction: float) -> None:
                handle.publish_feedback(ExecuteTask.Feedback(stage=stage, subtask_index=max(index, 0),
                                                             progress=float(fraction)))

            try:
                client = self._client(robot, seed)
                client.remember_start()
                runner = TaskRunner(client, self.budgets, progress)
                report = runner.run(goal.instruction, robot, goal.backend or "rules", seed, goal.dry_run)
            except ValueError as exc:  # an unknown robot
                result.success, result.error_code = False, error_code("INVALID_INPUT")
                result.message, result.run_dir = f"{type(exc).__name__}: {exc}", str(run_dir)
                handle.abort()
                return result
            finally:
                self._stop(recorder)
            write_run(run_dir, report.to_dict(), report.views)
            save_requests(run_dir / "requests", client.calls)
        result.success, result.message, result.run_dir = report.success, report.message, str(run_dir)
        result.error_code = error_code(report.error_code)
        result.failed_stage, result.subtasks = report.failed_stage, list(report.raw_subtasks)
        result.stages = [r.label for r in report.stages]
        result.stage_times = [float(r.duration_s) for r in report.stages]
        self.get_logger().info(f"{goal.instruction!r}: {report.message} ({run_dir})")
        (handle.succeed if report.success else handle.abort)()
        return result

    def _record(self, run_dir: Path) -> subprocess.Popen | None:
        if not self.params["record_bag"]:
            return None
        cmd = [sys.executable, "-m", "contact_common.bag_cli", "record", "-o", str(run_dir / "bag"),
               *self.params["record_topics"]]  # bag_cli runs as a module: no PATH lookup of contact_bag
        return subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=dict(os.environ),
                                start_new_session=True)

    @staticmethod
    def _stop(recorder: subprocess.Popen | None) -> None:
        if recorder is None:
            return
        recorder.send_signal(signal.SIGINT)
        try:
            recorder.wait(timeout=10.0)
        except subprocess.TimeoutExpired:
            recorder.kill()


main = main_for(TaskRunnerNode, threads=4)


if __name__ == "__main__":
    raise SystemExit(main())

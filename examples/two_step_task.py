#!/usr/bin/env python3
"""Task script 2: a custom two-step task — lift the cup, then set it down 20 cm to the side — run stage by stage
(segment → plan → predict contacts → refine the grasp → execute → check) through the graph's services.

The sub-tasks are written here instead of asking the decomposer: the task runner's stages
(``contact_planner.graph_client.GraphClient``) are reused and only ``decompose`` is replaced. Needs the task graph:

    contact_launch config/graphs/task.yaml          # in another terminal
    python examples/two_step_task.py [--object cup] [--dry-run]

It prints each stage as it ends and writes the run's report (``runs/example/report.html``).
"""

from __future__ import annotations

import argparse
import threading

import rclpy
from geometry_msgs.msg import Pose, PoseArray
from rclpy.executors import MultiThreadedExecutor

from contact_interfaces.msg import SubTask
from contact_planner.core.report import write_run
from contact_planner.core.runner import TaskRunner
from contact_planner.graph_client import GraphClient, GraphClientConfig


def moved(pose: Pose, dy: float = 0.0, dz: float = 0.0) -> Pose:
    out = Pose()
    out.position.x, out.position.y, out.position.z = pose.position.x, pose.position.y + dy, pose.position.z + dz
    out.orientation = pose.orientation  # floats only: `out.orientation.w = 1` would be refused
    return out


class TwoSteps(GraphClient):
    """The graph's stages, with the decomposition written by hand."""

    def __init__(self, node, label: str, config: GraphClientConfig):
        super().__init__(node, config)
        self.label = label

    def decompose(self, instruction, objects, timeout_s):
        obj = next((o for o in objects.objects if o.label == self.label), None)
        if obj is None:
            raise SystemExit(f"no {self.label!r} among {[o.label for o in objects.objects]}")
        up = PoseArray(poses=[moved(obj.pose, dz=0.12)])
        side = PoseArray(poses=[moved(obj.pose, dy=0.2, dz=0.12), moved(obj.pose, dy=0.2, dz=0.005)])
        up.header.frame_id = side.header.frame_id = obj.header.frame_id
        steps = [SubTask(instruction=f"lift the {self.label}", object_id=obj.id, object_label=obj.label,
                         object_type="rigid", waypoints=up, end_action="hold"),
                 SubTask(instruction=f"set the {self.label} down to the side", object_id=obj.id,
                         object_label=obj.label, object_type="rigid", waypoints=side, end_action="release")]
        return steps, "written by examples/two_step_task.py", "script"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--object", default="cup")
    parser.add_argument("--robot", default="flexiv_leap")
    parser.add_argument("--dry-run", action="store_true", help="plan every stage, move nothing")
    args = parser.parse_args()

    rclpy.init()
    node = rclpy.create_node("example_two_step_task")
    executor = MultiThreadedExecutor(num_threads=4)  # the stages wait for answers while the executor spins
    executor.add_node(node)
    spin = threading.Thread(target=executor.spin, daemon=True)
    spin.start()
    try:
        stages = TwoSteps(node, args.object, GraphClientConfig(robot=args.robot))
        stages.remember_start()
        runner = TaskRunner(stages, progress=lambda stage, _i, done: print(f"[{done:4.0%}] {stage}"))
        report = runner.run(f"two steps with the {args.object}", args.robot, dry_run=args.dry_run)
        _summary, page = write_run("runs/example", report.to_dict(), report.views)
        for record in report.stages:
            print(f"  {record.label:<12} {record.duration_s:7.3f} s  {record.error_code} {record.message}")
        print(("succeeded: " if report.success else "failed: ") + report.message)
        print(f"report: {page}")
        return 0 if report.success else 1
    finally:
        executor.shutdown()
        spin.join(timeout=5.0)
        node.destroy_node()
        rclpy.shutdown()


if __name__ == "__main__":
    raise SystemExit(main())

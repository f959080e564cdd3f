"""A real node SIGKILLed mid-task: task_runner_node over a reduced graph of real nodes — a seeded kitchen bag
replayed into segmentation_node (ground truth), task_decomposer_node, object_planner_node and heatmap_node, each
its own process — and heatmap_node killed while it serves the predict stage's request. The runner must report
that stage's failure, naming the service, within the stage's budget (a hang would run into the test's own
timeout). The fake-graph tests (test_task_runner_node.py) cover every stage with canned nodes; this is the same
promise with the real network's node and Fast DDS's view of a participant that died without saying goodbye. The
run's bag is checked too: the stages before the kill left their latched topics in it, under the Foxglove layout's
names."""

from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import pytest

from contact_common.bag import open_bag
from contact_common.errors import code_name
from contact_common.testing import repo_root, unique_node_name, wait_until
from contact_interfaces.action import ExecuteTask
from sim_bridge.testing.simdata import SimCamera, render_frames, write_bag

pytestmark = pytest.mark.dds

PROMPTS = ["milk box", "toaster", "plate", "bread", "cup", "microwave", "microwave door"]
LAYOUT = repo_root() / "config" / "foxglove" / "run.json"
SERVICES = ("/segment_objects", "/decompose_task", "/plan_object_trajectory", "/predict_contacts")
BUDGET_PREDICT_S = 4.0


@pytest.fixture(scope="module")
def kitchen_bag(tmp_path_factory) -> Path:
    with SimCamera("kitchen", seed=0) as sim:
        return write_bag(tmp_path_factory.mktemp("kill_bag") / "kitchen", sim, render_frames(sim, 3))


def cpu_s(pid: int) -> float:
    """CPU time [s] the process has used (user + system)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def wait_busy(pid: int, timeout: float = 3.0, window_s: float = 0.05) -> bool:
    """True once the process uses at least a fifth of a core over ``window_s`` (an idle node uses ~none)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        before = cpu_s(pid)
        time.sleep(window_s)
        if cpu_s(pid) - before >= window_s / 5:
            return True
    return False


def test_heatmap_node_killed_during_predict_fails_that_stage_within_its_budget(kitchen_bag, ros, launch, tmp_path):
    earlier = {name: ros.service_servers(name) for name in SERVICES}
    launch("segmentation_node", params={"detector": "ground_truth", "publish_objects": False,
                                        "completion": "symmetric", "prompts": PROMPTS})
    launch("task_decomposer_node")
    launch("object_planner_node")
    heatmap = launch("heatmap_node", node_name=unique_node_name("heatmap"))
    launch("task_runner_node", node_name=unique_node_name("task_runner"),
           params={"runs_dir": str(tmp_path / "runs"), "sim_namespace": "",
                   "budget_predict_s": BUDGET_PREDICT_S})  # record_bag: on (the default)
    player = launch("contact_bag", "play", str(kitchen_bag), "--wait-for-subscribers", "30")
    # servers, not names (the runner's own clients put every service's name in the graph), and this test's: a
    # server of an earlier test can stay in the DDS graph for its participant's 20 s lease
    for name, old in earlier.items():
        ros.wait_for_new_service_server(name, old, timeout=90.0)
    assert player.wait(60) == 0, player.output()

    client = ros.action_client(ExecuteTask, "execute_task")
    try:
        assert client.wait_for_server(timeout_sec=30.0), "no execute_task server"
        stages = []
        goal = ExecuteTask.Goal(instruction="pick up the milk box", robot="flexiv_leap", seed=0, dry_run=True)
        handle = ros.in_executor(lambda: client.send_goal_async(goal, feedback_callback=lambda f: stages.append(
            f.feedback.stage)), 30.0)
        assert handle.accepted
        wait_until(lambda: any(s.startswith("predict") for s in stages), 90.0, "the runner to enter predict")
        busy = wait_busy(heatmap.pid)  # the request arrived: the network runs
        heatmap.send(signal.SIGKILL)
        killed_at = time.monotonic()
        result = ros.in_executor(handle.get_result_async, BUDGET_PREDICT_S + 30.0).result
        reported_after = time.monotonic() - killed_at
    finally:
        ros.destroy(client)

    assert busy, "heatmap_node never started on the predict request"
    assert heatmap.wait(5.0) == -signal.SIGKILL
    assert not result.success
    assert result.failed_stage == "predict 1", (result.failed_stage, result.message)
    assert code_name(result.error_code) == "TIMEOUT" and "predict_contacts did not answer" in result.message, (
        result.message)
    assert list(result.stages)[:3] == ["segment", "decompose", "plan 1"]  # every stage before it succeeded
    assert result.stage_times[-1] < BUDGET_PREDICT_S + 2.0  # the budget, plus a margin for the call's overhead
    assert reported_after < BUDGET_PREDICT_S + 10.0  # and the answer came once the run's report was written

    # the run's bag holds what the stages before the kill latched, under the names the Foxglove layout shows
    layout = json.loads(LAYOUT.read_text())["configById"]["3D!scene"]["topics"]
    with open_bag(Path(result.run_dir) / "bag") as bag:
        for topic, kind in (("/segmentation/clouds", "sensor_msgs/msg/PointCloud2"),
                            ("/object_planner/trajectory", "nav_msgs/msg/Path")):
            assert topic in layout and topic in bag.topics, (topic, sorted(bag.topics))
            assert bag.topics[topic].msgtype == kind and bag.topics[topic].count >= 1
    print(f"predict failed after {result.stage_times[-1]:.2f} s (answer {reported_after:.2f} s after the kill): "
          f"{result.message}")

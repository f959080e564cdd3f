"""task_runner_node across processes, against a fake graph (every stage's service in one fixture process): a task
runs through every stage and writes its run folder; a stage whose node hangs or is killed mid-request fails
within its budget, named; a stage's own failure ends the task with its code."""

from __future__ import annotations

import json
import time
from pathlib import Path

import pytest

from contact_common.testing import unique_node_name

pytestmark = pytest.mark.dds

FAKE = str(Path(__file__).parent / "fixtures" / "fake_graph.py")
PER_SUBTASK = ["plan 1", "predict 1", "refine 1", "execute 1"]


def run_task(ros, launch, tmp_path, fake_params=None, runner_params=None, dry_run=False, timeout=60.0):
    import sys

    from contact_interfaces.action import ExecuteTask

    launch(sys.executable, FAKE, params=fake_params or {}, node_name=unique_node_name("fake_graph"))
    params = {"runs_dir": str(tmp_path / "runs"), "record_bag": False, **(runner_params or {})}
    launch("task_runner_node", params=params, node_name=unique_node_name("task_runner"))
    client = ros.action_client(ExecuteTask, "execute_task")
    try:
        assert client.wait_for_server(timeout_sec=30.0), "no execute_task server"
        goal = ExecuteTask.Goal(instruction="put the cup on the right", robot="flexiv_leap", seed=3, dry_run=dry_run)
        feedback = []
        t0 = time.monotonic()
        handle = ros.in_executor(lambda: client.send_goal_async(goal, feedback_callback=feedback.append), timeout)
        assert handle.accepted
        result = ros.in_executor(handle.get_result_async, timeout).result
        return result, time.monotonic() - t0, feedback
    finally:
        ros.destroy(client)


def test_a_task_runs_through_every_stage_and_writes_its_run(ros, launch, tmp_path):
    result, _elapsed, feedback = run_task(ros, launch, tmp_path)
    assert result.success, result.message
    assert list(result.stages) == ["segment", "decompose", *PER_SUBTASK, "check 1"]
    assert len(result.stage_times) == len(result.stages) and min(result.stage_times) >= 0
    assert [s.object_id for s in result.subtasks] == ["cup_0"]
    assert feedback and feedback[-1].feedback.progress == 1.0
    run = Path(result.run_dir)
    summary = json.loads((run / "summary.json").read_text())
    assert summary["success"] and summary["seed"] == 3 and summary["first_motion_s"] is not None
    assert summary["stages"][-1]["detail"]["distance_m"] < 0.02  # the ground truth reached the goal
    page = (run / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 5  # timeline, clouds, trajectory, heatmap, grasp
    from contact_planner.run_requests import load_requests

    calls = load_requests(run)  # every stage's request, for replaying it offline
    assert [c.service for c in calls] == ["get_object_states", "segment_objects", "segment_objects",
                                          "decompose_task", "plan_object_trajectory", "predict_contacts",
                                          "refine_grasp", "execute_grasp", "get_object_states"]  # not the dry run
    assert list(calls[1].request.prompts) == []  # the standing prompts, then every object and their parts
    assert {"*", "cup door", "the handle of the cup door", "plate drawer"} <= set(calls[2].request.prompts)
    executed = [c for c in calls if c.service == "execute_grasp"]
    assert len(executed) == 1 and not executed[0].request.dry_run and executed[0].response.success


def test_a_dry_run_moves_nothing_and_checks_nothing(ros, launch, tmp_path):
    result, _elapsed, _fb = run_task(ros, launch, tmp_path, dry_run=True)
    assert result.success and list(result.stages) == ["segment", "decompose", *PER_SUBTASK]
    assert "dry run" in result.message


@pytest.mark.parametrize("fault", ["hang", "die_on"])
def test_a_stage_whose_node_hangs_or_dies_fails_within_its_budget(ros, launch, tmp_path, fault):
    result, elapsed, _fb = run_task(ros, launch, tmp_path, fake_params={fault: "refine_grasp"},
                                    runner_params={"budget_refine_s": 3.0})
    assert not result.success
    assert result.failed_stage == "refine 1"
    assert "refine_grasp" in result.message
    assert result.stage_times[-1] < 3.0 + 2.0  # the budget, plus a margin for the call's own overhead
    assert elapsed < 30.0
    assert (Path(result.run_dir) / "report.html").exists()  # a failed run is reported too


def test_a_stage_failure_ends_the_task_with_its_code(ros, launch, tmp_path):
    from contact_common.errors import code_name

    result, _elapsed, _fb = run_task(ros, launch, tmp_path, fake_params={"fail_refine": True})
    assert not result.success and result.failed_stage == "refine 1"
    assert code_name(result.error_code) == "NO_FEASIBLE_GRASP"
    assert "execute 1" not in result.stages


@pytest.mark.parametrize("unreachable", [1, 2])
def test_a_grasp_the_arm_cannot_reach_is_replaced_by_the_next_proposal(ros, launch, tmp_path, unreachable):
    result, _elapsed, _fb = run_task(ros, launch, tmp_path, fake_params={"unreachable": unreachable, "proposals": 2})
    if unreachable == 1:  # the second proposal's grasp is reachable
        assert result.success, result.message
    else:
        assert not result.success and result.failed_stage == "refine 1"
        assert result.message.count("refined, but") == 2 and "collides" in result.message


def test_a_copy_of_a_refined_proposal_is_not_refined_again(ros, launch, tmp_path):
    from contact_planner.run_requests import load_requests

    result, _elapsed, _fb = run_task(ros, launch, tmp_path, fake_params={"unreachable": 1, "proposals": 3,
                                                                         "same_proposals": True})
    assert not result.success and result.failed_stage == "refine 1"
    assert result.message.count("refined, but") == 1
    assert "proposal 2: the contacts of proposal 1, not refined again" in result.message
    assert "proposal 3: the contacts of proposal 1" in result.message
    assert [c.service for c in load_requests(result.run_dir)].count("refine_grasp") == 1

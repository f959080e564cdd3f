"""The task scripts in examples/ run as a user runs them — separate processes over DDS — against the fake graph
of the task-runner tests (every stage's service with canned answers)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from contact_common.testing import repo_root, unique_node_name

pytestmark = pytest.mark.dds

ROOT = repo_root()
FAKE = ROOT / "test" / "contact_planner" / "fixtures" / "fake_graph.py"


@pytest.fixture
def fake_graph(launch, ros):
    launch(sys.executable, str(FAKE), node_name=unique_node_name("fake_graph"))
    ros.wait_until(lambda: any("plan_object_trajectory" in name for name, _t in ros.node.get_service_names_and_types()),
                   30.0, "the fake graph's services")


def run(script: str, *args: str, cwd: Path, env) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(ROOT / "examples" / script), *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=120)


def test_plan_waypoints_segments_and_plans(fake_graph, ros_env, tmp_path):
    result = run("plan_waypoints.py", "--object", "cup", cwd=tmp_path, env=ros_env)
    assert result.returncode == 0, result.stdout + result.stderr
    # The middleware may log to stdout too (Fast DDS: a shared-memory port it could not lock, on a busy machine).
    assert any(line.startswith("cup: 11 poses") for line in result.stdout.splitlines()), result.stdout


def test_plan_waypoints_names_a_missing_object(fake_graph, ros_env, tmp_path):
    result = run("plan_waypoints.py", "--object", "teapot", cwd=tmp_path, env=ros_env)
    assert result.returncode != 0 and "no 'teapot' among" in result.stderr


def test_two_step_task_runs_every_stage_and_writes_its_report(fake_graph, ros_env, tmp_path):
    result = run("two_step_task.py", "--dry-run", cwd=tmp_path, env=ros_env)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "succeeded: 2 sub-task(s) done (dry run" in result.stdout
    for stage in ("segment", "plan 2", "predict 2", "refine 2", "execute 2"):
        assert f"  {stage} " in result.stdout
    assert (tmp_path / "runs" / "example" / "report.html").exists()

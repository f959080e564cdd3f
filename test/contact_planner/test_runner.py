"""The task runner's stage sequence: stages run in order per sub-task, the first failure (a named failure, a
timeout, or a bug in a stage) ends the run and names the stage, first motion is timed, and a run's summary and
self-contained report are written."""

from __future__ import annotations

import json

import numpy as np
import pytest

from contact_planner.core.report import View, render_html, write_run
from contact_planner.core.runner import STAGES, StageBudgets, StageFailure, TaskRunner


class FakeStages:
    """Records the calls; ``fail`` maps a stage label (``"refine 2"``) to the exception it raises."""

    def __init__(self, n_subtasks=2, fail=None):
        self.n, self.fail, self.calls, self.budgets = n_subtasks, fail or {}, [], {}

    def _call(self, stage, index, budget):
        label = stage if index is None else f"{stage} {index + 1}"
        self.calls.append(label)
        self.budgets[stage] = budget
        if label in self.fail:
            raise self.fail[label]
        return label

    def segment(self, instruction, timeout_s):
        return self._call("segment", None, timeout_s)

    def decompose(self, instruction, objects, timeout_s):
        self._call("decompose", None, timeout_s)
        return list(range(self.n)), "because", "rules"

    def subtask_summary(self, subtask):
        return {"index": subtask}

    def plan(self, subtask, objects, timeout_s):
        return self._call("plan", subtask, timeout_s)

    def predict(self, subtask, objects, plan, timeout_s):
        assert plan == f"plan {subtask + 1}"  # each stage gets the previous stage's result
        return self._call("predict", subtask, timeout_s)

    def refine(self, subtask, objects, contacts, timeout_s):
        assert contacts == f"predict {subtask + 1}"
        return self._call("refine", subtask, timeout_s)

    def execute(self, subtask, objects, plan, grasp, dry_run, timeout_s, on_motion):
        assert grasp == f"refine {subtask + 1}"
        on_motion()
        return self._call("execute", subtask, timeout_s)

    def check(self, subtask, objects, plan, timeout_s):
        return self._call("check", subtask, timeout_s)

    def describe(self, stage, result):
        return {"result": result}

    def views(self, stage, result):
        if stage == "plan":
            return [View("trajectory", "object path", {"positions": np.zeros((3, 3)), "waypoints": np.ones((1, 3))})]
        return []


def test_stages_run_in_order_for_every_subtask_and_the_run_succeeds():
    stages = FakeStages(n_subtasks=2)
    seen = []
    report = TaskRunner(stages, progress=lambda label, i, f: seen.append(f)).run("put the cup in the microwave",
                                                                                  "flexiv_leap")
    per = [f"{s} {i}" for i in (1, 2) for s in STAGES[2:]]
    assert stages.calls == ["segment", "decompose", *per]
    assert report.success and report.error_code == "SUCCESS" and report.failed_stage == ""
    assert [r.label for r in report.stages] == stages.calls
    assert all(r.ok for r in report.stages)
    assert report.first_motion_s is not None and 0 <= report.first_motion_s <= report.total_s
    assert seen == sorted(seen) and seen[-1] == 1.0  # progress only goes forward
    assert report.subtasks == [{"index": 0}, {"index": 1}] and report.reasoning == "because"
    assert [v.title for v in report.views] == ["plan 1: object path", "plan 2: object path"]
    assert stages.budgets["execute"] == StageBudgets().execute


@pytest.mark.parametrize("error, code", [
    (StageFailure("NO_FEASIBLE_GRASP", "no grasp realises the wrench"), "NO_FEASIBLE_GRASP"),
    (TimeoutError("refine_grasp did not answer within 20 s"), "TIMEOUT"),
    (ZeroDivisionError("a bug"), "INTERNAL_ERROR"),
])
def test_the_first_failure_ends_the_run_and_names_its_stage(error, code):
    stages = FakeStages(n_subtasks=2, fail={"refine 2": error})
    report = TaskRunner(stages).run("x", "flexiv_leap")
    assert not report.success
    assert report.error_code == code and report.failed_stage == "refine 2"
    assert "refine 2" in report.message and str(getattr(error, "message", error)) in report.message
    assert stages.calls[-1] == "refine 2" and "execute 2" not in stages.calls  # nothing after the failure
    assert report.stages[-1].ok is False


def test_a_failing_segmentation_stops_before_decomposition():
    stages = FakeStages(fail={"segment": StageFailure("NOT_READY", "no camera frame yet")})
    report = TaskRunner(stages).run("x", "movo")
    assert stages.calls == ["segment"] and report.failed_stage == "segment" and report.error_code == "NOT_READY"
    assert report.first_motion_s is None


def test_budgets_must_be_positive():
    with pytest.raises(ValueError, match="refine"):
        StageBudgets(refine=0.0)


def test_the_run_is_written_as_summary_and_a_self_contained_report(tmp_path):
    report = TaskRunner(FakeStages(n_subtasks=1)).run("open the microwave door", "flexiv_leap")
    cloud = np.random.default_rng(0).normal(size=(5000, 3)) * 0.05
    views = [*report.views,
             View("image", "camera", {"rgb": np.zeros((12, 16, 3), np.uint8)}),
             View("clouds", "objects", {"clouds": [cloud, cloud + 0.2], "labels": ["cup", "microwave"]}),
             View("heatmap", "contacts", {"points": cloud, "heat": np.linspace(0, 1, len(cloud)),
                                          "contacts": cloud[:3], "forces": np.eye(3)}),
             View("grasp", "grasp", {"points": cloud, "fingertips": cloud[:2], "forces": np.eye(3)[:2],
                                     "palm": np.zeros(3), "fingers": ["index", "thumb"]})]
    summary_path, report_path = write_run(tmp_path / "run", report.to_dict(), views)
    summary = json.loads(summary_path.read_text())
    assert summary["success"] and summary["instruction"] == "open the microwave door"
    assert [s["stage"] for s in summary["stages"]] == list(STAGES)
    assert "views" not in summary
    page = report_path.read_text()
    assert page.count("data:image/png;base64,") == 1 + len(views)  # the timeline + every view, embedded
    assert "http://" not in page and "https://" not in page  # opens without a network


def test_a_failed_run_says_so_in_the_report():
    report = TaskRunner(FakeStages(fail={"plan 1": StageFailure("WAYPOINT_UNREACHABLE", "door in the way")})).run(
        "put the cup in the microwave", "flexiv_leap")
    page = render_html(report.to_dict())
    assert "failed" in page and "WAYPOINT_UNREACHABLE" in page and "door in the way" in page


def test_an_unknown_view_kind_is_refused():
    with pytest.raises(ValueError, match="unknown view kind"):
        View("hologram", "x")

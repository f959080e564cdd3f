"""The task runner's stage sequence (ROS-free): an instruction → perceived objects → sub-tasks → per sub-task
the object's trajectory, the contacts for its motion, the refined grasp, the executed motion and its outcome.

The runner owns the order of the stages, their time budgets, the failure report and the timing record; what a stage
*does* is behind :class:`TaskStages` — in the product an adapter that calls the graph's services and actions over
DDS (``contact_planner.graph_client.GraphClient``), in tests any object with the same methods. A stage reports a
failure by raising :class:`StageFailure` (an error-code name and a message); a stage that does not answer within
its budget raises ``TimeoutError``; anything else is a bug of that stage and is reported as ``INTERNAL_ERROR``
naming it. The first failure ends the run: a task whose grasp cannot be refined must not be executed.

Stages, in order (:data:`STAGES`): ``segment`` (objects from the camera), ``decompose`` (sub-tasks), then for each
sub-task ``plan`` (dense object trajectory), ``predict`` (contact proposals for the trajectory's motion),
``refine`` (hand pose and finger joints), ``execute`` (arm + hand on the drivers; a dry run plans only) and
``check`` (where the object ended, against the sub-task's goal; not in a dry run).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any, Protocol

from contact_planner.core.report import View

STAGES = ("segment", "decompose", "plan", "predict", "refine", "execute", "check")
PER_SUBTASK = STAGES[2:]


class StageFailure(Exception):
    """A stage failed for a reason it can name: ``code`` is an ErrorCode.msg constant name."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code, self.message = code, message


@dataclass(frozen=True)
class StageBudgets:
    """Time budget of each stage [s] (the whole stage, including waiting for its node to appear)."""

    segment: float = 20.0
    decompose: float = 20.0
    plan: float = 20.0
    predict: float = 20.0
    refine: float = 40.0  # several proposals, each refined with the scene and dry-run on the arm
    execute: float = 180.0
    check: float = 10.0

    def __post_init__(self) -> None:
        for name, value in asdict(self).items():
            if not value > 0:
                raise ValueError(f"stage budget {name} must be > 0 s, got {value}")


@dataclass
class StageRecord:
    """One stage as it ran: when (s since the run started), how long, and how it ended."""

    stage: str
    subtask: int | None  # index of the sub-task, None for segment/decompose
    start_s: float
    duration_s: float
    ok: bool
    error_code: str = "SUCCESS"
    message: str = ""
    detail: dict[str, Any] = field(default_factory=dict)  # what the stage says of its result (JSON-able)

    @property
    def label(self) -> str:
        return self.stage if self.subtask is None else f"{self.stage} {self.subtask + 1}"


@dataclass
class TaskReport:
    """The outcome of one run; what ``summary.json`` holds."""

    instruction: str
    robot: str
    backend: str
    seed: int
    dry_run: bool
    success: bool = False
    error_code: str = "SUCCESS"
    message: str = ""
    failed_stage: str = ""
    subtasks: list[dict[str, Any]] = field(default_factory=list)
    reasoning: str = ""
    stages: list[StageRecord] = field(default_factory=list)
    first_motion_s: float | None = None  # instruction to the first command sent to a driver [s]
    total_s: float = 0.0
    views: list[View] = field(default_factory=list, repr=False)  # what the report draws (not in summary.json)
    raw_subtasks: list[Any] = field(default_factory=list, repr=False)  # the decomposition as the stages gave it

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in fields(self) if f.name not in ("views", "raw_subtasks")}
        out["stages"] = [asdict(s) for s in self.stages]
        return out


class TaskStages(Protocol):
    """What the runner calls; each method raises :class:`StageFailure` or ``TimeoutError`` on failure and returns
    an opaque result the later stages receive. ``describe(stage, result)`` gives the report's JSON-able detail."""

    def segment(self, instruction: str, timeout_s: float) -> Any: ...

    def decompose(self, instruction: str, objects: Any, timeout_s: float) -> tuple[list[Any], str, str]:
        """(sub-tasks, reasoning, backend used)."""
        ...

    def subtask_summary(self, subtask: Any) -> dict[str, Any]: ...

    def plan(self, subtask: Any, objects: Any, timeout_s: float) -> Any: ...

    def predict(self, subtask: Any, objects: Any, plan: Any, timeout_s: float) -> Any: ...

    def refine(self, subtask: Any, objects: Any, contacts: Any, timeout_s: float) -> Any: ...

    def execute(self, subtask: Any, objects: Any, plan: Any, grasp: Any, dry_run: bool, timeout_s: float,
                on_motion: Callable[[], None]) -> Any:
        """Runs the sub-task; calls ``on_motion()`` when the first command goes to a driver."""
        ...

    def check(self, subtask: Any, objects: Any, plan: Any, timeout_s: float) -> Any: ...

    def describe(self, stage: str, result: Any) -> dict[str, Any]: ...

    def views(self, stage: str, result: Any) -> list[View]:
        """What the report draws of a stage's result (camera frames, clouds, heatmaps, trajectories, grasps)."""
        ...


Progress = Callable[[str, int, float], None]  # (stage label, sub-task index or -1, fraction of the task done)


class TaskRunner:
    """Runs :data:`STAGES` through a :class:`TaskStages`, recording each; never raises for a stage's failure."""

    def __init__(self, stages: TaskStages, budgets: StageBudgets = StageBudgets(),
                 progress: Progress | None = None, clock: Callable[[], float] = time.perf_counter):
        self.stages, self.budgets, self.clock = stages, budgets, clock
        self.progress = progress or (lambda _label, _index, _fraction: None)

    def run(self, instruction: str, robot: str, backend: str = "rules", seed: int = 0,
            dry_run: bool = False) -> TaskReport:
        report = TaskReport(instruction=instruction, robot=robot, backend=backend, seed=seed, dry_run=dry_run)
        t0 = self.clock()

        def first_motion() -> None:
            if report.first_motion_s is None:
                report.first_motion_s = self.clock() - t0

        try:
            self.progress("segment", -1, 0.0)
            objects = self._stage(report, t0, "segment", None, lambda b: self.stages.segment(instruction, b))
            self.progress("decompose", -1, 0.05)
            subtasks, report.reasoning, used = self._stage(
                report, t0, "decompose", None, lambda b: self.stages.decompose(instruction, objects, b))
            report.backend = used or backend
            report.raw_subtasks = list(subtasks)
            report.subtasks = [self.stages.subtask_summary(s) for s in subtasks]
            for i, sub in enumerate(subtasks):
                done = 0.1 + 0.9 * i / len(subtasks)
                step = 0.9 / len(subtasks) / len(PER_SUBTASK)
                self.progress(f"plan {i + 1}/{len(subtasks)}", i, done)
                plan = self._stage(report, t0, "plan", i, lambda b, s=sub: self.stages.plan(s, objects, b))
                self.progress(f"predict {i + 1}/{len(subtasks)}", i, done + step)
                contacts = self._stage(report, t0, "predict", i,
                                       lambda b, s=sub, p=plan: self.stages.predict(s, objects, p, b))
                self.progress(f"refine {i + 1}/{len(subtasks)}", i, done + 2 * step)
                grasp = self._stage(report, t0, "refine", i,
                                    lambda b, s=sub, c=contacts: self.stages.refine(s, objects, c, b))
                self.progress(f"execute {i + 1}/{len(subtasks)}", i, done + 3 * step)
                self._stage(report, t0, "execute", i, lambda b, s=sub, p=plan, g=grasp: self.stages.execute(
                    s, objects, p, g, dry_run, b, first_motion))
                if not dry_run:  # a dry run moves nothing: there is no outcome to check
                    self.progress(f"check {i + 1}/{len(subtasks)}", i, done + 4 * step)
                    self._stage(report, t0, "check", i, lambda b, s=sub, p=plan: self.stages.check(s, objects, p, b))
            report.success = True
            report.message = f"{len(subtasks)} sub-task(s) done" + (" (dry run: nothing moved)" if dry_run else "")
        except _Stop:
            pass
        report.total_s = self.clock() - t0
        self.progress("done", -1, 1.0)
        return report

    def _stage(self, report: TaskReport, t0: float, stage: str, index: int | None, call: Callable[[float], Any]):
        budget = getattr(self.budgets, stage)
        start = self.clock()
        code, message, result = "SUCCESS", "", None
        try:
            result = call(budget)
        except StageFailure as exc:
            code, message = exc.code, exc.message
        except TimeoutError as exc:
            code, message = "TIMEOUT", str(exc) or f"no answer within {budget:g} s"
        except Exception as exc:  # noqa: BLE001 - a bug in the stage: reported, never raised through the runner
            code, message = "INTERNAL_ERROR", f"{type(exc).__name__}: {exc}"
        end = self.clock()
        ok = code == "SUCCESS"
        record = StageRecord(stage, index, start - t0, end - start, ok, code, message)
        if ok:
            try:  # the report's view of a result never fails the task
                record.detail = self.stages.describe(stage, result)
                views = self.stages.views(stage, result)
                report.views += [replace(v, title=f"{record.label}: {v.title}") for v in views]
            except Exception as exc:  # noqa: BLE001
                record.detail = {"describe_error": f"{type(exc).__name__}: {exc}"}
        report.stages.append(record)
        if not ok:
            report.error_code = code
            report.failed_stage = record.label
            report.message = f"stage {record.label} failed ({code}): {message}"
            raise _Stop
        return result


class _Stop(Exception):
    """Internal: the first failed stage ends the run."""

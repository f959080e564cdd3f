"""The backend protocol and the decomposer that picks a backend, checks its answer and falls back.

A backend turns an instruction and a :class:`Scene` into a :class:`Decomposition` or raises a
:class:`ContactError` (``TASK_NOT_UNDERSTOOD``, ``UNKNOWN_TASK_OBJECT``, ``LLM_UNAVAILABLE``,
``LLM_INVALID_ANSWER``).  With ``fallback="rules"`` an ``llm`` that is unavailable or answers invalidly is
replaced by the rules, and the result says so.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

from contact_common.errors import ContactError, error_code
from contact_planner.core.task.llm import LlmBackend, LlmConfig
from contact_planner.core.task.model import Decomposition
from contact_planner.core.task.rules import RulesBackend, RulesConfig
from contact_planner.core.task.scene import Perceived, Scene
from contact_planner.core.task.validation import Limits, problems

BACKENDS = ("rules", "llm")
FALLBACKS = ("none", "rules")


class Backend(Protocol):
    name: str

    def decompose(self, instruction: str, scene: Scene) -> Decomposition: ...


@dataclass(frozen=True)
class DecomposerConfig:
    backend: str = "rules"
    fallback: str = "none"
    rules: RulesConfig = field(default_factory=RulesConfig)
    llm: LlmConfig = field(default_factory=LlmConfig)
    limits: Limits = field(default_factory=Limits)
    workspace_margin_m: float = 0.35  # the workspace: the objects' bounds grown by this horizontally [m]
    workspace_height_m: float = 0.6  # ... and by this above the highest object [m]


@dataclass(frozen=True)
class Result:
    decomposition: Decomposition
    backend_used: str
    message: str


class TaskDecomposer:
    def __init__(self, config: DecomposerConfig = DecomposerConfig()):
        if config.backend not in BACKENDS:
            raise ValueError(f"backend {config.backend!r} is not one of {', '.join(BACKENDS)}")
        if config.fallback not in FALLBACKS:
            raise ValueError(f"llm_fallback {config.fallback!r} is not one of {', '.join(FALLBACKS)}")
        self.config = config
        self.rules = RulesBackend(config.rules)
        self.llm = LlmBackend(config.llm, config.limits) if config.backend == "llm" else None

    def scene(self, objects: list[Perceived]) -> Scene:
        try:
            return Scene(objects, workspace_margin_m=self.config.workspace_margin_m,
                         workspace_height_m=self.config.workspace_height_m)
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", str(exc)) from None

    def decompose(self, instruction: str, objects: list[Perceived]) -> Result:
        scene = self.scene(objects)
        if self.llm is not None:
            try:
                d = self.llm.decompose(instruction, scene)
                return Result(d, "llm", f"{len(d.subtasks)} sub-tasks (llm, {self.llm.attempts_made} attempt(s))")
            except ContactError as exc:
                usable = exc.code in (error_code("LLM_UNAVAILABLE"), error_code("LLM_INVALID_ANSWER"))
                if self.config.fallback != "rules" or not usable:
                    raise
                why = exc.message
            d = self._rules(instruction, scene)
            return Result(d, "rules", f"{len(d.subtasks)} sub-tasks (rules: the llm failed: {why})")
        d = self._rules(instruction, scene)
        return Result(d, "rules", f"{len(d.subtasks)} sub-tasks (rules)")

    def _rules(self, instruction: str, scene: Scene) -> Decomposition:
        d = self.rules.decompose(instruction, scene)
        found = problems(d, scene, self.config.limits)
        if found:
            raise ContactError("INTERNAL_ERROR", "the rules made an invalid decomposition: " + "; ".join(found))
        return d

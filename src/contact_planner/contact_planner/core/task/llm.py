"""The ``llm`` backend: any OpenAI-compatible chat-completions endpoint (``POST {base_url}/chat/completions``).

The prompt gives the perceived objects with their geometry (:meth:`Scene.summary`) and the instruction, and asks
for step-by-step reasoning first, then the decomposition as JSON in the schema of :mod:`.model` (sent as a strict
``response_format: json_schema`` where the server takes it).  Every answer is data: it is parsed as JSON and
validated — schema (pydantic), then semantics (:mod:`.validation`) — and never executed, imported or evaluated.
A refusal, a truncated answer (``finish_reason == "length"``), malformed JSON or a failed check is an invalid
attempt: the model is asked again with the reason, up to ``max_attempts``.  A dead endpoint, a timeout or an HTTP
error is ``LLM_UNAVAILABLE``; every attempt invalid is ``LLM_INVALID_ANSWER``.

With ``cache_dir`` set, each answer is recorded under the SHA-256 of its canonical request (:mod:`.cache`) and
replayed from there without the network.  The API key is read from the environment variable named by
``api_key_env``, sent only in the ``Authorization`` header, and scrubbed from every message and error.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from typing import Any

import requests
from pydantic import ValidationError

from contact_common.errors import ContactError
from contact_planner.core.task.cache import AnswerCache, request_key
from contact_planner.core.task.model import Decomposition, decomposition_schema
from contact_planner.core.task.scene import Scene
from contact_planner.core.task.validation import Limits, problems

SYSTEM_PROMPT = """You plan robot manipulation tasks. You are given the objects a camera perceived, with their \
geometry in the robot base frame (metres; x forward, y left, z up; quaternions [x, y, z, w]), and an instruction.
Decompose the instruction into sub-tasks. Each sub-task moves one perceived object or part (use its exact id and \
label): rigid and articulated objects by sparse waypoints, poses [x, y, z, qx, qy, qz, qw] of the object's box \
frame in the base frame (unit quaternions, inside the workspace, steps of at most a few decimetres and 60 degrees); \
a door moves along its hinge arc about the articulation axis given; ropes, cloth and plasticine by point_targets \
[x, y, z] (and target_shape, e.g. a letter). end_action says whether the hand holds or releases at the end.
Think step by step first: write your reasoning about the scene and the steps in the "reasoning" field, then the \
sub-tasks. If the task cannot be done with the perceived objects, give no sub-tasks and say why in "reasoning".
Answer with one JSON object in the schema given, nothing else."""


@dataclass(frozen=True)
class LlmConfig:
    base_url: str = "http://127.0.0.1:8080/v1"
    model: str = "default"
    api_key_env: str = "OPENAI_API_KEY"
    timeout_s: float = 60.0
    max_attempts: int = 3
    cache_dir: str = ""
    structured_output: bool = True  # send response_format json_schema
    temperature: float = 0.0
    seed: int = 0
    max_tokens: int = 4096


class _Invalid(Exception):
    """An answer that fails: the reason is told to the model on the next attempt."""


def extract_json(content: str) -> str:
    """The JSON object of an answer: the whole text, a fenced ```json block, or the span from the first ``{`` to
    the last ``}`` (reasoning may come before it)."""
    text = content.strip()
    if text.startswith("{"):
        return text
    fenced = re.findall(r"```(?:json)?\s*(\{.*?\})\s*```", text, re.S)
    if fenced:
        return fenced[-1]
    start, end = text.find("{"), text.rfind("}")
    if start < 0 or end <= start:
        raise _Invalid("the answer holds no JSON object")
    return text[start:end + 1]


def _validation_text(exc: ValidationError) -> str:
    parts = []
    for e in exc.errors()[:10]:
        loc = ".".join(str(p) for p in e.get("loc", ()))
        parts.append(f"{loc or 'answer'}: {e.get('msg', '')}")
    return "; ".join(parts)


class LlmBackend:
    """Instruction + :class:`Scene` → :class:`Decomposition` from a chat-completions endpoint."""

    name = "llm"

    def __init__(self, config: LlmConfig = LlmConfig(), limits: Limits | None = None,
                 session: requests.Session | None = None):
        if config.max_attempts < 1:
            raise ValueError("llm_max_attempts must be at least 1")
        if config.timeout_s <= 0:
            raise ValueError("llm_timeout_s must be positive")
        self.config = config
        self.limits = limits or Limits()
        self.session = session or requests.Session()
        self.cache = AnswerCache(config.cache_dir) if config.cache_dir else None
        self.attempts_made = 0

    def _key(self) -> str:
        return os.environ.get(self.config.api_key_env, "") if self.config.api_key_env else ""

    def _scrub(self, text: str) -> str:
        key = self._key()
        return text.replace(key, "***") if key else text

    def request_body(self, messages: list[dict[str, str]]) -> dict[str, Any]:
        c = self.config
        body: dict[str, Any] = {"model": c.model, "messages": messages, "temperature": c.temperature,
                                "seed": c.seed, "max_tokens": c.max_tokens}
        if c.structured_output:
            body["response_format"] = {"type": "json_schema", "json_schema": {
                "name": "decomposition", "strict": True, "schema": decomposition_schema()}}
        return body

    def first_messages(self, instruction: str, scene: Scene) -> list[dict[str, str]]:
        user = ("Perceived scene:\n" + json.dumps(scene.summary(), indent=1) + "\n\nJSON schema of the answer:\n"
                + json.dumps(decomposition_schema()) + f"\n\nInstruction: {instruction}")
        return [{"role": "system", "content": SYSTEM_PROMPT}, {"role": "user", "content": user}]

    def decompose(self, instruction: str, scene: Scene) -> Decomposition:
        messages = self.first_messages(instruction, scene)
        failures: list[str] = []
        self.attempts_made = 0
        for attempt in range(1, self.config.max_attempts + 1):
            self.attempts_made = attempt
            answer = self._answer(self.request_body(messages))
            content = answer.get("content") or ""
            try:
                result = self._check(answer, content, scene)
            except _Invalid as exc:
                reason = self._scrub(str(exc))
                failures.append(f"attempt {attempt}: {reason}")
                messages = [*messages, {"role": "assistant", "content": content},
                            {"role": "user", "content": f"Your answer is invalid: {reason}. Answer again with the "
                                                        f"complete JSON object in the schema."}]
                continue
            if not result.subtasks:
                raise ContactError("TASK_NOT_UNDERSTOOD", "the model gives no sub-tasks: "
                                   + self._scrub(result.reasoning)[:500])
            return result
        raise ContactError("LLM_INVALID_ANSWER", f"no valid answer in {self.config.max_attempts} attempts: "
                           + " | ".join(failures))

    def _check(self, answer: dict[str, Any], content: str, scene: Scene) -> Decomposition:
        if answer.get("refusal"):
            raise _Invalid(f"the model refused: {answer['refusal']}")
        if answer.get("finish_reason") == "length":
            raise _Invalid("the answer was cut off (finish_reason length): answer more briefly")
        if not content.strip():
            raise _Invalid("the answer is empty")
        text = extract_json(content)
        try:
            data = json.loads(text)
        except ValueError as exc:
            raise _Invalid(f"the answer is not valid JSON ({exc})") from None
        try:
            result = Decomposition.model_validate(data)
        except ValidationError as exc:
            raise _Invalid(f"the answer does not follow the schema: {_validation_text(exc)}") from None
        found = problems(result, scene, self.limits)
        if found:
            raise _Invalid("; ".join(found))
        before = content[:content.find(text)].strip() if text in content else ""
        if before:  # reasoning written before the JSON (servers without structured output)
            result = result.model_copy(update={"reasoning": f"{before}\n{result.reasoning}".strip()})
        return result

    def _answer(self, body: dict[str, Any]) -> dict[str, Any]:
        """The first choice of the endpoint's answer (content, refusal, finish_reason), from the cache if there."""
        key = request_key(body)
        if self.cache is not None and (cached := self.cache.get(key)) is not None:
            return cached
        url = self.config.base_url.rstrip("/") + "/chat/completions"
        headers = {"Content-Type": "application/json"}
        if self._key():
            headers["Authorization"] = f"Bearer {self._key()}"
        try:
            r = self.session.post(url, json=body, headers=headers, timeout=self.config.timeout_s)
        except requests.Timeout:
            raise ContactError("LLM_UNAVAILABLE", f"{url} did not answer within {self.config.timeout_s} s") from None
        except requests.RequestException as exc:
            raise ContactError("LLM_UNAVAILABLE", self._scrub(f"{url} cannot be reached: "
                                                              f"{type(exc).__name__}")) from None
        if r.status_code >= 400:
            # scrubbed before it is cut: a key straddling the cut would otherwise leave its head in the message
            raise ContactError("LLM_UNAVAILABLE", f"{url} answered HTTP {r.status_code}: {self._scrub(r.text)[:300]}")
        try:
            choice = r.json()["choices"][0]
            message = choice.get("message") or {}
            # scrubbed on receipt: a server that echoes the key leaks it into no message, answer or cache file
            answer = {"content": self._scrub(str(message.get("content") or "")),
                      "refusal": self._scrub(str(message.get("refusal") or "")),
                      "finish_reason": str(choice.get("finish_reason") or "")}
        except (ValueError, KeyError, IndexError, TypeError, AttributeError):
            raise ContactError("LLM_UNAVAILABLE", f"{url} answered no chat completion: "
                               f"{self._scrub(r.text)[:300]}") from None
        if self.cache is not None:
            self.cache.put(key, body, answer)
        return answer

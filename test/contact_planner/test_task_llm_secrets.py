"""A planted API key never leaves the Authorization header: task_decomposer_node (llm backend, as a process)
against the fake OpenAI-compatible server on loopback, through a valid answer, a 401 and a 400 whose bodies echo
the request's headers and body (the key among them, once where the error text is cut), an answer that quotes the
key, and a timeout — with and without the fallback to the rules.  Scanned for the key, and for any 8 characters
of it: everything the node wrote (stdout, stderr, its ROS log files), every response's message, reasoning and
sub-tasks, and the answer cache."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pytest

from contact_common.errors import error_code
from contact_common.testing import unique_node_name

from .test_task_decomposer_node import request_for
from .test_task_llm import FakeServer, good_answer

pytestmark = pytest.mark.dds

KEY = "sk-hr-Q7zT3lW9xK2vB8nC5rM1pJ4d"  # planted: what a leak would show
ENV = "CONTACT_SECRETS_TEST_KEY"
MODULE = "contact_planner.nodes.task_decomposer"
CUT = 300  # the node quotes at most this many characters of an HTTP error body


def fragments(secret: str, n: int = 8) -> set[str]:
    return {secret[i:i + n] for i in range(len(secret) - n + 1)}


def leaks(text: str) -> list[str]:
    return sorted(f for f in fragments(KEY) if f in text)


@pytest.fixture
def server():
    s = FakeServer()
    yield s
    s.close()


def start(launch, ros, server, tmp_path: Path, fallback: str) -> tuple:
    name = unique_node_name("task_decomposer_secrets")
    service = f"{name}/decompose_task"
    proc = launch(sys.executable, "-m", MODULE, node_name=name, remap={"decompose_task": service},
                  env={ENV: KEY, "ROS_LOG_DIR": str(tmp_path / "ros_log")},
                  params={"backend": "llm", "llm_base_url": server.url, "llm_api_key_env": ENV, "llm_model": "fake",
                          "llm_timeout_s": 1.0, "llm_max_attempts": 2, "llm_fallback": fallback,
                          "llm_cache_dir": str(tmp_path / f"cache_{fallback}")})
    ros.wait_for_node(name, timeout=60.0)
    return proc, service


def ask(ros, server, service, script, instruction="put the cup in the microwave"):
    from contact_interfaces.srv import DecomposeTask
    from contact_planner.benchmarks.task_scenes import kitchen

    server.requests.clear()
    server.script = script
    res = ros.call(DecomposeTask, service, request_for(instruction, kitchen()), timeout=60.0)
    texts = [res.message, res.reasoning, res.backend_used]
    for s in res.subtasks:
        texts += [s.instruction, s.object_id, s.object_label, s.part, s.region_prompt, s.target_shape]
    return res, texts


ECHO_HEADERS = "{\"error\": \"bad key {auth}\"}"
# The Authorization header starts just before the cut: a key truncated after scrubbing would leak its head.
ECHO_AT_CUT = "x" * (CUT - len("Bearer ") - 12) + "{auth} and the rest of the echoed request"


@pytest.mark.parametrize("fallback", ["none", "rules"])
def test_the_planted_key_is_in_no_log_response_or_cache_file(launch, ros, server, tmp_path, fallback):
    proc, service = start(launch, ros, server, tmp_path, fallback)
    texts: list[str] = []
    res, t = ask(ros, server, service, [{"content": good_answer()}])
    assert res.success and res.backend_used == "llm", res.message
    texts += t
    for i, (script, code) in enumerate([
        ([{"status": 401, "body": ECHO_HEADERS}], "LLM_UNAVAILABLE"),
        ([{"status": 400, "body": ECHO_AT_CUT}], "LLM_UNAVAILABLE"),
        ([{"status": 500, "body": "{headers} {body}"}], "LLM_UNAVAILABLE"),
        ([{"content": f"my key is {KEY}"}, {"content": f"{{\"reasoning\": \"{KEY}\"}}"}], "LLM_INVALID_ANSWER"),
        ([{"content": good_answer().replace("obj_8", KEY)}], "LLM_INVALID_ANSWER"),
        ([{"delay_s": 2.0, "content": good_answer()}], "LLM_UNAVAILABLE"),
    ]):  # one instruction each: a cached answer (valid or not) would be replayed without asking the server
        res, t = ask(ros, server, service, script, "open the microwave door" + " now" * i)
        texts += t
        if fallback == "none":
            assert not res.success and res.error_code == error_code(code), (script, res.message)
        else:
            assert res.success and res.backend_used == "rules" and "llm failed" in res.message, res.message
        assert server.requests and all(h["Authorization"] == f"Bearer {KEY}" for h in server.headers[-1:])
    assert "***" in "\n".join(texts)  # the echoes were there, scrubbed
    assert proc.alive()
    texts.append(proc.output())
    proc.stop()  # its last lines and log files written; its stdout/stderr log is in tmp_path too
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert any(p.parent.name == f"cache_{fallback}" for p in files)  # answers were cached
    assert any("ros_log" in p.parts for p in files)  # the node's ROS log files
    texts += [p.read_text(errors="replace") for p in files]
    found = {i: leaks(t) for i, t in enumerate(texts) if leaks(t)}
    assert not found, json.dumps({i: [texts[i][:400], f] for i, f in found.items()}, indent=1)

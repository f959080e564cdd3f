"""The llm backend against a fake OpenAI-compatible server on loopback (real HTTP, http.server in a thread):
valid answers, malformed JSON, schema violations, unknown objects, refusals, truncation, a timeout and a dead
endpoint (an error, or the rules when configured), the re-ask with the validation error as the server saw it,
offline replay from the cache, and a planted API key that appears in no message, log or cache file."""

from __future__ import annotations

import json
import logging
import socket
import threading
import time
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import pytest

from contact_common.errors import ContactError, error_code
from contact_planner.benchmarks.task_scenes import kitchen, scene
from contact_planner.core.task.backend import DecomposerConfig, TaskDecomposer
from contact_planner.core.task.llm import LlmConfig
from contact_planner.core.task.rules import RulesBackend

KEY = "sk-test-PLANTED-9f8e7d6c5b4a"
ENV = "CONTACT_TEST_LLM_KEY"


class FakeServer:
    """Answers POST /v1/chat/completions from a script: each entry is a dict (``content``, ``finish_reason``,
    ``refusal``, ``status``, ``delay_s``, ``body``: in it ``{auth}``, ``{headers}`` and ``{body}`` echo the
    request's Authorization header, all its headers and its JSON); the last entry repeats.  Records each
    request."""

    def __init__(self):
        self.script: list[dict] = []
        self.requests: list[dict] = []
        self.headers: list[dict] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args):
                pass

            def do_POST(self):
                body = json.loads(self.rfile.read(int(self.headers["Content-Length"])))
                outer.requests.append(body)
                outer.headers.append(dict(self.headers))
                step = outer.script[min(len(outer.requests) - 1, len(outer.script) - 1)]
                time.sleep(step.get("delay_s", 0.0))
                if "body" in step:
                    payload = step["body"].replace("{auth}", self.headers.get("Authorization", "")).replace(
                        "{headers}", json.dumps(dict(self.headers))).replace("{body}", json.dumps(body))
                else:
                    payload = json.dumps({"id": "x", "object": "chat.completion", "choices": [{
                        "index": 0, "finish_reason": step.get("finish_reason", "stop"),
                        "message": {"role": "assistant", "content": step.get("content"),
                                    "refusal": step.get("refusal")}}]})
                data = payload.encode()
                try:
                    self.send_response(step.get("status", 200))
                    self.send_header("Content-Type", "application/json")
                    self.send_header("Content-Length", str(len(data)))
                    self.end_headers()
                    self.wfile.write(data)
                except (BrokenPipeError, ConnectionResetError):
                    pass  # the client timed out

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.httpd.daemon_threads = True
        self.thread = threading.Thread(target=self.httpd.serve_forever, daemon=True)
        self.thread.start()
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}/v1"

    def close(self):
        self.httpd.shutdown()
        self.httpd.server_close()


@pytest.fixture
def server(monkeypatch):
    monkeypatch.setenv(ENV, KEY)
    s = FakeServer()
    yield s
    s.close()


def dead_url() -> str:
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()
    return f"http://127.0.0.1:{port}/v1"


def decomposer(url, tmp_path=None, fallback="none", attempts=3, timeout=10.0, structured=True):
    cfg = LlmConfig(base_url=url, model="fake", api_key_env=ENV, timeout_s=timeout, max_attempts=attempts,
                    cache_dir=str(tmp_path / "cache") if tmp_path is not None else "", structured_output=structured)
    return TaskDecomposer(DecomposerConfig(backend="llm", fallback=fallback, llm=cfg))


def good_answer(instruction="put the cup in the microwave") -> str:
    d = RulesBackend().decompose(instruction, scene(kitchen()))
    return d.model_dump_json()


def moved_answer(dz: float) -> str:
    """The good answer with its last waypoint moved up by ``dz`` [m]."""
    d = json.loads(good_answer())
    d["subtasks"][-1]["waypoints"][-1][2] += dz
    return json.dumps(d)


def last_user_message(request) -> str:
    return [m for m in request["messages"] if m["role"] == "user"][-1]["content"]


def test_a_valid_answer_is_used_and_the_request_is_structured(server):
    server.script = [{"content": good_answer()}]
    r = decomposer(server.url).decompose("put the cup in the microwave", kitchen())
    assert r.backend_used == "llm"
    assert [s.object_id for s in r.decomposition.subtasks] == ["obj_1", "obj_8"]
    (req,) = server.requests
    fmt = req["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["strict"] is True
    assert req["temperature"] == 0.0 and req["model"] == "fake"
    prompt = last_user_message(req)
    assert "obj_1" in prompt and "articulation" in prompt and "put the cup in the microwave" in prompt
    assert server.headers[0]["Authorization"] == f"Bearer {KEY}"


@pytest.mark.parametrize(("bad", "said"), [
    ({"content": "{\"reasoning\": \"x\", \"subtasks\": [ {"}, "not valid JSON"),
    ({"content": "{\"reasoning\": \"x\", \"subtasks\": [[__import__('os').system('touch /tmp/pwned')]]}"},
     "not valid JSON"),
    ({"content": json.dumps({"reasoning": "x", "subtasks": [{"instruction": "go"}]})}, "does not follow the schema"),
    ({"content": json.dumps({"reasoning": "x", "extra": 1, "subtasks": []})}, "does not follow the schema"),
    ({"content": good_answer().replace("obj_8", "banana_1")}, "not a perceived object"),
    ({"content": moved_answer(2.0)}, "outside the workspace"),
    ({"content": "I cannot help with that.", "refusal": "I cannot help with that."}, "refused"),
    ({"content": good_answer()[:200], "finish_reason": "length"}, "cut off"),
])
def test_an_invalid_answer_is_re_asked_with_the_reason(server, bad, said):
    server.script = [bad, {"content": good_answer()}]
    r = decomposer(server.url).decompose("put the cup in the microwave", kitchen())
    assert r.backend_used == "llm" and len(server.requests) == 2
    reask = server.requests[1]
    assert said in last_user_message(reask)
    assert reask["messages"][-2]["role"] == "assistant"  # the model sees its own answer
    assert not Path("/tmp/pwned").exists()


def test_every_attempt_invalid_is_llm_invalid_answer_or_the_rules(server):
    server.script = [{"content": good_answer().replace("obj_8", "banana_1")}]
    with pytest.raises(ContactError) as e:
        decomposer(server.url, attempts=2).decompose("put the cup in the microwave", kitchen())
    assert e.value.code == error_code("LLM_INVALID_ANSWER") and "banana_1" in e.value.message
    assert len(server.requests) == 2
    r = decomposer(server.url, attempts=2, fallback="rules").decompose("put the cup in the microwave", kitchen())
    assert r.backend_used == "rules" and "llm failed" in r.message and len(r.decomposition.subtasks) == 2


def test_a_timeout_and_a_dead_endpoint_are_llm_unavailable_or_the_rules(server):
    server.script = [{"content": good_answer(), "delay_s": 2.0}]
    t0 = time.monotonic()
    with pytest.raises(ContactError) as e:
        decomposer(server.url, timeout=0.3).decompose("put the cup in the microwave", kitchen())
    assert e.value.code == error_code("LLM_UNAVAILABLE") and time.monotonic() - t0 < 1.9
    for url in (dead_url(),):
        with pytest.raises(ContactError) as e:
            decomposer(url).decompose("open the microwave", kitchen())
        assert e.value.code == error_code("LLM_UNAVAILABLE")
        r = decomposer(url, fallback="rules").decompose("open the microwave", kitchen())
        assert r.backend_used == "rules" and r.decomposition.subtasks[0].object_id == "obj_1"
    # understood-but-impossible is the model's answer, not a failure to fall back from
    server.script = [{"content": json.dumps({"reasoning": "there is no banana", "subtasks": []})}]
    with pytest.raises(ContactError) as e:
        decomposer(server.url, fallback="rules").decompose("eat the banana", kitchen())
    assert e.value.code == error_code("TASK_NOT_UNDERSTOOD") and "no banana" in e.value.message


def test_reasoning_before_the_json_is_kept_without_structured_output(server):
    server.script = [{"content": "The door is closed, so open it first.\n```json\n" + good_answer() + "\n```"}]
    r = decomposer(server.url, structured=False).decompose("put the cup in the microwave", kitchen())
    assert "response_format" not in server.requests[0]
    assert r.decomposition.reasoning.startswith("The door is closed, so open it first.")


def test_the_cache_replays_offline(server, tmp_path):
    server.script = [{"content": "not json"}, {"content": good_answer()}]
    first = decomposer(server.url, tmp_path).decompose("put the cup in the microwave", kitchen())
    files = sorted((tmp_path / "cache").glob("*.json"))
    assert len(files) == 2  # both answers recorded, each under its request's SHA-256
    server.close()
    again = decomposer(dead_url(), tmp_path).decompose("put the cup in the microwave", kitchen())
    assert again.decomposition.model_dump() == first.decomposition.model_dump()
    assert again.backend_used == "llm"
    with pytest.raises(ContactError) as e:  # a request not recorded needs the endpoint
        decomposer(dead_url(), tmp_path).decompose("open the microwave", kitchen())
    assert e.value.code == error_code("LLM_UNAVAILABLE")


def test_the_api_key_appears_in_no_message_log_or_cache(server, tmp_path, caplog):
    caplog.set_level(logging.DEBUG)
    texts = []
    server.script = [{"status": 401, "body": "{\"error\": \"bad key {auth}\"}"}]  # the server echoes the key
    with pytest.raises(ContactError) as e:
        decomposer(server.url, tmp_path).decompose("open the microwave", kitchen())
    assert e.value.code == error_code("LLM_UNAVAILABLE") and "401" in e.value.message
    texts += [e.value.message, str(e.value)]
    server.script = [{"content": f"my key is {KEY}"}, {"content": good_answer().replace("obj_8", KEY)}]
    with pytest.raises(ContactError) as e:
        decomposer(server.url, tmp_path, attempts=2).decompose("put the cup in the microwave", kitchen())
    texts += [e.value.message, str(e.value)]
    server.script = [{"content": good_answer()}]
    r = decomposer(server.url, tmp_path).decompose("put the cup in the microwave", kitchen())
    texts += [r.message, r.decomposition.model_dump_json()]
    texts += [p.read_text() for p in (tmp_path / "cache").glob("*.json")]
    texts += [caplog.text]
    assert server.headers and all(h["Authorization"] == f"Bearer {KEY}" for h in server.headers)
    assert all(KEY not in t for t in texts)
    assert "***" in texts[0]


def test_the_shipped_llm_parameters_file_names_declared_parameters_of_their_types():
    import yaml

    from contact_common.testing import repo_root
    from contact_planner.nodes.task_decomposer import INTERFACE

    params = yaml.safe_load((repo_root() / "config" / "task_decomposer" / "llm.yaml").read_text())
    values = params["task_decomposer"]["ros__parameters"]
    assert values["backend"] == "llm"
    for name, value in values.items():
        assert type(value) is type(INTERFACE.param(name).default), name

"""The requests a task run sent to the graph, kept in its run folder so that any stage can be replayed offline.

``runs/<timestamp>/requests/``: per call two CDR files (``NN_<service>.request.cdr`` and ``.response.cdr``,
``rclpy.serialization`` bytes: what went over DDS) and ``index.json``, a list in call order of
``{"n", "service", "type", "kind", "request", "response", "duration_s"}`` — ``type`` the interface
(``contact_interfaces/srv/RefineGrasp``, ``contact_interfaces/action/ExecuteGrasp``), ``kind`` ``srv`` (Request /
Response) or ``action`` (Goal / Result). :func:`load_requests` reads them back as messages, e.g. to execute a run's
grasp again in an in-process simulator (``bench/replay_grasp.py``) or to send a refine request to a changed
``wbr_node``::

    from contact_planner.run_requests import load_requests
    calls = load_requests("runs/20261225T120000Z")
    goal = [c for c in calls if c.service == "execute_grasp"][-1].request
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

INDEX = "index.json"
PARTS = {"srv": ("Request", "Response"), "action": ("Goal", "Result")}


@dataclass
class Call:
    """One recorded call: the service or action name, its interface, the request (goal) and the response
    (result, or None when none came)."""

    service: str
    request: Any
    response: Any | None = None
    duration_s: float = 0.0
    type: str = ""  # the interface (set when read back; written from the request's class)


def interface_type(message: Any) -> tuple[str, str]:
    """``(pkg/srv/Name, srv)`` or ``(pkg/action/Name, action)`` of a request/response/goal/result message."""
    module = type(message).__module__.split(".")  # e.g. contact_interfaces.srv._refine_grasp
    name = type(message).__name__  # RefineGrasp_Request, ExecuteGrasp_Goal
    base, _, part = name.rpartition("_")
    kind = module[1]
    if kind not in PARTS or part not in PARTS[kind]:
        raise ValueError(f"{module[0]}/{kind}/{name} is not a service request/response or an action goal/result")
    return f"{module[0]}/{kind}/{base}", kind


def _message_class(type_name: str, part: str) -> Any:
    pkg, kind, name = type_name.split("/")
    return getattr(getattr(importlib.import_module(f"{pkg}.{kind}"), name), part)


def save_requests(folder: str | Path, calls: list[Call]) -> Path | None:
    """Write ``calls`` into ``folder`` (created); returns the index path, None when there is nothing to write."""
    from rclpy.serialization import serialize_message

    if not calls:
        return None
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    index = []
    for n, call in enumerate(calls, start=1):
        type_name, kind = interface_type(call.request)
        entry = {"n": n, "service": call.service, "type": type_name, "kind": kind,
                 "duration_s": round(float(call.duration_s), 4)}
        for key, message in (("request", call.request), ("response", call.response)):
            if message is None:
                entry[key] = None
                continue
            name = f"{n:02d}_{call.service}.{key}.cdr"
            (folder / name).write_bytes(serialize_message(message))
            entry[key] = name
        index.append(entry)
    path = folder / INDEX
    path.write_text(json.dumps(index, indent=1) + "\n")
    return path


def load_requests(run_dir: str | Path) -> list[Call]:
    """The calls of a run folder (or of its ``requests/`` folder), in call order; ``FileNotFoundError`` when the
    run kept none, ``ValueError`` for an index that names an unknown interface."""
    from rclpy.serialization import deserialize_message

    folder = Path(run_dir)
    if not (folder / INDEX).exists():
        folder = folder / "requests"
    entries = json.loads((folder / INDEX).read_text())
    calls = []
    for e in entries:
        request_part, response_part = PARTS[e["kind"]]
        try:
            classes = _message_class(e["type"], request_part), _message_class(e["type"], response_part)
        except (ImportError, AttributeError, ValueError) as exc:
            raise ValueError(f"{folder / INDEX}: call {e.get('n')}: unknown interface {e.get('type')!r} ({exc})"
                             ) from None
        messages = [None if e[key] is None else deserialize_message((folder / e[key]).read_bytes(), cls)
                    for key, cls in (("request", classes[0]), ("response", classes[1]))]
        calls.append(Call(e["service"], messages[0], messages[1], float(e.get("duration_s", 0.0)), e["type"]))
    return calls

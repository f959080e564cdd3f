"""task_decomposer_node: a natural-language instruction and the perceived objects → sub-tasks (a service).

``decompose_task`` answers with sub-tasks carrying sparse object waypoints (rigid, articulated) or point targets
(rope, cloth), the reasoning and the backend used (``contact_planner.core.task``): ``rules`` (offline,
deterministic, from the objects' boxes) or ``llm`` (any OpenAI-compatible chat-completions endpoint, answers
validated, record/replay cache, optional fallback to the rules).  Each request is answered with the project's
error convention; a bad request never stops the node.  The API key is read from the environment variable named
by ``llm_api_key_env`` and never logged.
"""

from __future__ import annotations

import threading

from rclpy.node import Node

from contact_common.node import (
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    guarded_service,
    main_for,
    read_parameters,
)
from contact_interfaces.srv import DecomposeTask
from contact_planner.core.task.backend import TaskDecomposer
from contact_planner.task_messages import config_from_parameters, fill_response, objects_from_request

INTERFACE = NodeInterface(
    package="contact_planner",
    executable="task_decomposer_node",
    node_name="task_decomposer",
    summary="instruction + perceived objects -> sub-tasks with object waypoints (rules, or an OpenAI-compatible LLM)",
    parameters=(
        Param("backend", "rules", "rules (offline, deterministic) or llm (OpenAI-compatible chat completions)"),
        Param("llm_base_url", "http://127.0.0.1:8080/v1", "the endpoint's base URL (POST {url}/chat/completions)"),
        Param("llm_model", "default", "model name sent with each request"),
        Param("llm_api_key_env", "OPENAI_API_KEY", "name of the environment variable holding the API key "
              "(empty or unset: no Authorization header); the key itself is never logged"),
        Param("llm_timeout_s", 60.0, "per-request timeout [s]"),
        Param("llm_max_attempts", 3, "attempts per instruction: an invalid answer is re-asked with the reason"),
        Param("llm_cache_dir", "", "record/replay cache folder (answers by SHA-256 of the request); empty = none"),
        Param("llm_fallback", "none", "none, or rules: answer with the rules when the llm is unavailable or invalid"),
        Param("llm_structured_output", True, "send response_format json_schema (strict); off for servers without"),
        Param("llm_seed", 0, "seed sent with each request (temperature is 0)"),
        Param("door_open_deg", 90.0, "rules: how far doors are opened [deg]"),
        Param("rope_points", 20, "rules: number of point targets of a rope letter"),
        Param("workspace_margin_m", 0.35, "workspace = the objects' bounds grown by this horizontally [m] (0.6 m "
              "above the highest); waypoints outside it are invalid"),
    ),
    services=(
        Endpoint("decompose_task", "contact_interfaces/srv/DecomposeTask",
                 "decompose an instruction over the perceived objects into sub-tasks", "-"),
    ),
)


class TaskDecomposerNode(Node):
    INTERFACE = INTERFACE

    def __init__(self) -> None:
        super().__init__(INTERFACE.node_name)
        declare_parameters(self, INTERFACE)
        try:
            self.decomposer = TaskDecomposer(config_from_parameters(read_parameters(self, INTERFACE)))
        except ValueError as exc:
            raise NodeStartError(str(exc)) from None
        self.requests = 0
        # One request at a time: an llm request may take long, and answers are recorded in order.
        serve = guarded_service(self._decompose, self.get_logger(), label=lambda: f"request {self.requests}",
                                lock=threading.Lock(), log_refusals=True)
        self.create_service(DecomposeTask, INTERFACE.service("decompose_task").name, serve)
        self.get_logger().info(f"backend {self.decomposer.config.backend} (fallback {self.decomposer.config.fallback})")

    def _decompose(self, request, response) -> str:
        self.requests += 1
        result = self.decomposer.decompose(request.instruction, objects_from_request(request))
        fill_response(response, result, request.objects.header.frame_id)
        self.get_logger().info(f"request {self.requests}: {request.instruction!r} -> {result.message}")
        return result.message


main = main_for(TaskDecomposerNode)


if __name__ == "__main__":
    raise SystemExit(main())

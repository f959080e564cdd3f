"""ROS ↔ the task core: node parameters → :class:`DecomposerConfig`, ``DecomposeTask`` request → perceived
objects, :class:`Result` → response (no rclpy; message packages only)."""

from __future__ import annotations

from typing import Any

import numpy as np

from contact_common.conversions import array_to_pose_array, cloud_to_points
from contact_common.errors import ContactError
from contact_interfaces.msg import SubTask as SubTaskMsg
from contact_planner.core.task.backend import DecomposerConfig, Result
from contact_planner.core.task.llm import LlmConfig
from contact_planner.core.task.rules import RulesConfig
from contact_planner.core.task.scene import Perceived

ROBOTS = ("flexiv_leap", "flexiv_allegro", "movo")


def config_from_parameters(p: dict) -> DecomposerConfig:
    """The node's parameters → :class:`DecomposerConfig` (raises ``ValueError`` for unusable values)."""
    return DecomposerConfig(
        backend=str(p["backend"]),
        fallback=str(p["llm_fallback"]),
        rules=RulesConfig(door_open_rad=float(np.radians(p["door_open_deg"])), rope_points=int(p["rope_points"])),
        llm=LlmConfig(base_url=str(p["llm_base_url"]), model=str(p["llm_model"]),
                      api_key_env=str(p["llm_api_key_env"]), timeout_s=float(p["llm_timeout_s"]),
                      max_attempts=int(p["llm_max_attempts"]), cache_dir=str(p["llm_cache_dir"]),
                      structured_output=bool(p["llm_structured_output"]), seed=int(p["llm_seed"])),
        workspace_margin_m=float(p["workspace_margin_m"]),
    )


def objects_from_request(request: Any) -> list[Perceived]:
    """The request's ``ObjectCloudArray`` → :class:`Perceived` objects (poses and boxes in their frame)."""
    if request.robot and request.robot not in ROBOTS:
        raise ContactError("INVALID_INPUT", f"robot {request.robot!r} is not one of {', '.join(ROBOTS)}")
    frame = request.objects.header.frame_id
    if not frame.strip():
        raise ContactError("UNKNOWN_FRAME", "objects.header.frame_id is empty: name the frame the objects (and the "
                           "returned waypoints) are in")
    out = []
    for i, o in enumerate(request.objects.objects):
        if frame and o.header.frame_id and o.header.frame_id != frame:
            raise ContactError("UNKNOWN_FRAME", f"object {o.id!r} is in {o.header.frame_id!r}, the array in "
                               f"{frame!r}; transform it first")
        p, q = o.pose.position, o.pose.orientation
        pose = np.array([p.x, p.y, p.z, q.x, q.y, q.z, q.w], dtype=float)
        size = np.array([o.size.x, o.size.y, o.size.z], dtype=float)
        if not (np.all(np.isfinite(pose)) and np.all(np.isfinite(size))) or np.linalg.norm(pose[3:]) < 1e-9:
            raise ContactError("INVALID_INPUT", f"object {o.id or i!r} has a non-finite pose or size, or a zero "
                               f"quaternion")
        points = None
        if o.cloud.width * o.cloud.height > 0:
            try:
                points = cloud_to_points(o.cloud).astype(np.float64)
            except ValueError as exc:
                raise ContactError("INVALID_INPUT", f"object {o.id!r}: its cloud cannot be read: {exc}") from None
        out.append(Perceived(o.id or f"object_{i}", o.label, pose, size, points, float(o.score)))
    return out


def fill_response(response: Any, result: Result, frame: str) -> Any:
    """Write a :class:`Result` into a ``DecomposeTask`` response (waypoints in ``frame``)."""
    response.reasoning = result.decomposition.reasoning
    response.backend_used = result.backend_used
    steps = []
    for s in result.decomposition.subtasks:
        m = SubTaskMsg()
        m.instruction, m.object_id, m.object_label, m.part = s.instruction, s.object_id, s.object_label, s.part
        m.object_type, m.region_prompt, m.target_shape = str(s.object_type), s.region_prompt, s.target_shape
        m.end_action = str(s.end_action)
        m.waypoints = array_to_pose_array(np.asarray(s.waypoints, dtype=float).reshape(-1, 7), frame)
        m.point_targets = [float(v) for p in s.point_targets for v in p]
        steps.append(m)
    response.subtasks = steps
    return response

"""The decomposition as data: pydantic models, and the JSON schema a language model is asked to fill.

Poses are ``[x, y, z, qx, qy, qz, qw]`` of the object frame in the robot base frame ([m], unit quaternion);
point targets are ``[x, y, z]`` [m] in the same frame.  The schema is strict (every field required, no other
field allowed), as OpenAI-compatible servers want it for ``response_format: json_schema``.
"""

from __future__ import annotations

import copy
from enum import StrEnum
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

OBJECT_TYPES = ("rigid", "articulated", "cloth", "rope", "plasticine")
DEFORMABLE_TYPES = ("cloth", "rope", "plasticine")
END_ACTIONS = ("hold", "release")


class ObjectType(StrEnum):
    rigid = "rigid"
    articulated = "articulated"
    cloth = "cloth"
    rope = "rope"
    plasticine = "plasticine"


class EndAction(StrEnum):
    hold = "hold"
    release = "release"


Pose7 = Annotated[list[float], Field(min_length=7, max_length=7,
                                     description="[x, y, z, qx, qy, qz, qw]: object frame in the base frame [m]")]
Point3 = Annotated[list[float], Field(min_length=3, max_length=3, description="[x, y, z] in the base frame [m]")]


class SubTask(BaseModel):
    """One step: what object (or part) moves where, and what the hand does at the end."""

    model_config = ConfigDict(extra="forbid", use_enum_values=True)

    instruction: str = Field(description="the step in words, e.g. 'open the microwave door'")
    object_id: str = Field(description="the id of the perceived object (or part) the step acts on")
    object_label: str = Field(description="that object's label")
    part: str = Field(description="the part grasped, e.g. 'the handle of the microwave door'; empty = whole object")
    object_type: ObjectType
    region_prompt: str = Field(description="text prompt of the manipulation region")
    waypoints: list[Pose7] = Field(description="rigid/articulated: sparse poses of the object frame; else empty")
    point_targets: list[Point3] = Field(description="deformables: target positions of points; else empty")
    target_shape: str = Field(description="deformables: e.g. the letter 'U'; else empty")
    end_action: EndAction


class Decomposition(BaseModel):
    """The whole answer: the reasoning, step by step, then the sub-tasks in order."""

    model_config = ConfigDict(extra="forbid", use_enum_values=True)

    reasoning: str = Field(description="step-by-step reasoning about the scene and the task, before the steps")
    subtasks: list[SubTask] = Field(description="the steps in order; empty only when nothing is to be done")


def decomposition_schema() -> dict[str, Any]:
    """The JSON schema of :class:`Decomposition`, strict: ``$ref`` s inlined, every object closed and complete."""
    schema = Decomposition.model_json_schema()
    defs = schema.pop("$defs", {})

    def inline(node: Any) -> Any:
        if isinstance(node, dict):
            if "$ref" in node:
                target = copy.deepcopy(defs[node["$ref"].rsplit("/", 1)[-1]])
                extra = {k: v for k, v in node.items() if k != "$ref"}
                return inline({**target, **extra})
            out = {k: inline(v) for k, v in node.items() if k != "title"}
            if out.get("type") == "object" and "properties" in out:
                out["additionalProperties"] = False
                out["required"] = list(out["properties"])
            return out
        if isinstance(node, list):
            return [inline(v) for v in node]
        return node

    return inline(schema)

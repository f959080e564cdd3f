"""What every deformable kind shares in its records: versions, hands, rounding, seeds and the fixed-point encoding."""

from __future__ import annotations

import hashlib
import json
from typing import Any

import numpy as np

DERIVE_VERSION = "deformable-1"  # bump when generate() or derive() change what a record means
HANDS = {"cloth": "kg3_gripper", "plasticine": "leap_hand", "rope": "leap_hand"}  # as in the reference's data
POSITION_STEP_M = 2.0**-14
QUATERNION_STEP = 1.0 / 32767.0
MIN_MOTION_M = 0.01  # an example whose largest point displacement is below this is rejected


def rounded(x: float, digits: int = 4) -> float:
    """Recipe and parameter values are rounded: they are the source of truth and must stay short in JSON."""
    return float(round(float(x), digits))


def record_meta(kind: str, recipe: dict[str, Any], seed: int, physics: dict[str, Any], action: dict[str, Any],
                **extra: Any) -> dict[str, Any]:
    """A record's ``meta``: generator, object id, recipe, seed, hand, physics and action, then ``extra``."""
    return {"generator": DERIVE_VERSION, "object_id": recipe_key(kind, recipe), "recipe": recipe, "seed": seed,
            "hand": HANDS[kind], "physics": physics, "action": action, **extra}


def node_arrays(initial: np.ndarray, final: np.ndarray, grasp: Any, displacement: np.ndarray) -> dict[str, np.ndarray]:
    """The arrays of a mesh-node record (cloth, plasticine): both node states, grasped nodes, gripper moves."""
    return {
        "nodes_initial": quantise_positions(initial),
        "nodes_final": quantise_positions(final),
        "grasp_nodes": np.asarray(grasp, dtype=np.int32),
        "gripper_displacement": displacement.astype(np.float32),
    }


def recipe_key(kind: str, recipe: dict[str, Any]) -> str:
    """A stable 16-hex-digit hash of a deformable recipe."""
    text = kind + ":" + json.dumps(recipe, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def seed_of(*parts: Any) -> int:
    return int(hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:8], 16)


def unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-12)


# ---------------------------------------------------------------------------------------------------------------
# Quantisation
# ---------------------------------------------------------------------------------------------------------------


def quantise_positions(x: np.ndarray) -> np.ndarray:
    """Metres → int16 fixed point (step 2⁻¹⁴ m); raises ValueError outside ±2 m."""
    q = np.round(np.asarray(x, dtype=np.float64) / POSITION_STEP_M)
    if np.any(np.abs(q) > 32767):
        raise ValueError("position outside the ±2 m range of the int16 encoding")
    return q.astype(np.int16)


def dequantise_positions(q: np.ndarray) -> np.ndarray:
    return q.astype(np.float64) * POSITION_STEP_M


def quantise_quaternions(q: np.ndarray) -> np.ndarray:
    return np.round(np.clip(np.asarray(q, dtype=np.float64), -1, 1) / QUATERNION_STEP).astype(np.int16)


def dequantise_quaternions(q: np.ndarray) -> np.ndarray:
    return unit(q.astype(np.float64) * QUATERNION_STEP)

"""Waypoint repair: an infeasible waypoint (in collision, or outside the position bounds) is replaced by the
nearest valid pose found by sampling around it.

Distance between poses is the largest displacement of an object point, ``|Δt| + ρ·θ`` (ρ the object's radius,
θ the rotation angle), so translating and rotating are compared in the same metres. Candidates are drawn in
growing balls — ring ``k`` of ``rings`` samples translations within ``k/rings · max_translation_m`` and rotation
vectors within ``k/rings · max_rotation_rad`` of the waypoint (first clamped into the bounds) — all of one ring
checked in one vectorised query; the closest valid candidate of the first ring that has any is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from contact_common.errors import ContactError
from contact_geometry.rotations import axis_angle_to_quaternion, quaternion_multiply, rotation_angle


@dataclass(frozen=True)
class RepairResult:
    pose: np.ndarray  # (7,) what is used for the waypoint
    repaired: bool
    translation_m: float  # how far the position moved
    rotation_rad: float  # how far the orientation turned


def _uniform_ball(rng: np.random.Generator, n: int, radius: float) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    v /= np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12)
    return v * (radius * np.cbrt(rng.random((n, 1))))


def repair_waypoint(
    pose: np.ndarray,
    bounds_lo: np.ndarray,
    bounds_hi: np.ndarray,
    states_valid,
    radius_m: float,
    rng: np.random.Generator,
    *,
    max_translation_m: float = 0.1,
    max_rotation_rad: float = 0.5,
    rings: int = 8,
    samples_per_ring: int = 128,
    name: str = "waypoint",
) -> RepairResult:
    """Return ``pose`` when it is in bounds and ``states_valid`` accepts it, else the nearest valid pose nearby.

    ``states_valid(poses (n, 7)) -> bool (n,)``. Raises ``ContactError(WAYPOINT_UNREACHABLE)`` when no candidate
    within the limits is valid.
    """
    pose = np.asarray(pose, dtype=np.float64).reshape(7)
    lo, hi = np.asarray(bounds_lo, dtype=np.float64), np.asarray(bounds_hi, dtype=np.float64)
    clamped = pose.copy()
    clamped[:3] = np.clip(pose[:3], lo, hi)
    moved = float(np.linalg.norm(clamped[:3] - pose[:3]))
    if states_valid(clamped[None])[0]:
        return RepairResult(clamped, moved > 0.0, moved, 0.0)
    for ring in range(1, rings + 1):
        frac = ring / rings
        cand = np.empty((samples_per_ring, 7))
        cand[:, :3] = np.clip(clamped[:3] + _uniform_ball(rng, samples_per_ring, frac * max_translation_m), lo, hi)
        turn = axis_angle_to_quaternion(_uniform_ball(rng, samples_per_ring, frac * max_rotation_rad))
        cand[:, 3:] = quaternion_multiply(clamped[3:], turn)  # turn about the object's own frame
        ok = states_valid(cand)
        if ok.any():
            cand = cand[ok]
            dt = np.linalg.norm(cand[:, :3] - pose[:3], axis=1)
            dr = rotation_angle(cand[:, 3:], pose[3:])
            best = int(np.argmin(dt + radius_m * dr))
            return RepairResult(cand[best], True, float(dt[best]), float(dr[best]))
    raise ContactError(
        "WAYPOINT_UNREACHABLE",
        f"{name} is in collision and no valid pose was found within {max_translation_m:g} m and "
        f"{max_rotation_rad:g} rad of it",
    )

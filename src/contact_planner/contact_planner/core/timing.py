"""Time parameterisation of a dense pose path under linear/angular velocity and acceleration limits.

The path is followed exactly (poses are not moved); each segment ``k`` (pose k → k+1) is traversed at a
constant velocity in ``Δt_k``. With ``v_k = Δp_k / Δt_k`` and ``ω_k = Δr_k / Δt_k`` (``Δr`` the segment's
rotation vector in the planning frame) the limits are, for every segment and every pose ``j``::

    |v_k| ≤ v_max,  |ω_k| ≤ ω_max
    |v_j − v_{j−1}| / ((Δt_{j−1} + Δt_j) / 2) ≤ a_max     (same for ω with α_max)

with the trajectory at rest before the first and after the last pose (``v_{−1} = v_m = 0``, ``Δt_{−1} = Δt_m =
0``). :func:`limit_ratios` evaluates exactly these finite differences, so the limits are checkable on the output.

The profile is trapezoidal along the path: a forward and a backward pass cap each segment's rate by what the
acceleration allows from its neighbour (``v² ≤ v_prev² + a (d_prev + d)``, ``v² ≤ a d / 2`` from rest),
corners cap the speed by ``v² ≤ a (d_prev + d) / (2 |u − u_prev|)``; what those closed forms do not settle
exactly is fixed by scaling down the rates around each violating pose (scaling every rate by λ scales every
acceleration by λ²), and a final uniform scale makes the limits hold to rounding.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from contact_geometry.rotations import quaternion_multiply
from contact_planner.core.geometry import as_poses


@dataclass(frozen=True)
class MotionLimits:
    max_linear_velocity: float = 0.25  # m/s
    max_angular_velocity: float = 1.0  # rad/s
    max_linear_acceleration: float = 0.5  # m/s²
    max_angular_acceleration: float = 2.0  # rad/s²

    def __post_init__(self) -> None:
        for name in ("max_linear_velocity", "max_angular_velocity", "max_linear_acceleration",
                     "max_angular_acceleration"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value}")


def segment_motions(poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per segment: translation ``(m, 3)`` and rotation vector in the planning frame ``(m, 3)``."""
    poses = as_poses(poses)
    dp = np.diff(poses[:, :3], axis=0)
    q0, q1 = poses[:-1, 3:], poses[1:, 3:]
    inv = q0 * np.array([-1.0, -1.0, -1.0, 1.0])
    rel = quaternion_multiply(q1, inv)  # world-frame rotation from q0 to q1
    rel = np.where(rel[:, 3:4] < 0, -rel, rel)
    s = np.linalg.norm(rel[:, :3], axis=1)
    angle = 2.0 * np.arctan2(s, rel[:, 3])
    axis = np.divide(rel[:, :3], s[:, None], out=np.zeros_like(rel[:, :3]), where=s[:, None] > 1e-15)
    return dp, axis * angle[:, None]


def limit_ratios(poses: np.ndarray, times: np.ndarray, limits: MotionLimits) -> dict[str, float]:
    """Largest finite-difference velocity/acceleration of a timed path, as a fraction of each limit."""
    poses = as_poses(poses)
    times = np.asarray(times, dtype=np.float64)
    if len(poses) < 2:
        return {"linear_velocity": 0.0, "angular_velocity": 0.0, "linear_acceleration": 0.0,
                "angular_acceleration": 0.0}
    dt = np.diff(times)
    if np.any(dt <= 0):
        raise ValueError("time_from_start must increase strictly")
    dp, dr = segment_motions(poses)
    out = {}
    for name, d, vmax, amax in (
        ("linear", dp, limits.max_linear_velocity, limits.max_linear_acceleration),
        ("angular", dr, limits.max_angular_velocity, limits.max_angular_acceleration),
    ):
        v = d / dt[:, None]
        out[f"{name}_velocity"] = float(np.linalg.norm(v, axis=1).max() / vmax)
        vv = np.vstack([np.zeros((1, 3)), v, np.zeros((1, 3))])
        tt = np.concatenate([[0.0], dt, [0.0]])
        tau = 0.5 * (tt[:-1] + tt[1:])
        a = np.linalg.norm(np.diff(vv, axis=0), axis=1) / tau
        out[f"{name}_acceleration"] = float(a.max() / amax)
    return out


def _vertex_ratio(x: np.ndarray, dp: np.ndarray, dr: np.ndarray, limits: MotionLimits) -> np.ndarray:
    """Per pose: the larger of |a|/a_max and |α|/α_max for segment rates ``x = 1/Δt``."""
    dt = 1.0 / x
    tt = np.concatenate([[0.0], dt, [0.0]])
    tau = 0.5 * (tt[:-1] + tt[1:])
    worst = np.zeros(len(tau))
    for d, amax in ((dp, limits.max_linear_acceleration), (dr, limits.max_angular_acceleration)):
        v = d * x[:, None]
        vv = np.vstack([np.zeros((1, 3)), v, np.zeros((1, 3))])
        worst = np.maximum(worst, np.linalg.norm(np.diff(vv, axis=0), axis=1) / (tau * amax))
    return worst


def time_parameterize(poses: np.ndarray, limits: MotionLimits) -> np.ndarray:
    """``time_from_start`` [s] per pose (0 at the first) for a path of distinct consecutive poses."""
    poses = as_poses(poses)
    n = len(poses)
    if n < 2:
        return np.zeros(n)
    dp, dr = segment_motions(poses)
    d = np.linalg.norm(dp, axis=1)
    e = np.linalg.norm(dr, axis=1)
    if np.any((d <= 0) & (e <= 0)):
        raise ValueError("time_parameterize needs distinct consecutive poses")
    vmax, wmax = limits.max_linear_velocity, limits.max_angular_velocity
    amax, bmax = limits.max_linear_acceleration, limits.max_angular_acceleration
    with np.errstate(divide="ignore"):
        cap = np.minimum(np.where(d > 0, vmax / d, np.inf), np.where(e > 0, wmax / e, np.inf))

    # Corners: v² ≤ a (d_prev + d) / (2 |Δu|), per component, applied to both segments at the corner.
    for length, vec, acc in ((d, dp, amax), (e, dr, bmax)):
        unit = np.divide(vec, length[:, None], out=np.zeros_like(vec), where=length[:, None] > 0)
        turn = np.linalg.norm(np.diff(unit, axis=0), axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            vcap = np.sqrt(acc * (length[:-1] + length[1:]) / (2.0 * turn))
        for side, seg_len in ((slice(None, -1), length[:-1]), (slice(1, None), length[1:])):
            with np.errstate(divide="ignore", invalid="ignore"):
                rate = np.where((seg_len > 0) & (turn > 1e-12), vcap / seg_len, np.inf)
            cap[side] = np.minimum(cap[side], rate)

    x = cap.copy()
    # Forward / backward trapezoid passes on each component's speed (closed form for collinear segments).
    m = len(x)
    for order in (range(m), range(m - 1, -1, -1)):
        prev_v = prev_w = 0.0
        prev_d = prev_e = 0.0
        for k in order:
            lim = x[k]
            if d[k] > 0:
                reach = prev_v * prev_v + amax * (prev_d + d[k]) if prev_d else 0.5 * amax * d[k]
                lim = min(lim, math.sqrt(reach) / d[k])
            if e[k] > 0:
                reach = prev_w * prev_w + bmax * (prev_e + e[k]) if prev_e else 0.5 * bmax * e[k]
                lim = min(lim, math.sqrt(reach) / e[k])
            x[k] = lim
            prev_v, prev_w, prev_d, prev_e = lim * d[k], lim * e[k], d[k], e[k]

    # Exact finite-difference limits: relax around violating poses, then a final uniform scale.
    for _ in range(4 * m + 10):
        ratio = _vertex_ratio(x, dp, dr, limits)
        worst = ratio.max()
        if worst <= 1.0:
            break
        scale = np.ones(m + 1)
        bad = ratio > 1.0
        scale[bad] = 0.999 / np.sqrt(ratio[bad])  # pose j touches segments j-1 and j
        seg_scale = np.minimum(scale[:-1], scale[1:])  # segment k lies between poses k and k+1
        x *= seg_scale
    ratio = _vertex_ratio(x, dp, dr, limits).max()
    x *= (1.0 - 1e-9) / math.sqrt(max(ratio, 1.0))  # the last step to "≤ 1", rounding included
    return np.concatenate([[0.0], np.cumsum(1.0 / x)])

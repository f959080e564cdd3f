"""A plain pure-Python RRT-Connect in SE(3) (Kuffner & LaValle 2000), the comparison for OMPL's C++ one in
``bench/planner.py``; it is not used by the planner itself.

Same algorithm and settings as OMPL's ``RRTConnect``: two trees grown alternately toward uniform samples
(positions uniform in the bounds, rotations uniform on SO(3)), each extension at most ``range_m`` in the SE(3)
distance ``|Δt| + w · θ/2``, then a greedy connect of the other tree toward the new vertex. Any validator with
``state_valid(pose)`` and ``check(a, b)`` (:mod:`contact_planner.core.motion`) plugs in.
"""

from __future__ import annotations

import time

import numpy as np

from contact_geometry.rotations import random_quaternions
from contact_planner.core.geometry import interpolate

TRAPPED, ADVANCED, REACHED = 0, 1, 2


class _Tree:
    def __init__(self, root: np.ndarray) -> None:
        self.poses = np.zeros((1024, 7))
        self.parent = np.zeros(1024, dtype=np.int64)
        self.poses[0] = root
        self.parent[0] = -1
        self.n = 1

    def add(self, pose: np.ndarray, parent: int) -> int:
        if self.n == len(self.poses):
            self.poses = np.vstack([self.poses, np.zeros_like(self.poses)])
            self.parent = np.concatenate([self.parent, np.zeros_like(self.parent)])
        self.poses[self.n] = pose
        self.parent[self.n] = parent
        self.n += 1
        return self.n - 1

    def path_to_root(self, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(self.poses[i].copy())
            i = int(self.parent[i])
        return out


def se3_distance(a: np.ndarray, many: np.ndarray, rotation_weight: float) -> np.ndarray:
    """OMPL's SE(3) distance from ``a`` to each row of ``many``: ``|Δt| + w · acos|qa · qb|``."""
    dt = np.linalg.norm(many[:, :3] - a[:3], axis=1)
    dot = np.abs(many[:, 3:] @ a[3:])
    return dt + rotation_weight * np.arccos(np.clip(dot, 0.0, 1.0))


class PythonRRTConnect:
    def __init__(self, validator, bounds_lo, bounds_hi, *, range_m: float = 0.0, rotation_weight: float = 1.0,
                 seed: int = 1) -> None:
        self.validator = validator
        self.lo, self.hi = np.asarray(bounds_lo, dtype=np.float64), np.asarray(bounds_hi, dtype=np.float64)
        self.w = float(rotation_weight)
        # OMPL's default range: 0.2 × the space's maximum extent (translation diagonal + w · π/2).
        self.range_m = range_m or 0.2 * (float(np.linalg.norm(self.hi - self.lo)) + self.w * np.pi / 2)
        self.rng = np.random.default_rng(seed)

    def _sample(self) -> np.ndarray:
        return np.concatenate([self.rng.uniform(self.lo, self.hi), random_quaternions(self.rng, 1)[0]])

    def _extend(self, tree: _Tree, target: np.ndarray) -> tuple[int, int]:
        d = se3_distance(target, tree.poses[: tree.n], self.w)
        near = int(np.argmin(d))
        if d[near] > self.range_m:
            new = interpolate(tree.poses[near], target, np.array([self.range_m / d[near]]))[0]
            status = ADVANCED
        else:
            new, status = target, REACHED
        if not self.validator.check(tree.poses[near], new):
            return TRAPPED, -1
        return status, tree.add(new, near)

    def solve(self, start: np.ndarray, goal: np.ndarray, time_s: float) -> np.ndarray | None:
        """Poses from start to goal, or None when ``time_s`` runs out."""
        deadline = time.perf_counter() + time_s
        a, b = _Tree(np.asarray(start, dtype=np.float64)), _Tree(np.asarray(goal, dtype=np.float64))
        a_is_start = True
        while time.perf_counter() < deadline:
            status, new = self._extend(a, self._sample())
            if status != TRAPPED:
                target = a.poses[new]
                status_b, last = ADVANCED, -1
                while status_b == ADVANCED:
                    status_b, idx = self._extend(b, target)
                    last = idx if idx >= 0 else last
                if status_b == REACHED:
                    half_a, half_b = a.path_to_root(new), b.path_to_root(last)
                    path = half_a[::-1] + half_b[1:]
                    return np.array(path if a_is_start else path[::-1])
            a, b = b, a
            a_is_start = not a_is_start
        return None

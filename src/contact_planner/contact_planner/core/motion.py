"""Motion validators: is the whole SE(3) motion between two valid poses collision-free, not just its samples?

- :class:`ClearanceMotionValidator` (for checkers that report clearance) — conservative advancement: along the
  motion ``a → b`` no object point moves more than ``D = |Δt| + ρ·θ`` (``ρ`` the object's radius, θ the rotation
  angle; :func:`~contact_planner.core.geometry.displacement_bound`), so a sub-motion whose end clearances
  ``c0 + c1 ≥ D_sub`` cannot collide anywhere in between. After a first even split, sub-motions that are not
  covered are halved (depth first, compiled: :func:`~.kernels.motion_valid`). A pose is *valid* when its
  clearance is at least ``resolution_m / 2``; so halving stops at sub-motions of ``resolution_m`` (then
  ``c0 + c1 ≥ resolution_m`` holds), and the result is a guarantee for every intermediate pose, not a sampled check.
  ``resolution_m`` is tied to the object's size (``PlannerConfig.motion_resolution_fraction``).
- :class:`SampledMotionValidator` (for yes/no checkers such as :class:`~.collision.FclCollisionChecker`) —
  poses every ``resolution_m`` of point displacement, each required to have clearance ``resolution_m / 2``,
  which again covers the motion between the samples.
"""

from __future__ import annotations

import math

import numpy as np

from contact_planner.core.geometry import as_poses, displacement_bound, interpolate

_MAX_FIRST_SPLIT = 32


class ClearanceMotionValidator:
    """Continuous validation of motions by conservative advancement on clearance lower bounds.

    The checker must report clearance and run the advancement itself (:meth:`.collision.CollisionChecker.
    motion_valid`, compiled): one call per motion, whatever the number of poses it needs.
    """

    def __init__(self, checker, radius_m: float, resolution_m: float, first_step_m: float = 0.02) -> None:
        if not checker.provides_clearance:
            raise ValueError("ClearanceMotionValidator needs a checker that reports clearance")
        self.checker = checker
        self.radius_m = float(radius_m)
        self.resolution_m = float(resolution_m)
        self.threshold = 0.5 * self.resolution_m  # clearance a valid pose must have
        self.first_step_m = float(first_step_m)  # point displacement between the samples of the first split
        self.motions = 0

    def state_valid(self, pose: np.ndarray) -> bool:
        return bool(self.checker.is_valid(pose, self.threshold)[0])

    def states_valid(self, poses: np.ndarray) -> np.ndarray:
        return self.checker.is_valid(as_poses(poses), self.threshold)

    def check(self, a: np.ndarray, b: np.ndarray) -> bool:
        """True when every pose of the interpolated motion ``a → b`` keeps clearance ≥ 0 and both ends are valid."""
        self.motions += 1
        a = np.ascontiguousarray(a, dtype=np.float64).reshape(7)
        b = np.ascontiguousarray(b, dtype=np.float64).reshape(7)
        return self.checker.motion_valid(a, b, self.radius_m, self.threshold, self.first_step_m, _MAX_FIRST_SPLIT)

    def check_path(self, poses: np.ndarray) -> int:
        """Index of the first pose whose state or incoming motion is invalid, or -1 when the path is valid."""
        poses = as_poses(poses)
        self.motions += max(0, len(poses) - 1)
        return self.checker.path_first_invalid(poses, self.radius_m, self.threshold, self.first_step_m,
                                               _MAX_FIRST_SPLIT)


class SampledMotionValidator:
    """Motions checked at poses ``resolution_m`` of point displacement apart (for yes/no checkers).

    ``threshold`` (default ``resolution_m / 2``) is the clearance each sample must have; with the default the
    motion between samples is covered too. The final re-check of a dense trajectory uses ``threshold = 0``: its
    poses lie on covered motions but not necessarily on the samples that covered them.
    """

    def __init__(self, checker, radius_m: float, resolution_m: float, threshold: float | None = None) -> None:
        self.checker = checker
        self.radius_m = float(radius_m)
        self.resolution_m = float(resolution_m)
        self.threshold = 0.5 * self.resolution_m if threshold is None else float(threshold)
        self.motions = 0

    def state_valid(self, pose: np.ndarray) -> bool:
        return bool(self.checker.is_valid(as_poses(pose), self.threshold)[0])

    def states_valid(self, poses: np.ndarray) -> np.ndarray:
        return self.checker.is_valid(as_poses(poses), self.threshold)

    def check(self, a: np.ndarray, b: np.ndarray) -> bool:
        self.motions += 1
        length = float(displacement_bound(a, b, self.radius_m)[0])
        n = max(1, math.ceil(length / self.resolution_m))
        return bool(self.checker.is_valid(interpolate(a, b, np.arange(1, n + 1) / n), self.threshold).all())

    def check_path(self, poses: np.ndarray) -> int:
        poses = as_poses(poses)
        if len(poses) and not self.state_valid(poses[0]):
            return 0
        for i in range(1, len(poses)):
            if not self.check(poses[i - 1], poses[i]):
                return i
        return -1

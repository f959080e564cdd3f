"""OMPL 2.0 glue: the SE(3) state space from the workspace, our validity checker and motion validator plugged
into ``SpaceInformation``, RRT-Connect through ``SimpleSetup`` for one start → goal problem, and OMPL's
``PathSimplifier``.

OMPL's Python API (2.0, nanobind): ``si.setStateValidityChecker(callable)``, ``ob.MotionValidator`` subclassed in
Python and set with ``si.setMotionValidator``; ``ou.RNG.setSeed`` seeds every OMPL random generator created after
it, which is what makes a request deterministic (planner, samplers and simplifier are created per request).
The simplifier is run with step limits, not a time limit, so its result does not depend on the machine's speed.

No reference cycle may pass through OMPL: a callback or a Python ``MotionValidator`` held by a
``SpaceInformation`` must not refer (through a closure, ``self`` or its class) back to that
``SpaceInformation``. Python's garbage collector cannot see references held on the C++ side, so such a cycle
is never freed, and nanobind reports every object in it as leaked when the interpreter exits. Callbacks here
capture only the collision checker and plain numbers; the validator class is defined once, at module level.
"""

from __future__ import annotations

import time

import numpy as np

from contact_geometry.rotations import rotation_angle

_OMPL = None
_MOTION_VALIDATOR = None


def ompl_modules():
    """``(ob, og, ou)``, imported on first use (not at import time); OMPL's console output is silenced."""
    global _OMPL
    if _OMPL is None:
        import ompl.base as ob
        import ompl.geometric as og
        import ompl.util as ou

        ou.setLogLevel(ou.LOG_NONE)  # "Random number generation already started" is expected on re-seeding
        _OMPL = (ob, og, ou)
    return _OMPL


def motion_validator(si, check):
    """An ``ob.MotionValidator`` for ``si`` whose ``checkMotion(s1, s2)`` is ``check(s1, s2)``.

    The class is made once (OMPL is imported lazily); its instances hold only ``check``, so ``si`` holding
    the validator makes no cycle (see the module docstring)."""
    global _MOTION_VALIDATOR
    if _MOTION_VALIDATOR is None:
        ob, _, _ = ompl_modules()

        class CallbackMotionValidator(ob.MotionValidator):
            def __init__(self, si, check) -> None:
                super().__init__(si)
                self._check = check

            def checkMotion(self, s1, s2) -> bool:
                return self._check(s1, s2)

        _MOTION_VALIDATOR = CallbackMotionValidator
    return _MOTION_VALIDATOR(si, check)


def seed_ompl(seed: int) -> None:
    """Seed every OMPL generator created from now on (OMPL refuses 0)."""
    _, _, ou = ompl_modules()
    ou.RNG.setSeed(max(1, int(seed)))


def state_to_pose(state) -> np.ndarray:
    r = state.rotation()
    return np.array([state.getX(), state.getY(), state.getZ(), r.x, r.y, r.z, r.w])


def pose_to_state(space, pose: np.ndarray):
    _ob, _, _ = ompl_modules()
    state = space.allocState()
    x, y, z, qx, qy, qz, qw = (float(v) for v in pose)
    state.setXYZ(x, y, z)
    rot = state.rotation()
    rot.x, rot.y, rot.z, rot.w = qx, qy, qz, qw
    return state


class OmplSetup:
    """One SE(3) ``SpaceInformation`` per request, with our checker and validator; a ``SimpleSetup`` per segment."""

    def __init__(self, bounds_lo: np.ndarray, bounds_hi: np.ndarray, validator, range_m: float = 0.0,
                 rotation_weight: float = 0.0) -> None:
        ob, _og, _ = ompl_modules()
        self.validator = validator
        self.space = ob.SE3StateSpace()
        bounds = ob.RealVectorBounds(3)
        for i in range(3):
            bounds.setLow(i, float(bounds_lo[i]))
            bounds.setHigh(i, float(bounds_hi[i]))
        self.space.setBounds(bounds)
        if rotation_weight > 0:  # SE(3) distance = |Δt| + w · (θ/2); OMPL's default w is 1
            self.space.setSubspaceWeight(1, float(rotation_weight))
        self.si = ob.SpaceInformation(self.space)
        self.si.setStateValidityChecker(lambda s: validator.state_valid(state_to_pose(s)))
        self._motion_validator = motion_validator(
            self.si, lambda s1, s2: validator.check(state_to_pose(s1), state_to_pose(s2))
        )
        self.si.setMotionValidator(self._motion_validator)
        self.si.setup()
        self.range_m = float(range_m)
        self._keep = [bounds]  # nanobind: keep Python-owned helpers alive as long as the space

    def solve(self, start: np.ndarray, goal: np.ndarray, time_s: float) -> tuple[np.ndarray | None, float]:
        """RRT-Connect from ``start`` to ``goal`` within ``time_s``; returns (poses or None, seconds)."""
        ob, og, _ = ompl_modules()
        ss = og.SimpleSetup(self.si)
        planner = og.RRTConnect(self.si)
        if self.range_m > 0:
            planner.setRange(self.range_m)
        ss.setPlanner(planner)
        s, g = pose_to_state(self.space, start), pose_to_state(self.space, goal)
        ss.setStartAndGoalStates(s, g)
        t0 = time.perf_counter()
        status = ss.solve(max(1e-3, float(time_s)))
        elapsed = time.perf_counter() - t0
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
            return None, elapsed
        path = ss.getSolutionPath()
        poses = np.array([state_to_pose(st) for st in path.getStates()])
        return poses, elapsed

    def simplify(self, poses: np.ndarray, max_steps: int = 0, smooth_steps: int = 3) -> np.ndarray:
        """OMPL ``PathSimplifier``: vertex reduction, partial shortcuts (per subspace), B-spline smoothing."""
        _, og, _ = ompl_modules()
        if len(poses) <= 2:
            return poses
        path = og.PathGeometric(self.si)
        states = [pose_to_state(self.space, p) for p in poses]
        for st in states:
            path.append(st)
        ps = og.PathSimplifier(self.si)
        ps.reduceVertices(path, max_steps)
        ps.partialShortcutPath(path, max_steps)
        ps.reduceVertices(path, max_steps)
        if smooth_steps > 0 and path.getStateCount() > 2:
            ps.smoothBSpline(path, smooth_steps)
            ps.reduceVertices(path, max_steps)
        ps.collapseCloseVertices(path)
        out = np.array([state_to_pose(st) for st in path.getStates()])
        # The simplifier keeps the end states, but write them back exactly (they are requested waypoints).
        out[0], out[-1] = poses[0], poses[-1]
        return out



class GeodesicSetup:
    """RRT-Connect in the SE(3) subspace where the orientation stays on the geodesic between the segment's ends.

    State ``(x, y, z, σ)``: the position, and how far along the start → goal rotation the object has turned,
    ``σ ∈ [0, ρ·Θ]`` in metres of point displacement (Θ the rotation angle between the ends, ρ the object's
    radius), so the Euclidean metric of this space is the displacement metric. A straight motion here is the
    SE(3) geodesic between its end poses (a sub-arc of a slerp is the slerp of its ends), so the same motion
    validator applies, and a path found here is an SE(3) path. Object transport rarely needs more rotation than
    the waypoints ask for; when it does, the planner falls back to the full SE(3) search.
    """

    def __init__(self, bounds_lo, bounds_hi, validator, start: np.ndarray, goal: np.ndarray, radius_m: float,
                 range_m: float = 0.0) -> None:
        ob, _og, _ = ompl_modules()
        self.start, self.goal = np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64)
        theta = float(rotation_angle(self.start[3:], self.goal[3:]))
        self.span = max(radius_m * theta, 1e-9)
        to_pose = self._pose_map(self.start, self.goal, self.span)  # holds no reference to self (no cycle)
        self.to_pose = to_pose
        self.space = ob.RealVectorStateSpace(4)
        bounds = ob.RealVectorBounds(4)
        for i in range(3):
            bounds.setLow(i, float(bounds_lo[i]))
            bounds.setHigh(i, float(bounds_hi[i]))
        bounds.setLow(3, 0.0)
        bounds.setHigh(3, self.span)
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        self.si.setStateValidityChecker(lambda s: validator.state_valid(to_pose(s)))
        self._motion_validator = motion_validator(self.si, lambda s1, s2: validator.check(to_pose(s1), to_pose(s2)))
        self.si.setMotionValidator(self._motion_validator)
        self.si.setup()
        self.range_m = float(range_m)
        self._keep = [bounds]

    @staticmethod
    def _pose_map(start: np.ndarray, goal: np.ndarray, span: float):
        """``state -> pose (7,)``: position from the state, orientation on the start → goal geodesic."""
        from contact_planner.core.kernels import pose_on_geodesic

        def to_pose(state) -> np.ndarray:
            return pose_on_geodesic(start, goal, state[3] / span, state[0], state[1], state[2])

        return to_pose

    def solve(self, time_s: float) -> tuple[np.ndarray | None, float]:
        ob, og, _ = ompl_modules()
        ss = og.SimpleSetup(self.si)
        planner = og.RRTConnect(self.si)
        if self.range_m > 0:
            planner.setRange(self.range_m)
        ss.setPlanner(planner)
        a, b = self.space.allocState(), self.space.allocState()
        for i in range(3):
            a[i], b[i] = float(self.start[i]), float(self.goal[i])
        a[3], b[3] = 0.0, self.span
        ss.setStartAndGoalStates(a, b)
        t0 = time.perf_counter()
        status = ss.solve(max(1e-3, float(time_s)))
        elapsed = time.perf_counter() - t0
        if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
            return None, elapsed
        poses = np.array([self.to_pose(st) for st in ss.getSolutionPath().getStates()])
        poses[0], poses[-1] = self.start, self.goal
        return poses, elapsed

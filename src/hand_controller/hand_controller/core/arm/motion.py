"""Collision-free arm motion in joint space: the straight line when it is free, else OMPL's RRT-Connect.

Used for the arm's free-space moves (the pre-grasp phase): the scene in a kitchen rarely leaves the straight
joint-space line from the arm's current configuration to the pre-grasp free (the hand sweeps over the plate in
front of the object, an elbow dips into the table). :func:`free_joint_path` checks the line first at every
``resolution_rad`` of joint motion; when it collides, RRT-Connect searches the arm's joint space (bounds: the
description's joint limits) with the same check (``check(q_arm) -> bool``, True = free) on its states and,
through OMPL's discrete motion validator, on its motions at the same resolution; the path is shortcut and then
interpolated so that no two consecutive configurations are more than ``resolution_rad`` apart (a spline through
them stays within millimetres of the checked segments). Deterministic for a seed (OMPL's generator is seeded
before each search).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np

from contact_common.errors import ContactError


def _ompl():
    import ompl.base as ob
    import ompl.geometric as og
    import ompl.util as ou

    ou.setLogLevel(ou.LOG_NONE)
    return ob, og, ou


def line_collision(check: Callable[[np.ndarray], bool], qa: np.ndarray, qb: np.ndarray, resolution_rad: float
                   ) -> int | None:
    """The first step ``k`` of ``n`` (every ``resolution_rad`` of the largest joint's motion) where the straight
    line ``qa → qb`` is not free, or None when it is free throughout."""
    n = max(1, math.ceil(np.abs(qb - qa).max() / resolution_rad))
    for k in range(n + 1):
        if not check(qa + (qb - qa) * (k / n)):
            return k
    return None


def densify(path: np.ndarray, resolution_rad: float) -> np.ndarray:
    """``path`` with configurations inserted so that consecutive ones differ by ≤ ``resolution_rad`` per joint."""
    out = [path[0]]
    for a, b in itertools.pairwise(path):
        n = max(1, math.ceil(np.abs(b - a).max() / resolution_rad))
        out.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    return np.array(out)


def free_joint_path(check: Callable[[np.ndarray], bool], qa: np.ndarray, qb: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray, *, resolution_rad: float = 0.05, time_s: float = 2.0, seed: int = 0
                    ) -> np.ndarray:
    """(M, n) arm configurations from ``qa`` to ``qb`` (both included), every step free by ``check``.

    The straight line (two rows) when it is free; else RRT-Connect within ``time_s``. Raises IN_COLLISION when
    an end is not free or no path was found in time."""
    qa, qb = np.asarray(qa, dtype=float), np.asarray(qb, dtype=float)
    if line_collision(check, qa, qb, resolution_rad) is None:
        return np.vstack([qa, qb])
    for name, q in (("start", qa), ("goal", qb)):
        if not check(q):
            raise ContactError("IN_COLLISION", f"the arm's {name} configuration itself collides")
    ob, og, ou = _ompl()
    n = len(qa)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(min(lower[i], qa[i], qb[i])))
        bounds.setHigh(i, float(max(upper[i], qa[i], qb[i])))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    si.setStateValidityChecker(lambda s: bool(check(np.array([s[i] for i in range(n)]))))
    si.setStateValidityCheckingResolution(resolution_rad / max(space.getMaximumExtent(), 1e-9))
    si.setup()
    ou.RNG.setSeed(max(1, int(seed) + 1))
    ss = og.SimpleSetup(si)
    ss.setPlanner(og.RRTConnect(si))
    start, goal = space.allocState(), space.allocState()
    for i in range(n):
        start[i], goal[i] = float(qa[i]), float(qb[i])
    ss.setStartAndGoalStates(start, goal)
    status = ss.solve(max(1e-3, float(time_s)))
    if status.getStatus() != ob.PlannerStatus.EXACT_SOLUTION or not ss.haveExactSolutionPath():
        raise ContactError("IN_COLLISION", f"no collision-free arm path found within {time_s:g} s "
                                           "(RRT-Connect in joint space)")
    ss.simplifySolution(min(1.0, float(time_s)))
    path = ss.getSolutionPath()
    states = np.array([[st[i] for i in range(n)] for st in path.getStates()])
    states[0], states[-1] = qa, qb
    return densify(states, resolution_rad)

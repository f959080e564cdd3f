"""Contact wrenches and friction cones: the one implementation contact selection and grasp refinement share.

Conventions: a contact's frame is a rotation whose third column is the *inward* normal (into the object); a
contact force pushes into the object. Wrenches are ``[F; τ]`` with τ about the origin of the positions given,
non-dimensionalised as ``[F; τ / L]`` by a length scale L (metres) where forces and torques are compared, and
normalised to norm 1 so residuals are relative. The linearised friction pyramid has ``facets`` sides inscribed
in the Coulomb cone of coefficient μ. ROS-free; numpy, scipy (NNLS) and cvxpy (the bounded program).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass
class ForceSolution:
    forces: np.ndarray  # (k, 3) world-frame contact forces [N] (pushing into the object)
    residual: float  # |G f - w| / |w| (0 = realised exactly)
    status: str


def contact_frames(inward_normals: np.ndarray) -> np.ndarray:
    """(k, 3, 3) rotations whose third column is the inward normal (first two: a deterministic tangent basis)."""
    n = inward_normals / np.linalg.norm(inward_normals, axis=1, keepdims=True)
    helper = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, helper)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    t2 = np.cross(n, t1)
    return np.stack([t1, t2, n], axis=2)


def grasp_matrix(positions: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """G (6, 3k): stacked local contact forces → [force; torque about the origin] (positions in consistent units)."""
    k = len(positions)
    g = np.zeros((6, 3 * k))
    for i in range(k):
        p = positions[i]
        skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
        g[:3, 3 * i:3 * i + 3] = frames[i]
        g[3:, 3 * i:3 * i + 3] = skew @ frames[i]
    return g


def unit_wrench(wrench: np.ndarray, length_scale: float) -> tuple[np.ndarray, float]:
    """``[F, τ / L]`` scaled to norm 1 (unchanged when zero), and its norm before scaling."""
    w = np.asarray(wrench, dtype=np.float64).copy()
    w[3:] /= length_scale
    norm = float(np.linalg.norm(w))
    return (w / norm if norm >= 1e-12 else w), norm


def pyramid_generators(positions: np.ndarray, inward_normals: np.ndarray, friction: float, length_scale: float,
                       facets: int = 8) -> np.ndarray:
    """(k, 6, facets): the wrench ``[F; τ / L]`` of each edge of each contact's linearised friction pyramid.

    The pyramid is :class:`FrictionConeProgram`'s: ``cos θ_j fx + sin θ_j fy ≤ μ cos(π / facets) fz`` with
    ``θ_j = 2πj / facets``, whose edges lie at the angles ``θ_j + π / facets`` with tangential magnitude ``μ``
    per unit normal force, so the contact forces it allows are exactly the non-negative combinations of these
    edges. ``positions (k, 3)`` metres relative to the point the torque is taken about, ``inward_normals (k, 3)``
    in the same frame, ``length_scale`` L metres (torques and positions are divided by it).
    """
    phi = (np.arange(facets) + 0.5) * 2.0 * np.pi / facets
    mu = max(0.0, float(friction))
    edges = np.stack([mu * np.cos(phi), mu * np.sin(phi), np.ones(facets)], axis=1)  # (facets, 3), local
    frames = contact_frames(np.asarray(inward_normals, dtype=np.float64))
    force = np.einsum("kij,fj->kfi", frames, edges)  # (k, facets, 3), world
    torque = np.cross(np.asarray(positions, dtype=np.float64)[:, None, :] / length_scale, force)
    return np.concatenate([force, torque], axis=2).transpose(0, 2, 1)


def stacked_generators(generators: np.ndarray) -> np.ndarray:
    """(k, 6, F) generators → the (6, k F) matrix whose non-negative combinations are the contacts' wrenches."""
    return generators.transpose(1, 0, 2).reshape(6, -1)


def pyramid_residual(positions: np.ndarray, inward_normals: np.ndarray, wrench: np.ndarray, friction: float,
                     length_scale: float, facets: int = 8) -> float:
    """min ‖G f − w‖ / ‖w‖ over forces in the contacts' friction pyramids, without a bound on the normal force.

    A fast screen for :class:`FrictionConeProgram` (same pyramid, same non-dimensionalisation, arguments as its
    :meth:`~FrictionConeProgram.solve`; about 10-30 µs): non-negative least squares over the pyramids' edge
    generators (:func:`pyramid_generators`). It ignores the program's bounds on the normal force, so with the
    default ``f_min = 0`` it is at most the program's residual, and equal to it where ``f_max`` does not bind.
    1 without contacts, 0 for a zero wrench.
    """
    from scipy.optimize import nnls

    w, norm = unit_wrench(wrench, length_scale)
    if norm < 1e-12:
        return 0.0
    if len(positions) == 0:
        return 1.0
    gens = pyramid_generators(positions, inward_normals, friction, length_scale, facets)
    return float(nnls(stacked_generators(gens), w)[1])


def pyramid_solution(generators: np.ndarray, unit_wrench: np.ndarray,
                     program: FrictionConeProgram) -> ForceSolution | None:
    """The non-negative least-squares forces of ``generators (k, 6, F)`` (:func:`pyramid_generators`) for
    ``unit_wrench``, as the :class:`ForceSolution` ``program`` would give, or None when they break its
    normal-force bounds (then the program must be solved). Each edge carries unit normal force, so a contact's
    normal force is the sum of its edge weights."""
    from scipy.optimize import nnls

    k, _, facets = generators.shape
    if k == 0:
        return None
    weights, residual = nnls(stacked_generators(generators), unit_wrench)
    weights = weights.reshape(k, facets)
    normal = weights.sum(axis=1)
    if (normal > program.f_max).any() or (normal < program.f_min).any():
        return None
    forces = np.einsum("kif,kf->ki", generators[:, :3, :], weights)
    return ForceSolution(forces, min(float(residual), 1.0), "nnls")


def greedy_contacts(generators: np.ndarray, unit_wrench: np.ndarray, max_contacts: int,
                    tolerance: float) -> tuple[np.ndarray, float]:
    """Forward selection of contacts realising ``unit_wrench``: (chosen indices, ascending; their pyramid residual).

    ``generators (M, 6, F)``: the candidates' :func:`pyramid_generators`, in priority order (hottest first);
    ``unit_wrench (6,)`` the target ``[F, τ / L]`` of norm 1. The first contact is the best single one; each
    next one is the candidate that lowers the non-negative least-squares residual most, up to ``max_contacts``,
    stopping as soon as the residual is at most ``tolerance`` (fewer contacts are better) or no candidate lowers
    it. Residuals at or below ``tolerance`` count as equal, and equal residuals go to the earlier candidate.
    Empty only without candidates.
    """
    from scipy.optimize import nnls

    m = len(generators)
    chosen: list[int] = []
    residual = math.inf  # the first contact is taken even when it cannot help at all
    while len(chosen) < min(max_contacts, m) and residual > tolerance:
        base = stacked_generators(generators[chosen])
        best, best_residual = -1, residual
        for i in range(m):
            if i in chosen:
                continue
            r = float(nnls(np.concatenate([base, generators[i]], axis=1), unit_wrench)[1])
            if max(r, tolerance) < max(best_residual, tolerance) - 1e-12:  # 1e-12: rounding is no improvement
                best, best_residual = i, r
                if r <= tolerance:
                    break  # no later (cooler) candidate can beat it: at the tolerance, the earlier one wins
        if best < 0:
            break
        chosen.append(best)
        residual = best_residual
    return np.sort(np.array(chosen, np.int64)), (residual if chosen else 1.0)


class FrictionConeProgram:
    """min ‖G f − w‖² over local contact forces f, each in a linearised friction cone with a bounded normal force.

    Each contact's force ``(fx, fy, fz)`` in its frame (z = inward normal) satisfies the ``facets``-sided pyramid
    inscribed in the Coulomb cone, ``cos θ_j fx + sin θ_j fy ≤ μ cos(π / facets) fz``, and ``f_min ≤ fz ≤ f_max``.
    The wrench is non-dimensionalised (torque / L, positions / L) and normalised, so ``f_max`` is in units of
    the wrench's size and the residual is relative. One cvxpy problem per contact count is compiled (DPP) on
    first use and re-solved with new parameters after that (about 1 ms with Clarabel).
    """

    def __init__(self, facets: int = 8, f_min: float = 0.0, f_max: float = 10.0, solver: str = "CLARABEL"):
        self.facets, self.f_min, self.f_max, self.solver = facets, f_min, f_max, solver
        self._problems: dict[int, tuple] = {}

    def _problem(self, k: int):
        if k not in self._problems:
            import cvxpy as cp

            f = cp.Variable(3 * k)
            g = cp.Parameter((6, 3 * k))
            w = cp.Parameter(6)
            mu = cp.Parameter(nonneg=True)
            theta = np.arange(self.facets) * 2.0 * np.pi / self.facets
            tang = np.zeros((self.facets * k, 3 * k))
            normal = np.zeros((self.facets * k, 3 * k))
            pick = np.zeros((k, 3 * k))
            for i in range(k):
                rows = slice(i * self.facets, (i + 1) * self.facets)
                tang[rows, 3 * i] = np.cos(theta)
                tang[rows, 3 * i + 1] = np.sin(theta)
                normal[rows, 3 * i + 2] = math.cos(math.pi / self.facets)
                pick[i, 3 * i + 2] = 1.0
            constraints = [tang @ f <= mu * (normal @ f), pick @ f >= self.f_min, pick @ f <= self.f_max]
            problem = cp.Problem(cp.Minimize(cp.sum_squares(g @ f - w)), constraints)
            self._problems[k] = (problem, f, g, w, mu)
        return self._problems[k]

    def solve(self, positions: np.ndarray, inward_normals: np.ndarray, wrench: np.ndarray, friction: float,
              length_scale: float) -> ForceSolution:
        """Contact forces realising ``wrench`` ([F, τ], τ about the positions' origin) as well as possible.

        ``positions (k, 3)`` metres, relative to the point the torque is taken about; ``length_scale`` L metres.
        The returned forces realise ``wrench`` scaled to ``|[F, τ / L]| = 1``.
        """
        import cvxpy as cp

        k = len(positions)
        w, norm = unit_wrench(wrench, length_scale)
        if k == 0 or norm < 1e-12:
            return ForceSolution(np.zeros((k, 3)), 1.0 if norm >= 1e-12 else 0.0, "no contacts" if k == 0 else "zero")
        frames = contact_frames(np.asarray(inward_normals, dtype=np.float64))
        g_mat = grasp_matrix(np.asarray(positions, dtype=np.float64) / length_scale, frames)
        problem, f, g, wp, mu = self._problem(k)
        g.value, wp.value, mu.value = g_mat, w, max(0.0, float(friction))
        try:
            problem.solve(solver=self.solver)
        except cp.error.SolverError:
            problem.solve(solver="OSQP", eps_abs=1e-9, eps_rel=1e-9, max_iter=50_000, polish=True)
        if f.value is None:
            return ForceSolution(np.zeros((k, 3)), 1.0, str(problem.status))
        local = np.asarray(f.value).reshape(k, 3)
        residual = float(np.linalg.norm(g_mat @ local.reshape(-1) - w))
        world = np.einsum("kij,kj->ki", frames, local)
        return ForceSolution(world, min(residual, 1.0), str(problem.status))

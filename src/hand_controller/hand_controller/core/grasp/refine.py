"""Wrench-based refinement (WBR): palm pose (free flyer) + finger joints moved until the fingertips touch the
object where their contact forces, inside the friction pyramids, realise the target wrench.

One iteration at configuration q (docs/REFERENCE.md §3.5, with the reference's SOCPs replaced by one QP):

(a) contact geometry (:class:`~hand_controller.core.grasp.cloud.ObjectCloud`): every collision sphere's
    nearest cloud point, inward normal n, signed distance s and its gradient g; a fingertip's contact point
    c = p − s g (the foot of its sphere centre p on the surface), its contact frame from n;
(b) the force problem: the contacts' friction-pyramid generators (``contact_geometry.wrench.pyramid_generators``,
    the code contact selection uses) and the forces realising the unit wrench — the non-negative least squares of
    ``contact_geometry.wrench.pyramid_solution``, or ``FrictionConeProgram`` where that breaks its normal-force
    bounds; its residual ‖G f − w‖ (relative) decides success;
(c) the step QP in x = (dq, λ) — dq the step in q's tangent space, λ ≥ 0 the pyramid-edge weights of the next
    forces (so f + df = E λ stays in the pyramids by construction), per contact Σλ in [f_min, f_max]:
      minimise  ‖W λ + D dq − w‖² / σ_w²  +  Σ_tips (s + gᵀJ dq − s*)² / σ_d²
                + Σ_penetrating (r − s − gᵀJ dq)² / σ_p²  +  ε_q ‖dq‖²  +  ε_λ ‖λ‖²
    with D the wrench's derivative along the contact motion (torque arm of the tangential slide
    (I − n nᵀ) J dq, and the contact frame turning with the surface normal by the shape operator), s* the middle
    of the contact band; subject to (hard, all satisfied by dq = 0, so the QP is always feasible): no link sphere
    goes deeper than it is now nor into the object if it is out (s + gᵀJ dq ≥ min(s, r)), no sphere pair of two
    fingers closer than r_a + r_b + 3 mm that is not already closer, joint limits, and the step bounds
    |dq| ≤ 0.1 (rad; the root's translation ≤ 2 cm).
(d) q ← q ⊕ dq (``pin.integrate``).

The QP is dense (22 + 8k variables for LEAP, a few dozen rows: only the spheres near the object and the
closest sphere pairs of each finger pair) and solved by DAQP through qpsolvers (ProxQP when DAQP fails); its
matrices are built with numpy each iteration from one ``computeJointJacobians`` pass — no modelling layer, no
program compiled per iteration. Success is checked before each
step: wrench residual ≤ ``residual_tol`` (0.05), every fingertip's sphere-centre distance in the hand's
contact band, no link sphere deeper than 1 mm, joints within limits.

Obstacles (the request's scene: the table the object stands on, its neighbours; :class:`Obstacles`) enter as
more non-penetration rows of every hand sphere, palm and fingertips included, with the clearance from the
nearest obstacle ball instead of the object's signed distance; a sphere more than 1 mm inside one fails the
success check like one inside the object.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from contact_geometry.wrench import FrictionConeProgram, pyramid_generators, pyramid_solution, stacked_generators
from hand_controller.core.grasp.cloud import ObjectCloud, Obstacles
from hand_controller.core.grasp.model import GraspHand


@dataclass(frozen=True)
class RefineConfig:
    max_iterations: int = 100
    residual_tol: float = 0.05  # relative wrench residual for success
    penetration_tol_m: float = 0.001  # deepest allowed link-sphere penetration for success
    facets: int = 8
    f_min: float = 0.0  # normal force bounds per contact, in units of the target wrench's size
    f_max: float = 10.0
    step_joint: float = 0.1  # |dq| bound: joints and root rotation [rad]
    step_root_m: float = 0.02  # root translation [m]
    sigma_wrench: float = 0.02
    sigma_distance_m: float = 0.002
    sigma_penetration_m: float = 0.002
    reg_q: float = 0.05
    reg_force: float = 1e-3
    collision_margin_m: float = 0.005  # spheres nearer than r + this get a non-penetration row
    self_margin_m: float = 0.02  # finger sphere pairs nearer than r_a + r_b + this get a row
    self_clearance_m: float = 0.003
    pairs_per_finger_pair: int = 3  # finger-finger rows: the closest sphere pairs of each pair of fingers
    slack_m: float = 1e-4  # the hard rows allow this much worsening per step (dq = 0 strictly feasible)
    solver: str = "daqp"
    fallback_solvers: tuple[str, ...] = ("proxqp",)  # tried in turn when the first fails


@dataclass
class State:
    """Evaluation of one configuration (object frame; forces in units of the target wrench's size)."""

    q: np.ndarray
    tips: np.ndarray  # (k, 3) fingertip sphere centres
    tip_jac: np.ndarray  # (k, 3, nv)
    normals: np.ndarray  # (k, 3) inward normals at the contacts
    distances: np.ndarray  # (k,) sphere-centre signed distances
    contacts: np.ndarray  # (k, 3) contact points c = p + s n
    cloud_index: np.ndarray  # (k,)
    forces: np.ndarray  # (k, 3) world, unit-wrench units
    residual: float
    penetration: float  # deepest link sphere [m] (0 = none)
    in_band: bool
    in_limits: bool
    centres: np.ndarray = field(repr=False, default=None)
    jac: np.ndarray = field(repr=False, default=None)
    sdist: np.ndarray = field(repr=False, default=None)
    sgrad: np.ndarray = field(repr=False, default=None)  # signed-distance gradients (outward)
    generators: np.ndarray = field(repr=False, default=None)
    scene_penetration: float = 0.0  # deepest hand sphere inside an obstacle [m] (0 = none; in ``penetration`` too)
    odist: np.ndarray = field(repr=False, default=None)  # every sphere's clearance from the obstacles [m]
    ograd: np.ndarray = field(repr=False, default=None)  # its gradient (unit)

    def success(self, cfg: RefineConfig) -> bool:
        return (self.residual <= cfg.residual_tol and self.in_band and self.penetration <= cfg.penetration_tol_m
                and self.in_limits)


class Problem:
    """One refinement problem: hand, object, the contacts' fingers and the target wrench (unit, about the cloud's
    centroid, torque / L); ``obstacles``: what every hand sphere (palm and fingers) must stay out of, with the
    same rows as the object's non-penetration (pushed out when inside, never deeper)."""

    def __init__(self, hand: GraspHand, cloud: ObjectCloud, fingers: tuple[str, ...], unit_wrench: np.ndarray,
                 friction: float, length_scale: float, cfg: RefineConfig, obstacles: Obstacles | None = None) -> None:
        self.hand, self.cloud, self.fingers, self.cfg, self.obstacles = hand, cloud, fingers, cfg, obstacles
        self.w = np.asarray(unit_wrench, dtype=np.float64)
        self.mu, self.L = float(friction), float(length_scale)
        self.program = FrictionConeProgram(facets=cfg.facets, f_min=cfg.f_min, f_max=cfg.f_max)
        fidx = [hand.finger_names.index(f) for f in fingers]
        self.tip_spheres = hand.tip_sphere_index[fidx]
        self.checked = np.flatnonzero(hand.spheres.object_check)
        lo, hi = hand.band
        self.s_target = float(np.clip(hand.tip_radius, lo + 0.25 * (hi - lo), hi - 0.25 * (hi - lo)))

    # ----------------------------------------------------------------------------------------------- evaluation

    def evaluate(self, q: np.ndarray, jacobians: bool = True) -> State:
        hand, cloud, cfg = self.hand, self.cloud, self.cfg
        if jacobians:
            centres, jac = hand.jacobians(q)
        else:
            centres, jac = hand.sphere_centres(q), None
        idx, normal, sdist, grad = cloud.query_gradient(centres)
        t = self.tip_spheres
        tips, n, s = centres[t], normal[t], sdist[t]
        contacts = tips - s[:, None] * grad[t]  # the foot of the sphere centre on the surface
        rel = contacts - cloud.centroid
        gens = pyramid_generators(rel, n, self.mu, self.L, cfg.facets)
        sol = pyramid_solution(gens, self.w, self.program)
        if sol is None:
            sol = self.program.solve(rel, n, self.w * np.r_[np.ones(3), np.full(3, self.L)], self.mu, self.L)
        radii = hand.spheres.radius[self.checked]
        pen = float(np.max(np.maximum(radii - sdist[self.checked], 0.0), initial=0.0))
        odist = ograd = None
        scene_pen = 0.0
        if self.obstacles is not None:
            odist, ograd = self.obstacles.clearance(centres)
            scene_pen = float(np.max(np.maximum(hand.spheres.radius - odist, 0.0), initial=0.0))
        lo, hi = hand.band
        joints = q[7:]
        return State(q=q, tips=tips, tip_jac=None if jac is None else jac[t], normals=n, distances=s,
                     contacts=contacts, cloud_index=idx[t], forces=sol.forces, residual=float(sol.residual),
                     penetration=max(pen, scene_pen), in_band=bool(np.all((s >= lo - 1e-9) & (s <= hi + 1e-9))),
                     in_limits=bool(np.all((joints >= hand.lower - 1e-9) & (joints <= hand.upper + 1e-9))),
                     centres=centres, jac=jac, sdist=sdist, sgrad=grad, generators=gens,
                     scene_penetration=scene_pen, odist=odist, ograd=ograd)

    # ---------------------------------------------------------------------------------------------------- step

    def step(self, st: State) -> np.ndarray | None:
        """The QP step dq (nv,), or None when the solver fails."""
        from qpsolvers import solve_qp

        hand, cfg, cloud = self.hand, self.cfg, self.cloud
        nv, k, nf = hand.nv, len(self.fingers), cfg.facets
        nx = nv + k * nf
        # Wrench rows: W λ + D dq − w.
        wg = stacked_generators(st.generators)  # (6, k nf)
        d = np.zeros((6, nv))
        for i in range(k):
            n, f, c = st.normals[i], st.forces[i], (st.contacts[i] - cloud.centroid) / self.L
            proj = np.eye(3) - np.outer(n, n)
            jt = proj @ st.tip_jac[i]  # tangential slide of the contact point
            kmat = cloud.shape_operator(int(st.cloud_index[i]))
            # The frame turns by ω = n × dn, dn = K dc: the force turns with it, dF = ω × F.
            a = -_skew(f) @ _skew(n) @ kmat @ jt
            d[:3] += a
            d[3:] += -_skew(f) @ jt / self.L + _skew(c) @ a
        rows = [np.hstack([d, wg]) / cfg.sigma_wrench]
        rhs = [(self.w) / cfg.sigma_wrench]
        # Tip distance rows: s + gᵀ J dq → s* (nj = −gᵀ J).
        nj = -np.einsum("ki,kij->kj", st.sgrad[self.tip_spheres], st.tip_jac)
        rows.append(np.hstack([-nj, np.zeros((k, k * nf))]) / cfg.sigma_distance_m)
        rhs.append((self.s_target - st.distances) / cfg.sigma_distance_m)
        # Penetration: spheres in the object (or an obstacle) get pushed out; near ones may not go in.
        ch = self.checked
        r = hand.spheres.radius[ch]
        s = st.sdist[ch]
        near = s < r + cfg.collision_margin_m
        ch, r, s = ch[near], r[near], s[near]
        nJ = -np.einsum("mi,mij->mj", st.sgrad[ch], st.jac[ch])  # ds = gᵀ J dq = −nJ dq
        if st.odist is not None:
            ro = hand.spheres.radius
            near_o = np.flatnonzero(st.odist < ro + cfg.collision_margin_m)
            r, s = np.concatenate([r, ro[near_o]]), np.concatenate([s, st.odist[near_o]])
            nJ = np.vstack([nJ, -np.einsum("mi,mij->mj", st.ograd[near_o], st.jac[near_o])])
        inside = s < r
        if inside.any():
            rows.append(np.hstack([nJ[inside], np.zeros((inside.sum(), k * nf))]) / cfg.sigma_penetration_m)
            rhs.append((s[inside] - r[inside]) / cfg.sigma_penetration_m)
        a_mat = np.vstack(rows)
        b_vec = np.concatenate(rhs)
        p_mat = a_mat.T @ a_mat
        p_mat[np.arange(nv), np.arange(nv)] += cfg.reg_q
        p_mat[np.arange(nv, nx), np.arange(nv, nx)] += cfg.reg_force
        q_vec = -a_mat.T @ b_vec
        g_rows, h_rows = [], []
        if len(s):  # nᵀJ dq ≤ s − min(s, r)
            g_rows.append(np.hstack([nJ, np.zeros((len(s), k * nf))]))
            h_rows.append(s - np.minimum(s, r) + cfg.slack_m)
        # Finger-finger clearance.
        pa, pb = hand.pairs[:, 0], hand.pairs[:, 1]
        delta = st.centres[pa] - st.centres[pb]
        dist = np.linalg.norm(delta, axis=1)
        need = hand.spheres.radius[pa] + hand.spheres.radius[pb]
        close = dist < need + cfg.self_margin_m
        if close.sum() > 0:  # per pair of fingers, only its closest sphere pairs (the others are shadowed)
            gap = dist - need
            ga, gb = hand.spheres.group[pa], hand.spheres.group[pb]
            key = np.where(close, ga * 64 + gb, -1)
            order = np.lexsort((gap, key))
            ranked = np.zeros(len(key), dtype=int)
            first = np.r_[True, key[order][1:] != key[order][:-1]]
            start = np.maximum.accumulate(np.where(first, np.arange(len(order)), 0))
            ranked[order] = np.arange(len(order)) - start
            close &= ranked < cfg.pairs_per_finger_pair
        if close.any():
            u = delta[close] / np.maximum(dist[close, None], 1e-9)
            jrel = st.jac[pa[close]] - st.jac[pb[close]]
            uj = np.einsum("mi,mij->mj", u, jrel)  # d(dist) = uᵀ (Ja − Jb) dq ≥ min(dist, need + clearance) − dist
            lim = np.minimum(dist[close], need[close] + cfg.self_clearance_m) - dist[close]
            g_rows.append(np.hstack([-uj, np.zeros((close.sum(), k * nf))]))
            h_rows.append(cfg.slack_m - lim)
        # Normal-force bounds: f_min ≤ Σ λ ≤ f_max per contact.
        sel = np.zeros((k, nx))
        for i in range(k):
            sel[i, nv + i * nf:nv + (i + 1) * nf] = 1.0
        g_rows.append(sel)
        h_rows.append(np.full(k, cfg.f_max))
        if cfg.f_min > 0:
            g_rows.append(-sel)
            h_rows.append(np.full(k, -cfg.f_min))
        g_mat = np.vstack(g_rows)
        h_vec = np.concatenate(h_rows)
        lb = np.zeros(nx)
        ub = np.full(nx, np.inf)
        lb[:nv], ub[:nv] = -cfg.step_joint, cfg.step_joint
        lb[:3], ub[:3] = -cfg.step_root_m, cfg.step_root_m
        joints = st.q[7:]
        lb[6:nv] = np.maximum(lb[6:nv], np.minimum(hand.lower - joints, 0.0))
        ub[6:nv] = np.minimum(ub[6:nv], np.maximum(hand.upper - joints, 0.0))
        ub[nv:] = cfg.f_max
        for solver in (cfg.solver, *(s for s in cfg.fallback_solvers if s != cfg.solver)):
            x = solve_qp(p_mat, q_vec, g_mat, h_vec, lb=lb, ub=ub, solver=solver, **_SOLVER_OPTIONS.get(solver, {}))
            if x is not None and np.all(np.isfinite(x)):
                return x[:nv]
        return None


# A failing DAQP solve otherwise runs to 10 000 active-set iterations (~0.5 s): give up early and fall back.
_SOLVER_OPTIONS = {"daqp": {"iter_limit": 300}, "proxqp": {"max_iter": 300}}


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


@dataclass
class Outcome:
    state: State
    status: str  # "success", "max_iterations", "solver_failure"
    iterations: int
    time_s: float
    history: list[float] = field(default_factory=list)  # residual per iteration


def refine(problem: Problem, q0: np.ndarray) -> Outcome:
    """Run the loop from ``q0`` for at most ``cfg.max_iterations`` steps; stops at the first successful state."""
    t0 = time.perf_counter()
    cfg, hand = problem.cfg, problem.hand
    q = q0.copy()
    q[7:] = np.clip(q[7:], hand.lower, hand.upper)
    history = []
    st = problem.evaluate(q)
    for it in range(cfg.max_iterations + 1):
        history.append(st.residual)
        if st.success(cfg):
            return Outcome(st, "success", it, time.perf_counter() - t0, history)
        if it == cfg.max_iterations:
            break
        dq = problem.step(st)
        if dq is None:
            return Outcome(st, "solver_failure", it, time.perf_counter() - t0, history)
        q = hand.integrate(st.q, dq)
        q[7:] = np.clip(q[7:], hand.lower, hand.upper)
        st = problem.evaluate(q)
    return Outcome(st, "max_iterations", cfg.max_iterations, time.perf_counter() - t0, history)

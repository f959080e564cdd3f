"""The grasp-refinement core behind ``refine_grasp``: request → validated problem → one of three methods →
result. ROS-free; frames and units as ``contact_interfaces/srv/RefineGrasp`` (everything in the object cloud's
frame, metres, newtons, radians).

Methods (:data:`METHODS`, the Table I comparison):

- ``wbr``: finger assignment (:mod:`.assignment`), then the wrench-based refinement (:mod:`.refine`) of the
  best ``candidates`` (3) in score order, stopping at the first success; otherwise the candidate whose final
  state is best (residual + penetration + band error) is returned.
- ``no_wbr``: the network's contacts as given, the best assignment's Kabsch palm pose and per-finger IK onto the
  contacts, no refinement: its state is evaluated as is.
- ``baseline``: no wrench reasoning: from the best assignment's palm pose with every finger at the open pose,
  the assigned fingers close along the straight joint-space line from the open pose to their closed pose (every
  joint at the limit on the side that moves the fingertip along the hand's approach direction at the open pose;
  joints that barely move the tip that way stay open), in 50 equal steps, each finger stopping at the first
  step where its fingertip sphere's centre is within the contact band's upper bound of the object (or when one
  of its other link spheres touches it); forces are then solved for the contacts it ends at.

Obstacles (``scene_points``: the support and the neighbours, as perceived) are kept to those within
:data:`SCENE_REACH_M` of the object; every hand sphere must stay out of them (:class:`.cloud.Obstacles`): the
assignment also tries palm directions away from them (:func:`.assignment.palm_directions`) and scores a
candidate's rest pose down by how deep it goes into them, ``wbr`` re-ranks the best :data:`OBSTACLE_SCREEN` by
that depth at their starting configurations and tries up to ``candidates`` + 3 of them, and the refinement keeps
the spheres out as it keeps them out of the object.

All three are judged by the same criterion (:meth:`.refine.State.success`). Target wrench: ``[F N, τ N·m]`` about
the object frame's origin; internally moved to the cloud's centroid and non-dimensionalised by the length scale
L (default: the cloud's bounding radius about its centroid) and normalised, so the residual is relative and the
forces come out per unit of ``|[F, τ_c / L]|``; the result's forces are those times that norm, i.e. newtons for
the wrench given (pass the object's real load, e.g. its weight, to get real forces). Joint torques: τ = Jᵀ F per
finger, J the contact point's linear Jacobian over the finger's joints, F the force the fingertip applies;
the hand's own gravity is ignored.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from contact_common.errors import ContactError
from contact_description.hands import HAND_NAMES
from hand_controller.core.grasp.assignment import Candidate, candidates, initial_configuration
from hand_controller.core.grasp.cloud import ObjectCloud, Obstacles
from hand_controller.core.grasp.model import GraspHand, grasp_hand
from hand_controller.core.grasp.refine import Outcome, Problem, RefineConfig, State, refine

METHODS = ("wbr", "no_wbr", "baseline")
MAX_CONTACTS = 4
DEFAULT_FRICTION = 0.5
# Largest Coulomb coefficient a request may give: real contacts stay below ~2; mu = 1e300 overflowed the friction
# cones and held the QP solvers for 20-45 s per request (found by bench/fuzz.py).
MAX_FRICTION = 10.0
# Largest target wrench components a request may ask for: a 1e300 N wrench overflowed the fingertip forces and
# torques to inf in a "successful" grasp (found by bench/fuzz.py).
MAX_FORCE_N = 1e4
MAX_TORQUE_NM = 1e3
# Scene points farther than this from the object's cloud cannot meet the hand (a LEAP Hand spans ~0.25 m) [m].
SCENE_REACH_M = 0.3
# With obstacles, this many assignments are screened by their starting configuration (:func:`_clear_first`).
OBSTACLE_SCREEN = 12


@dataclass
class GraspRequest:
    """What ``refine_grasp`` asks for (RefineGrasp.srv, in the object cloud's frame)."""

    points: np.ndarray  # (N, 3) object cloud [m]
    normals: np.ndarray  # (N, 3) outward unit normals
    hand: str
    contact_points: np.ndarray  # (k, 3), 1 ≤ k ≤ 4 [m]
    target_wrench: np.ndarray | None = None  # (6,) [F N, τ N·m about the frame origin]; None/zero: from forces
    contact_forces: np.ndarray | None = None  # (k, 3) [N], optional
    heat: np.ndarray | None = None  # (N,) predicted per-point heat, optional (assignment scoring)
    friction: float = DEFAULT_FRICTION
    method: str = "wbr"
    max_iterations: int = 100
    seed: int = 0  # accepted for the interface: the core draws no random numbers (deterministic for any seed)
    length_scale: float | None = None  # L [m]; None: the cloud's bounding radius
    scene_points: np.ndarray | None = None  # (M, 3) obstacles the hand must stay clear of [m]; None/empty = none


@dataclass
class GraspResult:
    """RefineGrasp's response fields, one to one (object frame; m, N, N·m, rad, s)."""

    success: bool
    status: str  # "success", "max_iterations", "solver_failure", "not_refined" (no_wbr), "closed" (baseline)
    method: str
    palm_pose: np.ndarray  # (4, 4) the hand root link in the object frame
    joint_names: tuple[str, ...]
    joint_positions: np.ndarray  # (J,)
    fingertip_points: np.ndarray  # (k, 3) contact points on the object (fingertip sphere centre's foot)
    fingertip_forces: np.ndarray  # (k, 3) world forces the fingertips apply [N]
    fingers: tuple[str, ...]  # finger per contact
    joint_torques: np.ndarray  # (J,) τ = Jᵀ F [N m], joint_names order, hand gravity ignored
    wrench_residual: float  # |G f − w| / |w|
    max_penetration: float  # [m]
    iterations: int  # of the returned candidate's refinement
    solve_time: float  # [s], the whole request (validation, assignment, every candidate tried)
    tip_distances: np.ndarray = field(default_factory=lambda: np.zeros(0))  # sphere-centre distances [m]
    in_band: bool = False
    error_code: int = 0  # 0 on success, NO_FEASIBLE_GRASP (410) otherwise
    candidates_tried: int = 1
    total_iterations: int = 0  # over every candidate tried
    # (4, 4) the hand's palm link (``palm_frame`` of config/hands, e.g. the LEAP's palm_lower) in the object frame:
    # the hand root link of the robot models (config/robots drop the hand URDF's empty root frame), so this is
    # the pose ExecuteGrasp's palm_pose wants; palm_pose @ (the palm link in the URDF root, a fixed transform)
    palm_link_pose: np.ndarray = field(default_factory=lambda: np.eye(4))

    @property
    def palm_xyz_quat(self) -> np.ndarray:
        """(7,) xyz + quaternion xyzw of :attr:`palm_pose`."""
        return GraspHand.pose_q(self.palm_pose, np.zeros(0))


@dataclass
class Validated:
    hand: GraspHand
    cloud: ObjectCloud
    contacts: np.ndarray
    outward: np.ndarray  # at the contacts
    unit_wrench: np.ndarray
    wrench_norm: float
    length_scale: float
    friction: float
    heat: np.ndarray | None
    obstacles: Obstacles | None = None


def validate(req: GraspRequest) -> Validated:
    """Checks and normalises a request; raises ContactError (INVALID_INPUT, UNKNOWN_HAND, INVALID_CONTACTS)."""
    from contact_geometry.wrench import unit_wrench

    if req.hand not in HAND_NAMES:
        raise ContactError("UNKNOWN_HAND", f"unknown hand {req.hand!r}; hands: {', '.join(HAND_NAMES)}")
    if req.method not in METHODS:
        raise ContactError("INVALID_INPUT", f"unknown method {req.method!r}; methods: {', '.join(METHODS)}")
    if not 0 <= int(req.max_iterations) <= 10_000:
        raise ContactError("INVALID_INPUT", f"max_iterations must be in 0..10000, got {req.max_iterations}")
    pts = np.asarray(req.points, dtype=np.float64)
    nrm = np.asarray(req.normals, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 16:
        raise ContactError("INVALID_INPUT", f"object cloud must be (N >= 16, 3) points, got shape {pts.shape}")
    if nrm.shape != pts.shape:
        raise ContactError("INVALID_INPUT", f"normals shape {nrm.shape} differs from points {pts.shape}")
    if not (np.isfinite(pts).all() and np.isfinite(nrm).all()):
        raise ContactError("INVALID_INPUT", "object cloud has NaN or infinite points or normals")
    if (np.linalg.norm(nrm, axis=1) < 1e-6).any():
        raise ContactError("INVALID_INPUT", "object cloud has zero normals")
    mu = float(req.friction)
    if not (np.isfinite(mu) and 0 < mu <= MAX_FRICTION):
        raise ContactError("INVALID_INPUT", f"friction must be a Coulomb coefficient mu in (0, {MAX_FRICTION:g}], got "
                           f"{req.friction}")
    hand = grasp_hand(req.hand)
    c = np.asarray(req.contact_points, dtype=np.float64).reshape(-1, 3) if req.contact_points is not None else \
        np.zeros((0, 3))
    kmax = min(MAX_CONTACTS, len(hand.finger_names))
    if not 1 <= len(c) <= kmax:
        raise ContactError("INVALID_CONTACTS", f"{len(c)} contacts given; {req.hand} takes 1..{kmax}")
    if not np.isfinite(c).all():
        raise ContactError("INVALID_INPUT", "contact points have NaN or infinite coordinates")
    cloud = ObjectCloud(pts, nrm)
    d, idx = cloud.tree.query(c)
    tol = max(0.005, 3.0 * cloud.spacing)
    off = np.flatnonzero(d > tol)
    if len(off):
        raise ContactError("INVALID_CONTACTS", f"contacts {off.tolist()} are off the object surface (nearest cloud "
                                               f"point {d[off].max() * 1e3:.1f} mm away, tolerance {tol * 1e3:.1f} mm)")
    if len(np.unique(idx)) < len(idx):
        raise ContactError("INVALID_CONTACTS", "two contacts share one surface point")
    heat = None
    if req.heat is not None and len(req.heat):
        heat = np.asarray(req.heat, dtype=np.float64).reshape(-1)
        if len(heat) != len(pts) or not np.isfinite(heat).all():
            raise ContactError("INVALID_INPUT", f"heat must be {len(pts)} finite values, got {len(heat)}")
    wrench = np.zeros(6) if req.target_wrench is None else np.asarray(req.target_wrench, dtype=np.float64).ravel()
    if wrench.shape != (6,) or not np.isfinite(wrench).all():
        raise ContactError("INVALID_INPUT", "target wrench must be 6 finite values [F, tau]")
    if np.linalg.norm(wrench) < 1e-12 and req.contact_forces is not None and len(req.contact_forces):
        forces = np.asarray(req.contact_forces, dtype=np.float64).reshape(-1, 3)
        if forces.shape != c.shape or not np.isfinite(forces).all():
            raise ContactError("INVALID_CONTACTS", f"contact forces must be {len(c)} finite 3-vectors")
        wrench = np.concatenate([forces.sum(axis=0), np.cross(c, forces).sum(axis=0)])
    if np.linalg.norm(wrench) < 1e-12:
        raise ContactError("INVALID_INPUT", "target wrench is zero (and no contact forces imply one)")
    if np.abs(wrench[:3]).max() > MAX_FORCE_N or np.abs(wrench[3:]).max() > MAX_TORQUE_NM:
        raise ContactError("INVALID_INPUT", f"target wrench {wrench.tolist()} is beyond what a hand applies "
                           f"(|F| components <= {MAX_FORCE_N:g} N, |tau| <= {MAX_TORQUE_NM:g} N m)")
    scale = cloud.radius if req.length_scale is None else float(req.length_scale)
    if not np.isfinite(scale) or scale <= 0:
        raise ContactError("INVALID_INPUT", f"length scale must be > 0, got {req.length_scale}")
    about_centroid = np.concatenate([wrench[:3], wrench[3:] - np.cross(cloud.centroid, wrench[:3])])
    unit, norm = unit_wrench(about_centroid, scale)
    return Validated(hand, cloud, c, -cloud.inward[idx], unit, norm, scale, mu, heat, _obstacles(req, cloud))


def _obstacles(req: GraspRequest, cloud: ObjectCloud) -> Obstacles | None:
    if req.scene_points is None or len(req.scene_points) == 0:
        return None
    pts = np.asarray(req.scene_points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ContactError("INVALID_INPUT", f"scene points must be (M, 3), got shape {pts.shape}")
    if not np.isfinite(pts).all():
        raise ContactError("INVALID_INPUT", "scene cloud has NaN or infinite points")
    near = np.linalg.norm(pts - cloud.centroid, axis=1) <= cloud.radius + SCENE_REACH_M
    return Obstacles(pts[near]) if near.any() else None


def refine_grasp(req: GraspRequest, config: RefineConfig | None = None, candidates_kept: int = 3) -> GraspResult:
    """Serve one request with ``req.method``. Raises ContactError for bad input; an unsuccessful grasp is a
    result with ``success`` False and ``error_code`` NO_FEASIBLE_GRASP."""
    t0 = time.perf_counter()
    v = validate(req)
    cfg = config or RefineConfig()
    cfg = RefineConfig(**{**cfg.__dict__, "max_iterations": int(req.max_iterations)})
    keep = (candidates_kept + (3 if v.obstacles is not None else 0)) if req.method == "wbr" else 1
    if v.obstacles is not None and req.method == "wbr":
        cands = _clear_first(v, candidates(v.hand, v.cloud, v.contacts, v.outward, v.heat, keep=OBSTACLE_SCREEN,
                                           obstacles=v.obstacles))[:keep]
    else:
        cands = candidates(v.hand, v.cloud, v.contacts, v.outward, v.heat, keep=keep, obstacles=v.obstacles)
    best: tuple[float, Outcome, Candidate] | None = None
    tried, total = 0, 0
    for cand in cands:
        tried += 1
        problem = Problem(v.hand, v.cloud, cand.fingers, v.unit_wrench, v.friction, v.length_scale, cfg,
                          v.obstacles)
        if req.method != "baseline":
            initial_configuration(v.hand, cand, v.contacts + v.hand.tip_radius * v.outward)
        if req.method == "wbr":
            out = refine(problem, cand.q)
        elif req.method == "no_wbr":
            st = problem.evaluate(cand.q)
            out = Outcome(st, "success" if st.success(cfg) else "not_refined", 0, 0.0)
        else:
            st = problem.evaluate(close_fingers(problem, cand))
            out = Outcome(st, "success" if st.success(cfg) else "closed", 0, 0.0)
        total += out.iterations
        merit = _merit(problem, out.state)
        if best is None or merit < best[0]:
            best = (merit, out, cand)
        if out.status == "success":
            break
    _, out, cand = best
    res = _result(req, v, cand, out, time.perf_counter() - t0, cfg)
    res.candidates_tried, res.total_iterations = tried, total
    return res


def _clear_first(v: Validated, cands: list[Candidate]) -> list[Candidate]:
    """``cands`` re-ranked by their starting configurations (fingers by IK on the contacts, the others open):
    the assignment score less the deepest any hand sphere goes into the obstacles there (per 5 mm)."""
    hand, targets = v.hand, v.contacts + v.hand.tip_radius * v.outward
    ranked = []
    for cand in cands:
        q, _ = initial_configuration(hand, cand, targets)
        clear, _ = v.obstacles.clearance(hand.sphere_centres(q))
        depth = float(np.max(hand.spheres.radius - clear, initial=0.0))
        ranked.append((cand.score - max(depth, 0.0) / 0.005, cand))
    ranked.sort(key=lambda rc: -rc[0])  # stable
    return [c for _, c in ranked]


def _merit(problem: Problem, st: State) -> float:
    """Lower is better: success first, then residual + penetration (per mm) + band error (per mm)."""
    lo, hi = problem.hand.band
    band_err = float(np.sum(np.maximum(lo - st.distances, 0) + np.maximum(st.distances - hi, 0)))
    return (0.0 if st.success(problem.cfg) else 10.0) + st.residual + 1e3 * (st.penetration + band_err)


def close_fingers(problem: Problem, cand: Candidate, steps: int = 50) -> np.ndarray:
    """The baseline's configuration (see the module docstring)."""
    hand = problem.hand
    q = hand.pose_q(cand.root, hand.open_joints.copy())
    approach = cand.root[:3, :3] @ hand.hand.approach
    _, jac = hand.jacobians(q)
    closed = q.copy()
    for name in cand.fingers:
        tip = hand.tip_sphere_index[hand.finger_names.index(name)]
        gain = approach @ jac[tip]  # (nv,) tip motion along the approach per joint velocity
        for qi, vi in zip(hand.finger_q[name], hand.finger_v[name]):
            j = qi - 7
            if abs(gain[vi]) > 0.01:  # m/rad: joints that close the finger
                closed[qi] = hand.upper[j] if gain[vi] > 0 else hand.lower[j]
    moving = {name: True for name in cand.fingers}
    current = q.copy()
    hi = hand.band[1]
    group = hand.spheres.group
    for step in range(1, steps + 1):
        trial = current.copy()
        for name in cand.fingers:
            if moving[name]:
                idx = hand.finger_q[name]
                trial[idx] = q[idx] + step / steps * (closed[idx] - q[idx])
        centres = hand.sphere_centres(trial)
        _, _, s = problem.cloud.query(centres)
        for name in cand.fingers:
            if not moving[name]:
                continue
            f = hand.finger_names.index(name)
            tip = hand.tip_sphere_index[f]
            links = (group == f) & hand.spheres.object_check
            touching = s[tip] <= hi or bool(np.any(s[links] <= hand.spheres.radius[links]))
            current[hand.finger_q[name]] = trial[hand.finger_q[name]]
            if touching:
                moving[name] = False
        if not any(moving.values()):
            break
    return current


def _result(req: GraspRequest, v: Validated, cand: Candidate, out: Outcome, elapsed: float,
            cfg: RefineConfig) -> GraspResult:
    import pinocchio as pin

    from contact_common.errors import error_code

    hand, st = v.hand, out.state
    forces_n = st.forces * v.wrench_norm
    # τ = Jᵀ F at the contact points, over each finger's joints.
    pin.computeJointJacobians(hand.model, hand.data, st.q)
    pin.updateFramePlacements(hand.model, hand.data)
    torques = np.zeros(hand.nv)
    for i, name in enumerate(cand.fingers):
        fid = int(hand.tip_frames[hand.finger_names.index(name)])
        j6 = pin.getFrameJacobian(hand.model, hand.data, fid, pin.LOCAL_WORLD_ALIGNED)
        r = st.contacts[i] - hand.data.oMf[fid].translation
        jc = j6[:3] + _cross_cols(j6[3:], r)
        cols = hand.finger_v[name]
        torques[cols] += jc[:, cols].T @ forces_n[i]
    ok = st.success(cfg)
    return GraspResult(
        success=ok, status=out.status, method=req.method, palm_pose=hand.root_transform(st.q),
        joint_names=hand.joint_names, joint_positions=st.q[7:].copy(), fingertip_points=st.contacts.copy(),
        fingertip_forces=forces_n, fingers=cand.fingers, joint_torques=torques[6:], wrench_residual=st.residual,
        max_penetration=st.penetration, iterations=out.iterations, solve_time=elapsed,
        tip_distances=st.distances.copy(), in_band=st.in_band, error_code=0 if ok else error_code("NO_FEASIBLE_GRASP"),
        palm_link_pose=hand.root_transform(st.q) @ palm_in_root(hand))


def palm_in_root(hand: GraspHand) -> np.ndarray:
    """(4, 4) the hand's palm link in its URDF root frame (fixed joints only lie between them)."""
    h = hand.hand
    return h.frame_placements(h.open_pose)[h.model.getFrameId(h.spec.palm_frame)]


def _cross_cols(jw: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Columns ω_j × r (3, nv): the linear velocity at offset r from a frame moving with angular columns jw."""
    return np.cross(jw.T, r).T

"""Rigid contact examples: the seed's hierarchical sampling (paper, section II.A) for one scaled object.

For one object (a recipe at a scale) and one hand, :func:`generate` repeats:

1. **palm pose** facing the object: a random cloud point ``s`` with normal ``n``; the hand's approach axis
   along ``-n`` tilted by up to ``approach_tilt_deg``, a random roll about it, the palm centre a random
   standoff back from ``s`` along the approach. For the parallel gripper (``palm_sampler="antipodal"``) the
   jaws' closing line instead runs through ``s`` and the cloud point where ``-n`` leaves the object, with a
   random approach perpendicular to it (random palm poses almost never put two surface points on the line
   of two prismatic jaws). The palm must not penetrate the object.
2. **per-finger IK** towards nearby surface points: the contact targets ``p + r_tip n`` of the cloud that lie
   within ``reach_tol_m`` of the finger's precomputed workspace samples are tried in random order, each with
   damped-least-squares IK (:func:`~contact_description.hands.solve_finger_ik`) from the nearest workspace sample;
   a solution counts when its tip is within the IK tolerance (``max(ik_tol_m, ik_tol_spacing ×`` cloud point
   spacing``)``, which lets 1-DoF fingers, whose tips move on a curve, touch the nearest cloud point) and the
   finger's links do not penetrate the object.
3. **combination**: 1–4 contact fingers (grippers: 2, or 2–3 for the KG-3) out of those with solutions; the
   others stay open and must be collision-free; tips may not overlap.
4. **forces** inside the friction cones: μ ~ U(mu_range) per example, per contact a normal force
   U(0.1, 1) N along the inward normal and a tangential force μ fₙ √U at a uniform angle;
5. the **wrench** sum about the object origin (the centre of mass) and the **motion** of
   :func:`~contact_net.core.example.rigid_motion` for a maximum displacement of U(0.1, 0.3) × the object size;
6. the **region mask**: all ones with probability 0.5, else the K-means regions containing the contacts and
   their neighbours (decided here, built in :func:`derive`);
7. **validation** in pybullet (:mod:`contact_net.core.synthesis.validate`); disagreeing examples are dropped.

**Query groups** (``RigidConfig.group_sets > 1`` or ``force_closure_fraction > 0``; the default is one set per
record, as above): one *query* is an object, a hand, a friction coefficient and a wrench (hence a motion), and
several distinct contact sets of that hand may realise it (other palm poses, other finger subsets). A group starts
from an *anchor* set sampled as in steps 1-3; its wrench is

- *random* (the default): the anchor's friction-cone forces of step 4, summed as in step 5;
- *force closure* (a share ``force_closure_fraction`` of the queries, drawn per query and kept until one is made
  or ``closure_tries`` attempts failed; for hands that can touch with 3 or more
  fingers; the reference's ``force_closure`` subset): the anchor uses the hand's largest contact count (4 for
  the LEAP hand) and must be force closure (:func:`is_force_closure`); the wrench is a uniformly random direction
  of ``[F, τ / L]`` (L = the object's scale), its forces solved by the friction-cone program
  (:class:`~contact_geometry.wrench.FrictionConeProgram`) and scaled to a largest normal force of
  U(``normal_force_range_n``) N. Such wrenches need coordinated contacts, where a random one is often realised by
  any single push.

A *pool* of up to ``group_attempts`` further contact sets is sampled (steps 1-3; those the same as the anchor
dropped), and the query's wrench is, of ``group_wrench_candidates`` drawn as above for the anchor, the one that the
most pool sets can realise (non-negative least squares over their friction pyramids, a 30 µs screen; ties to the
first drawn): queries are thus biased towards wrenches that several hand configurations can produce, which are the
ones where there is something to choose between. A pool set then joins the group when it differs from every set
already in it (:func:`contact_net.core.network.quality.same_set` at ``group_distinct`` × the cloud's half-size, the
radius of the quality metrics), the friction-cone program realises the query's wrench with it to a relative residual
of at most ``group_residual``, each of its contacts pushes at least ``min_force_share`` of its largest normal force
(no idle finger), and pybullet agrees with the query's motion (step 7). Every set is one record: the same
``wrench``, ``mu`` and ``max_displacement_m``, its own palm pose, joints, contacts and forces; the region mask is
all ones (a mask built from one set's regions would make the sets' queries differ). The meta adds ``group`` (index
of the query in its task), ``group_set`` (0 = the anchor), ``group_size`` and ``query`` (``"random"`` or
``"force_closure"``); records without these keys are one-set records, and derive the same way. A derived example's
``source`` ends in ``#<attempt>`` (the query) and, in a group, ``.<group_set>``.

Penetration checks: the hand's links are represented by surface points (~8 mm apart, on the visual
meshes), tested against the object's exact signed distance (Open3D ray-casting scene, ~5 µs per point) after a
bounding-box cull. Points near a contact tip (within ``tip_radius + pad_margin_m``) may be up to
``pad_tol_m`` inside (the fingertip pad deforms there), all others ``penetration_tol_m``. Finger–finger
collisions other than overlapping tips are not checked.

Sharing: the object model (mesh, ray-casting scene, cloud, normals, regions, k-NN graph, inertia) is built
once per (recipe, scale, cloud seed) and memoised in-process (:func:`object_model`); so is the hand
(:func:`~contact_description.hands.load_hand`). :func:`derive` rebuilds an :class:`Example` from a record alone
through the same memoised object model.

Frames: the object frame (origin at the centre of mass, metres); ``palm_pose`` is the hand's URDF root frame
in the object frame, ``[x, y, z, qx, qy, qz, qw]``.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import sparse
from scipy.optimize import nnls
from scipy.spatial.transform import Rotation

from contact_description.hands import load_hand, require_trainable, solve_finger_ik
from contact_geometry.config import from_dict
from contact_geometry.mass import hull_inertia
from contact_geometry.wrench import (
    FrictionConeProgram,
    pyramid_generators,
    pyramid_residual,
    stacked_generators,
    unit_wrench,
)
from contact_net.core import surface
from contact_net.core.example import MASS, MAX_CONTACTS, N_POINTS, Example, physics_vector, rigid_motion
from contact_net.core.network.quality import same_set
from contact_net.core.record import GenResult, Record
from contact_net.core.synthesis.objects import ObjectRejected, assert_not_reserved, build_mesh, recipe_key
from contact_net.core.synthesis.validate import RigidValidator

DERIVE_VERSION = "rigid-1"  # bump when generate() or derive() change what a record means


@dataclass(frozen=True)
class RigidConfig:
    """Sampling parameters (SI units). A task may override any of them under ``task["config"]``."""

    mu_range: tuple[float, float] = (0.2, 1.0)
    normal_force_range_n: tuple[float, float] = (0.1, 1.0)
    max_displacement_range: tuple[float, float] = (0.1, 0.3)  # × the object's scale
    region_mask_all_probability: float = 0.5
    approach_tilt_deg: float = 20.0
    reach_tol_m: float = 0.01  # a target is tried when a workspace sample's tip is this close
    candidates_per_finger: int = 4
    ik_tol_m: float = 0.002
    ik_tol_spacing: float = 0.6  # × the cloud's median point spacing (for low-DoF fingers)
    penetration_tol_m: float = 0.002
    pad_margin_m: float = 0.012
    pad_tol_m: float = 0.006
    min_wrench_fraction: float = 0.02  # reject |F| + |τ|/scale below this fraction of Σ|f_i|
    max_attempts_per_record: int = 40
    give_up_after: int = 200  # attempts without a single kept example: the object does not suit the hand
    validate: bool = True
    validation_threshold: float = 0.95
    # query groups (module docstring): more than one contact set per query, a share of force-closure queries
    group_sets: int = 1  # contact sets sought per query (1: one set per record, no groups)
    group_attempts: int = 24  # further contact sets sampled per query to find the alternatives
    group_wrench_candidates: int = 8  # wrenches drawn per query; the one the most other sets realise is kept
    group_residual: float = 0.02  # |G f - w| / |w| an alternative set may leave (friction-cone program)
    group_distinct: float = 0.1  # × the cloud's half-size: sets this close (quality.same_set) are one set
    min_force_share: float = 0.05  # every contact of a re-solved set pushes ≥ this × the largest normal force
    force_closure_fraction: float = 0.0  # share of queries from force-closure sets (hands with ≥ 3 contacts)
    closure_tries: int = 30  # attempts at a force-closure query before that query is drawn again

    @property
    def grouped(self) -> bool:
        return self.group_sets > 1 or self.force_closure_fraction > 0.0

    @classmethod
    def from_dict(cls, values: dict[str, Any] | None) -> RigidConfig:
        return from_dict(cls, values, "rigid generation settings")


class _Rejected(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


# --------------------------------------------------------------------------------------------- objects


@dataclass
class ObjectModel:
    """Everything per object that the examples of that object share (object frame, metres)."""

    recipe: dict[str, Any]
    scale: float
    cloud_seed: int
    mesh: Any  # trimesh.Trimesh
    scene: surface.MeshScene
    points: np.ndarray  # (N, 3) float32
    normals: np.ndarray  # (N, 3) float32, outward
    region_id: np.ndarray  # (N,) int16
    adjacency: np.ndarray  # (R, R) bool
    graph: sparse.csr_matrix
    sigma: float  # heatmap kernel width, m
    inertia: np.ndarray  # (3, 3), hull inertia of the cloud for MASS
    spacing_m: float  # median nearest-neighbour distance of the cloud
    bounds: np.ndarray  # (2, 3) mesh bounding box
    tree: Any  # scipy cKDTree of the points

    @property
    def points64(self) -> np.ndarray:
        return self.points.astype(np.float64)


def object_model(recipe: dict[str, Any], scale: float, cloud_seed: int) -> ObjectModel:
    """The memoised :class:`ObjectModel` of a recipe at a scale with its cloud sampled under ``cloud_seed``."""
    return _object_model(json.dumps(recipe, sort_keys=True), float(scale), int(cloud_seed))


@functools.lru_cache(maxsize=16)
def _object_model(recipe_json: str, scale: float, cloud_seed: int) -> ObjectModel:
    from threadpoolctl import threadpool_limits

    recipe = json.loads(recipe_json)
    with threadpool_limits(1):  # a worker is one core; OpenBLAS threads only contend here
        mesh = build_mesh(recipe, scale)
        scene = surface.MeshScene(mesh)
        points, normals = surface.sample_surface(mesh, np.random.default_rng([cloud_seed, 1]), scene=scene)
        region_id = surface.compute_regions(points, normals, seed=cloud_seed)
        graph = surface.knn_graph(points, normals)
        adjacency = surface.region_adjacency(region_id, graph)
        from scipy.spatial import cKDTree

        tree = cKDTree(points.astype(np.float64))
        spacing = float(np.median(tree.query(points, k=2)[0][:, 1]))
        inertia = hull_inertia(points, MASS)
    return ObjectModel(recipe, scale, cloud_seed, mesh, scene, points, normals, region_id, adjacency, graph,
                       surface.heatmap_sigma(points), inertia, spacing, np.asarray(mesh.bounds), tree)


def _penetrates(obj: ObjectModel, pts: np.ndarray, tol: float) -> bool:
    """Whether any point is more than ``tol`` inside the object."""
    lo, hi = obj.bounds
    near = np.all((pts >= lo - tol) & (pts <= hi + tol), axis=1)
    if not np.any(near):
        return False
    return bool(np.any(obj.scene.signed_distance(pts[near]) < -tol))


# ---------------------------------------------------------------------------------------------- sampling


@dataclass
class _FingerContact:
    finger: str
    q: np.ndarray
    index: int
    error_m: float
    tip_obj: np.ndarray


def _palm_pose(obj: ObjectModel, hand, rng: np.random.Generator, cfg: RigidConfig) -> tuple[np.ndarray, np.ndarray]:
    """(R, t): the hand root frame in the object frame (x_obj = R x_root + t)."""
    i = int(rng.integers(len(obj.points)))
    s = obj.points[i].astype(np.float64)
    n = obj.normals[i].astype(np.float64)
    approach = -n
    axis = rng.normal(size=3)
    axis -= axis.dot(approach) * approach
    axis /= max(np.linalg.norm(axis), 1e-12)
    approach = Rotation.from_rotvec(axis * np.radians(rng.uniform(0.0, cfg.approach_tilt_deg))).apply(approach)
    align = _align(hand.approach, approach)
    roll = Rotation.from_rotvec(approach * rng.uniform(0.0, 2 * np.pi))
    rot = (roll * align).as_matrix()
    standoff = rng.uniform(*hand.spec.standoff_range_m)
    t = s - approach * standoff - rot @ hand.palm_center
    return rot, t


def _palm_pose_antipodal(obj: ObjectModel, hand, rng: np.random.Generator,
                         cfg: RigidConfig) -> tuple[np.ndarray, np.ndarray, dict[str, int]]:
    """(R, t, targets) for a two-jaw gripper: a random cloud point and the cloud point nearest to where the
    inward normal leaves the object; the jaws' closing line through both, a random approach direction
    perpendicular to it, centred between them. ``targets``: finger -> cloud index to try first."""
    first, second = hand.fingers.values()
    axis = first.tip_position(first.open_q) - second.tip_position(second.open_q)
    axis /= np.linalg.norm(axis)
    centre = (first.tip_position(first.lower) + second.tip_position(second.lower)) / 2
    i = int(rng.integers(len(obj.points)))
    p1, n1 = obj.points[i].astype(np.float64), obj.normals[i].astype(np.float64)
    tri, t_hit = obj.scene.cast((p1 - 1e-5 * n1)[None], (-n1)[None])
    if tri[0] < 0:
        raise _Rejected("no_antipodal_point")
    gap, j = obj.tree.query(p1 - n1 * t_hit[0])
    j = int(j)
    if gap > max(2.0 * obj.spacing_m, 0.003) or float(obj.normals[j] @ n1) > -0.2:
        raise _Rejected("no_antipodal_point")
    p2 = obj.points[j].astype(np.float64)
    width = float(np.linalg.norm(p1 - p2))
    if width > float(first.upper[0] + second.upper[0]) or width < 1e-6:
        raise _Rejected("too_wide")
    if rng.random() < 0.5:
        i, j, p1, p2 = j, i, p2, p1
    closing = (p1 - p2) / width
    approach = rng.normal(size=3)
    approach -= approach.dot(closing) * closing
    approach /= np.linalg.norm(approach)
    hand_basis = np.stack([axis, hand.approach, np.cross(axis, hand.approach)], axis=1)
    obj_basis = np.stack([closing, approach, np.cross(closing, approach)], axis=1)
    rot = obj_basis @ hand_basis.T
    t = (p1 + p2) / 2 - rot @ centre
    return rot, t, {first.name: i, second.name: j}


def _align(a: np.ndarray, b: np.ndarray) -> Rotation:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b``."""
    axis = np.cross(a, b)
    s, c = np.linalg.norm(axis), float(np.dot(a, b))
    if s < 1e-9:
        if c > 0:
            return Rotation.identity()
        perp = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(a, [0.0, 1.0, 0.0])
        return Rotation.from_rotvec(perp / np.linalg.norm(perp) * np.pi)
    return Rotation.from_rotvec(axis / s * np.arctan2(s, c))


def _finger_contact(obj: ObjectModel, hand, finger, rot: np.ndarray, t: np.ndarray, targets_root: np.ndarray,
                    rng: np.random.Generator, cfg: RigidConfig, ik_tol: float,
                    preferred: int | None = None) -> _FingerContact | None:
    centre, radius = finger.workspace_center, finger.workspace_radius + cfg.reach_tol_m
    near = np.flatnonzero(np.sum((targets_root - centre) ** 2, axis=1) < radius**2)
    near = rng.permutation(near)
    if preferred is not None:
        near = np.concatenate([[preferred], near[near != preferred]])
    # Query the workspace table in chunks, in random order, until enough targets are known to be within the IK
    # tolerance of a sample (high-DoF fingers: the first chunk); the rest (low-DoF fingers, whose tips move on
    # a curve) are tried nearest first.
    close: list[np.ndarray] = []
    far: list[np.ndarray] = []
    n_close = 0
    for start in range(0, len(near), 128):
        chunk = near[start:start + 128]
        dist, sample = finger.workspace_tree.query(targets_root[chunk], distance_upper_bound=cfg.reach_tol_m)
        hit = dist <= ik_tol
        reach = np.isfinite(dist) & ~hit
        close.append(np.stack([chunk[hit], sample[hit]], axis=1))
        far.append(np.stack([dist[reach], chunk[reach], sample[reach]], axis=1))
        n_close += int(hit.sum())
        if n_close >= cfg.candidates_per_finger:
            break
    far_all = np.concatenate(far) if far else np.zeros((0, 3))
    far_all = far_all[np.argsort(far_all[:, 0], kind="stable")]
    order = np.concatenate([*close, far_all[:, 1:].astype(np.int64)]) if close else far_all[:, 1:].astype(np.int64)
    order = order[: cfg.candidates_per_finger].astype(np.int64)
    pad_radius = hand.spec.tip_radius_m + cfg.pad_margin_m
    for idx, smp in order.tolist():
        q, err = solve_finger_ik(hand, finger.name, targets_root[idx], finger.workspace_q[smp])
        if err > ik_tol:
            continue
        pts = finger.surface_points(q) @ rot.T + t
        tip = finger.tip_position(q) @ rot.T + t
        pad = np.sum((pts - tip) ** 2, axis=1) < pad_radius**2
        if _penetrates(obj, pts[~pad], cfg.penetration_tol_m) or _penetrates(obj, pts[pad], cfg.pad_tol_m):
            continue
        return _FingerContact(finger.name, q, idx, err, tip)
    return None


def _friction_cone_forces(normals: np.ndarray, mu: float, rng: np.random.Generator,
                          cfg: RigidConfig) -> np.ndarray:
    """(k, 3) forces pushing on the object: normal part U(range) along -n, tangential μ fₙ √U at a uniform angle."""
    out = np.empty((len(normals), 3))
    for i, n in enumerate(normals):
        fn = rng.uniform(*cfg.normal_force_range_n)
        ft = fn * mu * np.sqrt(rng.uniform())
        phi = rng.uniform(0.0, 2 * np.pi)
        helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        t1 = np.cross(n, helper)
        t1 /= np.linalg.norm(t1)
        t2 = np.cross(n, t1)
        out[i] = -n * fn + ft * (np.cos(phi) * t1 + np.sin(phi) * t2)
    return out


def contact_wrench(points: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """(6,) [ΣF (N), Σ p × F (N m)] about the object-frame origin."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(forces, dtype=np.float64).reshape(-1, 3)
    return np.concatenate([f.sum(axis=0), np.cross(p, f).sum(axis=0)])


@dataclass
class _ContactSet:
    """A sampled hand configuration: palm pose (R, t; root frame in the object frame) and the touching fingers."""

    rot: np.ndarray
    t: np.ndarray
    contacts: list[_FingerContact]

    @property
    def indices(self) -> np.ndarray:
        return np.array([c.index for c in self.contacts], dtype=np.int64)


def _sample_contacts(obj: ObjectModel, hand, rng: np.random.Generator, cfg: RigidConfig,
                     contact_count: int | None = None) -> _ContactSet:
    """Steps 1-3 of the module docstring: a palm pose, per-finger IK and a choice of touching fingers
    (``contact_count`` of them, or a random allowed count); raises :class:`_Rejected`."""
    if hand.spec.palm_sampler == "antipodal":
        rot, t, preferred = _palm_pose_antipodal(obj, hand, rng, cfg)
    else:
        (rot, t), preferred = _palm_pose(obj, hand, rng, cfg), {}
    if _penetrates(obj, hand.static_points @ rot.T + t, cfg.penetration_tol_m):
        raise _Rejected("palm_collision")
    targets = obj.points64 + hand.spec.tip_radius_m * obj.normals.astype(np.float64)
    targets_root = (targets - t) @ rot
    ik_tol = max(cfg.ik_tol_m, cfg.ik_tol_spacing * obj.spacing_m)
    solutions: dict[str, _FingerContact] = {}
    open_collides: dict[str, bool] = {}
    for finger in hand.fingers.values():
        open_collides[finger.name] = _penetrates(obj, finger.open_points @ rot.T + t, cfg.penetration_tol_m)
        contact = _finger_contact(obj, hand, finger, rot, t, targets_root, rng, cfg, ik_tol,
                                  preferred.get(finger.name))
        if contact is not None:
            solutions[finger.name] = contact
        elif open_collides[finger.name]:
            raise _Rejected("finger_collision")
    must = [f for f in solutions if open_collides[f]]
    others = [f for f in solutions if not open_collides[f]]
    counts = [k for k in hand.spec.contact_counts if len(must) <= k <= len(solutions)]
    if not counts:
        raise _Rejected("too_few_contacts")
    k = int(rng.choice(counts)) if contact_count is None else contact_count
    if k not in counts:
        raise _Rejected("too_few_contacts")
    chosen = set(must) | set(rng.permutation(others)[: k - len(must)].tolist())
    contacts = [solutions[f] for f in hand.fingers if f in chosen]
    min_sep = max(1.8 * hand.spec.tip_radius_m, 0.01)
    tips = np.array([c.tip_obj for c in contacts])
    gaps = np.linalg.norm(tips[:, None] - tips[None], axis=2) + np.eye(len(tips)) * 1e9
    if len({c.index for c in contacts}) < len(contacts) or np.min(gaps) < min_sep:
        raise _Rejected("tips_too_close")

    return _ContactSet(rot, t, contacts)


def _checked_wrench(points: np.ndarray, forces: np.ndarray, obj: ObjectModel, cfg: RigidConfig
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The contacts' summed wrench (float32 as stored, float64 for the motion); ``degenerate_wrench`` when it is
    below ``min_wrench_fraction`` of the forces' total (they mostly cancel)."""
    wrench = contact_wrench(points, forces).astype(np.float32)
    w = wrench.astype(np.float64)
    if np.linalg.norm(w[:3]) + np.linalg.norm(w[3:]) / obj.scale < cfg.min_wrench_fraction * float(
            np.linalg.norm(forces, axis=1).sum()):
        raise _Rejected("degenerate_wrench")
    return wrench, w


def _sample_one(obj: ObjectModel, hand, rng: np.random.Generator, cfg: RigidConfig, validator) -> dict[str, Any]:
    sampled = _sample_contacts(obj, hand, rng, cfg)
    idx = sampled.indices
    mu = round(float(rng.uniform(*cfg.mu_range)), 6)
    forces = _friction_cone_forces(obj.normals[idx].astype(np.float64), mu, rng, cfg).astype(np.float32)
    points = obj.points[idx]
    wrench, w = _checked_wrench(points, forces, obj, cfg)
    max_disp = round(float(rng.uniform(*cfg.max_displacement_range)) * obj.scale, 6)
    mask_all = bool(rng.random() < cfg.region_mask_all_probability)
    agreement = float("nan")
    if validator is not None:
        motion = rigid_motion(obj.points64, w, obj.inertia, max_disp)
        ok, agreement = validator.check(points, forces, motion, cfg.validation_threshold)
        if not ok:
            raise _Rejected("validation_failed")

    return _record_parts(hand, sampled, mu, max_disp, mask_all, points, forces, wrench, agreement)


def _record_parts(hand, sampled: _ContactSet, mu: float, max_disp: float, mask_all: bool, points: np.ndarray,
                  forces: np.ndarray, wrench: np.ndarray, agreement: float) -> dict[str, Any]:
    """The meta and arrays of one record of a sampled contact set with its forces (N) and wrench."""
    rot, t, contacts = sampled.rot, sampled.t, sampled.contacts
    idx = sampled.indices
    joints = dict(hand.open_pose)
    for c in contacts:
        for name, value in zip(hand.fingers[c.finger].joints, c.q):
            joints[name] = float(value)
    quat = Rotation.from_matrix(rot).as_quat()
    meta = {
        "mu": mu, "max_displacement_m": max_disp, "region_mask_all": mask_all,
        "palm_pose": [round(float(v), 6) for v in (*t, *quat)],
        "joints": {name: float(np.clip(round(v, 6), *hand.limits[name])) for name, v in joints.items()},
        "contact_fingers": [c.finger for c in contacts],
        "ik_error_m": round(max(c.error_m for c in contacts), 6),
        "agreement": round(agreement, 6) if np.isfinite(agreement) else None,
    }
    arrays = {"contact_indices": idx.astype(np.int16), "contact_points": np.asarray(points, np.float32),
              "forces": np.asarray(forces, np.float32), "wrench": np.asarray(wrench, np.float32)}
    return {"meta": meta, "arrays": arrays}


# ------------------------------------------------------------------------------------------ query groups


def half_size(points: np.ndarray) -> float:
    """The largest coordinate magnitude of the cloud about its centroid (m): the unit of the network's normalised
    object frame, in which :attr:`RigidConfig.group_distinct` and the quality metrics' radius are given."""
    p = np.asarray(points, dtype=np.float64)
    return max(float(np.abs(p - p.mean(axis=0)).max()), 1e-9)


def is_force_closure(points: np.ndarray, outward_normals: np.ndarray, mu: float, length_scale: float) -> bool:
    """Whether contacts at ``points (k, 3)`` (m, about the centre of mass) with friction ``mu`` can resist any
    wrench: the non-negative combinations of their friction pyramids' edge wrenches (``[F, τ / L]``) reach all
    twelve directions ±e_i, hence all of R^6 (the pyramid is inscribed in the Coulomb cone, so this is
    conservative)."""
    gens = stacked_generators(pyramid_generators(np.asarray(points, np.float64),
                                                 -np.asarray(outward_normals, np.float64), mu, length_scale))
    return all(nnls(gens, sign * np.eye(6)[i])[1] <= 1e-6 for i in range(6) for sign in (1.0, -1.0))


class _GroupSampler:
    """One query (wrench, motion, friction) of an object and hand and the distinct contact sets that each realise
    it (module docstring, *query groups*)."""

    def __init__(self, obj: ObjectModel, hand, cfg: RigidConfig, validator) -> None:
        self.obj, self.hand, self.cfg, self.validator = obj, hand, cfg, validator
        self.program = FrictionConeProgram()
        self.radius = cfg.group_distinct * half_size(obj.points)
        self.closure_count = max(hand.spec.contact_counts)

    def _solve(self, points: np.ndarray, normals: np.ndarray, wrench: np.ndarray, mu: float) -> np.ndarray | None:
        """Forces (k, 3) N in the friction pyramids realising ``wrench`` within ``group_residual`` with every
        contact pushing at least ``min_force_share`` of the largest normal force, or None."""
        scale = self.obj.scale
        if pyramid_residual(points, -normals, wrench, mu, scale) > self.cfg.group_residual:  # fast screen
            return None
        solution = self.program.solve(points, -normals, wrench, mu, scale)
        if solution.residual > self.cfg.group_residual:
            return None
        forces = solution.forces * unit_wrench(wrench, scale)[1]
        normal = -np.sum(forces * normals, axis=1)
        if normal.min() < self.cfg.min_force_share * normal.max():
            return None
        return forces

    def _validate(self, points: np.ndarray, forces: np.ndarray, motion: np.ndarray | None) -> float:
        if self.validator is None:
            return float("nan")
        ok, agreement = self.validator.check(points, forces, motion, self.cfg.validation_threshold)
        if not ok:
            raise _Rejected("validation_failed")
        return agreement

    def _anchor_forces(self, rng: np.random.Generator, points: np.ndarray, normals: np.ndarray, mu: float,
                       force_closure: bool) -> np.ndarray | None:
        """One candidate of the anchor's forces (k, 3) N (module docstring), or None (force closure unsolved)."""
        if not force_closure:
            return _friction_cone_forces(normals, mu, rng, self.cfg)
        direction = rng.normal(size=6)
        direction /= np.linalg.norm(direction)
        direction[3:] *= self.obj.scale
        forces = self._solve(points, normals, direction, mu)
        if forces is None:
            return None
        return forces * (rng.uniform(*self.cfg.normal_force_range_n) / float((-np.sum(forces * normals, axis=1)).max()))

    def sample(self, rng: np.random.Generator, force_closure: bool, stats: dict[str, int]) -> list[dict[str, Any]]:
        """The records' meta/arrays of one query (module docstring, *query groups*): the anchor set first, then the
        alternatives; raises :class:`_Rejected` when the anchor fails."""
        obj, hand, cfg = self.obj, self.hand, self.cfg

        def count(key: str) -> None:
            stats[key] = stats.get(key, 0) + 1

        anchor = _sample_contacts(obj, hand, rng, cfg, self.closure_count if force_closure else None)
        idx = anchor.indices
        points, normals = obj.points[idx].astype(np.float64), obj.normals[idx].astype(np.float64)
        mu = round(float(rng.uniform(*cfg.mu_range)), 6)
        if force_closure and not is_force_closure(points, normals, mu, obj.scale):
            raise _Rejected("not_force_closure")
        # the pool of other contact sets of this hand on this object, distinct from the anchor
        pool: list[tuple[_ContactSet, np.ndarray, np.ndarray]] = []
        for _ in range(cfg.group_attempts if cfg.group_sets > 1 else 0):
            count("group_attempted")
            try:
                other = _sample_contacts(obj, hand, rng, cfg)
            except _Rejected as rejected:
                count(f"group_{rejected.reason}")
                continue
            oidx = other.indices
            opoints = obj.points[oidx].astype(np.float64)
            if same_set(opoints, points, self.radius):
                count("group_same_set")
                continue
            pool.append((other, opoints, obj.normals[oidx].astype(np.float64)))
        # the query's wrench: of ``group_wrench_candidates`` drawn for the anchor, the one the most pool sets can
        # realise (the friction pyramids' NNLS screen; ties go to the first drawn)
        best: tuple[int, np.ndarray] | None = None
        for _ in range(max(1, cfg.group_wrench_candidates if pool else 1)):
            candidate = self._anchor_forces(rng, points, normals, mu, force_closure)
            if candidate is None:
                continue
            w = contact_wrench(points, candidate)
            n_ok = sum(pyramid_residual(p, -n, w, mu, obj.scale) <= cfg.group_residual for _, p, n in pool)
            if best is None or n_ok > best[0]:
                best = (n_ok, candidate)
        if best is None:
            raise _Rejected("closure_unsolved")
        forces = best[1].astype(np.float32)
        wrench, w = _checked_wrench(points, forces, obj, cfg)
        max_disp = round(float(rng.uniform(*cfg.max_displacement_range)) * obj.scale, 6)
        motion = rigid_motion(obj.points64, w, obj.inertia, max_disp) if self.validator is not None else None
        agreement = self._validate(obj.points[idx], forces, motion)
        # every set of the group answers the same query, so the region mask is all ones (module docstring)
        found = [_record_parts(hand, anchor, mu, max_disp, True, obj.points[idx], forces, wrench, agreement)]
        kept_points = [points]
        for other, opoints, onormals in pool:
            if len(found) >= cfg.group_sets:
                break
            if any(same_set(opoints, p, self.radius) for p in kept_points[1:]):
                count("group_same_set")
                continue
            oforces = self._solve(opoints, onormals, w, mu)
            if oforces is None:
                count("group_cannot_realise")
                continue
            oforces = oforces.astype(np.float32)
            oidx = other.indices
            try:
                oagreement = self._validate(obj.points[oidx], oforces, motion)
            except _Rejected:
                count("group_validation_failed")
                continue
            found.append(_record_parts(hand, other, mu, max_disp, True, obj.points[oidx], oforces, wrench,
                                       oagreement))
            kept_points.append(opoints)
        for j, part in enumerate(found):
            part["meta"].update(query="force_closure" if force_closure else "random", group_set=j,
                                group_size=len(found))
        return found


# ------------------------------------------------------------------------------------------- public API


def _check_task(task: dict[str, Any]) -> None:
    missing = {"kind", "recipe", "scale", "hand", "seed", "count"} - set(task)
    if missing:
        raise KeyError(f"rigid task lacks {sorted(missing)}")
    if task["kind"] != "rigid":
        raise ValueError(f"rigid.generate: task kind {task['kind']!r} is not 'rigid'")


def generate(task: dict[str, Any]) -> GenResult:
    """Up to ``task["count"]`` validated rigid examples of one scaled object with one hand.

    ``task``: ``{"kind": "rigid", "recipe": {...}, "scale": float (m), "hand": str, "seed": int,
    "count": int}``, optionally ``"config": {...}`` (fields of :class:`RigidConfig`) and ``"cloud_seed": int``
    (the seed of the object's cloud, default ``seed``; tasks with the same recipe, scale and cloud seed share
    one object model and one cloud). Deterministic: the same task gives identical records. A task stops early
    (``stats["gave_up"] = 1``) when ``give_up_after`` attempts kept nothing (an object the hand cannot grasp).

    Raises for evaluation objects (:class:`~contact_net.core.synthesis.objects.ReservedObjectError`) and
    evaluation-only hands (:class:`~contact_description.hands.HandNotTrainable`); an object whose mesh or cloud
    cannot be made is reported as ``stats["object_rejected"] = 1``, no records.
    """
    from threadpoolctl import threadpool_limits

    _check_task(task)
    recipe, scale, seed, count = task["recipe"], float(task["scale"]), int(task["seed"]), int(task["count"])
    cloud_seed = int(task.get("cloud_seed", seed))
    assert_not_reserved(recipe)
    require_trainable(task["hand"])
    cfg = RigidConfig.from_dict(task.get("config"))
    result = GenResult(stats={"attempted": 0, "kept": 0})
    try:
        obj = object_model(recipe, scale, cloud_seed)
    except (ObjectRejected, surface.SamplingError):
        result.count("object_rejected")
        return result
    hand = load_hand(task["hand"])
    base_meta = {"generator": DERIVE_VERSION, "object_id": recipe_key(recipe, scale), "recipe": recipe,
                 "scale": scale, "hand": hand.name, "seed": seed, "cloud_seed": cloud_seed}
    rng = np.random.default_rng([seed, 2])
    validator = RigidValidator(obj.points64, obj.inertia) if cfg.validate else None
    try:
        with threadpool_limits(1):
            if cfg.grouped:
                _generate_groups(obj, hand, rng, cfg, validator, base_meta, count, result)
            else:
                _generate_single(obj, hand, rng, cfg, validator, base_meta, count, result)
    finally:
        if validator is not None:
            validator.close()
    return result


def _generate_single(obj: ObjectModel, hand, rng: np.random.Generator, cfg: RigidConfig, validator,
                     base_meta: dict[str, Any], count: int, result: GenResult) -> None:
    attempt = 0
    while len(result.records) < count and attempt < cfg.max_attempts_per_record * count:
        if attempt >= cfg.give_up_after and not result.records:
            result.count("gave_up")
            break
        attempt += 1
        result.count("attempted")
        try:
            sample = _sample_one(obj, hand, rng, cfg, validator)
        except _Rejected as rejected:
            result.count(rejected.reason)
            continue
        meta = {**base_meta, "attempt": attempt, **sample["meta"]}
        result.records.append(Record("rigid", meta, sample["arrays"]))
        result.count("kept")


def _generate_groups(obj: ObjectModel, hand, rng: np.random.Generator, cfg: RigidConfig, validator,
                     base_meta: dict[str, Any], count: int, result: GenResult) -> None:
    """Query groups until ``count`` records; the last group is cut to fit (its ``group_size`` says so)."""
    sampler = _GroupSampler(obj, hand, cfg, validator)
    closure_ok = sampler.closure_count >= 3
    attempt = group = 0
    # A query's kind is drawn once and kept until a group of that kind is made (force-closure anchors fail more
    # often; redrawing after each failure would make them rarer than asked), at most ``closure_tries`` attempts.
    force_closure, tries = None, 0
    while len(result.records) < count and attempt < cfg.max_attempts_per_record * count:
        if attempt >= cfg.give_up_after and not result.records:
            result.count("gave_up")
            break
        attempt += 1
        result.count("attempted")
        if force_closure is None or (force_closure and tries >= cfg.closure_tries):
            if force_closure:
                result.count("force_closure_gave_up")
            force_closure, tries = closure_ok and bool(rng.random() < cfg.force_closure_fraction), 0
        tries += 1
        try:
            parts = sampler.sample(rng, force_closure, result.stats)
        except _Rejected as rejected:
            result.count(rejected.reason)
            continue
        kind, force_closure = force_closure, None
        parts = parts[: count - len(result.records)]
        for part in parts:
            part["meta"]["group_size"] = len(parts)
            meta = {**base_meta, "attempt": attempt, "group": group, **part["meta"]}
            result.records.append(Record("rigid", meta, part["arrays"]))
        result.count("kept", len(parts))
        result.count("groups")
        result.count(f"groups_of_{len(parts)}")
        if kind:
            result.count("force_closure_groups")
        group += 1


def derive(record: Record) -> Example:
    """The :class:`Example` of a rigid record, from the record alone (memoised object model)."""
    if record.kind != "rigid":
        raise ValueError(f"rigid.derive: record kind {record.kind!r} is not 'rigid'")
    meta, arrays = record.meta, record.arrays
    obj = object_model(meta["recipe"], meta["scale"], meta["cloud_seed"])
    idx = np.asarray(arrays["contact_indices"], dtype=np.int64)
    if len(idx) > MAX_CONTACTS or np.any(idx < 0) or np.any(idx >= len(obj.points)):
        raise ValueError(f"record contact indices {idx.tolist()} invalid for a {len(obj.points)}-point cloud")
    stored = np.asarray(arrays["contact_points"], dtype=np.float64).reshape(-1, 3)
    if not np.allclose(obj.points[idx], stored, atol=1e-6):
        # The cloud re-sampled here can differ from the generator's by a few points (ray-casting / FPS ties
        # across machines and library builds: 23 % of the reference set's records, a contact at most 0.83 of
        # the point spacing from its stored position): the stored contact points are the truth, re-indexed to
        # their nearest cloud points. Farther than one point spacing, the cloud really changed.
        dist, nearest = obj.tree.query(stored)
        if np.any(dist > obj.spacing_m):
            raise ValueError("record contact points do not match the derived cloud: the surface sampler changed "
                             f"since the record was made (record generator {meta.get('generator')!r}, "
                             f"this {DERIVE_VERSION!r}; a contact {float(dist.max()) * 1e3:.1f} mm from the "
                             f"nearest cloud point, spacing {obj.spacing_m * 1e3:.1f} mm)")
        idx = np.asarray(nearest, dtype=np.int64)
    forces = np.asarray(arrays["forces"], dtype=np.float64).reshape(-1, 3)
    kernels = surface.contact_kernels(obj.graph, idx, obj.sigma)
    wrench = np.asarray(arrays["wrench"], dtype=np.float32)
    motion = rigid_motion(obj.points64, wrench.astype(np.float64), obj.inertia, float(meta["max_displacement_m"]))
    if meta["region_mask_all"]:
        mask = np.ones(N_POINTS, dtype=np.uint8)
    else:
        mask = surface.region_mask(obj.region_id, obj.adjacency, idx)
    contact_indices = np.full(MAX_CONTACTS, -1, dtype=np.int32)
    contact_indices[: len(idx)] = idx
    contact_forces = np.zeros((MAX_CONTACTS, 3), dtype=np.float32)
    contact_forces[: len(idx)] = forces
    recipe = meta["recipe"]
    return Example(
        object_type="rigid", hand=meta["hand"], points=obj.points.copy(), normals=obj.normals.copy(),
        region_id=obj.region_id.copy(), region_mask=mask, motion=motion,
        physics=physics_vector(friction=float(meta["mu"])), contact_indices=contact_indices,
        contact_forces=contact_forces, heatmap=surface.heatmap_from_kernels(kernels, N_POINTS),
        forcemap=surface.forcemap_from_kernels(kernels, forces, N_POINTS), wrench=wrench,
        source=f"{recipe['family']}:{recipe.get('seed')}@{float(meta['scale']):.4g}m/{meta['hand']}"
               f"/seed{meta['seed']}#{meta.get('attempt')}" + (f".{meta['group_set']}" if "group_set" in meta else ""),
    )

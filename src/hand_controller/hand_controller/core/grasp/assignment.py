"""Finger assignment: which finger takes which contact, and the palm pose to start from.

Every ordered choice of k fingers for the k contacts (k ≤ 4: 4, 12, 24 or 24 candidates for a four-fingered
hand) is a candidate; contact i goes to finger ``fingers[i]``. Its initial root pose is a Kabsch fit (known
correspondences, one SVD) of the hand's rest fingertips — the tip sphere centres with every joint at mid-range,
as the reference fits them — onto the targets ``contact + tip_radius · outward normal``, plus one more
correspondence: the palm centre onto a point as far out from the contacts as it is from the rest fingertips,
along the contacts' mean outward normal (or away from the object's centroid), which keeps the palm outside the
object and makes one or two contacts well posed.

Candidates are scored without IK (cheap): agreement with the predicted heatmap — the mean heat (min-max
normalised) at the cloud points nearest the fingertips each finger can reach (the nearest sample of its
workspace table to its target) — minus the reachability error (distance from that sample to the target, per
1 cm), minus the palm's penetration into the object (its collision spheres, per 5 mm), minus the fit's RMS (per
2 cm), and, with obstacles (the support, the neighbours), minus the deepest any hand sphere of the rest pose goes
into them (per 5 mm). The best few get per-finger IK (:func:`contact_description.hands.solve_finger_ik`) and go to the
refinement.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from contact_description.hands import solve_finger_ik
from hand_controller.core.grasp.cloud import ObjectCloud, Obstacles
from hand_controller.core.grasp.model import GraspHand


@dataclass
class Candidate:
    fingers: tuple[str, ...]  # finger per contact
    root: np.ndarray  # (4, 4) root pose in the object frame
    score: float
    q: np.ndarray | None = None  # full configuration after per-finger IK
    ik_error: np.ndarray | None = None  # (k,) tip-to-target distance after IK [m]


def kabsch(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """The rigid transform (4, 4) minimising Σ w ‖T src − dst‖² (known correspondences)."""
    w = np.ones(len(src)) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / w.sum()
    cs, cd = w @ src, w @ dst
    h = (src - cs).T @ ((dst - cd) * w[:, None])
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T)) or 1.0
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = np.eye(4)
    t[:3, :3], t[:3, 3] = r, cd - r @ cs
    return t


def kabsch_batch(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """:func:`kabsch` (equal weights) of every ``src[c] (C, m, 3)`` onto one ``dst (m, 3)``: (C, 4, 4)."""
    cs, cd = src.mean(axis=1), dst.mean(axis=0)
    h = np.einsum("cmi,mj->cij", src - cs[:, None], dst - cd)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(np.einsum("cji,ckj->cik", vt, u)))  # det(V Uᵀ)
    d[d == 0] = 1.0
    fix = np.ones((len(src), 3))
    fix[:, 2] = d
    r = np.einsum("cji,cj,ckj->cik", vt, fix, u)  # V diag(1, 1, d) Uᵀ
    out = np.tile(np.eye(4), (len(src), 1, 1))
    out[:, :3, :3] = r
    out[:, :3, 3] = cd - np.einsum("cij,cj->ci", r, cs)
    return out


def palm_direction(cloud: ObjectCloud, contacts: np.ndarray, outward: np.ndarray) -> np.ndarray:
    """Unit direction from the contacts towards where the palm should be (object frame)."""
    mean = outward.mean(axis=0)
    if np.linalg.norm(mean) > 0.3:
        return mean / np.linalg.norm(mean)
    away = contacts.mean(axis=0) - cloud.centroid
    if np.linalg.norm(away) > 0.2 * cloud.radius:
        return away / np.linalg.norm(away)
    # Contacts around the object: the palm on the side of the contacts' best-fit plane normal, or else up (+z).
    if len(contacts) >= 3:
        _, _, vt = np.linalg.svd(contacts - contacts.mean(axis=0))
        d = vt[2] if vt[2] @ away >= 0 else -vt[2]
        return d / np.linalg.norm(d)
    side = np.cross(contacts[-1] - contacts[0], [0.0, 0.0, 1.0]) if len(contacts) > 1 else np.zeros(3)
    if np.linalg.norm(side) < 1e-9:
        return np.array([0.0, 0.0, 1.0])
    perp = np.cross(side, contacts[-1] - contacts[0])
    perp = perp if perp[2] >= 0 else -perp
    return perp / np.linalg.norm(perp)


def palm_directions(cloud: ObjectCloud, contacts: np.ndarray, outward: np.ndarray,
                    obstacles: Obstacles | None = None) -> list[np.ndarray]:
    """Where the palm may go: :func:`palm_direction`, and with obstacles, when it points less than 60° away from
    them, also the direction away from the nearest obstacle point (from the support: up, for an object on a
    table) and the two's bisector — contacts low on an object would otherwise put the palm under the table."""
    first = palm_direction(cloud, contacts, outward)
    if obstacles is None:
        return [first]
    _, i = obstacles.tree.query(cloud.centroid)
    away = cloud.centroid - obstacles.points[i]
    if np.linalg.norm(away) < 1e-9:
        return [first]
    away /= np.linalg.norm(away)
    if first @ away >= 0.5:
        return [first]
    mid = first + away
    # Nearly opposite (more than ~160 deg apart): the bisector is ill-defined, the two suffice.
    return [first, away] if np.linalg.norm(mid) < 0.35 else [first, mid / np.linalg.norm(mid), away]


def candidates(hand: GraspHand, cloud: ObjectCloud, contacts: np.ndarray, outward: np.ndarray,
               heat: np.ndarray | None, keep: int = 3, obstacles: Obstacles | None = None) -> list[Candidate]:
    """The ``keep`` best assignments, best first (their configurations: :func:`initial_configuration`, computed
    by the caller when it needs them); each ordered choice of fingers once per palm direction
    (:func:`palm_directions`). Deterministic."""
    k = len(contacts)
    targets = contacts + hand.tip_radius * outward
    rest_q = hand.neutral_q(hand.mid_joints)
    rest_tips = hand.tip_positions(rest_q)
    palm = np.asarray(hand.hand.palm_center, dtype=np.float64)
    reach = float(np.linalg.norm(palm - rest_tips.mean(axis=0)))
    directions = palm_directions(cloud, contacts, outward, obstacles)
    if heat is not None and len(heat):
        h = np.asarray(heat, dtype=np.float64)
        span = h.max() - h.min()
        heat_n = (h - h.min()) / span if span > 1e-12 else np.ones_like(h)
    else:
        heat_n = None
    palm_spheres = np.flatnonzero((hand.spheres.group < 0) & hand.spheres.object_check)
    rest_centres = hand.sphere_centres(rest_q)[palm_spheres]
    radii = hand.spheres.radius[palm_spheres]
    names = hand.finger_names
    orders = list(itertools.permutations(range(len(names)), k)) * len(directions)
    per_direction = len(orders) // len(directions)
    src = np.concatenate([rest_tips[np.array(orders)], np.broadcast_to(palm, (len(orders), 1, 3))], axis=1)
    poses = np.concatenate([kabsch_batch(src[:per_direction], np.vstack([targets, targets.mean(axis=0) + reach * d]))
                            for d in directions])
    dst = np.concatenate([np.broadcast_to(np.vstack([targets, targets.mean(axis=0) + reach * d]),
                                          (per_direction, k + 1, 3)) for d in directions])
    moved = np.einsum("cij,cmj->cmi", poses[:, :3, :3], src) + poses[:, None, :3, 3]
    rms = np.sqrt(np.mean(np.sum((moved - dst) ** 2, axis=2), axis=1))
    rot, trans = poses[:, :3, :3], poses[:, :3, 3]
    # Each contact's target in the root frame of every candidate: R^T (t - p).
    local = np.einsum("cji,ckj->cki", rot, targets[None] - trans[:, None])  # (C, k, 3)
    order_arr = np.array(orders)  # (C, k) finger index per contact
    err = np.empty((len(orders), k))
    reached = np.empty((len(orders), k, 3))
    for f, name in enumerate(names):  # one workspace query per finger over all candidates
        mask = order_arr == f
        if not mask.any():
            continue
        finger = hand.hand.fingers[name]
        d, j = finger.workspace_tree.query(local[mask])
        err[mask] = d
        reached[mask] = finger.workspace_tips[j]
    reached_world = np.einsum("cij,ckj->cki", rot, reached) + trans[:, None]
    score = -err.mean(axis=1) / 0.01 - rms / 0.02
    if heat_n is not None:
        idx, _, _ = cloud.query(reached_world.reshape(-1, 3))
        score += heat_n[idx].reshape(len(orders), k).mean(axis=1)
    if len(palm_spheres):
        placed = np.einsum("cij,mj->cmi", rot, rest_centres) + trans[:, None]
        _, _, sd = cloud.query(placed.reshape(-1, 3))
        score -= np.max(np.maximum(radii[None] - sd.reshape(len(orders), -1), 0.0), axis=1) / 0.005
    if obstacles is not None:
        every = hand.sphere_centres(rest_q)
        placed = np.einsum("cij,mj->cmi", rot, every) + trans[:, None]
        clear, _ = obstacles.clearance(placed.reshape(-1, 3))
        depth = hand.spheres.radius[None] - clear.reshape(len(orders), -1)
        score -= np.max(np.maximum(depth, 0.0), axis=1) / 0.005
    out = [Candidate(tuple(names[f] for f in order), poses[c], float(score[c])) for c, order in enumerate(orders)]
    out.sort(key=lambda c: -c.score)  # stable: equal scores keep the enumeration order
    return out[:keep]


def initial_configuration(hand: GraspHand, cand: Candidate, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Root at the candidate's pose, assigned fingers by IK onto their ``targets`` (fingertip sphere centres,
    object frame), the others at the open pose: (q, IK error per contact [m]); also stored on ``cand``."""
    q = hand.pose_q(cand.root, hand.open_joints.copy())
    inv_r, inv_t = cand.root[:3, :3].T, -cand.root[:3, :3].T @ cand.root[:3, 3]
    errors = np.zeros(len(targets))
    for i, name in enumerate(cand.fingers):
        sol, errors[i] = solve_finger_ik(hand.hand, name, inv_r @ targets[i] + inv_t)
        q[hand.finger_q[name]] = sol
    cand.q, cand.ik_error = q, errors
    return q, errors

"""The geometric baseline the network is compared with: antipodal contacts nearest the motion direction.

No learning: for a rigid target motion, push where the surface moves into itself (the inward normal best
aligned with that point's own target displacement), and hold the object with the point antipodal to it (normal
opposite, chord along the pushing direction); repeat with the next pusher farther than ``min_separation`` from
the contacts so far, up to ``max_contacts``. The forces at these contacts come from the same friction-cone
program as the network's (:class:`~contact_geometry.wrench.FrictionConeProgram`), so the two are compared on
equal terms by their wrench residual.
"""

from __future__ import annotations

import numpy as np

from contact_geometry.wrench import FrictionConeProgram
from contact_net.core.example import wrench_from_motion
from contact_net.core.network.predictor import (
    DEFAULT_FRICTION,
    ContactPredictor,
    ContactQuery,
    rigid_reference,
)


def antipodal_partner(points: np.ndarray, normals: np.ndarray, a: int, allowed: np.ndarray) -> int:
    """The allowed point most antipodal to ``a``: normal opposite to ``a``'s and chord along ``a``'s inward normal."""
    inward = -normals[a]
    chord = points - points[a]
    length = np.linalg.norm(chord, axis=1)
    along = np.where(length > 1e-9, chord @ inward / np.maximum(length, 1e-9), -1.0)
    score = -(normals @ normals[a]) + along
    score = np.where(allowed, score, -np.inf)
    score[a] = -np.inf
    return int(np.argmax(score))


def geometric_contacts(points: np.ndarray, normals: np.ndarray, motion: np.ndarray, max_contacts: int = 4,
                       allowed: np.ndarray | None = None, min_separation: float | None = None) -> np.ndarray:
    """Up to ``max_contacts`` indices: pusher, its antipodal partner, next pusher, its partner (see module doc).

    ``points``, ``motion`` in metres (``motion`` the per-point target displacement); ``min_separation`` metres
    (default 30 % of the object's half-size).
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    mot = np.asarray(motion, dtype=np.float64)
    ok = np.ones(len(pts), bool) if allowed is None else np.asarray(allowed, bool).copy()
    if min_separation is None:
        min_separation = 0.3 * float(np.abs(pts - pts.mean(0)).max())
    peak = max(float(np.linalg.norm(mot, axis=1).max()), 1e-12)
    push = np.einsum("ij,ij->i", -nrm, mot) / peak  # > 0 where the surface moves into the object
    chosen: list[int] = []
    while len(chosen) < max_contacts:
        free = ok.copy()
        for c in chosen:
            free &= np.linalg.norm(pts - pts[c], axis=1) >= min_separation
        if not free.any():
            break
        pusher = int(np.argmax(np.where(free, push, -np.inf)))
        chosen.append(pusher)
        if len(chosen) < max_contacts:
            partner = antipodal_partner(pts, nrm, pusher, free)
            if partner != pusher and free[partner]:
                chosen.append(partner)
    return np.array(chosen, np.int64)


def baseline_residual(query: ContactQuery, max_contacts: int = 4,
                      program: FrictionConeProgram | None = None) -> tuple[float, np.ndarray]:
    """(wrench residual, contact indices) of the baseline on a rigid query (same wrench and program as the network)."""
    pts, normals, motion, mask, physics = ContactPredictor.validate(query)
    centre, inertia, moving = rigid_reference(pts, motion, query.object_type)
    wrench, _ = wrench_from_motion(pts[moving] - centre, motion[moving], inertia)
    allowed = mask & moving
    contacts = geometric_contacts(pts, normals, motion, max_contacts, allowed)
    friction = physics[0] if np.isfinite(physics[0]) and physics[0] > 0 else DEFAULT_FRICTION
    scale = float(np.abs(pts - pts.mean(0)).max())
    sol = (program or FrictionConeProgram()).solve(pts[contacts] - centre, -normals[contacts], wrench, friction, scale)
    return sol.residual, contacts

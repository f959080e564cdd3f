"""Synthetic rigid examples with analytic contacts: boxes pushed along a face normal.

Not training data for the shipped network (that comes from ``contact_net generate``): a small, exactly known
task for tests, demos and smoke runs of the training loop without generated shards. Each example is a box
(half-extents 2-8 cm) sampled on its surface; the motion is the rigid motion (:mod:`contact_net.core.example`
dynamics) of pushing on 1-2 contacts near the centre of the face opposite the motion's direction, so the
right contacts follow from the motion alone.
"""

from __future__ import annotations

import numpy as np

from contact_geometry.mass import hull_inertia
from contact_net.core.example import MASS, MAX_CONTACTS, Example, physics_vector, rigid_motion

_AXES = np.eye(3)


def box_cloud(half_extents: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniformly on a box's surface (centred at the origin) and their outward normals."""
    h = np.asarray(half_extents, dtype=np.float64)
    areas = np.array([h[1] * h[2], h[0] * h[2], h[0] * h[1]] * 2)
    face = rng.choice(6, size=n, p=areas / areas.sum())
    axis, sign = face % 3, np.where(face < 3, 1.0, -1.0)
    pts = rng.uniform(-1.0, 1.0, (n, 3)) * h
    pts[np.arange(n), axis] = sign * h[axis]
    normals = _AXES[axis] * sign[:, None]
    return pts.astype(np.float32), normals.astype(np.float32)


def force_map(heat_per_contact: np.ndarray, forces: np.ndarray) -> np.ndarray:
    """docs/REFERENCE.md §2.6: each contact's force weighted by its own kernel (later ones overwrite), max norm 1."""
    n = heat_per_contact.shape[0]
    out = np.zeros((n, 3), np.float64)
    for j in range(heat_per_contact.shape[1]):
        h = heat_per_contact[:, j]
        support = h > 1e-3
        out[support] = forces[j] * (h[support] / h.max())[:, None]
    peak = np.linalg.norm(out, axis=1).max()
    return (out / peak if peak > 0 else out).astype(np.float32)


def box_example(seed: int, n: int = 2048, hand: str = "test_hand", max_displacement: float = 0.03) -> Example:
    """One pushed-box example (see the module docstring); deterministic in ``seed``."""
    rng = np.random.default_rng(seed)
    half = rng.uniform(0.02, 0.08, 3)
    points, normals = box_cloud(half, n, rng)
    axis, sign = int(rng.integers(3)), float(rng.choice([-1.0, 1.0]))
    direction = _AXES[axis] * sign  # the box moves along this axis
    # Contacts on the face whose outward normal is -direction, near its centre.
    on_face = np.flatnonzero(normals @ direction < -0.99)
    centre = -direction * half[axis]
    near = on_face[np.argsort(np.linalg.norm(points[on_face] - centre, axis=1))]
    k = int(rng.integers(1, 3))
    chosen = [int(near[int(rng.integers(min(20, len(near))))])]
    if k == 2:  # a second contact, offset sideways so the pair straddles the centre
        other = points[near[:200]]
        far = int(np.argmax(np.linalg.norm(other - points[chosen[0]], axis=1)))
        chosen.append(int(near[far]))
    contacts = np.array(chosen, np.int64)
    forces = np.tile(direction, (k, 1)) * rng.uniform(0.5, 1.0, (k, 1))
    force_sum = forces.sum(0)
    torque = np.cross(points[contacts].astype(np.float64), forces).sum(0)
    wrench = np.concatenate([force_sum, torque])
    motion = rigid_motion(points, wrench, hull_inertia(points, MASS), max_displacement)
    sigma = 2.0 * float(half.max()) / 6.0
    per_contact = np.exp(-0.5 * (np.linalg.norm(points[:, None] - points[contacts][None], axis=-1) / sigma) ** 2)
    contact_indices = np.full(MAX_CONTACTS, -1, np.int32)
    contact_indices[:k] = contacts
    contact_forces = np.zeros((MAX_CONTACTS, 3), np.float32)
    contact_forces[:k] = forces
    return Example(
        object_type="rigid", hand=hand, points=points, normals=normals,
        region_id=np.zeros(n, np.int16), region_mask=np.ones(n, np.uint8), motion=motion,
        physics=physics_vector(friction=0.5), contact_indices=contact_indices, contact_forces=contact_forces,
        heatmap=per_contact.max(axis=1).astype(np.float32), forcemap=force_map(per_contact, forces),
        wrench=wrench.astype(np.float32), source=f"synthetic_box:{seed}@{2 * float(half.max()):.4g}m/{hand}",
    )


def box_examples(count: int, seed: int = 0, n: int = 2048, hand: str = "test_hand") -> list[Example]:
    return [box_example(seed * 100_003 + i, n=n, hand=hand) for i in range(count)]


def palm_hand_cloud(n: int = 2048, seed: int = 0) -> np.ndarray:
    """A stand-in hand cloud (n, 6): a 10 cm x 8 cm x 2 cm box "palm" in metres with outward normals."""
    pts, nrm = box_cloud(np.array([0.05, 0.04, 0.01]), n, np.random.default_rng(seed))
    return np.concatenate([pts, nrm], axis=1).astype(np.float32)

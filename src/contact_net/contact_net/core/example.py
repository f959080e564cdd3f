"""One contact example: the contract between data synthesis, training and inference.

Data synthesis stores a small *record* per example and derives an :class:`Example` from it on load
(clouds, normals, regions, heatmaps, motion); the network encodes an :class:`Example` into its input
channels; the predictor builds one from a query. Everything is metric (metres, newtons) and in the
object frame, whose origin is the object's centre of mass (the cloud's hull centroid for clouds).

Rigid dynamics model (the "input motion" of a rigid example)
------------------------------------------------------------
A wrench ``w = [F, τ]`` (τ about the object-frame origin) applied to a free rigid body of mass
``MASS`` kg with the inertia of the uniform-density convex hull of the cloud, from rest, gives the
twist direction ``ξ = [F / m, I⁻¹ τ]``. The per-point motion is the displacement of each point under
the rigid transform ``exp(s·ξ)``, with ``s`` chosen so that the largest point displacement equals
``max_displacement``. The inverse (:func:`wrench_from_motion`) fits the rigid transform by Kabsch and
returns the unit wrench direction ``[m t, I θ]``, so the predictor needs nothing but the cloud.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
from scipy.spatial.transform import Rotation

from contact_geometry.mass import hull_inertia

N_POINTS = 2048
MAX_CONTACTS = 4
OBJECT_TYPES = ("rigid", "articulated", "cloth", "rope", "plasticine")
# Physical-property slots, in the network's channel order; values are raw SI, NaN = absent.
PHYSICS_SLOTS = ("friction", "inv_youngs_modulus", "poisson_ratio", "stretch_stiffness", "bend_stiffness", "unused")
MASS = 1.0  # kg, the nominal mass of the rigid dynamics model


def physics_vector(**values: float) -> np.ndarray:
    """A (6,) float32 physics vector from slot names (``friction=0.5, ...``); the rest NaN."""
    out = np.full(len(PHYSICS_SLOTS), np.nan, dtype=np.float32)
    for name, value in values.items():
        if name == "youngs_modulus":
            name, value = "inv_youngs_modulus", (1.0 / value if value else np.nan)
        if name not in PHYSICS_SLOTS:
            raise KeyError(f"unknown physical property {name!r}; slots are {PHYSICS_SLOTS}")
        out[PHYSICS_SLOTS.index(name)] = np.nan if value is None else value
    return out


@dataclass
class Example:
    """A fully derived example (what the network trains on)."""

    object_type: str  # one of OBJECT_TYPES
    hand: str  # hand name in contact_description.hands (its cloud is looked up by name)
    points: np.ndarray  # (N, 3) float32, metres, object frame
    normals: np.ndarray  # (N, 3) float32, unit, outward
    region_id: np.ndarray  # (N,) int16, K-means region of each point (-1 = none)
    region_mask: np.ndarray  # (N,) uint8, the manipulation-region mask
    motion: np.ndarray  # (N, 3) float32, metres, target displacement of each point
    physics: np.ndarray  # (6,) float32, PHYSICS_SLOTS, NaN = absent
    contact_indices: np.ndarray  # (MAX_CONTACTS,) int32 point indices, -1 = padding
    contact_forces: np.ndarray  # (MAX_CONTACTS, 3) float32: rigid N; deformable gripper displacement (m)
    heatmap: np.ndarray  # (N,) float32 in [0, 1]: max over contacts of a smooth kernel of surface distance
    forcemap: np.ndarray  # (N, 3) float32, largest norm 1 (all zero without contacts)
    wrench: np.ndarray = field(default_factory=lambda: np.zeros(6, np.float32))  # (6,) [F, τ], rigid only
    source: str = ""  # provenance: recipe id / seed, for reports

    def __post_init__(self) -> None:
        self.validate()

    @property
    def num_points(self) -> int:
        return int(self.points.shape[0])

    @property
    def contacts(self) -> np.ndarray:
        """The valid contact indices (padding removed)."""
        return self.contact_indices[self.contact_indices >= 0]

    def validate(self) -> None:
        if self.object_type not in OBJECT_TYPES:
            raise ValueError(f"object_type {self.object_type!r} not in {OBJECT_TYPES}")
        n = self.points.shape[0]
        shapes = {
            "points": (n, 3), "normals": (n, 3), "region_id": (n,), "region_mask": (n,), "motion": (n, 3),
            "physics": (len(PHYSICS_SLOTS),), "contact_indices": (MAX_CONTACTS,),
            "contact_forces": (MAX_CONTACTS, 3), "heatmap": (n,), "forcemap": (n, 3), "wrench": (6,),
        }
        for name, shape in shapes.items():
            value = getattr(self, name)
            if not isinstance(value, np.ndarray) or value.shape != shape:
                got = getattr(value, "shape", type(value).__name__)
                raise ValueError(f"Example.{name}: expected shape {shape}, got {got}")
        for name in ("points", "normals", "motion", "heatmap", "forcemap", "contact_forces", "wrench"):
            if not np.all(np.isfinite(getattr(self, name))):
                raise ValueError(f"Example.{name} has non-finite values")
        if np.any(self.contact_indices >= n):
            raise ValueError("Example.contact_indices out of range")

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in fields(self) if isinstance(getattr(self, f.name), np.ndarray)}


# ---- the rigid dynamics model --------------------------------------------------------------------


def rigid_motion(points: np.ndarray, wrench: np.ndarray, inertia: np.ndarray, max_displacement: float,
                 mass: float = MASS) -> np.ndarray:
    """Per-point displacement (N, 3) that the wrench produces under the module's dynamics model."""
    pts = np.asarray(points, dtype=np.float64)
    w = np.asarray(wrench, dtype=np.float64)
    v = w[:3] / mass
    omega = np.linalg.solve(inertia, w[3:])
    # Start from the first-order field v + ω × p: the finite motion at s = 1 rotates by |ω| rad, which for a
    # light object is many turns, and scaling from it lands the fixed-point steps on a many-turn branch.
    unit = v + np.cross(omega, pts)
    peak = float(np.max(np.linalg.norm(unit, axis=1))) if len(pts) else 0.0
    if peak < 1e-12:
        return np.zeros_like(pts, dtype=np.float32)
    # The displacement is not linear in s (rotation), so refine the scale by a few fixed-point steps.
    s = max_displacement / peak
    for _ in range(4):
        peak = float(np.max(np.linalg.norm(_displacement(pts, s * v, s * omega), axis=1)))
        s *= max_displacement / max(peak, 1e-12)
    return _displacement(pts, s * v, s * omega).astype(np.float32)


def _displacement(pts: np.ndarray, t: np.ndarray, rotvec: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(rotvec).apply(pts) + t - pts


def fit_rigid_transform(points: np.ndarray, motion: np.ndarray,
                        weights: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """Kabsch fit of ``q = R p + t`` to ``q = p + motion``: returns (rotvec, t, rms residual in metres).

    ``t`` is the translation of the object-frame origin (not of the centroid).
    """
    p = np.asarray(points, dtype=np.float64)
    q = p + np.asarray(motion, dtype=np.float64)
    wts = np.ones(len(p)) if weights is None else np.asarray(weights, dtype=np.float64)
    wts = wts / wts.sum()
    pc, qc = wts @ p, wts @ q
    h = ((p - pc) * wts[:, None]).T @ (q - qc)
    u, _, vt = np.linalg.svd(h)
    d = np.sign(np.linalg.det(vt.T @ u.T))
    rot = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    t = qc - rot @ pc
    residual = float(np.sqrt(wts @ np.sum((p @ rot.T + t - q) ** 2, axis=1)))
    return Rotation.from_matrix(rot).as_rotvec(), t, residual


def wrench_from_motion(points: np.ndarray, motion: np.ndarray, inertia: np.ndarray | None = None,
                       mass: float = MASS) -> tuple[np.ndarray, float]:
    """The unit wrench direction (6,) that :func:`rigid_motion` maps to ``motion``, and the fit's rms residual."""
    pts = np.asarray(points, dtype=np.float64)
    inertia = hull_inertia(pts, mass) if inertia is None else inertia
    rotvec, t, residual = fit_rigid_transform(pts, motion)
    wrench = np.concatenate([mass * t, inertia @ rotvec])
    norm = np.linalg.norm(wrench)
    return (wrench / norm if norm > 0 else wrench), residual

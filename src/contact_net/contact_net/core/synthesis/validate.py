"""Physical validation of rigid examples in pybullet.

The object is a free body in a DIRECT pybullet client without gravity: mass ``example.MASS`` (1 kg) and the
inertia of the uniform convex hull of the cloud (:func:`contact_geometry.mass.hull_inertia`, about the
object-frame origin, the centre of mass). The labelled contact forces are applied at the labelled contact
points for a few short steps from rest, and the resulting displacement field of the cloud is compared with
the labelled motion: ``agreement`` is the cosine similarity between the simulated field and the first-order
field ``t + θ × p`` of the labelled rigid motion (its Kabsch fit ``(θ, t)``, which is exact for motions made by
:func:`~contact_net.core.example.rigid_motion`). Comparing first-order fields keeps the check independent of
how far the label rotates; a correct label agrees to better than 0.999, a flipped force or motion gives -1.

Collision geometry: the convex hull of the cloud. With no gravity and no other body there are no contacts,
so the collision shape does not enter the dynamics (only mass and inertia, which are set explicitly); CoACD
parts would give the same result at a much higher cost.

Frames: pybullet is run in the principal frame of the inertia (the body's inertial frame is the identity
there and ``localInertiaDiagonal`` is exactly the principal moments), so no inertial-frame offset or rotation
of pybullet's has to be trusted; inputs and results are rotated in and out.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from contact_geometry.mass import hull_inertia
from contact_net.core.example import MASS, Example, fit_rigid_transform

DEFAULT_THRESHOLD = 0.95


@dataclass(frozen=True)
class ValidationConfig:
    """``steps`` pybullet steps of ``dt_s`` seconds; ``threshold``: the agreement an example needs."""

    steps: int = 4
    dt_s: float = 1e-3
    threshold: float = DEFAULT_THRESHOLD


class RigidValidator:
    """One object (its cloud and inertia) as a free body in its own DIRECT pybullet client; reuse it for many
    examples of that object, then :meth:`close` it (or use it as a context manager)."""

    def __init__(self, points: np.ndarray, inertia: np.ndarray | None = None, mass: float = MASS,
                 config: ValidationConfig = ValidationConfig()) -> None:
        import pybullet as pb

        self.config = config
        self.points = np.asarray(points, dtype=np.float64)
        self.inertia = hull_inertia(self.points, mass) if inertia is None else np.asarray(inertia, dtype=np.float64)
        moments, axes = np.linalg.eigh(self.inertia)
        if np.linalg.det(axes) < 0:
            axes[:, 2] *= -1.0
        self.axes = axes  # columns: principal axes in the object frame; sim frame = axes.T @ object frame
        self._pb = pb
        self.client = pb.connect(pb.DIRECT)
        pb.setGravity(0, 0, 0, physicsClientId=self.client)
        pb.setTimeStep(config.dt_s, physicsClientId=self.client)
        hull = self._hull_vertices(self.points @ axes)
        shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=hull.tolist(), physicsClientId=self.client)
        self.body = pb.createMultiBody(baseMass=mass, baseCollisionShapeIndex=shape, basePosition=[0, 0, 0],
                                       baseInertialFramePosition=[0, 0, 0],
                                       baseInertialFrameOrientation=[0, 0, 0, 1], physicsClientId=self.client)
        pb.changeDynamics(self.body, -1, mass=mass, localInertiaDiagonal=np.maximum(moments, 1e-12).tolist(),
                          linearDamping=0.0, angularDamping=0.0, physicsClientId=self.client)

    @staticmethod
    def _hull_vertices(points: np.ndarray) -> np.ndarray:
        from scipy.spatial import ConvexHull, QhullError

        try:
            return points[ConvexHull(points).vertices]
        except QhullError:  # flat clouds: any point set is fine, the shape does not matter
            return points[:: max(1, len(points) // 64)]

    def simulate(self, contact_points: np.ndarray, forces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rotation vector (3,) and origin translation (3,) of the body, object frame, after ``steps`` steps
        from rest under the forces (N, object frame) at the points (m, object frame)."""
        pb, cid = self._pb, self.client
        p_sim = np.asarray(contact_points, dtype=np.float64).reshape(-1, 3) @ self.axes
        f_sim = np.asarray(forces, dtype=np.float64).reshape(-1, 3) @ self.axes
        pb.resetBasePositionAndOrientation(self.body, [0, 0, 0], [0, 0, 0, 1], physicsClientId=cid)
        pb.resetBaseVelocity(self.body, [0, 0, 0], [0, 0, 0], physicsClientId=cid)
        pos, orn = np.zeros(3), Rotation.identity()
        for _ in range(self.config.steps):
            world = orn.apply(p_sim) + pos  # the contact points move with the body
            for p, f in zip(world, f_sim):
                pb.applyExternalForce(self.body, -1, f.tolist(), p.tolist(), pb.WORLD_FRAME, physicsClientId=cid)
            pb.stepSimulation(physicsClientId=cid)
            position, quaternion = pb.getBasePositionAndOrientation(self.body, physicsClientId=cid)
            pos, orn = np.asarray(position), Rotation.from_quat(quaternion)
        return self.axes @ orn.as_rotvec(), self.axes @ pos

    def agreement(self, contact_points: np.ndarray, forces: np.ndarray, motion: np.ndarray) -> float:
        """Cosine similarity between the simulated and the labelled first-order displacement fields."""
        rotvec_sim, t_sim = self.simulate(contact_points, forces)
        rotvec_lab, t_lab, _ = fit_rigid_transform(self.points, motion)
        sim = t_sim + np.cross(rotvec_sim, self.points)
        lab = t_lab + np.cross(rotvec_lab, self.points)
        denom = float(np.linalg.norm(sim) * np.linalg.norm(lab))
        return float(np.sum(sim * lab) / denom) if denom > 0 else -1.0

    def check(self, contact_points: np.ndarray, forces: np.ndarray, motion: np.ndarray,
              threshold: float | None = None) -> tuple[bool, float]:
        """(ok, agreement): ok when the agreement reaches ``threshold`` (default: the config's)."""
        value = self.agreement(contact_points, forces, motion)
        return value >= (self.config.threshold if threshold is None else threshold), value

    def close(self) -> None:
        if self.client is not None and self._pb.isConnected(self.client):
            self._pb.disconnect(self.client)
        self.client = None

    def __enter__(self) -> RigidValidator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def validate(example: Example, threshold: float = DEFAULT_THRESHOLD,
             config: ValidationConfig = ValidationConfig()) -> tuple[bool, float]:
    """(ok, agreement) of a rigid example: its contact forces, applied in pybullet at its contact points, move
    the object as its motion says (see the module docstring)."""
    if example.object_type != "rigid":
        raise ValueError(f"validate: only rigid examples can be checked, got {example.object_type!r}")
    valid = example.contact_indices >= 0
    if not np.any(valid):
        raise ValueError("validate: the example has no contacts")
    with RigidValidator(example.points, hull_inertia(example.points, MASS), config=config) as validator:
        return validator.check(example.points[example.contact_indices[valid]], example.contact_forces[valid],
                               example.motion, threshold)

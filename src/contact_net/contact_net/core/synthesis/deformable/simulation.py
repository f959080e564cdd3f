"""The pybullet pieces every deformable kind's simulation uses: the world, mesh files, gripper paths, checks."""

from __future__ import annotations

import contextlib
import math
from pathlib import Path

import numpy as np

from contact_geometry.io import content_addressed_file
from contact_net.core.synthesis.deformable.common import MIN_MOTION_M
from contact_net.core.synthesis.objects import cache_dir

TIMESTEP_S = 1.0 / 240.0


class Rejected(Exception):
    """An attempt produced no usable example; ``reason`` names the rejection counter."""

    def __init__(self, reason: str, detail: str = ""):
        super().__init__(f"{reason}: {detail}" if detail else reason)
        self.reason = reason


def cached_mesh_file(text: str, suffix: str) -> Path:
    """Write ``text`` to a content-addressed file under the cache (pybullet caches meshes by file name)."""
    return content_addressed_file(cache_dir() / "soft_meshes", text, suffix)


def obj_text(vertices: np.ndarray, faces: np.ndarray) -> str:
    lines = [f"v {x:.7f} {y:.7f} {z:.7f}" for x, y, z in vertices]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in faces]
    return "\n".join(lines) + "\n"


def vtk_text(points: np.ndarray, tets: np.ndarray) -> str:
    lines = ["# vtk DataFile Version 2.0", "plasticine", "ASCII", "DATASET UNSTRUCTURED_GRID"]
    lines.append(f"POINTS {len(points)} double")
    lines += [f"{x:.7f} {y:.7f} {z:.7f}" for x, y, z in points]
    lines.append(f"CELLS {len(tets)} {5 * len(tets)}")
    lines += [f"4 {a} {b} {c} {d}" for a, b, c, d in tets]
    lines.append(f"CELL_TYPES {len(tets)}")
    lines += ["10"] * len(tets)  # VTK_TETRA
    return "\n".join(lines) + "\n"


class World:
    """One pybullet DIRECT client for a task; :meth:`reset` gives an empty world with a table-top ground."""

    def __init__(self) -> None:
        import pybullet as pb

        self.pb = pb
        self.client = pb.connect(pb.DIRECT)
        self.steps = 0

    def close(self) -> None:
        with contextlib.suppress(Exception):
            self.pb.disconnect(self.client)

    def reset(self, deformable: bool) -> None:
        pb, c = self.pb, self.client
        pb.resetSimulation(pb.RESET_USE_DEFORMABLE_WORLD if deformable else 0, physicsClientId=c)
        pb.setTimeStep(TIMESTEP_S, physicsClientId=c)
        pb.setGravity(0.0, 0.0, -9.81, physicsClientId=c)
        pb.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=c)
        # A thick box, not GEOM_PLANE: soft bodies blow up against pybullet's plane shape (measured).
        shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[3.0, 3.0, 0.5], physicsClientId=c)
        ground = pb.createMultiBody(0.0, shape, basePosition=[0.0, 0.0, -0.5], physicsClientId=c)
        pb.changeDynamics(ground, -1, lateralFriction=1.0, physicsClientId=c)
        self.steps = 0

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.pb.stepSimulation(physicsClientId=self.client)
        self.steps += n

    def nodes(self, body: int) -> np.ndarray:
        _, x = self.pb.getMeshData(body, -1, flags=self.pb.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(x, dtype=np.float64)

    def kinematic_gripper(self, position: np.ndarray) -> int:
        """A massless, non-colliding sphere that soft-body nodes are anchored to and that is teleported each step."""
        pb, c = self.pb, self.client
        shape = pb.createCollisionShape(pb.GEOM_SPHERE, radius=0.002, physicsClientId=c)
        body = pb.createMultiBody(0.0, shape, basePosition=list(map(float, position)), physicsClientId=c)
        pb.setCollisionFilterGroupMask(body, -1, 0, 0, physicsClientId=c)
        return body

    def move(self, body: int, position: np.ndarray) -> None:
        self.pb.resetBasePositionAndOrientation(body, list(map(float, position)), [0, 0, 0, 1],
                                                physicsClientId=self.client)


def path_positions(waypoints: np.ndarray, speed_m_s: float, min_duration_s: float = 0.3) -> np.ndarray:
    """Per-step gripper positions (steps, g, 3) along polylines ``waypoints`` (w, g, 3), smoothstep-timed.

    All grippers share one clock: the longest path sets the duration at ``speed_m_s``.
    """
    seg = np.linalg.norm(np.diff(waypoints, axis=0), axis=2)  # (w-1, g)
    cum = np.vstack([np.zeros((1, waypoints.shape[1])), np.cumsum(seg, axis=0)])  # (w, g)
    duration = max(min_duration_s, float(cum[-1].max()) / speed_m_s)
    steps = max(2, round(duration / TIMESTEP_S))
    s = np.linspace(0.0, 1.0, steps + 1)[1:]
    s = 3 * s**2 - 2 * s**3
    out = np.empty((steps, waypoints.shape[1], 3))
    for j in range(waypoints.shape[1]):
        total = cum[-1, j]
        if total <= 0:
            out[:, j] = waypoints[0, j]
            continue
        t = s * total
        for d in range(3):
            out[:, j, d] = np.interp(t, cum[:, j], waypoints[:, j, d])
    return out


def check_state(final: np.ndarray, initial: np.ndarray) -> None:
    if not np.all(np.isfinite(final)):
        raise Rejected("unstable", "non-finite node positions")
    if np.max(np.abs(final)) > 1.9 or np.max(np.linalg.norm(final - initial, axis=1)) > 1.5:
        raise Rejected("unstable", "nodes flew away")
    if np.min(final[:, 2]) < -0.01:
        raise Rejected("penetration", f"a node is {-np.min(final[:, 2]):.3f} m below the table")


def check_motion(final: np.ndarray, initial: np.ndarray) -> None:
    """Reject an example whose largest point displacement is below :data:`MIN_MOTION_M`."""
    if np.max(np.linalg.norm(final - initial, axis=1)) < MIN_MOTION_M:
        raise Rejected("small_motion")


def yaw_quaternion(yaw: float) -> list[float]:
    return [0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)]

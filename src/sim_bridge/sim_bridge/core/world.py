"""The simulated cell: a robot of ``config/robots`` in a scene of ``config/scenes``, in pybullet.

ROS-free.  :class:`SimWorld` owns one pybullet client with the scene and the robot (fixed base,
position-controlled joints with the URDF's effort limits as motor forces, or the lower caps of the real drivers
and the links' contact parameters from the robot YAML's ``sim`` block, :mod:`sim_bridge.core.robot_physics`),
a simulated clock,
and a lock that every caller takes around pybullet calls (the physics loop, the drivers, the
services run on different threads).  :class:`SimRobotBackend` is the robot's end of
``hand_controller.driver_interface.DriverInterface``, so the simulated arm and hand speak
exactly the interface of the real drivers.

A world can be *mirrored*: :meth:`SimWorld.snapshot` captures every body's state and
:meth:`SimWorld.apply_snapshot` puts it into another world built from the same
:class:`WorldSpec` (same body ids) — the camera renders in such a mirror in another process,
because pybullet holds the GIL while it renders.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from contact_common.errors import ContactError
from hand_controller.core.backend import JointStateSample
from sim_bridge.core.render_meshes import render_urdf
from sim_bridge.core.robot_physics import load_robot_physics
from sim_bridge.core.scene import build_scene, segmentation_value
from sim_bridge.core.scene_config import SceneConfigError
from sim_bridge.core.scene_library import SceneNotFoundError, load_scene_config

# Where each robot stands in the scenes when the caller does not say (world frame, z up; the
# scenes put the table around the origin with the work side towards -x).
DEFAULT_MOUNTS: dict[str, dict[str, Any]] = {
    "flexiv_leap": {"xyz": (-0.62, 0.0, 0.75), "rpy": (0.0, 0.0, 0.0), "pedestal": True},
    "flexiv_allegro": {"xyz": (-0.62, 0.0, 0.75), "rpy": (0.0, 0.0, 0.0), "pedestal": True},
    "movo": {"xyz": (-1.0, 0.0, 0.0), "rpy": (0.0, 0.0, 0.0), "pedestal": False},
}


@dataclass(frozen=True)
class WorldSpec:
    """Everything that determines a world's bodies: build two worlds from one spec and they match."""

    robot: str = "flexiv_leap"
    scene: str = "kitchen"
    seed: int = 0
    robot_xyz: tuple[float, float, float] | None = None  # None: DEFAULT_MOUNTS
    robot_rpy: tuple[float, float, float] | None = None
    pedestal: bool | None = None


@dataclass
class WorldSnapshot:
    """The state of every body, enough to reproduce a frame in a mirror world."""

    time_s: float
    base_poses: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = field(default_factory=dict)
    joint_positions: dict[int, list[float]] = field(default_factory=dict)
    soft_nodes: dict[int, np.ndarray] = field(default_factory=dict)


class SimWorld:
    """One pybullet world: scene + robot + clock.  Take ``lock`` around every use from threads."""

    def __init__(self, spec: WorldSpec, client: int | None = None, render_mesh_budget: int = 0):
        """``render_mesh_budget`` > 0: visual meshes decimated to that many triangles each, for a camera's mirror
        world (:mod:`sim_bridge.core.render_meshes`; collision shapes and physics unchanged); 0: the full meshes."""
        import pybullet as p

        from contact_description import load_robot

        self.spec = spec
        self.lock = threading.RLock()
        try:
            self.robot = load_robot(spec.robot)
        except (KeyError, FileNotFoundError, ValueError) as exc:
            raise ContactError("INVALID_INPUT", f"robot {spec.robot!r}: {exc}") from None
        self.limits = self.robot.limits
        try:
            scene_config = load_scene_config(spec.scene)
        except SceneNotFoundError as exc:
            raise ContactError("SCENE_NOT_FOUND", str(exc).strip("'\"")) from None
        except SceneConfigError as exc:
            raise ContactError("INVALID_INPUT", str(exc)) from None
        self.render_mesh_budget = int(render_mesh_budget)
        # Connected only once the spec is known to be good, and disconnected again if building fails: a physics
        # server left behind by a refused reset_scene held its memory for the node's lifetime (fuzzing sim_node's
        # ~/reset_scene: +494 MiB over 30 requests, 17 of them refused).
        self.client = p.connect(p.DIRECT) if client is None else client
        self._own_client = client is None
        try:
            self.scene = build_scene(self.client, scene_config, spec.seed, render_mesh_budget=self.render_mesh_budget)
            self._load_robot()
        except BaseException:
            self.close()
            raise
        self.ops: list[tuple] = []  # run-time changes, replayed by mirrors (spawn/remove)

    # ------------------------------------------------------------------ building

    def _load_robot(self) -> None:
        import pybullet as p

        mount = DEFAULT_MOUNTS.get(self.spec.robot, {"xyz": (0.0, 0.0, 0.0), "rpy": (0.0, 0.0, 0.0), "pedestal": False})
        xyz = self.spec.robot_xyz if self.spec.robot_xyz is not None else mount["xyz"]
        rpy = self.spec.robot_rpy if self.spec.robot_rpy is not None else mount["rpy"]
        pedestal = self.spec.pedestal if self.spec.pedestal is not None else mount["pedestal"]
        quat = p.getQuaternionFromEuler(rpy)
        self.clock_offset_s = 0.0  # added to the scene's time (see time_s)
        self.T_world_base = np.eye(4)
        self.T_world_base[:3, :3] = np.asarray(p.getMatrixFromQuaternion(quat)).reshape(3, 3)
        self.T_world_base[:3, 3] = xyz
        self.pedestal_id = None
        if pedestal and xyz[2] > 0.01:
            half = [0.12, 0.12, xyz[2] / 2]
            shape = p.createCollisionShape(p.GEOM_BOX, halfExtents=half, physicsClientId=self.client)
            visual = p.createVisualShape(
                p.GEOM_BOX, halfExtents=half, rgbaColor=[0.3, 0.3, 0.32, 1], physicsClientId=self.client
            )
            self.pedestal_id = p.createMultiBody(
                0, shape, visual, [xyz[0], xyz[1], xyz[2] / 2], physicsClientId=self.client
            )
        self.robot_id = p.loadURDF(
            str(render_urdf(self.robot.urdf_path, self.render_mesh_budget)),
            xyz,
            quat,
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=self.client,
        )
        self.joint_index: dict[str, int] = {}
        self.link_names: dict[int, str] = {-1: p.getBodyInfo(self.robot_id, physicsClientId=self.client)[0].decode()}
        for j in range(p.getNumJoints(self.robot_id, physicsClientId=self.client)):
            info = p.getJointInfo(self.robot_id, j, physicsClientId=self.client)
            self.link_names[j] = info[12].decode()
            if info[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
                self.joint_index[info[1].decode()] = j
        missing = [j for j in self.robot.joint_names if j not in self.joint_index]
        if missing:
            raise ContactError("INTERNAL_ERROR", f"robot {self.spec.robot}: joints {missing} not in pybullet's model")
        self.joint_names = tuple(self.robot.joint_names)
        self._indices = [self.joint_index[n] for n in self.joint_names]
        self.physics = load_robot_physics(self.robot, set(self.link_names.values()))
        link_index = {name: j for j, name in self.link_names.items()}
        for link, params in self.physics.link_dynamics.items():
            p.changeDynamics(self.robot_id, link_index[link], physicsClientId=self.client, **params)
        # Motor force caps: the URDF effort, or the real driver's lower cap (sim.effort_limits).
        self._forces = [min(self.physics.effort_limits.get(n, np.inf),
                            max(self.limits[n].effort, 1e-3) if n in self.limits else 50.0) for n in self.joint_names]
        start = {j: v for pose in self.robot.default_pose.values() for j, v in pose.items()}
        self._targets = np.array([start.get(n, self._home(n)) for n in self.joint_names], dtype=np.float64)
        for n, q in zip(self.joint_names, self._targets, strict=True):
            p.resetJointState(self.robot_id, self.joint_index[n], float(q), physicsClientId=self.client)
        self._apply_targets(None)

    def _home(self, joint: str) -> float:
        """A start position inside the limits (0 where allowed)."""
        if joint not in self.limits:
            return 0.0
        lim = self.limits[joint]
        return float(np.clip(0.0, lim.lower, lim.upper))

    def close(self) -> None:
        import pybullet as p

        if self._own_client and p.isConnected(self.client):
            p.disconnect(self.client)

    # ------------------------------------------------------------------ time

    @property
    def time_s(self) -> float:
        """Simulated time [s]: the scene's, after ``clock_offset_s`` (a reset world continues its predecessor's
        clock: ``/clock`` must never jump back, or every node on simulated time stalls until it catches up)."""
        return self.clock_offset_s + self.scene.time_s

    @property
    def timestep_s(self) -> float:
        return self.scene.timestep_s

    def step(self, n: int = 1) -> None:
        self.scene.step(n)

    # ------------------------------------------------------------------ robot

    def _apply_targets(self, velocities: np.ndarray | None) -> None:
        import pybullet as p

        kwargs = {"targetVelocities": velocities.tolist()} if velocities is not None else {}
        p.setJointMotorControlArray(
            self.robot_id,
            self._indices,
            p.POSITION_CONTROL,
            targetPositions=self._targets.tolist(),
            forces=self._forces,
            physicsClientId=self.client,
            **kwargs,
        )

    def robot_state(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        import pybullet as p

        states = p.getJointStates(self.robot_id, self._indices, physicsClientId=self.client)
        q = np.array([s[0] for s in states])
        dq = np.array([s[1] for s in states])
        tau = np.array([s[3] for s in states])
        return q, dq, tau

    def command(self, positions: Mapping[str, float], velocities: Mapping[str, float] | None = None) -> None:
        index = {n: i for i, n in enumerate(self.joint_names)}
        unknown = sorted(set(positions) - set(index))
        if unknown:
            raise ContactError("INVALID_INPUT", f"unknown joints {unknown}")
        for name, value in positions.items():
            self._targets[index[name]] = float(value)
        vel = None
        if velocities:
            vel = np.zeros(len(self.joint_names))
            for name, value in velocities.items():
                if name in index:
                    vel[index[name]] = float(value)
        self._apply_targets(vel)

    def hold(self) -> None:
        self._targets = self.robot_state()[0].copy()
        self._apply_targets(None)

    # ------------------------------------------------------------------ ground truth

    def segmentation_table(self) -> dict[int, tuple[str, str]]:
        """Segmentation value → (object, link) for the scene, the robot ("robot") and its pedestal."""
        table = dict(self.scene.segmentation_table())
        for link, name in self.link_names.items():
            table[segmentation_value(self.robot_id, link)] = ("robot", name)
        if self.pedestal_id is not None:
            table[segmentation_value(self.pedestal_id, -1)] = ("pedestal", "base")
        return table

    # ------------------------------------------------------------------ run-time changes

    def spawn(self, entry: Mapping[str, Any], T_world_object: np.ndarray | None) -> Any:
        obj = self.scene.spawn(dict(entry), T_world_object)
        self.ops.append(("spawn", dict(entry), None if T_world_object is None else np.asarray(T_world_object)))
        return obj

    def remove(self, name: str) -> None:
        self.scene.remove(name)
        self.ops.append(("remove", name))

    def replay(self, ops: Sequence[tuple]) -> None:
        """Apply run-time changes recorded by another world built from the same spec."""
        for op in ops:
            if op[0] == "spawn":
                self.scene.spawn(op[1], op[2])
            elif op[0] == "remove":
                self.scene.remove(op[1])
        self.ops.extend(ops)

    # ------------------------------------------------------------------ mirroring

    def snapshot(self) -> WorldSnapshot:
        import pybullet as p

        c = self.client
        snap = WorldSnapshot(time_s=self.time_s)
        soft = {obj.root for obj in self.scene.objects.values() if obj.soft}
        for i in range(p.getNumBodies(physicsClientId=c)):
            body = p.getBodyUniqueId(i, physicsClientId=c)
            if body in soft:
                _, nodes = p.getMeshData(body, -1, flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=c)
                snap.soft_nodes[body] = np.asarray(nodes, dtype=np.float64)
                continue
            snap.base_poses[body] = p.getBasePositionAndOrientation(body, physicsClientId=c)
            n = p.getNumJoints(body, physicsClientId=c)
            if n:
                snap.joint_positions[body] = [s[0] for s in p.getJointStates(body, range(n), physicsClientId=c)]
        return snap

    def apply_snapshot(self, snap: WorldSnapshot) -> None:
        import pybullet as p

        c = self.client
        for body, (pos, orn) in snap.base_poses.items():
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=c)
        for body, q in snap.joint_positions.items():
            for j, value in enumerate(q):
                p.resetJointState(body, j, value, physicsClientId=c)
        for body, nodes in snap.soft_nodes.items():
            p.resetMeshData(body, vertices=nodes.tolist(), physicsClientId=c)


class SimRobotBackend:
    """The simulated robot as a ``hand_controller`` driver backend (joints by URDF name)."""

    def __init__(self, world: SimWorld):
        self.world = world

    def read(self):
        with self.world.lock:
            q, dq, tau = self.world.robot_state()
            stamp_ns = round(self.world.time_s * 1e9)
        return JointStateSample(self.world.joint_names, q, dq, tau, stamp_ns)

    def command(self, positions: Mapping[str, float], velocities: Mapping[str, float] | None = None) -> None:
        with self.world.lock:
            self.world.command(positions, velocities)

    def hold(self) -> None:
        with self.world.lock:
            self.world.hold()

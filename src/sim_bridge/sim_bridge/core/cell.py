"""The simulated cell behind ``sim_node``, ROS-free: the world, its camera, the loops that run them, and the
operations of the node's scene services.

:class:`SimCell` owns the current :class:`~sim_bridge.core.world.SimWorld` (a reset replaces it under the same
lock), the robot's driver backend, the camera (intrinsics, pose, render worker, depth noise) and two loops: the
physics loop steps the world paced by the real-time factor and reports the simulated time; the camera loop hands
world snapshots to the render process and reports each frame.  What the loops report goes to callables the node
gives (it publishes them).  Every scene operation raises ``ContactError`` with the project's codes; the node
holds ``lock`` around each.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import pybullet as p

from contact_common.conversions import Intrinsics
from contact_common.errors import ContactError
from sim_bridge.core.camera import RgbdFrame, look_at, noisy_depth
from sim_bridge.core.contact_forces import apply_contact_forces
from sim_bridge.core.render_meshes import DEFAULT_BUDGET
from sim_bridge.core.render_worker import CameraSpec, RenderWorker
from sim_bridge.core.scene_config import object_types
from sim_bridge.core.world import SimRobotBackend, SimWorld, WorldSpec

OPTICAL_FRAME = "camera_color_optical_frame"
SEGMENTATION_CHOICES = ("auto", "always", "never")
DEFAULT_VIEW = ((-1.5, 0.0, 1.6), (0.0, 0.0, 0.75), 58.0)  # eye, target [m], vertical fov [deg]: no scene view


@dataclass(frozen=True)
class CameraSettings:
    """The camera as configured; ``None`` (or 0 for ``fov_deg``) takes the scene's view."""

    width: int = 640
    height: int = 480
    fov_deg: float = 0.0
    eye: tuple[float, float, float] | None = None
    target: tuple[float, float, float] | None = None
    depth_noise_std_m: float = 0.0  # at 1 m, growing with depth squared
    depth_dropout: float = 0.0
    segmentation: str = "auto"  # the segmentation ids (ground truth): always, never, auto = while someone wants them
    renderer: str = "auto"  # auto (OpenGL through EGL, else TinyRenderer), opengl or tiny
    render_mesh_budget: int = DEFAULT_BUDGET  # visual triangles per mesh the camera renders; 0 = the full meshes

    def __post_init__(self) -> None:
        if self.render_mesh_budget < 0:
            raise ValueError(f"render_mesh_budget must be >= 0 (0 = full meshes), got {self.render_mesh_budget}")
        if self.segmentation not in SEGMENTATION_CHOICES:
            choices = ", ".join(SEGMENTATION_CHOICES)
            raise ValueError(f"segmentation must be one of {choices}, got {self.segmentation!r}")


@dataclass(frozen=True)
class ObjectState:
    """Ground truth of one object: pose, base twist (world frame), links of its root body, joint positions."""

    name: str
    body_id: int
    T_world_object: np.ndarray
    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    link_names: list[str]
    joints: dict[str, float]


@dataclass(frozen=True)
class PushResult:
    T_start: np.ndarray
    T_end: np.ndarray
    translation: np.ndarray
    rotation: np.ndarray  # rotation vector [rad]


def spawn_entry(name: str, model: str, scale: float, fixed: bool) -> dict[str, Any]:
    """The scene entry of an object to spawn: a scene type (``model`` one of :func:`object_types`) or a URDF file."""
    model = model.strip()
    if not model:
        raise ContactError("INVALID_INPUT", "model is empty: give a URDF path or one of " + ", ".join(object_types()))
    if model in object_types():
        entry: dict[str, Any] = {"name": name, "type": model}
        if scale > 0:
            raise ContactError("INVALID_INPUT", "scale applies to URDF models; size a scene type by its params")
    else:
        params = {"file": model, **({"scale": float(scale)} if scale > 0 else {})}
        entry = {"name": name, "type": "urdf", "params": params}
    if fixed:
        entry["fixed"] = True
    return entry


def _release_freed_memory() -> None:
    """Hand the heap that a dropped world freed back to the kernel (glibc's ``malloc_trim``). A reset holds two
    worlds for a moment (the new one is built before the old one goes); without this the process kept the peak
    (+98 MiB over the first resets of the kitchen, then flat)."""
    import ctypes

    try:
        ctypes.CDLL(None).malloc_trim(0)
    except (OSError, AttributeError):  # not glibc: the allocator keeps what it keeps
        pass


class SimCell:
    def __init__(self, spec: WorldSpec, camera: CameraSettings) -> None:
        self.spec = spec
        self.world = SimWorld(spec)  # raises ContactError for an unknown robot or scene
        self.lock = self.world.lock  # the same lock guards every world that replaces this one
        self.robot = SimRobotBackend(self.world)
        self.camera = camera
        self.intrinsics, self.T_world_optical = self._camera_pose(camera)
        self.render: RenderWorker | None = None
        self._rng = np.random.default_rng(spec.seed)
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []

    def _camera_pose(self, c: CameraSettings) -> tuple[Intrinsics, np.ndarray]:
        view = self.world.scene.config.view
        eye = c.eye or (tuple(view.eye) if view else DEFAULT_VIEW[0])
        target = c.target or (tuple(view.target) if view else DEFAULT_VIEW[1])
        fov = float(c.fov_deg) or (float(view.fov_deg) if view else DEFAULT_VIEW[2])
        base = Intrinsics.from_fov(int(c.width), int(c.height), np.deg2rad(fov))
        intrinsics = Intrinsics(base.width, base.height, base.k, base.d, base.distortion_model, base.r, base.p,
                                frame_id=OPTICAL_FRAME)
        return intrinsics, look_at(eye, target)

    # ------------------------------------------------------------------ loops

    def start(self, *, real_time_factor: float, clock_period_s: float, on_clock: Callable[[float], None],
              camera_period_s: float | None = None, on_frame: Callable[[RgbdFrame, float], None] | None = None,
              on_camera_error: Callable[[Exception], None] | None = None,
              segmentation_wanted: Callable[[], bool] = lambda: True) -> None:
        """Start the physics loop and, with ``camera_period_s``, the render worker and the camera loop.

        With segmentation ``auto`` each frame gets the segmentation ids while ``segmentation_wanted()`` (the node:
        while ``camera/segmentation`` has a subscriber); frames without them skip OpenGL's segmentation pass.

        Raises ``RuntimeError`` when the render worker cannot start (``ValueError`` for an unknown renderer);
        ``self.render.renderer`` / ``.summary`` / ``.fallback`` then say which renderer runs and why.
        """
        self._threads = [threading.Thread(target=self._physics_loop, args=(real_time_factor, clock_period_s,
                                                                           on_clock), name="sim-physics",
                                          daemon=True)]
        if camera_period_s is not None:
            camera = CameraSpec(self.intrinsics, self.T_world_optical, segmentation=self.camera.segmentation != "never",
                                render_mesh_budget=self.camera.render_mesh_budget)
            self.render = RenderWorker(self.spec, camera, renderer=self.camera.renderer)
            self._threads.append(threading.Thread(target=self._camera_loop, args=(camera_period_s, on_frame,
                                                                                  on_camera_error,
                                                                                  segmentation_wanted),
                                                  name="sim-camera", daemon=True))
        for thread in self._threads:
            thread.start()

    def _physics_loop(self, rtf: float, clock_period: float, on_clock: Callable[[float], None]) -> None:
        dt = self.world.timestep_s
        next_clock = 0.0
        wall0, sim0 = time.monotonic(), self.world.time_s
        while not self._stop.is_set():
            if rtf > 0:
                due = sim0 + (time.monotonic() - wall0) * rtf
                steps = int((due - self.world.time_s) / dt)
                if steps <= 0:
                    self._stop.wait(min(dt / rtf, 0.002))
                    continue
                steps = min(steps, 20)  # behind: catch up a little at a time, keep callbacks responsive
            else:
                steps = 8
            with self.world.lock:
                self.world.step(steps)
                now = self.world.time_s
            if now >= next_clock:
                on_clock(now)
                next_clock = now + clock_period
            if rtf > 0 and self.world.time_s - (sim0 + (time.monotonic() - wall0) * rtf) < -1.0:
                wall0, sim0 = time.monotonic(), self.world.time_s  # more than 1 s behind: do not race

    def _camera_loop(self, period: float, on_frame, on_error, segmentation_wanted) -> None:
        next_t = time.monotonic()
        sent_ops, world = 0, self.world
        while not self._stop.is_set():
            with self.world.lock:
                if self.world is not world:  # reset: the worker rebuilt its mirror from the new spec
                    sent_ops, world = 0, self.world
                snapshot = world.snapshot()
                ops = world.ops[sent_ops:]
                sent_ops = len(world.ops)
            try:  # the worker renders this snapshot while the last one's frame is published
                mode = self.camera.segmentation
                seg = mode == "always" or (mode == "auto" and bool(segmentation_wanted()))
                done = self.render.exchange(snapshot, ops, self.T_world_optical, segmentation=seg)
            except (RuntimeError, OSError, EOFError) as exc:
                if not self._stop.is_set():
                    on_error(exc)
                    self._stop.wait(1.0)
                continue
            if done is not None:
                on_frame(done[1], done[0])
            next_t += period
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            next_t = max(next_t, time.monotonic() - period)

    def noisy_depth(self, depth_m: np.ndarray) -> np.ndarray:
        """Depth with the configured noise and dropout (NaN: no return)."""
        return noisy_depth(depth_m, self._rng, self.camera.depth_noise_std_m, self.camera.depth_dropout)

    def stop(self) -> None:
        """Stop the loops and the render worker (the world stays, for the drivers to close first)."""
        self._stop.set()
        for thread in self._threads:
            thread.join(timeout=5.0)
        if self.render is not None:
            self.render.close()

    def close(self) -> None:
        self.world.close()

    # ------------------------------------------------------------------ scene operations (hold ``lock``)

    def segmentation_table(self) -> dict[int, tuple[str, str]]:
        with self.world.lock:
            return self.world.segmentation_table()

    def object(self, name: str) -> Any:
        if name not in self.world.scene.objects:
            raise ContactError("UNKNOWN_OBJECT", f"no object {name!r}; objects: {', '.join(self.world.scene.names)}")
        return self.world.scene.object(name)

    def reset(self, scene: str, seed: int) -> list[str]:
        """Reload ``scene`` (empty: the current one) with ``seed`` (negative: the current one)."""
        spec = replace(self.spec, scene=scene or self.spec.scene, seed=self.spec.seed if seed < 0 else int(seed))
        new_world = SimWorld(spec)  # raises SCENE_NOT_FOUND / INVALID_INPUT before anything changes
        old = self.world
        with old.lock:
            new_world.lock = old.lock  # the same lock guards the replacement
            new_world.clock_offset_s = old.time_s  # simulated time goes on (never back) across the reset
            self.world = new_world
            self.robot.world = new_world
            self.spec = spec
            old.close()
        _release_freed_memory()
        if self.render is not None:
            self.render.reset(spec)
        return list(new_world.scene.names)

    def spawn(self, entry: dict[str, Any], T_world_object: np.ndarray) -> int:
        """Add the object of a :func:`spawn_entry`; returns its body id."""
        return int(self.world.spawn(entry, T_world_object).root)

    def remove(self, name: str) -> None:
        self.object(name)
        self.world.remove(name)

    def object_states(self, names: Sequence[str]) -> list[ObjectState]:
        """The named objects (none named: every object)."""
        states = []
        for name in list(names) or self.world.scene.names:
            obj = self.object(name)
            lin, ang = p.getBaseVelocity(obj.root, physicsClientId=self.world.client)
            joints = self.world.scene.joint_positions(name) if obj.joints else {}
            states.append(ObjectState(
                name=name, body_id=int(obj.root), T_world_object=self.world.scene.get_pose(name),
                linear=tuple(float(v) for v in lin), angular=tuple(float(v) for v in ang),
                link_names=[obj.parts[k] for k in sorted(obj.parts, key=lambda k: k[1]) if k[0] == obj.root],
                joints={j: float(v) for j, v in joints.items()},
            ))
        return states

    def set_pose(self, name: str, T_world_object: np.ndarray) -> None:
        self.object(name)
        self.world.scene.set_pose(name, T_world_object)

    def set_joint_positions(self, name: str, joints: Sequence[str], positions: Sequence[float]) -> None:
        obj = self.object(name)
        if len(joints) != len(positions):
            raise ContactError("INVALID_INPUT", "joint_names and positions differ in length")
        unknown = [j for j in joints if j not in obj.joints]
        if unknown:
            raise ContactError("UNKNOWN_JOINT", f"{name} has no joint(s) {unknown}; it has {list(obj.joints)}")
        self.world.scene.set_joint_positions(name, dict(zip(joints, positions, strict=True)))

    def push(self, name: str, points: np.ndarray, forces: np.ndarray, duration_s: float,
             disable_gravity: bool) -> PushResult:
        """Apply contact forces at points (world frame) for ``duration_s`` and report how the object moved."""
        self.object(name)
        if len(points) != len(forces) or not len(points):
            raise ContactError("INVALID_INPUT", "need one force per point, and at least one point")
        if not (0 < duration_s <= 10.0):
            raise ContactError("INVALID_INPUT", f"duration must be in (0, 10] s, got {duration_s}")
        points, forces = np.asarray(points, dtype=np.float64), np.asarray(forces, dtype=np.float64)
        if not (np.all(np.isfinite(points)) and np.all(np.isfinite(forces))):
            raise ContactError("INVALID_INPUT", "points and forces must be finite")
        start = self.world.scene.get_pose(name)
        gravity = self.world.scene.config.physics.gravity
        if disable_gravity:
            p.setGravity(0, 0, 0, physicsClientId=self.world.client)
        try:
            dp, rotvec = apply_contact_forces(self.world.scene, name, points, forces, duration_s)
        finally:
            if disable_gravity:
                p.setGravity(*gravity, physicsClientId=self.world.client)
        return PushResult(start, self.world.scene.get_pose(name), np.asarray(dp), np.asarray(rotvec))

    def soft_nodes(self, name: str) -> np.ndarray:
        obj = self.object(name)
        if not obj.soft:
            raise ContactError("INVALID_INPUT", f"{name} is not a soft body")
        return self.world.scene.soft_nodes(name).astype(np.float32)

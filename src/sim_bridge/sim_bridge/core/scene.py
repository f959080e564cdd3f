"""The simulated worlds of ``sim_node``: a scene configuration built in pybullet, and querying it.

A scene is a YAML file under ``config/scenes/`` (format in ``config/scenes/README.md``), read and
strictly validated by :func:`~sim_bridge.core.scene_library.load_scene_config` (the file model is
:mod:`sim_bridge.core.scene_config`); :func:`build_scene` here builds it into a pybullet client,
reproducibly for a given seed, and returns a :class:`Scene` that knows every body.

World frame ``world``: z up, SI units, the floor at z = 0, the table's top surface at
``table.height_m``.  An object's pose is the pose of its model frame (:mod:`sim_bridge.core.objects`:
the centre of its footprint on the support); for URDF models that is the base link's URDF frame,
not pybullet's centre-of-mass frame; for a rope the frame of its middle segment as built; for a
soft body pybullet's (centre of mass, best-fit rotation).

Segmentation: pybullet's ``ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX`` writes
``body | (link + 1) << 24`` per pixel; :meth:`Scene.segmentation_table` maps each such value to
``(object name, link name)``.  Base links of generated models are named ``body``; parts are named
links (``door``, ``handle``); each capsule of a rope is a link ``segment_NN``.

Physics runs with the scene's timestep; :func:`~sim_bridge.core.contact_forces.apply_contact_forces`
pushes a rigid object with forces at points for a while and reports its pose change.
"""

from __future__ import annotations

import math
import os
import types
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from contact_common.errors import ContactError
from contact_geometry.io import quiet_stdout
from contact_geometry.rotations import matrix_to_pose, pose_matrix, rpy_to_matrix
from sim_bridge.core import deformables, objects
from sim_bridge.core.render_meshes import render_urdf
from sim_bridge.core.scene_config import (
    OBJECT_TYPES,
    ObjectConfig,
    RandomObjectsConfig,
    SceneConfig,
    SceneConfigError,
    UrdfParams,
    parse_object,
    resolve_files,
)
from sim_bridge.core.scene_library import load_scene_config

# ---------------------------------------------------------------------------------------------------------------
# The built scene
# ---------------------------------------------------------------------------------------------------------------


def decode_segmentation(segmentation: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """pybullet object-and-link segmentation → (body ids, link indices); background is body -1."""
    seg = np.asarray(segmentation).astype(np.int64)
    body = np.where(seg < 0, -1, seg & 0xFFFFFF)
    link = np.where(seg < 0, -1, (seg >> 24) - 1)
    return body, link


def segmentation_value(body: int, link: int) -> int:
    """The value pybullet's object-and-link segmentation writes for a body's link (-1: the base)."""
    return body | ((link + 1) << 24)


_seg_value = segmentation_value


@dataclass
class SceneObject:
    """What the scene knows about one object."""

    name: str
    type: str
    bodies: list[int]  # pybullet body ids; several for a rope
    root: int  # the body whose pose gives the object's pose
    T_root_object: np.ndarray  # the object frame in the root body's pybullet base frame
    parts: dict[tuple[int, int], str]  # (body, link index) → link name
    joints: dict[str, tuple[int, int]] = field(default_factory=dict)  # movable joint → (body, joint index)
    constraints: list[int] = field(default_factory=list)
    soft: bool = False
    fixed: bool = False
    config: ObjectConfig | None = None

    def link(self, link_name: str) -> tuple[int, int]:
        for key, value in self.parts.items():
            if value == link_name:
                return key
        links = sorted(self.parts.values())
        raise ContactError("INVALID_INPUT", f"{self.name} has no link {link_name!r}; links: {links}")


class Scene:
    """A built scene in one pybullet client.  Use :func:`build_scene` to make one."""

    def __init__(
        self, client: int, config: SceneConfig, seed: int, cache_dir: Path | None = None, render_mesh_budget: int = 0
    ):
        self.client = client
        self.render_mesh_budget = render_mesh_budget  # > 0: URDF files' visual meshes decimated (render_meshes)
        self.config = config
        self.seed = seed
        self.cache_dir = cache_dir
        self._objects: dict[str, SceneObject] = {}
        self._steps = 0
        self._slab: int | None = None  # a collision shape for measuring heights (_extreme_z)

    # ------------------------------------------------------------------ basics

    @property
    def timestep_s(self) -> float:
        return self.config.physics.timestep_s

    @property
    def time_s(self) -> float:
        """Simulated time since the scene was built (or reset) and settled."""
        return self._steps * self.timestep_s

    @property
    def table_top_z(self) -> float | None:
        return None if self.config.table is None else self.config.table.height_m

    @property
    def names(self) -> list[str]:
        return list(self._objects)

    @property
    def objects(self) -> Mapping[str, SceneObject]:
        return types.MappingProxyType(self._objects)

    def object(self, name: str) -> SceneObject:
        try:
            return self._objects[name]
        except KeyError:
            raise ContactError(
                "INVALID_INPUT",
                f"no object {name!r} in scene {self.config.name!r}; objects: {', '.join(self._objects)}",
            ) from None

    def step(self, n: int = 1) -> None:
        import pybullet as p

        for _ in range(int(n)):
            p.stepSimulation(physicsClientId=self.client)
        self._steps += int(n)

    def reset(self, seed: int | None = None) -> Scene:
        """Rebuild the configured scene (objects spawned since are gone) with ``seed`` (default: the same)."""
        self.seed = self.seed if seed is None else int(seed)
        _build(self)
        return self

    # ------------------------------------------------------------------ segmentation

    def segmentation_table(self) -> dict[int, tuple[str, str]]:
        """Segmentation value (``body | (link + 1) << 24``) → (object name, link name), for every body and link."""
        return {
            _seg_value(b, ln): (obj.name, part) for obj in self._objects.values() for (b, ln), part in obj.parts.items()
        }

    def label(self, value: int) -> tuple[str, str] | None:
        return self.segmentation_table().get(int(value))

    def segment_values(self, name: str, link: str | None = None) -> list[int]:
        obj = self.object(name)
        if link is not None:
            obj.link(link)  # raises for an unknown link
        return [_seg_value(b, ln) for (b, ln), part in obj.parts.items() if link is None or part == link]

    def mask(self, segmentation: np.ndarray, name: str, link: str | None = None) -> np.ndarray:
        """Pixels of an object (or of one of its links) in a segmentation image."""
        return np.isin(np.asarray(segmentation), self.segment_values(name, link))

    def link_parents(self, name: str) -> dict[str, str | None]:
        """Link name → its parent link's name (None for the base), e.g. ``handle → door``."""
        import pybullet as p

        obj = self.object(name)
        out: dict[str, str | None] = {}
        for (b, ln), part in obj.parts.items():
            if ln < 0:
                out[part] = None
            else:
                parent = p.getJointInfo(b, ln, physicsClientId=self.client)[16]
                out[part] = obj.parts[(b, parent)]
        return out

    # ------------------------------------------------------------------ poses

    def _root_frame(self, body: int) -> np.ndarray:
        import pybullet as p

        pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return pose_matrix(pos, orn)

    def get_pose(self, name: str) -> np.ndarray:
        """``T_world_object`` (4x4)."""
        obj = self.object(name)
        return self._root_frame(obj.root) @ obj.T_root_object

    def set_pose(self, name: str, T_world_object: np.ndarray) -> None:
        """Move an object (all its bodies rigidly) to a pose, at rest."""
        import pybullet as p

        obj = self.object(name)
        T_new = np.asarray(T_world_object, dtype=np.float64)
        if T_new.shape != (4, 4) or not np.all(np.isfinite(T_new)):
            raise ContactError("INVALID_INPUT", "a pose must be a finite 4x4 matrix")
        delta = T_new @ np.linalg.inv(self.get_pose(name))  # world-frame motion applied to every body
        for b in obj.bodies:
            pos, orn = matrix_to_pose(delta @ self._root_frame(b))
            p.resetBasePositionAndOrientation(b, pos, orn, physicsClientId=self.client)
            if not obj.soft:
                p.resetBaseVelocity(b, [0, 0, 0], [0, 0, 0], physicsClientId=self.client)

    def link_pose(self, name: str, link: str) -> np.ndarray:
        """``T_world_link`` of a link's URDF frame (a rope segment: its capsule frame, axis z)."""
        import pybullet as p

        obj = self.object(name)
        body, index = obj.link(link)
        if index < 0:
            # A multibody's base: its URDF frame.  A rope segment or soft body has no other frame than pybullet's.
            multibody_base = len(obj.bodies) == 1 and not obj.soft
            return self._root_frame(body) @ obj.T_root_object if multibody_base else self._root_frame(body)
        state = p.getLinkState(body, index, computeForwardKinematics=True, physicsClientId=self.client)
        return pose_matrix(state[4], state[5])

    def aabb(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World axis-aligned bounds over all bodies and links of an object."""
        import pybullet as p

        obj = self.object(name)
        lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
        for b in obj.bodies:
            links = [-1] if obj.soft else [-1, *range(p.getNumJoints(b, physicsClientId=self.client))]
            for ln in links:
                a, c = p.getAABB(b, ln, physicsClientId=self.client)
                lo, hi = np.minimum(lo, a), np.maximum(hi, c)
        return lo, hi

    # ------------------------------------------------------------------ articulation

    def joint_names(self, name: str) -> list[str]:
        return list(self.object(name).joints)

    def joint_limits(self, name: str) -> dict[str, tuple[float, float]]:
        import pybullet as p

        out = {}
        for joint, (b, j) in self.object(name).joints.items():
            info = p.getJointInfo(b, j, physicsClientId=self.client)
            out[joint] = (float(info[8]), float(info[9]))
        return out

    def joint_positions(self, name: str) -> dict[str, float]:
        import pybullet as p

        return {
            joint: float(p.getJointState(b, j, physicsClientId=self.client)[0])
            for joint, (b, j) in self.object(name).joints.items()
        }

    def set_joint_positions(self, name: str, positions: Mapping[str, float]) -> None:
        """Put joints at positions (radians / metres), at rest; positions outside the limits are refused."""
        import pybullet as p

        obj = self.object(name)
        limits = self.joint_limits(name)
        for joint, q in positions.items():  # all checked before any is moved
            if joint not in obj.joints:
                raise ContactError("INVALID_INPUT", f"{name} has no joint {joint!r}; joints: {list(obj.joints)}")
            lo, hi = limits[joint]
            if not math.isfinite(q) or (lo < hi and not lo - 1e-9 <= q <= hi + 1e-9):
                raise ContactError("INVALID_INPUT", f"{name}.{joint}: {q} is outside its limits [{lo}, {hi}]")
        for joint, q in positions.items():
            b, j = obj.joints[joint]
            p.resetJointState(b, j, float(q), 0.0, physicsClientId=self.client)

    # ------------------------------------------------------------------ soft bodies

    def soft_nodes(self, name: str) -> np.ndarray:
        """(N, 3) world positions of a soft body's simulation nodes."""
        import pybullet as p

        obj = self.object(name)
        if not obj.soft:
            raise ContactError("INVALID_INPUT", f"{name} is not a soft body")
        _, nodes = p.getMeshData(obj.root, -1, flags=p.MESH_DATA_SIMULATION_MESH, physicsClientId=self.client)
        return np.asarray(nodes, dtype=np.float64).reshape(-1, 3)

    # ------------------------------------------------------------------ run-time changes

    def spawn(self, entry: Mapping[str, Any] | ObjectConfig, T_world_object: np.ndarray | None = None) -> SceneObject:
        """Add an object: a scene-file object entry (validated the same way) or an :class:`ObjectConfig`.

        Placed by the entry's placement (the seed's jitter stream is not used), or at ``T_world_object``.
        """
        if isinstance(entry, ObjectConfig):
            cfg = entry
            if cfg.name in self._objects:
                raise ContactError("INVALID_INPUT", f"an object named {cfg.name!r} exists already")
        else:
            base = self.config.path.resolve().parent if self.config.path else None
            try:
                cfg = parse_object(entry, "spawn", base, self.names, self.config.table is not None)
            except SceneConfigError as exc:
                raise ContactError("INVALID_INPUT", str(exc)) from None
        if OBJECT_TYPES[cfg.type].soft and not self.config.deformable_world:
            raise ContactError(
                "UNSUPPORTED",
                f"{cfg.type} needs a deformable world; this scene's physics is rigid "
                "(set physics.deformable_world: true)",
            )
        if T_world_object is None:
            return _place(self, cfg, None)
        T = np.asarray(T_world_object, dtype=np.float64)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ContactError("INVALID_INPUT", "a pose must be a finite 4x4 matrix")
        return _load_object(self, cfg, T)

    def remove(self, name: str) -> None:
        import pybullet as p

        obj = self.object(name)
        for c in obj.constraints:
            p.removeConstraint(c, physicsClientId=self.client)
        for b in obj.bodies:
            p.removeBody(b, physicsClientId=self.client)
        del self._objects[name]


# ---------------------------------------------------------------------------------------------------------------
# Building
# ---------------------------------------------------------------------------------------------------------------


def build_scene(
    client_id: int,
    config: SceneConfig | str | os.PathLike,
    seed: int = 0,
    cache_dir: Path | None = None,
    render_mesh_budget: int = 0,
) -> Scene:
    """Build a scene into a pybullet client (its world is reset first); same seed, same scene.

    ``config`` may also be a scene name or file.  Procedural meshes and URDFs go to ``cache_dir``
    (default :func:`sim_bridge.core.meshes.cache_dir`).  ``render_mesh_budget`` > 0: the visual meshes of URDF-file
    objects decimated to that many triangles each (a camera's mirror world, :mod:`sim_bridge.core.render_meshes`).
    """
    if not isinstance(config, SceneConfig):
        config = load_scene_config(config)
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ContactError("INVALID_INPUT", f"seed must be a non-negative integer, got {seed!r}")
    scene = Scene(client_id, config, int(seed), cache_dir, render_mesh_budget)
    _build(scene)
    return scene


def _build(scene: Scene) -> None:
    import pybullet as p

    cfg, client = scene.config, scene.client
    phys = cfg.physics
    p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD if cfg.deformable_world else 0, physicsClientId=client)
    p.setTimeStep(phys.timestep_s, physicsClientId=client)
    p.setGravity(*phys.gravity, physicsClientId=client)
    p.setPhysicsEngineParameter(
        numSolverIterations=phys.solver_iterations, deterministicOverlappingPairs=1, physicsClientId=client
    )
    scene._objects = {}
    scene._steps = 0
    scene._slab = None  # resetSimulation removed it
    placement_rng, random_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(scene.seed).spawn(2))
    if cfg.floor:
        _load_model(scene, "floor", "floor", objects.floor_model(), np.eye(4), fixed=True, friction=phys.friction)
    if cfg.table is not None:
        t = cfg.table
        T = np.eye(4)
        T[:2, 3] = t.center_xy
        _load_model(scene, "table", "table", objects.table_model(t), T, fixed=True, friction=t.friction)
    for obj_cfg in cfg.objects:
        _place(scene, obj_cfg, placement_rng)
    if cfg.random_objects is not None and cfg.random_objects.count > 0:
        _place_random_objects(scene, cfg.random_objects, random_rng)
    scene.step(round(phys.settle_s / phys.timestep_s))
    scene._steps = 0


def _support_top(scene: Scene, support: str) -> float:
    if support == "floor":
        return 0.0
    if support == "table":
        assert scene.config.table is not None
        return scene.config.table.height_m
    return _extreme_z(scene, support, highest=True)


def _extreme_z(scene: Scene, name: str, highest: bool = False) -> float:
    """An object's lowest (or highest) point.

    pybullet's AABBs are loose for bodies whose principal inertia axes are tilted (the compound's box
    is transformed, not recomputed), so rigid bodies are measured against a slab below (above) them.
    """
    import pybullet as p

    lo, hi = scene.aabb(name)
    obj = scene.object(name)
    if obj.soft:
        return float(hi[2] if highest else lo[2])
    if scene._slab is None:
        scene._slab = p.createCollisionShape(p.GEOM_BOX, halfExtents=[5.0, 5.0, 0.5], physicsClientId=scene.client)
    ref = hi[2] + 0.1 if highest else lo[2] - 0.1
    centre = [float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2), ref + (0.5 if highest else -0.5)]
    gap = [
        pt[8]
        for b in obj.bodies
        for pt in p.getClosestPoints(
            b, -1, 1.0, collisionShapeB=scene._slab, collisionShapePositionB=centre, physicsClientId=scene.client
        )
    ]
    if not gap:
        return float(hi[2] if highest else lo[2])
    return float(ref - min(gap) if highest else ref + min(gap))


def _place(scene: Scene, cfg: ObjectConfig, rng: np.random.Generator | None) -> SceneObject:
    u = rng.uniform(-1.0, 1.0, size=3) if rng is not None else np.zeros(3)
    if cfg.support not in ("table", "floor") and cfg.support not in scene.objects:
        raise ContactError("INVALID_INPUT", f"{cfg.name}: support {cfg.support!r} is not in the scene")
    if cfg.support == "table" and scene.config.table is None:
        raise ContactError("INVALID_INPUT", f"{cfg.name}: the scene has no table")
    top = _support_top(scene, cfg.support)
    T = np.eye(4)
    jitter = rpy_to_matrix([0.0, 0.0, math.radians(cfg.jitter.yaw_deg) * u[2]])
    T[:3, :3] = jitter @ rpy_to_matrix(np.radians(cfg.rpy_deg))
    T[:2, 3] = np.asarray(cfg.xy) + cfg.jitter.xy_m * u[:2]
    T[2, 3] = top + cfg.z + 0.5  # clear of everything while its extent is measured
    obj = _load_object(scene, cfg, T)
    T[2, 3] += top + cfg.z - _extreme_z(scene, cfg.name)
    scene.set_pose(cfg.name, T)
    return obj


def _load_object(scene: Scene, cfg: ObjectConfig, T: np.ndarray) -> SceneObject:
    if cfg.name in scene.objects:
        raise ContactError("INVALID_INPUT", f"an object named {cfg.name!r} exists already")
    kind = OBJECT_TYPES[cfg.type]
    fixed = kind.fixed if cfg.fixed is None else cfg.fixed
    friction = scene.config.physics.friction if cfg.friction is None else cfg.friction
    if cfg.type in objects.MODELS:
        _, builder, _ = objects.MODELS[cfg.type]
        try:
            model = builder(cfg.params)
        except ValueError as exc:
            raise ContactError("INVALID_INPUT", f"{cfg.name}: {exc}") from None
        obj = _load_model(scene, cfg.name, cfg.type, model, T, fixed=fixed, friction=friction)
    elif cfg.type == "urdf":
        obj = _load_urdf_file(scene, cfg.name, cfg.params, T, fixed=fixed, friction=friction)
    elif cfg.type == "rope":
        obj = _load_rope(scene, cfg.name, cfg.params, T)
    else:
        obj = _load_soft(scene, cfg.name, cfg.type, cfg.params, T)
    obj.config = cfg
    return obj


def _register_multibody(
    scene: Scene, name: str, kind: str, body: int, fixed: bool, friction: float, joint_friction_nm: float
) -> SceneObject:
    import pybullet as p

    client, phys = scene.client, scene.config.physics
    info = p.getDynamicsInfo(body, -1, physicsClientId=client)
    T_link_com = pose_matrix(info[3], info[4])  # pybullet's base frame is the base link's inertial frame
    parts = {(body, -1): p.getBodyInfo(body, physicsClientId=client)[0].decode()}
    joints = {}
    for j in range(p.getNumJoints(body, physicsClientId=client)):
        ji = p.getJointInfo(body, j, physicsClientId=client)
        parts[(body, j)] = ji[12].decode()
        if ji[2] in (p.JOINT_REVOLUTE, p.JOINT_PRISMATIC):
            joints[ji[1].decode()] = (body, j)
            # A velocity motor at zero with a small force: joint friction that holds a door where it is left.
            p.setJointMotorControl2(
                body, j, p.VELOCITY_CONTROL, targetVelocity=0.0, force=joint_friction_nm, physicsClientId=client
            )
    for ln in [-1, *range(p.getNumJoints(body, physicsClientId=client))]:
        p.changeDynamics(
            body,
            ln,
            lateralFriction=friction,
            rollingFriction=phys.rolling_friction,
            spinningFriction=phys.spinning_friction,
            linearDamping=phys.linear_damping,
            angularDamping=phys.angular_damping,
            physicsClientId=client,
        )
    obj = SceneObject(name, kind, [body], body, np.linalg.inv(T_link_com), parts, joints, fixed=fixed)
    scene._objects[name] = obj
    return obj


def _load_model(
    scene: Scene, name: str, kind: str, model: objects.UrdfModel, T: np.ndarray, *, fixed: bool, friction: float
) -> SceneObject:
    import pybullet as p

    path = model.write(scene.cache_dir)
    pos, orn = matrix_to_pose(T)
    try:
        body = p.loadURDF(
            str(path), pos, orn, useFixedBase=fixed, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=scene.client
        )
    except p.error as exc:
        raise ContactError("INTERNAL_ERROR", f"{name}: pybullet could not load the generated {path}: {exc}") from None
    return _register_multibody(scene, name, kind, body, fixed, friction, model.joint_friction_nm)


def _load_urdf_file(
    scene: Scene, name: str, params: UrdfParams, T: np.ndarray, *, fixed: bool, friction: float
) -> SceneObject:
    import pybullet as p

    pos, orn = matrix_to_pose(T)
    flags = p.URDF_USE_INERTIA_FROM_FILE if params.use_file_inertia else 0
    try:
        with quiet_stdout():
            body = p.loadURDF(
                str(render_urdf(params.file, scene.render_mesh_budget, scene.cache_dir)),
                pos,
                orn,
                useFixedBase=fixed,
                globalScaling=params.scale,
                flags=flags,
                physicsClientId=scene.client,
            )
    except p.error as exc:
        raise ContactError("INVALID_INPUT", f"{name}: pybullet could not load {params.file}: {exc}") from None
    if params.mass_kg is not None:
        links = [-1, *range(p.getNumJoints(body, physicsClientId=scene.client))]
        masses = [p.getDynamicsInfo(body, ln, physicsClientId=scene.client)[0] for ln in links]
        factor = params.mass_kg / max(sum(masses), 1e-12)
        for ln, m in zip(links, masses):
            p.changeDynamics(body, ln, mass=m * factor, physicsClientId=scene.client)
    return _register_multibody(scene, name, "urdf", body, fixed, friction, params.joint_friction_nm)


def _load_rope(scene: Scene, name: str, params: deformables.RopeParams, T: np.ndarray) -> SceneObject:
    import pybullet as p

    try:
        bodies, constraints = deformables.build_rope(scene.client, params, T)
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"{name}: {exc}") from None
    phys = scene.config.physics
    for b in bodies:
        p.changeDynamics(
            b, -1, linearDamping=phys.linear_damping, angularDamping=phys.angular_damping, physicsClientId=scene.client
        )
    root = len(bodies) // 2
    parts = {(b, -1): f"segment_{i:02d}" for i, b in enumerate(bodies)}
    T_root_object = np.linalg.inv(deformables.rope_segment_offset(params, root))
    obj = SceneObject(name, "rope", bodies, bodies[root], T_root_object, parts, constraints=constraints)
    scene._objects[name] = obj
    return obj


def _load_soft(scene: Scene, name: str, kind: str, params: Any, T: np.ndarray) -> SceneObject:
    try:
        if kind == "plasticine":
            body = deformables.load_volume(scene.client, params, T, scene.cache_dir)
        else:
            body = deformables.load_cloth(scene.client, params, T, scene.cache_dir)
    except ValueError as exc:
        raise ContactError("INVALID_INPUT", f"{name}: {exc}") from None
    obj = SceneObject(name, kind, [body], body, np.eye(4), {(body, -1): "body"}, soft=True)
    scene._objects[name] = obj
    return obj


def _random_candidates(cfg: RandomObjectsConfig, base: Path | None) -> list[tuple[Path, float, str, float]]:
    out = []
    for src in cfg.sources:
        files = resolve_files(src.urdf, base, "random_objects")
        glob_like = any(ch in src.urdf for ch in "*?[")
        for f in files:
            label = src.label or f.stem
            out.append((f, src.weight / len(files), f"{label}_{f.stem}" if glob_like else label, src.scale))
    return out


def _place_random_objects(scene: Scene, cfg: RandomObjectsConfig, rng: np.random.Generator) -> None:
    table = scene.config.table
    assert table is not None
    base = scene.config.path.resolve().parent if scene.config.path else None
    candidates = _random_candidates(cfg, base)
    if cfg.count > len(candidates):
        raise ContactError("INVALID_INPUT", f"random_objects: count {cfg.count} exceeds the {len(candidates)} files")
    weights = np.array([c[1] for c in candidates])
    chosen = rng.choice(len(candidates), size=cfg.count, replace=False, p=weights / weights.sum())
    # The region, shrunk to the table top.
    half_table = np.asarray(table.size_m) / 2
    lo = np.maximum(
        np.asarray(cfg.region_center_xy) - np.asarray(cfg.region_size_m) / 2, np.asarray(table.center_xy) - half_table
    )
    hi = np.minimum(
        np.asarray(cfg.region_center_xy) + np.asarray(cfg.region_size_m) / 2, np.asarray(table.center_xy) + half_table
    )
    # Load every object out of the way to measure its footprint at its drawn yaw.
    drawn = []
    for k, index in enumerate(chosen):
        path, _, name, scale = candidates[index]
        unique, n = name, 2
        while unique in scene.objects:
            unique, n = f"{name}_{n}", n + 1
        T = np.eye(4)
        T[:3, :3] = rpy_to_matrix([0.0, 0.0, rng.uniform(-math.pi, math.pi) if cfg.random_yaw else 0.0])
        T[:3, 3] = [0.0, 0.0, table.height_m + 1.0 + 0.5 * k]
        _load_object(scene, ObjectConfig(name=unique, type="urdf", params=UrdfParams(str(path), scale)), T)
        a, b = scene.aabb(unique)
        a[2] = _extreme_z(scene, unique)
        drawn.append((unique, T, a, 0.5 * float(np.hypot(*(b[:2] - a[:2]))), (a[:2] + b[:2]) / 2 - T[:2, 3]))
    # Largest first, rejection-sampled apart; 50 misses in a row start the arrangement over.
    drawn.sort(key=lambda d: -d[3])
    radii = [d[3] for d in drawn]
    placed: list[np.ndarray] = []
    tries = misses = 0
    while len(placed) < len(drawn):
        if tries >= cfg.max_tries:
            raise ContactError(
                "INVALID_INPUT",
                f"random_objects: no room for {len(drawn)} objects in {cfg.max_tries} tries; "
                "enlarge the region or lower count",
            )
        tries += 1
        i = len(placed)
        xy = lo + radii[i] + rng.uniform(0.0, 1.0, 2) * np.maximum(hi - lo - 2 * radii[i], 0.0)
        if all(np.linalg.norm(xy - placed[j]) >= radii[i] + radii[j] + cfg.min_gap_m for j in range(i)):
            placed.append(xy)
            misses = 0
        else:
            misses += 1
            if misses >= 50:
                placed, misses = [], 0
    for (name, T, a, _, centre_offset), xy in zip(drawn, placed):
        T[:2, 3] = xy - centre_offset
        T[2, 3] += table.height_m + cfg.drop_m - a[2]
        scene.set_pose(name, T)

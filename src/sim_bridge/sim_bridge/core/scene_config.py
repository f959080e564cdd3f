"""The scene file model: the configuration dataclasses of a scene and their strict validation.

A scene is a YAML mapping (format in ``config/scenes/README.md``); :func:`parse_scene_config` checks every key
and value and returns a :class:`SceneConfig`, with errors (:class:`SceneConfigError`) that name the file and
the key.  Finding scene files by name is :mod:`sim_bridge.core.scene_library`; building a configuration into
a pybullet world is :mod:`sim_bridge.core.scene`.
"""

from __future__ import annotations

import dataclasses
import functools
import glob
import os
import re
import typing
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from contact_geometry.config import check_keys, coerce, did_you_mean, from_dict
from sim_bridge.core import deformables, objects

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


class SceneConfigError(ValueError):
    """An invalid scene file or object entry; the message names the file and the key."""


@dataclass(frozen=True)
class PhysicsConfig:
    timestep_s: float = 1.0 / 240.0  # "1/240" is accepted too
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    solver_iterations: int = 50
    friction: float = 0.8  # lateral friction of rigid objects without their own
    rolling_friction: float = 0.0
    spinning_friction: float = 0.0
    linear_damping: float = 0.04  # pybullet's defaults; 0 for free flight
    angular_damping: float = 0.04
    settle_s: float = 0.5  # simulated at build time so objects come to rest
    deformable_world: bool | None = None  # None: when the scene has a soft body


@dataclass(frozen=True)
class ViewConfig:
    """A camera viewpoint that sees the whole scene (tests, benchmarks, sim_node's default)."""

    eye: tuple[float, float, float] = (-1.2, 0.0, 1.5)
    target: tuple[float, float, float] = (0.0, 0.0, 0.75)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 60.0


@dataclass(frozen=True)
class UrdfParams:
    """A URDF file: absolute, relative to the scene file, or inside pybullet_data."""

    file: str = ""
    scale: float = 1.0
    use_file_inertia: bool = False  # pybullet_data's files carry placeholder inertias: recompute by default
    mass_kg: float | None = None  # overrides the file's masses, scaled over all links
    joint_friction_nm: float = 0.0


@dataclass(frozen=True)
class Jitter:
    """Seeded perturbation of a placement: uniform in [-xy_m, xy_m]^2 and [-yaw_deg, yaw_deg]."""

    xy_m: float = 0.0
    yaw_deg: float = 0.0


@dataclass(frozen=True)
class ObjectConfig:
    """One object of a scene: what (``type`` + ``params``) and where (the placement)."""

    name: str
    type: str
    params: Any  # the type's parameter dataclass (see object_types())
    xy: tuple[float, float] = (0.0, 0.0)  # the model frame's origin
    z: float = 0.0  # gap between the object's lowest point and the top of its support
    rpy_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)
    support: str = "table"  # what it stands on: "table", "floor", or the name of an earlier object
    fixed: bool | None = None  # None: the type's default (cabinets and tables are fixed)
    friction: float | None = None  # None: physics.friction (soft bodies: their params)
    jitter: Jitter = field(default_factory=Jitter)


@dataclass(frozen=True)
class RandomSource:
    """Files to draw from: one URDF or a glob; each file gets ``weight / number of files``."""

    urdf: str
    weight: float = 1.0
    label: str | None = None  # object-name prefix; default: the file's stem
    scale: float = 1.0


DEFAULT_RANDOM_SOURCES = (
    RandomSource("random_urdfs/*/*.urdf", 2.0, "blob"),
    RandomSource("objects/mug.urdf", 1.0, "mug"),
    RandomSource("duck_vhacd.urdf", 1.0, "duck"),
    RandomSource("teddy_vhacd.urdf", 1.0, "teddy"),
)


@dataclass(frozen=True)
class RandomObjectsConfig:
    """``count`` objects drawn by seed (without repetition), placed apart on the table, then settled."""

    count: int = 5
    sources: tuple[RandomSource, ...] = DEFAULT_RANDOM_SOURCES
    region_center_xy: tuple[float, float] = (0.0, 0.0)
    region_size_m: tuple[float, float] = (0.5, 0.6)
    min_gap_m: float = 0.02
    drop_m: float = 0.005  # lowest point above the table before settling
    random_yaw: bool = True
    max_tries: int = 2000  # positions tried in all, over restarts of the whole arrangement


@dataclass(frozen=True)
class SceneConfig:
    name: str
    path: Path | None = None
    description: str = ""
    physics: PhysicsConfig = field(default_factory=PhysicsConfig)
    floor: bool = True
    table: objects.TableParams | None = None
    view: ViewConfig = field(default_factory=ViewConfig)
    objects: tuple[ObjectConfig, ...] = ()
    random_objects: RandomObjectsConfig | None = None

    @property
    def deformable_world(self) -> bool:
        if self.physics.deformable_world is not None:
            return self.physics.deformable_world
        return any(OBJECT_TYPES[o.type].soft for o in self.objects)


@dataclass(frozen=True)
class ObjectType:
    params: type
    soft: bool = False
    fixed: bool = False  # the default of an entry's `fixed`


OBJECT_TYPES: dict[str, ObjectType] = {
    name: ObjectType(cls, fixed=fix) for name, (cls, _, fix) in objects.MODELS.items()
}
OBJECT_TYPES.update(
    {
        "urdf": ObjectType(UrdfParams),
        "rope": ObjectType(deformables.RopeParams),
        "cloth": ObjectType(deformables.ClothParams, soft=True),
        "tshirt": ObjectType(deformables.TshirtParams, soft=True),
        "plasticine": ObjectType(deformables.PlasticineParams, soft=True),
    }
)


def object_types() -> dict[str, type]:
    """Object ``type`` → its parameter dataclass (the keys and defaults of ``params``)."""
    return {name: t.params for name, t in OBJECT_TYPES.items()}


# --------------------------------------------------------------------------- strict parsing


def _fail(where: str, message: str) -> typing.NoReturn:
    raise SceneConfigError(f"{where}: {message}")


_check_keys = functools.partial(check_keys, error=SceneConfigError)
_coerce = functools.partial(coerce, error=SceneConfigError)
_parse = functools.partial(from_dict, error=SceneConfigError)


def _pybullet_data() -> Path:
    import pybullet_data

    return Path(pybullet_data.getDataPath())


def resolve_files(pattern: str, base: Path | None, where: str) -> list[Path]:
    """Files matching a path or glob: absolute, else relative to the scene file, else in pybullet_data."""
    candidates = (
        [Path(pattern)] if os.path.isabs(pattern) else [*([base / pattern] if base else []), _pybullet_data() / pattern]
    )
    for candidate in candidates:
        found = sorted(Path(p) for p in glob.glob(str(candidate)))
        if found:
            return found
    tried = ", ".join(str(c) for c in candidates)
    _fail(where, f"no file matches {pattern!r} (looked for {tried})")


def parse_object(entry: Any, where: str, base: Path | None, earlier: Sequence[str], has_table: bool) -> ObjectConfig:
    if not isinstance(entry, Mapping):
        _fail(where, f"must be a mapping, got {type(entry).__name__}")
    keys = ["name", "type", "params", "xy", "z", "yaw_deg", "rpy_deg", "support", "fixed", "friction", "jitter"]
    _check_keys(entry, keys, where)
    for key in ("name", "type"):
        if key not in entry:
            _fail(where, f"missing key {key!r}")
    name = _coerce(entry["name"], str, f"{where}.name")
    if not _NAME.match(name):
        _fail(f"{where}.name", f"{name!r} is not a valid name (letters, digits, _; not starting with a digit)")
    if name in earlier or name in ("table", "floor"):
        _fail(f"{where}.name", f"{name!r} is already taken")
    where = f"{where} ({name})"
    kind = _coerce(entry["type"], str, f"{where}.type")
    if kind not in OBJECT_TYPES:
        _fail(f"{where}.type", f"unknown type {kind!r}{did_you_mean(kind, list(OBJECT_TYPES))}; available: "
              f"{', '.join(sorted(OBJECT_TYPES))}")
    params = _parse(OBJECT_TYPES[kind].params, entry.get("params"), f"{where}.params")
    if kind == "urdf":
        if not params.file:
            _fail(f"{where}.params", "missing key 'file'")
        (path, *_) = resolve_files(params.file, base, f"{where}.params.file")
        params = dataclasses.replace(params, file=str(path))
    if "yaw_deg" in entry and "rpy_deg" in entry:
        _fail(where, "give either 'yaw_deg' or 'rpy_deg', not both")
    rest = {k: v for k, v in entry.items() if k not in ("name", "type", "params", "yaw_deg")}
    if "yaw_deg" in entry:
        rest["rpy_deg"] = [0.0, 0.0, _coerce(entry["yaw_deg"], float, f"{where}.yaw_deg")]
    cfg = _parse(ObjectConfig, rest, where, given={"name": name, "type": kind, "params": params})
    if cfg.support == "table" and not has_table:
        _fail(f"{where}.support", "'table' but the scene has no table")
    if cfg.support not in ("table", "floor", *earlier):
        _fail(f"{where}.support", f"{cfg.support!r} is neither 'table', 'floor' nor an earlier object")
    if OBJECT_TYPES[kind].soft and cfg.fixed:
        _fail(f"{where}.fixed", "a soft body cannot have a fixed base")
    return cfg


def parse_scene_config(data: Any, path: Path | None = None, name: str | None = None) -> SceneConfig:
    """Validate a scene given as a mapping (what :func:`load_scene_config` reads from a file)."""
    where = str(path) if path is not None else f"<scene {name or 'unnamed'}>"
    if not isinstance(data, Mapping):
        _fail(where, "a scene file must be a mapping")
    keys = ["scene", "description", "physics", "floor", "table", "view", "objects", "random_objects"]
    _check_keys(data, keys, where)
    base = path.resolve().parent if path is not None else None
    scene_name = _coerce(data.get("scene", name or (path.stem if path else "scene")), str, f"{where}: scene")
    physics = _parse(PhysicsConfig, data.get("physics"), f"{where}: physics")
    if physics.timestep_s <= 0 or physics.timestep_s > 0.05:
        _fail(f"{where}: physics.timestep_s", f"must be in (0, 0.05] s, got {physics.timestep_s}")
    if physics.settle_s < 0 or physics.solver_iterations < 1:
        _fail(f"{where}: physics", "settle_s must be >= 0 and solver_iterations >= 1")
    table = None if data.get("table") is None else _parse(objects.TableParams, data["table"], f"{where}: table")
    view = _parse(ViewConfig, data.get("view"), f"{where}: view")
    entries = data.get("objects") or []
    if not isinstance(entries, list):
        _fail(f"{where}: objects", "must be a list of object entries")
    parsed: list[ObjectConfig] = []
    for i, entry in enumerate(entries):
        parsed.append(parse_object(entry, f"{where}: objects[{i}]", base, [o.name for o in parsed], table is not None))
    random_cfg = None
    if data.get("random_objects") is not None:
        random_cfg = _parse(RandomObjectsConfig, data["random_objects"], f"{where}: random_objects")
        if table is None:
            _fail(f"{where}: random_objects", "needs a table to put the objects on")
        if random_cfg.count < 0 or not random_cfg.sources:
            _fail(f"{where}: random_objects", "count must be >= 0 and sources non-empty")
        for k, src in enumerate(random_cfg.sources):
            resolve_files(src.urdf, base, f"{where}: random_objects.sources[{k}].urdf")
            if src.weight <= 0 or src.scale <= 0:
                _fail(f"{where}: random_objects.sources[{k}]", "weight and scale must be positive")
    cfg = SceneConfig(
        name=scene_name,
        path=path,
        description=_coerce(data.get("description", ""), str, f"{where}: description"),
        physics=physics,
        floor=_coerce(data.get("floor", True), bool, f"{where}: floor"),
        table=table,
        view=view,
        objects=tuple(parsed),
        random_objects=random_cfg,
    )
    if physics.deformable_world is False and any(OBJECT_TYPES[o.type].soft for o in parsed):
        _fail(f"{where}: physics.deformable_world", "is false but the scene has soft bodies")
    return cfg

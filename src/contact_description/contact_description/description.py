"""A robot from its YAML: the assembled URDF plus what controllers and planners need to know about it.

``load_robot("flexiv_leap")`` (or a path to a YAML) reads ``config/robots/<name>.yaml``, assembles the URDF
from the parts (:mod:`contact_description.assembly`), writes it to a cache folder (mesh paths absolute, so
the file loads from anywhere) and returns a :class:`RobotDescription`: the URDF, the controller groups by
joint name, every joint's limits from the URDF, the end-effector and fingertip frames, the base frame and
the hands' default (open) poses. Everything is checked against the URDF when loading.

The YAML format (all names are URDF names after renaming; joint order in a group is the controller's order)::

    name: flexiv_leap
    base_frame: base_link                 # REP 103 base; must be the root link of the assembly
    parts:                                # assembled in order; the first one is the root
      - urdf: flexiv_rizon4s              # a part of contact_description, or a path relative to this file
        root: base_link                   # optional: keep only the subtree below this link
      - urdf: leap_hand_right
        root: palm_lower
        prefix: ""                        # optional: prepended to every link and joint name
        replace_prefix: [right_, left_]   # optional: names starting with right_ start with left_ instead
        mount:                            # a fixed joint from an earlier part's link to this part's root
          parent: flange
          joint: flange_to_leap
          xyz: [0.0, 0.0, 0.0]            # m, the part root's origin in the parent link
          rpy: [0.0, 0.0, 0.0]            # rad, URDF fixed-axis roll pitch yaw
        # or, mirrored from an earlier mount through a plane of its parent link:
        #   mount: {joint: left_mount, mirror_of: right_mount, plane: xz, mirror_rotation: false}
    groups:                               # controller -> joints; every movable joint in exactly one group
      arm_controller: [joint1, joint2, ...]
    end_effectors: {arm_controller: flange}         # group -> the frame it positions
    fingertips: {hand_controller: [index_tip, ...]}  # group -> fingertip frames
    default_pose: {hand_controller: {"0": 0.0, ...}} # group -> joint -> value (rad or m); the open hand
    mirrored_groups:                      # optional: left = mirror image of right through `plane` of base_frame
      left_arm_controller: {of: right_arm_controller, sign: -1, plane: xz}  # q_left = sign * q_right
    snap_right_angles_rad: 1.0e-5         # optional: rpy angles (parts and mounts) this close to k pi/2 become it
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from contact_description import assembly
from contact_description.paths import available_parts, config_path
from contact_geometry import io as geometry_io
from contact_geometry.config import load_yaml

CACHE_ENV = "CONTACT_DESCRIPTION_CACHE"


@dataclasses.dataclass(frozen=True)
class JointLimit:
    """From the URDF ``<limit>``: position in rad (m for prismatic), velocity in rad/s (m/s), effort in
    N m (N). A continuous joint has infinite position limits; a missing velocity/effort is infinite."""

    lower: float
    upper: float
    velocity: float
    effort: float

    def contains(self, value: float, tol: float = 1e-9) -> bool:
        return self.lower - tol <= value <= self.upper + tol


@dataclasses.dataclass(frozen=True)
class Mount:
    """A fixed joint the assembly added: ``child``'s origin in ``parent`` (m, rad)."""

    joint: str
    parent: str
    child: str
    xyz: tuple[float, float, float]
    rpy: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class MirroredGroup:
    """Group ``name`` is the mirror image of group ``of`` through ``plane`` of the base frame for
    ``q[name][i] = sign * q[of][i]`` (joints paired in group order)."""

    name: str
    of: str
    sign: float
    plane: str


@dataclasses.dataclass(frozen=True)
class RobotDescription:
    name: str
    urdf_xml: str                              # mesh paths absolute
    urdf_path: Path                            # the same text, written to the cache folder
    base_frame: str
    groups: dict[str, tuple[str, ...]]         # controller -> joint names
    limits: dict[str, JointLimit]              # every movable joint
    end_effectors: dict[str, str]              # group -> frame
    fingertips: dict[str, tuple[str, ...]]     # group -> frames
    default_pose: dict[str, dict[str, float]]  # group -> joint -> value
    mounts: dict[str, Mount]                   # joint name -> mount
    mirrored_groups: dict[str, MirroredGroup]
    source: Path                               # the YAML

    @property
    def joint_names(self) -> tuple[str, ...]:
        """Every movable joint, group by group in the YAML's order."""
        return tuple(j for group in self.groups.values() for j in group)

    @property
    def tips(self) -> tuple[str, ...]:
        """End-effector frames, then fingertip frames."""
        return (*self.end_effectors.values(), *(f for tips in self.fingertips.values() for f in tips))

    def mirrored_joint_values(self, group: str, values: dict[str, float]) -> dict[str, float]:
        """The values of mirror group ``group`` that mirror ``values`` (joint -> value) of its source."""
        mirror = self.mirrored_groups[group]
        return {dst: mirror.sign * values[src] for src, dst in zip(self.groups[mirror.of], self.groups[group],
                                                                    strict=True)}


# ------------------------------------------------------------------------------------------------ loading

def load_robot(name_or_yaml: str | os.PathLike, cache_dir: str | os.PathLike | None = None) -> RobotDescription:
    """The robot of ``config/robots/<name>.yaml`` (or of a YAML path), assembled, checked and cached."""
    source = config_path(name_or_yaml)
    config = load_yaml(source, "robot file")
    if not isinstance(config, dict):
        raise ValueError(f"{source}: not a mapping")
    robot, mounts = build_urdf(config, source.parent)
    name = str(config.get("name", source.stem))
    header = (f"Generated by contact_description from {source.name} (robot {name}); do not edit, change the "
              "YAML. Parts:\n" + "\n".join(f"  * {p}" for p in _provenances(config, source.parent)))
    xml = assembly.to_xml(robot, header=header)
    description = RobotDescription(
        name=name,
        urdf_xml=xml,
        urdf_path=Path(),  # written once the description is known to be valid
        base_frame=str(config.get("base_frame", "base_link")),
        groups={g: tuple(str(j) for j in js) for g, js in (config.get("groups") or {}).items()},
        limits=joint_limits(robot),
        end_effectors={g: str(f) for g, f in (config.get("end_effectors") or {}).items()},
        fingertips={g: tuple(str(f) for f in fs) for g, fs in (config.get("fingertips") or {}).items()},
        default_pose={g: {str(j): float(v) for j, v in pose.items()}
                      for g, pose in (config.get("default_pose") or {}).items()},
        mounts=mounts,
        mirrored_groups={g: MirroredGroup(g, str(m["of"]), float(m.get("sign", 1.0)), str(m.get("plane", "xz")))
                         for g, m in (config.get("mirrored_groups") or {}).items()},
        source=source,
    )
    _validate(description, robot)
    return dataclasses.replace(description, urdf_path=_write_cached(name, xml, cache_dir))


def build_urdf(config: dict[str, Any], base_dir: Path) -> tuple[ET.Element, dict[str, Mount]]:
    """The assembled ``<robot>`` of a parsed YAML (paths in it relative to ``base_dir``) and its mounts."""
    parts = config.get("parts") or []
    if not parts:
        raise ValueError("a robot needs at least one part")
    robot: ET.Element | None = None
    mounts: dict[str, Mount] = {}
    snap = float(config["snap_right_angles_rad"]) if config.get("snap_right_angles_rad") is not None else None
    for index, part in enumerate(parts):
        element = assembly.parse_urdf(_part_path(part["urdf"], base_dir))
        if part.get("root"):
            element = assembly.reroot(element, part["root"])
        if part.get("replace_prefix"):
            old, new = part["replace_prefix"]
            element = assembly.replace_prefix(element, old, new)
        element = assembly.add_prefix(element, part.get("prefix", ""))
        if snap is not None:
            element = assembly.snap_right_angles(element, snap)
        if robot is None:
            if part.get("mount"):
                raise ValueError("the first part is the root of the robot; it cannot have a mount")
            robot = copy.deepcopy(element)
            robot.set("name", str(config.get("name", "robot")))
            continue
        if not part.get("mount"):
            raise ValueError(f"part {index} ({part['urdf']}) needs a mount")
        mount = _mount(part["mount"], mounts, assembly.root_link(element))
        if snap is not None:
            mount = dataclasses.replace(mount, rpy=tuple(assembly.snap_angle(a, snap) for a in mount.rpy))
        robot = assembly.attach(robot, element, mount.parent, mount.joint, mount.xyz, mount.rpy)
        mounts[mount.joint] = mount
    return robot, mounts


def _part_path(urdf: str, base_dir: Path) -> Path:
    parts = available_parts()
    if urdf in parts:
        return parts[urdf]
    path = (base_dir / urdf).resolve()
    if not path.is_file():
        raise FileNotFoundError(f"part {urdf!r} is neither a contact_description part ({sorted(parts)}) nor a file")
    return path


def _mount(spec: dict[str, Any], mounts: dict[str, Mount], child: str) -> Mount:
    joint = str(spec["joint"])
    if "mirror_of" in spec:
        source = mounts.get(str(spec["mirror_of"]))
        if source is None:
            raise KeyError(f"mount {joint}: mirror_of {spec['mirror_of']!r} is not an earlier mount ({list(mounts)})")
        xyz, rpy = assembly.mirrored_origin(source.xyz, source.rpy, plane=str(spec.get("plane", "xz")),
                                            mirror_rotation=bool(spec.get("mirror_rotation", True)))
        return Mount(joint, str(spec.get("parent", source.parent)), child, xyz, rpy)
    xyz = tuple(float(v) for v in spec.get("xyz", (0.0, 0.0, 0.0)))
    rpy = tuple(float(v) for v in spec.get("rpy", (0.0, 0.0, 0.0)))
    if len(xyz) != 3 or len(rpy) != 3:
        raise ValueError(f"mount {joint}: xyz and rpy need 3 numbers each")
    return Mount(joint, str(spec["parent"]), child, xyz, rpy)  # type: ignore[arg-type]


def _provenances(config: dict[str, Any], base_dir: Path) -> list[str]:
    seen: list[str] = []
    for part in config.get("parts") or []:
        path = _part_path(part["urdf"], base_dir)
        note = assembly.provenance(path) or "(no provenance comment)"
        entry = f"{path.name}: {note}"
        if entry not in seen:
            seen.append(entry)
    return seen


def _limit_value(attrs: Mapping[str, str], key: str) -> float:
    """A velocity/effort limit; missing, zero or negative mean "no limit" (URDFs write ``velocity="0"`` when the
    value is unknown, and a zero limit would forbid all motion)."""
    value = float(attrs.get(key, math.inf))
    return value if value > 0.0 else math.inf


def joint_limits(robot: ET.Element) -> dict[str, JointLimit]:
    """Every movable joint's limits from its ``<limit>``, in URDF order. Continuous joints are unbounded in
    position; a missing ``lower``/``upper`` is 0 (the URDF spec); see :func:`_limit_value` for velocity and
    effort. ``ValueError`` for floating/planar joints, a revolute/prismatic joint without ``<limit>`` and
    ``lower > upper``."""
    limits: dict[str, JointLimit] = {}
    for name, joint in assembly.joints(robot).items():
        kind = joint.get("type")
        if kind not in ("revolute", "continuous", "prismatic"):
            if kind in assembly.MOVABLE_TYPES:
                raise ValueError(f"joint {name}: {kind} joints have no scalar limits; not supported in an assembly")
            continue
        limit = joint.find("limit")
        if limit is None and kind != "continuous":
            raise ValueError(f"joint {name}: a {kind} joint needs <limit>")
        attrs = limit.attrib if limit is not None else {}
        if kind == "continuous":
            lower, upper = -math.inf, math.inf
        else:  # URDF's defaults for a missing lower/upper are 0
            lower, upper = float(attrs.get("lower", 0.0)), float(attrs.get("upper", 0.0))
        if lower > upper:
            raise ValueError(f"joint {name}: lower limit {lower} > upper limit {upper}")
        limits[name] = JointLimit(lower, upper, _limit_value(attrs, "velocity"), _limit_value(attrs, "effort"))
    return limits


_UNLIMITED = {"lower": -math.inf, "upper": math.inf, "velocity": math.inf, "effort": math.inf}


def limit_array(limits: Mapping[str, JointLimit], names: Sequence[str], attr: str) -> np.ndarray:
    """One limit (``"lower"``, ``"upper"``, ``"velocity"`` or ``"effort"``) of each joint in ``names`` as a
    float64 array; a joint without limits is unlimited (``∓inf``)."""
    default = _UNLIMITED[attr]
    return np.array([getattr(limits[n], attr) if n in limits else default for n in names], dtype=np.float64)


def _validate(robot: RobotDescription, element: ET.Element) -> None:
    where = f"{robot.source.name}"
    link_names = set(assembly.links(element))
    if assembly.root_link(element) != robot.base_frame:
        raise ValueError(f"{where}: base_frame {robot.base_frame!r} is not the root link "
                         f"({assembly.root_link(element)!r})")
    grouped = [j for js in robot.groups.values() for j in js]
    duplicates = sorted({j for j in grouped if grouped.count(j) > 1})
    if duplicates:
        raise ValueError(f"{where}: joints in more than one group: {duplicates}")
    movable = set(assembly.movable_joints(element))
    if set(grouped) != movable:
        raise ValueError(f"{where}: groups do not cover the movable joints exactly; not movable or unknown: "
                         f"{sorted(set(grouped) - movable)}, in no group: {sorted(movable - set(grouped))}")
    for kind, frames in (("end_effectors", {g: (f,) for g, f in robot.end_effectors.items()}),
                         ("fingertips", robot.fingertips)):
        for group, names in frames.items():
            if group not in robot.groups:
                raise ValueError(f"{where}: {kind} of unknown group {group!r}")
            missing = [f for f in names if f not in link_names]
            if missing:
                raise ValueError(f"{where}: {kind} of {group}: no such links {missing}")
    for group, pose in robot.default_pose.items():
        if group not in robot.groups:
            raise ValueError(f"{where}: default_pose of unknown group {group!r}")
        if set(pose) != set(robot.groups[group]):
            raise ValueError(f"{where}: default_pose of {group} must give exactly the group's joints")
        outside = [j for j, v in pose.items() if not robot.limits[j].contains(v)]
        if outside:
            raise ValueError(f"{where}: default_pose of {group} outside the joint limits: {outside}")
    for group, mirror in robot.mirrored_groups.items():
        if group not in robot.groups or mirror.of not in robot.groups:
            raise ValueError(f"{where}: mirrored group {group} of {mirror.of}: unknown group")
        if len(robot.groups[group]) != len(robot.groups[mirror.of]):
            raise ValueError(f"{where}: mirrored group {group} has not as many joints as {mirror.of}")
        assembly.reflection(mirror.plane)  # validates the plane name


# ------------------------------------------------------------------------------------------------ writing

def cache_dir(override: str | os.PathLike | None = None) -> Path:
    """Where generated URDFs go: ``override``, else ``$CONTACT_DESCRIPTION_CACHE``, else ``$XDG_CACHE_HOME`` or
    ``~/.cache``, + ``contact_description``."""
    return Path(override) if override is not None else geometry_io.cache_dir("contact_description", env=CACHE_ENV)


def _write_cached(name: str, xml: str, override: str | os.PathLike | None) -> Path:
    folder = cache_dir(override)
    folder.mkdir(parents=True, exist_ok=True)
    # Content-addressed: concurrent processes never see a half-written file or one of another version.
    path = folder / f"{name}-{hashlib.sha256(xml.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file() or path.read_text() != xml:
        geometry_io.atomic_write(path, xml)
    return path


def write_urdf(robot: RobotDescription, out_path: str | os.PathLike, relative_meshes: bool = False) -> Path:
    """The robot's URDF written to ``out_path``: mesh paths absolute (the file can be copied anywhere on this
    machine) or, with ``relative_meshes``, relative to ``out_path``'s folder (the folder tree can move)."""
    out_path = Path(out_path).resolve()
    out_path.parent.mkdir(parents=True, exist_ok=True)
    xml = robot.urdf_xml
    if relative_meshes:
        element = assembly.relativize_meshes(assembly.from_xml(xml), out_path.parent)
        xml = "<?xml version='1.0' encoding='utf-8'?>\n" + ET.tostring(element, encoding="unicode") + "\n"
    geometry_io.atomic_write(out_path, xml)
    return out_path

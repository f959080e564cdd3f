"""URDF assembly as XML: the part robots composed into one robot, without ROS and without xacro.

Every function takes a ``<robot>`` element and returns a new one (the input is never changed):

- :func:`parse_urdf` reads a part and makes its mesh paths absolute, so the result loads from anywhere;
- :func:`reroot` keeps the subtree below one link (drops an empty ``world`` link and its fixed joint);
- :func:`rename` / :func:`add_prefix` / :func:`replace_prefix` rename links and joints (and every reference);
- :func:`attach` hangs a child robot under a parent link with a fixed joint at ``xyz`` + ``rpy``;
- :func:`mirrored_origin` mirrors a mount transform through a plane (right arm -> left arm);
- :func:`snap_right_angles` undoes a rounded pi (``M_PI = 3.14159`` in some xacros);
- :func:`to_xml` writes the text, :func:`relativize_meshes` makes mesh paths relative to an output file.

Transforms follow URDF: ``rpy`` is fixed-axis roll, pitch, yaw, ``R = Rz(yaw) Ry(pitch) Rx(roll)``.
"""

from __future__ import annotations

import copy
import math
import os
import re
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path

import numpy as np

from contact_geometry.rotations import matrix_to_rpy, rpy_to_matrix

Vec3 = tuple[float, float, float]
MOVABLE_TYPES = ("revolute", "continuous", "prismatic", "floating", "planar")


# ------------------------------------------------------------------------------------------------ parsing

def parse_urdf(path: str | os.PathLike) -> ET.Element:
    """A URDF file as a ``<robot>`` element, its mesh/texture paths made absolute (comments kept)."""
    path = Path(path).resolve()
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    robot = ET.parse(path, parser=parser).getroot()
    if robot.tag != "robot":
        raise ValueError(f"{path}: root element is <{robot.tag}>, not <robot>")
    return absolutize_meshes(robot, path.parent)


def from_xml(text: str) -> ET.Element:
    parser = ET.XMLParser(target=ET.TreeBuilder(insert_comments=True))
    return ET.fromstring(text, parser=parser)


def to_xml(robot: ET.Element, header: str | None = None) -> str:
    """The robot as URDF text, indented; ``header`` becomes the first comment."""
    robot = copy.deepcopy(robot)
    if header is not None:
        robot.insert(0, ET.Comment(" " + header.replace("--", "- -") + " "))
    ET.indent(robot, space="  ")
    return "<?xml version='1.0' encoding='utf-8'?>\n" + ET.tostring(robot, encoding="unicode") + "\n"


def provenance(path: str | os.PathLike) -> str | None:
    """The first comment of a URDF file (for the parts: where it came from, its licence, what was changed)."""
    match = re.search(r"<!--(.*?)-->", Path(path).read_text(), flags=re.DOTALL)
    return " ".join(match.group(1).split()) if match else None


def _resource_elements(robot: ET.Element) -> Iterable[ET.Element]:
    yield from robot.iter("mesh")
    yield from robot.iter("texture")


def _resolve_resource(filename: str, base_dir: Path) -> str:
    if filename.startswith("package://"):
        raise ValueError(f"{filename}: package:// paths cannot be resolved without ROS; use a relative path")
    if filename.startswith("file://"):
        filename = filename[len("file://"):]
    path = Path(filename)
    return str(path if path.is_absolute() else (base_dir / path).resolve())


def absolutize_meshes(robot: ET.Element, base_dir: str | os.PathLike) -> ET.Element:
    """Mesh and texture paths relative to ``base_dir`` made absolute."""
    robot = copy.deepcopy(robot)
    for element in _resource_elements(robot):
        if element.get("filename"):
            element.set("filename", _resolve_resource(element.get("filename"), Path(base_dir)))
    return robot


def relativize_meshes(robot: ET.Element, out_dir: str | os.PathLike) -> ET.Element:
    """Absolute mesh and texture paths made relative to ``out_dir`` (where the URDF will be written)."""
    robot = copy.deepcopy(robot)
    for element in _resource_elements(robot):
        filename = element.get("filename")
        if filename and os.path.isabs(filename):
            element.set("filename", Path(os.path.relpath(filename, out_dir)).as_posix())
    return robot


def mesh_paths(robot: ET.Element) -> list[str]:
    return [e.get("filename") for e in _resource_elements(robot) if e.get("filename")]


# ------------------------------------------------------------------------------------------------ queries

def links(robot: ET.Element) -> list[str]:
    return [link.get("name") for link in robot.findall("link")]


def joints(robot: ET.Element) -> dict[str, ET.Element]:
    return {joint.get("name"): joint for joint in robot.findall("joint")}


def movable_joints(robot: ET.Element) -> list[str]:
    return [name for name, joint in joints(robot).items() if joint.get("type") in MOVABLE_TYPES]


def root_link(robot: ET.Element) -> str:
    children = {joint.find("child").get("link") for joint in robot.findall("joint")}
    roots = [name for name in links(robot) if name not in children]
    if len(roots) != 1:
        raise ValueError(f"robot {robot.get('name')!r} has {len(roots)} root links: {roots}")
    return roots[0]


def _floats(text: str) -> Vec3:
    values = tuple(float(v) for v in text.split())
    if len(values) != 3:
        raise ValueError(f"expected 3 numbers, got {text!r}")
    return values  # type: ignore[return-value]


def _is_empty_link(link: ET.Element) -> bool:
    return not any(link.find(tag) is not None for tag in ("inertial", "visual", "collision"))


# ------------------------------------------------------------------------------------------------ edits

def reroot(robot: ET.Element, new_root: str) -> ET.Element:
    """Only the subtree below ``new_root`` (its ancestors and their other branches are dropped).

    Refuses to drop a link with mass or geometry: re-rooting is for the empty ``world`` frames parts carry.
    """
    robot = copy.deepcopy(robot)
    if new_root not in links(robot):
        raise KeyError(f"robot {robot.get('name')!r} has no link {new_root!r}")
    by_parent: dict[str, list[ET.Element]] = {}
    for joint in robot.findall("joint"):
        by_parent.setdefault(joint.find("parent").get("link"), []).append(joint)
    keep_links, keep_joints, stack = {new_root}, set(), [new_root]
    while stack:
        for joint in by_parent.get(stack.pop(), []):
            keep_joints.add(joint.get("name"))
            child = joint.find("child").get("link")
            keep_links.add(child)
            stack.append(child)
    for link in robot.findall("link"):
        if link.get("name") not in keep_links:
            if not _is_empty_link(link):
                raise ValueError(f"re-rooting at {new_root!r} would drop link {link.get('name')!r}, which has "
                                 "mass or geometry")
            robot.remove(link)
    for joint in robot.findall("joint"):
        if joint.get("name") not in keep_joints:
            robot.remove(joint)
    for element in list(robot):  # transmissions / gazebo blocks of what was dropped
        if element.tag in ("transmission", "gazebo"):
            robot.remove(element)
    return robot


def rename(robot: ET.Element, mapping: Mapping[str, str] | Callable[[str], str],
           materials: bool = False) -> ET.Element:
    """Links and joints renamed (and every reference to them: parent/child, mimic); ``mapping`` may be a
    dict (names not in it are kept) or a function. ``materials=True`` renames material names too."""
    fn = mapping if callable(mapping) else (lambda name: mapping.get(name, name))
    robot = copy.deepcopy(robot)
    for link in robot.findall("link"):
        link.set("name", fn(link.get("name")))
    for joint in robot.findall("joint"):
        joint.set("name", fn(joint.get("name")))
        for tag in ("parent", "child"):
            joint.find(tag).set("link", fn(joint.find(tag).get("link")))
        mimic = joint.find("mimic")
        if mimic is not None:
            mimic.set("joint", fn(mimic.get("joint")))
    if materials:
        for material in robot.iter("material"):
            material.set("name", fn(material.get("name")))
    for element in list(robot):
        if element.tag in ("transmission", "gazebo"):  # references we do not rewrite: drop them
            robot.remove(element)
    _check_unique(robot)
    return robot


def add_prefix(robot: ET.Element, prefix: str) -> ET.Element:
    """Every link and joint name prefixed (``prefix=""`` returns an unchanged copy)."""
    return rename(robot, lambda name: prefix + name) if prefix else copy.deepcopy(robot)


def replace_prefix(robot: ET.Element, old: str, new: str) -> ET.Element:
    """Names starting with ``old`` get ``new`` instead (right arm -> left arm: ``right_`` -> ``left_``)."""
    return rename(robot, lambda name: new + name[len(old):] if name.startswith(old) else name)


def attach(parent: ET.Element, child: ET.Element, parent_link: str, joint_name: str,
           xyz: Iterable[float] = (0.0, 0.0, 0.0), rpy: Iterable[float] = (0.0, 0.0, 0.0)) -> ET.Element:
    """``child`` hung under ``parent_link`` of ``parent`` by a fixed joint ``joint_name`` whose origin is the
    child root link's pose in ``parent_link``. Names must not collide; materials of the child whose name
    the parent already uses for a different definition are renamed ``<child robot name>_<name>``."""
    if parent_link not in links(parent):
        raise KeyError(f"robot {parent.get('name')!r} has no link {parent_link!r}")
    merged = copy.deepcopy(parent)
    child = _deconflict_materials(merged, child)
    clash = (set(links(merged)) | set(joints(merged)) | {joint_name}) & (set(links(child)) | set(joints(child)))
    if clash:
        raise ValueError(f"attaching {child.get('name')!r} under {parent_link!r}: names used twice: {sorted(clash)}"
                         " (give the part a prefix)")
    child_root = root_link(child)
    for element in child:
        if element.tag == "material" and element.get("name") in _materials(merged):
            continue  # same definition already there
        merged.append(copy.deepcopy(element))
    joint = ET.SubElement(merged, "joint", name=joint_name, type="fixed")
    ET.SubElement(joint, "parent", link=parent_link)
    ET.SubElement(joint, "child", link=child_root)
    ET.SubElement(joint, "origin", xyz=_fmt(xyz), rpy=_fmt(rpy))
    _check_unique(merged)
    return merged


def snap_right_angles(robot: ET.Element, tol_rad: float) -> ET.Element:
    """Every ``rpy`` angle within ``tol_rad`` of a multiple of pi/2 set to it exactly.

    For models expanded from xacros that round pi (movo_description: ``M_PI = 3.14159``, 2.7e-6 rad short):
    the rounding breaks the left/right symmetry of the kinematics by micrometres.
    """
    robot = copy.deepcopy(robot)
    for origin in robot.iter("origin"):
        if origin.get("rpy"):
            origin.set("rpy", _fmt(snap_angle(a, tol_rad) for a in _floats(origin.get("rpy"))))
    return robot


def snap_angle(angle: float, tol_rad: float) -> float:
    quarter = round(angle / (math.pi / 2))
    return quarter * (math.pi / 2) if abs(angle - quarter * (math.pi / 2)) <= tol_rad else float(angle)


def _materials(robot: ET.Element) -> dict[str, bytes]:
    """Material name -> its definition (color/texture), over top-level and inline materials."""
    found: dict[str, bytes] = {}
    for material in robot.iter("material"):
        if len(material):
            found.setdefault(material.get("name"), b"".join(ET.tostring(c) for c in material))
    return found


def _deconflict_materials(parent: ET.Element, child: ET.Element) -> ET.Element:
    ours, theirs = _materials(parent), _materials(child)
    clashing = {name for name, body in theirs.items() if name in ours and ours[name] != body}
    if not clashing:
        return child
    child = copy.deepcopy(child)
    tag = child.get("name") or "part"
    for material in child.iter("material"):
        if material.get("name") in clashing:
            material.set("name", f"{tag}_{material.get('name')}")
    return child


def _check_unique(robot: ET.Element) -> None:
    for kind in ("link", "joint"):
        names = [e.get("name") for e in robot.findall(kind)]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"robot {robot.get('name')!r}: {kind} names used twice: {dup}")


def _fmt(values: Iterable[float]) -> str:
    return " ".join(repr(float(v)) for v in values)


# ------------------------------------------------------------------------------------------------ transforms

_PLANE_NORMALS = {"xz": 1, "yz": 0, "xy": 2}


def reflection(plane: str = "xz") -> np.ndarray:
    """The 3x3 reflection through a coordinate plane (``xz``: y -> -y, the left/right plane of REP 103)."""
    if plane not in _PLANE_NORMALS:
        raise ValueError(f"plane must be one of {sorted(_PLANE_NORMALS)}, not {plane!r}")
    m = np.eye(3)
    m[_PLANE_NORMALS[plane], _PLANE_NORMALS[plane]] = -1.0
    return m


def mirrored_origin(xyz: Iterable[float], rpy: Iterable[float], plane: str = "xz",
                    mirror_rotation: bool = True) -> tuple[Vec3, Vec3]:
    """A mount origin mirrored through ``plane`` of the parent link.

    The translation is always reflected. ``mirror_rotation=True`` conjugates the rotation (``M R M``, the
    mirror image of the mount frame, still right-handed); ``False`` keeps it, which is what a robot does
    whose left and right arms are the same (not chiral) hardware mounted side by side, e.g. the MOVO's Jacos.
    """
    m = reflection(plane)
    t = m @ np.asarray(list(xyz), dtype=float)
    r = rpy_to_matrix(rpy)
    rotation = matrix_to_rpy(m @ r @ m) if mirror_rotation else tuple(float(v) for v in rpy)
    return tuple(float(v) for v in t), rotation  # type: ignore[return-value]

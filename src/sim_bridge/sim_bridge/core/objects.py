"""Procedural rigid and articulated objects, generated as URDF from primitives and procedural meshes.

Every model is built in its own frame: origin at the centre of its footprint on the support, z up;
cabinets (microwave, fridge) face +x (the door is on the +x side; "left" and "right" are as seen by
someone standing in front of the door).  Lengths in metres, masses in kilograms, angles in the
parameters in degrees (the URDF gets radians).

Link names are the parts perception asks for: the base link of every generated model is ``body``;
cabinets add ``door`` (revolute joint ``door_hinge``, 0 = closed, positive opens) and ``handle``
(fixed to the door); the cup adds ``handle``.  Masses are distributed over the links by the volume
of their collision shapes unless a link's mass is given; inertia tensors are computed from the
collision shapes at uniform density (load with ``URDF_USE_INERTIA_FROM_FILE``: pybullet's own
estimate uses the compound's bounding box).

Real-world sizes and masses used as defaults (all overridable per scene):

============  ===========================================  =========
object        size (m)                                     mass (kg)
============  ===========================================  =========
table         1.2 x 0.8 top, 0.75 high, 0.04 top           25 (fixed)
microwave     0.50 w x 0.38 d x 0.30 h, 0.12 control panel 12.0 (door 1.5, handle 0.1)
fridge        0.60 w x 0.65 d x 1.70 h, 3 shelves          65.0 (door 8.0, handle 0.4)
toaster       0.28 x 0.17 x 0.19, 2 slots 0.13 x 0.035     1.6
              x 0.15 deep
plate         0.26 diameter, 0.022 high                     0.5
cup           0.08 diameter, 0.095 high, 5 mm wall, handle  0.30
milk box      0.07 x 0.07 x 0.195 + 0.03 gable (1 l)        1.05
bread slice   0.10 x 0.105 x 0.012                          0.03
============  ===========================================  =========
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal
from xml.sax.saxutils import quoteattr

import numpy as np

from contact_geometry.mass import mesh_mass_properties
from contact_geometry.rotations import rpy_to_matrix
from sim_bridge.core.meshes import Mesh, cached_file, prism, revolve, tube

RGBA = tuple[float, float, float, float]

__all__ = [
    "MODELS",
    "BoxParams",
    "BreadSliceParams",
    "CabinetParams",
    "CupParams",
    "CylinderParams",
    "FridgeParams",
    "Joint",
    "Link",
    "MicrowaveParams",
    "MilkBoxParams",
    "PlateParams",
    "Shape",
    "SphereParams",
    "TableParams",
    "ToasterParams",
    "UrdfModel",
    "box_model",
    "bread_slice_model",
    "cabinet_model",
    "cup_model",
    "cylinder_model",
    "floor_model",
    "milk_box_model",
    "plate_model",
    "sphere_model",
    "table_model",
    "toaster_model",
]


# ---------------------------------------------------------------------------------------------------------------
# URDF model
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Shape:
    """A primitive of a link: ``box`` (size = full extents), ``cylinder`` (radius, length along z),
    ``sphere`` (radius,) or ``mesh`` (a closed mesh; convex where it collides, as pybullet uses the hull)."""

    kind: Literal["box", "cylinder", "sphere", "mesh"]
    size: tuple[float, ...] = ()
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rgba: RGBA = (0.7, 0.7, 0.7, 1.0)
    mesh: Mesh | None = None
    visual: bool = True
    collision: bool = True

    def unit_mass_properties(self) -> tuple[float, np.ndarray, np.ndarray]:
        """Volume, centroid (link frame) and inertia about the centroid (link axes) per unit density."""
        R = rpy_to_matrix(self.rpy)
        if self.kind == "box":
            x, y, z = self.size
            vol = x * y * z
            inertia = vol / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
            centre = np.zeros(3)
        elif self.kind == "cylinder":
            r, h = self.size
            vol = math.pi * r * r * h
            inertia = vol * np.diag([(3 * r * r + h * h) / 12.0, (3 * r * r + h * h) / 12.0, r * r / 2.0])
            centre = np.zeros(3)
        elif self.kind == "sphere":
            (r,) = self.size
            vol = 4.0 / 3.0 * math.pi * r**3
            inertia = vol * 0.4 * r * r * np.eye(3)
            centre = np.zeros(3)
        else:
            assert self.mesh is not None
            vol, centre, inertia = mesh_mass_properties(self.mesh.vertices, self.mesh.faces)
        return vol, np.asarray(self.xyz) + R @ centre, R @ inertia @ R.T


@dataclass
class Link:
    name: str
    shapes: list[Shape]
    mass_kg: float | None = None  # None: a share of the model's remaining mass, by collision volume


@dataclass(frozen=True)
class Joint:
    name: str
    type: Literal["revolute", "prismatic", "fixed"]
    parent: str
    child: str
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    axis: tuple[float, float, float] = (0.0, 0.0, 1.0)
    lower: float = 0.0
    upper: float = 0.0
    effort: float = 100.0
    velocity: float = 10.0


@dataclass
class UrdfModel:
    """A URDF built from :class:`Link` s and :class:`Joint` s; ``mass_kg`` is the whole model's mass."""

    name: str
    links: list[Link]
    joints: list[Joint] = field(default_factory=list)
    mass_kg: float = 1.0
    joint_friction_nm: float = 0.0  # holding torque of each movable joint (a velocity motor at 0)

    def link_masses(self) -> dict[str, float]:
        fixed = {ln.name: ln.mass_kg for ln in self.links if ln.mass_kg is not None}
        rest = self.mass_kg - sum(fixed.values())
        free = [ln for ln in self.links if ln.mass_kg is None]
        if free and rest <= 0:
            raise ValueError(f"{self.name}: the links' given masses leave nothing for {[ln.name for ln in free]}")
        vols = {ln.name: sum(s.unit_mass_properties()[0] for s in ln.shapes if s.collision) for ln in free}
        total = sum(vols.values())
        out = dict(fixed)
        for ln in free:
            out[ln.name] = rest * vols[ln.name] / total if total > 0 else rest / len(free)
        return out

    def to_urdf(self, cache: Path | None = None) -> str:
        masses = self.link_masses()
        parts = [f'<?xml version="1.0"?>\n<robot name={quoteattr(self.name)}>']
        for link in self.links:
            parts.append(_link_xml(link, masses[link.name], cache))
        for j in self.joints:
            parts.append(_joint_xml(j))
        parts.append("</robot>\n")
        return "\n".join(parts)

    def write(self, cache: Path | None = None) -> Path:
        return cached_file(self.to_urdf(cache), self.name, ".urdf", cache)


def _fmt(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def _geometry_xml(shape: Shape, cache: Path | None, stem: str) -> str:
    if shape.kind == "box":
        return f'<box size="{_fmt(shape.size)}"/>'
    if shape.kind == "cylinder":
        return f'<cylinder radius="{shape.size[0]:.9g}" length="{shape.size[1]:.9g}"/>'
    if shape.kind == "sphere":
        return f'<sphere radius="{shape.size[0]:.9g}"/>'
    assert shape.mesh is not None
    path = cached_file(shape.mesh.obj_text(stem), stem, ".obj", cache)
    return f'<mesh filename={quoteattr(str(path))} scale="1 1 1"/>'


def _link_xml(link: Link, mass: float, cache: Path | None) -> str:
    props = [s.unit_mass_properties() for s in link.shapes if s.collision]
    vol = sum(v for v, _, _ in props)
    if vol > 0:
        density = mass / vol
        com = sum(v * c for v, c, _ in props) / vol
        inertia = np.zeros((3, 3))
        for v, c, i in props:
            d = c - com
            inertia += density * (i + v * (d @ d * np.eye(3) - np.outer(d, d)))
    else:  # a purely visual link: a small sphere's inertia keeps the dynamics well posed
        com, inertia = np.zeros(3), max(mass, 1e-6) * 4e-5 * np.eye(3)
    lines = [f"  <link name={quoteattr(link.name)}>"]
    lines.append(
        f'    <inertial><origin xyz="{_fmt(com)}" rpy="0 0 0"/><mass value="{mass:.9g}"/>'
        f'<inertia ixx="{inertia[0, 0]:.9g}" ixy="{inertia[0, 1]:.9g}" ixz="{inertia[0, 2]:.9g}" '
        f'iyy="{inertia[1, 1]:.9g}" iyz="{inertia[1, 2]:.9g}" izz="{inertia[2, 2]:.9g}"/></inertial>'
    )
    for k, s in enumerate(link.shapes):
        origin = f'<origin xyz="{_fmt(s.xyz)}" rpy="{_fmt(s.rpy)}"/>'
        geom = _geometry_xml(s, cache, f"{link.name}_{k}")
        if s.visual:
            lines.append(
                f"    <visual>{origin}<geometry>{geom}</geometry>"
                f'<material name="{link.name}_{k}"><color rgba="{_fmt(s.rgba)}"/></material></visual>'
            )
        if s.collision:
            lines.append(f"    <collision>{origin}<geometry>{geom}</geometry></collision>")
    lines.append("  </link>")
    return "\n".join(lines)


def _joint_xml(j: Joint) -> str:
    lines = [f"  <joint name={quoteattr(j.name)} type={quoteattr(j.type)}>"]
    lines.append(f"    <parent link={quoteattr(j.parent)}/><child link={quoteattr(j.child)}/>")
    lines.append(f'    <origin xyz="{_fmt(j.xyz)}" rpy="{_fmt(j.rpy)}"/>')
    if j.type != "fixed":
        lines.append(f'    <axis xyz="{_fmt(j.axis)}"/>')
        lines.append(
            f'    <limit lower="{j.lower:.9g}" upper="{j.upper:.9g}" effort="{j.effort:.9g}" '
            f'velocity="{j.velocity:.9g}"/>'
        )
    lines.append("  </joint>")
    return "\n".join(lines)


def _box(size, xyz=(0.0, 0.0, 0.0), rgba=(0.7, 0.7, 0.7, 1.0), rpy=(0.0, 0.0, 0.0), **kw) -> Shape:
    return Shape("box", tuple(float(s) for s in size), tuple(float(v) for v in xyz), tuple(rpy), tuple(rgba), **kw)


# ---------------------------------------------------------------------------------------------------------------
# Parameters of the generated objects (the ``params`` of a scene file's object entry)
# ---------------------------------------------------------------------------------------------------------------

WOOD: RGBA = (0.62, 0.45, 0.30, 1.0)
WHITE: RGBA = (0.93, 0.93, 0.92, 1.0)
STEEL: RGBA = (0.72, 0.73, 0.75, 1.0)
DARK: RGBA = (0.12, 0.12, 0.13, 1.0)


@dataclass(frozen=True)
class TableParams:
    """The table of a scene (its ``table`` section).  The top surface is at ``height_m``."""

    size_m: tuple[float, float] = (1.2, 0.8)  # top, x by y
    height_m: float = 0.75  # top surface above the floor
    thickness_m: float = 0.04
    center_xy: tuple[float, float] = (0.0, 0.0)
    leg_m: float = 0.05  # square legs, inset by one leg width
    mass_kg: float = 25.0
    friction: float = 0.8
    rgba: RGBA = WOOD


@dataclass(frozen=True)
class BoxParams:
    size_m: tuple[float, float, float] = (0.05, 0.05, 0.05)
    mass_kg: float = 0.1
    rgba: RGBA = (0.85, 0.3, 0.2, 1.0)


@dataclass(frozen=True)
class CylinderParams:
    radius_m: float = 0.03
    length_m: float = 0.1
    mass_kg: float = 0.2
    rgba: RGBA = (0.2, 0.5, 0.85, 1.0)


@dataclass(frozen=True)
class SphereParams:
    radius_m: float = 0.03
    mass_kg: float = 0.1
    rgba: RGBA = (0.3, 0.75, 0.3, 1.0)


@dataclass(frozen=True)
class CabinetParams:
    """A box cabinet with a hollow interior and a hinged door carrying a handle."""

    size_m: tuple[float, float, float] = (0.38, 0.50, 0.30)  # depth (x), width (y), height (z); door excluded
    wall_m: float = 0.02
    door_thickness_m: float = 0.03
    panel_width_m: float = 0.12  # closed compartment beside the door on the handle side; 0 = none
    hinge: Literal["left", "right"] = "left"  # seen from the front
    open_limit_deg: float = 110.0
    shelves: int = 0
    window: bool = True  # a dark pane on the door (visual only)
    handle_length_m: float = 0.16
    handle_inset_m: float = 0.035  # handle axis from the door's free edge
    handle_height_m: float | None = None  # handle centre above the cabinet's bottom; None = door middle
    handle_standoff_m: float = 0.035
    body_mass_kg: float = 10.4
    door_mass_kg: float = 1.5
    handle_mass_kg: float = 0.1
    door_friction_nm: float = 0.3  # torque that holds the door where it is left
    body_rgba: RGBA = (0.85, 0.85, 0.86, 1.0)
    door_rgba: RGBA = (0.25, 0.25, 0.27, 1.0)
    handle_rgba: RGBA = STEEL


@dataclass(frozen=True)
class MicrowaveParams(CabinetParams):
    """A 0.9 cu ft countertop microwave: door hinged on the left, control panel on the right."""


@dataclass(frozen=True)
class FridgeParams(CabinetParams):
    """A full-size single-door fridge standing on the floor."""

    size_m: tuple[float, float, float] = (0.65, 0.60, 1.70)
    wall_m: float = 0.04
    door_thickness_m: float = 0.05
    panel_width_m: float = 0.0
    hinge: Literal["left", "right"] = "right"
    open_limit_deg: float = 120.0
    shelves: int = 3
    window: bool = False
    handle_length_m: float = 0.35
    handle_inset_m: float = 0.05
    handle_height_m: float | None = 1.05
    handle_standoff_m: float = 0.045
    body_mass_kg: float = 56.6
    door_mass_kg: float = 8.0
    handle_mass_kg: float = 0.4
    door_friction_nm: float = 1.5
    body_rgba: RGBA = WHITE
    door_rgba: RGBA = (0.96, 0.96, 0.95, 1.0)


@dataclass(frozen=True)
class ToasterParams:
    """A toaster: a box with slots open at the top (long axis x)."""

    size_m: tuple[float, float, float] = (0.28, 0.17, 0.19)
    slots: int = 2
    slot_size_m: tuple[float, float, float] = (0.13, 0.035, 0.15)  # length (x), width (y), depth (z)
    mass_kg: float = 1.6
    rgba: RGBA = STEEL


@dataclass(frozen=True)
class PlateParams:
    diameter_m: float = 0.26
    base_diameter_m: float = 0.18  # flat bottom
    height_m: float = 0.022
    thickness_m: float = 0.005
    mass_kg: float = 0.5
    rim_segments: int = 16  # collision boxes of the rim
    rgba: RGBA = WHITE


@dataclass(frozen=True)
class CupParams:
    """A mug: an open cylinder (hollow: a wall of boxes on a base disc) with a D-shaped handle link."""

    diameter_m: float = 0.08
    height_m: float = 0.095
    wall_m: float = 0.005
    bottom_m: float = 0.008
    handle_reach_m: float = 0.032  # how far the handle stands off the wall
    handle_height_m: float = 0.06
    handle_section_m: float = 0.012
    wall_segments: int = 16
    mass_kg: float = 0.30
    rgba: RGBA = (0.20, 0.40, 0.75, 1.0)


@dataclass(frozen=True)
class MilkBoxParams:
    """A 1-litre gable-top carton."""

    size_m: tuple[float, float, float] = (0.07, 0.07, 0.195)  # the box below the gable
    gable_height_m: float = 0.03
    mass_kg: float = 1.05
    rgba: RGBA = (0.95, 0.95, 0.97, 1.0)
    top_rgba: RGBA = (0.15, 0.35, 0.80, 1.0)


@dataclass(frozen=True)
class BreadSliceParams:
    """A slice of sandwich bread lying flat: a rectangle with a rounded crown, extruded."""

    width_m: float = 0.10
    length_m: float = 0.105  # including the crown
    crown_m: float = 0.035
    thickness_m: float = 0.012
    mass_kg: float = 0.03
    rgba: RGBA = (0.86, 0.70, 0.45, 1.0)


# ---------------------------------------------------------------------------------------------------------------
# Builders
# ---------------------------------------------------------------------------------------------------------------


def floor_model() -> UrdfModel:
    """The ground: a thick collision slab below z = 0 and a large visual tile.

    The tile is 10 cm thick although only its top shows: pybullet's OpenGL renderer tessellates a
    box through a convex hull that flattens one much thinner than it is wide (8 m x 1 cm became a
    plane through its centre, 5 mm below the top).
    """
    shapes = [
        _box((20.0, 20.0, 1.0), (0.0, 0.0, -0.5), visual=False),
        _box((8.0, 8.0, 0.1), (0.0, 0.0, -0.05), rgba=(0.55, 0.55, 0.52, 1.0), collision=False),
    ]
    return UrdfModel("floor", [Link("body", shapes)], mass_kg=1.0)


def table_model(p: TableParams) -> UrdfModel:
    sx, sy = p.size_m
    h, t, leg = p.height_m, p.thickness_m, p.leg_m
    if min(sx, sy, h, t, leg) <= 0 or t >= h or 3 * leg >= min(sx, sy):
        raise ValueError("table: sizes must be positive, thickness below height, legs narrower than a third of the top")
    shapes = [_box((sx, sy, t), (0.0, 0.0, h - t / 2), p.rgba)]
    lx, ly = sx / 2 - 1.5 * leg, sy / 2 - 1.5 * leg
    for x in (-lx, lx):
        for y in (-ly, ly):
            shapes.append(_box((leg, leg, h - t), (x, y, (h - t) / 2), p.rgba))
    return UrdfModel("table", [Link("body", shapes)], mass_kg=p.mass_kg)


def box_model(p: BoxParams) -> UrdfModel:
    return UrdfModel("box", [Link("body", [_box(p.size_m, (0.0, 0.0, p.size_m[2] / 2), p.rgba)])], mass_kg=p.mass_kg)


def cylinder_model(p: CylinderParams) -> UrdfModel:
    shape = Shape("cylinder", (p.radius_m, p.length_m), (0.0, 0.0, p.length_m / 2), rgba=p.rgba)
    return UrdfModel("cylinder", [Link("body", [shape])], mass_kg=p.mass_kg)


def sphere_model(p: SphereParams) -> UrdfModel:
    shape = Shape("sphere", (p.radius_m,), (0.0, 0.0, p.radius_m), rgba=p.rgba)
    return UrdfModel("sphere", [Link("body", [shape])], mass_kg=p.mass_kg)


def cabinet_model(p: CabinetParams, name: str = "cabinet") -> UrdfModel:
    D, W, H = p.size_m
    w, t = p.wall_m, p.door_thickness_m
    if min(D, W, H, w, t) <= 0 or 2 * w >= min(D, W, H):
        raise ValueError(f"{name}: sizes must be positive and walls thinner than half the body")
    if not 0 <= p.panel_width_m < W - 2 * w:
        raise ValueError(f"{name}: panel_width_m must leave room for the door")
    if not 0 < p.open_limit_deg <= 180:
        raise ValueError(f"{name}: open_limit_deg must be in (0, 180]")
    s = 1.0 if p.hinge == "left" else -1.0  # the free (handle) side is +y for a left hinge
    body = [
        _box((D, W, w), (0, 0, w / 2), p.body_rgba),  # bottom
        _box((D, W, w), (0, 0, H - w / 2), p.body_rgba),  # top
        _box((D, w, H - 2 * w), (0, -W / 2 + w / 2, H / 2), p.body_rgba),  # -y: the left side seen from the front
        _box((D, w, H - 2 * w), (0, W / 2 - w / 2, H / 2), p.body_rgba),
        _box((w, W - 2 * w, H - 2 * w), (-D / 2 + w / 2, 0, H / 2), p.body_rgba),  # back
    ]
    door_w = W - p.panel_width_m
    if p.panel_width_m > 0:
        # The control compartment: solid, flush with the closed door's face.
        py = s * (W / 2 - p.panel_width_m / 2)
        body.append(
            _box((D - w + t, p.panel_width_m - w, H - 2 * w), ((w + t) / 2, py - s * w / 2, H / 2), p.body_rgba)
        )
    cavity_w = W - 2 * w - max(p.panel_width_m - w, 0.0)
    cavity_y = -s * (W / 2 - w) + s * cavity_w / 2
    for k in range(p.shelves):
        z = w + (H - 2 * w) * (k + 1) / (p.shelves + 1)
        body.append(_box((D - w - 0.02, cavity_w, 0.012), (w / 2 - 0.01, cavity_y, z), (0.8, 0.85, 0.9, 1.0)))

    door = [_box((t, door_w, H), (t / 2, s * door_w / 2, H / 2), p.door_rgba)]
    if p.window:
        door.append(_box((0.002, door_w * 0.62, H * 0.6), (t + 0.001, s * door_w * 0.45, H / 2), DARK, collision=False))
    lh, so = p.handle_length_m, p.handle_standoff_m
    bar = 0.02
    handle = [
        _box((bar, bar, lh), (0.0, 0.0, 0.0), p.handle_rgba),
        _box((so, 0.015, 0.015), (-so / 2 - bar / 2, 0.0, lh / 2 - 0.02), p.handle_rgba),
        _box((so, 0.015, 0.015), (-so / 2 - bar / 2, 0.0, -lh / 2 + 0.02), p.handle_rgba),
    ]
    zh = H / 2 if p.handle_height_m is None else p.handle_height_m
    if not lh / 2 <= zh <= H - lh / 2:
        raise ValueError(f"{name}: the handle does not fit on the door at handle_height_m={zh}")
    links = [
        Link("body", body, p.body_mass_kg),
        Link("door", door, p.door_mass_kg),
        Link("handle", handle, p.handle_mass_kg),
    ]
    joints = [
        Joint(
            "door_hinge",
            "revolute",
            "body",
            "door",
            xyz=(D / 2, -s * W / 2, 0.0),
            axis=(0.0, 0.0, -s),  # positive angles swing the free edge out of the front
            lower=0.0,
            upper=math.radians(p.open_limit_deg),
        ),
        Joint("handle_joint", "fixed", "door", "handle", xyz=(t + so + bar / 2, s * (door_w - p.handle_inset_m), zh)),
    ]
    mass = p.body_mass_kg + p.door_mass_kg + p.handle_mass_kg
    return UrdfModel(name, links, joints, mass_kg=mass, joint_friction_nm=p.door_friction_nm)


def toaster_model(p: ToasterParams) -> UrdfModel:
    L, W, H = p.size_m
    sl, sw, sd = p.slot_size_m
    n = p.slots
    gap = (W - n * sw) / (n + 1)
    if n < 1 or sl >= L or gap <= 0.005 or sd >= H - 0.01:
        raise ValueError("toaster: the slots must fit inside the body with walls of at least 5 mm")
    shapes = [_box((L, W, H - sd), (0, 0, (H - sd) / 2), p.rgba)]  # below the slots
    zc = H - sd / 2
    end = (L - sl) / 2
    for x in (-(sl + end) / 2, (sl + end) / 2):
        shapes.append(_box((end, W, sd), (x, 0, zc), p.rgba))
    edges = [-W / 2]
    for k in range(n):
        lo = -W / 2 + gap * (k + 1) + sw * k
        edges += [lo, lo + sw]
    edges.append(W / 2)
    for y0, y1 in zip(edges[0::2], edges[1::2]):  # the walls between and beside the slots
        shapes.append(_box((sl, y1 - y0, sd), (0, (y0 + y1) / 2, zc), p.rgba))
    return UrdfModel("toaster", [Link("body", shapes)], mass_kg=p.mass_kg)


def plate_model(p: PlateParams) -> UrdfModel:
    R, Rb, h, t = p.diameter_m / 2, p.base_diameter_m / 2, p.height_m, p.thickness_m
    if not 0 < Rb < R or not 0 < t < h:
        raise ValueError("plate: need base_diameter_m < diameter_m and thickness_m < height_m")
    profile = [(0.0, 0.0), (Rb, 0.0), (R, h - t), (R, h), (Rb - 0.3 * t, t), (0.0, t)]
    shapes = [Shape("mesh", mesh=revolve(profile, 48), rgba=p.rgba, collision=False)]
    shapes.append(Shape("cylinder", (Rb, t), (0.0, 0.0, t / 2), rgba=p.rgba, visual=False))
    slope = math.atan2(h - t, R - Rb)
    run = math.hypot(R - Rb, h - t)
    rm, zm = (R + Rb) / 2, (h - t) / 2 + t / 2
    chord = 2 * math.pi * rm / p.rim_segments * 1.08
    for k in range(p.rim_segments):
        th = 2 * math.pi * k / p.rim_segments
        shapes.append(
            _box((run, chord, t), (rm * math.cos(th), rm * math.sin(th), zm), rpy=(0.0, -slope, th), visual=False)
        )
    return UrdfModel("plate", [Link("body", shapes)], mass_kg=p.mass_kg)


def cup_model(p: CupParams) -> UrdfModel:
    R, H, w, b = p.diameter_m / 2, p.height_m, p.wall_m, p.bottom_m
    if not 0 < w < R or not 0 < b < H:
        raise ValueError("cup: need 0 < wall_m < radius and 0 < bottom_m < height_m")
    profile = [(0.0, 0.0), (R, 0.0), (R, H), (R - w, H), (R - w, b), (0.0, b)]
    body = [Shape("mesh", mesh=revolve(profile, 40), rgba=p.rgba, collision=False)]
    body.append(Shape("cylinder", (R, b), (0.0, 0.0, b / 2), rgba=p.rgba, visual=False))
    n = p.wall_segments
    rm = R - w / 2
    chord = 2 * math.pi * rm / n * 1.1
    for k in range(n):
        th = 2 * math.pi * k / n
        centre = (rm * math.cos(th), rm * math.sin(th), b + (H - b) / 2)
        body.append(_box((w, chord, H - b), centre, rpy=(0, 0, th), visual=False))
    # The handle link's frame sits on the outer wall at the handle's mid-height, x pointing out.
    reach, hh, sec = p.handle_reach_m, p.handle_height_m, p.handle_section_m
    if hh > H - 0.01:
        raise ValueError("cup: handle_height_m must be below the cup's height")
    arc = [(reach * math.sin(a), 0.0, (hh / 2 - sec / 2) * math.cos(a)) for a in np.linspace(0.0, math.pi, 13)]
    handle = [Shape("mesh", mesh=tube(arc, sec / 2, 10), xyz=(-0.002, 0.0, 0.0), rgba=p.rgba, collision=False)]
    handle += [
        _box((reach, sec, sec), (reach / 2 - 0.002, 0.0, hh / 2 - sec / 2), visual=False),
        _box((reach, sec, sec), (reach / 2 - 0.002, 0.0, -hh / 2 + sec / 2), visual=False),
        _box((sec, sec, hh), (reach - sec / 2, 0.0, 0.0), visual=False),
    ]
    links = [Link("body", body), Link("handle", handle)]
    joints = [Joint("handle_joint", "fixed", "body", "handle", xyz=(R, 0.0, b + (H - b) / 2))]
    return UrdfModel("cup", links, joints, mass_kg=p.mass_kg)


def milk_box_model(p: MilkBoxParams) -> UrdfModel:
    x, y, z = p.size_m
    g = p.gable_height_m
    gable = Mesh(
        np.array(
            [
                [-x / 2, -y / 2, z],
                [x / 2, -y / 2, z],
                [x / 2, y / 2, z],
                [-x / 2, y / 2, z],
                [0.0, -y / 2, z + g],
                [0.0, y / 2, z + g],
            ]
        ),
        np.array([[0, 2, 1], [0, 3, 2], [0, 1, 4], [3, 5, 2], [1, 2, 5], [1, 5, 4], [0, 4, 5], [0, 5, 3]]),
    )
    shapes = [
        _box((x, y, z), (0.0, 0.0, z / 2), p.rgba),
        Shape("mesh", mesh=gable, rgba=p.top_rgba),
        _box((0.004, y, 0.012), (0.0, 0.0, z + g + 0.004), p.top_rgba),  # the sealed fin
    ]
    return UrdfModel("milk_box", [Link("body", shapes)], mass_kg=p.mass_kg)


def bread_slice_model(p: BreadSliceParams) -> UrdfModel:
    a, c = p.width_m / 2, p.crown_m
    straight = p.length_m - c
    if straight <= 0:
        raise ValueError("bread_slice: crown_m must be below length_m")
    outline = [(-a, 0.0), (a, 0.0)]
    outline += [(a * math.cos(t), straight + c * math.sin(t)) for t in np.linspace(0.0, math.pi, 13)]
    outline = np.asarray(outline)
    outline[:, 1] -= p.length_m / 2  # frame at the footprint's centre
    shape = Shape("mesh", mesh=prism(outline, 0.0, p.thickness_m), rgba=p.rgba)
    return UrdfModel("bread_slice", [Link("body", [shape])], mass_kg=p.mass_kg)


# name -> (params type, builder, fixed base by default)
MODELS: dict[str, tuple[type, Callable[..., UrdfModel], bool]] = {
    "box": (BoxParams, box_model, False),
    "cylinder": (CylinderParams, cylinder_model, False),
    "sphere": (SphereParams, sphere_model, False),
    "microwave": (MicrowaveParams, lambda p: cabinet_model(p, "microwave"), True),
    "fridge": (FridgeParams, lambda p: cabinet_model(p, "fridge"), True),
    "toaster": (ToasterParams, toaster_model, False),
    "plate": (PlateParams, plate_model, False),
    "cup": (CupParams, cup_model, False),
    "milk_box": (MilkBoxParams, milk_box_model, False),
    "bread_slice": (BreadSliceParams, bread_slice_model, False),
}

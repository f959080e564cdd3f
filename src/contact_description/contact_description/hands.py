"""Hand models built from URDF with pinocchio, shared by contact synthesis (contact_net) and grasp refinement
(hand_controller); joints and frames always by name.

Hands (:data:`HAND_SPECS`) are data: one YAML per hand in ``config/hands/`` (:func:`load_hand_specs`, strict;
the fields are :class:`HandSpec`'s, documented in ``config/hands/README.md``) — LEAP Hand, Allegro Hand
(evaluation only: ``trainable: false``, :func:`require_trainable` refuses it), the KG-3 gripper (a sub-tree of
the MOVO arm URDF plus pad frames, all from its YAML) and the parallel gripper. A new hand needs a URDF part and
a YAML, no code here.

Frames: every position is in the hand's *root frame*, the root link of its URDF (``root_frame`` in the YAML,
checked), which is also the frame of the hand clouds (``contact_net.core.hand_clouds``) and the pybullet base
frame of the URDF. Metres, radians.

Contact model: a fingertip touches the object at a point ``p`` with outward normal ``n`` when its tip frame is
at ``p + tip_radius_m · n`` (the fingertip as a sphere of that radius; 0 for flat pads).
"""

from __future__ import annotations

import dataclasses
import functools
import hashlib
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from contact_description import assembly
from contact_description.paths import hand_config_dirs, urdf_path
from contact_geometry import io as geometry_io
from contact_geometry.config import load_yaml
from contact_geometry.rotations import xyz_rpy_matrix
from contact_geometry.sampling import farthest_point_indices

COLLISION_SPACING_M = 0.008  # spacing of the points that stand for the hand's surface in penetration checks


class HandNotTrainable(ValueError):
    """An evaluation-only hand (``trainable: false``) was asked for training data."""


@dataclass(frozen=True)
class FingerSpec:
    """A finger: its joints (URDF names, in the order used for its joint vectors) and its tip frame."""

    name: str
    joints: tuple[str, ...]
    tip_frame: str


@dataclass(frozen=True)
class ExtraFrame:
    """A fixed frame added to a generated URDF (a fingertip pad where the URDF has none)."""

    name: str
    parent: str  # a link of the URDF
    xyz: tuple[float, float, float]  # in the parent link [m]
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class SphereSpec:
    """A collision sphere overriding the fitted ones of its link."""

    centre: tuple[float, float, float]  # in the link frame [m]
    radius: float  # [m]


@dataclass(frozen=True)
class HandSpec:
    """A hand beyond its URDF: ``config/hands/<name>.yaml`` (the fields, one to one; README.md there)."""

    name: str
    urdf: str  # a part of contact_description.paths
    root_frame: str  # the URDF's root link (checked): the frame of every hand-relative position
    fingers: tuple[FingerSpec, ...]
    palm_frame: str  # a link of the URDF
    approach: tuple[float, float, float]  # unit, in palm_frame: from the palm towards the grasped object
    tip_radius_m: float  # the tip frame sits this far from the contact point along the surface normal
    contact_band_m: tuple[float, float]  # a touching fingertip's tip-frame distance to the surface [m]
    open_pose: Mapping[str, float] = field(default_factory=dict)  # joint -> rad or m; joints not named: 0
    open_at_upper_limit: bool = False  # open pose = every joint at its upper limit (grippers)
    contact_counts: tuple[int, ...] = (1, 2, 3, 4)  # how many fingers may touch in one example
    standoff_range_m: tuple[float, float] = (0.01, 0.08)  # palm surface to the approached surface point
    trainable: bool = True
    cloud_skip_links: tuple[str, ...] = ()  # links whose visuals are markers, not hand surface
    # "approach": palm along a surface normal (hands); "antipodal": jaws on a pair of opposite surface points
    # (two fingers closing along one line, grippers).
    palm_sampler: str = "approach"
    subtree_root: str = ""  # non-empty: the hand is the sub-tree of ``urdf`` below this link
    extra_frames: tuple[ExtraFrame, ...] = ()
    urdf_note: str = ""  # provenance line written into a generated URDF's header
    collision_pairs: tuple[tuple[str, str], ...] = ()  # finger pairs checked for collision; () = every pair
    collision_spheres: Mapping[str, tuple[SphereSpec, ...]] = field(default_factory=dict)  # link -> overrides
    hardware_joint_order: tuple[str, ...] = ()  # the real hand's joint (motor) order; () = unknown
    mounts: Mapping[str, str] = field(default_factory=dict)  # robot (config/robots) -> link the hand sits on


def _strict(cls, data, where: str):
    """``cls`` from a YAML mapping: every key a field, every field without default present; lists -> tuples."""
    if not isinstance(data, Mapping):
        raise ValueError(f"{where}: expected a mapping, got {type(data).__name__}")
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = set(data) - set(names)
    if unknown:
        raise ValueError(f"{where}: unknown keys {sorted(unknown)}; allowed: {sorted(names)}")
    missing = [n for n, f in names.items() if n not in data and f.default is dataclasses.MISSING
               and f.default_factory is dataclasses.MISSING]
    if missing:
        raise ValueError(f"{where}: missing keys {missing}")
    return cls(**{k: _tupled(v) for k, v in data.items()})


def _tupled(v):
    if isinstance(v, list):
        return tuple(_tupled(x) for x in v)
    if isinstance(v, Mapping):
        return {k: _tupled(x) for k, x in v.items()}
    return v


def spec_from_dict(data: Mapping, where: str = "hand") -> HandSpec:
    """A :class:`HandSpec` from a parsed ``config/hands/<name>.yaml`` (strict: unknown or missing keys raise)."""
    raw = dict(data)
    raw["fingers"] = tuple(_strict(FingerSpec, f, f"{where}.fingers[{i}]")
                           for i, f in enumerate(raw.get("fingers") or []))
    raw["extra_frames"] = tuple(_strict(ExtraFrame, f, f"{where}.extra_frames[{i}]")
                                for i, f in enumerate(raw.get("extra_frames") or []))
    raw["collision_spheres"] = {str(link): tuple(_strict(SphereSpec, s, f"{where}.collision_spheres.{link}")
                                                 for s in spheres)
                                for link, spheres in (raw.get("collision_spheres") or {}).items()}
    pairs = raw.get("collision_pairs", "all")
    raw["collision_pairs"] = () if pairs in ("all", None) else tuple(tuple(str(x) for x in p) for p in pairs)
    raw["open_pose"] = {str(k): float(v) for k, v in (raw.get("open_pose") or {}).items()}
    raw["mounts"] = {str(k): str(v) for k, v in (raw.get("mounts") or {}).items()}
    spec = _strict(HandSpec, raw, where)
    names = [f.name for f in spec.fingers]
    if not names or len(set(names)) != len(names):
        raise ValueError(f"{where}: fingers must be named and unique, got {names}")
    lo, hi = spec.contact_band_m
    if not 0 <= lo < hi:
        raise ValueError(f"{where}: contact_band_m must be 0 <= low < high, got {spec.contact_band_m}")
    for pair in spec.collision_pairs:
        if len(pair) != 2 or not set(pair) <= set(names):
            raise ValueError(f"{where}: collision pair {pair} must name two of the fingers {names}")
    if spec.palm_sampler not in ("approach", "antipodal"):
        raise ValueError(f"{where}: palm_sampler must be approach or antipodal, got {spec.palm_sampler!r}")
    return spec


def load_hand_specs(dirs: list[Path] | None = None) -> dict[str, HandSpec]:
    """Every hand model YAML (a mapping with ``fingers``) of ``dirs`` (default :func:`hand_config_dirs`), by name;
    earlier folders shadow later ones. Other YAMLs there (the drivers' bus configurations) are skipped."""
    specs: dict[str, HandSpec] = {}
    for d in hand_config_dirs() if dirs is None else dirs:
        for path in sorted(Path(d).glob("*.yaml")) if Path(d).is_dir() else []:
            data = load_yaml(path, "hand model", error=ValueError)
            if not isinstance(data, Mapping) or "fingers" not in data:
                continue
            spec = spec_from_dict(data, str(path))
            if spec.name != path.stem:
                raise ValueError(f"{path}: name {spec.name!r} differs from the file name")
            specs.setdefault(spec.name, spec)
    return specs


HAND_SPECS: dict[str, HandSpec] = load_hand_specs()
HAND_NAMES: tuple[str, ...] = tuple(HAND_SPECS)
TRAINABLE_HANDS: tuple[str, ...] = tuple(n for n, s in HAND_SPECS.items() if s.trainable)


def require_trainable(name: str) -> HandSpec:
    """The spec of a hand that may be used for training data; raises for unknown and evaluation-only hands."""
    spec = _spec(name)
    if not spec.trainable:
        raise HandNotTrainable(f"hand {name!r} is reserved for evaluation (the unseen hand) and must not be used "
                               f"for training data; trainable hands: {', '.join(TRAINABLE_HANDS)}")
    return spec


# ---------------------------------------------------------------------------------------------- URDFs


def subtree_urdf_xml(spec: HandSpec) -> str:
    """A hand that is part of a bigger URDF (a gripper of an arm): the sub-tree of ``spec.urdf`` below
    ``spec.subtree_root`` (mesh paths absolute), plus ``spec.extra_frames`` as fixed frames."""
    source = urdf_path(spec.urdf)
    robot = assembly.parse_urdf(source)
    root = spec.subtree_root
    by_parent: dict[str, list[ET.Element]] = {}
    for joint in robot.findall("joint"):
        by_parent.setdefault(joint.find("parent").get("link"), []).append(joint)
    keep_links, keep_joints, stack = {root}, set(), [root]
    while stack:
        for joint in by_parent.get(stack.pop(), []):
            keep_joints.add(joint.get("name"))
            keep_links.add(joint.find("child").get("link"))
            stack.append(joint.find("child").get("link"))
    if root not in {link.get("name") for link in robot.findall("link")}:
        raise ValueError(f"{spec.name}: subtree_root {root!r} is not a link of {source.name}")
    out = ET.Element("robot", {"name": spec.name})
    for element in robot:
        keep = ((element.tag == "link" and element.get("name") in keep_links)
                or (element.tag == "joint" and element.get("name") in keep_joints) or element.tag == "material")
        if keep:
            out.append(element)
    for frame in spec.extra_frames:
        joint = ET.SubElement(out, "joint", {"name": f"{frame.name}_joint", "type": "fixed"})
        ET.SubElement(joint, "parent", {"link": frame.parent})
        ET.SubElement(joint, "child", {"link": frame.name})
        ET.SubElement(joint, "origin", {"xyz": " ".join(f"{v:g}" for v in frame.xyz),
                                        "rpy": " ".join(f"{v:g}" for v in frame.rpy)})
        ET.SubElement(out, "link", {"name": frame.name})
    header = (f"Generated by contact_description.hands from {source.name} (the sub-tree below {root}; "
              f"config/hands/{spec.name}.yaml). {spec.urdf_note}").strip()
    return assembly.to_xml(out, header=header)


def _spec(name: str) -> HandSpec:
    if name not in HAND_SPECS:
        raise KeyError(f"unknown hand {name!r}; hands: {', '.join(HAND_NAMES)}")
    return HAND_SPECS[name]


def hand_urdf_xml(name: str) -> str:
    """The hand's URDF text with absolute mesh paths."""
    return spec_urdf_xml(_spec(name))


def spec_urdf_xml(spec: HandSpec) -> str:
    """The URDF text (absolute mesh paths) of a hand spec."""
    if spec.subtree_root:
        return subtree_urdf_xml(spec)
    return assembly.to_xml(assembly.parse_urdf(urdf_path(spec.urdf)))


def hand_urdf_path(name: str, folder: str | os.PathLike | None = None) -> Path:
    """A URDF file of the hand (for pybullet): the vendored file, or for a generated one a content-addressed
    copy under ``cache_dir()/hands``."""
    spec = _spec(name)
    if not spec.subtree_root:
        return urdf_path(spec.urdf)
    xml = hand_urdf_xml(name)
    path = hands_cache(folder) / f"{name}-{hashlib.sha256(xml.encode()).hexdigest()[:16]}.urdf"
    if not path.is_file():
        geometry_io.atomic_write(path, xml.encode())
    return path


CACHE_ENV = "CONTACT_NET_CACHE"  # the cache folder contact_net uses too (generated URDFs, hand clouds)


def cache_dir() -> Path:
    """``$CONTACT_NET_CACHE``, else ``$XDG_CACHE_HOME/contact_net``, else ``~/.cache/contact_net``."""
    return geometry_io.cache_dir("contact_net", env=CACHE_ENV)


def hands_cache(folder: str | os.PathLike | None = None) -> Path:
    """``folder``, else ``cache_dir()/hands``: where generated hand files are kept."""
    return Path(folder) if folder is not None else cache_dir() / "hands"


# ----------------------------------------------------------------------------------------- geometry


def _origin(element: ET.Element | None) -> np.ndarray:
    if element is None:
        return np.eye(4)
    return xyz_rpy_matrix([float(v) for v in element.get("xyz", "0 0 0").split()],
                          [float(v) for v in element.get("rpy", "0 0 0").split()])


@functools.lru_cache(maxsize=64)
def _load_mesh(filename: str, scale: tuple[float, float, float]):
    import trimesh

    mesh = trimesh.load(filename, force="mesh", process=True)
    mesh.apply_scale(np.asarray(scale))
    trimesh.repair.fix_normals(mesh, multibody=True)
    return mesh


def link_visuals(urdf_xml: str) -> dict[str, list]:
    """Link name -> its visual geometries as ``trimesh.Trimesh`` in the link frame (meshes, boxes, cylinders,
    spheres)."""
    import trimesh

    out: dict[str, list] = {}
    for link in ET.fromstring(urdf_xml).findall("link"):
        meshes = []
        for visual in link.findall("visual"):
            geometry = visual.find("geometry")
            shape = next(iter(geometry), None) if geometry is not None else None
            if shape is None:
                continue
            if shape.tag == "mesh":
                scale = tuple(float(v) for v in shape.get("scale", "1 1 1").split())
                mesh = _load_mesh(shape.get("filename"), scale).copy()
            elif shape.tag == "box":
                mesh = trimesh.creation.box(extents=[float(v) for v in shape.get("size").split()])
            elif shape.tag == "cylinder":
                mesh = trimesh.creation.cylinder(radius=float(shape.get("radius")), height=float(shape.get("length")),
                                                 sections=24)
            elif shape.tag == "sphere":
                mesh = trimesh.creation.icosphere(subdivisions=2, radius=float(shape.get("radius")))
            else:
                raise ValueError(f"link {link.get('name')}: unsupported visual geometry <{shape.tag}>")
            mesh.apply_transform(_origin(visual.find("origin")))
            meshes.append(mesh)
        if meshes:
            out[link.get("name")] = meshes
    return out


def _surface_points(meshes: list, spacing_m: float, seed: int) -> np.ndarray:
    """About one point per ``spacing_m``² of surface (16 to 160 per link), spread by farthest-point sampling of
    a denser area-weighted sample; deterministic."""
    import trimesh

    mesh = trimesh.util.concatenate(meshes) if len(meshes) > 1 else meshes[0]
    count = int(np.clip(mesh.area / spacing_m**2, 16, 160))
    pts, _ = trimesh.sample.sample_surface(mesh, 8 * count, seed=seed)
    pts = np.ascontiguousarray(pts, dtype=np.float64)
    return pts[farthest_point_indices(pts, count, start=0)]


# ------------------------------------------------------------------------------------------- models


def _se3(placement) -> np.ndarray:
    return np.asarray(placement.homogeneous)


class Finger:
    """One finger as a pinocchio model of its own joints only (the others locked at the open pose).

    Joint vectors are ordered as :attr:`joints` (URDF names). Positions are in the hand's root frame.
    """

    def __init__(self, spec: FingerSpec, full_model, open_q_full: np.ndarray, link_points: dict[str, np.ndarray],
                 tip_radius_m: float) -> None:
        import pinocchio as pin

        self.spec = spec
        self.name = spec.name
        self.joints = spec.joints
        self.tip_frame = spec.tip_frame
        self.tip_radius_m = tip_radius_m
        keep = set(spec.joints)
        lock = [full_model.getJointId(n) for n in list(full_model.names)[1:] if n not in keep]
        self.model = pin.buildReducedModel(full_model, lock, open_q_full)
        self.data = self.model.createData()
        self._perm = np.array([self.model.joints[self.model.getJointId(n)].idx_q for n in spec.joints])
        self.lower = self.model.lowerPositionLimit[self._perm].copy()
        self.upper = self.model.upperPositionLimit[self._perm].copy()
        self.open_q = np.array([open_q_full[full_model.joints[full_model.getJointId(n)].idx_q] for n in spec.joints])
        self.tip_id = self.model.getFrameId(spec.tip_frame)
        # The links this finger moves: BODY frames whose parent joint is one of the finger's joints.
        self._link_frames: list[tuple[int, np.ndarray]] = []
        for i, frame in enumerate(self.model.frames):
            if frame.type == pin.FrameType.BODY and frame.parentJoint > 0 and frame.name in link_points:
                self._link_frames.append((i, link_points[frame.name]))
        self.n_points = sum(len(p) for _, p in self._link_frames)
        self._build_workspace()

    def _q_red(self, q: np.ndarray) -> np.ndarray:
        out = np.zeros(self.model.nq)
        out[self._perm] = q
        return out

    def tip_position(self, q: np.ndarray) -> np.ndarray:
        """Tip frame origin (3,) in the root frame for finger joints ``q``."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, self._q_red(np.asarray(q, dtype=np.float64)))
        return pin.updateFramePlacement(self.model, self.data, self.tip_id).translation.copy()

    def tip_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip position (3,) and its Jacobian (3, n) with respect to ``q`` (columns in :attr:`joints` order)."""
        import pinocchio as pin

        qr = self._q_red(np.asarray(q, dtype=np.float64))
        jac = np.asarray(pin.computeFrameJacobian(self.model, self.data, qr, self.tip_id, pin.LOCAL_WORLD_ALIGNED))
        jac = jac.reshape(6, self.model.nv)  # pinocchio hands a 6x1 Jacobian back as a vector
        pos = self.data.oMf[self.tip_id].translation.copy()
        return pos, jac[:3, self._perm]

    def surface_points(self, q: np.ndarray) -> np.ndarray:
        """The finger links' surface points (P, 3) in the root frame at ``q``."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, self._q_red(np.asarray(q, dtype=np.float64)))
        pin.updateFramePlacements(self.model, self.data)
        out = []
        for fid, pts in self._link_frames:
            m = self.data.oMf[fid]
            out.append(pts @ m.rotation.T + m.translation)
        return np.concatenate(out) if out else np.zeros((0, 3))

    def _build_workspace(self) -> None:
        """A table of joint samples and their tip positions for seeding IK and finding reachable targets."""
        n = len(self.joints)
        if n == 1:
            qs = np.linspace(self.lower, self.upper, 256)
        else:
            rng = np.random.default_rng(0)
            qs = rng.uniform(self.lower, self.upper, size=(256 * 4 ** min(n, 4) // 4, n))
            qs = np.concatenate([self.open_q[None], qs])
        self.workspace_q = qs
        self.workspace_tips = np.array([self.tip_position(q) for q in qs])
        self.workspace_tree = cKDTree(self.workspace_tips)
        self.workspace_center = self.workspace_tips.mean(axis=0)
        self.workspace_radius = float(np.max(np.linalg.norm(self.workspace_tips - self.workspace_center, axis=1)))
        self.open_points = self.surface_points(self.open_q)  # root frame, at the open pose


class Hand:
    """A hand built from its URDF: pinocchio model, joint limits, fingers, palm frame and approach direction,
    and surface points for penetration checks. Build with :func:`load_hand` (memoised)."""

    def __init__(self, spec: HandSpec) -> None:
        import pinocchio as pin

        self.spec = spec
        self.name = spec.name
        self.urdf_xml = spec_urdf_xml(spec)
        self.model = pin.buildModelFromXML(self.urdf_xml)
        self.data = self.model.createData()
        self.root_frame = _root_link(self.urdf_xml)
        if self.root_frame != spec.root_frame:
            raise ValueError(f"{spec.name}: the URDF's root link is {self.root_frame!r}, the YAML says "
                             f"root_frame {spec.root_frame!r}")
        self.joint_names: tuple[str, ...] = tuple(self.model.names[1:])
        self.limits: dict[str, tuple[float, float]] = {}
        for name in self.joint_names:
            j = self.model.joints[self.model.getJointId(name)]
            self.limits[name] = (float(self.model.lowerPositionLimit[j.idx_q]),
                                 float(self.model.upperPositionLimit[j.idx_q]))
        finger_joints = [j for f in spec.fingers for j in f.joints]
        if sorted(finger_joints) != sorted(self.joint_names):
            raise ValueError(f"{spec.name}: fingers' joints {sorted(finger_joints)} are not the URDF's movable "
                             f"joints {sorted(self.joint_names)}")
        unknown = set(spec.open_pose) - set(self.joint_names)
        if unknown:
            raise ValueError(f"{spec.name}: open pose names unknown joints {sorted(unknown)}")
        self.open_pose: dict[str, float] = {}
        for name in self.joint_names:
            lo, hi = self.limits[name]
            value = hi if spec.open_at_upper_limit else float(spec.open_pose.get(name, 0.0))
            if not lo - 1e-9 <= value <= hi + 1e-9:
                raise ValueError(f"{spec.name}: open pose {name} = {value} outside its limits [{lo}, {hi}]")
            self.open_pose[name] = value
        self.open_q_full = self.q_vector(self.open_pose)

        self.visuals = link_visuals(self.urdf_xml)
        # Marker links (fingertip spheres) are the contact model, not hand surface: no points.
        link_points = {name: _surface_points(meshes, COLLISION_SPACING_M, seed=i)
                       for i, (name, meshes) in enumerate(sorted(self.visuals.items()))
                       if name not in spec.cloud_skip_links}
        self.fingers: dict[str, Finger] = {f.name: Finger(f, self.model, self.open_q_full, link_points,
                                                          spec.tip_radius_m) for f in spec.fingers}
        placements = self.frame_placements(self.open_pose)
        # Static surface (links no finger joint moves: the palm), root frame.
        static = []
        for i, frame in enumerate(self.model.frames):
            if frame.type == pin.FrameType.BODY and frame.parentJoint == 0 and frame.name in link_points:
                t = placements[i]
                static.append(link_points[frame.name] @ t[:3, :3].T + t[:3, 3])
        self.static_points = np.concatenate(static) if static else np.zeros((0, 3))

        palm = placements[self.model.getFrameId(spec.palm_frame)]
        self.approach = palm[:3, :3] @ np.asarray(spec.approach, dtype=np.float64)
        self.approach /= np.linalg.norm(self.approach)
        verts = np.concatenate([m.vertices for m in self.visuals[spec.palm_frame]]) @ palm[:3, :3].T + palm[:3, 3]
        centre = verts.mean(axis=0)
        # The palm centre: the palm mesh's centroid moved along the approach onto the palm's grasping face.
        self.palm_center = centre + self.approach * float(np.max((verts - centre) @ self.approach))

    def q_vector(self, q: Mapping[str, float]) -> np.ndarray:
        """A pinocchio configuration from joint values by name (joints not named: the open pose)."""
        unknown = set(q) - set(self.joint_names)
        if unknown:
            raise KeyError(f"{self.name}: unknown joints {sorted(unknown)}")
        out = np.zeros(self.model.nq)
        for name in self.joint_names:
            out[self.model.joints[self.model.getJointId(name)].idx_q] = q.get(name, self.open_pose[name])
        return out

    def frame_placements(self, q: Mapping[str, float]) -> list[np.ndarray]:
        """Every frame's 4x4 placement in the root frame, indexed like ``model.frames``."""
        import pinocchio as pin

        pin.forwardKinematics(self.model, self.data, self.q_vector(q))
        pin.updateFramePlacements(self.model, self.data)
        return [_se3(m) for m in self.data.oMf]

    def tip_positions(self, q: Mapping[str, float]) -> dict[str, np.ndarray]:
        """Finger name -> tip frame origin (3,) in the root frame."""
        placements = self.frame_placements(q)
        return {f.name: placements[self.model.getFrameId(f.tip_frame)][:3, 3].copy() for f in self.spec.fingers}

    def surface_meshes(self, q: Mapping[str, float], skip: tuple[str, ...] = ()) -> list:
        """The visual meshes placed at ``q`` in the root frame (``skip``: link names left out)."""
        placements = self.frame_placements(q)
        out = []
        for link, meshes in sorted(self.visuals.items()):
            if link in skip:
                continue
            t = placements[self.model.getFrameId(link)]
            for mesh in meshes:
                placed = mesh.copy()
                placed.apply_transform(t)
                out.append(placed)
        return out


def mount_transform(name: str, robot: str) -> np.ndarray:
    """(4, 4) the hand's root frame in the link it is mounted on in robot ``robot`` (``mounts`` of its YAML),
    read off the assembled robot of ``config/robots/<robot>.yaml`` (so the mount is written once, there): the
    hand's palm frame placed in the robot, composed with the palm-to-root transform of the hand model."""
    import pinocchio as pin

    from contact_description.description import load_robot

    spec = _spec(name)
    if robot not in spec.mounts:
        raise KeyError(f"hand {name!r} has no mount on robot {robot!r}; mounts: {sorted(spec.mounts) or 'none'}")
    model = pin.buildModelFromXML(load_robot(robot).urdf_xml)
    data = model.createData()
    pin.framesForwardKinematics(model, data, pin.neutral(model))
    parent, palm = spec.mounts[robot], spec.palm_frame
    for frame in (parent, palm):
        if not model.existFrame(frame):
            raise ValueError(f"robot {robot!r} has no frame {frame!r} (hand {name!r} mount)")
    # Fixed joints only lie between the mount link and the palm, so the neutral configuration is the mount.
    parent_t = _se3(data.oMf[model.getFrameId(parent)])
    palm_t = _se3(data.oMf[model.getFrameId(palm)])
    hand = load_hand(name)
    palm_in_root = hand.frame_placements(hand.open_pose)[hand.model.getFrameId(palm)]
    return np.linalg.inv(parent_t) @ palm_t @ np.linalg.inv(palm_in_root)


def _root_link(urdf_xml: str) -> str:
    robot = ET.fromstring(urdf_xml)
    children = {j.find("child").get("link") for j in robot.findall("joint")}
    roots = [link.get("name") for link in robot.findall("link") if link.get("name") not in children]
    if len(roots) != 1:
        raise ValueError(f"URDF has {len(roots)} root links: {roots}")
    return roots[0]


@functools.lru_cache(maxsize=8)
def load_hand(name: str) -> Hand:
    """The hand ``name`` (one of :data:`HAND_NAMES`), built once per process."""
    if name not in HAND_SPECS:
        raise KeyError(f"unknown hand {name!r}; hands: {', '.join(HAND_NAMES)}")
    return Hand(HAND_SPECS[name])


def _as_hand(hand: Hand | str) -> Hand:
    return load_hand(hand) if isinstance(hand, str) else hand


# ---------------------------------------------------------------------------------------------- IK


def solve_finger_ik(hand: Hand | str, finger: str, target_point: np.ndarray,
                    q0: np.ndarray | Mapping[str, float] | None = None, *, tol_m: float = 5e-4,
                    max_iter: int = 50, damping: float = 0.02) -> tuple[np.ndarray, float]:
    """Position IK of one finger's tip frame (damped least squares, joint limits enforced by clamping).

    ``target_point``: (3,) in the hand's root frame, metres. ``q0``: the start (joint vector in
    ``hand.fingers[finger].joints`` order, or a mapping by joint name); None starts from the workspace sample
    whose tip is nearest the target. Only the finger's own joints move. Returns the joint vector (in
    ``joints`` order, within limits) and the remaining tip-to-target distance (m).
    """
    f = _as_hand(hand).fingers[finger]
    target = np.asarray(target_point, dtype=np.float64)
    if q0 is None:
        _, i = f.workspace_tree.query(target)
        q = f.workspace_q[int(i)].copy()
    elif isinstance(q0, Mapping):
        q = np.array([float(q0[n]) for n in f.joints])
    else:
        q = np.asarray(q0, dtype=np.float64).copy()
    q = np.clip(q, f.lower, f.upper)
    pos, jac = f.tip_jacobian(q)
    err = target - pos
    norm = float(np.linalg.norm(err))
    lam2 = damping**2
    for _ in range(max_iter):
        if norm < tol_m:
            break
        dq = jac.T @ np.linalg.solve(jac @ jac.T + lam2 * np.eye(3), err)
        step = float(np.max(np.abs(dq)))
        if step > 0.5:
            dq *= 0.5 / step
        improved = False
        for _ in range(4):  # backtracking: clamping at a limit can make the full step worse
            q_new = np.clip(q + dq, f.lower, f.upper)
            pos_new, jac_new = f.tip_jacobian(q_new)
            err_new = target - pos_new
            norm_new = float(np.linalg.norm(err_new))
            if norm_new < norm:
                q, jac, err, norm, improved = q_new, jac_new, err_new, norm_new, True
                break
            dq *= 0.5
        if not improved:
            break
    return q, norm

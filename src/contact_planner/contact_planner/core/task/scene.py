"""The scene a backend sees: the perceived objects with id, label, pose, box and parts, the table and the
workspace, all in the robot base frame ([m]; REP 103: x forward, y left, z up).

Objects come as :class:`Perceived` (what an ``ObjectCloud`` carries: id, label, pose of the principal-axes frame
at the centroid, box extent along those axes, the points).  The box is centred where the points put it (a single
view's centroid is not the box's centre; a box extended down to its support has its top at the points' top):
geometry works on box poses, and sub-task waypoints are converted back to the object frame of the request.

A label that names a part (``door``, ``drawer``, ``handle``, ``body``) together with an object's words ("microwave
door", "the handle of the fridge door") is attached to that object as a part; a bare part label ("door") goes to
the object whose box is nearest.  The table is the perceived "table" if there is one, else estimated from where
most objects stand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import ConvexHull, cKDTree
from scipy.spatial.transform import Rotation

from contact_planner.core.task.lexicon import PART_WORDS, name_words

CLOTH_WORDS = {"cloth", "tshirt"}
ROPE_WORDS = {"rope"}
PLASTICINE_WORDS = {"plasticine"}
TABLE_WORDS = {"table"}
MAX_OBJECT_SIZE_M = 10.0    # a perceived box larger than this along any axis is refused [m]
MAX_OBJECT_RANGE_M = 100.0  # and so is an object (or point) farther than this from the base frame's origin [m]
CLOUD_BOX_MARGIN_M = 0.05  # and a cloud whose extent is centred farther than this outside its box [m]
BODY_LINK_M = 0.02  # a body is the largest piece of its object's points, less its doors, linked by steps this short [m]


@dataclass(frozen=True)
class Perceived:
    """One perceived object or part: pose ``[x, y, z, qx, qy, qz, qw]`` of its box frame, box ``size`` [m]."""

    id: str
    label: str
    pose: np.ndarray
    size: np.ndarray
    points: np.ndarray | None = None  # (N, 3) [m], optional
    score: float = 1.0


@dataclass
class SceneObject:
    """A perceived object (or part) with its words and, for an object, its parts by kind."""

    id: str
    label: str
    words: list[str]
    pose: np.ndarray
    size: np.ndarray
    points: np.ndarray | None = None
    kind: str = ""  # a part's kind (door, drawer, handle, body); empty for an object
    of_door: bool = False  # a handle on a door
    parts: dict[str, list[SceneObject]] = field(default_factory=dict)
    virtual: bool = False  # an object known only through its parts
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))  # box centre in the object frame [m]

    @property
    def position(self) -> np.ndarray:
        """The box centre [m] (``pose`` is the box pose)."""
        return self.pose[:3]

    @property
    def frame_pose(self) -> np.ndarray:
        """The perceived object frame's pose (as in the request): the box pose less the offset."""
        return box_to_frame(self.pose, self.offset)

    @property
    def rotation(self) -> Rotation:
        return Rotation.from_quat(self.pose[3:])

    @property
    def half_extent(self) -> np.ndarray:
        """Half extents [m] of the box's axis-aligned bounds in the base frame."""
        return np.abs(self.rotation.as_matrix()) @ (self.size / 2.0)

    @property
    def bottom(self) -> float:
        return float(self.position[2] - self.half_extent[2])

    @property
    def top(self) -> float:
        return float(self.position[2] + self.half_extent[2])

    @property
    def object_type(self) -> str:
        words = set(self.words)
        if words & CLOTH_WORDS:
            return "cloth"
        if words & ROPE_WORDS:
            return "rope"
        if words & PLASTICINE_WORDS:
            return "plasticine"
        if self.kind in ("door", "drawer"):
            return "articulated"
        return "rigid"

    def part(self, kind: str) -> SceneObject | None:
        found = self.parts.get(kind, [])
        if kind == "handle":  # the door's handle first (the one that opens something)
            found = sorted(found, key=lambda p: not p.of_door)
        return found[0] if found else None

    def contains(self, point: np.ndarray, margin: float = 0.0) -> bool:
        """Whether ``point`` [m] lies in this box (grown by ``margin``)."""
        local = self.rotation.inv().apply(np.asarray(point, dtype=float) - self.position)
        return bool(np.all(np.abs(local) <= self.size / 2.0 + margin))

    def box_distance(self, point: np.ndarray) -> float:
        """Distance [m] of ``point`` from this box (0 inside)."""
        local = self.rotation.inv().apply(np.asarray(point, dtype=float) - self.position)
        return float(np.linalg.norm(np.maximum(np.abs(local) - self.size / 2.0, 0.0)))

    def describe(self) -> str:
        return f"{self.label} (id {self.id})"


@dataclass(frozen=True)
class Table:
    """The support surface: its height [m] and its region ``[xmin, ymin, xmax, ymax]`` [m]; ``object_id`` if
    perceived."""

    height: float
    region: np.ndarray
    object_id: str = ""
    estimated: bool = True


@dataclass(frozen=True)
class Workspace:
    lo: np.ndarray
    hi: np.ndarray

    def contains(self, point: np.ndarray, tol: float = 1e-6) -> bool:
        p = np.asarray(point, dtype=float)
        return bool(np.all(p >= self.lo - tol) and np.all(p <= self.hi + tol))


def box_to_frame(box_pose: np.ndarray, offset: np.ndarray) -> np.ndarray:
    """A box pose → the pose of the object frame whose box centre sits at ``offset`` in it."""
    box_pose = np.asarray(box_pose, dtype=float)
    return np.r_[box_pose[:3] - Rotation.from_quat(box_pose[3:]).apply(offset), box_pose[3:]]


def box_offset(pose: np.ndarray, size: np.ndarray, points: np.ndarray | None) -> np.ndarray:
    """Where the box centre lies in the object frame [m]: the middle of the points' extent along each axis;
    along a vertical axis whose box is longer than the points (extended to the support) the box's top is the
    points' top.  Zero without points."""
    if points is None or len(points) < 10:
        return np.zeros(3)
    R = Rotation.from_quat(pose[3:]).as_matrix()
    local = (points - pose[:3]) @ R
    lo, hi = local.min(axis=0), local.max(axis=0)
    out = (lo + hi) / 2
    for i in range(3):
        if size[i] > hi[i] - lo[i] + 1e-3 and abs(R[2, i]) > 0.9:
            out[i] = hi[i] - size[i] / 2 if R[2, i] > 0 else lo[i] + size[i] / 2
    return out


def _footprint_angle(xy: np.ndarray) -> float:
    """Yaw [rad] of the smallest-area rectangle around points (N, 2): one side lies on an edge of their hull."""
    try:
        hull = xy[ConvexHull(xy).vertices]
    except Exception:  # noqa: BLE001 - degenerate (collinear) footprints: any orientation does
        return 0.0
    best = (np.inf, 0.0)
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        angle = math.atan2(b[1] - a[1], b[0] - a[0])
        c, s = math.cos(angle), math.sin(angle)
        u, v = hull @ np.array([c, s]), hull @ np.array([-s, c])
        area = float(np.ptp(u) * np.ptp(v))
        if area < best[0] - 1e-12:
            best = (area, angle)
    return best[1]


def _part_kind(words: list[str]) -> str:
    present = set(words) & PART_WORDS
    for kind in ("handle", "door", "drawer", "body"):
        if kind in present:
            return kind
    return ""


def check_perceived(p: Perceived) -> None:
    """Raises ``ValueError`` for an object no camera of a table-top robot perceives: a non-finite or zero-quaternion
    pose, a non-finite size or one over :data:`MAX_OBJECT_SIZE_M`, a position or point farther than
    :data:`MAX_OBJECT_RANGE_M` from the base frame's origin (geometry on such boxes overflows), or a cloud whose
    extent is centred outside its box (a cloud 0.8 m from its cup moved the cup's box there, and the rules planned
    waypoints above the workspace)."""
    pose = np.asarray(p.pose, dtype=float).reshape(7)
    size = np.asarray(p.size, dtype=float).reshape(3)
    if not (np.isfinite(pose).all() and np.isfinite(size).all()) or np.linalg.norm(pose[3:]) < 1e-9:
        raise ValueError(f"object {p.id!r} has a non-finite pose or size, or a zero quaternion")
    if np.abs(size).max() > MAX_OBJECT_SIZE_M:
        raise ValueError(f"object {p.id!r}: box size {size.tolist()} m is over {MAX_OBJECT_SIZE_M:g} m")
    if np.linalg.norm(pose[:3]) > MAX_OBJECT_RANGE_M:
        raise ValueError(f"object {p.id!r} at {pose[:3].tolist()} m is farther than {MAX_OBJECT_RANGE_M:g} m from "
                         "the base frame's origin")
    if p.points is not None:
        pts = np.asarray(p.points, dtype=float).reshape(-1, 3)
        if len(pts) and (not np.isfinite(pts).all() or np.linalg.norm(pts, axis=1).max() > MAX_OBJECT_RANGE_M):
            raise ValueError(f"object {p.id!r}: its cloud has non-finite points or points farther than "
                             f"{MAX_OBJECT_RANGE_M:g} m from the base frame's origin")
        if len(pts) >= 10:  # what box_offset centres the box on: the middle of the points' extent
            q = pose[3:] / np.linalg.norm(pose[3:])
            local = (pts - pose[:3]) @ Rotation.from_quat(q).as_matrix()
            middle = (local.min(axis=0) + local.max(axis=0)) / 2
            if np.any(np.abs(middle) > np.abs(size) / 2 + CLOUD_BOX_MARGIN_M):
                raise ValueError(f"object {p.id!r}: its cloud is centred {np.round(middle, 3).tolist()} m from its "
                                 f"pose (object frame), outside its box of {np.round(size, 3).tolist()} m: the cloud "
                                 "and the pose / size disagree")


class Scene:
    """The objects (parts attached), the table and the workspace of one request."""

    def __init__(self, perceived: list[Perceived], *, workspace_margin_m: float = 0.35,
                 workspace_height_m: float = 0.6):
        ids = [p.id for p in perceived]
        if len(set(ids)) != len(ids):
            raise ValueError("object ids are not unique: " + ", ".join(sorted({i for i in ids if ids.count(i) > 1})))
        self.objects: list[SceneObject] = []
        self.by_id: dict[str, SceneObject] = {}
        parts: list[SceneObject] = []
        for p in perceived:
            check_perceived(p)
            words = name_words(p.label)
            frame = np.asarray(p.pose, dtype=float).reshape(7)
            frame[3:] /= np.linalg.norm(frame[3:])
            size = np.abs(np.asarray(p.size, dtype=float).reshape(3))
            points = None if p.points is None else np.asarray(p.points, dtype=float).reshape(-1, 3)
            offset = box_offset(frame, size, points)
            pose = np.r_[frame[:3] + Rotation.from_quat(frame[3:]).apply(offset), frame[3:]]
            obj = SceneObject(p.id, p.label, words, pose, size, points, kind=_part_kind(words), offset=offset)
            obj.of_door = obj.kind == "handle" and "door" in words
            self.by_id[obj.id] = obj
            (parts if obj.kind else self.objects).append(obj)
        for part in parts:
            self._attach(part)
        for obj in self.objects:
            self._bare_body(obj)
        self.table = self._table()
        self.workspace = self._workspace(workspace_margin_m, workspace_height_m)

    def _attach(self, part: SceneObject) -> None:
        owner_words = [w for w in part.words if w not in PART_WORDS]
        owner = None
        if owner_words:
            scored = [(len(set(owner_words) & set(o.words)), o) for o in self.objects]
            best = max((s for s, _ in scored), default=0)
            matches = [o for s, o in scored if s == best and s > 0]
            if matches:
                owner = min(matches, key=lambda o: o.box_distance(part.position))
            else:  # known only through its parts: an object of its own, with this part's box until a body comes
                owner = SceneObject(part.id, " ".join(owner_words), owner_words, part.pose.copy(), part.size.copy(),
                                    virtual=True, offset=part.offset.copy())
                self.objects.append(owner)
        elif self.objects:
            owner = min(self.objects, key=lambda o: o.box_distance(part.position))
        if owner is None:
            self.objects.append(part)
            return
        owner.parts.setdefault(part.kind, []).append(part)
        if part.kind == "body" and owner.virtual:  # the body's box is the object's box
            owner.pose, owner.size, owner.offset = part.pose.copy(), part.size.copy(), part.offset.copy()
            owner.id = part.id

    def _bare_body(self, obj: SceneObject) -> None:
        """An object segmented whole (its door included) gets a body of its own: its points less those of its
        doors and drawers — the largest piece of what is left, not the handle standing off an open door's outside
        — boxed upright on their footprint's smallest rectangle, down to where it stands."""
        movable = [p for kind in ("door", "drawer") for p in obj.parts.get(kind, []) if p.points is not None]
        if "body" in obj.parts or not movable or obj.points is None:
            return
        moving = np.vstack([p.points for p in movable])
        near, _ = cKDTree(moving).query(obj.points, k=1, distance_upper_bound=0.015)
        rest = _largest_piece(obj.points[~np.isfinite(near)], BODY_LINK_M)
        if len(rest) < 50:
            return
        angle = _footprint_angle(rest[:, :2])
        rot = Rotation.from_euler("z", angle)
        local = rot.inv().apply(rest)
        lo, hi = local.min(axis=0), local.max(axis=0)
        lo[2] = min(lo[2], obj.bottom)  # the support, which one view does not see
        centre = rot.apply((lo + hi) / 2)
        body = SceneObject(obj.id, obj.label, obj.words, np.r_[centre, rot.as_quat()], hi - lo, rest, kind="body",
                           offset=np.zeros(3))
        obj.parts["body"] = [body]

    def body(self, obj: SceneObject) -> SceneObject:
        """The object's body (its ``body`` part where perceived, else the object)."""
        return obj.part("body") or obj

    def _table(self) -> Table:
        tables = [o for o in self.objects if set(o.words) & TABLE_WORDS]
        if tables:
            t = max(tables, key=lambda o: o.size.prod())
            lo, hi = t.position[:2] - t.half_extent[:2], t.position[:2] + t.half_extent[:2]
            return Table(t.top, np.r_[lo, hi], t.id, estimated=False)
        standing = [o for o in self.objects if o.object_type != "articulated"]
        if not standing:
            return Table(0.0, np.array([-0.5, -0.5, 0.5, 0.5]))
        bottoms = np.array([o.bottom for o in standing])
        support = np.array([np.sum(np.abs(bottoms - b) <= 0.02) for b in bottoms])
        # the most objects stand there; among equals the highest surface
        best = max(range(len(bottoms)), key=lambda i: (support[i], bottoms[i]))
        on = [o for o, b in zip(standing, bottoms) if abs(b - bottoms[best]) <= 0.02]
        height = float(np.median([o.bottom for o in on]))
        lo = np.min([o.position[:2] - o.half_extent[:2] for o in on], axis=0) - 0.1
        hi = np.max([o.position[:2] + o.half_extent[:2] for o in on], axis=0) + 0.1
        return Table(height, np.r_[lo, hi])

    def _workspace(self, margin: float, height: float) -> Workspace:
        los = [o.position - o.half_extent for o in self.by_id.values()]
        his = [o.position + o.half_extent for o in self.by_id.values()]
        los.append(np.r_[self.table.region[:2], self.table.height])
        his.append(np.r_[self.table.region[2:], self.table.height])
        lo, hi = np.min(los, axis=0), np.max(his, axis=0)
        return Workspace(np.r_[lo[:2] - margin, lo[2] - 0.05], np.r_[hi[:2] + margin, hi[2] + height])

    def objects_on_table(self) -> list[SceneObject]:
        return [o for o in self.objects if abs(o.bottom - self.table.height) <= 0.03]

    def summary(self) -> dict:
        """The scene as plain data (what a language model is shown): objects with geometry, table, workspace."""
        from contact_planner.core.task.articulation import door_hinge

        def r(v):
            return [round(float(x), 4) for x in v]

        def entry(o: SceneObject) -> dict:
            d = {"id": o.id, "label": o.label, "type": o.object_type, "position": r(o.frame_pose[:3]),
                 "orientation_xyzw": r(o.pose[3:]), "box_center": r(o.position), "box_size": r(o.size),
                 "aabb_min": r(o.position - o.half_extent), "aabb_max": r(o.position + o.half_extent)}
            if o.kind:
                d["part"] = o.kind
            if o.object_type == "rope":
                from contact_planner.core.task.shapes import rope_length

                d["length_m"] = round(rope_length(o.points, o.size), 3)
            return d

        out = []
        for o in self.objects:
            d = entry(o)
            d["parts"] = [entry(p) for kind in sorted(o.parts) for p in o.parts[kind]]
            door = o.part("door")
            if door is not None:
                h = door_hinge(self.body(o), door, o.part("handle"))
                d["articulation"] = {"part_id": door.id, "joint": "revolute", "axis_point": r(h.point),
                                     "axis_direction": r(h.axis), "opening_angle_deg": round(np.degrees(h.angle), 1),
                                     "inferred": True, "how": h.note}
            out.append(d)
        return {"frame": "robot base (x forward, y left, z up), metres, quaternions [x, y, z, w]; position and "
                          "orientation are the object frame's (waypoints move it), box_center its box's centre",
                "objects": out,
                "table": {"height": round(self.table.height, 4), "region_xy_min_max": r(self.table.region),
                          "estimated": self.table.estimated},
                "workspace": {"min": r(self.workspace.lo), "max": r(self.workspace.hi)}}


def _largest_piece(points: np.ndarray, link_m: float) -> np.ndarray:
    """The largest set of ``points`` connected by steps of at most ``link_m`` [m]."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(points) < 2:
        return points
    pairs = cKDTree(points).query_pairs(link_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(points), len(points)))
    _, labels = connected_components(graph, directed=False)
    return points[labels == np.bincount(labels).argmax()]

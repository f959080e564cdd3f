"""The ``rules`` backend: offline and deterministic, the seed's task families computed from the objects' boxes.

An instruction is split into clauses ("open the fridge, then take the milk out"); in each, a verb word picks
the family and the object mentions (synonyms allowed, "it" = the previous clause's object) fill its slots, in
the order they stand around the prepositions (``in``/``on``/``out of``...).  Families:

- put/place X in/on Y — into a container through its door (opened first when it is closed), into a toaster's
  slot (upright), onto an object's top, or onto the table (the free spot nearest the object);
- open/close the door or drawer of X — the door's poses on its hinge arc, the drawer's along its slide;
- take X out of Y; pick up X; push / pull X (direction words in the base frame, a distance); rotate X;
- fold the cloth (three stages; a T-shirt: sides to the middle, then the lower half up);
- rearrange the rope into N, U or S (a letter of the rope's length, as N points on the table);
- prepare breakfast — the seed's sequence (fridge, milk, toaster, bread, plate) for the objects present.

Steps of one instruction share a state: an object moved by one step starts the next where it was left, a door
opened stays open.  The geometry works on box poses; the waypoints given out are poses of each object's frame as
the request gave it (base frame, [m]).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from contact_common.errors import ContactError
from contact_planner.core.task import lexicon as lx
from contact_planner.core.task.articulation import Hinge, door_hinge, door_pose, drawer_slide
from contact_planner.core.task.model import Decomposition, SubTask
from contact_planner.core.task.scene import TABLE_WORDS, Scene, SceneObject, box_to_frame
from contact_planner.core.task.shapes import fold_stages, letter_targets, order_from_end, rope_length

UNDERSTOOD = ("put/place X in/on Y; open/close the door or drawer of X; take X out of Y; pick up X; "
              "push/pull X [left/right/forward/back] [by D cm]; rotate X [by A degrees] [clockwise]; "
              "fold the cloth or T-shirt; rearrange the rope into the letter N, U or S; prepare breakfast")
CONTAINER_WALL_M = 0.03


@dataclass(frozen=True)
class RulesConfig:
    lift_m: float = 0.10  # how far an object is lifted before it travels [m]
    approach_m: float = 0.06  # clearance in front of an opening or above a target [m]
    door_open_rad: float = math.radians(90.0)
    arc_step_rad: float = math.radians(22.5)  # door arc waypoint spacing
    rotate_step_rad: float = math.radians(45.0)
    push_m: float = 0.10  # default push/pull distance [m]
    rope_points: int = 20
    table_clearance_m: float = 0.03  # free space around an object set on the table [m]
    max_step_m: float = 0.5  # longer moves between waypoints get intermediate waypoints [m]
    max_step_rad: float = math.radians(60.0)  # larger turns between waypoints get intermediate waypoints


@dataclass
class _State:
    poses: dict[str, np.ndarray]
    hinges: dict[str, Hinge] = field(default_factory=dict)
    door_angle: dict[str, float] = field(default_factory=dict)
    last: SceneObject | None = None
    steps: list[SubTask] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


def _q(rotation: Rotation) -> np.ndarray:
    q = rotation.as_quat()
    return q if q[3] >= 0 else -q


def _pose(position, quat) -> list[float]:
    return [round(float(v), 6) for v in np.r_[position, quat]]


def _up(dz: float) -> np.ndarray:
    return np.array([0.0, 0.0, dz])


def _split_steps(start: np.ndarray, waypoints: list, max_m: float, max_rad: float) -> list:
    """Waypoints with intermediate ones (linear in position, slerp in orientation) wherever consecutive poses
    are farther apart than ``max_m`` or turn more than ``max_rad``."""
    out, prev = [], np.asarray(start, dtype=float)
    for w in waypoints:
        w = np.asarray(w, dtype=float)
        r0, r1 = Rotation.from_quat(prev[3:]), Rotation.from_quat(w[3:])
        turn = (r0.inv() * r1).magnitude()
        n = max(1, math.ceil(max(np.linalg.norm(w[:3] - prev[:3]) / max_m, turn / max_rad) - 1e-9))
        for k in range(1, n):
            u = k / n
            q = Slerp([0.0, 1.0], Rotation.from_quat([prev[3:], w[3:]]))(u)
            out.append(_pose(prev[:3] + u * (w[:3] - prev[:3]), _q(q)))
        out.append(_pose(w[:3], w[3:]))
        prev = w
    return out


def _half_z(obj: SceneObject, quat: np.ndarray) -> float:
    return float(np.abs(Rotation.from_quat(quat).as_matrix())[2] @ (obj.size / 2))


def _radius(obj: SceneObject) -> float:
    return float(np.max(obj.half_extent[:2]))


class RulesBackend:
    """Instruction + :class:`Scene` → :class:`Decomposition` by rules (raises :class:`ContactError`)."""

    name = "rules"

    def __init__(self, config: RulesConfig = RulesConfig()):
        self.config = config

    # ------------------------------------------------------------------ parsing
    def decompose(self, instruction: str, scene: Scene) -> Decomposition:
        if not instruction.strip():
            raise ContactError("TASK_NOT_UNDERSTOOD", f"the instruction is empty; I understand: {UNDERSTOOD}")
        st = _State({o.id: o.pose.copy() for o in scene.by_id.values()})
        words = {lx.canonical(t) for t in lx.tokens(instruction)}
        if "breakfast" in words:
            self._breakfast(scene, st)
        else:
            for clause in self._clauses(instruction):
                self._clause(clause, scene, st)
        if not st.steps:
            st.notes.append("Nothing to do: the scene already is as asked.")
        reasoning = "\n".join([f"Instruction: {instruction!r}.", *st.notes,
                               "Steps: " + "; ".join(f"{i}. {s.instruction}" for i, s in enumerate(st.steps, 1))])
        return Decomposition(reasoning=reasoning, subtasks=st.steps)

    def _clauses(self, text: str) -> list[str]:
        parts = re.split(r"(?i)\s*(?:[;.!?]|,|\bthen\b|\bafter that\b|\bafterwards\b)\s*", text)
        out = []
        for p in parts:
            toks = p.split()
            start = 0
            for i, t in enumerate(toks):  # "and" followed by a verb starts a new clause
                if t.lower() == "and" and i + 1 < len(toks) and lx.verb_of(re.sub(r"\W", "", toks[i + 1].lower())):
                    out.append(" ".join(toks[start:i]))
                    start = i + 1
            out.append(" ".join(toks[start:]))
        return [c for c in out if c.strip()]

    def _mentions(self, toks: list[str], scene: Scene, st: _State) -> list[tuple[int, SceneObject | str]]:
        """(token index, object) of each object mention in order; ``"table"`` for an unperceived table;
        unknown nouns are left out (the slots find them)."""
        out: list[tuple[int, SceneObject | str]] = []
        vocab = {w for o in scene.objects for w in o.words} | lx.PART_WORDS | TABLE_WORDS
        i = 0
        while i < len(toks):
            c = lx.canonical(toks[i])
            if toks[i] in ("it", "them") and st.last is not None:
                out.append((i, st.last))
                i += 1
                continue
            if c not in vocab or toks[i] in lx.STOP:
                i += 1
                continue
            run, j = [c], i + 1
            while j < len(toks):
                cj = lx.canonical(toks[j])
                if cj in vocab and toks[j] not in lx.STOP:
                    run.append(cj)
                    j += 1
                elif toks[j] in ("of", "the") and run[-1] in lx.PART_WORDS and j + 1 < len(toks):
                    j += 1
                else:
                    break
            out.append((i, self._resolve(run, scene, st)))
            i = j
        return out

    def _resolve(self, run: list[str], scene: Scene, st: _State) -> SceneObject | str:
        names = [w for w in run if w not in lx.PART_WORDS]
        if not names:
            if set(run) & {"door", "drawer"}:  # "the door": the one door there is, or the last object's
                if st.last is not None and (st.last.part("door") or st.last.part("drawer")):
                    return st.last
                owners = [o for o in scene.objects if o.part("door") or o.part("drawer")]
                if len(owners) == 1:
                    return owners[0]
                raise ContactError("TASK_NOT_UNDERSTOOD", "which door: " + ", ".join(o.label for o in owners)
                                   if owners else "no door or drawer was perceived")
            return st.last if st.last is not None else "?"
        if set(names) <= TABLE_WORDS and not any(set(o.words) & TABLE_WORDS for o in scene.objects):
            return "table"
        scored = [(len(set(names) & set(o.words)), o) for o in scene.objects]
        best = max(s for s, _ in scored)
        found = [o for s, o in scored if s == best and s > 0]
        if len(found) > 1:
            raise ContactError("TASK_NOT_UNDERSTOOD", f"{' '.join(names)!r} is ambiguous: "
                               + ", ".join(o.describe() for o in found))
        return found[0]

    def _slot(self, toks, mentions, lo, hi, scene, role) -> SceneObject | str:
        for i, obj in mentions:
            if lo <= i < hi:
                return obj
        content = [t for t in toks[lo:hi] if t not in lx.STOP and not lx.verb_of(t) and not t.isdigit()
                   and t not in lx.IN_WORDS | lx.ON_WORDS | lx.OUT_WORDS | lx.TO_WORDS and t not in lx.DIRECTIONS]
        perceived = ", ".join(o.describe() for o in scene.objects) or "nothing"
        if content:
            raise ContactError("UNKNOWN_TASK_OBJECT", f"{' '.join(content)!r} ({role}) was not perceived; "
                               f"perceived: {perceived}")
        raise ContactError("TASK_NOT_UNDERSTOOD", f"no {role} named; I understand: {UNDERSTOOD}; "
                           f"perceived: {perceived}")

    def _clause(self, clause: str, scene: Scene, st: _State) -> None:
        toks = lx.tokens(clause)
        verbs = [(i, lx.verb_of(t)) for i, t in enumerate(toks) if lx.verb_of(t)]
        mentions = self._mentions(toks, scene, st)
        letter = re.search(r"(?i)(?:letter|shape(?: of)?|into(?: an?| the)?|form(?: an?)?)\s*['\"]?\b([nus])\b['\"]?"
                           r"|\b([nus])[- ]shape", clause)
        letter = letter or re.search(r"\b([NUS])\b", clause)  # a capital letter standing alone: "make an S"
        if letter and (not verbs or verbs[0][1] in ("rearrange", "pull", "put", "push", "pick")):
            rope = self._only(scene, "rope", mentions)
            return self._rope(rope, next(g for g in letter.groups() if g).upper(), scene, st)
        if not verbs:
            raise ContactError("TASK_NOT_UNDERSTOOD", f"no action in {clause!r}; I understand: {UNDERSTOOD}")
        v_at, verb = verbs[0]
        n = len(toks)
        if verb == "fold":
            return self._fold(self._only(scene, "cloth", mentions), scene, st)
        if verb in ("open", "close"):
            target = self._slot(toks, mentions, v_at + 1, n, scene, f"what to {verb}")
            return self._articulate(self._object(target, scene), verb, scene, st)
        prep = next((i for i in range(v_at + 1, n) if toks[i] in lx.IN_WORDS | lx.ON_WORDS | lx.OUT_WORDS), None)
        if verb == "take" and prep is None and "out" not in toks:
            verb = "pick"
        if verb == "rearrange":
            raise ContactError("TASK_NOT_UNDERSTOOD", f"which shape in {clause!r}? the rope takes the letters N, "
                               f"U or S; I understand: {UNDERSTOOD}")
        x = self._object(self._slot(toks, mentions, v_at + 1, prep if prep is not None else n, scene,
                                    f"the object to {verb}"), scene)
        if verb == "put":
            if prep is None:
                raise ContactError("TASK_NOT_UNDERSTOOD", f"where to put the {x.label}? say 'in Y' or 'on Y'; "
                                   f"I understand: {UNDERSTOOD}")
            y = self._slot(toks, mentions, prep + 1, n, scene, "where to put it")
            into = toks[prep] in lx.IN_WORDS
            return self._put(x, y, into, scene, st)
        if verb == "take":
            out_at = prep if prep is not None else toks.index("out")
            y = self._slot(toks, mentions, out_at + 1, n, scene, "what to take it out of")
            return self._take_out(x, self._object(y, scene), scene, st)
        if verb == "pick":
            return self._pick(x, st)
        if verb in ("push", "pull"):
            return self._slide(x, verb, clause, toks, mentions, scene, st)
        if verb == "rotate":
            return self._rotate(x, clause, st)
        raise ContactError("TASK_NOT_UNDERSTOOD", f"cannot {verb} here; I understand: {UNDERSTOOD}")

    def _object(self, target: SceneObject | str, scene: Scene) -> SceneObject:
        if isinstance(target, SceneObject):
            return target
        raise ContactError("UNKNOWN_TASK_OBJECT", f"no perceived object to act on (the {target} is a surface); "
                           f"perceived: {', '.join(o.describe() for o in scene.objects)}")

    def _only(self, scene: Scene, kind: str, mentions) -> SceneObject:
        named = [o for _, o in mentions if isinstance(o, SceneObject) and o.object_type == kind]
        if named:
            return named[0]
        found = [o for o in scene.objects if o.object_type == kind]
        if len(found) == 1:
            return found[0]
        raise ContactError("UNKNOWN_TASK_OBJECT" if not found else "TASK_NOT_UNDERSTOOD",
                           f"no {kind} was perceived" if not found else
                           f"which {kind}: {', '.join(o.describe() for o in found)}")

    # ------------------------------------------------------------------ steps
    def _add(self, st: _State, obj: SceneObject, text: str, waypoints: list, end: str, *, part: str = "",
             region: str = "", otype: str | None = None, targets=(), shape: str = "") -> None:
        boxes = _split_steps(st.poses[obj.id], waypoints, self.config.max_step_m, self.config.max_step_rad)
        frames = [_pose(*np.split(box_to_frame(w, obj.offset), [3])) for w in boxes]  # the request's object frame
        st.steps.append(SubTask(instruction=text, object_id=obj.id, object_label=obj.label, part=part,
                                object_type=otype or obj.object_type, region_prompt=region or part or obj.label,
                                waypoints=frames, point_targets=[[round(float(v), 6) for v in p] for p in targets],
                                target_shape=shape, end_action=end))
        if boxes:
            st.poses[obj.id] = np.asarray(boxes[-1], dtype=float)

    def _hinge(self, owner: SceneObject, door: SceneObject, scene: Scene, st: _State) -> Hinge:
        if door.id not in st.hinges:
            try:
                h = door_hinge(scene.body(owner), door, owner.part("handle"))
            except ValueError as exc:
                raise ContactError("TASK_NOT_UNDERSTOOD", str(exc)) from None
            st.hinges[door.id] = h
            st.door_angle[door.id] = h.angle
            st.notes.append(f"The {owner.label}'s door {door.id}: hinge inferred ({h.note}); axis through "
                            f"{np.round(h.point, 3).tolist()} along {np.round(h.axis, 3).tolist()}, opening now "
                            f"{math.degrees(h.angle):.0f} deg.")
        return st.hinges[door.id]

    def _articulate(self, owner: SceneObject, verb: str, scene: Scene, st: _State) -> None:
        door, drawer = owner.part("door"), owner.part("drawer")
        if owner.kind in ("door", "drawer"):
            door, drawer = (owner, None) if owner.kind == "door" else (None, owner)
            owner = next(o for o in scene.objects if any(owner in ps for ps in o.parts.values()))
        st.last = owner
        handle = owner.part("handle")
        part = f"the handle of the {owner.label} {'door' if door is not None else 'drawer'}" if handle else ""
        if door is not None:
            h = self._hinge(owner, door, scene, st)
            now = st.door_angle[door.id]
            goal = self.config.door_open_rad if verb == "open" else 0.0
            if abs(goal - now) < math.radians(5):
                st.notes.append(f"The {owner.label}'s door is already {verb if verb == 'open' else 'closed'}.")
                return
            n = max(1, math.ceil(abs(goal - now) / self.config.arc_step_rad - 1e-9))
            arc = [door_pose(door, h, now + (goal - now) * k / n) for k in range(1, n + 1)]
            st.door_angle[door.id] = goal
            self._add(st, door, f"{verb} the {owner.label} door", [_pose(p[:3], p[3:]) for p in arc], "release",
                      part=part or f"the {owner.label} door", region=part or f"the edge of the {owner.label} door",
                      otype="articulated")
            return
        if drawer is not None:
            s = drawer_slide(scene.body(owner), drawer)
            pose = st.poses[drawer.id]
            delta = (s.travel - s.opening) if verb == "open" else -s.opening
            if abs(delta) < 0.01:
                st.notes.append(f"The {owner.label}'s drawer is already {verb if verb == 'open' else 'closed'}.")
                return
            st.notes.append(f"The {owner.label}'s drawer: {s.note}.")
            wps = [_pose(pose[:3] + s.direction * delta * k / 2, pose[3:]) for k in (1, 2)]
            self._add(st, drawer, f"{verb} the {owner.label} drawer", wps, "release", part=part or
                      f"the {owner.label} drawer", otype="articulated")
            return
        raise ContactError("UNKNOWN_TASK_OBJECT", f"no door or drawer of the {owner.label} was perceived: segment "
                           f"'the door of the {owner.label}' (or its drawer) too")

    def _opening(self, y: SceneObject, scene: Scene, st: _State):
        """(opening centre [m], outward normal, depth [m], width [m]) of a door container's compartment."""
        door = y.part("door")
        h = self._hinge(y, door, scene, st)
        face = h.point + h.closed_direction * h.width / 2  # the opening's centre, on the hinge's plane
        face[2] = door.position[2]
        body = scene.body(y)
        back = float(np.abs(body.rotation.as_matrix().T @ h.normal) @ body.size) / 2  # body half extent along n
        depth = float(np.dot(body.position - face, -h.normal)) + back  # the opening to the body's back face
        return face, h.normal, depth, h.width

    def _ensure_open(self, y: SceneObject, scene: Scene, st: _State) -> None:
        door = y.part("door")
        if door is not None:
            self._hinge(y, door, scene, st)
            if st.door_angle[door.id] < math.radians(60):
                st.notes.append(f"The {y.label} is closed: its door is opened first.")
                self._articulate(y, "open", scene, st)
        elif y.part("drawer") is not None:
            s = drawer_slide(scene.body(y), y.part("drawer"))
            if s.opening < 0.5 * s.travel:
                self._articulate(y, "open", scene, st)

    def _put(self, x: SceneObject, y: SceneObject | str, into: bool, scene: Scene, st: _State) -> None:
        c = self.config
        pose = st.poses[x.id]
        rest_q = x.pose[3:]  # set down as it stood when perceived
        if y == "table" or (isinstance(y, SceneObject) and set(y.words) & TABLE_WORDS):
            return self._put_on_table(x, scene, st)
        if y is x:
            raise ContactError("TASK_NOT_UNDERSTOOD", f"cannot put the {x.label} in or on itself")
        st.last = x
        if into and "toaster" in y.words:
            return self._into_slot(x, y, scene, st)
        if into and (y.part("door") is not None):
            self._ensure_open(y, scene, st)
            face, n, depth, width = self._opening(y, scene, st)
            body = scene.body(y)
            r, hz = _radius(x), _half_z(x, pose[3:])
            inner_h = body.top - body.bottom - 2 * CONTAINER_WALL_M
            if 2 * r > min(width, depth) - 0.02 or 2 * hz > inner_h - 0.01:
                raise ContactError("INVALID_INPUT", f"the {x.label} ({2 * r:.2f} m wide, {2 * hz:.2f} m high) does "
                                   f"not fit the {y.label}'s compartment ({min(width, depth):.2f} m, "
                                   f"{inner_h:.2f} m high)")
            floor = body.bottom + CONTAINER_WALL_M
            if body.top - body.bottom > 1.0:  # a tall cabinet: the shelf nearest the table's height
                floor = min(max(floor, scene.table.height), body.top - CONTAINER_WALL_M - 2 * hz - 0.01)
                st.notes.append(f"The {y.label} is tall: the {x.label} goes on the shelf level nearest the table.")
            z = floor + hz + 0.005
            inside = face - n * depth / 2
            front = face + n * (r + c.approach_m)
            wps = [_pose(pose[:3] + _up(c.lift_m), pose[3:]), _pose(np.r_[front[:2], z + 0.02], rest_q),
                   _pose(np.r_[inside[:2], z + 0.02], rest_q), _pose(np.r_[inside[:2], z], rest_q)]
            st.notes.append(f"The {x.label} enters the {y.label} through its opening (normal "
                            f"{np.round(n, 3).tolist()}) and is set on its floor at z = {z - hz:.3f} m.")
            return self._add(st, x, f"put the {x.label} in the {y.label}", wps, "release")
        top = y.top if not into else max(y.bottom + CONTAINER_WALL_M, y.bottom)
        hz = _half_z(x, rest_q)
        z = (y.top if not into else top) + hz + 0.005
        travel = max(pose[2] + c.lift_m, z + c.lift_m)
        target = st.poses[y.id][:2]
        wps = [_pose(np.r_[pose[:2], travel], pose[3:]), _pose(np.r_[target, travel], rest_q),
               _pose(np.r_[target, z], rest_q)]
        self._add(st, x, f"put the {x.label} {'in' if into else 'on'} the {y.label}", wps, "release")

    def _put_on_table(self, x: SceneObject, scene: Scene, st: _State) -> None:
        c = self.config
        pose = st.poses[x.id]
        rest_q = x.pose[3:]
        r = _radius(x)
        lo, hi = scene.table.region[:2] + r + 0.02, scene.table.region[2:] - r - 0.02
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0] + 1e-9, 0.02), np.arange(lo[1], hi[1] + 1e-9, 0.02))
        cand = np.c_[gx.ravel(), gy.ravel()]
        others = [o for o in scene.objects if o.id != x.id and not (set(o.words) & TABLE_WORDS)]
        clear = np.full(len(cand), np.inf)
        for o in others:
            p = st.poses[o.id][:2]
            d = np.maximum(np.abs(cand - p) - o.half_extent[:2], 0.0)
            clear = np.minimum(clear, np.linalg.norm(d, axis=1))
        ok = clear >= r + c.table_clearance_m
        if not np.any(ok):
            raise ContactError("INVALID_INPUT", f"no free spot on the table for the {x.label}")
        on_table = abs(x.bottom - scene.table.height) <= 0.03 and np.allclose(pose, x.pose)
        anchor = np.zeros(2) if on_table else pose[:2]  # already there: brought to the spot nearest the robot
        if on_table:
            st.notes.append(f"The {x.label} already stands on the table: it is moved to the free spot nearest the "
                            f"robot.")
        spot = cand[ok][np.argmin(np.linalg.norm(cand[ok] - anchor, axis=1))]
        z = scene.table.height + _half_z(x, rest_q) + 0.005
        travel = max(pose[2] + c.lift_m, z + c.lift_m)
        wps = [_pose(np.r_[pose[:2], travel], pose[3:]), _pose(np.r_[spot, travel], rest_q),
               _pose(np.r_[spot, z], rest_q)]
        st.notes.append(f"Free table spot for the {x.label}: {np.round(spot, 3).tolist()} (table height "
                        f"{scene.table.height:.3f} m{', estimated' if scene.table.estimated else ''}).")
        st.last = x
        self._add(st, x, f"put the {x.label} on the table", wps, "release")

    def _into_slot(self, x: SceneObject, toaster: SceneObject, scene: Scene, st: _State) -> None:
        c = self.config
        pose = st.poses[x.id]
        Rt = toaster.rotation.as_matrix()
        horiz = sorted(range(3), key=lambda i: abs(Rt[2, i]))[:2]
        slot = max(horiz, key=lambda i: toaster.size[i])
        along = np.r_[Rt[:2, slot], 0.0] / np.linalg.norm(Rt[:2, slot])
        across = np.cross([0.0, 0.0, 1.0], along)
        thin, mid, long_ = np.argsort(x.size)
        best = None
        for sa in (1, -1):
            for sb in (1, -1):
                for sc in (1, -1):
                    m = np.zeros((3, 3))
                    m[:, thin], m[:, long_], m[:, mid] = sa * across, sb * along, sc * np.array([0, 0, 1.0])
                    if np.linalg.det(m) < 0:
                        continue
                    r = Rotation.from_matrix(m)
                    ang = (Rotation.from_quat(pose[3:]).inv() * r).magnitude()
                    if best is None or ang < best[0]:
                        best = (ang, r)
        upright = _q(best[1])
        height = float(x.size[mid])
        top = toaster.top
        wps = [_pose(pose[:3] + _up(c.lift_m), pose[3:]),
               _pose(np.r_[toaster.position[:2], top + height / 2 + c.approach_m], upright),
               _pose(np.r_[toaster.position[:2], top + height / 2 - 0.6 * height], upright)]
        st.notes.append(f"The {x.label} is turned upright (thin side across the slot, {math.degrees(best[0]):.0f} "
                        f"deg) and sunk 60 % of its height into the {toaster.label}'s slot (slot centre assumed).")
        self._add(st, x, f"put the {x.label} into the {toaster.label}", wps, "release")

    def _take_out(self, x: SceneObject, y: SceneObject, scene: Scene, st: _State) -> None:
        c = self.config
        if x is y:
            raise ContactError("TASK_NOT_UNDERSTOOD", f"cannot take the {x.label} out of itself")
        pose = st.poses[x.id]
        if not scene.body(y).contains(pose[:3], margin=0.02):
            raise ContactError("INVALID_INPUT", f"the {x.label} (at {np.round(pose[:3], 3).tolist()}) is not inside "
                               f"the {y.label}; nothing to take out")
        st.last = x
        if y.part("door") is not None:
            self._ensure_open(y, scene, st)
            face, n, _, _ = self._opening(y, scene, st)
            out = np.r_[(face + n * (_radius(x) + c.approach_m + 0.05))[:2], pose[2] + 0.02]
            along = pose[:3] + n * float(np.dot(face - pose[:3], n)) * 0.5
            wps = [_pose(pose[:3] + _up(0.02), pose[3:]), _pose(np.r_[along[:2], pose[2] + 0.02], pose[3:]),
                   _pose(out, pose[3:])]
        else:
            above = max(scene.body(y).top, pose[2]) + _half_z(x, pose[3:]) + c.approach_m
            wps = [_pose(np.r_[pose[:2], above], pose[3:])]
        self._add(st, x, f"take the {x.label} out of the {y.label}", wps, "hold")

    def _pick(self, x: SceneObject, st: _State) -> None:
        pose = st.poses[x.id]
        st.last = x
        self._add(st, x, f"pick up the {x.label}", [_pose(pose[:3] + _up(1.5 * self.config.lift_m), pose[3:])],
                  "hold")

    def _slide(self, x, verb, clause, toks, mentions, scene, st) -> None:
        pose = st.poses[x.id]
        st.last = x
        direction = None
        for t in toks:
            if t in lx.DIRECTIONS and not (t == "me" and "towards" not in toks and "toward" not in toks):
                direction = np.array(lx.DIRECTIONS[t])
        to = next((i for i, t in enumerate(toks) if t in lx.TO_WORDS), None)
        goal_obj = next((o for i, o in mentions if to is not None and i > to and isinstance(o, SceneObject)
                         and o is not x), None)
        distance = lx.distance_m(clause) or self.config.push_m
        if goal_obj is not None:
            d = st.poses[goal_obj.id][:3] - pose[:3]
            d[2] = 0
            gap = np.linalg.norm(d) - _radius(x) - _radius(goal_obj) - 0.01
            direction, distance = d / np.linalg.norm(d), max(0.0, min(gap, lx.distance_m(clause) or gap))
        if direction is None:
            direction = np.array([1.0, 0.0, 0.0] if verb == "push" else [-1.0, 0.0, 0.0])
        where = {(1, 0): "forward", (-1, 0): "back", (0, 1): "left", (0, -1): "right"}.get(
            (round(direction[0]), round(direction[1])), "")
        wps = [_pose(pose[:3] + direction * distance * k / 2, pose[3:]) for k in (1, 2)]
        text = f"{verb} the {x.label} {where + ' ' if goal_obj is None else 'towards the ' + goal_obj.label + ' '}" \
               f"by {distance * 100:.0f} cm"
        self._add(st, x, text, wps, "release")

    def _rotate(self, x: SceneObject, clause: str, st: _State) -> None:
        pose = st.poses[x.id]
        st.last = x
        angle = lx.angle_rad(clause) or math.pi / 2
        low = set(lx.tokens(clause.replace("-", "")))
        sign = -1.0 if low & lx.CLOCKWISE and not low & lx.COUNTER_CLOCKWISE else 1.0
        n = max(1, math.ceil(angle / self.config.rotate_step_rad - 1e-9))
        r0 = Rotation.from_quat(pose[3:])
        wps = [_pose(pose[:3], _q(Rotation.from_rotvec([0, 0, sign * angle * k / n]) * r0)) for k in range(1, n + 1)]
        self._add(st, x, f"rotate the {x.label} by {math.degrees(angle):.0f} deg "
                  f"{'clockwise' if sign < 0 else 'counter-clockwise'} (seen from above)", wps, "release")

    def _rope(self, rope: SceneObject, letter: str, scene: Scene, st: _State) -> None:
        length = rope_length(rope.points, rope.size)
        centre = rope.points.mean(axis=0) if rope.points is not None and len(rope.points) else rope.position
        targets = letter_targets(letter, centre[:2], length, float(centre[2]), self.config.rope_points)
        targets = order_from_end(targets, rope.points, rope.position)
        st.notes.append(f"The {rope.label} is {length:.2f} m long: the letter {letter} is drawn with that length, "
                        f"centred where the rope lies, read from the robot (up = +x).")
        st.last = rope
        self._add(st, rope, f"rearrange the {rope.label} into the letter {letter}", [], "release",
                  region=f"the {rope.label}", otype="rope", targets=targets, shape=letter)

    def _fold(self, cloth: SceneObject, scene: Scene, st: _State) -> None:
        R = cloth.rotation.as_matrix()
        plane = sorted(range(3), key=lambda i: abs(R[2, i]))[:2]
        iu, iv = sorted(plane, key=lambda i: -cloth.size[i])
        u, v = R[:, iu], R[:, iv]
        tshirt = "tshirt" in cloth.words
        stages = fold_stages(cloth.position, u, v, float(cloth.size[iu]), float(cloth.size[iv]),
                             cloth.bottom, tshirt)
        st.notes.append(f"The {cloth.label} lies flat ({cloth.size[iu]:.2f} x {cloth.size[iv]:.2f} m): three fold "
                        f"stages; each moves the points along one edge to their mirror image over the fold line.")
        st.last = cloth
        for k, (desc, _grasp, target) in enumerate(stages, start=1):
            self._add(st, cloth, f"{desc}", [], "release", region=f"the edge of the {cloth.label} (fold {k})",
                      otype="cloth", targets=target, shape="")

    def _breakfast(self, scene: Scene, st: _State) -> None:
        def find(word):
            return next((o for o in scene.objects if word in o.words), None)

        need = {w: find(w) for w in ("milk", "bread", "toaster", "plate")}
        missing = [w for w, o in need.items() if o is None]
        if missing:
            raise ContactError("UNKNOWN_TASK_OBJECT", f"breakfast needs {', '.join(missing)}, not perceived; "
                               f"perceived: {', '.join(o.describe() for o in scene.objects)}")
        fridge, milk = find("fridge"), need["milk"]
        if fridge is not None and scene.body(fridge).contains(milk.position, margin=0.02):
            self._ensure_open(fridge, scene, st)
            self._take_out(milk, fridge, scene, st)
            self._put_on_table(milk, scene, st)
        elif abs(milk.bottom - scene.table.height) > 0.03:
            self._put_on_table(milk, scene, st)
        else:
            st.notes.append(f"The {milk.label} already stands on the table (not in a fridge): the fridge steps are "
                            f"left out.")
        self._into_slot(need["bread"], need["toaster"], scene, st)
        st.notes.append("Toasting itself (the toaster's lever) is left to the toaster; the bread is then put on the "
                        "plate.")
        self._put(need["bread"], need["plate"], False, scene, st)

"""Hinges and slides of doors and drawers, inferred from the boxes of the perceived parts.

Perception gives boxes, not joints, so the joint is inferred, and every inference says how it was made:

- a door is a thin box; its thin axis (made horizontal) is the opening side's normal ``n``, signed away from the
  body.  The door is closed when its centre lies on the body's box (within a quarter of its width) and it stands
  square to the body (within 15 degrees), open otherwise.  The body is the object less its doors
  (:meth:`Scene._bare_body`) when the object was segmented whole.
- closed: the door lies on a face of the body (the body's box, which turns less with the view than a thin door's,
  gives the normal); the hinge is a vertical line on the door's back plane (from its points, else its box), at
  the edge away from the handle when the handle is perceived; else at the edge the door is offset to (a door
  beside a control panel is hinged on the far side); else on the left as seen from the front.
- open: the hinge is the door edge nearest the body; the closed direction lies along the body face it stands on.

The axis is signed so that a positive rotation opens the door.  Angles [rad], points [m], base frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from contact_planner.core.task.scene import SceneObject

UP = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Hinge:
    point: np.ndarray  # a point on the axis [m]
    axis: np.ndarray  # unit; a positive rotation about it opens the door
    closed_direction: np.ndarray  # unit, horizontal: hinge → free edge when closed
    normal: np.ndarray  # unit, horizontal: the opening side's outward normal (door closed)
    width: float  # [m]
    angle: float  # current opening [rad], 0 = closed
    note: str  # how it was inferred


@dataclass(frozen=True)
class Slide:
    direction: np.ndarray  # unit, horizontal: the drawer opens along it
    travel: float  # how far it opens [m]
    opening: float  # current opening [m]
    note: str


def _horizontal(v: np.ndarray) -> np.ndarray | None:
    h = np.array([v[0], v[1], 0.0])
    n = np.linalg.norm(h)
    return None if n < 1e-6 else h / n


def _corners(obj: SceneObject) -> np.ndarray:
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
    return obj.position + obj.rotation.apply(signs * obj.size / 2)


def _signed_angle(a: np.ndarray, b: np.ndarray, axis: np.ndarray) -> float:
    return math.atan2(float(np.dot(np.cross(a, b), axis)), float(np.dot(a, b)))


def door_hinge(body: SceneObject, door: SceneObject, handle: SceneObject | None = None) -> Hinge:
    """The door's hinge, inferred from the door's and the body's boxes (and the handle's, when perceived).

    Raises ``ValueError`` for a door whose thin side faces up (a lid or a flap: no vertical hinge to infer).
    """
    R = door.rotation.as_matrix()
    thin = int(np.argmin(door.size))
    n = _horizontal(R[:, thin])
    if n is None or abs(R[2, thin]) > 0.7:
        raise ValueError(f"{door.describe()} lies flat (its thin side faces up): no vertical hinge can be inferred")
    if np.dot(door.position - body.position, n) < 0:
        n = -n
    others = [i for i in range(3) if i != thin]
    across = min(others, key=lambda i: abs(R[2, i]))  # the door's horizontal in-plane axis
    width = float(door.size[across])
    Rb = body.rotation.as_matrix()
    square = max(abs(np.dot(a, n)) for i in range(3) if (a := _horizontal(Rb[:, i])) is not None)
    lies_on = body.box_distance(door.position) <= max(0.03, 0.25 * width) and square > math.cos(math.radians(15))
    if body is door or lies_on:
        if body is not door:  # a closed door lies on a face of the body, whose box turns less with the view
            best = max((a for i in range(3) if (a := _horizontal(body.rotation.as_matrix()[:, i])) is not None),
                       key=lambda a: abs(np.dot(a, n)))
            if abs(np.dot(best, n)) > math.cos(math.radians(30)):
                n = best * np.sign(np.dot(best, n))
        h = np.cross(UP, n)  # the viewer's right, facing the door
        # the door's back plane and side edges along n and h: from its points (the handle stands in front of
        # the door, inside its width), else from its box's corners
        pts = door.points if door.points is not None and len(door.points) >= 10 else _corners(door)
        back = float(np.min(pts @ n))
        lo_h, hi_h = float(np.min(pts @ h)), float(np.max(pts @ h))
        width = hi_h - lo_h
        middle = door.position + n * (back - door.position @ n) + h * ((lo_h + hi_h) / 2 - door.position @ h)
        if handle is not None and abs(np.dot(handle.position - door.position, h)) > 0.01:
            side = -np.sign(np.dot(handle.position - door.position, h))
            note = "hinge on the door edge away from the perceived handle"
        elif abs(offset := float(np.dot(door.position - body.position, h))) > 0.01:
            side = np.sign(offset)
            note = "handle not perceived: hinge on the side the door is offset to from the body's centre"
        else:
            side = -1.0
            note = "handle not perceived, door centred: hinge assumed on the left as seen from the front"
        point = middle + side * h * width / 2
        closed = -side * h
        angle = 0.0
    else:
        e = _horizontal(R[:, across])
        edges = [door.position + e * width / 2, door.position - e * width / 2]
        near, free = sorted(edges, key=body.box_distance)
        Rb = body.rotation.as_matrix()
        axes = [(a, body.size[i] / 2) for i in range(3) if (a := _horizontal(Rb[:, i])) is not None
                and abs(Rb[2, i]) <= 0.7]
        if len(axes) != 2:
            raise ValueError(f"{body.describe()} does not stand upright: no hinge can be inferred")
        corners = [body.position + s0 * axes[0][0] * axes[0][1] + s1 * axes[1][0] * axes[1][1]
                   for s0 in (1.0, -1.0) for s1 in (1.0, -1.0)]
        corner = min(corners, key=lambda c: float(np.linalg.norm((c - near)[:2])))
        if np.linalg.norm((corner - near)[:2]) < 0.06:
            point = np.r_[corner[:2], door.position[2]]
            note = "door open: hinge on the body's vertical edge nearest the door"
        else:
            point = near
            note = "door open: hinge on the door edge nearest the body"
        current = _horizontal(free - point)
        best = None
        for a, _ in axes:
            for candidate in (a, -a):
                if np.dot(point - body.position, candidate) <= 0:
                    continue  # the hinge is on the face this normal points out of
                inward = body.position - point
                closed_c = _horizontal(inward - np.dot(inward, candidate) * candidate)
                axis_c = np.cross(closed_c, candidate)
                axis_c /= np.linalg.norm(axis_c)
                opening = _signed_angle(closed_c, current, axis_c)
                if -0.1 <= opening <= math.radians(175) and (best is None or opening < best[0]):
                    best = (opening, candidate, closed_c, axis_c)
        if best is None:
            raise ValueError(f"cannot tell how {door.describe()} is hinged on {body.describe()}")
        angle, n, closed, axis = best
        return Hinge(point, axis, closed, n, width, angle, note + ", closed along the body face it opens from")
    axis = np.cross(closed, n)
    axis /= np.linalg.norm(axis)
    return Hinge(point, axis, closed, n, width, angle, note)


def door_pose(door: SceneObject, hinge: Hinge, angle: float) -> np.ndarray:
    """The door's box pose ``[x, y, z, qx, qy, qz, qw]`` at opening ``angle`` [rad]."""
    turn = Rotation.from_rotvec(hinge.axis * (angle - hinge.angle))
    position = hinge.point + turn.apply(door.position - hinge.point)
    return np.r_[position, (turn * door.rotation).as_quat()]


def door_arc(door: SceneObject, hinge: Hinge, target: float, max_step_rad: float) -> np.ndarray:
    """Poses of the door on its hinge arc from its current opening to ``target`` [rad], steps ≤ ``max_step_rad``
    (the current pose excluded), shape (K, 7)."""
    n = max(1, math.ceil(abs(target - hinge.angle) / max_step_rad - 1e-9))
    return np.array([door_pose(door, hinge, hinge.angle + (target - hinge.angle) * k / n) for k in range(1, n + 1)])


def drawer_slide(body: SceneObject, drawer: SceneObject) -> Slide:
    """The drawer's slide: along the body's horizontal axis pointing at the drawer; travel 70 % of the body's
    depth along it (at most 0.3 m)."""
    Rb = body.rotation.as_matrix()
    offset = drawer.position - body.position
    best = None
    for i in range(3):
        a = _horizontal(Rb[:, i])
        if a is None or abs(Rb[2, i]) > 0.7:
            continue
        score = abs(np.dot(offset, a)) / (body.size[i] / 2)
        if best is None or score > best[0]:
            best = (score, a * np.sign(np.dot(offset, a) or 1.0), body.size[i])
    if best is None:
        raise ValueError(f"{body.describe()} has no horizontal axis to slide a drawer along")
    _, direction, depth = best
    opening = max(0.0, float(np.dot(offset, direction)) + float(drawer.half_extent @ np.abs(direction))
                  - depth / 2)
    return Slide(direction, min(0.3, 0.7 * depth), opening,
                 "slide along the body's horizontal axis towards the drawer (inferred from the boxes)")

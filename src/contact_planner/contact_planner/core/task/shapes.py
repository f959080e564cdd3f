"""Target shapes of deformables: letters for the rope, fold stages for the cloth (base frame, [m]).

A letter is a polyline in letter coordinates (x to the letter's right, y up, height 1), resampled to N points
evenly spaced along its length and scaled so that its length is the rope's.  It lies flat on the table, read by
the robot: the letter's up is the base frame's +x (away from the robot), its right is -y.
"""

from __future__ import annotations

import math

import numpy as np

LETTERS = ("N", "U", "S")


def _arc(cx: float, cy: float, r: float, a0: float, a1: float, n: int = 24) -> np.ndarray:
    t = np.linspace(math.radians(a0), math.radians(a1), n)
    return np.c_[cx + r * np.cos(t), cy + r * np.sin(t)]


def letter_polyline(letter: str) -> np.ndarray:
    """The letter's stroke (M, 2) in letter coordinates (height 1, width 0.7)."""
    letter = letter.upper()
    if letter == "N":
        return np.array([[0.0, 0.0], [0.0, 1.0], [0.7, 0.0], [0.7, 1.0]])
    if letter == "U":
        return np.vstack([[[0.0, 1.0]], _arc(0.35, 0.35, 0.35, 180.0, 360.0), [[0.7, 1.0]]])
    if letter == "S":
        return np.vstack([_arc(0.35, 0.75, 0.25, 20.0, 270.0), _arc(0.35, 0.25, 0.25, 90.0, -160.0)])
    raise ValueError(f"no shape for the letter {letter!r} (known: {', '.join(LETTERS)})")


def resample(polyline: np.ndarray, n: int) -> tuple[np.ndarray, float]:
    """``n`` points evenly spaced along ``polyline`` (ends included) and its length."""
    seg = np.linalg.norm(np.diff(polyline, axis=0), axis=1)
    s = np.r_[0.0, np.cumsum(seg)]
    u = np.linspace(0.0, s[-1], n)
    pts = np.c_[[np.interp(u, s, polyline[:, k]) for k in range(polyline.shape[1])]].T
    return pts, float(s[-1])


def rope_length(points: np.ndarray | None, size: np.ndarray) -> float:
    """The rope's length [m]: along its points' ordering by principal axis (binned centroids), or the longest box
    side when no points come."""
    if points is None or len(points) < 10:
        return float(np.max(size))
    centred = points - points.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    t = centred @ axis
    bins = np.linspace(t.min(), t.max(), 21)
    idx = np.clip(np.digitize(t, bins) - 1, 0, 19)
    cents = np.array([points[idx == k].mean(axis=0) for k in range(20) if np.any(idx == k)])
    return max(float(np.sum(np.linalg.norm(np.diff(cents, axis=0), axis=1))), float(np.max(size)))


def letter_targets(letter: str, centre: np.ndarray, length: float, z: float, n: int) -> np.ndarray:
    """``n`` target points (n, 3) of a rope of ``length`` [m] laid as ``letter`` centred at ``centre`` (x, y) on
    the plane ``z``."""
    pts, total = resample(letter_polyline(letter), n)
    scale = length / total
    pts = (pts - pts.mean(axis=0)) * scale
    # letter right → base -y, letter up → base +x
    return np.c_[centre[0] + pts[:, 1], centre[1] - pts[:, 0], np.full(n, z)]


def order_from_end(targets: np.ndarray, points: np.ndarray | None, position: np.ndarray) -> np.ndarray:
    """The targets ordered so that the first goes to the rope end nearest the letter's first point (a rope end:
    an extreme of the points along their principal axis)."""
    if points is None or len(points) < 2:
        return targets
    centred = points - points.mean(axis=0)
    axis = np.linalg.svd(centred, full_matrices=False)[2][0]
    t = centred @ axis
    ends = [points[np.argmin(t)], points[np.argmax(t)]]
    d_first = min(np.linalg.norm(e[:2] - targets[0, :2]) for e in ends)
    d_last = min(np.linalg.norm(e[:2] - targets[-1, :2]) for e in ends)
    return targets if d_first <= d_last else targets[::-1]


def fold_stages(centre: np.ndarray, u: np.ndarray, v: np.ndarray, length_u: float, length_v: float, z: float,
                tshirt: bool, n: int = 5) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """Three fold stages of a cloth lying flat: (description, grasped points (n, 3), their targets (n, 3)).

    ``u``/``v`` are the cloth's in-plane unit axes (``u`` the longer), lengths [m].  A towel is halved three
    times, each time across its longer remaining side; a T-shirt has its left side (sleeve) folded to the
    middle, then its right side, then the lower half onto the upper.  Each target lies a layer (1 cm per fold)
    above the table at ``z``.
    """
    c = np.asarray(centre, dtype=float)[:2]
    u, v = np.asarray(u, dtype=float)[:2], np.asarray(v, dtype=float)[:2]
    stages = []

    def edge(origin, along, half_len):
        s = np.linspace(-half_len, half_len, n)
        return origin[None, :] + s[:, None] * along[None, :]

    def fold(desc, grasp_xy, line_point, line_normal, layer):
        d = (grasp_xy - line_point) @ line_normal
        target = grasp_xy - 2 * d[:, None] * line_normal[None, :]
        grasp = np.c_[grasp_xy, np.full(len(grasp_xy), z + 0.01 * (layer - 1))]
        stages.append((desc, grasp, np.c_[target, np.full(len(target), z + 0.01 * layer)]))

    if tshirt:
        third = length_v / 6
        fold("fold the left side and sleeve to the middle", edge(c - v * length_v / 2, u, length_u / 2),
             c - v * third, v, 1)
        fold("fold the right side and sleeve to the middle", edge(c + v * length_v / 2, u, length_u / 2),
             c + v * third, -v, 2)
        fold("fold the lower half onto the upper half", edge(c - u * length_u / 2, v, third), c, u, 3)
        return stages
    lo, hi = c - u * length_u / 2 - v * length_v / 2, c + u * length_u / 2 + v * length_v / 2
    axes = (u, v)
    for layer in (1, 2, 3):
        extents = [float((hi - lo) @ a) for a in axes]
        k = int(np.argmax(extents))
        a, b = axes[k], axes[1 - k]
        mid = (lo + hi) / 2
        cross = float((hi - lo) @ b)
        fold(f"fold the cloth in half across its {'longer' if layer == 1 else 'longest remaining'} side "
             f"(stage {layer})", edge(lo + b * cross / 2, b, cross / 2), mid, a, layer)
        lo = lo + a * extents[k] / 2  # the folded part now lies on the other half
    return stages

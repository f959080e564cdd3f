"""The object as refinement sees it: a point cloud with outward normals, a KD-tree (scipy) and the nearest-point
signed distance. Object frame, metres.

Signed distance of a point x: with p₀ the nearest cloud point and n its *inward* normal,
``s = sign((p₀ − x) · n) ‖x − p₀‖`` (positive outside, negative inside), the reference's definition
(docs/REFERENCE.md §3.5; unlike the normal projection alone it stays right past an edge or a corner), and its
gradient ``g = sign(s) (x − p₀) / ‖x − p₀‖`` (the outward normal where x is on the surface). Curvature at a
point (for the contact-frame derivatives): the tangent-plane shape operator fitted by least squares to the
normals of its neighbours.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class ObjectCloud:
    def __init__(self, points: np.ndarray, outward_normals: np.ndarray, neighbours: int = 12) -> None:
        self.points = np.ascontiguousarray(points, dtype=np.float64)
        n = np.asarray(outward_normals, dtype=np.float64)
        self.inward = -n / np.linalg.norm(n, axis=1, keepdims=True)
        self.tree = cKDTree(self.points)
        self.centroid = self.points.mean(axis=0)
        self.radius = float(np.max(np.linalg.norm(self.points - self.centroid, axis=1)))
        sub = self.points[:: max(1, len(self.points) // 256)]
        d, _ = self.tree.query(sub, k=2)
        self.spacing = float(np.median(d[:, 1]))  # typical nearest-neighbour distance (from ≤ 256 points)
        self.neighbours = min(neighbours, len(self.points))
        self._shape: dict[int, np.ndarray] = {}

    def query(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For points ``x (m, 3)``: nearest cloud index (m,), its inward normal (m, 3), signed distance (m,)."""
        idx, n, s, _ = self.query_gradient(x)
        return idx, n, s

    def query_gradient(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`query` plus the signed distance's gradient (m, 3) (unit; the outward normal at zero distance)."""
        h, idx = self.tree.query(x)
        n = self.inward[idx]
        sign = np.where(np.einsum("ij,ij->i", self.points[idx] - x, n) >= 0.0, 1.0, -1.0)
        safe = h > 1e-9
        grad = -n.copy()
        grad[safe] = sign[safe, None] * (x[safe] - self.points[idx[safe]]) / h[safe, None]
        return idx, n, sign * h, grad

    def shape_operator(self, i: int) -> np.ndarray:
        """(3, 3) K with dn_inward ≈ K dc for a tangential move dc at cloud point ``i`` (K = P K P, symmetric)."""
        if i not in self._shape:
            _, nb = self.tree.query(self.points[i], k=self.neighbours)
            n0 = self.inward[i]
            proj = np.eye(3) - np.outer(n0, n0)
            dp = (self.points[nb] - self.points[i]) @ proj
            dn = (self.inward[nb] - n0) @ proj
            keep = (self.inward[nb] @ n0) > 0.5  # neighbours on the same face (not across an edge)
            k = np.zeros((3, 3))
            if keep.sum() >= 3:
                sol, *_ = np.linalg.lstsq(dp[keep], dn[keep], rcond=None)
                k = 0.5 * (sol + sol.T)
                k = proj @ k @ proj
            self._shape[i] = k
        return self._shape[i]


# The smallest obstacle ball [m]: the arm's collision check (hand_controller.core.arm.ik) sees the scene as an
# octree of 1 cm cells, so a hand the refinement let nearer than that to a point would be refused there.
MIN_BALL_M = 0.01


class Obstacles:
    """What the hand must keep clear of besides the object — its support and its neighbours — as a point cloud
    (object frame, metres). Each point stands for a ball of radius ``point_radius``, by default 0.75 × the
    cloud's typical spacing (≥ spacing / √2: on an evenly sampled plane — perception's clouds are farthest-point
    samples — the balls leave no gap a hand sphere could slip through; a 2048-point kitchen table has ~2.5 cm
    spacing), between :data:`MIN_BALL_M` and 3 cm."""

    def __init__(self, points: np.ndarray, point_radius: float | None = None) -> None:
        self.points = np.ascontiguousarray(np.asarray(points, dtype=np.float64).reshape(-1, 3))
        self.tree = cKDTree(self.points)
        if point_radius is None:
            if len(self.points) > 1:
                sub = self.points[:: max(1, len(self.points) // 256)]
                d, _ = self.tree.query(sub, k=2)
                spacing = float(np.median(d[:, 1]))
            else:
                spacing = 0.0
            point_radius = float(np.clip(0.75 * spacing, MIN_BALL_M, 0.03))
        self.point_radius = float(point_radius)

    def clearance(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For points ``x (m, 3)``: distance to the nearest obstacle ball's surface (m,) [m] (negative inside)
        and its gradient (m, 3), the unit direction from that point towards x."""
        h, idx = self.tree.query(x)
        grad = np.zeros_like(x, dtype=np.float64)
        grad[:, 2] = 1.0  # a sphere centred on an obstacle point is pushed up (away from a support)
        safe = h > 1e-9
        grad[safe] = (x[safe] - self.points[idx[safe]]) / h[safe, None]
        return h - self.point_radius, grad

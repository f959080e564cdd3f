"""Collision representations of the moving object and the scene, and the clearance query between them.

The question every check answers is the one the caller's re-check asks: is every object point at least
``margin_m`` from every scene point? Representations are chosen so the answer is never wrong in the unsafe
direction and is exact where it matters (near obstacles):

- :class:`ObjectModel` — the object's cloud (object frame) and a **two-level sphere tree fitted to it**: the
  points are clustered on a voxel grid sized to give about ``n_spheres`` clusters, and each cluster into its
  half-size octant cells; each sphere is its cluster's bounding-box centre with the radius of its farthest point.
  A cloud larger than ``max_points`` is replaced by its voxel
  centres; the voxel half-diagonal is then added to the margin (conservative).
- :class:`SceneModel` — the scene's points cropped to where the object can reach (the workspace grown by the
  object's radius and the largest clearance ever reported), voxel-downsampled only when more than
  ``max_points`` remain (the half-diagonal again goes into the margin), sorted into a **uniform cell grid
  with a summed-area table of its counts**: the nearest point within a distance ``ub`` is found by scanning
  the cells within ``ub`` — after eight look-ups have said whether they hold any point at all.
- :class:`CollisionChecker` — clearance of poses: per sphere the exact distance of its centre to the scene
  (within what the caller needs), then (only where that is below what the caller needs) the same for its
  fine spheres, then (only for fine spheres still below) the exact distance of each of their points.
  ``exact=False`` stops at the fine spheres: a cheaper, still conservative clearance for the search.
  The result is a lower bound on the true point clearance, exact whenever it is below ``need``. The loops
  over poses, spheres and points, and conservative advancement along a motion, are compiled with numba
  (:mod:`.kernels`): OMPL asks one pose or motion at a time, so per-call overhead is the cost to remove.

:class:`FclCollisionChecker` is the python-fcl form of the same test (the sphere set as ``fcl.Sphere`` objects
inflated by the margin, the scene points as an ``fcl.BVHModel``); it answers yes/no only, so motions are then
validated by sampling. It is kept for comparison (``bench/planner.py`` measures both) and as a fallback.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from contact_geometry.rotations import quaternion_to_matrix
from contact_planner.core.geometry import as_poses

SQRT3 = math.sqrt(3.0)


# --------------------------------------------------------------------------------------------------- helpers


def voxel_keys(points: np.ndarray, origin: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Integer cell of every point and one int64 key per cell (row-major over the points' cell range)."""
    cells = np.floor((points - origin) / voxel_m).astype(np.int64)
    cells -= cells.min(axis=0)
    dims = cells.max(axis=0) + 1
    keys = (cells[:, 0] * dims[1] + cells[:, 1]) * dims[2] + cells[:, 2]
    return cells, keys


def voxel_downsample(points: np.ndarray, voxel_m: float) -> tuple[np.ndarray, float]:
    """Centres of the occupied cells of a ``voxel_m`` grid, and the half-diagonal every point is within."""
    if len(points) == 0:
        return points.copy(), 0.0
    origin = points.min(axis=0)
    cells, keys = voxel_keys(points, origin, voxel_m)  # cells start at 0: origin is the points' minimum
    _, first = np.unique(keys, return_index=True)
    return origin + (cells[first] + 0.5) * voxel_m, 0.5 * SQRT3 * voxel_m


def downsample_to(points: np.ndarray, max_points: int, start_voxel_m: float) -> tuple[np.ndarray, float, float]:
    """Voxel centres of the finest grid (doubling from ``start_voxel_m``) leaving at most ``max_points``.

    Returns (points, inflation [m], voxel [m]); points are returned unchanged (inflation 0) when already few.
    """
    if len(points) <= max_points:
        return points, 0.0, 0.0
    voxel = start_voxel_m
    while True:
        centres, inflation = voxel_downsample(points, voxel)
        if len(centres) <= max_points:
            return centres, inflation, voxel
        voxel *= 1.5


# --------------------------------------------------------------------------------------------------- object


@dataclass
class ObjectModel:
    """The moving object in its own frame: points and a two-level sphere tree fitted to them.

    Level 1 (``centers``/``radii``, about ``n_spheres``) clusters the points on a voxel grid; level 2
    (``fine_centers``/``fine_radii``) splits every level-1 cell into the (up to 8) half-size cells of the same
    grid, so each fine sphere belongs to exactly one coarse sphere. Points are stored grouped by coarse sphere
    (``order``/``offsets``) and, within it, by fine sphere (``fine_offsets``, also into ``order``).
    """

    points: np.ndarray  # (N, 3) object frame
    centers: np.ndarray  # (K, 3) sphere centres
    radii: np.ndarray  # (K,)
    order: np.ndarray  # point indices grouped by sphere, and by fine sphere within each sphere
    offsets: np.ndarray  # (K + 1,) start of each sphere's points in ``order``
    fine_centers: np.ndarray  # (F, 3)
    fine_radii: np.ndarray  # (F,)
    fine_offsets: np.ndarray  # (F + 1,) start of each fine sphere's points in ``order``
    children: np.ndarray  # (K + 1,) start of each sphere's fine spheres (fine spheres are grouped by sphere)
    inflation_m: float = 0.0  # distance every raw point is within of ``points`` (0 unless downsampled)
    radius_m: float = field(init=False)  # max |p| over raw points: bounds how far rotation moves a point
    size_m: float = field(init=False)  # bounding-box diagonal

    def __post_init__(self) -> None:
        self.radius_m = float(np.linalg.norm(self.points, axis=1).max()) + self.inflation_m
        self.size_m = float(np.linalg.norm(self.points.max(axis=0) - self.points.min(axis=0))) + 2 * self.inflation_m

    @property
    def n_spheres(self) -> int:
        return len(self.radii)

    @classmethod
    def from_points(cls, points: np.ndarray, n_spheres: int = 64, max_points: int = 4096) -> ObjectModel:
        """Fit the sphere tree to a cloud (object frame, ``(N, 3)``, finite, N ≥ 1)."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        extent = pts.max(axis=0) - pts.min(axis=0)
        size = float(np.linalg.norm(extent))
        pts, inflation, _ = downsample_to(pts, max_points, max(size / 256.0, 1e-4))
        return cls(pts, *fit_sphere_tree(pts, n_spheres), inflation_m=inflation)


def _bounding_spheres(grouped: np.ndarray, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre (box centre) and radius (farthest member) of each contiguous group of ``grouped`` points."""
    cmin = np.minimum.reduceat(grouped, offsets[:-1], axis=0)
    cmax = np.maximum.reduceat(grouped, offsets[:-1], axis=0)
    centers = 0.5 * (cmin + cmax)
    dist = np.linalg.norm(grouped - np.repeat(centers, np.diff(offsets), axis=0), axis=1)
    return centers, np.maximum.reduceat(dist, offsets[:-1])


def fit_sphere_tree(points: np.ndarray, n_spheres: int):
    """Cluster points on a voxel grid with at most ``n_spheres`` occupied cells, and each cell into its octants.

    Returns ``(centers, radii, order, offsets, fine_centers, fine_radii, fine_offsets, children)`` as stored by
    :class:`ObjectModel`.
    """
    n_spheres = max(1, int(n_spheres))
    lo, hi = points.min(axis=0), points.max(axis=0)
    extent = np.maximum(hi - lo, 1e-9)
    # Start from the cell that would give n_spheres cells if the points filled their box, shrink or grow by 10%.
    voxel = float(np.cbrt(np.prod(np.maximum(extent, extent.max() * 1e-3)) / n_spheres))
    best = None
    for _ in range(60):
        _, keys = voxel_keys(points, lo, voxel)
        uniq = np.unique(keys)
        if len(uniq) <= n_spheres:
            best = voxel
            if len(uniq) >= 0.8 * n_spheres or len(uniq) == len(points):
                break
            voxel *= 0.92
        else:
            if best is not None:
                break
            voxel *= 1.1
    voxel = best if best is not None else voxel  # 60 growth steps always reach one cell
    # Fine cells of half the size on the same origin: a fine cell lies inside exactly one coarse cell.
    fine_cells = np.floor((points - lo) / (0.5 * voxel)).astype(np.int64)
    coarse_cells = fine_cells // 2
    dims = fine_cells.max(axis=0) + 1
    coarse_key = (coarse_cells[:, 0] * dims[1] + coarse_cells[:, 1]) * dims[2] + coarse_cells[:, 2]
    fine_key = (fine_cells[:, 0] * dims[1] + fine_cells[:, 1]) * dims[2] + fine_cells[:, 2]
    coarse_inv = np.unique(coarse_key, return_inverse=True)[1].ravel()
    order = np.lexsort((fine_key, coarse_inv))
    grouped = points[order]
    counts = np.bincount(coarse_inv)
    offsets = np.concatenate([[0], np.cumsum(counts)])
    fk = fine_key[order]
    fine_starts = np.flatnonzero(np.concatenate([[True], fk[1:] != fk[:-1]]))
    fine_offsets = np.concatenate([fine_starts, [len(points)]])
    centers, radii = _bounding_spheres(grouped, offsets)
    fine_centers, fine_radii = _bounding_spheres(grouped, fine_offsets)
    children = np.searchsorted(fine_starts, offsets)  # fine cells never straddle coarse ones
    return centers, radii, order, offsets, fine_centers, fine_radii, fine_offsets, children


# --------------------------------------------------------------------------------------------------- scene


@dataclass
class SceneModel:
    """Scene points near the reachable region, sorted into a uniform cell grid with a summed-area table of the
    per-cell counts (:func:`~.kernels.build_cell_index`): "nearest point within ``ub``" costs eight look-ups when
    the cells around the query are empty, and a scan of their points otherwise."""

    points: np.ndarray  # (M, 3) planning frame (cropped, maybe downsampled), sorted by cell
    cell_start: np.ndarray  # (C + 1,) int32: cell c's points are points[cell_start[c]:cell_start[c + 1]]
    counts: np.ndarray  # (X + 1, Y + 1, Z + 1) int32 summed-area table of the per-cell point counts
    origin: np.ndarray  # (3,) corner of cell (0, 0, 0)
    cell_m: float
    inflation_m: float  # distance every raw point is within of ``points`` (0 unless downsampled)
    clearance_cap_m: float  # clearances above this are reported as this (points beyond the crop are unknown)
    raw_count: int = 0
    downsample_voxel_m: float = 0.0

    @classmethod
    def from_points(
        cls,
        points: np.ndarray,
        bounds_lo: np.ndarray,
        bounds_hi: np.ndarray,
        reach_m: float,
        clearance_cap_m: float,
        max_points: int = 300_000,
        max_cells: int = 65_536,
        min_cell_m: float = 0.008,
    ) -> SceneModel:
        """Build from raw finite points ``(M, 3)``.

        ``reach_m``: how far outside the position bounds an object point plus the margin can get (object radius +
        margin); points farther than ``reach_m + clearance_cap_m`` outside the bounds are dropped, which is why
        clearances are capped at ``clearance_cap_m``. The cells are the smallest of at least ``min_cell_m`` that
        keep the grid within ``max_cells`` (it is rebuilt per request: its size is build time).
        """
        from contact_planner.core.kernels import build_cell_index

        raw = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        lo = np.asarray(bounds_lo, dtype=np.float64) - (reach_m + clearance_cap_m)
        hi = np.asarray(bounds_hi, dtype=np.float64) + (reach_m + clearance_cap_m)
        inside = np.all((raw >= lo) & (raw <= hi), axis=1)
        pts = raw[inside]
        pts, inflation, voxel = downsample_to(pts, max_points, max(min_cell_m * 0.5, 1e-3))
        extent = hi - lo
        cell = max(min_cell_m, float(np.cbrt(np.prod(extent) / max_cells)))
        dims = np.maximum(1, np.ceil(extent / cell).astype(np.int64))
        while int(np.prod(dims)) > max_cells:  # ceil can overshoot by a few rows
            cell *= 1.02
            dims = np.maximum(1, np.ceil(extent / cell).astype(np.int64))
        sorted_pts, cell_start, counts = build_cell_index(np.ascontiguousarray(pts), lo, 1.0 / cell, dims)
        return cls(sorted_pts, cell_start, counts, lo, cell, inflation, clearance_cap_m, raw_count=len(raw),
                   downsample_voxel_m=voxel)

    @property
    def index(self) -> tuple:
        """The arrays the kernels take: (points, cell_start, counts, origin, 1 / cell)."""
        return self.points, self.cell_start, self.counts, self.origin, 1.0 / self.cell_m

    def nearest(self, xyz: np.ndarray, ub: float) -> np.ndarray:
        """Distance [m] from each query point ``(Q, 3)`` to the nearest scene point, or ``ub`` when none is
        closer (also for queries outside the grid: only points inside it are known)."""
        from contact_planner.core.kernels import nearest_many

        q = np.ascontiguousarray(np.asarray(xyz, dtype=np.float64).reshape(-1, 3))
        return nearest_many(q, float(ub), *self.index)


# --------------------------------------------------------------------------------------------------- checker


class CollisionChecker:
    """Clearance of object poses against the scene: ``min over object points of (distance to scene) − margin``.

    ``clearance(poses, need)`` returns, per pose, a lower bound on that value, capped at the scene's
    ``clearance_cap_m``, and (with ``exact=True``) exact for the represented point sets whenever it is below
    ``min(need, point_need_cap_m)`` — so validity at a threshold ≤ ``point_need_cap_m`` is decided exactly.
    Per sphere: the exact distance of its centre to the scene within ``need + radius``; only where that bound is
    below ``point_need`` its fine spheres the same way, and only for fine spheres still below, each of their
    points. With ``exact=False`` refinement stops at the fine spheres (see :meth:`coarse`). ``checks`` counts
    poses. The loops are compiled (:mod:`.kernels`).
    """

    provides_clearance = True

    def __init__(self, obj: ObjectModel, scene: SceneModel, margin_m: float, *, sphere_need_cap_m: float = 0.02,
                 point_need_cap_m: float = 0.003, exact: bool = True) -> None:
        self.object = obj
        self.scene = scene
        self.margin_m = float(margin_m)
        # Every clearance is measured from the represented points; the raw points are within these of them.
        self.inflation_m = self.margin_m + obj.inflation_m + scene.inflation_m
        self.cap = scene.clearance_cap_m
        # A look-up scans the cells within need + radius, so refinement stops at these clearances: beyond them
        # the bound found so far is returned, which only makes a motion check split once more.
        self.sphere_need_cap_m = min(float(sphere_need_cap_m), self.cap)
        self.point_need_cap_m = float(point_need_cap_m)
        # exact=False stops at the fine spheres: still a lower bound on the clearance (so never wrong in the unsafe
        # direction), within a fine sphere's radius of the exact value, and several times cheaper near obstacles.
        self.exact = bool(exact)
        self.checks = 0
        self._params = np.array([self.sphere_need_cap_m, self.point_need_cap_m, float(self.exact), self.inflation_m,
                                 self.cap])
        self._counter = np.zeros(1, np.int64)
        self.empty = len(scene.points) == 0
        self.arrays = (
            self._params, np.ascontiguousarray(obj.centers), obj.radii + self.inflation_m, obj.children,
            np.ascontiguousarray(obj.fine_centers), obj.fine_radii + self.inflation_m, obj.fine_offsets,
            np.ascontiguousarray(obj.points[obj.order]), *scene.index,
        )

    def coarse(self) -> CollisionChecker:
        """The same test stopping at the fine spheres (``exact=False``), sharing the object and scene models."""
        return CollisionChecker(self.object, self.scene, self.margin_m, sphere_need_cap_m=self.sphere_need_cap_m,
                                point_need_cap_m=self.point_need_cap_m, exact=False)

    def clearance(self, poses: np.ndarray, need: float, stop_below: float = -math.inf) -> np.ndarray:
        """Per pose the clearance lower bound. With ``stop_below``, a pose is given up at the first sphere whose
        bound is below it: its value is then some value below ``stop_below`` (enough for a validity test at
        ``stop_below``), not its clearance."""
        from contact_planner.core.kernels import clearances

        poses = np.ascontiguousarray(as_poses(poses))
        self.checks += len(poses)
        if self.empty:
            return np.full(len(poses), self.cap)
        return clearances(poses, float(need), float(stop_below), *self.arrays)

    def is_valid(self, poses: np.ndarray, threshold: float) -> np.ndarray:
        """Clearance ≥ ``threshold`` per pose."""
        return self.clearance(poses, threshold, stop_below=threshold) >= threshold

    def motion_valid(self, a: np.ndarray, b: np.ndarray, radius_m: float, threshold: float, first_step_m: float,
                     max_first_split: int) -> bool:
        """Conservative advancement along ``a → b`` (:func:`~.kernels.motion_valid`)."""
        from contact_planner.core.kernels import motion_valid

        if self.empty:
            self.checks += 2
            return True
        self._counter[0] = 0
        ok = motion_valid(a, b, radius_m, threshold, first_step_m, max_first_split, self._counter, *self.arrays)
        self.checks += int(self._counter[0])
        return bool(ok)

    def path_first_invalid(self, poses: np.ndarray, radius_m: float, threshold: float, first_step_m: float,
                           max_first_split: int) -> int:
        """Index of the first invalid pose or motion of ``poses (P, 7)``, or -1
        (:func:`~.kernels.path_first_invalid`)."""
        from contact_planner.core.kernels import path_first_invalid

        poses = np.ascontiguousarray(as_poses(poses))
        if self.empty:
            self.checks += len(poses)
            return -1
        self._counter[0] = 0
        bad = path_first_invalid(poses, radius_m, threshold, first_step_m, max_first_split, self._counter,
                                 *self.arrays)
        self.checks += int(self._counter[0])
        return int(bad)


class FclCollisionChecker:
    """The same test through python-fcl: inflated spheres vs a BVH of the scene points (yes/no only).

    A pose is valid when no sphere of radius ``r + margin + inflation + extra`` touches a scene point, which
    implies clearance ≥ ``extra``. ``clearance`` therefore reports ``threshold`` or ``-1``.
    """

    provides_clearance = False

    def __init__(self, obj: ObjectModel, scene: SceneModel, margin_m: float, extra_m: float) -> None:
        import fcl

        self._fcl = fcl
        self.object = obj
        self.scene = scene
        self.margin_m = float(margin_m)
        self.extra_m = float(extra_m)
        inflation = self.margin_m + obj.inflation_m + scene.inflation_m + self.extra_m
        n = len(scene.points)
        self._scene_obj = None
        if n:
            model = fcl.BVHModel()
            model.beginModel(n, n)
            model.addSubModel(scene.points, np.repeat(np.arange(n)[:, None], 3, axis=1))
            model.endModel()
            self._scene_obj = fcl.CollisionObject(model, fcl.Transform())
        self._spheres = [
            fcl.CollisionObject(fcl.Sphere(float(r + inflation)), fcl.Transform()) for r in obj.radii
        ]
        self._request = fcl.CollisionRequest()
        self.cap = scene.clearance_cap_m
        self.checks = 0

    def clearance(self, poses: np.ndarray, need: float) -> np.ndarray:
        poses = as_poses(poses)
        self.checks += len(poses)
        if self._scene_obj is None:
            return np.full(len(poses), self.cap)
        fcl = self._fcl
        rot = quaternion_to_matrix(poses[:, 3:], normalize=False)
        centers = np.einsum("pij,kj->pki", rot, self.object.centers) + poses[:, None, :3]
        out = np.full(len(poses), self.extra_m)
        for p in range(len(poses)):
            for sphere, c in zip(self._spheres, centers[p]):
                sphere.setTranslation(c)
                result = fcl.CollisionResult()
                if fcl.collide(sphere, self._scene_obj, self._request, result):
                    out[p] = -1.0
                    break
        return out

    def is_valid(self, poses: np.ndarray, threshold: float) -> np.ndarray:
        """Valid at the clearance ``extra_m`` given at construction (``threshold`` must not exceed it)."""
        if threshold > self.extra_m + 1e-12:
            raise ValueError(f"FclCollisionChecker was built for clearance {self.extra_m} m, asked {threshold} m")
        return self.clearance(poses, threshold) >= 0.0

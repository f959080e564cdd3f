"""``geometric`` backend: what stands on the table, found from depth alone and labelled by simple attributes.

For real data without a detector model.  Per frame, on a pixel grid thinned by ``stride_px``:

1. the table plane by RANSAC among near-horizontal planes (the normal within ``max_tilt_deg`` of the up axis)
   whose height lies in ``table_height_range_m`` (base frame), refined by least squares on its inliers;
2. object points: between ``min_height_m`` and ``max_height_m`` above the plane, over the table (inside the
   convex hull of the table's inliers, so the floor, walls and a robot beside the table are left out);
3. clusters: DBSCAN (Open3D) on the object points thinned to ``voxel_m`` voxels, each cluster taken back to full
   resolution through its pixels;
4. fragments of one object that sparse sampling cut apart (a top face seen nearly edge-on) are joined; then
   stacked objects are split: a cluster whose lower part is flat (< 5 cm) and wide and of one colour name,
   carrying a part of another colour name whose footprint lies inside it (bread on a plate, a block on a tray),
   becomes two; the colour groups come from 2-means in Lab;
5. attributes of each cluster: dominant colour name, size (footprint and height above the table), image
   position; a prompt scores each cluster by colour, size class, shape words, position words and the size prior
   of its noun ("cup", "plate", "microwave", ...: :data:`NOUNS`), score in [0, 1].

A prompt none of whose words this backend can ground ("unicorn", or a noun it has no prior for with no
attribute) matches nothing, and the message says what it understands.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

from contact_perception.core.backend import Backend, Detection, SegmentResult
from contact_perception.core.cloud import Region, RgbdFrame, StageTimer, _cross3
from contact_perception.core.prompts import (
    COLOURS,
    Candidate,
    Prompt,
    colour_score,
    colour_shares,
    dominant_colour,
    rank_scores,
    size_score,
)

# Size priors of the nouns this backend can ground: (height range, longest footprint side range) [m].
NOUNS: dict[str, tuple[tuple[float, float], tuple[float, float]]] = {
    "cup": ((0.07, 0.16), (0.06, 0.16)),
    "glass": ((0.06, 0.2), (0.04, 0.12)),
    "bowl": ((0.03, 0.12), (0.1, 0.3)),
    "plate": ((0.0, 0.045), (0.12, 0.4)),
    "tray": ((0.0, 0.08), (0.2, 0.6)),
    "bread": ((0.0, 0.045), (0.05, 0.2)),
    "milk": ((0.1, 0.35), (0.04, 0.15)),
    "box": ((0.03, 0.4), (0.04, 0.4)),
    "bottle": ((0.1, 0.4), (0.03, 0.12)),
    "can": ((0.06, 0.2), (0.04, 0.12)),
    "microwave": ((0.2, 0.5), (0.3, 0.75)),
    "toaster": ((0.12, 0.3), (0.15, 0.45)),
    "block": ((0.01, 0.12), (0.01, 0.15)),
    "cube": ((0.01, 0.12), (0.01, 0.15)),
    "ball": ((0.02, 0.3), (0.02, 0.3)),
    "teddy": ((0.03, 0.4), (0.03, 0.4)),
    "duck": ((0.03, 0.3), (0.03, 0.3)),
    "fruit": ((0.03, 0.15), (0.03, 0.15)),
}
_NOUN_ALIASES = {"toy": "teddy", "doll": "teddy", "apple": "fruit", "orange": "fruit", "banana": "fruit",
                 "mug": "cup", "carton": "milk", "dish": "plate", "toast": "bread", "slice": "bread"}


def _holes(mask: np.ndarray) -> np.ndarray:
    """Pixels a mask encloses (not reachable from the crop's border through non-mask pixels)."""
    import cv2

    h, w = mask.shape
    outside = np.zeros((h + 2, w + 2), dtype=np.uint8)
    outside[1:-1, 1:-1] = ~mask
    outside[0, :] = outside[-1, :] = outside[:, 0] = outside[:, -1] = 1
    flood = np.zeros((h + 4, w + 4), dtype=np.uint8)
    cv2.floodFill(outside, flood, (0, 0), 2)
    return outside[1:-1, 1:-1] == 1


def _raised(holes: np.ndarray, height: np.ndarray, min_median_m: float = 0.0025) -> np.ndarray:
    """The holes (connected pieces) whose median height is above the table: a plate's base, not the table seen
    through a mug's handle; a median over a piece is far steadier than the depth noise of one pixel."""
    import cv2

    n, lab = cv2.connectedComponents(holes.astype(np.uint8), connectivity=8)
    keep = np.zeros_like(holes)
    for k in range(1, n):
        piece = lab == k
        if float(np.median(height[piece])) >= min_median_m:
            keep |= piece
    return keep


def _prior(value: float, lo: float, hi: float) -> float:
    if lo <= value <= hi:
        return 1.0
    excess = (lo - value) if value < lo else (value - hi)
    return max(0.05, 1.0 - excess / max(0.5 * hi, 0.02))


def noun_score(noun: str, size_m: tuple[float, float, float]) -> float:
    (h_lo, h_hi), (f_lo, f_hi) = NOUNS[noun]
    major, _, height = size_m
    return _prior(height, h_lo, h_hi) * _prior(major, f_lo, f_hi)


@dataclass(frozen=True)
class GeometricParams:
    stride_px: int = 0  # 0 = one grid point per 2x2 pixels at 640 wide, scaled with the width (1 at 320)
    plane_distance_m: float = 0.01
    plane_iterations: int = 100
    plane_sample: int = 1500
    max_tilt_deg: float = 15.0
    table_height_range_m: tuple[float, float] | None = (-0.5, 0.5)
    min_height_m: float = 0.004  # raised to 3 std of the table's depth noise where that is larger
    max_height_m: float = 0.6
    voxel_m: float = 0.01
    cluster_eps_m: float = 0.02
    min_cluster_voxels: int = 3
    min_cluster_pixels: int = 40  # full-resolution pixels
    min_score: float = 0.15
    split_stacked: bool = True
    seed: int = 0


@dataclass
class Plane:
    normal: np.ndarray  # unit, pointing up (base frame)
    offset: float  # n . p + offset = height above the plane
    inliers: int


@dataclass
class Cluster:
    region: Region
    candidate: Candidate
    centroid: np.ndarray  # base frame, for track ids


def fit_table_plane(
    points: np.ndarray,
    up: np.ndarray | None,
    params: GeometricParams,
    rng: np.random.Generator,
    grid: np.ndarray | None = None,
    reach: tuple[int, int] = (8, 40),
) -> Plane | None:
    """RANSAC among near-horizontal planes (see the module docstring); ``points`` (N, 3) in the base frame.

    With ``grid`` (the index of each point on its pixel grid, -1 where none), each hypothesis is drawn from a
    point and two grid neighbours a few pixels away: three points on one surface far more often than three
    drawn anywhere, so few hypotheses find the table even where it is a third of the view.
    """
    band = np.ones(len(points), dtype=bool)
    if up is not None and params.table_height_range_m is not None:
        lo, hi = params.table_height_range_m
        h = points @ up
        band = (h >= lo) & (h <= hi)
    candidates = np.flatnonzero(band)
    if len(candidates) < 50:
        return None
    sample = points[rng.choice(candidates, size=min(params.plane_sample, len(candidates)), replace=False)]
    tri = _local_triples(points, band, grid, params.plane_iterations, rng, reach)
    if tri is None:
        tri = sample[rng.integers(0, len(sample), size=(params.plane_iterations, 3))]
    a, b = tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]
    normals = _cross(a, b)
    norms = np.linalg.norm(normals, axis=1)
    ok = norms > 1e-9
    normals, tri = normals[ok] / norms[ok, None], tri[ok]
    if up is not None:
        flip = normals @ up < 0
        normals[flip] *= -1
        level = normals @ up >= math.cos(math.radians(params.max_tilt_deg))
        normals, tri = normals[level], tri[level]
    if len(normals) == 0:
        return None
    offsets = -(normals * tri[:, 0]).sum(axis=1)
    dist = np.abs(sample @ normals.T + offsets)  # (S, H)
    counts = (dist < params.plane_distance_m).sum(axis=0)
    best = int(np.argmax(counts))
    n, offset = normals[best], float(offsets[best])
    for _ in range(3):  # least squares on the inliers, repeated: the best triple is only near the plane
        inl = sample[np.abs(sample @ n + offset) < params.plane_distance_m]
        if len(inl) < 30:
            return None
        centre = inl.mean(axis=0)
        _, _, vt = np.linalg.svd(inl - centre, full_matrices=False)
        refined = vt[2] if vt[2] @ n >= 0 else -vt[2]
        if up is not None and refined @ up < math.cos(math.radians(params.max_tilt_deg)):
            break
        n, offset = refined, float(-refined @ centre)
    return Plane(n, offset, len(inl))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.stack(
        [a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
         a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]],
        axis=1,
    )


def _local_triples(
    points: np.ndarray, band: np.ndarray, grid: np.ndarray | None, count: int, rng: np.random.Generator,
    reach: tuple[int, int],
) -> np.ndarray | None:
    if grid is None:
        return None
    gh, gw = grid.shape
    seeds = np.flatnonzero(band)
    draws = 4 * count
    first = seeds[rng.integers(0, len(seeds), size=draws)]
    r0, c0 = np.divmod(np.flatnonzero(grid.reshape(-1) >= 0), gw)  # grid position of every point, in order
    r, c = r0[first], c0[first]
    dr = rng.integers(reach[0], reach[1], size=draws) * rng.choice((-1, 1), size=draws)
    dc = rng.integers(reach[0], reach[1], size=draws) * rng.choice((-1, 1), size=draws)
    i1 = grid[np.clip(r + dr, 0, gh - 1), c]
    i2 = grid[r, np.clip(c + dc, 0, gw - 1)]
    ok = (i1 >= 0) & (i2 >= 0)
    ok[ok] &= band[i1[ok]] & band[i2[ok]]
    if ok.sum() < count // 2:
        return None
    k = np.flatnonzero(ok)[:count]
    return np.stack([points[first[k]], points[i1[k]], points[i2[k]]], axis=1)


class GeometricBackend(Backend):
    name = "geometric"

    def __init__(self, params: GeometricParams = GeometricParams(), up_axis=(0.0, 0.0, 1.0)) -> None:
        self.params = params
        self.up = None if up_axis is None else np.asarray(up_axis, dtype=np.float64) / np.linalg.norm(up_axis)
        self._rng = np.random.default_rng(params.seed)
        self._tracks: dict[str, np.ndarray] = {}
        self._next_track = 0
        self.min_height = params.min_height_m
        self._band_free = replace(params, table_height_range_m=None)  # the band is applied before the fit

    # ------------------------------------------------------------------ clusters

    def _stride(self, frame: RgbdFrame) -> int:
        if self.params.stride_px > 0:
            return self.params.stride_px
        return max(1, round(frame.shape[1] / 320))

    def clusters(self, frame: RgbdFrame, timer: StageTimer) -> tuple[list[Cluster], str]:
        """The frame's clusters, or ([], why there are none)."""
        p = self.params
        s = self._stride(frame)
        with timer("plane"):
            z = frame.depth_m[::s, ::s]
            ru, rv = frame.rays
            ray_u, ray_v = ru[:, ::s], rv[::s, :]
            R, t = frame.T_base_camera[:3, :3], frame.T_base_camera[:3, 3]

            def along(n: np.ndarray, offset: float) -> np.ndarray:
                """n . p + offset of every grid pixel's base-frame point (NaN where there is no depth)."""
                nc = R.T @ n
                return z * (nc[0] * ray_u + nc[1] * ray_v + nc[2]) + (float(n @ t) + offset)

            def base_points(rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
                return frame.to_base(frame.points_camera(rows * s, cols * s)).astype(np.float64)

            valid = np.isfinite(z)
            band = valid
            if self.up is not None and p.table_height_range_m is not None:
                lo, hi = p.table_height_range_m
                with np.errstate(invalid="ignore"):
                    hb = along(self.up, 0.0)
                    band = valid & (hb >= lo) & (hb <= hi)
            # The fit runs on every other grid point: a plane needs far fewer points than the clusters.
            band2 = band[::2, ::2]
            rows, cols = np.nonzero(band2)
            grid = np.full(band2.shape, -1, dtype=np.int64)
            grid[rows, cols] = np.arange(len(rows))
            plane = fit_table_plane(base_points(2 * rows, 2 * cols), self.up, self._band_free, self._rng, grid,
                                    reach=(4, 20))
            if plane is None:
                return [], "no table plane found (no level surface in table_height_range_m)"
            with np.errstate(invalid="ignore"):
                height = along(plane.normal, plane.offset)
                near = np.abs(height) < p.plane_distance_m
            noise = 1.4826 * float(np.median(np.abs(height[near]))) if near.any() else 0.0
            self.min_height = max(p.min_height_m, 3.0 * noise)
        with timer("cluster"):
            n = plane.normal
            e1 = _cross3(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
            e1 /= np.linalg.norm(e1)
            e2 = _cross3(n, e1)
            with np.errstate(invalid="ignore"):
                above = (height > self.min_height) & (height < p.max_height_m)
            table = self._largest_component(near)
            tr, tc = np.nonzero(table)
            if len(tr) < 30:
                return [], "the table plane has too few points"
            step = max(1, len(tr) // 4000)
            table_pts = base_points(tr[::step], tc[::step])
            ar, ac = np.nonzero(above)
            above_pts = base_points(ar, ac)
            inside = self._inside_hull(table_pts @ np.stack([e1, e2], axis=1), above_pts @ np.stack([e1, e2], axis=1))
            if not inside.any():
                return [], "nothing stands on the table"
            ar, ac = ar[inside], ac[inside]
            labels = self._dbscan(above_pts[inside], height[ar, ac])
            label_grid = np.full(z.shape, -1, dtype=np.int32)
            label_grid[ar, ac] = labels
        out: list[Cluster] = []
        with timer("cluster"):
            regions = self._full_regions(frame, label_grid, plane)
            regions = self._merge_top_fragments(frame, regions, plane)
            for region in regions:
                if region.count < p.min_cluster_pixels:
                    continue
                cluster = self._describe(frame, region, plane)
                # Only a cluster of more than one colour can be two objects stacked.
                parts = [region]
                if p.split_stacked and next(iter(cluster.candidate.colours.values()), 1.0) < 0.8:
                    parts = self._split_stacked(frame, region, plane)
                if len(parts) == 1:
                    out.append(cluster)
                    continue
                for part in parts:
                    if part.count >= p.min_cluster_pixels:
                        out.append(self._describe(frame, part, plane))
        if not out:
            return [], "nothing stands on the table (no cluster large enough)"
        self._assign_tracks(out)
        return out, ""

    @staticmethod
    def _largest_component(flags: np.ndarray) -> np.ndarray:
        """Of a grid mask of plane inliers, its largest 8-connected region: the table top, not a level surface
        beside it (a robot's pedestal, a shelf) that happens to lie in the same plane."""
        import cv2

        # Opened first: a vertical face crossing the table's height (a fridge's side beside the table) leaves a
        # line of plane inliers one or two grid points thin, which must not join it to the table top.
        img = cv2.morphologyEx(flags.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        n, lab, stats, _ = cv2.connectedComponentsWithStats(img, connectivity=8)
        if n < 2:
            return np.zeros_like(flags)
        keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        return lab == keep

    @staticmethod
    def _inside_hull(table_uv: np.ndarray, query_uv: np.ndarray, cell_m: float = 0.01) -> np.ndarray:
        import cv2

        step = max(1, len(table_uv) // 4000)
        hull = cv2.convexHull(np.ascontiguousarray(table_uv[::step], dtype=np.float32)).reshape(-1, 2)
        lo = hull.min(axis=0) - cell_m
        size = np.ceil((hull.max(axis=0) + cell_m - lo) / cell_m).astype(int) + 1
        grid = np.zeros((size[1], size[0]), dtype=np.uint8)
        cv2.fillConvexPoly(grid, np.rint((hull - lo) / cell_m).astype(np.int32), 1)
        idx = np.floor((query_uv - lo) / cell_m).astype(int)
        ok = (idx[:, 0] >= 0) & (idx[:, 0] < size[0]) & (idx[:, 1] >= 0) & (idx[:, 1] < size[1])
        out = np.zeros(len(query_uv), dtype=bool)
        out[ok] = grid[idx[ok, 1], idx[ok, 0]].astype(bool)
        return out

    def _dbscan(self, points: np.ndarray, heights: np.ndarray) -> np.ndarray:
        """Cluster labels (-1 = noise) of points (N, 3): DBSCAN on their voxel centres, then fragments of a top
        face joined to their object (:meth:`_merge_fragments`)."""
        import open3d as o3d

        p = self.params
        keys = np.floor(points / p.voxel_m).astype(np.int64)
        keys -= keys.min(axis=0)
        span = keys.max(axis=0) + 1
        flat = (keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2]
        _, inverse = np.unique(flat, return_inverse=True)
        inverse = inverse.reshape(-1)
        counts = np.bincount(inverse)
        centres = np.stack([np.bincount(inverse, weights=points[:, i]) for i in range(3)], axis=1) / counts[:, None]
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(centres))
        labels = np.asarray(pc.cluster_dbscan(p.cluster_eps_m, p.min_cluster_voxels), dtype=np.int32)
        if labels.max(initial=-1) >= 1:
            voxel_heights = np.bincount(inverse, weights=heights) / counts
            labels = self._merge_fragments(centres, voxel_heights, labels)
        return labels[inverse]

    def _merge_fragments(self, centres: np.ndarray, heights: np.ndarray, labels: np.ndarray) -> np.ndarray:
        """Join a cluster to a larger one (over 3x its voxels) within 2 eps of it when it lies on that one's upper
        half (its lowest point above the other's median height): a top face seen at a grazing angle is sampled
        sparsely and DBSCAN can cut it off its object; a plate beside a microwave stays apart.  Labels are
        renumbered 0..k-1."""
        from scipy.spatial import cKDTree

        reach = 2.0 * self.params.cluster_eps_m
        labels = labels.copy()
        while True:
            ids = [k for k in np.unique(labels) if k >= 0]
            members = {k: labels == k for k in ids}
            sizes = {k: int(members[k].sum()) for k in ids}
            lo = {k: centres[members[k]].min(axis=0) for k in ids}
            hi = {k: centres[members[k]].max(axis=0) for k in ids}
            median_h = {k: float(np.median(heights[members[k]])) for k in ids}
            merged = False
            for k in sorted(ids, key=sizes.get):
                lowest = float(heights[members[k]].min())
                best, best_d = None, reach
                for j in ids:
                    if j == k or sizes[j] < 3 * sizes[k] or lowest <= median_h[j]:
                        continue
                    if np.any(lo[k] > hi[j] + reach) or np.any(lo[j] > hi[k] + reach):
                        continue  # their bounding boxes are already too far apart
                    tree = cKDTree(centres[members[j]])
                    d = float(tree.query(centres[members[k]], k=1, distance_upper_bound=reach)[0].min())
                    if d <= best_d:
                        best, best_d = j, d
                if best is not None:
                    labels[members[k]] = best
                    merged = True
                    break
            if not merged:
                break
        _, dense = np.unique(labels, return_inverse=True)
        dense = dense.reshape(-1) - int(labels.min() < 0)
        return np.where(labels >= 0, dense, -1).astype(np.int32)

    def _heights(self, frame: RgbdFrame, plane: Plane, rs: slice, cs: slice) -> np.ndarray:
        """Height above the plane of every pixel in a crop (NaN where there is no depth)."""
        ru, rv = frame.rays
        R, t = frame.T_base_camera[:3, :3], frame.T_base_camera[:3, 3]
        nc = R.T @ plane.normal  # the plane in the camera frame
        dc = plane.offset + plane.normal @ t
        return frame.depth_m[rs, cs] * (nc[0] * ru[:, cs] + nc[1] * rv[rs, :] + nc[2]) + dc

    def _full_regions(self, frame: RgbdFrame, label_grid: np.ndarray, plane: Plane) -> list[Region]:
        """Stride-grid clusters at full resolution: each object pixel takes the cluster of the one of its (up to
        4) nearest grid pixels whose depth is closest to its own, if within the depth-edge tolerance; then the
        holes the cluster encloses that are a little above the table (:func:`_raised`)."""
        s = self._stride(frame)
        h, w = frame.shape
        gh, gw = label_grid.shape
        zg = frame.depth_m[::s, ::s]
        gr_all, gc_all = np.nonzero(label_grid >= 0)
        if len(gr_all) == 0:
            return []
        labels = label_grid[gr_all, gc_all]
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(int(labels.max()) + 2))
        regions = []
        for k in range(int(labels.max()) + 1):
            members = order[bounds[k] : bounds[k + 1]]
            if len(members) == 0:
                continue
            gr, gc = gr_all[members], gc_all[members]
            r0, r1 = max(int(gr.min()) * s - s, 0), min((int(gr.max()) + 1) * s + s, h)
            c0, c1 = max(int(gc.min()) * s - s, 0), min((int(gc.max()) + 1) * s + s, w)
            rows, cols = np.arange(r0, r1), np.arange(c0, c1)
            z = frame.depth_m[r0:r1, c0:c1]
            with np.errstate(invalid="ignore"):
                hgt = self._heights(frame, plane, slice(r0, r1), slice(c0, c1))
                cand = (hgt > self.min_height) & (hgt < self.params.max_height_m)
            tol = 0.03 * np.nan_to_num(z, nan=0.0)
            mine = np.zeros(z.shape, dtype=bool)
            best_dz = np.full(z.shape, np.inf, dtype=np.float32)
            free = None
            for dr in (0, 1):
                pr = np.clip(rows // s + dr * (rows % s > 0), 0, gh - 1)
                for dc in (0, 1):
                    pc = np.clip(cols // s + dc * (cols % s > 0), 0, gw - 1)
                    lab = label_grid[pr[:, None], pc[None, :]]
                    if free is None:
                        free = (lab < 0) | (lab == k)  # the nearest grid point is nobody else's
                    with np.errstate(invalid="ignore"):
                        dz = np.abs(zg[pr[:, None], pc[None, :]] - z)
                        closer = (dz < best_dz) & (dz <= tol)
                    mine = np.where(closer, lab == k, mine)
                    best_dz = np.where(closer, dz, best_dz)
            mine &= cand
            if not mine.any():
                continue
            # Holes: what the object encloses but is too low to tell from the table by height (a plate's flat
            # base, thinner than the depth noise), if no other object claims it.
            holes = _holes(mine) & ~mine & free & np.isfinite(hgt)
            if holes.any():
                mine |= _raised(holes, hgt)
            reg = Region.from_mask(mine)
            regions.append(Region(reg.row0 + r0, reg.col0 + c0, reg.mask))
        return regions

    def _merge_top_fragments(self, frame: RgbdFrame, regions: list[Region], plane: Plane) -> list[Region]:
        """Join two regions that are one object cut apart by sparse sampling (a top face seen nearly edge-on,
        a cup's rim): regions touching in the image (within 2 px) where the smaller lies on the larger's upper
        half, or where both have the same colour name and come within 2 eps in 3-D; or regions whose footprints
        on the table overlap by more than half of the smaller one.  (What is then two objects stacked, bread on a
        plate, is split again by colour.)"""
        import cv2

        if len(regions) < 2:
            return regions
        boxes = np.array([(r.row0 - 3, r.col0 - 3, r.row0 + r.mask.shape[0] + 3, r.col0 + r.mask.shape[1] + 3)
                          for r in regions])

        def near(i: int, j: int) -> bool:  # image bounding boxes (grown by 3 px) intersect
            return bool(boxes[i, 0] < boxes[j, 2] and boxes[j, 0] < boxes[i, 2] and boxes[i, 1] < boxes[j, 3]
                        and boxes[j, 1] < boxes[i, 3])

        if not any(near(i, j) for i in range(len(regions)) for j in range(i + 1, len(regions))):
            return regions
        from scipy.spatial import cKDTree

        shape = frame.shape
        cache: dict[int, tuple] = {}  # id(region) -> (lowest, median height, xy min, xy max, points, colour)

        def info_of(reg: Region) -> tuple:
            if id(reg) not in cache:
                rows, cols = np.nonzero(reg.mask)
                step = max(1, len(rows) // 500)
                rr, cc = rows[::step] + reg.row0, cols[::step] + reg.col0
                pts = frame.to_base(frame.points_camera(rr, cc))
                ok = np.isfinite(pts).all(axis=1)
                pts = pts[ok].astype(np.float64)
                hh = pts @ plane.normal + plane.offset
                colour = dominant_colour(colour_shares(frame.rgb[rr[ok], cc[ok], :3]))
                cache[id(reg)] = (float(hh.min()), float(np.median(hh)), pts[:, :2].min(axis=0),
                                  pts[:, :2].max(axis=0), pts, colour)
            return cache[id(reg)]

        def close(a: tuple, b: tuple) -> bool:
            d, _ = cKDTree(b[4]).query(a[4], k=1, distance_upper_bound=2.0 * self.params.cluster_eps_m)
            return bool(np.isfinite(d).any())

        def overlap(a: tuple, b: tuple) -> float:
            lo = np.maximum(a[2], b[2])
            hi = np.minimum(a[3], b[3])
            inter = float(np.prod(np.clip(hi - lo, 0.0, None)))
            return inter / min(float(np.prod(np.maximum(x[3] - x[2], 1e-4))) for x in (a, b))

        merged = True
        while merged:
            merged = False
            order = sorted(range(len(regions)), key=lambda i: regions[i].count)
            for i in order:
                small = regions[i]
                partners = [j for j in order[::-1] if j != i and regions[j].count >= small.count and near(i, j)]
                if not partners:
                    continue
                a = info_of(small)
                rs, cs, m = small.padded(2, shape)
                grown = cv2.dilate(m.astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
                for j in partners:
                    big = regions[j]
                    b = info_of(big)
                    on_top = big.count >= 3 * small.count and a[0] > b[1]
                    touching = bool((big.full(shape)[rs, cs] & grown).any())
                    alike = a[5] == b[5] and close(a, b)
                    if not ((touching and (on_top or alike)) or overlap(a, b) > 0.5):
                        continue
                    union = Region.from_mask(big.full(shape) | small.full(shape))
                    cache[id(union)] = (min(a[0], b[0]), b[1], np.minimum(a[2], b[2]), np.maximum(a[3], b[3]),
                                        np.concatenate([b[4], a[4]]), b[5])
                    regions[j] = union
                    boxes[j, :2] = np.minimum(boxes[i, :2], boxes[j, :2])
                    boxes[j, 2:] = np.maximum(boxes[i, 2:], boxes[j, 2:])
                    del regions[i]
                    boxes = np.delete(boxes, i, axis=0)
                    merged = True
                    break
                if merged:
                    break
        return regions

    # ------------------------------------------------------------------ stacked objects

    def _split_stacked(self, frame: RgbdFrame, region: Region, plane: Plane) -> list[Region]:
        import cv2

        rows, cols = np.nonzero(region.mask)
        if len(rows) < 2 * self.params.min_cluster_pixels:
            return [region]
        rgb = frame.rgb[rows + region.row0, cols + region.col0, :3]
        lab = cv2.cvtColor(rgb.reshape(-1, 1, 3).astype(np.uint8), cv2.COLOR_RGB2LAB).reshape(-1, 3)
        lab = lab.astype(np.float32)
        criteria = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 20, 0.5)
        step = max(1, len(lab) // 3000)
        _, _, centres = cv2.kmeans(lab[::step], 2, None, criteria, 2, cv2.KMEANS_PP_CENTERS)
        if np.linalg.norm(centres[0] - centres[1]) < 25.0:
            return [region]
        group = np.argmin(((lab[:, None, :] - centres[None]) ** 2).sum(axis=2), axis=1)
        names = [dominant_colour(colour_shares(rgb[group == g][::step])) for g in (0, 1)]
        if names[0] == names[1]:
            return [region]  # light and shade of one colour, not two objects
        pts = frame.to_base(frame.points_camera(rows + region.row0, cols + region.col0)).astype(np.float64)
        ok = np.isfinite(pts).all(axis=1)
        h = pts @ plane.normal + plane.offset
        parts = []
        for g in (0, 1):
            sel = (group == g) & ok
            if sel.sum() < max(self.params.min_cluster_pixels, 0.1 * len(rows)):
                return [region]
            parts.append(sel)
        # The lower group must be flat and wide, the upper one inside its footprint and above its floor.
        lower, upper = sorted(parts, key=lambda sel: float(np.median(h[sel])))
        hl, hu = h[lower], h[upper]
        if np.percentile(hl, 98) > 0.05:
            return [region]
        lo_xy, up_xy = pts[lower, :2], pts[upper, :2]
        lo_min, lo_max = np.percentile(lo_xy, 2, axis=0), np.percentile(lo_xy, 98, axis=0)
        centre = np.median(up_xy, axis=0)
        up_extent = np.ptp(up_xy, axis=0)
        if not (np.all(centre > lo_min) and np.all(centre < lo_max)) or np.all(up_extent >= lo_max - lo_min):
            return [region]
        if np.median(hu) <= np.median(hl):
            return [region]
        out = []
        for sel in (lower, upper):
            m = np.zeros_like(region.mask)
            m[rows[sel], cols[sel]] = True
            # The largest connected piece: colour groups can leak a few pixels onto the other part.
            n, lab_img, stats, _ = cv2.connectedComponentsWithStats(m.astype(np.uint8), connectivity=8)
            if n > 2:
                keep = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
                m = lab_img == keep
            out.append(Region(region.row0, region.col0, m))
        return out

    # ------------------------------------------------------------------ attributes and prompts

    def _describe(self, frame: RgbdFrame, region: Region, plane: Plane) -> Cluster:
        import cv2

        rows, cols = np.nonzero(region.mask)
        rows, cols = rows + region.row0, cols + region.col0
        step = max(1, len(rows) // 800)
        rr, cc = rows[::step], cols[::step]
        pts = frame.to_base(frame.points_camera(rr, cc)).astype(np.float64)
        pts = pts[np.isfinite(pts).all(axis=1)]
        h = pts @ plane.normal + plane.offset
        n = plane.normal
        e1 = _cross3(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = _cross3(n, e1)
        flat = np.stack([pts @ e1, pts @ e2], axis=1).astype(np.float32)
        (_, _), (side_a, side_b), _ = cv2.minAreaRect(flat)  # a rough size is all the prompts need
        size = (float(max(side_a, side_b)), float(min(side_a, side_b)), float(max(h.max(), 0.0)))
        colours = colour_shares(frame.rgb[rr, cc, :3])
        label = f"{dominant_colour(colours)} object"
        cand = Candidate(
            key="",
            label=label,
            pixels=len(rows),
            centre_px=(float(cols.mean()), float(rows.mean())),
            depth_m=float(np.nanmedian(frame.depth_m[rr, cc])),
            colours=colours,
            size_m=size,
            top_m=size[2],
        )
        return Cluster(region, cand, pts.mean(axis=0))

    def _assign_tracks(self, clusters: list[Cluster], radius_m: float = 0.05) -> None:
        """Keys stable across frames: the nearest cluster of the previous frame within ``radius_m``."""
        free = dict(self._tracks)
        new: dict[str, np.ndarray] = {}
        for c in sorted(clusters, key=lambda c: -c.candidate.pixels):
            best, dist = None, radius_m
            for key, pos in free.items():
                d = float(np.linalg.norm(pos - c.centroid))
                if d < dist:
                    best, dist = key, d
            if best is None:
                best = f"object_{self._next_track}"
                self._next_track += 1
            else:
                del free[best]
            c.candidate.key = best
            new[best] = c.centroid
        self._tracks = new

    @staticmethod
    def understood(prompt: Prompt) -> tuple[list[str], list[str]]:
        """(nouns with a prior, words it cannot ground) of a prompt."""
        nouns, unknown = [], []
        for w in prompt.words:
            noun = _NOUN_ALIASES.get(w, w)
            (nouns if noun in NOUNS else unknown).append(noun if noun in NOUNS else w)
        return nouns, unknown

    def score(self, prompt: Prompt, clusters: Sequence[Cluster]) -> np.ndarray:
        nouns, _ = self.understood(prompt)
        cands = [c.candidate for c in clusters]
        scores = np.array([c.score * colour_score(prompt, c) * size_score(prompt, c) for c in cands])
        for noun in nouns:
            scores *= np.array([noun_score(noun, c.size_m) for c in cands])
        return scores * rank_scores(prompt, cands, scores)

    def segment(
        self, frame: RgbdFrame, prompts: Sequence[Prompt], max_per_prompt: int, timer: StageTimer
    ) -> SegmentResult:
        result = SegmentResult()
        clusters, why = self.clusters(frame, timer)
        with timer("label"):
            for prompt in prompts:
                if prompt.everything:
                    for c in clusters:
                        result.detections.append(Detection(prompt.text, c.candidate.label, c.candidate.key, 1.0,
                                                           c.region))
                    if not clusters:
                        result.unmatched[prompt.text] = why
                    continue
                nouns, unknown = self.understood(prompt)
                if not nouns and not prompt.has_attributes and not prompt.generic:
                    result.unmatched[prompt.text] = (
                        f"the geometric backend cannot ground {', '.join(map(repr, unknown)) or 'it'}: it knows "
                        f"colours ({', '.join(COLOURS)}), sizes (small, medium, large, biggest, smallest), shapes "
                        f"(flat, tall, long, round), positions (left, right, front, back, middle) and the kinds "
                        f"{', '.join(sorted(NOUNS))}"
                    )
                    continue
                if unknown:
                    result.notes.append(f"{prompt.text!r}: ignored {', '.join(map(repr, unknown))} (no prior)")
                if not clusters:
                    result.unmatched[prompt.text] = why
                    continue
                scores = self.score(prompt, clusters)
                order = [i for i in np.argsort(-scores, kind="stable") if scores[i] >= self.params.min_score]
                if not order:
                    result.unmatched[prompt.text] = (
                        f"no object fits well enough (best score {scores.max():.2f} < min_score "
                        f"{self.params.min_score}); seen: " + ", ".join(self._summary(c) for c in clusters)
                    )
                    continue
                for i in order[: max(1, max_per_prompt)]:
                    c = clusters[i]
                    result.detections.append(Detection(prompt.text, prompt.text, c.candidate.key, float(scores[i]),
                                                       c.region))
        return result

    @staticmethod
    def _summary(c: Cluster) -> str:
        major, minor, height = c.candidate.size_m or (0.0, 0.0, 0.0)
        return f"{c.candidate.label} {major * 100:.0f}x{minor * 100:.0f}x{height * 100:.0f} cm"

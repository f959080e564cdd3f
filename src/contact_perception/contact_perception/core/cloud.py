"""One RGB-D frame and one object mask → the object's point cloud, as the planner and contact network take it.

ROS-free (numpy, OpenCV, Open3D).  The stages, in order, each its own function so it can be tested alone:

1. :func:`check_frame` — depth in metres with invalid, zero and NaN depth as NaN (the node converts 16UC1 mm /
   32FC1 m with ``contact_common.conversions.depth_to_meters``), image sizes that agree with each other and with
   the camera info, at least one valid depth pixel;
2. :func:`erode_at_depth_edges` — flying pixels are dropped: pixels on the mask's border, at a depth
   discontinuity, whose depth does not continue the mask's interior (a real depth camera mixes foreground and
   background there);
3. back-projection of the remaining pixels with the intrinsics (pinhole, rectified images);
4. :func:`grid_outlier_mask` — statistical outlier removal: each point's mean distance to its valid 4-neighbours
   in the pixel grid, in units of the pixel footprint at its depth, compared with the object's mean + k std (the
   organised-cloud form of PCL's StatisticalOutlierRemoval: the neighbours come from the image, not a k-d tree);
5. the transform to the base frame, then :func:`object_frame` — centroid + principal axes (gravity-aligned when
   an up axis is given: z up, x and y the sides of the tightest footprint rectangle);
6. :func:`farthest_point_sample` — exactly ``num_points`` points: farthest-point sampling when there are more,
   every point plus a seeded resample when there are fewer;
7. :func:`grid_normals` — normals from the covariance of each sample's window of points (integral images),
   oriented towards the camera: the side a single view sees is the outside of the object;
8. the box: the samples' extent along the object axes after moving each onto its local tangent plane (depth
   noise moves points along the viewing ray, and the extreme points of a noisy cloud are exactly those), its
   bottom extended down to the surface the object stands on (:func:`support_height`), which one view rarely sees.

Why grid-based outlier removal and normals: a k-d tree per object costs 3-10 ms here (2000-6000 points, one
core) for each of SOR and normal estimation; the grid forms cost well under a millisecond and use exactly the
neighbourhoods a depth camera measures.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from contact_common.conversions import Intrinsics
from contact_common.errors import ContactError
from contact_geometry.sampling import farthest_point_indices
from contact_perception.core.completion import COMPLETIONS, HalfTurn, footprint_axis, seen_through

_SQRT2 = math.sqrt(2.0)


# ---------------------------------------------------------------------------------------------------------------
# Parameters and results
# ---------------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class CloudParams:
    """How an object mask becomes a cloud (the node's parameters of the same names)."""

    num_points: int = 2048
    min_points: int = 20  # fewer valid points than this: the object is reported as not measurable
    edge_jump_m: float = 0.02  # neighbouring depths differing by more than this (at 1 m, scaled by depth) = an edge
    edge_erosion_px: int = 1  # how far from a depth edge border pixels are dropped; 0 = no erosion
    outlier_std_ratio: float = 2.5  # statistical outlier removal: mean + ratio * std; 0 = off
    normal_radius_px: int = 3  # the window for normals is (2r+1)^2 pixels
    up_axis: tuple[float, float, float] | None = (0.0, 0.0, 1.0)  # in the base frame; None = full 3-D PCA
    max_points_before_sampling: int = 4096  # larger masks are thinned uniformly on the pixel grid before FPS
    support_ring_px: int = 6  # where to look for the surface an object stands on (box to its bottom); 0 = off
    support_gap_m: float = 0.04  # the largest hidden gap between an object's lowest visible point and its support
    completion: str = "none"  # "symmetric": add the visible half turned 180° about the object's vertical axis
    completion_margin_m: float = 0.01  # a completed point the camera sees through by more than this is dropped
    seed: int = 0

    def __post_init__(self) -> None:
        if self.num_points < 1 or self.min_points < 1:
            raise ValueError("num_points and min_points must be positive")
        if self.edge_jump_m <= 0 or self.edge_erosion_px < 0 or self.outlier_std_ratio < 0:
            raise ValueError("edge_jump_m must be > 0, edge_erosion_px and outlier_std_ratio >= 0")
        if self.normal_radius_px < 1:
            raise ValueError("normal_radius_px must be at least 1")
        if self.completion not in COMPLETIONS:
            raise ValueError(f"completion must be one of {', '.join(COMPLETIONS)}, got {self.completion!r}")
        if self.completion != "none" and self.up_axis is None:
            raise ValueError("completion needs an up_axis (the symmetry axis is vertical)")
        if not self.completion_margin_m >= 0:
            raise ValueError(f"completion_margin_m must be >= 0, got {self.completion_margin_m}")
        if self.up_axis is not None:
            up = np.asarray(self.up_axis, dtype=float)
            if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) < 1e-9:
                raise ValueError(f"up_axis must be a non-zero 3-vector or None, got {self.up_axis}")


@dataclass
class ObjectCloudData:
    """One object's cloud in the base frame (what ``contact_interfaces/ObjectCloud`` carries)."""

    points: np.ndarray  # (num_points, 3) float32
    normals: np.ndarray  # (num_points, 3) float32, unit, pointing out of the object (towards the camera)
    centroid: np.ndarray  # (3,) mean of the cleaned points (not of the resampled ones)
    rotation: np.ndarray  # (3, 3) columns = the object frame's axes in the base frame (right-handed)
    size: np.ndarray  # (3,) extent of the cleaned points along the object axes [m]
    box_center: np.ndarray  # (3,) centre of that box in the base frame (a single view: not the centroid)
    num_pixels: int  # pixels in the mask
    num_valid: int  # points left after erosion, invalid depth and outlier removal
    num_completed: int = 0  # points of ``points`` that are completed, not seen (CloudParams.completion)

    @property
    def pose(self) -> np.ndarray:
        """``T_base_object``: origin at the centroid, axes along the principal axes."""
        T = np.eye(4)
        T[:3, :3] = self.rotation
        T[:3, 3] = self.centroid
        return T


class StageTimer:
    """Wall time per named stage, accumulated (milliseconds); ``with timer("fps"): ...``."""

    def __init__(self) -> None:
        self.ms: dict[str, float] = {}

    @contextmanager
    def __call__(self, stage: str) -> Iterator[None]:
        t0 = time.perf_counter()
        try:
            yield
        finally:
            self.ms[stage] = self.ms.get(stage, 0.0) + (time.perf_counter() - t0) * 1e3

    def merge(self, other: StageTimer) -> None:
        for k, v in other.ms.items():
            self.ms[k] = self.ms.get(k, 0.0) + v


# ---------------------------------------------------------------------------------------------------------------
# The frame
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class RgbdFrame:
    """One synchronised RGB-D frame with its camera model and the camera's pose in the base frame.

    ``depth_m`` is metres with NaN where there is no return; ``segmentation`` (simulation only) is the simulator's
    id image.  Derived per-pixel data (rays, validity) is computed once per frame, on first use.
    """

    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32
    intrinsics: Intrinsics
    T_base_camera: np.ndarray = field(default_factory=lambda: np.eye(4))
    stamp_ns: int = 0
    base_frame: str = "base_link"
    segmentation: np.ndarray | None = None

    @property
    def shape(self) -> tuple[int, int]:
        return self.depth_m.shape  # type: ignore[return-value]

    @cached_property
    def rays(self) -> tuple[np.ndarray, np.ndarray]:
        """x/z (1, W) and y/z (H, 1) of every pixel centre."""
        k = self.intrinsics
        h, w = self.shape
        ru = ((np.arange(w, dtype=np.float32) - np.float32(k.cx)) / np.float32(k.fx))[None, :]
        rv = ((np.arange(h, dtype=np.float32) - np.float32(k.cy)) / np.float32(k.fy))[:, None]
        return ru, rv

    @cached_property
    def valid(self) -> np.ndarray:
        return np.isfinite(self.depth_m)

    @cached_property
    def camera_in_base(self) -> np.ndarray:
        return np.asarray(self.T_base_camera[:3, 3], dtype=np.float64)

    def points_camera(self, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """(N, 3) float32 camera-frame points of the given pixels (NaN where the depth is invalid)."""
        ru, rv = self.rays
        z = self.depth_m[rows, cols]
        out = np.empty((len(z), 3), dtype=np.float32)
        out[:, 0] = ru[0, cols] * z
        out[:, 1] = rv[rows, 0] * z
        out[:, 2] = z
        return out

    def to_base(self, points_camera: np.ndarray) -> np.ndarray:
        T = self.T_base_camera
        return (points_camera @ T[:3, :3].T.astype(np.float32)) + T[:3, 3].astype(np.float32)


def check_frame(
    rgb: np.ndarray,
    depth_m: np.ndarray,
    intrinsics: Intrinsics | None,
    segmentation: np.ndarray | None = None,
) -> None:
    """Raise ``ContactError(SENSOR_DATA_INVALID)`` saying what is wrong with a frame's images."""
    if intrinsics is None:
        raise ContactError("SENSOR_DATA_INVALID", "no camera info for this frame")
    if depth_m.ndim != 2:
        raise ContactError("SENSOR_DATA_INVALID", f"depth must be a single-channel image, got shape {depth_m.shape}")
    h, w = depth_m.shape
    if rgb.ndim != 3 or rgb.shape[2] < 3:
        raise ContactError("SENSOR_DATA_INVALID", f"colour must be a 3-channel image, got shape {rgb.shape}")
    if rgb.shape[:2] != (h, w):
        raise ContactError(
            "SENSOR_DATA_INVALID",
            f"colour is {rgb.shape[1]}x{rgb.shape[0]} but depth is {w}x{h}: align depth to colour "
            "(camera/aligned_depth_to_color)",
        )
    if (intrinsics.width, intrinsics.height) != (w, h):
        raise ContactError(
            "SENSOR_DATA_INVALID",
            f"camera info describes {intrinsics.width}x{intrinsics.height} but the images are {w}x{h}",
        )
    if segmentation is not None and segmentation.shape[:2] != (h, w):
        raise ContactError(
            "SENSOR_DATA_INVALID",
            f"segmentation is {segmentation.shape[1]}x{segmentation.shape[0]} but depth is {w}x{h}",
        )
    if not np.isfinite(depth_m).any():
        raise ContactError(
            "SENSOR_DATA_INVALID", "depth has no valid pixel (all zero, NaN or outside [min_depth_m, max_depth_m])"
        )


# ---------------------------------------------------------------------------------------------------------------
# Stages
# ---------------------------------------------------------------------------------------------------------------


def depth_edges(depth_m: np.ndarray, jump_m: float) -> np.ndarray:
    """Boolean (H, W): pixels whose depth differs from a valid 4-neighbour's by more than ``jump_m * depth``."""
    d = np.asarray(depth_m, dtype=np.float32)
    edges = np.zeros(d.shape, dtype=bool)
    with np.errstate(invalid="ignore"):
        near = np.fmin(d[:, 1:], d[:, :-1])
        jump = np.abs(d[:, 1:] - d[:, :-1]) > np.float32(jump_m) * near  # NaN compares False: no edge
        edges[:, 1:] |= jump
        edges[:, :-1] |= jump
        near = np.fmin(d[1:, :], d[:-1, :])
        jump = np.abs(d[1:, :] - d[:-1, :]) > np.float32(jump_m) * near
        edges[1:, :] |= jump
        edges[:-1, :] |= jump
    return edges


def _box(size: int):
    import cv2

    return cv2.getStructuringElement(cv2.MORPH_RECT, (size, size))


def erode_at_depth_edges(
    mask: np.ndarray, depth_m: np.ndarray, edges: np.ndarray, radius_px: int, jump_m: float
) -> np.ndarray:
    """``mask`` without its flying pixels: border pixels within ``radius_px`` of a depth edge whose depth does not
    continue the mask around them (it differs from the mean depth of the other mask pixels in its
    (2r+1)^2 window by more than ``jump_m`` at 1 m, scaled by depth, or no other mask pixel is there).

    Only the border is examined: a depth edge inside the mask (a handle in front of its door) is the object's own
    shape; a true silhouette pixel — and every pixel of a structure one or two pixels thin — has the depth of
    the surface it belongs to, while a flying pixel lies between the object and what is behind it.
    """
    if radius_px <= 0:
        return mask.copy()
    import cv2

    m8 = mask.astype(np.uint8)
    kernel = _box(2 * radius_px + 1)
    border = mask & ~cv2.erode(m8, kernel, borderType=cv2.BORDER_REPLICATE).astype(bool)
    suspect = border & cv2.dilate(edges.astype(np.uint8), kernel).astype(bool)
    if not suspect.any():
        return mask.copy()
    good = mask & np.isfinite(depth_m)
    d = np.where(good, depth_m, 0.0).astype(np.float32)
    window = (2 * radius_px + 1, 2 * radius_px + 1)
    weight = cv2.boxFilter(good.astype(np.float32), -1, window, normalize=False) - good
    total = cv2.boxFilter(d, -1, window, normalize=False) - d
    with np.errstate(invalid="ignore", divide="ignore"):
        local = total / weight
        flying = suspect & ((weight < 0.5) | ~(np.abs(depth_m - local) <= np.float32(jump_m) * depth_m))
    return mask & ~flying


_NEIGHBOURS = ((-1, 0), (0, -1), (0, 1), (1, 0))


def grid_outlier_mask(points: np.ndarray, valid: np.ndarray, focal_px: float, std_ratio: float) -> np.ndarray:
    """Inliers of an organised (h, w, 3) cloud: statistical outlier removal over the pixel grid.

    For each valid point, the mean 3-D distance to its valid 4-neighbours divided by the pixel footprint at its
    depth (z / f); points above mean + ``std_ratio`` * std of that statistic, and points with no valid neighbour,
    are outliers.  Returns a boolean (h, w) mask (a subset of ``valid``).
    """
    h, w = valid.shape
    if std_ratio <= 0 or not valid.any():
        return valid.copy()
    pad = np.full((h + 2, w + 2, 3), np.nan, dtype=np.float32)
    pad[1:-1, 1:-1][valid] = points[valid]
    centre = pad[1:-1, 1:-1]
    total = np.zeros((h, w), dtype=np.float32)
    count = np.zeros((h, w), dtype=np.float32)
    for dv, du in _NEIGHBOURS:
        nb = pad[1 + dv : 1 + dv + h, 1 + du : 1 + du + w]
        dist = np.sqrt(((nb - centre) ** 2).sum(axis=2))
        ok = np.isfinite(dist)
        total[ok] += dist[ok]
        count[ok] += 1.0
    inlier = valid & (count > 0)
    if not inlier.any():
        return inlier
    stat = np.zeros((h, w), dtype=np.float32)
    z = centre[..., 2]
    stat[inlier] = total[inlier] / count[inlier] / (z[inlier] / np.float32(focal_px))
    values = stat[inlier]
    limit = float(values.mean() + std_ratio * values.std())
    return inlier & (stat <= limit)


def farthest_point_sample(points: np.ndarray, num: int, rng: np.random.Generator) -> np.ndarray:
    """Indices of exactly ``num`` points: farthest-point sampling (first point: the one farthest from the
    centroid) when there are more points, else all points plus ``num - n`` drawn again at random."""
    n = len(points)
    if n == 0:
        raise ValueError("farthest_point_sample needs at least one point")
    if n <= num:
        extra = rng.integers(0, n, size=num - n) if num > n else np.empty(0, dtype=np.int64)
        return np.concatenate([np.arange(n), extra]).astype(np.int64)
    pts = np.asarray(points, dtype=np.float64)
    start = int(np.argmax(((pts - pts.mean(axis=0)) ** 2).sum(axis=1)))
    return farthest_point_indices(pts, num, start=start)


def _cross3(a, b) -> np.ndarray:
    """The cross product of two 3-vectors (np.cross costs ~50 us of argument handling)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (N, 3) arrays (np.cross is several times slower on small arrays)."""
    out = np.empty_like(a)
    out[:, 0] = a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1]
    out[:, 1] = a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2]
    out[:, 2] = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    return out


def _smallest_eigenvectors(c: np.ndarray) -> np.ndarray:
    """Unit eigenvectors of the smallest eigenvalue of symmetric 3x3 matrices (N, 3, 3), in closed form."""
    a00, a11, a22 = c[:, 0, 0], c[:, 1, 1], c[:, 2, 2]
    a01, a02, a12 = c[:, 0, 1], c[:, 0, 2], c[:, 1, 2]
    q = (a00 + a11 + a22) / 3.0
    p1 = a01**2 + a02**2 + a12**2
    p2 = (a00 - q) ** 2 + (a11 - q) ** 2 + (a22 - q) ** 2 + 2.0 * p1
    p = np.sqrt(np.maximum(p2, 0.0) / 6.0)
    safe = np.where(p > 1e-30, p, 1.0)
    b00, b11, b22 = (a00 - q) / safe, (a11 - q) / safe, (a22 - q) / safe
    b01, b02, b12 = a01 / safe, a02 / safe, a12 / safe
    det = b00 * (b11 * b22 - b12 * b12) - b01 * (b01 * b22 - b12 * b02) + b02 * (b01 * b12 - b11 * b02)
    phi = np.arccos(np.clip(det / 2.0, -1.0, 1.0)) / 3.0
    lam = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)  # the smallest of the three roots
    r0 = np.stack([a00 - lam, a01, a02], axis=1)
    r1 = np.stack([a01, a11 - lam, a12], axis=1)
    r2 = np.stack([a02, a12, a22 - lam], axis=1)
    cands = np.stack([_cross(r0, r1), _cross(r0, r2), _cross(r1, r2)], axis=1)  # (N, 3, 3)
    norms = np.linalg.norm(cands, axis=2)
    best = np.argmax(norms, axis=1)
    v = cands[np.arange(len(c)), best]
    n = norms[np.arange(len(c)), best]
    ok = n > 1e-30
    v[ok] /= n[ok, None]
    v[~ok] = (0.0, 0.0, 0.0)
    return v


_NORMALS_MAX_GRID = 40_000  # larger crops are subsampled on the grid before the integral images


def grid_normals(
    points: np.ndarray,
    valid: np.ndarray,
    rows: np.ndarray,
    cols: np.ndarray,
    radius_px: int,
    with_means: bool = False,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Unit normals (N, 3) at pixels (rows, cols) of an organised (h, w, 3) camera-frame cloud (and, with
    ``with_means``, the mean point of each window: with the normal, the local tangent plane).

    Each normal is the direction of least variance of the valid points in the pixel's (2r+1)^2 window (window
    sums from integral images, so each normal costs the same whatever r), flipped to face the camera at the
    origin; where the window holds fewer than 3 points the normal is the reversed viewing ray.  Crops larger than
    40 000 pixels are subsampled on the grid first (the window then spans the same image area).
    """
    import cv2

    h, w = valid.shape
    step = max(1, math.ceil(math.sqrt(h * w / _NORMALS_MAX_GRID)))
    at = points[rows, cols].astype(np.float64)
    if step > 1:
        points, valid = points[::step, ::step], valid[::step, ::step]
        rows, cols = rows // step, cols // step
        radius_px = max(1, round(radius_px / step))
        h, w = valid.shape
    m = valid.astype(np.float64)
    origin = points[valid].mean(axis=0).astype(np.float64) if valid.any() else np.zeros(3)
    p = np.where(valid[..., None], points.astype(np.float64) - origin, 0.0)
    x, y, z = p[..., 0], p[..., 1], p[..., 2]
    integ = np.concatenate(
        [
            cv2.integral(np.stack(group, axis=2), sdepth=cv2.CV_64F).reshape(h + 1, w + 1, -1)
            for group in ((m, x, y, z), (x * x, x * y, x * z, y * y), (y * z, z * z))
        ],
        axis=2,
    )
    r0 = np.clip(rows - radius_px, 0, h)
    r1 = np.clip(rows + radius_px + 1, 0, h)
    c0 = np.clip(cols - radius_px, 0, w)
    c1 = np.clip(cols + radius_px + 1, 0, w)
    s = integ[r1, c1] - integ[r0, c1] - integ[r1, c0] + integ[r0, c0]  # (N, 10) window sums
    n = np.maximum(s[:, 0], 1.0)
    mean = s[:, 1:4] / n[:, None]
    cov = np.empty((len(rows), 3, 3))
    for (i, j), k in {(0, 0): 4, (0, 1): 5, (0, 2): 6, (1, 1): 7, (1, 2): 8, (2, 2): 9}.items():
        cov[:, i, j] = s[:, k] / n - mean[:, i] * mean[:, j]
        cov[:, j, i] = cov[:, i, j]
    normals = _smallest_eigenvectors(cov)
    degenerate = (s[:, 0] < 3) | ~np.any(normals, axis=1)
    ray = at / np.maximum(np.linalg.norm(at, axis=1, keepdims=True), 1e-12)
    normals[degenerate] = -ray[degenerate]
    flip = (normals * at).sum(axis=1) > 0.0  # facing away from the camera at the origin
    normals[flip] *= -1.0
    if with_means:
        means = np.where(degenerate[:, None], at, mean + origin)
        return normals.astype(np.float32), means.astype(np.float32)
    return normals.astype(np.float32)


def _ring(mask: np.ndarray, width_px: int) -> np.ndarray:
    import cv2

    grown = cv2.dilate(mask.astype(np.uint8), _box(2 * width_px + 1)).astype(bool)
    return grown & ~mask


def support_height(
    ring_points: np.ndarray,
    lowest: float,
    rotation: np.ndarray,
    centroid: np.ndarray,
    box_center: np.ndarray,
    size: np.ndarray,
    max_gap_m: float,
    margin_m: float = 0.02,
) -> float | None:
    """Height (base-frame z; the object frame's z is up) of the surface an object stands on, or None.

    ``ring_points`` are the points seen around the object's silhouette (base frame); ``lowest`` is the object's
    lowest point along its z axis, relative to ``centroid``.  The support is what of the ring lies under or just
    beside the object's footprint (within ``margin_m``), below that lowest point by at most ``max_gap_m``, and
    is level (spread under 6 mm): the table around a cup, the plate under a slice of bread.  A single view rarely
    sees where an object touches its support, so the box is extended down to it.
    """
    if len(ring_points) < 8 or abs(rotation[2, 2] - 1.0) > 1e-9:
        return None
    local = (ring_points - box_center) @ rotation
    half = size / 2.0
    low = lowest + float((centroid - box_center) @ rotation[:, 2])  # relative to the box centre
    near = (np.abs(local[:, 0]) <= half[0] + margin_m) & (np.abs(local[:, 1]) <= half[1] + margin_m)
    below = (local[:, 2] <= low + 0.003) & (local[:, 2] >= low - max_gap_m)
    z = local[near & below, 2]
    if len(z) < 8 or float(np.std(z)) > 0.006:
        return None
    level = float(np.median(z))
    if level >= low - 0.001:
        return None
    return float(box_center[2] + level)


def _footprint_axis(flat: np.ndarray, trim: float = 0.01, max_points: int = 250) -> np.ndarray:
    """Unit 2-D direction of the long side of the smallest rectangle around 2-D points (N, 2).

    Rectangles are tried every 5 degrees, then every degree around the best, each sized by the ``trim`` and
    ``1 - trim`` quantiles of the points along its sides rather than by the extreme points, so that depth noise on
    a few points cannot turn the box of a near-round footprint (a mug) from one frame to the next.
    """
    if len(flat) < 3 or np.ptp(flat, axis=0).max() < 1e-9:
        return np.array([1.0, 0.0])
    pts = np.asarray(flat, dtype=np.float64)
    if len(pts) > max_points:
        pts = pts[np.linspace(0, len(pts) - 1, max_points).astype(np.int64)]
    k = max(int(trim * len(pts)), 0)
    lo, hi = k, len(pts) - 1 - k

    def areas(angles: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c, s = np.cos(angles), np.sin(angles)
        u = pts[None, :, 0] * c[:, None] + pts[None, :, 1] * s[:, None]
        v = -pts[None, :, 0] * s[:, None] + pts[None, :, 1] * c[:, None]
        us, vs = np.partition(u, (lo, hi), axis=1), np.partition(v, (lo, hi), axis=1)
        du, dv = us[:, hi] - us[:, lo], vs[:, hi] - vs[:, lo]
        return du * dv, du, dv

    coarse = np.deg2rad(np.arange(0.0, 90.0, 5.0))
    a0 = coarse[int(np.argmin(areas(coarse)[0]))]
    fine = a0 + np.deg2rad(np.arange(-4.0, 5.0))
    area, du, dv = areas(fine)
    best = int(np.argmin(area))
    a = fine[best] if du[best] >= dv[best] else fine[best] + np.pi / 2
    return np.array([np.cos(a), np.sin(a)])


def object_frame(
    points: np.ndarray, up_axis: np.ndarray | None, toward: np.ndarray | None = None, trim: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Centroid, axes (3x3, columns), size and box centre of points (N, 3).

    With ``up_axis``, z is the up axis and x, y the principal axes of the footprint (the points projected on the
    plane normal to it), taken as the sides of the smallest rectangle around it, x the long one: unlike the
    covariance of a partial view, these do not turn with the part of the object the camera happens to see.
    Without, x, y, z are the principal axes in decreasing variance.  The box spans the points along the axes,
    less the ``trim`` fraction at either end (depth noise puts a few points well off a surface).  Signs: x points
    away from
    ``toward`` (the camera) where given, the frame is right-handed.
    """
    pts = np.asarray(points, dtype=np.float64)
    centroid = pts.mean(axis=0)
    q = pts - centroid
    if up_axis is not None:
        z = np.asarray(up_axis, dtype=np.float64)
        z = z / np.linalg.norm(z)
        helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = _cross3(z, helper)
        e1 /= np.linalg.norm(e1)
        e2 = _cross3(z, e1)
        flat = np.stack([q @ e1, q @ e2], axis=1)
        x2 = _footprint_axis(flat)
        x = x2[0] * e1 + x2[1] * e2
    else:
        cov = q.T @ q / max(len(q), 1)
        _, vec = np.linalg.eigh(cov)
        x, z = vec[:, 2], vec[:, 0]
    if toward is not None and np.dot(x, centroid - np.asarray(toward, dtype=np.float64)) < 0:
        x = -x
    if up_axis is None and toward is not None and np.dot(z, np.asarray(toward) - centroid) < 0:
        z = -z
    y = _cross3(z, x)
    y /= np.linalg.norm(y)
    x = _cross3(y, z)
    rot = np.stack([x, y, z], axis=1)
    local = q @ rot
    if trim > 0 and len(local) * trim >= 1:
        lo, hi = np.quantile(local, [trim, 1.0 - trim], axis=0)
    else:
        lo, hi = local.min(axis=0), local.max(axis=0)
    size = hi - lo
    box_center = centroid + rot @ ((lo + hi) / 2.0)
    return centroid, rot, size, box_center


# ---------------------------------------------------------------------------------------------------------------
# Mask → cloud
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class Region:
    """A mask given as its bounding crop: ``mask`` covers rows ``row0 : row0 + h`` and cols ``col0 : col0 + w``."""

    row0: int
    col0: int
    mask: np.ndarray  # (h, w) bool

    @classmethod
    def from_mask(cls, mask: np.ndarray) -> Region:
        """The tight crop of a full-frame boolean mask (an empty mask gives an empty region)."""
        rows = np.flatnonzero(mask.any(axis=1))
        if len(rows) == 0:
            return cls(0, 0, np.zeros((0, 0), dtype=bool))
        cols = np.flatnonzero(mask.any(axis=0))
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        return cls(int(r0), int(c0), np.ascontiguousarray(mask[r0:r1, c0:c1]))

    @property
    def count(self) -> int:
        return int(np.count_nonzero(self.mask))

    def full(self, shape: tuple[int, int]) -> np.ndarray:
        out = np.zeros(shape, dtype=bool)
        h, w = self.mask.shape
        out[self.row0 : self.row0 + h, self.col0 : self.col0 + w] = self.mask
        return out

    def padded(self, margin: int, shape: tuple[int, int]) -> tuple[slice, slice, np.ndarray]:
        """The crop grown by ``margin`` pixels (clipped to the image): (rows, cols, mask on that crop)."""
        h, w = self.mask.shape
        r0, c0 = max(self.row0 - margin, 0), max(self.col0 - margin, 0)
        r1, c1 = min(self.row0 + h + margin, shape[0]), min(self.col0 + w + margin, shape[1])
        out = np.zeros((r1 - r0, c1 - c0), dtype=bool)
        out[self.row0 - r0 : self.row0 - r0 + h, self.col0 - c0 : self.col0 - c0 + w] = self.mask
        return slice(r0, r1), slice(c0, c1), out


def mask_to_cloud(
    frame: RgbdFrame,
    mask: np.ndarray | Region,
    params: CloudParams = CloudParams(),
    timer: StageTimer | None = None,
) -> tuple[ObjectCloudData | None, str]:
    """The object's cloud for a boolean (H, W) mask (or its :class:`Region`), or (None, why not)."""
    timer = timer or StageTimer()
    region = mask if isinstance(mask, Region) else Region.from_mask(np.asarray(mask, dtype=bool))
    num_pixels = region.count
    if num_pixels == 0:
        return None, "the mask is empty"
    with timer("clean"):
        margin = max(params.edge_erosion_px + params.normal_radius_px, params.support_ring_px) + 1
        rs, cs, m = region.padded(margin, frame.shape)
        drawn = m.copy()
        m &= frame.valid[rs, cs]
        if params.edge_erosion_px > 0:
            edges = depth_edges(frame.depth_m[rs, cs], params.edge_jump_m)  # the crop's margin covers the border
            m = erode_at_depth_edges(m, frame.depth_m[rs, cs], edges, params.edge_erosion_px, params.edge_jump_m)
        h, w = m.shape
        ru, rv = frame.rays
        z = frame.depth_m[rs, cs]
        organised = np.empty((h, w, 3), dtype=np.float32)
        np.multiply(ru[:, cs], z, out=organised[..., 0])
        np.multiply(rv[rs, :], z, out=organised[..., 1])
        organised[..., 2] = z
        focal = 0.5 * (frame.intrinsics.fx + frame.intrinsics.fy)
        m = grid_outlier_mask(organised, m, focal, params.outlier_std_ratio)
        rows, cols = np.nonzero(m)
        if len(rows) < params.min_points:
            return None, f"only {len(rows)} valid points (of {num_pixels} pixels) after removing invalid depth, " \
                f"depth edges and outliers; min_points is {params.min_points}"
        if len(rows) > params.max_points_before_sampling:
            # Uniform thinning on the pixel grid keeps the spatial spread of the points.
            keep = np.linspace(0, len(rows) - 1, params.max_points_before_sampling).astype(np.int64)
            rows, cols = rows[keep], cols[keep]
        pts_cam = organised[rows, cols]
        pts_base = frame.to_base(pts_cam)
    with timer("frame"):
        up = None if params.up_axis is None else np.asarray(params.up_axis, dtype=np.float64)
        centroid, rot, _, _ = object_frame(pts_base, up, frame.camera_in_base)
    with timer("fps"):
        rng = np.random.default_rng([params.seed, frame.stamp_ns & 0xFFFFFFFF])
        idx = farthest_point_sample(pts_base, params.num_points, rng)
    with timer("normals"):
        # Fewer points than asked for: the normals of the distinct points, then repeated as the samples are.
        at_idx = idx if len(pts_base) > params.num_points else np.arange(len(pts_base))
        normals_cam, means_cam = grid_normals(organised, m, rows[at_idx], cols[at_idx], params.normal_radius_px, True)
        if at_idx is not idx:
            normals_cam, means_cam = normals_cam[idx], means_cam[idx]
        normals = normals_cam @ frame.T_base_camera[:3, :3].T.astype(np.float32)
    points, normals = pts_base[idx].astype(np.float64), normals.astype(np.float64)
    with timer("frame"):
        # The box of the samples moved onto their local tangent planes: depth noise moves points off the surface
        # (along the viewing ray), and the extreme points of a noisy cloud are exactly those.
        at = pts_cam[idx]
        on_plane = frame.to_base(at - ((at - means_cam) * normals_cam).sum(axis=1, keepdims=True) * normals_cam)
        on_plane = on_plane.astype(np.float64)
    num_completed = 0
    if params.completion == "symmetric":
        with timer("complete"):
            local = (on_plane - centroid) @ rot
            visible_center = centroid + rot @ ((local.min(axis=0) + local.max(axis=0)) / 2.0)
            points, normals, on_plane, num_completed = _completed(frame, points, normals, on_plane,
                                                                  footprint_axis(visible_center, up), params, rng)
    with timer("frame"):
        local = (on_plane - centroid) @ rot
        lo, hi = local.min(axis=0), local.max(axis=0)
        size = hi - lo
        box_center = centroid + rot @ ((lo + hi) / 2.0)
        if up is not None and params.support_ring_px > 0:
            ring = _ring(drawn, params.support_ring_px) & frame.valid[rs, cs]
            rr, rc = np.nonzero(ring)
            support = support_height(frame.to_base(organised[rr, rc]), float(lo[2]), rot, centroid, box_center,
                                     size, params.support_gap_m)
            if support is not None:
                bottom = box_center[2] - size[2] / 2.0
                size[2] += bottom - support
                box_center[2] -= (bottom - support) / 2.0
    return (
        ObjectCloudData(
            points=np.ascontiguousarray(points, dtype=np.float32),
            normals=np.ascontiguousarray(normals, dtype=np.float32),
            centroid=centroid,
            rotation=rot,
            size=size,
            box_center=box_center,
            num_pixels=num_pixels,
            num_valid=len(pts_base),
            num_completed=num_completed,
        ),
        "",
    )


def _completed(frame: RgbdFrame, points: np.ndarray, normals: np.ndarray, on_plane: np.ndarray, turn: HalfTurn,
               params: CloudParams, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """The visible samples and their half-turned copies the camera does not see through (core.completion),
    sampled back to ``params.num_points``: (points, normals, the points on their tangent planes, how many are
    completed). The samples keep their order (visible first), as the visible cloud's do."""
    turned = turn.points(points)
    keep = ~seen_through(turned, frame.depth_m, frame.intrinsics, frame.T_base_camera, params.completion_margin_m)
    all_points = np.concatenate([points, turned[keep]])
    all_normals = np.concatenate([normals, turn.vectors(normals)[keep]])
    all_on_plane = np.concatenate([on_plane, turn.points(on_plane)[keep]])
    idx = np.sort(farthest_point_sample(all_points, params.num_points, rng))
    return all_points[idx], all_normals[idx], all_on_plane[idx], int((idx >= len(points)).sum())

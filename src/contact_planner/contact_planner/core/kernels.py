"""Compiled (numba) inner loops of the collision checker and the motion validator.

OMPL asks about one pose or one motion at a time, so the cost of a check is dominated by per-call overhead
unless the whole query — sphere tree, scene look-ups, conservative advancement along a motion — runs in one
compiled call. These functions are that call; :mod:`.collision` and :mod:`.motion` own the data and the
semantics (documented there) and pass plain arrays in.

Scene index (built by :func:`build_cell_index`): the scene points sorted by the cell of a uniform grid
(``cell_start[c] .. cell_start[c + 1]`` are cell ``c``'s points, cells row-major), and the summed-area table
``sat`` of the per-cell counts, so the number of points in any box of cells costs eight look-ups.
:func:`nearest_within` answers "distance to the nearest scene point, if closer than ``ub``": an empty box of
cells around the query answers at once, otherwise the points of the box are scanned.

Object arrays (as :class:`~.collision.ObjectModel` stores them): coarse sphere centres and (inflated) radii,
``children`` (each coarse sphere's range of fine spheres), fine centres and radii, ``fine_offsets`` (each fine
sphere's range of points) and the points grouped that way.

Poses are ``[x, y, z, qx, qy, qz, qw]``; interpolation is OMPL's (linear position, slerp on the shorter arc),
the same as :func:`~.geometry.interpolate`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from contact_geometry.kernels import quaternion_to_matrix_into

_STACK = 512  # conservative advancement's interval stack (initial split ≤ 32 + one per bisection level)


@njit(cache=True, nogil=True)
def build_cell_index(points, origin, inv_cell, dims):
    """(points sorted by cell, ``cell_start`` (C + 1,), ``sat`` (X+1, Y+1, Z+1) summed counts) for a grid
    of ``dims`` cells of size ``1 / inv_cell`` from ``origin``; every point must lie inside the grid. int32
    throughout (fewer than 2³¹ points and cells): the arrays are fresh per request, and memory is build time."""
    nx, ny, nz = dims[0], dims[1], dims[2]
    n = points.shape[0]
    cell = np.empty(n, np.int32)
    counts = np.zeros(nx * ny * nz, np.int32)
    for p in range(n):
        i = min(max(int((points[p, 0] - origin[0]) * inv_cell), 0), nx - 1)
        j = min(max(int((points[p, 1] - origin[1]) * inv_cell), 0), ny - 1)
        k = min(max(int((points[p, 2] - origin[2]) * inv_cell), 0), nz - 1)
        c = (i * ny + j) * nz + k
        cell[p] = c
        counts[c] += 1
    cell_start = np.empty(nx * ny * nz + 1, np.int32)
    cell_start[0] = 0
    for c in range(nx * ny * nz):
        cell_start[c + 1] = cell_start[c] + counts[c]
    fill = cell_start[:-1].copy()
    out = np.empty((n, 3))
    for p in range(n):
        c = cell[p]
        f = fill[c]
        out[f, 0], out[f, 1], out[f, 2] = points[p, 0], points[p, 1], points[p, 2]
        fill[c] = f + 1
    sat = np.zeros((nx + 1, ny + 1, nz + 1), np.int32)
    for i in range(nx):
        for j in range(ny):
            row = 0
            for k in range(nz):
                row += counts[(i * ny + j) * nz + k]
                sat[i + 1, j + 1, k + 1] = row + sat[i, j + 1, k + 1] + sat[i + 1, j, k + 1] - sat[i, j, k + 1]
    return out, cell_start, sat


@njit(cache=True, nogil=True, inline="always")
def _cell_range(x, ub, o, inv_cell, n):
    lo = math.floor((x - ub - o) * inv_cell)
    hi = math.floor((x + ub - o) * inv_cell)
    return max(lo, 0), min(hi, n - 1)


@njit(cache=True, nogil=True)
def nearest_within(x, y, z, ub, spts, cell_start, sat, origin, inv_cell):
    """Distance from ``(x, y, z)`` to the nearest scene point when below ``ub``, else ``ub``."""
    nx, ny, nz = sat.shape[0] - 1, sat.shape[1] - 1, sat.shape[2] - 1
    i0, i1 = _cell_range(x, ub, origin[0], inv_cell, nx)
    j0, j1 = _cell_range(y, ub, origin[1], inv_cell, ny)
    k0, k1 = _cell_range(z, ub, origin[2], inv_cell, nz)
    if i0 > i1 or j0 > j1 or k0 > k1:
        return ub
    count = (sat[i1 + 1, j1 + 1, k1 + 1] - sat[i0, j1 + 1, k1 + 1] - sat[i1 + 1, j0, k1 + 1]
             - sat[i1 + 1, j1 + 1, k0] + sat[i0, j0, k1 + 1] + sat[i0, j1 + 1, k0] + sat[i1 + 1, j0, k0]
             - sat[i0, j0, k0])
    if count == 0:
        return ub
    best = ub * ub
    for i in range(i0, i1 + 1):
        for j in range(j0, j1 + 1):
            base = (i * ny + j) * nz
            for p in range(cell_start[base + k0], cell_start[base + k1 + 1]):
                dx = spts[p, 0] - x
                dy = spts[p, 1] - y
                dz = spts[p, 2] - z
                d2 = dx * dx + dy * dy + dz * dz
                if d2 < best:
                    best = d2
    return math.sqrt(best)


@njit(cache=True, nogil=True)
def nearest_many(queries, ub, spts, cell_start, sat, origin, inv_cell):
    """:func:`nearest_within` for each row of ``queries (Q, 3)``."""
    out = np.empty(queries.shape[0])
    for q in range(queries.shape[0]):
        out[q] = nearest_within(queries[q, 0], queries[q, 1], queries[q, 2], ub, spts, cell_start, sat, origin,
                                inv_cell)
    return out


@njit(cache=True, nogil=True)
def pose_clearance(pose, need, stop_below, params, centers, radii, children, fine_centers, fine_radii,
                   fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell):
    """Clearance lower bound of one pose (see :class:`~.collision.CollisionChecker`).

    ``params = [sphere_need_cap, point_need_cap, exact (0/1), point inflation, cap]``. Returns as soon as one
    sphere's bound drops below ``stop_below``: the value is then below ``stop_below`` but not the clearance
    (another sphere may be closer), which is all a validity test at ``stop_below`` needs. A non-finite pose
    has clearance ``-inf``.
    """
    for i in range(7):
        if not math.isfinite(pose[i]):
            return -math.inf  # never valid (and no cell index is computed from it)
    sphere_need = min(need, params[0])
    point_need = min(need, params[1])
    exact = params[2] > 0.5
    inflation = params[3]
    r = np.empty((3, 3))
    quaternion_to_matrix_into(pose[3], pose[4], pose[5], pose[6], r)
    px, py, pz = pose[0], pose[1], pose[2]
    result = params[4]
    # The body-to-world transform is written out at each level on purpose: a shared helper (inlined by numba or
    # by LLVM) measured 30-60 % slower on the planner suite.
    for s in range(centers.shape[0]):
        c0, c1, c2 = centers[s, 0], centers[s, 1], centers[s, 2]
        x = r[0, 0] * c0 + r[0, 1] * c1 + r[0, 2] * c2 + px
        y = r[1, 0] * c0 + r[1, 1] * c1 + r[1, 2] * c2 + py
        z = r[2, 0] * c0 + r[2, 1] * c1 + r[2, 2] * c2 + pz
        rad = radii[s]
        ub = sphere_need + rad
        d = nearest_within(x, y, z, ub, spts, cell_start, sat, origin, inv_cell)
        bound = sphere_need if d >= ub else d - rad
        if bound < point_need:
            fine_min = point_need
            for f in range(children[s], children[s + 1]):
                c0, c1, c2 = fine_centers[f, 0], fine_centers[f, 1], fine_centers[f, 2]
                x = r[0, 0] * c0 + r[0, 1] * c1 + r[0, 2] * c2 + px
                y = r[1, 0] * c0 + r[1, 1] * c1 + r[1, 2] * c2 + py
                z = r[2, 0] * c0 + r[2, 1] * c1 + r[2, 2] * c2 + pz
                rf = fine_radii[f]
                ubf = point_need + rf
                df = nearest_within(x, y, z, ubf, spts, cell_start, sat, origin, inv_cell)
                fb = point_need if df >= ubf else df - rf
                if exact and fb < point_need:
                    ubp = point_need + inflation
                    points_min = point_need
                    for q in range(fine_offsets[f], fine_offsets[f + 1]):
                        c0, c1, c2 = grouped[q, 0], grouped[q, 1], grouped[q, 2]
                        x = r[0, 0] * c0 + r[0, 1] * c1 + r[0, 2] * c2 + px
                        y = r[1, 0] * c0 + r[1, 1] * c1 + r[1, 2] * c2 + py
                        z = r[2, 0] * c0 + r[2, 1] * c1 + r[2, 2] * c2 + pz
                        dp = nearest_within(x, y, z, ubp, spts, cell_start, sat, origin, inv_cell)
                        # not (ubp − inflation) for a miss: rounding could dip below point_need
                        pb = point_need if dp >= ubp else dp - inflation
                        if pb < points_min:
                            points_min = pb
                    fb = max(fb, points_min)  # both bound the same points; the points' value is exact
                if fb < fine_min:
                    fine_min = fb
            bound = max(bound, fine_min)
        if bound < result:
            result = bound
            if result < stop_below:
                return result
    return result


@njit(cache=True, nogil=True)
def clearances(poses, need, stop_below, params, centers, radii, children, fine_centers, fine_radii, fine_offsets,
               grouped, spts, cell_start, sat, origin, inv_cell):
    """:func:`pose_clearance` for each row of ``poses (P, 7)``."""
    out = np.empty(poses.shape[0])
    for p in range(poses.shape[0]):
        out[p] = pose_clearance(poses[p], need, stop_below, params, centers, radii, children, fine_centers,
                                fine_radii, fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
    return out


@njit(cache=True, nogil=True)
def _angle(a, b):
    """Rotation angle [rad] between the quaternions of poses ``a`` and ``b``.

    The jitted twin of :func:`contact_geometry.rotations.rotation_angle` (the same formula): compiled code cannot
    call that numpy-vectorised function."""
    dot = a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]
    sign = -1.0 if dot < 0.0 else 1.0
    dm = 0.0
    dp = 0.0
    for i in range(3, 7):
        dm += (a[i] - sign * b[i]) ** 2
        dp += (a[i] + sign * b[i]) ** 2
    return 4.0 * math.atan2(math.sqrt(dm), math.sqrt(dp))


@njit(cache=True, nogil=True)
def _interpolate(a, b, u, out):
    for i in range(3):
        out[i] = a[i] + u * (b[i] - a[i])
    dot = a[3] * b[3] + a[4] * b[4] + a[5] * b[5] + a[6] * b[6]
    sign = 1.0
    if dot < 0.0:
        sign, dot = -1.0, -dot
    theta = math.acos(min(dot, 1.0))
    if theta < 1e-9:
        wa, wb = 1.0 - u, u * sign
    else:
        s = math.sin(theta)
        wa, wb = math.sin((1.0 - u) * theta) / s, math.sin(u * theta) / s * sign
    norm = 0.0
    for i in range(3, 7):
        out[i] = wa * a[i] + wb * b[i]
        norm += out[i] * out[i]
    norm = math.sqrt(norm)
    for i in range(3, 7):
        out[i] /= norm


@njit(cache=True, nogil=True)
def motion_valid(a, b, radius, threshold, first_step, max_first_split, counter, params, centers, radii, children,
                 fine_centers, fine_radii, fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell):
    """Conservative advancement along ``a → b`` (see :class:`~.motion.ClearanceMotionValidator`).

    True when both ends have clearance ≥ ``threshold`` and every sub-motion is covered by its end clearances;
    ``counter[0]`` is increased by the number of poses evaluated.
    """
    length = math.sqrt((b[0] - a[0]) ** 2 + (b[1] - a[1]) ** 2 + (b[2] - a[2]) ** 2) + radius * _angle(a, b)
    need = max(threshold, 0.5 * length)
    ca = pose_clearance(a, need, threshold, params, centers, radii, children, fine_centers, fine_radii,
                        fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
    counter[0] += 1
    if ca < threshold:
        return False
    cb = pose_clearance(b, need, threshold, params, centers, radii, children, fine_centers, fine_radii,
                        fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
    counter[0] += 1
    if cb < threshold:
        return False
    if ca + cb >= length:
        return True
    # A first even split (its samples settle most motions), then depth-first bisection of what is not covered.
    n = min(max_first_split, max(2, math.ceil(length / first_step)))
    u0 = np.empty(_STACK)
    u1 = np.empty(_STACK)
    v0 = np.empty(_STACK)
    v1 = np.empty(_STACK)
    pose = np.empty(7)
    top = 0
    prev_u, prev_c = 0.0, ca
    split_need = max(threshold, 0.5 * length / n)
    for i in range(1, n + 1):
        u = i / n
        if i == n:
            c = cb
        else:
            _interpolate(a, b, u, pose)
            c = pose_clearance(pose, split_need, threshold, params, centers, radii, children, fine_centers,
                               fine_radii, fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
            counter[0] += 1
            if c < threshold:
                return False
        if prev_c + c < length * (u - prev_u):
            u0[top], u1[top], v0[top], v1[top] = prev_u, u, prev_c, c
            top += 1
        prev_u, prev_c = u, c
    while top > 0:
        top -= 1
        lo, hi, c_lo, c_hi = u0[top], u1[top], v0[top], v1[top]
        mid = 0.5 * (lo + hi)
        half = 0.5 * length * (hi - lo)
        _interpolate(a, b, mid, pose)
        c = pose_clearance(pose, max(threshold, 0.5 * half), threshold, params, centers, radii, children,
                           fine_centers, fine_radii, fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
        counter[0] += 1
        if c < threshold:
            return False
        if c_lo + c < half:
            if top >= _STACK:
                return False  # unreachable: each level adds one interval and a level halves the length
            u0[top], u1[top], v0[top], v1[top] = lo, mid, c_lo, c
            top += 1
        if c + c_hi < half:
            if top >= _STACK:
                return False
            u0[top], u1[top], v0[top], v1[top] = mid, hi, c, c_hi
            top += 1
    return True


@njit(cache=True, nogil=True)
def path_first_invalid(poses, radius, threshold, first_step, max_first_split, counter, params, centers, radii,
                       children, fine_centers, fine_radii, fine_offsets, grouped, spts, cell_start, sat, origin,
                       inv_cell):
    """Index of the first pose of ``poses (P, 7)`` that is invalid or whose incoming motion is, else -1."""
    if poses.shape[0] == 0:
        return -1
    c = pose_clearance(poses[0], threshold, threshold, params, centers, radii, children, fine_centers, fine_radii,
                       fine_offsets, grouped, spts, cell_start, sat, origin, inv_cell)
    counter[0] += 1
    if c < threshold:
        return 0
    for i in range(1, poses.shape[0]):
        if not motion_valid(poses[i - 1], poses[i], radius, threshold, first_step, max_first_split, counter, params,
                            centers, radii, children, fine_centers, fine_radii, fine_offsets, grouped, spts,
                            cell_start, sat, origin, inv_cell):
            return i
    return -1


@njit(cache=True, nogil=True)
def pose_on_geodesic(start, goal, u, x, y, z):
    """The pose at position ``(x, y, z)`` whose orientation is the fraction ``u`` of the ``start → goal`` rotation."""
    out = np.empty(7)
    _interpolate(start, goal, min(max(u, 0.0), 1.0), out)
    out[0], out[1], out[2] = x, y, z
    return out


def warm_up() -> None:
    """Compile (or load from numba's on-disk cache) every kernel, on a toy scene: the first request must not pay
    for compilation (seconds) out of its planning budget."""
    pts = np.array([[0.0, 0.0, 0.0], [0.05, 0.0, 0.0]])
    index = build_cell_index(pts, np.full(3, -0.1), 10.0, np.array([2, 2, 2], np.int64))
    spts, cell_start, sat = index
    origin, inv_cell = np.full(3, -0.1), 10.0
    nearest_many(pts, 0.1, spts, cell_start, sat, origin, inv_cell)
    params = np.array([0.02, 0.003, 1.0, 0.005, 0.03])
    body = (np.zeros((1, 3)), np.array([0.01]), np.array([0, 1], np.int64), np.zeros((1, 3)), np.array([0.01]),
            np.array([0, 1], np.int64), np.zeros((1, 3)))
    a = np.array([0.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    b = np.array([0.02, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0])
    scene = (spts, cell_start, sat, origin, inv_cell)
    clearances(np.stack([a, b]), 0.01, -math.inf, params, *body, *scene)
    counter = np.zeros(1, np.int64)
    motion_valid(a, b, 0.01, 0.001, 0.02, 32, counter, params, *body, *scene)
    path_first_invalid(np.stack([a, b]), 0.01, 0.001, 0.02, 32, counter, params, *body, *scene)
    pose_on_geodesic(a, b, 0.5, 0.0, 0.0, 0.0)

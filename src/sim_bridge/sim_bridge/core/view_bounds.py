"""Where the geometry of a pybullet world is, seen from a camera: how near the nearest surface in view can be.

:func:`scene_boxes` gives world-frame boxes holding everything a client draws (collision and visual
shapes), :func:`nearest_depth` the smallest optical depth any of them reaches inside a camera's view.
The OpenGL camera path (:mod:`sim_bridge.core.camera`) puts its near clip plane there, which sets
the precision of its depth buffer.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from contact_common.conversions import Intrinsics
from contact_geometry.rotations import pose_matrix, quaternion_to_matrix


def frustum_planes(intrinsics: Intrinsics, margin_px: float = 1.0) -> np.ndarray:
    """The four side planes of the camera's view, (4, 3) normals ``n`` in the optical frame: ``n . p >= 0`` inside."""
    w, h = intrinsics.width, intrinsics.height
    x0, x1 = ((-0.5 - margin_px - intrinsics.cx) / intrinsics.fx, (w - 0.5 + margin_px - intrinsics.cx) / intrinsics.fx)
    y0, y1 = ((-0.5 - margin_px - intrinsics.cy) / intrinsics.fy, (h - 0.5 + margin_px - intrinsics.cy) / intrinsics.fy)
    return np.array([[1.0, 0.0, -x0], [-1.0, 0.0, x1], [0.0, 1.0, -y0], [0.0, -1.0, y1]])


_SOLVERS: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}


def _vertex_solvers(normals: np.ndarray):
    """For every triple of the constraint normals that meet in a point: (triples, inverses); cached."""
    from itertools import combinations

    key = normals.tobytes()
    if key not in _SOLVERS:
        if len(_SOLVERS) > 64:
            _SOLVERS.clear()
        triples = np.array(list(combinations(range(len(normals)), 3)))
        A = normals[triples]
        ok = np.abs(np.linalg.det(A)) > 1e-9
        _SOLVERS[key] = triples[ok], np.linalg.inv(A[ok])
    return _SOLVERS[key]


def nearest_depth(
    lo: np.ndarray, hi: np.ndarray, T_world_optical: np.ndarray, intrinsics: Intrinsics, near: float, far: float
) -> float:
    """Smallest depth (optical z) of any point of the world-frame boxes ``lo``..``hi`` (N, 3) inside the view.

    The view is the frustum between ``near`` and ``far``; the result is ``far`` when no box reaches
    into it.  Exact for boxes: the minimum of a linear function over the convex polytope
    box ∩ frustum is at one of its vertices, each the meeting point of three of its 12 planes.
    """
    lo, hi = (np.clip(np.atleast_2d(np.asarray(v, dtype=np.float64)), -1e6, 1e6) for v in (lo, hi))  # inf: unbounded
    if not len(lo):
        return far
    T = np.asarray(T_world_optical, dtype=np.float64)
    R, eye = T[:3, :3], T[:3, 3]
    # Constraints n . p >= b on optical-frame points p: box (world x = R p + eye), frustum sides, near, far.
    normals = np.vstack([R, -R, frustum_planes(intrinsics), [[0.0, 0.0, 1.0], [0.0, 0.0, -1.0]]])
    b = np.zeros((len(lo), len(normals)))
    b[:, 0:3], b[:, 3:6] = lo - eye, -(hi - eye)
    b[:, 10], b[:, 11] = near, -far
    triples, inverses = _vertex_solvers(normals)
    vertices = np.einsum("tij,ntj->nti", inverses, b[:, triples])  # (boxes, triples, 3)
    inside = np.all(vertices @ normals.T >= b[:, None, :] - 1e-7, axis=2)
    depth = np.where(inside, vertices[..., 2], np.inf)
    return float(min(depth.min(), far))


def scene_boxes(
    client: int, soft: Iterable[int] = (), shapes_client: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame boxes (lo, hi) that hold everything a pybullet client draws.

    Per link: the collision shapes' box, and the box of its visual shapes (primitive sizes; meshes
    measured from their files, :func:`mesh_bounds`) placed at the link.  A visual frame in pybullet
    hangs off the link frame or off the inertial frame depending on how the body was made, so the
    shapes are placed at both and the box holds the two.  A plane or an unreadable mesh gives an
    unbounded box.  ``soft``: soft bodies, whose collision box holds their deformed mesh.  ``shapes_client``: a
    client with the same bodies whose ``getVisualShapeData`` to read instead (pybullet's EGL plugin answers it
    with garbage for some links, e.g. most of MOVO's meshes, which would leave their boxes unbounded).
    """
    import pybullet as p

    soft = set(soft)
    lo, hi = [], []
    for i in range(p.getNumBodies(physicsClientId=client)):
        body = p.getBodyUniqueId(i, physicsClientId=client)
        n = p.getNumJoints(body, physicsClientId=client)
        for link in range(-1, n):
            a, b = p.getAABB(body, link, physicsClientId=client)
            lo.append(a)
            hi.append(b)
        if body in soft:
            continue
        visuals = _link_visuals(client if shapes_client is None else shapes_client, body)
        if not visuals:
            continue
        links = [link for link in visuals if link >= 0]
        frames = {}  # link → rotations (2, 3, 3) and origins (2, 3, 1) of its link and inertial frames
        if links:
            states = p.getLinkStates(body, links, physicsClientId=client)
            quats = np.array([q for st in states for q in (st[5], st[1])], dtype=np.float64).reshape(-1, 4)
            R = quaternion_to_matrix(quats, normalize=False).reshape(len(links), 2, 3, 3)
            t = np.array([x for st in states for x in (st[4], st[0])], dtype=np.float64).reshape(len(links), 2, 3, 1)
            frames = {link: (R[k], t[k]) for k, link in enumerate(links)}
        if -1 in visuals:  # the base pose is its inertial frame's
            position, orientation = p.getBasePositionAndOrientation(body, physicsClientId=client)
            inertial = visuals[-1][1]
            R_in = quaternion_to_matrix(np.asarray(orientation, dtype=np.float64), normalize=False)
            R_link = R_in @ inertial[:3, :3].T
            t_link = np.asarray(position) - R_link @ inertial[:3, 3]
            frames[-1] = (np.stack([R_link, R_in]), np.stack([t_link, position]).reshape(2, 3, 1))
        for link, (corners, _) in visuals.items():
            if corners is None:
                lo.append((-np.inf,) * 3)
                hi.append((np.inf,) * 3)
                continue
            R, t = frames[link]
            world = R @ corners + t  # (2, 3, 8k)
            lo.append(world.min(axis=(0, 2)))
            hi.append(world.max(axis=(0, 2)))
    if not lo:
        return np.zeros((0, 3)), np.zeros((0, 3))
    return np.array(lo, dtype=np.float64), np.array(hi, dtype=np.float64)


_VISUALS: dict[tuple, dict[int, tuple[np.ndarray | None, np.ndarray]]] = {}


def _link_visuals(client: int, body: int) -> dict[int, tuple[np.ndarray | None, np.ndarray]]:
    """link → (corners (3, 8k) of its visual shapes' boxes in the shapes' parent frame or None if
    unbounded, the link's inertial frame in its link frame); cached by the body's visual shape data."""
    import pybullet as p

    shapes = p.getVisualShapeData(body, physicsClientId=client)
    key = (client, body, shapes)
    if key not in _VISUALS:
        if len(_VISUALS) > 4096:
            _VISUALS.clear()
        corners: dict[int, list[np.ndarray] | None] = {}
        for shape in shapes:
            link, local = shape[1], _shape_bounds(shape[2], shape[3], shape[4])
            if not np.all(np.isfinite(local)) or corners.get(link, []) is None:
                corners[link] = None
                continue
            box = np.array(np.meshgrid(*local.T, indexing="ij")).reshape(3, -1)
            T = pose_matrix(shape[5], shape[6])
            corners.setdefault(link, []).append(T[:3, :3] @ box + T[:3, 3:])
        _VISUALS[key] = {
            link: (
                None if c is None else np.hstack(c),
                pose_matrix(*p.getDynamicsInfo(body, link, physicsClientId=client)[3:5]),
            )
            for link, c in corners.items()
        }
    return _VISUALS[key]


def _shape_bounds(kind: int, dims, path: bytes) -> np.ndarray:
    """(2, 3) box [lo, hi] of a visual shape in its own frame (pybullet's getVisualShapeData fields)."""
    import pybullet as p

    if kind == p.GEOM_BOX:
        half = 0.5 * np.asarray(dims[:3], dtype=np.float64)
    elif kind == p.GEOM_SPHERE:
        half = np.full(3, float(dims[0]))
    elif kind in (p.GEOM_CYLINDER, p.GEOM_CAPSULE):
        length, radius = float(dims[0]), float(dims[1])
        half = np.array([radius, radius, 0.5 * length + (radius if kind == p.GEOM_CAPSULE else 0.0)])
    elif kind == p.GEOM_MESH:
        scale = np.asarray(dims[:3], dtype=np.float64)
        bounds = mesh_bounds(path.decode(errors="replace")) * scale
        return np.sort(bounds, axis=0)  # a negative scale swaps the sides
    else:
        return np.full((2, 3), np.inf)
    return np.array([-half, half])


_MESH_BOUNDS: dict[str, np.ndarray] = {}


def mesh_bounds(path: str) -> np.ndarray:
    """(2, 3) box [lo, hi] of a mesh file's vertices (OBJ, binary or ASCII STL); infinite when unreadable."""
    if path not in _MESH_BOUNDS:
        points = _mesh_vertices(path)
        if points is None or not len(points) or not np.all(np.isfinite(points)):
            _MESH_BOUNDS[path] = np.array([[-np.inf] * 3, [np.inf] * 3])
        else:
            _MESH_BOUNDS[path] = np.array([points.min(axis=0), points.max(axis=0)])
    return _MESH_BOUNDS[path]


def _mesh_vertices(path: str) -> np.ndarray | None:
    try:
        with open(path, "rb") as f:
            data = f.read()
        if path.lower().endswith(".obj"):
            rows = [line.split()[1:4] for line in data.decode(errors="replace").splitlines() if line.startswith("v ")]
            return np.array(rows, dtype=np.float64)
        if path.lower().endswith(".stl"):
            count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else -1
            if (
                count >= 0 and len(data) == 84 + 50 * count
            ):  # binary: 50 bytes a triangle, its 3 vertices after the normal
                records = np.frombuffer(data, dtype=np.uint8, offset=84).reshape(count, 50)
                return records[:, 12:48].copy().view("<f4").reshape(-1, 3).astype(np.float64)
            lines = data.decode(errors="replace").splitlines()
            return np.array([ln.split()[1:4] for ln in lines if ln.strip().startswith("vertex")], dtype=np.float64)
    except (OSError, ValueError):
        return None
    return None

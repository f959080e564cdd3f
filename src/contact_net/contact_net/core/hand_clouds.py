"""Hand clouds: the network's view of a hand (points + outward normals on its visual meshes at the open pose),
made with this package's sensor model (:mod:`contact_net.core.surface`) from the shared hand models of
:mod:`contact_description.hands`. Frames: the hand's URDF root frame; metres.
"""

from __future__ import annotations

import hashlib
import io
import json
import os

import numpy as np

from contact_description.hands import HAND_NAMES, HAND_SPECS, Hand, hand_urdf_xml, hands_cache, load_hand
from contact_geometry.io import atomic_write
from contact_geometry.sampling import farthest_point_indices
from contact_net.core import surface

CLOUD_POINTS = 2048
CLOUD_VERSION = 3  # bump when the sampling of hand clouds changes (invalidates the .npy caches)


def hand_cloud(name: str, n_points: int = CLOUD_POINTS, folder: str | os.PathLike | None = None) -> np.ndarray:
    """(n_points, 6) float32: xyz (m) + outward unit normals on the hand's visual meshes at its open pose, in
    the URDF root frame: what 14 virtual cameras around the hand see, farthest-point sampled
    (:func:`_sample_hand_cloud`).

    Deterministic; cached as .npy under ``cache_dir()/hands`` keyed by a hash of the URDF, the open pose and
    the sampler version (so the cache is always derivable from the URDF).
    """
    spec = HAND_SPECS.get(name)
    if spec is None:
        raise KeyError(f"unknown hand {name!r}; hands: {', '.join(HAND_NAMES)}")
    xml = hand_urdf_xml(name)
    key_text = json.dumps({"urdf": xml, "spec": repr(spec), "n": n_points, "version": CLOUD_VERSION}, sort_keys=True)
    path = hands_cache(folder) / f"{name}-cloud-{hashlib.sha256(key_text.encode()).hexdigest()[:16]}.npy"
    if path.is_file():
        return np.load(path)
    cloud = _sample_hand_cloud(load_hand(name), n_points)
    buf = io.BytesIO()
    np.save(buf, cloud)
    atomic_write(path, buf.getvalue())
    return cloud


def _sample_hand_cloud(hand: Hand, n_points: int) -> np.ndarray:
    """The sensor model of :mod:`contact_net.core.surface` applied to the hand: rays from 14 virtual cameras
    around it, first hits, normals turned towards the camera that saw them, farthest-point sampled.

    Turning normals towards the viewer makes them outward whatever the meshes' winding: the LEAP visual meshes
    are open, multi-part Onshape exports whose face winding points inwards on about a third of the surface.
    """
    import trimesh

    mesh = trimesh.util.concatenate(hand.surface_meshes(hand.open_pose, skip=hand.spec.cloud_skip_links))
    scene = surface.MeshScene(mesh)
    lo, hi = mesh.bounds
    config = surface.SensorConfig(n_cameras=14, rays_per_camera=16384, radius_range=(1.0, 1.0))
    origins, dirs = surface.camera_rays((lo + hi) / 2, float(np.linalg.norm(hi - lo) / 2),
                                        np.random.default_rng(0), config)
    tri, t_hit = scene.cast(origins, dirs)
    hit = tri >= 0
    pts = origins[hit] + dirs[hit] * t_hit[hit, None]
    normals = scene.face_normals[tri[hit]]
    normals[np.einsum("ij,ij->i", normals, dirs[hit]) > 0] *= -1.0
    pts, keep = np.unique(np.round(pts, 7), axis=0, return_index=True)
    normals = normals[keep]
    if len(pts) > 8 * n_points:
        sub = np.sort(np.random.default_rng(1).choice(len(pts), 8 * n_points, replace=False))
        pts, normals = pts[sub], normals[sub]
    # In the cloud's own order (as the shipped checkpoint was trained), not in the order of picking.
    idx = np.sort(farthest_point_indices(pts, n_points, start=0))
    return np.concatenate([pts[idx], normals[idx]], axis=1).astype(np.float32)

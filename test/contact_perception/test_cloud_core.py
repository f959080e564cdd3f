"""The ROS-free cloud core: frame checks, flying pixels, outliers, sampling, normals, object frame, mask → cloud."""

from __future__ import annotations

import numpy as np
import pytest

from contact_common.conversions import Intrinsics
from contact_common.errors import ContactError, error_code
from contact_perception.core.cloud import (
    CloudParams,
    Region,
    RgbdFrame,
    check_frame,
    depth_edges,
    erode_at_depth_edges,
    farthest_point_sample,
    grid_normals,
    grid_outlier_mask,
    mask_to_cloud,
    object_frame,
)

W, H = 160, 120
INTR = Intrinsics.from_fov(W, H, np.deg2rad(50.0), frame_id="cam")


def rays() -> tuple[np.ndarray, np.ndarray]:
    u = (np.arange(W) - INTR.cx) / INTR.fx
    v = (np.arange(H) - INTR.cy) / INTR.fy
    return np.meshgrid(u, v)


def look_down(height: float = 1.0, tilt_deg: float = 30.0) -> np.ndarray:
    """T_base_camera of a camera ``height`` above the base's xy plane, looking down ``tilt_deg`` from vertical
    towards +x (optical z forward, x right, y down)."""
    t = np.deg2rad(tilt_deg)
    z = np.array([np.sin(t), 0.0, -np.cos(t)])  # optical axis
    x = np.array([0.0, -1.0, 0.0])
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = (0.0, 0.0, height)
    return T


def render_box(T: np.ndarray, centre=(0.6, 0.0), size=(0.10, 0.06, 0.08)) -> tuple[np.ndarray, np.ndarray]:
    """Ray-cast depth (H, W) of a table at z = 0 with an axis-aligned box standing on it; and the box's mask."""
    uu, vv = rays()
    dirs = np.stack([uu, vv, np.ones_like(uu)], axis=2)  # camera frame, z = 1
    d_base = dirs @ T[:3, :3].T
    o = T[:3, 3]
    depth = np.full((H, W), np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_table = -o[2] / d_base[..., 2]
    depth[t_table > 0] = t_table[t_table > 0]
    lo = np.array([centre[0] - size[0] / 2, centre[1] - size[1] / 2, 0.0])
    hi = np.array([centre[0] + size[0] / 2, centre[1] + size[1] / 2, size[2]])
    with np.errstate(divide="ignore", invalid="ignore"):
        t0 = (lo - o) / d_base
        t1 = (hi - o) / d_base
    tmin = np.nanmax(np.minimum(t0, t1), axis=2)
    tmax = np.nanmin(np.maximum(t0, t1), axis=2)
    hit = (tmax >= tmin) & (tmin > 0)
    depth[hit] = np.minimum(depth[hit], tmin[hit])
    return depth.astype(np.float32), hit


def make_frame(depth: np.ndarray, T: np.ndarray | None = None, rgb: np.ndarray | None = None) -> RgbdFrame:
    rgb = np.full((H, W, 3), 128, np.uint8) if rgb is None else rgb
    return RgbdFrame(rgb, depth, INTR, np.eye(4) if T is None else T)


# ----------------------------------------------------------------------------------------------- frame checks


def test_check_frame_names_what_is_wrong():
    depth = np.ones((H, W), np.float32)
    rgb = np.zeros((H, W, 3), np.uint8)
    check_frame(rgb, depth, INTR)
    cases = [
        ((np.zeros((H // 2, W // 2, 3), np.uint8), depth, INTR, None), "colour is 80x60 but depth is 160x120"),
        ((rgb, depth, None, None), "no camera info"),
        ((rgb, np.full((H, W), np.nan, np.float32), INTR, None), "depth has no valid pixel"),
        ((rgb, depth, Intrinsics.from_fov(W * 2, H * 2, 1.0), None), "camera info describes 320x240"),
        ((rgb, depth, INTR, np.zeros((10, 10), np.int32)), "segmentation is 10x10"),
    ]
    for args, text in cases:
        with pytest.raises(ContactError) as err:
            check_frame(*args)
        assert err.value.code == error_code("SENSOR_DATA_INVALID")
        assert text in err.value.message


# ----------------------------------------------------------------------------------------------- flying pixels


def test_flying_pixels_are_dropped_and_true_silhouettes_and_thin_parts_kept():
    depth = np.full((40, 40), 2.0, np.float32)
    mask = np.zeros((40, 40), bool)
    depth[10:30, 10:30] = 1.0
    mask[10:30, 10:30] = True
    # Flying pixels: on the mask's border, half-way between the object and the background.
    flying = [(10, 15), (29, 20), (18, 10)]
    for r, c in flying:
        depth[r, c] = 1.5
    # A one-pixel-thin part (a handle) in front of the background.
    depth[5, 5:30] = 1.0
    mask[5, 5:30] = True
    edges = depth_edges(depth, 0.02)
    kept = erode_at_depth_edges(mask, depth, edges, 1, 0.02)
    for r, c in flying:
        assert mask[r, c] and not kept[r, c]
    assert kept[10, 20] and kept[29, 15] and kept[20, 29]  # true silhouette pixels stay
    assert kept[5, 8:27].all()  # the thin part stays
    assert (kept[11:29, 11:29] == mask[11:29, 11:29]).all()  # the interior is never touched


def test_grid_outlier_removal_drops_isolated_spikes():
    rng = np.random.default_rng(0)
    uu, vv = rays()
    z = 1.0 + 0.001 * rng.standard_normal((H, W))
    spikes = [(20, 30), (60, 80), (100, 140)]
    for r, c in spikes:
        z[r, c] = 0.7
    pts = np.stack([uu * z, vv * z, z], axis=2).astype(np.float32)
    valid = np.ones((H, W), bool)
    inliers = grid_outlier_mask(pts, valid, INTR.fx, 2.5)
    for r, c in spikes:
        assert not inliers[r, c]
    assert inliers.mean() > 0.95


# ----------------------------------------------------------------------------------------------- sampling


def test_farthest_point_sampling_gives_exactly_num_points_and_spreads_them():
    rng = np.random.default_rng(1)
    pts = np.concatenate([rng.normal(0.0, 0.01, (3000, 3)), rng.normal(1.0, 0.01, (30, 3))])
    idx = farthest_point_sample(pts, 256, rng)
    assert idx.shape == (256,) and len(set(idx.tolist())) == 256
    assert (idx >= 3000).sum() >= 5  # the small far cluster is covered; a random draw would mostly miss it
    few = farthest_point_sample(pts[:100], 2048, rng)
    assert few.shape == (2048,) and set(few.tolist()) == set(range(100))  # all of them, then resampled
    with pytest.raises(ValueError):
        farthest_point_sample(pts[:0], 10, rng)


# ----------------------------------------------------------------------------------------------- normals


def test_normals_of_a_plane_and_a_sphere_face_the_camera():
    uu, vv = rays()
    # A plane tilted about x: z = 1 + 0.5 y.
    z = 1.0 / (1.0 - 0.5 * vv)
    pts = np.stack([uu * z, vv * z, z], axis=2).astype(np.float32)
    valid = np.ones((H, W), bool)
    rows, cols = np.array([10, 60, 110]), np.array([10, 80, 150])
    n = grid_normals(pts, valid, rows, cols, 3)
    expected = np.array([0.0, 0.5, -1.0]) / np.linalg.norm([0.0, 0.5, -1.0])  # towards the camera
    assert np.allclose(n, expected, atol=1e-3)
    # A sphere of radius 0.2 at 1 m: normals radial, outward (towards the camera on the visible side).
    centre = np.array([0.0, 0.0, 1.0])
    d = np.stack([uu, vv, np.ones_like(uu)], axis=2)
    d /= np.linalg.norm(d, axis=2, keepdims=True)
    b = d @ centre
    disc = b**2 - (centre @ centre - 0.2**2)
    hit = disc > 0
    t = np.where(hit, b - np.sqrt(np.maximum(disc, 0)), np.nan)
    pts = (d * t[..., None]).astype(np.float32)
    rows, cols = np.nonzero(hit)
    sel = np.linspace(0, len(rows) - 1, 50).astype(int)
    n = grid_normals(pts, hit, rows[sel], cols[sel], 2)
    radial = pts[rows[sel], cols[sel]] - centre
    radial /= np.linalg.norm(radial, axis=1, keepdims=True)
    inner = np.linalg.norm(np.stack([uu, vv], 2)[rows[sel], cols[sel]], axis=1) < 0.15  # away from the limb
    assert np.all((n * radial).sum(axis=1)[inner] > 0.98)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-5)


# ----------------------------------------------------------------------------------------------- object frame


def test_object_frame_is_centroid_plus_gravity_aligned_principal_axes():
    rng = np.random.default_rng(2)
    yaw = np.deg2rad(30.0)
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    local = rng.uniform(-0.5, 0.5, (5000, 3)) * np.array([0.3, 0.1, 0.05])
    pts = local @ R.T + np.array([1.0, 2.0, 0.5])
    centroid, rot, size, box_center = object_frame(pts, np.array([0.0, 0.0, 1.0]), toward=np.zeros(3))
    assert np.allclose(centroid, pts.mean(axis=0))
    assert np.allclose(rot.T @ rot, np.eye(3), atol=1e-9) and np.linalg.det(rot) > 0
    assert np.allclose(rot[:, 2], (0, 0, 1))
    assert abs(abs(rot[:, 0] @ R[:, 0]) - 1.0) < 1e-3  # x along the long side
    assert rot[:, 0] @ (centroid - 0.0) > 0  # x points away from the camera
    assert np.allclose(size, (0.3, 0.1, 0.05), atol=0.005)
    assert np.allclose(box_center, (1.0, 2.0, 0.5), atol=0.005)
    # Without an up axis: plain PCA, z the least-variance axis.
    _, rot3, _, _ = object_frame(pts, None)
    assert abs(abs(rot3[:, 2] @ (0, 0, 1)) - 1.0) < 1e-3


# ----------------------------------------------------------------------------------------------- mask → cloud


def test_mask_to_cloud_of_a_box_on_a_table():
    T = look_down(1.0, 35.0)
    depth, mask = render_box(T)
    frame = make_frame(depth, T)
    cloud, why = mask_to_cloud(frame, mask, CloudParams(num_points=512))
    assert cloud is not None, why
    assert cloud.points.shape == (512, 3) and cloud.normals.shape == (512, 3)
    assert cloud.points.dtype == np.float32
    # In the base frame: on the box (x in 0.55..0.65, |y| <= 0.03, z in 0..0.08).
    p = cloud.points
    assert np.all((p[:, 0] > 0.549) & (p[:, 0] < 0.651) & (np.abs(p[:, 1]) < 0.031) & (p[:, 2] < 0.081))
    # The centroid is that of the visible surface.
    rows, cols = np.nonzero(mask)
    uu, vv = rays()
    z = depth[rows, cols]
    visible = np.stack([uu[rows, cols] * z, vv[rows, cols] * z, z], 1) @ T[:3, :3].T + T[:3, 3]
    assert np.linalg.norm(cloud.centroid - visible.mean(axis=0)) < 0.003
    # Normals: unit, facing the camera (outward on a convex object seen from outside).
    assert np.allclose(np.linalg.norm(cloud.normals, axis=1), 1.0, atol=1e-4)
    to_cam = T[:3, 3] - p
    assert np.mean((cloud.normals * to_cam).sum(axis=1) > 0) > 0.99
    # The top face's normals point up.
    top = p[:, 2] > 0.079
    assert top.sum() > 20 and np.median(cloud.normals[top, 2]) > 0.99
    # The box: gravity-aligned, the size of the box (its bottom found on the table).
    assert np.allclose(np.sort(cloud.size[:2]), (0.06, 0.10), atol=0.006)
    assert abs(cloud.size[2] - 0.08) < 0.004
    assert np.allclose(cloud.rotation[:, 2], (0, 0, 1))
    assert np.allclose(cloud.pose[:3, 3], cloud.centroid)


def test_mask_to_cloud_reports_what_cannot_be_measured():
    T = look_down()
    depth, mask = render_box(T)
    frame = make_frame(depth, T)
    cloud, why = mask_to_cloud(frame, np.zeros_like(mask))
    assert cloud is None and "empty" in why
    no_depth = depth.copy()
    no_depth[mask] = np.nan
    cloud, why = mask_to_cloud(make_frame(no_depth, T), mask)
    assert cloud is None and "valid points" in why
    # A Region works like a mask.
    cloud, _ = mask_to_cloud(frame, Region.from_mask(mask))
    assert cloud is not None and cloud.points.shape == (2048, 3)
    assert cloud.num_pixels == mask.sum() and 0 < cloud.num_valid <= mask.sum()


# ----------------------------------------------------------------------------------------------- completion


def test_symmetric_completion_adds_the_hidden_back_of_a_box():
    from contact_perception.core.completion import seen_through

    T = look_down(0.5, 45.0)  # looking towards +x: the box's -x face and top are seen, its +x face is hidden
    depth, mask = render_box(T)
    frame = make_frame(depth, T)
    seen, _ = mask_to_cloud(frame, mask, CloudParams(num_points=128))
    done, why = mask_to_cloud(frame, mask, CloudParams(num_points=128, completion="symmetric"))
    assert done is not None, why
    assert seen.num_valid > 200  # more visible points than samples: the completed cloud is sampled back
    assert seen.num_completed == 0 and 30 < done.num_completed < 100
    assert done.points.shape == (128, 3)
    back = lambda c: (c.points[:, 0] > 0.645) & (c.normals[:, 0] > 0.9)  # noqa: E731 - on the +x face, facing +x
    assert back(seen).sum() == 0 and back(done).sum() > 10
    # Every completed point lies on the box (its turned copy of the front and top) ...
    p = done.points
    assert np.all((p[:, 0] > 0.546) & (p[:, 0] < 0.654) & (np.abs(p[:, 1]) < 0.034) & (p[:, 2] < 0.083))
    # ... with an outward normal, and none of them where the camera sees through.
    centre = np.array([0.6, 0.0, 0.04])
    assert np.mean(((p - centre) * done.normals).sum(axis=1) > 0) > 0.97
    assert not seen_through(p.astype(np.float64), depth, INTR, T, 0.01).any()
    # The box and the pose are those of the visible cloud (its top spans the whole footprint).
    assert np.allclose(done.size, seen.size, atol=0.004) and np.allclose(done.centroid, seen.centroid)


def test_seen_through_is_what_lies_in_front_of_the_measured_depth():
    from contact_perception.core.completion import seen_through

    T = np.eye(4)  # camera = base frame, looking along +z at a wall 1 m away
    depth = np.ones((H, W), np.float32)
    depth[:, : W // 4] = np.nan  # no return on the left quarter
    centre_ray = np.array([0.0, 0.0, 1.0])
    left_ray = np.array([(0 - INTR.cx) / INTR.fx, 0.0, 1.0])
    points = np.stack([0.5 * centre_ray,   # in front of the wall: the camera sees through it
                       0.995 * centre_ray,  # within the margin
                       1.5 * centre_ray,   # behind the wall: hidden
                       0.5 * left_ray,     # on a pixel without depth: unknown
                       (5.0, 0.0, 1.0),    # out of the image
                       (0.0, 0.0, -1.0)])  # behind the camera
    assert seen_through(points, depth, INTR, T, 0.01).tolist() == [True, False, False, False, False, False]


def test_completion_is_checked():
    with pytest.raises(ValueError, match="completion must be one of"):
        CloudParams(completion="mirror_everything")
    with pytest.raises(ValueError, match="needs an up_axis"):
        CloudParams(completion="symmetric", up_axis=None)

"""RGB-D frames, bags and ground truth rendered from the simulator core, for the tests and the benches.

Not used by the nodes (and not imported by them): it needs ``sim_bridge`` and pybullet, which a real cell does
not.  What it writes is exactly what ``sim_node`` publishes — the RealSense topic layout with 16UC1 depth,
``camera/segmentation`` (32SC1), the latched ``sim/segmentation_table`` and the latched ``/tf_static``
(``world`` → ``base_link`` → ``camera_color_optical_frame``) — so replaying such a bag is replaying the sim.

Ground truth (:func:`object_truth`): the *visible surface* of an object is the back-projection of its pixels in
the simulator's segmentation with noise-free depth, one point per pixel, and its centroid the mean of those
points; the *true box* is the gravity-aligned box of the whole object (z up, the smallest footprint rectangle),
measured on points rendered from 26 directions around the object with everything else moved away.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from contact_common.conversions import Intrinsics

OPTICAL_FRAME = "camera_color_optical_frame"
TOPICS = {
    "color": "/camera/color/image_raw",
    "depth": "/camera/aligned_depth_to_color/image_raw",
    "info": "/camera/color/camera_info",
    "segmentation": "/camera/segmentation",
    "table": "/sim/segmentation_table",
    "tf_static": "/tf_static",
}

# Views of the benches and tests: every object of the scene in sight, the robot not in front of them.
VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float], float]] = {
    "kitchen": ((-1.3, 0.75, 1.65), (0.05, -0.15, 0.8), 58.0),
    "tabletop": ((0.9, 0.0, 1.35), (0.0, 0.0, 0.75), 55.0),
}
SUPPORTS = ("floor", "table")  # scene objects that are the scene's supports, not objects to perceive


@dataclass
class SimFrame:
    rgb: np.ndarray
    depth_m: np.ndarray  # with the requested noise; NaN = no return
    depth_clean_m: np.ndarray
    segmentation: np.ndarray  # int32
    stamp_ns: int


class SimCamera:
    """A simulated world and one camera in it (the world's robot base frame = ``base_link``)."""

    def __init__(
        self,
        scene: str,
        seed: int = 0,
        width: int = 640,
        height: int = 480,
        view: tuple[Sequence[float], Sequence[float], float] | None = None,
        robot: str = "flexiv_leap",
    ) -> None:
        from sim_bridge.core.camera import PybulletCamera, look_at
        from sim_bridge.core.world import SimWorld, WorldSpec

        self.world = SimWorld(WorldSpec(robot=robot, scene=scene, seed=seed))
        eye, target, fov = view or VIEWS.get(str(scene), ((-1.5, 0.0, 1.6), (0.0, 0.0, 0.75), 58.0))
        base = Intrinsics.from_fov(width, height, np.deg2rad(fov))
        self.intrinsics = Intrinsics(
            base.width, base.height, base.k, base.d, base.distortion_model, base.r, base.p, frame_id=OPTICAL_FRAME
        )
        self.T_world_optical = look_at(eye, target)
        self.T_world_base = np.array(self.world.T_world_base, dtype=np.float64)
        self.T_base_optical = np.linalg.inv(self.T_world_base) @ self.T_world_optical
        self.camera = PybulletCamera(self.intrinsics, near=0.05, far=6.0)
        self.table = self.world.segmentation_table()

    def close(self) -> None:
        self.world.close()

    def __enter__(self) -> SimCamera:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()

    def render(self, noise_std_m: float = 0.0, rng: np.random.Generator | None = None, stamp_ns: int = 0) -> SimFrame:
        """One frame; noise as ``sim_node``'s ``depth_noise_std_m`` (Gaussian, std grows with depth squared)."""
        frame = self.camera.render(self.world.client, self.T_world_optical)
        clean = frame.depth_m
        depth = clean.copy()
        if noise_std_m > 0:
            rng = rng or np.random.default_rng(0)
            depth += rng.standard_normal(depth.shape).astype(np.float32) * noise_std_m * depth * depth
        return SimFrame(frame.rgb, depth, clean, frame.segmentation.astype(np.int32), stamp_ns)

    def scene_objects(self) -> list[str]:
        return [n for n in self.world.scene.names if n not in SUPPORTS]

    def link_parents(self, name: str) -> dict[str, str | None]:
        return self.world.scene.link_parents(name)

    def segment_ids(self, name: str, link: str | None = None) -> list[int]:
        """Ids of an object, or of a link and the links below it (as the ground-truth backend defines parts)."""
        from sim_bridge.core.scene import segmentation_value

        obj = self.world.scene.object(name)
        if link is None:
            return [segmentation_value(b, ln) for (b, ln) in obj.parts]
        from contact_perception.core.ground_truth import link_subtree

        members = link_subtree(link, self.link_parents(name))
        return [segmentation_value(b, ln) for (b, ln), part in obj.parts.items() if part in members]


# ---------------------------------------------------------------------------------------------------------------
# Ground truth
# ---------------------------------------------------------------------------------------------------------------


@dataclass
class Box:
    """A box: centre and axes (columns) in the base frame, full extents along the axes."""

    center: np.ndarray
    rotation: np.ndarray
    size: np.ndarray

    def corners(self) -> np.ndarray:
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float)
        return self.center + (signs * self.size / 2.0) @ self.rotation.T


@dataclass
class ObjectTruth:
    name: str
    link: str | None
    mask: np.ndarray  # (H, W) bool, in the rendered frame
    visible_centroid: np.ndarray  # base frame
    box: Box  # base frame, gravity-aligned
    pixels: int
    visible_fraction: float  # pixels seen / pixels when nothing else is in the scene (same camera)
    in_frame: bool  # rendered alone, the object does not touch the image border

    @property
    def label(self) -> str:
        return self.name if self.link is None else f"{self.name} {self.link}"


def gravity_box(points: np.ndarray) -> Box:
    """The z-up box of points (N, 3): the smallest-area rectangle around the footprint, the z range."""
    import cv2

    xy = np.ascontiguousarray(points[:, :2], dtype=np.float32)
    (cx, cy), (w, h), angle = cv2.minAreaRect(xy)
    a = np.deg2rad(angle)
    rot = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    z0, z1 = float(points[:, 2].min()), float(points[:, 2].max())
    return Box(np.array([cx, cy, (z0 + z1) / 2.0]), rot, np.array([w, h, z1 - z0]))


def _sphere_directions() -> np.ndarray:
    dirs = {(x, y, z) for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1)} - {(0, 0, 0)}
    d = np.array(sorted(dirs), dtype=float)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _world_points(cam, frame, mask: np.ndarray, T_world_optical: np.ndarray, depth: np.ndarray) -> np.ndarray:
    k = cam.intrinsics
    rows, cols = np.nonzero(mask & np.isfinite(depth))
    z = depth[rows, cols].astype(np.float64)
    pc = np.stack([(cols - k.cx) / k.fx * z, (rows - k.cy) / k.fy * z, z], axis=1)
    return pc @ T_world_optical[:3, :3].T + T_world_optical[:3, 3]


def object_truth(sim: SimCamera, frame: SimFrame, name: str, link: str | None = None) -> ObjectTruth:
    """Ground truth of one object (or part) for a frame rendered by ``sim`` (see the module docstring)."""
    import pybullet as p

    from sim_bridge.core.camera import PybulletCamera, look_at

    ids = sim.segment_ids(name, link)
    mask = np.isin(frame.segmentation, ids)
    T_bw = np.linalg.inv(sim.T_world_base)
    world_pts = _world_points(sim.camera, frame, mask, sim.T_world_optical, frame.depth_clean_m)
    base_pts = world_pts @ T_bw[:3, :3].T + T_bw[:3, 3]
    centroid = base_pts.mean(axis=0) if len(base_pts) else np.full(3, np.nan)

    client = sim.world.client
    obj = sim.world.scene.object(name)
    own = set(obj.bodies)
    moved = {}
    for i in range(p.getNumBodies(physicsClientId=client)):
        body = p.getBodyUniqueId(i, physicsClientId=client)
        if body not in own:
            moved[body] = p.getBasePositionAndOrientation(body, physicsClientId=client)
            p.resetBasePositionAndOrientation(body, [0.0, 0.0, -50.0 - 3 * i], [0, 0, 0, 1], physicsClientId=client)
    try:
        # Alone, from the same camera: how much of the object the scene hides.
        alone = sim.camera.render(client, sim.T_world_optical)
        alone_mask = np.isin(alone.segmentation, ids)
        alone_pixels = int(alone_mask.sum())
        in_frame = not (alone_mask[0].any() or alone_mask[-1].any() or alone_mask[:, 0].any()
                        or alone_mask[:, -1].any())
        lo, hi = sim.world.scene.aabb(name)
        centre = (lo + hi) / 2.0
        radius = float(np.linalg.norm(hi - lo)) / 2.0
        intr = Intrinsics.from_fov(320, 240, np.deg2rad(40.0))
        cam = PybulletCamera(intr, near=0.02, far=10.0)
        distance = radius / np.tan(np.deg2rad(17.0)) + 0.05
        clouds = []
        for d in _sphere_directions():
            eye = centre + d * distance
            up = (0.0, 1.0, 0.0) if abs(d[2]) > 0.99 else (0.0, 0.0, 1.0)
            T = look_at(eye, centre, up)
            view = cam.render(client, T)
            m = np.isin(view.segmentation, ids)
            clouds.append(_world_points(cam, view, m, T, view.depth_m))
    finally:
        for body, (pos, orn) in moved.items():
            p.resetBasePositionAndOrientation(body, pos, orn, physicsClientId=client)
    full = np.concatenate(clouds)
    full_base = full @ T_bw[:3, :3].T + T_bw[:3, 3]
    box = gravity_box(full_base)
    pixels = int(mask.sum())
    return ObjectTruth(
        name=name,
        link=link,
        mask=mask,
        visible_centroid=centroid,
        box=box,
        pixels=pixels,
        visible_fraction=pixels / alone_pixels if alone_pixels else 0.0,
        in_frame=in_frame,
    )


def _polygon_area(poly: np.ndarray) -> float:
    x, y = poly[:, 0], poly[:, 1]
    return 0.5 * float(abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _ccw(poly: np.ndarray) -> np.ndarray:
    x, y = poly[:, 0], poly[:, 1]
    signed = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))
    return poly if signed >= 0 else poly[::-1]


def convex_intersection_area(a: np.ndarray, b: np.ndarray) -> float:
    """Area of the intersection of two convex polygons (k, 2) (Sutherland-Hodgman clipping)."""
    out = _ccw(np.asarray(a, dtype=np.float64))
    clip = _ccw(np.asarray(b, dtype=np.float64))
    for i in range(len(clip)):
        if len(out) == 0:
            return 0.0
        p, q = clip[i], clip[(i + 1) % len(clip)]
        edge = q - p

        def side(v: np.ndarray, p=p, edge=edge) -> np.ndarray:
            return edge[0] * (v[..., 1] - p[1]) - edge[1] * (v[..., 0] - p[0])

        new = []
        for j in range(len(out)):
            cur, nxt = out[j], out[(j + 1) % len(out)]
            sc, sn = side(cur), side(nxt)
            if sc >= 0:
                new.append(cur)
            if (sc >= 0) != (sn >= 0):
                new.append(cur + (nxt - cur) * (sc / (sc - sn)))
        out = np.array(new).reshape(-1, 2)
    return _polygon_area(out) if len(out) >= 3 else 0.0


def box_iou(a: Box, b: Box, samples: int = 200_000, seed: int = 0) -> float:
    """3-D IoU of two boxes: exact for two z-up boxes (footprint polygon intersection x z overlap), Monte Carlo
    (``samples`` points in the union's bounds) otherwise."""
    z = np.array([0.0, 0.0, 1.0])
    if abs(a.rotation[:, 2] @ z) > 0.999999 and abs(b.rotation[:, 2] @ z) > 0.999999:

        def footprint(box: Box) -> np.ndarray:
            c = box.corners()[::2, :2]  # the four corners of the bottom face (sz = -1), in order below
            return c[[0, 1, 3, 2]]

        area = convex_intersection_area(footprint(a), footprint(b))
        za = (a.center[2] - a.size[2] / 2, a.center[2] + a.size[2] / 2)
        zb = (b.center[2] - b.size[2] / 2, b.center[2] + b.size[2] / 2)
        dz = max(0.0, min(za[1], zb[1]) - max(za[0], zb[0]))
        inter = float(area) * dz
        union = float(np.prod(a.size) + np.prod(b.size)) - inter
        return inter / union if union > 0 else 0.0
    pts = np.concatenate([a.corners(), b.corners()])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    s = np.random.default_rng(seed).uniform(lo, hi, size=(samples, 3))

    def inside(box: Box) -> np.ndarray:
        local = (s - box.center) @ box.rotation
        return np.all(np.abs(local) <= box.size / 2.0 + 1e-12, axis=1)

    ia, ib = inside(a), inside(b)
    union = np.count_nonzero(ia | ib)
    return np.count_nonzero(ia & ib) / union if union else 0.0


# ---------------------------------------------------------------------------------------------------------------
# Bags
# ---------------------------------------------------------------------------------------------------------------


def write_bag(
    path: str | Path,
    sim: SimCamera,
    frames: Iterable[SimFrame],
    *,
    include: Sequence[str] = tuple(TOPICS),
    depth_override: np.ndarray | None = None,
    color_size: tuple[int, int] | None = None,
) -> Path:
    """Write frames as ``sim_node`` publishes them (see the module docstring).

    ``include`` picks topics (by the keys of :data:`TOPICS`); ``depth_override`` replaces every depth image (in
    millimetres, uint16); ``color_size`` (w, h) resizes the colour image — the last two make bad input on purpose.
    """
    import cv2
    from geometry_msgs.msg import TransformStamped
    from rclpy.serialization import serialize_message
    from tf2_msgs.msg import TFMessage

    from contact_common.bag import BagWriter, ensure_types, make_qos
    from contact_common.conversions import array_to_image, intrinsics_to_camera_info, matrix_to_transform, to_stamp
    from contact_interfaces.msg import SegmentationEntry, SegmentationTable
    from sim_bridge.core.camera import depth_to_millimetres

    path = Path(path)
    writer = BagWriter(path)
    ensure_types(writer.typestore, ["contact_interfaces/msg/SegmentationTable", "tf2_msgs/msg/TFMessage"])
    types = {
        "color": "sensor_msgs/msg/Image",
        "depth": "sensor_msgs/msg/Image",
        "info": "sensor_msgs/msg/CameraInfo",
        "segmentation": "sensor_msgs/msg/Image",
        "table": "contact_interfaces/msg/SegmentationTable",
        "tf_static": "tf2_msgs/msg/TFMessage",
    }
    latched = make_qos(durability="transient_local", depth=1)
    frames = list(frames)
    t0 = frames[0].stamp_ns if frames else 0
    with writer:
        for key in include:
            writer.add_topic(TOPICS[key], types[key], [latched if key in ("table", "tf_static") else make_qos()])
        if "tf_static" in include:
            transforms = []
            for parent, child, T in (
                ("world", "base_link", sim.T_world_base),
                ("base_link", OPTICAL_FRAME, sim.T_base_optical),
            ):
                msg = TransformStamped()
                msg.header.frame_id, msg.child_frame_id = parent, child
                msg.transform = matrix_to_transform(T)
                transforms.append(msg)
            writer.write(TOPICS["tf_static"], t0, serialize_message(TFMessage(transforms=transforms)))
        if "table" in include:
            table = SegmentationTable(
                entries=[SegmentationEntry(id=int(k), object=o, link=ln) for k, (o, ln) in sorted(sim.table.items())]
            )
            writer.write(TOPICS["table"], t0, serialize_message(table))
        for f in frames:
            stamp = to_stamp(f.stamp_ns)
            rgb = f.rgb if color_size is None else cv2.resize(f.rgb, color_size, interpolation=cv2.INTER_AREA)
            mm = depth_to_millimetres(f.depth_m) if depth_override is None else depth_override
            msgs = {
                "info": intrinsics_to_camera_info(sim.intrinsics, stamp),
                "color": array_to_image(np.ascontiguousarray(rgb), "rgb8", OPTICAL_FRAME, stamp),
                "depth": array_to_image(mm, "16UC1", OPTICAL_FRAME, stamp),
                "segmentation": array_to_image(f.segmentation, "32SC1", OPTICAL_FRAME, stamp),
            }
            for key, msg in msgs.items():
                if key in include:
                    writer.write(TOPICS[key], f.stamp_ns, serialize_message(msg))
    return path


def render_frames(
    sim: SimCamera, count: int, noise_std_m: float = 0.0, rate_hz: float = 10.0, t0_ns: int = 1_700_000_000 * 10**9
) -> list[SimFrame]:
    rng = np.random.default_rng(0)
    return [sim.render(noise_std_m, rng, t0_ns + int(i * 1e9 / rate_hz)) for i in range(count)]

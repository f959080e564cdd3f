"""A pinhole RGB-D camera rendered by pybullet, in ROS conventions.

Poses are ``T_world_optical``: the camera's optical frame (z forward, x right, y down,
REP 103 camera convention) in the world frame, 4x4 homogeneous, metres.  Intrinsics are
the :class:`~contact_common.conversions.Intrinsics` of a ``sensor_msgs/CameraInfo``, so a
rendered image back-projects with the same numbers a real camera driver publishes.

Two renderers give the same images (``renderer``): pybullet's TinyRenderer (software, one
thread, any client) and OpenGL (``ER_BULLET_HARDWARE_OPENGL``, in a client that has the EGL
plugin of :mod:`sim_bridge.core.egl`; several times faster).  What differs between them and is
evened out here:

- pixel centres: TinyRenderer samples at pixel corners (ROS ``u - 0.5, v + 0.5``), OpenGL at the
  centres; TinyRenderer gets a projection shifted by half a pixel, so both follow K.
- depth precision: on Mesa the EGL plugin's framebuffer has a 16-bit depth buffer; with the
  camera's near plane (5 cm) its step is millimetres at a few metres.  OpenGL renders with the near
  plane moved up to just before the nearest geometry in view (:func:`~sim_bridge.core.view_bounds.nearest_depth` over
  the bodies' bounding boxes; nothing in view is clipped by it), and where that is still too close for
  a step under 1 mm at the far plane, in two depth ranges, nearer first (:func:`depth_passes`).
- lighting and background: OpenGL is lit from TinyRenderer's default direction and gets its
  background colour; its shading (specular highlights) still differs somewhat.  It draws soft
  bodies without their colour; they are painted from the depth image (:func:`shade`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from itertools import pairwise

import numpy as np

from contact_common.conversions import Intrinsics

# OpenGL camera axes (x right, y up, looking down -z) seen from the optical frame.
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])

RENDERERS = ("tiny", "opengl")
# TinyRenderer's light when none is given (z up), and its background; OpenGL gets the same.
TINY_LIGHT_DIRECTION = (-50.0, 30.0, 100.0)
TINY_AMBIENT, TINY_DIFFUSE = 0.6, 0.35  # its lighting coefficients
BACKGROUND_RGB = (255, 255, 255)
# TinyRenderer's pixel (u, v) shows the ray through (u - 0.5, v + 0.5) of its projection.
_TINY_PIXEL_SHIFT = (-0.5, 0.5)
# The near plane OpenGL renders with stays this far in front of the nearest bounding box in view.
NEAR_MARGIN_M = 0.02
NEAR_FRACTION = 0.95
# Largest depth-buffer step (quantisation) allowed at the far end of an OpenGL render pass.
MAX_DEPTH_STEP_M = 1e-3


def look_at(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """``T_world_optical`` of a camera at ``eye`` looking at ``target`` (image 'up' towards ``up``)."""
    eye, target, up = (np.asarray(v, dtype=np.float64) for v in (eye, target, up))
    z = target - eye
    norm = np.linalg.norm(z)
    if norm < 1e-9:
        raise ValueError("eye and target coincide")
    z /= norm
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("viewing direction is parallel to 'up'")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, eye
    return T


def view_matrix(T_world_optical: np.ndarray) -> list[float]:
    """pybullet's (column-major, 16 floats) view matrix of an optical-frame pose."""
    T_gl_world = _OPTICAL_TO_GL @ np.linalg.inv(np.asarray(T_world_optical, dtype=np.float64))
    return T_gl_world.T.reshape(-1).tolist()


def projection_matrix(
    intrinsics: Intrinsics, near: float, far: float, pixel_shift: tuple[float, float] = (0.0, 0.0)
) -> list[float]:
    """pybullet's (column-major) projection matrix that reproduces K exactly, principal point included.

    ROS/OpenCV put pixel *centres* at integer coordinates (u = fx X/Z + cx is a pixel index);
    OpenGL puts them at half-integers, hence the half-pixel shift of the principal point.
    ``pixel_shift`` moves the principal point further, for a rasteriser that samples elsewhere.
    """
    w, h = intrinsics.width, intrinsics.height
    fx, fy = intrinsics.fx, intrinsics.fy
    cx, cy = intrinsics.cx + 0.5 + pixel_shift[0], intrinsics.cy + 0.5 + pixel_shift[1]
    P = np.array(
        [
            [2 * fx / w, 0.0, 1 - 2 * cx / w, 0.0],
            [0.0, 2 * fy / h, 2 * cy / h - 1, 0.0],
            [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0.0, 0.0, -1.0, 0.0],
        ]
    )
    return P.T.reshape(-1).tolist()


def linearize_depth(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL depth-buffer values in [0, 1] → metric depth along the optical axis (float32); far plane → NaN.

    In float32 (the buffer's own precision), written as ``f n / (f (1 - d) + n d)``: ``1 - d`` is exact for the
    values near 1 that far surfaces have, so the result keeps float32's relative precision (~1e-7)."""
    d = np.asarray(buffer, dtype=np.float32)
    z = np.float32(far * near) / (np.float32(far) * (np.float32(1.0) - d) + np.float32(near) * d)
    z[d >= np.float32(1.0 - 1e-7)] = np.nan
    return z


def depth_passes(near: float, far: float, depth_bits: int = 16, max_step_m: float = MAX_DEPTH_STEP_M) -> list[float]:
    """Clip-plane depths ``[near, ..., far]``: consecutive pairs are render passes whose depth buffer steps
    by at most ``max_step_m`` (at a pass's far end ``f`` the step of a ``depth_bits`` buffer is
    ``f (f / n - 1) 2**-bits``)."""
    q = 2.0**-depth_bits
    planes = [far]
    while planes[-1] > near * (1 + 1e-9):
        f = planes[-1]
        planes.append(max(near, f / (1.0 + max_step_m / (f * q))))
    return planes[::-1]


def shade(
    depth_m: np.ndarray, mask: np.ndarray, intrinsics: Intrinsics, T_world_optical: np.ndarray, colour
) -> np.ndarray:
    """RGB (uint8, one row per pixel of ``mask``) of a matte surface of ``colour`` lit as TinyRenderer lights it.

    Normals come from the depth image (the surface facing the camera); TinyRenderer's light:
    ``ambient + diffuse * max(0, n . l)`` from :data:`TINY_LIGHT_DIRECTION`, its specular term left out.
    """
    vs, us = np.nonzero(mask)
    v0, v1, u0, u1 = max(vs.min() - 1, 0), vs.max() + 2, max(us.min() - 1, 0), us.max() + 2
    z = depth_m[v0:v1, u0:u1].astype(np.float64)
    v, u = np.mgrid[v0:v1, u0:u1]
    points = np.stack([(u - intrinsics.cx) / intrinsics.fx * z, (v - intrinsics.cy) / intrinsics.fy * z, z], -1)
    dv, du = np.gradient(points, axis=(0, 1))
    normals = np.cross(dv, du)
    normals /= np.linalg.norm(normals, axis=-1, keepdims=True) + 1e-12
    normals[np.sum(normals * points, axis=-1) > 0] *= -1.0  # towards the camera
    light = np.asarray(T_world_optical, dtype=np.float64)[:3, :3].T @ np.asarray(TINY_LIGHT_DIRECTION)
    lit = np.clip(normals @ (light / np.linalg.norm(light)), 0.0, 1.0)
    intensity = np.nan_to_num(TINY_AMBIENT + TINY_DIFFUSE * lit, nan=TINY_AMBIENT)[vs - v0, us - u0]
    return np.clip(np.rint(255.0 * intensity[:, None] * np.asarray(colour, dtype=np.float64)[:3]), 0, 255).astype(
        np.uint8
    )


@dataclass
class RgbdFrame:
    rgb: np.ndarray  # (H, W, 3) uint8
    depth_m: np.ndarray  # (H, W) float32, NaN where nothing was hit
    segmentation: np.ndarray | None  # (H, W) int32: pybullet body | (link + 1) << 24, -1 for background


class PybulletCamera:
    """Renders RGB, metric depth and segmentation from a pybullet client.

    ``renderer``: ``"tiny"`` (TinyRenderer, any client) or ``"opengl"`` (the client must have
    pybullet's EGL plugin, :func:`sim_bridge.core.egl.connect`).  ``segmentation=False`` skips the
    segmentation mask (``RgbdFrame.segmentation`` is then None; OpenGL saves a render pass).
    """

    def __init__(
        self,
        intrinsics: Intrinsics,
        near: float = 0.05,
        far: float = 5.0,
        renderer: str = "tiny",
        segmentation: bool = True,
        depth_bits: int = 16,
    ):
        if not 0 < near < far:
            raise ValueError("need 0 < near < far")
        if renderer not in RENDERERS:
            raise ValueError(f"renderer must be one of {', '.join(RENDERERS)}, got {renderer!r}")
        self.intrinsics = intrinsics
        self.near, self.far = near, far
        self.renderer = renderer
        self.segmentation = segmentation
        self.depth_bits = depth_bits  # of OpenGL's depth buffer (sim_bridge.core.egl.GlInfo.depth_bits)
        self.shapes_client: int | None = None  # where render_near reads the visual shapes (view_bounds.scene_boxes)
        self._projection = projection_matrix(intrinsics, near, far, _TINY_PIXEL_SHIFT)

    def render(
        self,
        client: int,
        T_world_optical: np.ndarray,
        soft_colours: Mapping[int, Sequence[float]] | None = None,
        segmentation: bool | None = None,
    ) -> RgbdFrame:
        """One frame.  ``soft_colours``: body id → RGB(A) in [0, 1] of the soft bodies, which pybullet's
        OpenGL renderer draws without their colour (white or black); OpenGL paints them (:func:`shade`).
        ``segmentation``: whether this frame gets the segmentation ids (None: the camera's setting); without
        them OpenGL renders one pass less (unless it needs the ids to paint soft bodies)."""
        wanted = self.segmentation if segmentation is None else bool(segmentation)
        if self.renderer == "tiny":
            return self._render(client, T_world_optical, self.near, self.far, wanted)
        segmentation = wanted or bool(soft_colours)
        planes = depth_passes(self.render_near(client, T_world_optical, soft_colours or ()), self.far, self.depth_bits)
        passes = [self._render(client, T_world_optical, n, f, segmentation) for n, f in pairwise(planes)]
        frame = passes[-1]
        for nearer in reversed(passes[:-1]):  # a surface in a nearer pass hides whatever the farther one saw
            hit = np.isfinite(nearer.depth_m)
            frame.rgb[hit], frame.depth_m[hit] = nearer.rgb[hit], nearer.depth_m[hit]
            if frame.segmentation is not None:
                frame.segmentation[hit] = nearer.segmentation[hit]
        frame.rgb[~np.isfinite(frame.depth_m)] = BACKGROUND_RGB
        for body, colour in (soft_colours or {}).items():
            mask = (frame.segmentation & 0xFFFFFF) == body
            if mask.any():
                frame.rgb[mask] = shade(frame.depth_m, mask, self.intrinsics, T_world_optical, colour)
        if not wanted:
            frame.segmentation = None
        return frame

    def _render(self, client: int, T_world_optical: np.ndarray, near: float, far: float, seg: bool) -> RgbdFrame:
        import pybullet as p

        w, h = self.intrinsics.width, self.intrinsics.height
        if self.renderer == "tiny":
            extra = {"renderer": p.ER_TINY_RENDERER}
            projection = self._projection
        else:
            extra = {"renderer": p.ER_BULLET_HARDWARE_OPENGL, "lightDirection": TINY_LIGHT_DIRECTION}
            projection = projection_matrix(self.intrinsics, near, far)
        _, _, rgba, depth, mask = p.getCameraImage(
            w,
            h,
            viewMatrix=view_matrix(T_world_optical),
            projectionMatrix=projection,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX if seg else p.ER_NO_SEGMENTATION_MASK,
            physicsClientId=client,
            **extra,
        )
        return RgbdFrame(
            rgb=np.array(np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[..., :3]),
            depth_m=linearize_depth(np.asarray(depth).reshape(h, w), near, far),
            segmentation=np.asarray(mask, dtype=np.int32).reshape(h, w) if seg else None,
        )

    def render_near(self, client: int, T_world_optical: np.ndarray, soft: Iterable[int] = ()) -> float:
        """The near plane OpenGL renders with: a margin in front of the nearest bounding box in view."""
        from sim_bridge.core.view_bounds import nearest_depth, scene_boxes

        lo, hi = scene_boxes(client, soft, self.shapes_client)
        nearest = nearest_depth(
            lo - NEAR_MARGIN_M, hi + NEAR_MARGIN_M, T_world_optical, self.intrinsics, self.near, self.far
        )
        return max(self.near, NEAR_FRACTION * nearest)


def noisy_depth(depth_m: np.ndarray, rng: np.random.Generator, sigma_m: float, dropout: float) -> np.ndarray:
    """A copy of ``depth_m`` with Gaussian noise of ``sigma_m`` at 1 m (growing with depth squared) and
    a fraction ``dropout`` of the pixels dropped (NaN), as a structured-light camera has them."""
    depth = depth_m.copy()
    if sigma_m > 0:
        depth += rng.standard_normal(depth.shape).astype(np.float32) * float(sigma_m) * depth * depth
    if dropout > 0:
        depth[rng.random(depth.shape) < float(dropout)] = np.nan
    return depth


def depth_to_millimetres(depth_m: np.ndarray) -> np.ndarray:
    """Metric depth → 16UC1 millimetres as a RealSense publishes it (0 = no return)."""
    depth = np.asarray(depth_m)
    if depth.dtype not in (np.float32, np.float64):
        depth = depth.astype(np.float64)
    mm = np.rint(depth * depth.dtype.type(1000.0))  # in the image's own precision: no float64 copy of a float32 one
    np.nan_to_num(mm, copy=False, nan=0.0, posinf=0.0, neginf=0.0)
    return np.clip(mm, 0, 65535, out=mm).astype(np.uint16)

"""OpenGL (EGL) and TinyRenderer give the same RGB-D images; without EGL the camera falls back to TinyRenderer.

What "the same" means was measured on the scenes' reference views at 640x480 (the worst of the five
scenes in brackets): depth within 1 mm on all but a few pixels of ~300 000 (<= 5), those few at
silhouettes, link seams and mesh cracks, where the two rasterisers' coverage rules pick different
surfaces; the same holds for the segmentation ids (<= 11 pixels differ).  Colours are close but not
equal, since the two shade differently (OpenGL has specular highlights, a different falloff): mean
absolute difference per channel <= 21 levels, each object's mean colour of the same hue within
brightness 0.75-1.2 x.
"""

from __future__ import annotations

import math
import subprocess
import sys
from itertools import pairwise

import numpy as np
import pybullet as p
import pytest

from contact_common.conversions import Intrinsics
from contact_geometry.rotations import matrix_to_quaternion
from sim_bridge.core import egl
from sim_bridge.core.camera import PybulletCamera, depth_passes, depth_to_millimetres, look_at
from sim_bridge.core.view_bounds import nearest_depth
from sim_bridge.core.world import SimWorld, WorldSpec

SCENES = ["kitchen", "tabletop", "cloth", "rope", "plasticine"]
HIDE_EGL = {"__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent/egl_vendor.json"}  # glvnd finds no EGL driver


@pytest.fixture(scope="module")
def egl_works():
    """Whether EGL starts here: tried in a subprocess first, because the plugin exits its process when it cannot."""
    probe = subprocess.run(
        [sys.executable, "-c", "from sim_bridge.core import egl; egl.connect()"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if probe.returncode != 0:
        pytest.skip(f"EGL does not start here: {(probe.stdout + probe.stderr).strip().splitlines()[-1:]}")
    return True


@pytest.fixture
def gl_client(egl_works, tmp_path):
    client, info = egl.connect(tmp_path / "egl.log")
    yield client, info
    p.disconnect(client)


def boundary(depth: np.ndarray, seg: np.ndarray, jump_m: float = 0.01) -> np.ndarray:
    """Pixels whose 3x3 neighbourhood spans more than ``jump_m`` in depth, or holds another id or no return."""
    h, w = depth.shape
    d = np.pad(np.nan_to_num(depth.astype(np.float64), nan=1e3), 1, mode="edge")
    s = np.pad(seg, 1, mode="edge")
    out = np.zeros((h, w), dtype=bool)
    for dy in (0, 1, 2):
        for dx in (0, 1, 2):
            out |= np.abs(d[dy : dy + h, dx : dx + w] - d[1:-1, 1:-1]) > jump_m
            out |= s[dy : dy + h, dx : dx + w] != s[1:-1, 1:-1]
    return out


def test_elf_symbols_finds_the_plugin_switch():
    from pathlib import Path

    symbols = egl.elf_symbols(Path(egl.plugin_path()).read_bytes(), {"useShadowMap", "PyInit_eglRenderer", "nope"})
    assert symbols["useShadowMap"].size == 1 and symbols["useShadowMap"].writable
    assert not symbols["PyInit_eglRenderer"].writable and "nope" not in symbols


def test_nearest_depth_is_a_tight_lower_bound():
    intr = Intrinsics.from_fov(64, 48, math.radians(60))
    rng = np.random.default_rng(0)
    slack = []
    for _ in range(100):
        T = look_at(rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3))
        centre, half = rng.uniform(-2, 2, 3), rng.uniform(0.05, 1.5, 3)
        bound = nearest_depth(centre - half, centre + half, T, intr, 0.05, 6.0)
        pts = (rng.uniform(centre - half, centre + half, (100_000, 3)) - T[:3, 3]) @ T[:3, :3]
        z = pts[:, 2]
        u, v = intr.fx * pts[:, 0] / z + intr.cx, intr.fy * pts[:, 1] / z + intr.cy
        seen = (z > 0.05) & (z < 6.0) & (u > -0.5) & (u < 63.5) & (v > -0.5) & (v < 47.5)
        if seen.any():
            assert bound <= z[seen].min() + 1e-9
            slack.append(z[seen].min() - bound)
        else:
            assert bound >= 0.05
    assert len(slack) > 50 and np.median(slack) < 0.05


def test_depth_passes_keep_the_buffer_step_under_a_millimetre():
    assert depth_passes(1.0, 6.0) == [1.0, 6.0]
    planes = depth_passes(0.05, 6.0)
    assert planes[0] == 0.05 and planes[-1] == 6.0 and len(planes) == 3
    for n, f in pairwise(planes):
        assert f * (f / n - 1) * 2.0**-16 <= 1e-3 + 1e-12
    assert depth_passes(0.05, 6.0, depth_bits=24) == [0.05, 6.0]


@pytest.mark.parametrize("renderer", ["tiny", "opengl"])
def test_depth_follows_the_pinhole_model_to_a_fraction_of_a_pixel(renderer, request):
    """A tilted plane: every pixel's depth is the ray-plane distance through its centre (u, v integers)."""
    client, info = request.getfixturevalue("gl_client") if renderer == "opengl" else (p.connect(p.DIRECT), None)
    try:
        k = np.array([[300.0, 0, 171.0], [0, 310.0, 112.0], [0, 0, 1]])
        intr = Intrinsics(320, 240, k, np.zeros(5), "plumb_bob", np.eye(3), np.hstack([k, np.zeros((3, 1))]))
        eye = np.array([0.0, 0.0, 1.0])
        T = look_at(eye, [1.0, 0.3, 0.2])
        n = np.array([-1.0, -0.5, 0.4]) / np.linalg.norm([-1.0, -0.5, 0.4])
        x_axis = -n
        z_axis = np.cross(x_axis, [0.0, 1.0, 0.0])
        z_axis /= np.linalg.norm(z_axis)
        R = np.c_[x_axis, np.cross(z_axis, x_axis), z_axis]
        visual = p.createVisualShape(p.GEOM_BOX, halfExtents=[0.2, 5, 5], physicsClientId=client)
        centre = list(np.array([2.0, 0, 0]) - 0.2 * n)
        p.createMultiBody(0, -1, visual, centre, list(matrix_to_quaternion(R)), physicsClientId=client)
        camera = PybulletCamera(intr, near=0.05, far=6.0, renderer=renderer, depth_bits=info.depth_bits if info else 16)
        frame = camera.render(client, T)
        v, u = np.mgrid[0:240, 0:320].astype(np.float64)
        rays = np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1], np.ones_like(u)], -1) @ T[:3, :3].T
        expected = ((np.array([2.0, 0, 0]) - eye) @ n) / (rays @ n)
        assert np.isfinite(frame.depth_m).all()
        err = np.abs(frame.depth_m - expected)
        assert np.median(err) < 5e-5 and err.max() < 3e-4  # a quarter pixel would be ~1 mm here
    finally:
        if renderer == "tiny":
            p.disconnect(client)


@pytest.mark.parametrize("scene", SCENES)
def test_both_renderers_give_the_same_reference_view(scene, gl_client):
    gl, info = gl_client
    spec = WorldSpec(robot="flexiv_leap", scene=scene)
    tiny_world, gl_world = SimWorld(spec), SimWorld(spec, client=gl)
    try:
        view = tiny_world.scene.config.view
        intr = Intrinsics.from_fov(640, 480, math.radians(view.fov_deg))
        T = look_at(view.eye, view.target, view.up)
        a = PybulletCamera(intr, 0.05, 6.0, "tiny").render(tiny_world.client, T)
        soft = {o.root: o.config.params.rgba for o in gl_world.scene.objects.values() if o.soft}
        b = PybulletCamera(intr, 0.05, 6.0, "opengl", depth_bits=info.depth_bits).render(gl, T, soft)
    finally:
        tiny_world.close()
    edge = boundary(a.depth_m, a.segmentation) | boundary(b.depth_m, b.segmentation)
    n = a.depth_m.size
    va, vb = np.isfinite(a.depth_m), np.isfinite(b.depth_m)
    assert (va != vb).sum() <= 1e-4 * n and not np.any((va != vb) & ~edge)

    both = va & vb
    off = both & (np.abs(a.depth_m - b.depth_m) > 1e-3)  # 32FC1: metres
    assert off.sum() <= 1e-4 * both.sum(), f"{off.sum()} of {both.sum()} pixels differ by more than 1 mm"
    assert not np.any(off & ~edge), "a depth difference over 1 mm away from an edge"
    mm = np.abs(depth_to_millimetres(a.depth_m).astype(int) - depth_to_millimetres(b.depth_m).astype(int))
    off_mm = both & (mm > 1)  # 16UC1: millimetres
    assert off_mm.sum() <= 1e-4 * both.sum() and not np.any(off_mm & ~edge)

    differ = a.segmentation != b.segmentation
    assert differ.sum() <= 1e-4 * n and not np.any(differ & ~edge)

    # Colour: the background is the same; each object keeps its hue, its brightness within ~25 %.
    same = ~differ & ~edge
    assert np.array_equal(a.rgb[~va & ~vb], b.rgb[~va & ~vb])
    # The two light the table differently, and views from above see mostly table (tabletop 25.6, rope 25.1).
    assert np.abs(a.rgb.astype(int) - b.rgb)[same].mean() <= 30
    for sid in np.unique(a.segmentation[same & both]):
        m = same & (a.segmentation == sid)
        if m.sum() < 500:
            continue
        ca, cb = a.rgb[m].mean(0) + 1.0, b.rgb[m].mean(0) + 1.0
        assert 0.7 <= cb.sum() / ca.sum() <= 1.3, (sid, ca, cb)
        assert np.abs(ca / ca.sum() - cb / cb.sum()).max() < 0.03, (sid, ca, cb)


def render_worker(renderer: str, size=(160, 120)):
    from sim_bridge.core.render_worker import CameraSpec, RenderWorker

    spec = WorldSpec(robot="flexiv_leap", scene="tabletop")
    world = SimWorld(spec)
    view = world.scene.config.view
    intr = Intrinsics.from_fov(*size, math.radians(view.fov_deg))
    T = look_at(view.eye, view.target)
    try:
        return world, T, RenderWorker(spec, CameraSpec(intr, T), renderer=renderer)
    except Exception:
        world.close()
        raise


def test_render_worker_runs_opengl_by_default(egl_works):
    world, T, worker = render_worker("auto")
    try:
        assert worker.renderer == "opengl" and worker.fallback is None
        assert "through EGL" in worker.summary and "-bit depth" in worker.summary
        frame = worker.render(world.snapshot(), [], T)
        assert np.isfinite(frame.depth_m).mean() > 0.5 and frame.segmentation is not None
    finally:
        worker.close()
        world.close()


def test_without_egl_the_render_worker_falls_back_to_tiny(monkeypatch):
    monkeypatch.setenv(*next(iter(HIDE_EGL.items())))  # the spawned worker inherits it
    world, T, worker = render_worker("auto")
    try:
        assert worker.renderer == "tiny" and worker.fallback
        assert "did not start" in worker.summary and "TinyRenderer" in worker.summary
        frame = worker.render(world.snapshot(), [], T)
        assert np.isfinite(frame.depth_m).mean() > 0.5
    finally:
        worker.close()
        world.close()
    with pytest.raises(RuntimeError, match="renderer opengl"):
        render_worker("opengl")


def test_segmentation_is_rendered_only_for_the_frames_that_ask(gl_client):
    """A frame without segmentation keeps its colour and depth; with it, the ids are those of a full render."""
    gl, info = gl_client
    world, T, worker = render_worker("opengl")
    mirror = SimWorld(WorldSpec(robot="flexiv_leap", scene="tabletop"), client=gl)
    try:
        world.step(50)  # the objects settle a little: the snapshot, not the spec, decides the frame
        snap = world.snapshot()
        full = worker.render(snap, [], T, segmentation=True)
        bare = worker.render(snap, [], T, segmentation=False)
        assert bare.segmentation is None and full.segmentation is not None
        assert np.array_equal(bare.rgb, full.rgb)
        assert np.array_equal(bare.depth_m, full.depth_m, equal_nan=True)
        mirror.apply_snapshot(snap)
        camera = PybulletCamera(worker.camera.intrinsics, worker.camera.near_m, worker.camera.far_m, "opengl",
                                depth_bits=info.depth_bits)
        reference = camera.render(gl, T)
        assert np.array_equal(full.segmentation, reference.segmentation)
        assert len(np.unique(full.segmentation)) > 3  # the robot, the table, objects: not a blank view
    finally:
        worker.close()
        world.close()


def test_the_cell_asks_for_segmentation_only_while_it_is_wanted(egl_works):
    import threading
    import time

    from sim_bridge.core.cell import CameraSettings, SimCell

    cell = SimCell(WorldSpec(robot="flexiv_leap", scene="tabletop"), CameraSettings(160, 120))
    wanted, frames = threading.Event(), []
    errors = []
    cell.start(real_time_factor=1.0, clock_period_s=0.1, on_clock=lambda t: None, camera_period_s=0.05,
               on_frame=lambda frame, t: frames.append(frame), on_camera_error=errors.append,
               segmentation_wanted=wanted.is_set)

    def wait_frames(n, timeout=60.0):
        start, t0 = len(frames), time.monotonic()
        while len(frames) < start + n and time.monotonic() - t0 < timeout:
            time.sleep(0.02)
        assert len(frames) >= start + n, f"only {len(frames) - start} frames in {timeout} s ({errors})"
        return frames[start:]

    try:
        assert all(f.segmentation is None and np.isfinite(f.depth_m).mean() > 0.3 for f in wait_frames(3))
        wanted.set()
        later = wait_frames(4)[2:]  # the pipeline holds one frame asked for before
        assert all(f.segmentation is not None for f in later)
        table = cell.segmentation_table()
        assert all(i in table or i < 0 for f in later for i in np.unique(f.segmentation))
        wanted.clear()
        assert all(f.segmentation is None for f in wait_frames(4)[2:])
    finally:
        cell.stop()
        cell.close()
    with pytest.raises(ValueError, match="segmentation must be one of"):
        CameraSettings(segmentation="sometimes")


def test_render_urdf_decimates_visual_meshes_only(tmp_path):
    import xml.etree.ElementTree as ET

    from contact_description import load_robot
    from sim_bridge.core.render_meshes import render_urdf, triangle_count

    source = load_robot("flexiv_leap").urdf_path
    assert render_urdf(source, 0, tmp_path) == source
    out = render_urdf(source, 1500, tmp_path)
    full, light = ET.parse(source).getroot(), ET.parse(out).getroot()
    assert [e.get("name") for e in full.iter("link")] == [e.get("name") for e in light.iter("link")]
    assert [ET.tostring(e) for e in full.iter("joint")] == [ET.tostring(e) for e in light.iter("joint")]
    assert [ET.tostring(e) for e in full.iter("collision")] == [ET.tostring(e) for e in light.iter("collision")]
    before = [triangle_count(m.get("filename")) for v in full.iter("visual") for m in v.iter("mesh")]
    after = [triangle_count(m.get("filename")) for v in light.iter("visual") for m in v.iter("mesh")]
    assert max(after) <= 1500 and sum(after) < 0.3 * sum(before)
    assert all(a == b for a, b in zip(after, before, strict=True) if b <= 1500)  # small meshes stay whole
    cached = sorted((tmp_path / "render_meshes").iterdir())
    stamps = [f.stat().st_mtime_ns for f in cached]
    assert render_urdf(source, 1500, tmp_path) == out  # the second time from the cache, nothing rewritten
    assert [f.stat().st_mtime_ns for f in sorted((tmp_path / "render_meshes").iterdir())] == stamps


# The tabletop's own view looks past the arm: this one, from behind the robot, sees the arm and the objects.
THROUGH_THE_ARM = ((-0.75, 0.0, 1.3), (0.05, 0.0, 0.75))


@pytest.mark.parametrize(
    ("robot", "scene", "eye_target"),
    [("flexiv_leap", "kitchen", None), ("movo", "kitchen", None), ("flexiv_leap", "tabletop", THROUGH_THE_ARM)],
)
def test_decimated_visual_meshes_keep_depth_and_physics(robot, scene, eye_target, gl_client):
    """The camera's decimated meshes (render_mesh_budget, default) against the full meshes on the scene's view
    (``eye_target`` instead where that view does not see the robot).

    Tolerance, by body: scene objects exactly as between the renderers (mostly primitives and procedural meshes
    under the budget; tabletop's teddy, 2.4 k triangles, is decimated): depth within 1 mm off silhouettes; the
    robot, whose fine mesh detail decimation smooths, within 2 mm on >= 99 % of its pixels and 5 mm on >= 99.5 %
    (measured at the default budget: >= 99.7 % within 1 mm, >= 99.9 % within 5 mm); ids differ only at silhouettes.
    """
    from sim_bridge.core.render_meshes import DEFAULT_BUDGET
    from sim_bridge.core.scene import decode_segmentation

    gl, info = gl_client
    spec = WorldSpec(robot=robot, scene=scene)
    frames, boxes, files = [], [], []
    for budget in (0, DEFAULT_BUDGET):
        world = SimWorld(spec, client=gl, render_mesh_budget=budget)  # rebuilds the client's world
        view = world.scene.config.view
        intr = Intrinsics.from_fov(640, 480, math.radians(view.fov_deg))
        T = look_at(*(eye_target or (view.eye, view.target)), view.up)
        frames.append(PybulletCamera(intr, 0.05, 6.0, "opengl", depth_bits=info.depth_bits).render(gl, T))
        bodies = [p.getBodyUniqueId(i, physicsClientId=gl) for i in range(p.getNumBodies(physicsClientId=gl))]
        boxes.append([p.getAABB(b, ln, physicsClientId=gl) for b in bodies
                      for ln in range(-1, p.getNumJoints(b, physicsClientId=gl))])
        robot_id = world.robot_id
        files.append({v[4].decode() for v in p.getVisualShapeData(robot_id, physicsClientId=gl) if v[2] == p.GEOM_MESH})
    assert np.allclose(boxes[0], boxes[1], atol=0.0), "collision shapes changed"
    assert not any("render_meshes" in f for f in files[0]) and any("render_meshes" in f for f in files[1])
    full, light = frames
    body, _ = decode_segmentation(full.segmentation)
    edge = boundary(full.depth_m, full.segmentation) | boundary(light.depth_m, light.segmentation)
    both = np.isfinite(full.depth_m) & np.isfinite(light.depth_m)
    err = np.abs(full.depth_m - light.depth_m)
    on_robot, on_objects = both & (body == robot_id), both & (body != robot_id)
    assert on_robot.sum() > 5000, "the robot is in view"
    assert np.mean(err[on_robot] <= 2e-3) >= 0.99 and np.mean(err[on_robot] <= 5e-3) >= 0.995
    off = on_objects & (err > 1e-3)
    assert off.sum() <= 1e-4 * on_objects.sum() and not np.any(off & ~edge)
    differ = (full.segmentation != light.segmentation) & ~edge
    assert differ.sum() <= 1e-3 * differ.size


def test_the_near_plane_is_bounded_by_the_true_visual_shapes(gl_client):
    """MOVO in the kitchen: the EGL client's visual shape data is unusable for most of its meshes; read from a plain
    client with the same world, the near plane is the plain client's own, and one depth range covers the view."""
    from sim_bridge.core.view_bounds import _shape_bounds

    gl, info = gl_client
    spec = WorldSpec(robot="movo", scene="kitchen")
    SimWorld(spec, client=gl)  # built into the EGL client (which the fixture closes)
    plain = SimWorld(spec)
    try:
        view = plain.scene.config.view
        intr = Intrinsics.from_fov(640, 480, math.radians(view.fov_deg))
        T = look_at(view.eye, view.target, view.up)
        shapes = p.getVisualShapeData(plain.robot_id, physicsClientId=plain.client)
        assert all(np.all(np.isfinite(_shape_bounds(s[2], s[3], s[4]))) for s in shapes)
        camera = PybulletCamera(intr, 0.05, 6.0, "opengl", depth_bits=info.depth_bits)
        camera.shapes_client = plain.client
        near = camera.render_near(gl, T)
        assert near == pytest.approx(PybulletCamera(intr, 0.05, 6.0, "opengl").render_near(plain.client, T))
        assert len(depth_passes(near, 6.0, info.depth_bits)) == 2  # [near, far]: one pass
        frame = camera.render(gl, T)
        reference = PybulletCamera(intr, 0.05, 6.0, "tiny").render(plain.client, T)
        both = np.isfinite(frame.depth_m) & np.isfinite(reference.depth_m)
        assert np.mean(np.abs(frame.depth_m - reference.depth_m)[both] <= 1e-3) > 0.999
    finally:
        plain.close()

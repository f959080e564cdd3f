"""Camera rendering in a separate process, on a mirror of the simulated world.

pybullet keeps the GIL while ``getCameraImage`` runs, which would stall the physics loop and the
100 Hz joint states of the node that owns the world.  So a worker process builds the same world
from the same :class:`~sim_bridge.core.world.WorldSpec` (same body ids), and for each frame
receives a :class:`~sim_bridge.core.world.WorldSnapshot` (plus any spawn/remove since the last
one), applies it and renders; the owner waits on a pipe, which releases the GIL.

The renderer (``renderer``): ``opengl`` is pybullet's OpenGL renderer through EGL
(:mod:`sim_bridge.core.egl`; on llvmpipe where there is no GPU), ``tiny`` its TinyRenderer;
``auto`` tries OpenGL and falls back to TinyRenderer when EGL does not start.  EGL's failure can
end the process that tries it, which is one more reason it happens in the worker: the owner sees
the worker go, and starts another one on TinyRenderer.  The worker renders at a lower CPU
priority (``nice``) than the owner, so a busy renderer does not starve the physics loop.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import tempfile
import threading
import traceback
from dataclasses import dataclass

import numpy as np

from contact_common.conversions import Intrinsics
from sim_bridge.core.camera import PybulletCamera, RgbdFrame
from sim_bridge.core.world import SimWorld

RENDERER_CHOICES = ("auto", "opengl", "tiny")
WORKER_NICENESS = 5
# glibc hands blocks over 128 KiB straight back to the kernel; a frame's buffers (pybullet's, the
# renderer's, numpy's: megabytes) would then come back as fresh zeroed pages every frame, which cost
# ~15 % of an OpenGL frame in page faults.  The worker keeps them instead.
_MALLOC_KEEP_BYTES = 1 << 30


@dataclass(frozen=True)
class CameraSpec:
    intrinsics: Intrinsics
    T_world_optical: np.ndarray
    near_m: float = 0.05
    far_m: float = 6.0
    segmentation: bool = True  # frames get the segmentation ids unless a request says otherwise
    render_mesh_budget: int = 0  # visual triangles per mesh in the mirror (sim_bridge.core.render_meshes); 0 = all


class _Mirror:
    """The worker's world: a client (with the EGL plugin for OpenGL) and the world built in it.

    For OpenGL a second, plain client holds the same world (same body ids) for its visual shape data only: the
    EGL plugin's answer to ``getVisualShapeData`` is garbage for some links, and the near plane is bounded by those
    shapes (:meth:`~sim_bridge.core.camera.PybulletCamera.render_near`); without them it would fall back to the
    camera's 5 cm and render two depth ranges instead of one.
    """

    def __init__(self, spec, renderer: str, log_path: str | None, render_mesh_budget: int = 0):
        import pybullet as p

        from sim_bridge.core import egl

        self.info = None
        if renderer == "opengl":
            self.client, self.info = egl.connect(log_path)
        else:
            self.client = p.connect(p.DIRECT)
        self._log_path = log_path
        self.shapes: SimWorld | None = None
        try:
            self.world = SimWorld(spec, client=self.client, render_mesh_budget=render_mesh_budget)
            if self.info is not None:
                self.shapes = SimWorld(spec, render_mesh_budget=render_mesh_budget)
        except Exception:
            self.close()
            raise

    @property
    def shapes_client(self) -> int | None:
        return None if self.shapes is None else self.shapes.client

    def replay(self, ops) -> None:
        self.world.replay(ops)
        if self.shapes is not None:
            self.shapes.replay(ops)

    def soft_colours(self) -> dict[int, tuple]:
        """Soft body → its colour (OpenGL draws soft bodies without it; the camera paints them)."""
        if self.info is None:
            return {}
        return {
            obj.root: tuple(obj.config.params.rgba)
            for obj in self.world.scene.objects.values()
            if obj.soft and obj.config is not None and hasattr(obj.config.params, "rgba")
        }

    def close(self) -> None:
        import pybullet as p

        from sim_bridge.core.egl import redirect_stdio

        if self.shapes is not None:
            self.shapes.close()
            self.shapes = None
        if p.isConnected(self.client):
            with redirect_stdio(self._log_path if self.info else None):  # the plugin's goodbye
                p.disconnect(self.client)


def _serve(conn, spec, camera: CameraSpec, renderer: str, log_path: str | None) -> None:
    from sim_bridge.core.egl import redirect_stdio

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the owner's; it stops the worker (or the pipe closes)
    try:
        os.nice(WORKER_NICENESS)
    except OSError:
        pass
    _keep_freed_memory()
    try:
        mirror = _Mirror(spec, renderer, log_path, camera.render_mesh_budget)
        conn.send(("renderer", mirror.info.describe() if mirror.info else "TinyRenderer"))
        camera_ = PybulletCamera(
            camera.intrinsics,
            camera.near_m,
            camera.far_m,
            renderer=renderer,
            segmentation=camera.segmentation,
            depth_bits=mirror.info.depth_bits if mirror.info else 16,
        )
        camera_.shapes_client = mirror.shapes_client
        with redirect_stdio(log_path if mirror.info else None):  # first frame: shaders, driver chatter
            camera_.render(mirror.client, camera.T_world_optical, mirror.soft_colours())
    except Exception as exc:  # noqa: BLE001 - sent to the owner, who reports it
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", None))
    while True:
        try:
            request = conn.recv()
        except EOFError:
            break
        kind = request[0]
        if kind == "stop":
            break
        try:
            if kind == "reset":
                mirror.close()
                mirror = _Mirror(request[1], renderer, log_path, camera.render_mesh_budget)
                camera_.shapes_client = mirror.shapes_client
                conn.send(("ok", None))
            elif kind == "render":
                _, snapshot, ops, T_world_optical, segmentation = request
                if ops:
                    mirror.replay(ops)
                mirror.world.apply_snapshot(snapshot)
                frame = camera_.render(mirror.client, T_world_optical, mirror.soft_colours(), segmentation)
                conn.send(("frame", frame))
        except Exception:  # noqa: BLE001 - the owner logs it and carries on
            conn.send(("error", traceback.format_exc(limit=3)))
    mirror.close()


def _keep_freed_memory() -> None:
    import ctypes

    m_trim_threshold, m_mmap_threshold = -1, -3
    try:
        libc = ctypes.CDLL(None)
        libc.mallopt(m_mmap_threshold, 32 << 20)  # glibc's largest on 64 bits
        libc.mallopt(m_trim_threshold, _MALLOC_KEEP_BYTES)
    except (OSError, AttributeError):
        pass  # not glibc: its own allocator's habits


class RenderWorker:
    """Owner side: start the worker, then ``render(snapshot, ops, T)`` → :class:`RgbdFrame`.

    After start: ``renderer`` is the one that runs (``opengl`` or ``tiny``), ``description`` says
    what renders (e.g. the OpenGL driver), ``fallback`` why ``auto`` ended on TinyRenderer (else None).
    """

    def __init__(self, spec, camera: CameraSpec, renderer: str = "auto", timeout_s: float = 120.0):
        if renderer not in RENDERER_CHOICES:
            raise ValueError(f"renderer must be one of {', '.join(RENDERER_CHOICES)}, got {renderer!r}")
        self.camera = camera
        self.fallback: str | None = None
        self._lock = threading.Lock()  # one exchange on the pipe at a time (camera loop, scene reset)
        self._queued: list[float] = []
        fd, self._log_path = tempfile.mkstemp(prefix="sim-render-", suffix=".log")
        os.close(fd)
        self._proc = None
        if renderer in ("auto", "opengl"):
            try:
                self._start(spec, "opengl", timeout_s)
                return
            except RuntimeError as exc:
                self._stop_process()
                if renderer == "opengl":
                    self._remove_log()
                    raise RuntimeError(f"renderer opengl: {exc}") from None
                self.fallback = str(exc)
        try:
            self._start(spec, "tiny", timeout_s)
        except RuntimeError:
            self._stop_process()
            self._remove_log()
            raise

    @property
    def summary(self) -> str:
        """One line for the log: which renderer runs, and why when it is not the one asked for."""
        if self.fallback:
            return f"camera renderer: tiny (TinyRenderer; OpenGL through EGL did not start: {self.fallback})"
        return f"camera renderer: {self.renderer} ({self.description})"

    def _start(self, spec, renderer: str, timeout_s: float) -> None:
        ctx = mp.get_context("spawn")  # never fork a process that holds DDS participants
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(
            target=_serve, args=(child, spec, self.camera, renderer, self._log_path), daemon=True, name="sim-render"
        )
        self._proc.start()
        child.close()
        self.renderer = renderer
        self.description = self._reply(timeout_s, "renderer")
        self._reply(timeout_s, "ready")

    def _reply(self, timeout_s: float, expected: str):
        try:
            if not self._conn.poll(timeout_s):
                raise RuntimeError(f"render worker gave no answer within {timeout_s:.0f} s")
            kind, payload = self._conn.recv()
        except (EOFError, ConnectionError):
            raise RuntimeError(self._death()) from None
        if kind == "error":
            raise RuntimeError(f"render worker: {payload}")
        if kind != expected:
            raise RuntimeError(f"render worker: expected {expected!r}, got {kind!r}")
        return payload

    def _death(self) -> str:
        """Why the worker went: its exit status and the last line it printed (the EGL plugin's reason)."""
        self._proc.join(timeout=5.0)
        try:
            with open(self._log_path, errors="replace") as f:
                lines = [line.strip() for line in f if line.strip()]
        except OSError:
            lines = []
        said = f": {lines[-1]}" if lines else ""
        return f"render worker exited (status {self._proc.exitcode}){said}"

    def render(
        self, snapshot, ops, T_world_optical: np.ndarray, timeout_s: float = 30.0, segmentation: bool | None = None
    ) -> RgbdFrame:
        """The frame of ``snapshot`` (after the ``ops`` since the last request), waiting for it.
        ``segmentation``: whether it gets the segmentation ids (None: ``CameraSpec.segmentation``)."""
        with self._lock:
            self._drain(timeout_s)
            self._conn.send(("render", snapshot, list(ops), np.asarray(T_world_optical), segmentation))
            return self._reply(timeout_s, "frame")

    def exchange(
        self, snapshot, ops, T_world_optical: np.ndarray, timeout_s: float = 30.0, segmentation: bool | None = None
    ):
        """Pipelined :meth:`render`: queue ``snapshot``'s frame and return the one queued before it, as
        (its snapshot's ``time_s``, frame); None on the first call.  The worker renders the next frame
        while the caller publishes this one."""
        with self._lock:
            self._conn.send(("render", snapshot, list(ops), np.asarray(T_world_optical), segmentation))
            self._queued.append(snapshot.time_s)
            if len(self._queued) < 2:
                return None
            return self._queued.pop(0), self._reply(timeout_s, "frame")

    def _drain(self, timeout_s: float) -> None:
        while self._queued:  # frames of exchange() nobody will take any more
            self._queued.pop(0)
            self._reply(timeout_s, "frame")

    def reset(self, spec, timeout_s: float = 120.0) -> None:
        with self._lock:
            self._drain(timeout_s)
            self._conn.send(("reset", spec))
            self._reply(timeout_s, "ok")

    def _stop_process(self) -> None:
        if self._proc is None:
            return
        try:
            self._conn.send(("stop",))
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=2.0)
        self._conn.close()
        self._proc = None

    def _remove_log(self) -> None:
        try:
            os.unlink(self._log_path)
        except OSError:
            pass

    def close(self) -> None:
        self._stop_process()
        self._remove_log()

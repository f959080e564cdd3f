"""Camera rendering in a separate process, on a mirror of the simulated world.

pybullet keeps the GIL while ``getCameraImage`` runs (about 140 ms for 640x480 with the TINY
renderer here), which would stall the physics loop and the 100 Hz joint states of the node
that owns the world.  So a worker process builds the same world from the same
:class:`~sim_bridge.core.world.WorldSpec` (same body ids), and for each frame receives a
:class:`~sim_bridge.core.world.WorldSnapshot` (plus any spawn/remove since the last one),
applies it and renders; the owner waits on a pipe, which releases the GIL.
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
from dataclasses import dataclass

import numpy as np

from contact_common.conversions import Intrinsics
from sim_bridge.core.camera import PybulletCamera, RgbdFrame
from sim_bridge.core.world import SimWorld


@dataclass(frozen=True)
class CameraSpec:
    intrinsics: Intrinsics
    T_world_optical: np.ndarray
    near_m: float = 0.05
    far_m: float = 6.0


def _serve(conn, spec, camera: CameraSpec) -> None:
    try:
        world = SimWorld(spec)
        renderer = PybulletCamera(camera.intrinsics, near=camera.near_m, far=camera.far_m)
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
                world.close()
                world = SimWorld(request[1])
                conn.send(("ok", None))
            elif kind == "render":
                _, snapshot, ops, T_world_optical = request
                if ops:
                    world.replay(ops)
                world.apply_snapshot(snapshot)
                frame = renderer.render(world.client, T_world_optical)
                conn.send(("frame", frame))
        except Exception:  # noqa: BLE001 - the owner logs it and carries on
            conn.send(("error", traceback.format_exc(limit=3)))
    world.close()


class RenderWorker:
    """Owner side: start the worker, then ``render(snapshot, ops, T)`` → :class:`RgbdFrame`."""

    def __init__(self, spec, camera: CameraSpec, timeout_s: float = 120.0):
        ctx = mp.get_context("spawn")  # never fork a process that holds DDS participants
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_serve, args=(child, spec, camera), daemon=True, name="sim-render")
        self._proc.start()
        child.close()
        self.camera = camera
        self._reply(timeout_s, "ready")

    def _reply(self, timeout_s: float, expected: str):
        if not self._conn.poll(timeout_s):
            raise RuntimeError(f"render worker gave no answer within {timeout_s:.0f} s")
        kind, payload = self._conn.recv()
        if kind == "error":
            raise RuntimeError(f"render worker: {payload}")
        if kind != expected:
            raise RuntimeError(f"render worker: expected {expected!r}, got {kind!r}")
        return payload

    def render(self, snapshot, ops, T_world_optical: np.ndarray, timeout_s: float = 30.0) -> RgbdFrame:
        self._conn.send(("render", snapshot, list(ops), np.asarray(T_world_optical)))
        return self._reply(timeout_s, "frame")

    def reset(self, spec, timeout_s: float = 120.0) -> None:
        self._conn.send(("reset", spec))
        self._reply(timeout_s, "ok")

    def close(self) -> None:
        try:
            self._conn.send(("stop",))
        except (BrokenPipeError, OSError):
            pass
        self._proc.join(timeout=5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(timeout=2.0)
        self._conn.close()

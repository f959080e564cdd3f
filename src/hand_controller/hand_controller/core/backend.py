"""What a robot must offer to be driven by ``hand_controller.driver_interface.DriverInterface``.

A backend is the robot-specific end of a driver: the Dynamixel bus of the LEAP Hand, the Flexiv RDK,
the Kinova API, a pybullet body, or :class:`FirstOrderJoints` (a mock, like ros2_control's mock
components). It knows joints by URDF name and nothing about ROS:

- ``read() -> JointStateSample``: the latest measured state. Called at the joint-state rate and at the
  control rate, so it should be cheap (a bus driver polls in its own loop, or reads one SYNC_READ).
- ``command(positions, velocities=None)``: new position set-points (joint name → value) for some or all
  joints, with optional velocity feed-forward. Joints not named keep their last set-point.
- ``hold()``: stop every joint where it is now (the e-stop path): the backend commands its measured
  positions (or engages brakes) and keeps them until the next ``command``.

Exceptions from a backend are treated as a hardware fault by the driver interface.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from contact_description import JointLimit, limit_array


@dataclass(frozen=True)
class JointStateSample:
    """Measured state of the backend's joints. ``stamp``: anything ``contact_common.conversions.to_stamp``
    takes (int ns, float s, ``builtin_interfaces/Time``), or ``None`` for "now" on the node's clock.
    ``velocity``/``effort`` may be empty when the hardware does not measure them."""

    names: tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray
    stamp: Any = None

    def positions_of(self, names: Sequence[str]) -> np.ndarray:
        index = {n: i for i, n in enumerate(self.names)}
        return np.array([self.position[index[n]] for n in names])

    def velocities_of(self, names: Sequence[str]) -> np.ndarray | None:
        if len(self.velocity) != len(self.names):
            return None
        index = {n: i for i, n in enumerate(self.names)}
        return np.array([self.velocity[index[n]] for n in names])


@runtime_checkable
class DriverBackend(Protocol):
    """The three calls a driver interface makes on a robot (see the module docstring)."""

    def read(self) -> JointStateSample: ...

    def command(self, positions: Mapping[str, float], velocities: Mapping[str, float] | None = None) -> None: ...

    def hold(self) -> None: ...


class FirstOrderJoints:
    """A deterministic mock robot: each joint follows its position set-point as a first-order lag.

    ``dq/dt = (q_cmd - q) / time_constant_s``, clipped to the joint's velocity limit, integrated in
    sub-steps of at most ``max_step_s`` of the injected ``clock`` (so the same clock readings give the
    same states); positions stay inside the joint limits. Velocity feed-forward is accepted and ignored,
    so a larger ``time_constant_s`` makes the mock lag its trajectory by about ``velocity * time_constant_s``
    (how the tests provoke path-tolerance violations). ``effort`` reports ``stiffness * (q_cmd - q)``.
    """

    def __init__(
        self,
        joint_names: Sequence[str],
        limits: Mapping[str, JointLimit] | None = None,
        *,
        initial_positions: Mapping[str, float] | None = None,
        time_constant_s: float = 0.02,
        stiffness: float = 1.0,
        max_step_s: float = 0.001,
        clock: Callable[[], float] = time.monotonic,
    ):
        if time_constant_s < 0.0:
            raise ValueError(f"time_constant_s must be >= 0, got {time_constant_s}")
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        self._limits = dict(limits or {})
        self._lower = limit_array(self._limits, self.joint_names, "lower")
        self._upper = limit_array(self._limits, self.joint_names, "upper")
        self._vmax = limit_array(self._limits, self.joint_names, "velocity")
        initial = dict(initial_positions or {})
        unknown = set(initial) - set(self.joint_names)
        if unknown:
            raise ValueError(f"initial positions for unknown joints: {', '.join(sorted(unknown))}")
        # Default start: 0, moved inside the limits when 0 is outside them.
        q0 = np.array([float(initial.get(name, 0.0)) for name in self.joint_names])
        self._q = np.clip(q0, self._lower, self._upper)
        self._v = np.zeros(n)
        self._q_cmd = self._q.copy()
        self.time_constant_s = float(time_constant_s)
        self.stiffness = float(stiffness)
        self.max_step_s = float(max_step_s)
        self._clock = clock
        self._t = clock()
        self._index = {name: i for i, name in enumerate(self.joint_names)}

    def _advance(self) -> None:
        now = self._clock()
        dt_total = now - self._t
        if dt_total <= 0.0:
            return
        self._t = now
        steps = max(1, math.ceil(dt_total / self.max_step_s))
        dt = dt_total / steps
        for _ in range(steps):
            # max(tau, dt): explicit Euler stays stable (and tau = 0 means "reach the set-point in one step").
            v = (self._q_cmd - self._q) / max(self.time_constant_s, dt)
            v = np.clip(v, -self._vmax, self._vmax)
            self._q = np.clip(self._q + v * dt, self._lower, self._upper)
            self._v = v

    def read(self) -> JointStateSample:
        self._advance()
        return JointStateSample(
            self.joint_names, self._q.copy(), self._v.copy(), self.stiffness * (self._q_cmd - self._q)
        )

    def command(self, positions: Mapping[str, float], velocities: Mapping[str, float] | None = None) -> None:
        self._advance()
        for name, value in positions.items():
            i = self._index[name]  # KeyError for an unknown joint: a bug in the caller
            self._q_cmd[i] = min(max(float(value), self._lower[i]), self._upper[i])

    def hold(self) -> None:
        self._advance()
        self._q_cmd = self._q.copy()

"""The LEAP Hand's Dynamixel bus as a ``DriverBackend`` (ROS-free; ``driver_node backend:=leap_dynamixel``).

:class:`LeapHandBackend` wraps a :class:`~hand_controller.drivers.dynamixel_hand.DynamixelHand`:

- One bus thread owns the bus. It reads the hand's state (one SYNC_READ) at ``poll_rate_hz`` and keeps the
  latest sample, so ``read()`` — called by the driver at its joint-state and control rates — costs nothing
  on the bus.
- ``command()`` and ``hold()`` never wait for the bus: they check the targets (unknown joints and
  non-finite targets raise at once; targets outside a joint's configured limits are clipped, as the hand
  does) and hand them to the bus thread, which sends them (one SYNC_WRITE, the latest target per joint)
  before anything else: at once when the bus is idle, else as soon as the exchange on the wire ends, and
  always before the next poll. A driver's control loop calling ``command()`` is therefore never held by a
  SYNC_READ in flight (which on a slow bus lasts up to the reply deadline); commanding synchronously, a
  streamed trajectory's control steps each waited for the poll's reply, and the watchdog's hold with them.
  Velocities are ignored (position control, no profile).
- Effort is capped by the motors themselves: current-based position control with the Goal Current and
  Current Limit of ``config/hands/leap_hand_dynamixel.yaml`` (:attr:`effort_limits_A`). ``effort`` in the
  samples is motor current in A, not N·m.
- A bus failure (unplugged U2D2, silent bus, corrupted replies beyond the retries, a motor's hardware
  error; a failed goal write too, which the bus thread reports this way) is latched: every later
  ``read()``/``command()`` raises it, naming the port, so the driver e-stops and refuses goals, until
  :meth:`recover` (the driver's ``~/enable``) reconnects when the hand is disconnected, reads the hand
  again and clears it. While latched, the bus thread polls no more but still sends ``hold()``'s goals to a
  hand that is connected. A corrupted reply that a retry fixes is no error.
- A sample older than ``stale_after_s`` (default 1 s: a poll thread stuck without an error; a bus that
  does not answer fails faster, by the hand's own timeouts) raises too.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Mapping

import numpy as np

from hand_controller.core.backend import JointStateSample
from hand_controller.drivers.dynamixel_hand import DynamixelHand, HandBusError, HandState

log = logging.getLogger(__name__)

MIN_POLL_RATE_HZ = 100.0


class LeapHandBackend:
    """The hand behind a driver interface. Owns ``hand`` (closed by :meth:`close`)."""

    def __init__(
        self,
        hand: DynamixelHand,
        *,
        poll_rate_hz: float = 200.0,
        stale_after_s: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not poll_rate_hz >= MIN_POLL_RATE_HZ:
            raise ValueError(f"poll_rate_hz must be >= {MIN_POLL_RATE_HZ:g} Hz, got {poll_rate_hz}")
        self.hand = hand
        self.joint_names = tuple(hand.joint_names)
        self.poll_rate_hz = float(poll_rate_hz)
        self.stale_after_s = float(stale_after_s)
        self._clock = clock
        self._lock = threading.Lock()
        self._sample: JointStateSample | None = None
        self._sample_t = -float("inf")
        self._error: HandBusError | None = None
        self._pending: dict[str, float] = {}  # goal positions for the bus thread to send [rad], latest per joint
        self.polls = 0
        self.writes = 0
        self._poll_once()  # a first sample before the driver asks (it reads in its constructor)
        if self._error is not None:
            raise self._error
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread = threading.Thread(target=self._bus_loop, name=f"leap-bus {hand.port_name}", daemon=True)
        self._thread.start()

    @property
    def port(self) -> str:
        return self.hand.port_name

    @property
    def effort_limits_A(self) -> dict[str, float]:
        """Per joint, the current the motors may use (Goal Current; Current Limit is their ceiling), in A."""
        return {m.joint: m.goal_current_mA / 1000.0 for m in self.hand.config.motors}

    # -- DriverBackend -------------------------------------------------------------------------------------

    def read(self) -> JointStateSample:
        with self._lock:
            if self._error is not None:
                raise self._error
            sample, age = self._sample, self._clock() - self._sample_t
        if sample is None or age > self.stale_after_s:
            raise HandBusError(f"LEAP hand bus on {self.port}: no state for {age:.3f} s (poll thread stalled)")
        return sample

    def command(self, positions: Mapping[str, float], velocities: Mapping[str, float] | None = None) -> None:
        with self._lock:
            if self._error is not None:
                raise self._error
        self._queue(self.hand.clip_targets(positions))

    def hold(self) -> None:
        """Goal = the last measured positions, queued like :meth:`command` (also while an error is latched);
        nothing can be sent on a disconnected bus (the motors, if powered, keep their last goal)."""
        with self._lock:
            sample = self._sample
        if sample is None or not self.hand.connected:
            log.debug("hold: the hand on %s is disconnected; nothing sent", self.port)
            return
        self._queue(self.hand.clip_targets(dict(zip(sample.names, sample.position.tolist(), strict=True))))

    def recover(self) -> None:
        """Reconnect if the hand is disconnected (re-opening the port, re-configuring the motors, torque back
        on holding the present position), read it, and clear the latched error. Raises HandBusError."""
        with self._lock:
            self._pending.clear()  # goals from before the fault are not sent after it
        if not self.hand.connected:
            log.info("reconnecting the LEAP hand on %s", self.port)
            self.hand.reconnect()
        state = self.hand.read_state()  # raises if the bus is still bad
        with self._lock:
            self._store(state)
            self._error = None
        self._wake.set()

    def close(self) -> None:
        self._stop.set()
        self._wake.set()
        self._thread.join(timeout=2.0)
        self.hand.close()

    # -- the bus thread ------------------------------------------------------------------------------------

    def _queue(self, commanded: Mapping[str, float]) -> None:
        if not commanded:
            return
        with self._lock:
            self._pending.update(commanded)
        self._wake.set()

    def _latch(self, exc: HandBusError) -> None:
        with self._lock:
            if self._error is None:
                self._error = exc

    def _store(self, state: HandState) -> None:
        names = self.joint_names
        self._sample = JointStateSample(
            names,
            np.array([state.positions[j] for j in names]),
            np.array([state.velocities[j] for j in names]),
            np.array([state.efforts[j] for j in names]),
            stamp=time.time_ns(),  # the measurement time on the system clock (the node's clock)
        )
        self._sample_t = self._clock()
        self.polls += 1

    def _poll_once(self) -> None:
        try:
            state = self.hand.read_state()
        except HandBusError as exc:
            self._latch(exc)
            return
        with self._lock:
            if self._error is None:  # a write may have failed meanwhile; that error stands
                self._store(state)

    def _write_pending(self) -> None:
        with self._lock:
            pending, self._pending = self._pending, {}
        if not pending:
            return
        try:
            self.hand.write_clipped(pending)
        except HandBusError as exc:
            self._latch(exc)
            return
        self.writes += 1

    def _bus_loop(self) -> None:
        """Send queued goals first, then poll at ``poll_rate_hz``; wait for whichever comes next."""
        period = 1.0 / self.poll_rate_hz
        next_t = time.monotonic()
        while not self._stop.is_set():
            self._write_pending()
            with self._lock:
                failed = self._error is not None
            if failed:  # nothing to poll until recover(); the error is what read() reports
                self._wake.wait()
                self._wake.clear()
                next_t = time.monotonic()
                continue
            now = time.monotonic()
            if now >= next_t:
                self._poll_once()
                next_t += period
                if next_t < time.monotonic() - period:  # fell behind (a slow bus): do not try to catch up
                    next_t = time.monotonic()
                continue  # goals queued during the read go out before the wait
            self._wake.wait(next_t - now)
            self._wake.clear()
        self._write_pending()  # what was commanded last before close()

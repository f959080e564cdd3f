"""The LEAP Hand's driver core: 16 Dynamixel XC330 motors on a U2D2, Protocol 2.0, through dynamixel-sdk.

ROS-free; a node wraps it. Joints are addressed by URDF joint name everywhere: the motor ID of each joint
is configuration (``config/hands/leap_hand_dynamixel.yaml``), never a list index.

Angles: URDF angle = sign * (ticks - zero_ticks) * 2π/4096. With the LEAP defaults (zero_ticks 2048,
sign +1) this is LEAP's "URDF angle = motor angle - π" (motor angle = ticks * 2π/4096, 2048 = straight
finger = URDF 0).

Per cycle, one ``read_state()`` is one SYNC_READ of Present Current/Velocity/Position (addresses 126..135,
one instruction packet, one status packet per motor) and one ``write_positions()`` is one SYNC_WRITE of
Goal Position (one packet, no status), so a node can run both at 100 Hz and more.

Failures raise :class:`HandBusError` with a message that names the port, the motors (ID and joint) and
what was being done. A timeout or a failing port marks the hand disconnected: every later call is refused
until :meth:`DynamixelHand.reconnect`. Corrupted status packets (bad CRC) are retried
``corrupt_retries`` times before failing; a motor's Hardware Error Status is raised as
:class:`HandHardwareError`, which carries the state that was read with it.
"""

from __future__ import annotations

import logging
import math
import os
import select
import struct
import termios
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any, NamedTuple

import dynamixel_sdk as dxl

from contact_geometry.config import ConfigError, check_keys, from_dict, load_yaml

log = logging.getLogger(__name__)

TICKS_PER_REV = 4096
RAD_PER_TICK = 2.0 * math.pi / TICKS_PER_REV
RPM_TO_RAD_S = 2.0 * math.pi / 60.0
CURRENT_BASED_POSITION_MODE = 5
MAX_MOTOR_ID = 252
MAX_GAIN = 16383

# X-series control table (XC330, XM430, XL330 share it).
ADDR_RETURN_DELAY_TIME = 9  # 1 byte, EEPROM, 2 µs units
ADDR_OPERATING_MODE = 11  # 1 byte, EEPROM
ADDR_CURRENT_LIMIT = 38  # 2 bytes, EEPROM
ADDR_TORQUE_ENABLE = 64  # 1 byte
ADDR_HARDWARE_ERROR_STATUS = 70  # 1 byte, read-only
ADDR_POSITION_D_GAIN = 80  # 2 bytes
ADDR_POSITION_I_GAIN = 82  # 2 bytes
ADDR_POSITION_P_GAIN = 84  # 2 bytes
ADDR_GOAL_CURRENT = 102  # 2 bytes
ADDR_PROFILE_VELOCITY = 112  # 4 bytes, velocity units
ADDR_GOAL_POSITION = 116  # 4 bytes, signed
ADDR_PRESENT_CURRENT = 126  # 2 bytes, signed
ADDR_PRESENT_VELOCITY = 128  # 4 bytes, signed
ADDR_PRESENT_POSITION = 132  # 4 bytes, signed
STATE_LENGTH = ADDR_PRESENT_POSITION + 4 - ADDR_PRESENT_CURRENT  # 10: current, velocity, position in one read
_STATE_BLOCK = struct.Struct("<hii")  # Present Current (int16), Present Velocity (int32), Present Position (int32)

HARDWARE_ERROR_BITS = {
    0x01: "input voltage out of range",
    0x04: "overheating",
    0x08: "motor encoder fault",
    0x10: "electrical shock",
    0x20: "overload",
}
_ALERT = 0x80

_BAUD_RATES = (9600, 19200, 38400, 57600, 115200, 230400, 460800, 500000, 576000, 921600, 1000000, 1152000,
               2000000, 2500000, 3000000, 3500000, 4000000)  # what dynamixel-sdk's PortHandler accepts


class HandBusError(RuntimeError):
    """The hand's bus failed: no reply, corrupted replies, a port that vanished, or a motor's error status."""


class HandHardwareError(HandBusError):
    """One or more motors report Hardware Error Status bits (they usually also drop torque until rebooted).

    ``errors`` maps joint name to the raw status bits; ``state`` is the :class:`HandState` read with the
    alert when the error came from ``read_state()`` (the readings are valid), else ``None``.
    """

    def __init__(self, message: str, errors: dict[str, int], state: HandState | None = None) -> None:
        super().__init__(message)
        self.errors = errors
        self.state = state


def describe_hardware_error(bits: int) -> str:
    names = [name for bit, name in HARDWARE_ERROR_BITS.items() if bits & bit]
    unknown = bits & ~sum(HARDWARE_ERROR_BITS)
    if unknown:
        names.append(f"unknown bits 0x{unknown:02X}")
    return ", ".join(names) or "none"


@dataclass(frozen=True)
class MotorConfig:
    """One joint's motor. Angles are URDF joint angles (rad); currents in mA; gains in register units."""

    joint: str
    id: int
    lower_rad: float
    upper_rad: float
    zero_ticks: int = 2048
    sign: int = 1
    current_limit_mA: int = 550
    goal_current_mA: int = 350
    profile_velocity_rad_s: float = 0.0  # 0: no profile, the motor goes at its own speed
    position_p_gain: int = 600
    position_i_gain: int = 0
    position_d_gain: int = 200

    def __post_init__(self) -> None:
        where = f"joint {self.joint!r} (motor {self.id})"
        if not 0 <= self.id <= MAX_MOTOR_ID:
            raise ValueError(f"{where}: motor ID must be in 0..{MAX_MOTOR_ID}")
        if self.sign not in (1, -1):
            raise ValueError(f"{where}: sign must be +1 or -1, not {self.sign}")
        if not self.lower_rad < self.upper_rad:
            raise ValueError(f"{where}: lower_rad {self.lower_rad} must be below upper_rad {self.upper_rad}")
        for q in (self.lower_rad, self.upper_rad):
            # On power-up the position is read within one turn, so targets beyond it could not be reached safely.
            if not 0 <= self.ticks(q) < TICKS_PER_REV:
                raise ValueError(f"{where}: limit {q} rad maps to {self.ticks(q)} ticks, outside one turn "
                                 f"(0..{TICKS_PER_REV - 1}); check zero_ticks and sign")
        if not 0 <= self.goal_current_mA <= self.current_limit_mA:
            raise ValueError(f"{where}: goal_current_mA {self.goal_current_mA} must be in 0..current_limit_mA "
                             f"({self.current_limit_mA})")
        if self.profile_velocity_rad_s < 0:
            raise ValueError(f"{where}: profile_velocity_rad_s must be >= 0 (0 = no profile)")
        for name in ("position_p_gain", "position_i_gain", "position_d_gain"):
            if not 0 <= getattr(self, name) <= MAX_GAIN:
                raise ValueError(f"{where}: {name} must be in 0..{MAX_GAIN}")

    def ticks(self, angle_rad: float) -> int:
        return self.zero_ticks + self.sign * round(angle_rad / RAD_PER_TICK)

    def angle(self, ticks: int) -> float:
        return self.sign * (ticks - self.zero_ticks) * RAD_PER_TICK

    def clip(self, angle_rad: float) -> float:
        return min(max(angle_rad, self.lower_rad), self.upper_rad)


@dataclass(frozen=True)
class HandConfig:
    """The bus and its motors. ``from_yaml`` reads the format of ``config/hands/leap_hand_dynamixel.yaml``."""

    motors: tuple[MotorConfig, ...]
    baud_rate: int = 4_000_000
    model_number: int | None = 1200  # XC330-M288-T; a motor reporting another is warned about
    return_delay_time_us: int | None = 0  # None: leave the motors' setting alone
    corrupt_retries: int = 2
    timeout_retries: int = 1
    # How long a status packet may take, as dynamixel-sdk counts it: 2 x this + 2 ms + the transfer time.
    # 16 ms is the FTDI adapter's default latency timer (what the SDK assumes); a bus answered by another
    # process (an emulator, a network bridge) on a busy machine needs more.
    latency_timer_ms: float = 16.0
    torque_on_start: bool = True
    torque_off_on_close: bool = True
    current_unit_mA: float = 1.0  # XC330: 1 mA per unit of Present/Goal Current
    velocity_unit_rpm: float = 0.229

    def __post_init__(self) -> None:
        object.__setattr__(self, "motors", tuple(self.motors))
        if not self.motors:
            raise ValueError("a hand needs at least one motor")
        for attr in ("joint", "id"):
            values = [getattr(m, attr) for m in self.motors]
            duplicates = sorted({v for v in values if values.count(v) > 1}, key=str)
            if duplicates:
                raise ValueError(f"duplicate motor {attr}s in the hand config: {duplicates}")
        if self.baud_rate not in _BAUD_RATES:
            raise ValueError(f"baud_rate {self.baud_rate} is not one dynamixel-sdk supports: {_BAUD_RATES}")
        if self.corrupt_retries < 0 or self.timeout_retries < 0:
            raise ValueError("corrupt_retries and timeout_retries must be >= 0")
        if not (math.isfinite(self.latency_timer_ms) and self.latency_timer_ms > 0):
            raise ValueError(f"latency_timer_ms must be a positive number of milliseconds, got {self.latency_timer_ms}")
        if self.return_delay_time_us is not None and not 0 <= self.return_delay_time_us <= 508:
            raise ValueError("return_delay_time_us must be in 0..508 (2 µs steps)")

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(m.joint for m in self.motors)

    def motor(self, joint: str) -> MotorConfig:
        for m in self.motors:
            if m.joint == joint:
                return m
        raise KeyError(f"no joint {joint!r} in the hand config (joints: {list(self.joint_names)})")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], where: str = "hand config") -> HandConfig:
        """The hand's settings, ``motor_defaults`` (any motor key) and ``joints`` (URDF joint name → motor keys,
        over the defaults); every key checked, by :func:`contact_geometry.config.from_dict`."""
        if not isinstance(data, Mapping):
            raise ConfigError(f"{where}: must be a mapping, got {type(data).__name__}")
        data = dict(data)
        defaults = data.pop("motor_defaults", None) or {}
        joints = data.pop("joints", None)
        if not joints or not isinstance(joints, Mapping):
            raise ConfigError(f"{where}: 'joints' (URDF joint name -> motor settings) is missing or empty")
        motor_keys = [f.name for f in fields(MotorConfig) if f.name != "joint"]
        check_keys(defaults, motor_keys, f"{where}: motor_defaults")
        motors = []
        for name, spec in joints.items():
            spec = spec or {}
            check_keys(spec, motor_keys, f"{where}: joints.{name}")
            motors.append(from_dict(MotorConfig, {**defaults, **spec}, f"{where}: joints.{name}",
                                    given={"joint": str(name)}))
        return from_dict(cls, data, where, given={"motors": tuple(motors)})

    @classmethod
    def from_yaml(cls, path: str | os.PathLike[str]) -> HandConfig:
        return cls.from_dict(load_yaml(path, "hand config") or {}, str(path))


class _PortHandler(dxl.PortHandler):
    """dynamixel-sdk's port with the reply deadline of :attr:`HandConfig.latency_timer_ms` instead of its
    module constant (``LATENCY_TIMER = 16``); the formula is the SDK's.

    Reads wait for the line: the SDK opens the port non-blocking (pyserial ``timeout=0``) and its receive loop
    (``rxPacket``) calls :meth:`readPort` until a status packet is whole or the packet deadline passes, without
    sleeping — a thread spinning on the CPU and the GIL for as long as a reply takes (up to the deadline).
    Here a read that finds nothing waits in ``select`` for the next byte, at most until the deadline, so the
    loop turns once per arrival of bytes and the driver's other threads (its ROS executor) keep running.
    """

    def __init__(self, port_name: str, latency_timer_ms: float) -> None:
        super().__init__(port_name)
        self.latency_timer_ms = float(latency_timer_ms)

    def setPacketTimeout(self, packet_length: int) -> None:
        self.packet_start_time = self.getCurrentTime()
        self.packet_timeout = self.tx_time_per_byte * packet_length + self.latency_timer_ms * 2.0 + 2.0

    def readPort(self, length: int) -> bytes:
        data = self.ser.read(length)
        if data or length <= 0:
            return data
        wait_ms = self.packet_timeout - self.getTimeSinceStart()  # packet_timeout is 0 once it has fired
        if wait_ms > 0:
            select.select([self.ser.fileno()], [], [], wait_ms / 1000.0)
            data = self.ser.read(length)
        return data


class HandState(NamedTuple):
    """Keyed by joint name: positions (rad, URDF convention), velocities (rad/s), efforts (motor current, A)."""

    positions: dict[str, float]
    velocities: dict[str, float]
    efforts: dict[str, float]


class DynamixelHand:
    """The hand on one serial port. Construction opens the port, pings every motor, configures current-based
    position control and (``torque_on_start``) enables torque holding the present position.

    Thread-safe: the node may read state and write positions from different threads.
    """

    def __init__(self, port: str, config: HandConfig) -> None:
        self.port_name = port
        self.config = config
        self._motors = config.motors
        self._by_joint = {m.joint: m for m in config.motors}
        self._ph = dxl.PacketHandler(2.0)
        self._lock = threading.RLock()
        self._port: dxl.PortHandler | None = None
        self._connected = False
        self._why_disconnected = "not connected yet"
        self._torque_wanted = config.torque_on_start
        self._clipping: set[str] = set()
        self._clip_lock = threading.Lock()  # clipping warnings; never held across bus I/O
        self._rad_s_per_velocity_unit = config.velocity_unit_rpm * RPM_TO_RAD_S
        with self._lock:
            self._start()

    # -- public interface ------------------------------------------------------------------------------------

    @property
    def connected(self) -> bool:
        return self._connected

    @property
    def joint_names(self) -> tuple[str, ...]:
        return self.config.joint_names

    def read_state(self) -> HandState:
        """Present position/velocity/current of every joint, by one sync read."""
        with self._lock:
            self._require_connected("reading the hand state")
            data, errors = self._sync_read_state()
            positions, velocities, efforts = {}, {}, {}
            for m in self._motors:
                current, velocity, position = _STATE_BLOCK.unpack(bytes(data[m.id]))
                positions[m.joint] = m.angle(position)
                velocities[m.joint] = m.sign * velocity * self._rad_s_per_velocity_unit
                efforts[m.joint] = m.sign * current * self.config.current_unit_mA / 1000.0
            state = HandState(positions, velocities, efforts)
            self._raise_status_errors("reading the hand state", errors, state)
            return state

    def write_positions(self, targets: Mapping[str, float]) -> dict[str, float]:
        """Sends goal positions (URDF rad) for the named joints in one sync write; others keep their goal.

        Targets outside a joint's limits are clipped (warned once each time a joint starts clipping).
        Returns the angles commanded after clipping.
        """
        with self._lock:
            self._require_connected("writing goal positions")
            commanded = self.clip_targets(targets)
            self.write_clipped(commanded)
            return commanded

    def clip_targets(self, targets: Mapping[str, float]) -> dict[str, float]:
        """The goal positions :meth:`write_positions` would send (URDF rad, clipped to the joints' limits and
        warned as there), without touching the bus or waiting for it. Raises KeyError for an unknown joint and
        ValueError for a target that is not finite."""
        unknown = sorted(set(targets) - self._by_joint.keys())
        if unknown:
            raise KeyError(f"unknown joints {unknown} (joints: {list(self.joint_names)})")
        commanded = {}
        with self._clip_lock:
            for joint, target in targets.items():
                q = float(target)
                if not math.isfinite(q):
                    raise ValueError(f"goal position for joint {joint!r} is {q}")
                m = self._by_joint[joint]
                commanded[joint] = m.clip(q)
                if commanded[joint] != q:
                    if joint not in self._clipping:
                        log.warning("joint %r: target %.4f rad clipped to its limits [%.4f, %.4f]",
                                    joint, q, m.lower_rad, m.upper_rad)
                    self._clipping.add(joint)
                else:
                    self._clipping.discard(joint)
        return commanded

    def write_clipped(self, commanded: Mapping[str, float]) -> None:
        """One SYNC_WRITE of goal positions that :meth:`clip_targets` returned (URDF rad, within limits)."""
        with self._lock:
            self._require_connected("writing goal positions")
            if commanded:
                self._sync_write_goal({self._by_joint[j].id: self._by_joint[j].ticks(q) for j, q in commanded.items()})

    def torque(self, on: bool) -> None:
        """Enables (holding the present position, never jumping to an old goal) or disables torque."""
        with self._lock:
            self._require_connected("switching torque")
            self._torque_wanted = on
            self._set_torque(on)

    def reconnect(self, port: str | None = None) -> None:
        """Reopens the port (optionally another one), pings and reconfigures every motor, and restores the
        torque state asked for before the disconnect (motors may have lost power and their RAM settings).
        Torque is off for the moment each motor is reconfigured."""
        with self._lock:
            self._close_port()
            if port is not None:
                self.port_name = port
            self._start()

    def close(self) -> None:
        """Disables torque if ``torque_off_on_close`` (best effort) and closes the port. Idempotent."""
        with self._lock:
            if self._connected and self.config.torque_off_on_close:
                try:
                    self._set_torque(False)
                except HandBusError as e:
                    log.warning("closing the hand: torque off failed: %s", e)
            self._close_port()
            self._why_disconnected = "closed"

    def __enter__(self) -> DynamixelHand:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- start-up --------------------------------------------------------------------------------------------

    def _start(self) -> None:
        port = _PortHandler(self.port_name, self.config.latency_timer_ms)
        try:
            opened = port.openPort() and port.setBaudRate(self.config.baud_rate)
        except (OSError, termios.error) as e:
            raise HandBusError(f"cannot open the hand's serial port {self.port_name}: {e}") from e
        if not opened:
            raise HandBusError(f"cannot open the hand's serial port {self.port_name} at {self.config.baud_rate} baud")
        self._port = port
        self._reader = dxl.GroupSyncRead(port, self._ph, ADDR_PRESENT_CURRENT, STATE_LENGTH)
        for m in self._motors:
            self._reader.addParam(m.id)
        self._writer = dxl.GroupSyncWrite(port, self._ph, ADDR_GOAL_POSITION, 4)
        self._connected = True
        try:
            _warn_about_latency_timer(self.port_name)
            self._ping_all()
            self._configure()
            self._set_torque(self._torque_wanted)
        except BaseException as e:
            self._close_port()
            self._why_disconnected = f"start-up failed: {e}"
            raise
        log.info("LEAP hand on %s: %d motors configured, torque %s", self.port_name, len(self._motors),
                 "on" if self._torque_wanted else "off")

    def _ping_all(self) -> None:
        missing, alerts = [], []
        for m in self._motors:
            (model, _, error), result, corrupt, timeouts = self._exchange("pinging", m, self._ph.ping)
            if result == dxl.COMM_RX_TIMEOUT:
                missing.append(m)
                continue
            if result != dxl.COMM_SUCCESS:
                raise self._comm_failure("pinging", f"motor {m.id} (joint {m.joint!r})", result, corrupt, timeouts)
            if error & _ALERT:
                alerts.append(m)
            if self.config.model_number is not None and model != self.config.model_number:
                log.warning("motor %d (joint %r) reports model number %d, expected %d", m.id, m.joint, model,
                            self.config.model_number)
        if missing:
            if len(missing) == len(self._motors):
                hint = "is the hand powered, the port right and the baud rate the motors' (LEAP: 4 Mbps)?"
            else:
                hint = "check those motors' cables and IDs"
            names = ", ".join(f"ID {m.id} (joint {m.joint!r})" for m in missing)
            raise HandBusError(f"{self._where()}: {len(missing)} of {len(self._motors)} motors do not answer a "
                               f"ping: {names}; {hint}")
        if alerts:
            self._raise_hardware_errors("starting up", alerts, None)

    def _configure(self) -> None:
        cfg = self.config
        for m in self._motors:
            # EEPROM registers can only be written with torque off; written only when they differ, since each
            # start-up would otherwise wear the motors' flash.
            self._write(m, ADDR_TORQUE_ENABLE, 1, 0, "disabling torque")
            if cfg.return_delay_time_us is not None:
                self._write_if_different(m, ADDR_RETURN_DELAY_TIME, 1, cfg.return_delay_time_us // 2,
                                         "return delay time")
            self._write_if_different(m, ADDR_OPERATING_MODE, 1, CURRENT_BASED_POSITION_MODE, "operating mode")
            self._write_if_different(m, ADDR_CURRENT_LIMIT, 2, round(m.current_limit_mA / cfg.current_unit_mA),
                                     "current limit")
            self._write(m, ADDR_POSITION_P_GAIN, 2, m.position_p_gain, "writing position P gain")
            self._write(m, ADDR_POSITION_I_GAIN, 2, m.position_i_gain, "writing position I gain")
            self._write(m, ADDR_POSITION_D_GAIN, 2, m.position_d_gain, "writing position D gain")
            self._write(m, ADDR_GOAL_CURRENT, 2, round(m.goal_current_mA / cfg.current_unit_mA),
                        "writing goal current")
            self._write(m, ADDR_PROFILE_VELOCITY, 4,
                        round(m.profile_velocity_rad_s / self._rad_s_per_velocity_unit), "writing profile velocity")

    def _set_torque(self, on: bool) -> None:
        if on:
            # The goal register may hold a target from before (another program, a previous run): hold here.
            data, errors = self._sync_read_state()
            present = {m.id: _STATE_BLOCK.unpack(bytes(data[m.id]))[2] for m in self._motors}
            self._raise_status_errors("reading positions before enabling torque", errors, None)
            self._sync_write_goal(present)
        failures = []
        for m in self._motors:  # every motor is tried, so that torque off stops as many as possible
            try:
                self._write(m, ADDR_TORQUE_ENABLE, 1, int(on), "enabling torque" if on else "disabling torque")
            except HandBusError as e:
                if not self._connected:
                    raise
                failures.append(e)
        if failures:
            raise failures[0] if len(failures) == 1 else HandBusError("; ".join(str(e) for e in failures))

    # -- transactions ----------------------------------------------------------------------------------------

    def _where(self) -> str:
        return f"LEAP hand bus on {self.port_name}"

    def _require_connected(self, what: str) -> None:
        if not self._connected:
            raise HandBusError(f"{self._where()} is disconnected ({self._why_disconnected}); refusing {what} "
                               f"until reconnect()")

    def _close_port(self) -> None:
        self._connected = False
        if self._port is not None:
            try:
                self._port.closePort()
            except (OSError, termios.error, AttributeError):
                pass  # already gone
            self._port = None

    def _disconnect(self, reason: str) -> HandBusError:
        self._close_port()
        self._why_disconnected = reason
        return HandBusError(f"{self._where()}: {reason}; marked disconnected — check the U2D2's USB cable and the "
                            f"hand's power, then call reconnect()")

    def _call(self, what: str, fn: Callable[..., Any], *args: Any) -> Any:
        """One SDK call; a port that fails underneath (unplugged, vanished) becomes a disconnect."""
        try:
            return fn(self._port, *args)
        except (OSError, termios.error) as e:  # serial.SerialException is an OSError
            if self._port is not None:
                self._port.is_using = False  # the SDK leaves its busy flag set when an exception passes through
            raise self._disconnect(f"the serial port failed while {what} ({e})") from e

    def _drain(self) -> None:
        """Discards the rest of a failed exchange, waiting until the line is quiet (bounded)."""
        start = last = time.monotonic()
        while (now := time.monotonic()) - start < 0.05:
            n = self._call("discarding a failed reply", dxl.PortHandler.getBytesAvailable)
            if n:
                self._call("discarding a failed reply", dxl.PortHandler.readPort, n)
                last = now
            elif now - last > 0.002:
                return
            else:
                time.sleep(0.0002)

    def _retry(self, result: int, corrupt: int, timeouts: int) -> tuple[bool, int, int]:
        if result == dxl.COMM_RX_CORRUPT and corrupt < self.config.corrupt_retries:
            log.debug("corrupted status packet, retrying")
            self._drain()
            return True, corrupt + 1, timeouts
        if result == dxl.COMM_RX_TIMEOUT and timeouts < self.config.timeout_retries:
            log.debug("status packet timed out, retrying")
            self._drain()
            return True, corrupt, timeouts + 1
        return False, corrupt, timeouts

    def _comm_failure(self, what: str, motors: str, result: int, corrupt: int, timeouts: int) -> HandBusError:
        attempts = corrupt + timeouts + 1
        if result == dxl.COMM_RX_TIMEOUT:
            return self._disconnect(f"no status packet from {motors} while {what} ({attempts} attempts)")
        if result == dxl.COMM_RX_CORRUPT:
            return HandBusError(f"{self._where()}: corrupted status packet (bad CRC or truncated) from {motors} "
                                f"while {what}, {attempts} attempts — electrical noise, a loose cable or a wrong baud "
                                f"rate")
        if result == dxl.COMM_TX_FAIL:
            return self._disconnect(f"could not send the instruction packet while {what}")
        return HandBusError(f"{self._where()}: {self._ph.getTxRxResult(result)} ({result}) from {motors} while "
                            f"{what}")

    def _exchange(self, what: str, m: MotorConfig, fn: Callable[..., Any], *args: Any) -> tuple[Any, int, int, int]:
        """An instruction to one motor and its status packet, retried by the policy, for SDK calls that return
        ``(..., result, error)``. Returns the SDK's answer, the last result and the retries of each kind."""
        corrupt = timeouts = 0
        while True:
            out = self._call(what, fn, m.id, *args)
            result = out[-2]
            if result == dxl.COMM_SUCCESS:
                return out, result, corrupt, timeouts
            again, corrupt, timeouts = self._retry(result, corrupt, timeouts)
            if not again:
                return out, result, corrupt, timeouts

    def _unicast(self, what: str, m: MotorConfig, fn: Callable[..., Any], *args: Any, check: bool = True) -> Any:
        """:meth:`_exchange` that raises on failure and (``check``) on the motor's status error."""
        out, result, corrupt, timeouts = self._exchange(what, m, fn, *args)
        if result != dxl.COMM_SUCCESS:
            raise self._comm_failure(what, f"motor {m.id} (joint {m.joint!r})", result, corrupt, timeouts)
        if check:
            self._raise_status_errors(what, {m.id: out[-1]}, None)
        return out

    def _write(self, m: MotorConfig, address: int, size: int, value: int, what: str) -> None:
        fn = {1: self._ph.write1ByteTxRx, 2: self._ph.write2ByteTxRx, 4: self._ph.write4ByteTxRx}[size]
        self._unicast(what, m, fn, address, value)

    def _write_if_different(self, m: MotorConfig, address: int, size: int, value: int, name: str) -> None:
        fn = {1: self._ph.read1ByteTxRx, 2: self._ph.read2ByteTxRx, 4: self._ph.read4ByteTxRx}[size]
        present, _, _ = self._unicast(f"reading {name}", m, fn, address)
        if present != value:
            log.info("motor %d (joint %r): %s %d -> %d (EEPROM)", m.id, m.joint, name, present, value)
            self._write(m, address, size, value, f"writing {name}")

    def _sync_read_state(self) -> tuple[dict[int, list[int]], dict[int, int]]:
        """One SYNC_READ of 126..135 from every motor: raw bytes and the status error byte of each.

        The status packets are received here rather than by ``GroupSyncRead.rxPacket``, which drops the error
        byte and with it the hardware-error alert.
        """
        what = "reading the hand state"
        corrupt = timeouts = 0
        while True:
            result = self._call(what, lambda port: self._reader.txPacket())
            if result != dxl.COMM_SUCCESS:
                raise self._comm_failure(what, "the bus", result, corrupt, timeouts)
            data, errors = {}, {}
            for m in self._motors:
                d, result, error = self._call(what, self._ph.readRx, m.id, STATE_LENGTH)
                if result != dxl.COMM_SUCCESS:
                    failed = m
                    break
                data[m.id], errors[m.id] = d, error
            else:
                return data, errors
            again, corrupt, timeouts = self._retry(result, corrupt, timeouts)
            if not again:
                raise self._comm_failure(what, f"motor {failed.id} (joint {failed.joint!r})", result, corrupt,
                                         timeouts)

    def _sync_write_goal(self, ticks_by_id: Mapping[int, int]) -> None:
        self._writer.clearParam()
        body = bytearray()
        for dxl_id, ticks in ticks_by_id.items():
            data = int(ticks).to_bytes(4, "little", signed=True)
            body += bytes([dxl_id]) + data
            self._writer.addParam(dxl_id, list(data))
        # dynamixel-sdk 4.1.0 sends instruction packets unstuffed (txPacket drops addStuffing's result), so a
        # body holding FF FF FD would be misread by the motors. IDs <= 252 and positions within ±32 turns
        # cannot form it; refuse rather than send a packet the motors would misparse.
        if b"\xff\xff\xfd" in body:
            raise HandBusError(f"{self._where()}: goal positions {dict(ticks_by_id)} would need byte stuffing, "
                               f"which dynamixel-sdk does not do")
        result = self._call("writing goal positions", lambda port: self._writer.txPacket())
        if result != dxl.COMM_SUCCESS:
            raise self._comm_failure("writing goal positions", "the bus", result, 0, 0)

    def _raise_status_errors(self, what: str, errors: Mapping[int, int], state: HandState | None) -> None:
        by_id = {m.id: m for m in self._motors}
        alerts = [by_id[i] for i, e in errors.items() if e & _ALERT]
        if alerts:  # first: a motor in hardware error also rejects torque-on, and the cause is what matters
            self._raise_hardware_errors(what, alerts, state)
        rejected = {i: e & ~_ALERT for i, e in errors.items() if e & ~_ALERT}
        if rejected:
            parts = [f"motor {i} (joint {by_id[i].joint!r}): {self._ph.getRxPacketError(e)} (error {e})"
                     for i, e in rejected.items()]
            raise HandBusError(f"{self._where()}: instruction rejected while {what}: " + "; ".join(parts))

    def _raise_hardware_errors(self, what: str, motors: list[MotorConfig], state: HandState | None) -> None:
        bits = {}
        for m in motors:
            value, _, _ = self._unicast("reading hardware error status", m, self._ph.read1ByteTxRx,
                                        ADDR_HARDWARE_ERROR_STATUS, check=False)
            bits[m.joint] = value
        parts = [f"motor {self._by_joint[j].id} (joint {j!r}): {describe_hardware_error(b)} (0x{b:02X})"
                 for j, b in bits.items()]
        raise HandHardwareError(f"{self._where()}: hardware error while {what}: " + "; ".join(parts)
                                + " — the motor drops torque until it is rebooted or power-cycled", bits, state)


def _warn_about_latency_timer(port: str) -> None:
    """The FTDI chip in the U2D2 batches replies for 16 ms by default, which caps the loop near 30 Hz."""
    path = Path("/sys/bus/usb-serial/devices") / os.path.basename(os.path.realpath(port)) / "latency_timer"
    try:
        value = int(path.read_text())
    except (OSError, ValueError):
        return  # not an FTDI device (or not Linux): nothing to check
    if value > 1:
        log.warning("%s: USB latency_timer is %d ms; set it to 1 for a fast control loop: echo 1 | sudo tee %s",
                    port, value, path)

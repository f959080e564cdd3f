"""An emulated Dynamixel Protocol 2.0 bus on a pseudo-terminal, to test the hand driver without hardware.

``EmulatedBus`` opens a pty; the driver opens ``bus.port_name`` exactly as it would open a U2D2's
``/dev/ttyUSB0`` and talks to it through the real dynamixel-sdk, so the whole byte path (packet framing,
CRC-16, byte stuffing, sync read/write) is exercised. A thread parses the instruction packets and answers
status packets from a per-motor, byte-addressed X-series control table; a first-order motor model moves
the present position towards the goal position while torque is on.

The clock is real time by default (the model advances by the monotonic time elapsed before each packet);
``EmulatedBus(..., realtime=False)`` freezes it so that tests advance it with ``step(dt)`` and get the
same answers on every run.

Fault injection: ``disconnect()`` (the port vanishes, or with ``mode="silent"`` stays but never answers),
``corrupt_next(n)`` (the next n status packets fail their CRC), ``drop_next(n)`` (the next n status packets
are never sent) and ``set_hardware_error(id, bits)``. Every instruction packet received is logged, as
wire bytes and decoded, in ``bus.received`` (with its arrival time in ``bus.received_at``) so tests can assert on
the exact byte stream.

Timing: the emulator answers from a thread of the process that runs it, so on a busy machine a status packet
can take far longer than a USB adapter's 16 ms latency timer; a driver talking to it should allow
``LATENCY_TIMER_MS`` (``HandConfig(latency_timer_ms=LATENCY_TIMER_MS)``) so that only a packet that never comes
counts as a timeout.

The protocol helpers here (``crc16``, ``stuff``, ``unstuff``, ``instruction_packet``, ``PacketParser``) are
an independent implementation of the Protocol 2.0 spec, written to check the SDK against, not to drive
hardware.
"""

from __future__ import annotations

import collections
import math
import os
import select
import threading
import time
import tty
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

LATENCY_TIMER_MS = 250.0  # what a driver on this bus should allow for a reply (see the module docstring)

HEADER = b"\xff\xff\xfd\x00"
BROADCAST_ID = 0xFE

INST_PING = 0x01
INST_READ = 0x02
INST_WRITE = 0x03
INST_REG_WRITE = 0x04
INST_ACTION = 0x05
INST_REBOOT = 0x08
INST_STATUS = 0x55
INST_SYNC_READ = 0x82
INST_SYNC_WRITE = 0x83
INST_BULK_READ = 0x92
INST_BULK_WRITE = 0x93

# Status packet error field: a number in the low 7 bits, plus the alert bit while Hardware Error Status != 0.
ERR_RESULT_FAIL = 0x01
ERR_INSTRUCTION = 0x02
ERR_CRC = 0x03
ERR_DATA_RANGE = 0x04
ERR_DATA_LENGTH = 0x05
ERR_DATA_LIMIT = 0x06
ERR_ACCESS = 0x07
ERR_ALERT = 0x80

# Hardware Error Status (address 70) bits.
HW_INPUT_VOLTAGE = 0x01
HW_OVERHEATING = 0x04
HW_MOTOR_ENCODER = 0x08
HW_ELECTRICAL_SHOCK = 0x10
HW_OVERLOAD = 0x20

_MAX_PACKET_LENGTH = 1024  # the LEN field; the SDK's buffers are this size too


# --------------------------------------------------------------------------------------------------------------
# Protocol 2.0 framing


def _make_crc_table(poly: int = 0x8005) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ poly) if crc & 0x8000 else (crc << 1)
        table.append(crc & 0xFFFF)
    return tuple(table)


_CRC_TABLE = _make_crc_table()


def crc16(data: bytes | bytearray | Iterable[int], crc: int = 0) -> int:
    """CRC-16 of Protocol 2.0 (polynomial 0x8005, initial value 0, MSB first, not reflected)."""
    for byte in data:
        crc = ((crc << 8) ^ _CRC_TABLE[((crc >> 8) ^ byte) & 0xFF]) & 0xFFFF
    return crc


def stuff(body: bytes) -> bytes:
    """Byte stuffing of the instruction..parameter part: an FD is inserted after every FF FF FD."""
    out = bytearray()
    for i, byte in enumerate(body):
        out.append(byte)
        if byte == 0xFD and i >= 2 and body[i - 1] == 0xFF and body[i - 2] == 0xFF:
            out.append(0xFD)
    return bytes(out)


def unstuff(body: bytes) -> bytes:
    """Inverse of :func:`stuff`: the FD that follows each FF FF FD is dropped."""
    out = bytearray()
    skip = False
    for byte in body:
        if skip:
            skip = False
            if byte == 0xFD:
                continue
        out.append(byte)
        if len(out) >= 3 and out[-3:] == b"\xff\xff\xfd":
            skip = True
    return bytes(out)


def build_packet(dxl_id: int, body: bytes) -> bytes:
    """A wire packet: header, ID, LEN (of the stuffed body + CRC), stuffed body, CRC-16 little-endian."""
    stuffed = stuff(body)
    length = len(stuffed) + 2
    head = HEADER + bytes([dxl_id, length & 0xFF, length >> 8])
    packet = head + stuffed
    return packet + crc16(packet).to_bytes(2, "little")


def instruction_packet(dxl_id: int, instruction: int, params: bytes = b"") -> bytes:
    return build_packet(dxl_id, bytes([instruction]) + bytes(params))


def status_packet(dxl_id: int, error: int, params: bytes = b"") -> bytes:
    return build_packet(dxl_id, bytes([INST_STATUS, error]) + bytes(params))


@dataclass(frozen=True)
class Packet:
    """One packet as received: ``raw`` is the wire bytes; ``params`` is unstuffed (after the error byte in a
    status packet)."""

    raw: bytes
    dxl_id: int
    instruction: int
    params: bytes
    crc_ok: bool
    error: int | None = None  # status packets only


class PacketParser:
    """Splits a byte stream into Protocol 2.0 packets; bytes before a header are skipped."""

    def __init__(self) -> None:
        self._buf = bytearray()

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        packets = []
        while True:
            start = self._find_header()
            if start < 0:
                del self._buf[: max(0, len(self._buf) - 3)]  # a header may be split across reads
                return packets
            del self._buf[:start]
            if len(self._buf) < 7:
                return packets
            length = self._buf[5] | (self._buf[6] << 8)
            if length < 3 or length > _MAX_PACKET_LENGTH:
                del self._buf[0]
                continue
            if len(self._buf) < 7 + length:
                return packets
            raw = bytes(self._buf[: 7 + length])
            del self._buf[: 7 + length]
            packets.append(self._decode(raw))

    def _find_header(self) -> int:
        pos = 0
        while True:
            pos = self._buf.find(b"\xff\xff\xfd", pos)
            if pos < 0 or pos + 3 >= len(self._buf):
                return pos
            if self._buf[pos + 3] == 0x00:
                return pos
            pos += 1

    @staticmethod
    def _decode(raw: bytes) -> Packet:
        crc_ok = crc16(raw[:-2]) == int.from_bytes(raw[-2:], "little")
        body = unstuff(raw[7:-2])
        instruction = body[0]
        if instruction == INST_STATUS and len(body) >= 2:
            return Packet(raw, raw[4], instruction, body[2:], crc_ok, error=body[1])
        return Packet(raw, raw[4], instruction, body[1:], crc_ok)


# --------------------------------------------------------------------------------------------------------------
# Control table and motor model


@dataclass(frozen=True)
class Register:
    name: str
    address: int
    size: int
    access: str  # "R": read-only; "EEPROM": writable only while torque is off; "RW"
    signed: bool = False


X_SERIES_REGISTERS = (
    Register("model_number", 0, 2, "R"),
    Register("model_information", 2, 4, "R"),
    Register("firmware_version", 6, 1, "R"),
    Register("id", 7, 1, "EEPROM"),
    Register("baud_rate", 8, 1, "EEPROM"),
    Register("return_delay_time", 9, 1, "EEPROM"),
    Register("drive_mode", 10, 1, "EEPROM"),
    Register("operating_mode", 11, 1, "EEPROM"),
    Register("secondary_id", 12, 1, "EEPROM"),
    Register("protocol_type", 13, 1, "EEPROM"),
    Register("homing_offset", 20, 4, "EEPROM", signed=True),
    Register("moving_threshold", 24, 4, "EEPROM"),
    Register("temperature_limit", 31, 1, "EEPROM"),
    Register("max_voltage_limit", 32, 2, "EEPROM"),
    Register("min_voltage_limit", 34, 2, "EEPROM"),
    Register("pwm_limit", 36, 2, "EEPROM"),
    Register("current_limit", 38, 2, "EEPROM"),
    Register("velocity_limit", 44, 4, "EEPROM"),
    Register("max_position_limit", 48, 4, "EEPROM"),
    Register("min_position_limit", 52, 4, "EEPROM"),
    Register("shutdown", 63, 1, "EEPROM"),
    Register("torque_enable", 64, 1, "RW"),
    Register("led", 65, 1, "RW"),
    Register("status_return_level", 68, 1, "RW"),
    Register("registered_instruction", 69, 1, "R"),
    Register("hardware_error_status", 70, 1, "R"),
    Register("velocity_i_gain", 76, 2, "RW"),
    Register("velocity_p_gain", 78, 2, "RW"),
    Register("position_d_gain", 80, 2, "RW"),
    Register("position_i_gain", 82, 2, "RW"),
    Register("position_p_gain", 84, 2, "RW"),
    Register("feedforward_2nd_gain", 88, 2, "RW"),
    Register("feedforward_1st_gain", 90, 2, "RW"),
    Register("bus_watchdog", 98, 1, "RW"),
    Register("goal_pwm", 100, 2, "RW", signed=True),
    Register("goal_current", 102, 2, "RW", signed=True),
    Register("goal_velocity", 104, 4, "RW", signed=True),
    Register("profile_acceleration", 108, 4, "RW"),
    Register("profile_velocity", 112, 4, "RW"),
    Register("goal_position", 116, 4, "RW", signed=True),
    Register("realtime_tick", 120, 2, "R"),
    Register("moving", 122, 1, "R"),
    Register("moving_status", 123, 1, "R"),
    Register("present_pwm", 124, 2, "R", signed=True),
    Register("present_current", 126, 2, "R", signed=True),
    Register("present_velocity", 128, 4, "R", signed=True),
    Register("present_position", 132, 4, "R", signed=True),
    Register("velocity_trajectory", 136, 4, "R", signed=True),
    Register("position_trajectory", 140, 4, "R", signed=True),
    Register("present_input_voltage", 144, 2, "R"),
    Register("present_temperature", 146, 1, "R"),
)

_POSITION_MODES = (3, 4, 5)  # position, extended position, current-based position
_VALID_MODES = (0, 1, 3, 4, 5, 16)
_EXTENDED_POSITION_RANGE = 1_048_575


@dataclass(frozen=True)
class MotorModel:
    """What the emulator needs to know about one Dynamixel model.

    ``defaults`` are factory-like values of the registers: the emulator's starting point, not a datasheet;
    the tests assert on what the driver writes, never on these.
    """

    name: str
    model_number: int
    firmware_version: int
    defaults: Mapping[str, int] = field(default_factory=dict)
    registers: tuple[Register, ...] = X_SERIES_REGISTERS
    table_size: int = 256
    current_unit_mA: float = 1.0
    velocity_unit_rpm: float = 0.229
    no_load_speed_rad_s: float = 8.48  # the LEAP URDF's joint velocity limit
    time_constant_s: float = 0.02

    @property
    def velocity_unit_ticks_s(self) -> float:
        return self.velocity_unit_rpm / 60.0 * 4096.0


XC330 = MotorModel(
    name="XC330-M288",
    model_number=1200,
    firmware_version=52,
    defaults={
        "baud_rate": 6,  # 4 Mbps, as LEAP hands are flashed
        "return_delay_time": 250,
        "operating_mode": 3,
        "protocol_type": 2,
        "moving_threshold": 10,
        "temperature_limit": 70,
        "max_voltage_limit": 70,
        "min_voltage_limit": 35,
        "pwm_limit": 885,
        "current_limit": 1750,
        "velocity_limit": 445,
        "max_position_limit": 4095,
        "min_position_limit": 0,
        "shutdown": HW_OVERHEATING | HW_ELECTRICAL_SHOCK | HW_OVERLOAD,
        "status_return_level": 2,
        "velocity_i_gain": 1000,
        "velocity_p_gain": 100,
        "position_p_gain": 400,
        "goal_pwm": 885,
        "goal_current": 1750,
        "present_input_voltage": 50,
        "present_temperature": 30,
    },
)


class EmulatedMotor:
    """One motor: its control table (bytes, little-endian) and a first-order position model.

    Model, while torque is on in a position mode: the error to the goal decays with ``time_constant_s``,
    the speed capped by the no-load speed and by Profile Velocity when that is non-zero. Present current is
    proportional to the remaining error (times Position P gain), capped by Goal Current.
    """

    def __init__(self, dxl_id: int, model: MotorModel, position_ticks: float = 2048.0) -> None:
        self.model = model
        self._regs = {r.name: r for r in model.registers}
        self._owner = [None] * model.table_size  # address -> Register covering it
        for reg in model.registers:
            for a in range(reg.address, reg.address + reg.size):
                self._owner[a] = reg
        self.table = bytearray(model.table_size)
        self.position_ticks = float(position_ticks)
        self.velocity_ticks_s = 0.0
        self.current_mA = 0.0
        self.registered: tuple[int, bytes] | None = None
        self._tick_ms = 0.0
        self._factory_reset(dxl_id)

    def _factory_reset(self, dxl_id: int) -> None:
        for name, value in self.model.defaults.items():
            self.set(name, value)
        self.set("model_number", self.model.model_number)
        self.set("firmware_version", self.model.firmware_version)
        self.set("id", dxl_id)
        self.set("goal_position", round(self.position_ticks))
        self._refresh_present()

    @property
    def id(self) -> int:
        return self.table[7]

    # Register access without checks: for the emulator itself and for tests.
    def get(self, name: str) -> int:
        reg = self._regs[name]
        return int.from_bytes(self.table[reg.address: reg.address + reg.size], "little", signed=reg.signed)

    def set(self, name: str, value: int) -> None:
        reg = self._regs[name]
        self.table[reg.address: reg.address + reg.size] = int(value).to_bytes(reg.size, "little",
                                                                             signed=reg.signed)

    # Register access as the bus sees it.
    def read(self, address: int, length: int) -> tuple[int, bytes]:
        if length < 1 or address < 0 or address + length > self.model.table_size:
            return ERR_ACCESS, b""
        return 0, bytes(self.table[address: address + length])

    def write(self, address: int, data: bytes) -> int:
        """Writes ``data`` at ``address`` if every register it touches allows it; returns the error number."""
        end = address + len(data)
        if not data or address < 0 or end > self.model.table_size:
            return ERR_ACCESS
        touched = []
        for a in range(address, end):
            reg = self._owner[a]
            if reg is None or reg.address < address or reg.address + reg.size > end:
                return ERR_ACCESS  # a gap, or a register written only in part
            if not touched or touched[-1] is not reg:
                touched.append(reg)
        torque_on = self.get("torque_enable") == 1
        for reg in touched:
            if reg.access == "R" or (reg.access == "EEPROM" and torque_on):
                return ERR_ACCESS
        new = {reg.name: int.from_bytes(data[reg.address - address: reg.address - address + reg.size], "little",
                                        signed=reg.signed) for reg in touched}
        error = self._check_values(new)
        if error:
            return error
        self.table[address:end] = data
        return 0

    def _check_values(self, new: dict[str, int]) -> int:
        mode = new.get("operating_mode", self.get("operating_mode"))
        if "operating_mode" in new and mode not in _VALID_MODES:
            return ERR_DATA_RANGE
        if "torque_enable" in new:
            if new["torque_enable"] not in (0, 1):
                return ERR_DATA_RANGE
            if new["torque_enable"] == 1 and self.get("hardware_error_status"):
                return ERR_RESULT_FAIL  # torque stays off until a reboot clears the error
        if "goal_current" in new and abs(new["goal_current"]) > new.get("current_limit", self.get("current_limit")):
            return ERR_DATA_LIMIT
        if "goal_position" in new:
            goal = new["goal_position"]
            if mode == 3 and not self.get("min_position_limit") <= goal <= self.get("max_position_limit"):
                return ERR_DATA_LIMIT
            if abs(goal) > _EXTENDED_POSITION_RANGE:
                return ERR_DATA_LIMIT
        return 0

    def alert(self) -> int:
        return ERR_ALERT if self.get("hardware_error_status") else 0

    def set_hardware_error(self, bits: int) -> None:
        self.set("hardware_error_status", bits)
        if bits & self.get("shutdown"):
            self.set("torque_enable", 0)

    def reboot(self) -> None:
        """As after a power cycle: RAM back to defaults (torque off), error cleared, EEPROM kept."""
        eeprom = bytes(self.table[:64])
        dxl_id = self.id
        self.velocity_ticks_s = 0.0
        self.current_mA = 0.0
        self.registered = None
        self.table = bytearray(self.model.table_size)
        self._factory_reset(dxl_id)
        self.table[:64] = eeprom
        self._refresh_present()

    def step(self, dt: float) -> None:
        self._tick_ms = (self._tick_ms + dt * 1000.0) % 32768
        if not (self.get("torque_enable") and self.get("operating_mode") in _POSITION_MODES):
            self.velocity_ticks_s = 0.0
            self.current_mA = 0.0
            self._refresh_present()
            return
        goal = self.get("goal_position")
        if self.get("operating_mode") == 3:
            goal = min(max(goal, self.get("min_position_limit")), self.get("max_position_limit"))
        tau = self.model.time_constant_s
        vmax = self.model.no_load_speed_rad_s * 4096.0 / (2.0 * math.pi)
        profile = self.get("profile_velocity")
        if profile > 0:
            vmax = min(vmax, profile * self.model.velocity_unit_ticks_s)
        err = goal - self.position_ticks
        sign = 1.0 if err >= 0 else -1.0
        remaining = abs(err)
        # Closed form: at vmax until the error is small enough for the exponential to be slower, then exp.
        t = dt
        saturated_until = vmax * tau
        if remaining > saturated_until:
            t_sat = (remaining - saturated_until) / vmax
            if t <= t_sat:
                remaining -= vmax * t
                t = 0.0
            else:
                remaining = saturated_until
                t -= t_sat
        if t > 0.0:
            remaining *= math.exp(-t / tau)
        if remaining < 1e-3:
            remaining = 0.0
        self.position_ticks = goal - sign * remaining
        self.velocity_ticks_s = sign * min(remaining / tau, vmax)
        cap = abs(self.get("goal_current"))
        self.current_mA = max(-cap, min(cap, sign * remaining * self.get("position_p_gain") / 100.0))
        self._refresh_present()

    def _refresh_present(self) -> None:
        unit = self.model.velocity_unit_ticks_s
        self.set("present_position", round(self.position_ticks))
        self.set("present_velocity", round(self.velocity_ticks_s / unit))
        self.set("present_current", round(self.current_mA / self.model.current_unit_mA))
        self.set("moving", int(abs(self.velocity_ticks_s / unit) > self.get("moving_threshold")))
        self.set("realtime_tick", int(self._tick_ms))


# --------------------------------------------------------------------------------------------------------------
# The bus


class EmulatedBus:
    """Motors on a pseudo-terminal, answering Protocol 2.0 like a U2D2-attached chain.

    ``ids`` defaults to ``range(n_motors)``; leave one out to emulate a motor that does not answer.
    Thread-safe: tests inspect and step the motors while the bus thread answers the driver.
    """

    def __init__(self, n_motors: int = 16, ids: Iterable[int] | None = None, model: MotorModel = XC330, *,
                 realtime: bool = True, positions_ticks: Mapping[int, float] | None = None,
                 log_size: int = 10_000) -> None:
        ids = list(range(n_motors)) if ids is None else list(ids)
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate motor IDs in {ids}")
        positions_ticks = positions_ticks or {}
        self.model = model
        self.motors = {i: EmulatedMotor(i, model, positions_ticks.get(i, 2048.0)) for i in ids}
        self.realtime = realtime
        self.received: collections.deque[Packet] = collections.deque(maxlen=log_size)
        self.received_at: collections.deque[float] = collections.deque(maxlen=log_size)  # time.monotonic() [s]
        self.sent: collections.deque[bytes] = collections.deque(maxlen=log_size)
        self._lock = threading.RLock()
        self._received_cv = threading.Condition(self._lock)
        self._corrupt = 0
        self._drop = 0
        self._silent = False
        self._last_t = time.monotonic()
        self._master = self._slave = -1
        self._thread: threading.Thread | None = None
        self.port_name = ""
        self._open()

    # -- lifecycle -------------------------------------------------------------------------------------------

    def _open(self) -> None:
        self._master, self._slave = os.openpty()
        tty.setraw(self._slave)  # no echo, no CR/LF translation: bytes pass unmodified
        self.port_name = os.ttyname(self._slave)
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name=f"dxl-emulator {self.port_name}", daemon=True)
        self._thread.start()

    def _shutdown(self) -> None:
        if self._thread is None:
            return
        self._stop.set()
        os.write(self._wake_w, b"x")
        self._thread.join(timeout=2.0)
        self._thread = None
        # Closing the master first makes the driver's next read or write fail the way an unplugged U2D2 does.
        for fd in (self._master, self._slave, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass
        self._master = self._slave = -1

    @property
    def is_open(self) -> bool:
        return self._thread is not None

    def close(self) -> None:
        self._shutdown()

    def __enter__(self) -> EmulatedBus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- fault injection -------------------------------------------------------------------------------------

    def disconnect(self, mode: str = "close") -> None:
        """``"close"``: the pty vanishes (an unplugged U2D2); ``"silent"``: the port stays, nothing answers
        (motor power lost). Motor state is kept for :meth:`reconnect`."""
        if mode == "close":
            self._shutdown()
        elif mode == "silent":
            with self._lock:
                self._silent = True
        else:
            raise ValueError(f"disconnect mode must be 'close' or 'silent', not {mode!r}")

    def reconnect(self) -> str:
        """Undoes :meth:`disconnect`; returns the port name, which is new after a ``"close"``."""
        with self._lock:
            self._silent = False
        if not self.is_open:
            self._open()
        return self.port_name

    def corrupt_next(self, n: int = 1) -> None:
        """The next ``n`` status packets go out with a flipped CRC byte."""
        with self._lock:
            self._corrupt += n

    def drop_next(self, n: int = 1) -> None:
        """The next ``n`` status packets are not sent."""
        with self._lock:
            self._drop += n

    def set_hardware_error(self, dxl_id: int, bits: int) -> None:
        with self._lock:
            self.motors[dxl_id].set_hardware_error(bits)

    # -- inspection and the clock ----------------------------------------------------------------------------

    def register(self, dxl_id: int, name: str) -> int:
        with self._lock:
            return self.motors[dxl_id].get(name)

    def set_register(self, dxl_id: int, name: str, value: int) -> None:
        with self._lock:
            self.motors[dxl_id].set(name, value)

    def set_present(self, dxl_id: int, *, position_ticks: float | None = None, velocity_raw: int | None = None,
                    current_raw: int | None = None) -> None:
        """Sets the motor model's state (kept until the next step)."""
        with self._lock:
            motor = self.motors[dxl_id]
            if position_ticks is not None:
                motor.position_ticks = float(position_ticks)
            if velocity_raw is not None:
                motor.velocity_ticks_s = velocity_raw * self.model.velocity_unit_ticks_s
            if current_raw is not None:
                motor.current_mA = current_raw * self.model.current_unit_mA
            motor._refresh_present()

    def step(self, dt: float) -> None:
        """Advances every motor model by ``dt`` seconds."""
        with self._lock:
            for motor in self.motors.values():
                motor.step(dt)

    def instructions(self, instruction: int | None = None) -> list[Packet]:
        """The logged instruction packets, optionally only those of one instruction."""
        with self._lock:
            return [p for p in self.received if instruction is None or p.instruction == instruction]

    def clear_log(self) -> None:
        with self._lock:
            self.received.clear()
            self.received_at.clear()
            self.sent.clear()

    def wait_received(self, count: int, timeout_s: float = 1.0) -> bool:
        """Waits until ``count`` instruction packets are logged (since the last ``clear_log``).

        An instruction without a status packet (SYNC_WRITE) leaves the driver before the bus thread has
        applied it; tests wait on this, or on any later request-reply exchange, before looking at the table.
        """
        with self._received_cv:
            return self._received_cv.wait_for(lambda: len(self.received) >= count, timeout_s)

    # -- serving ---------------------------------------------------------------------------------------------

    def _serve(self) -> None:
        parser = PacketParser()
        while not self._stop.is_set():
            ready, _, _ = select.select([self._master, self._wake_r], [], [])
            if self._wake_r in ready:
                return
            try:
                data = os.read(self._master, 4096)
            except OSError:
                return
            for packet in parser.feed(data):
                reply = self._handle(packet)
                if reply:
                    try:
                        os.write(self._master, reply)
                    except OSError:
                        return

    def _handle(self, packet: Packet) -> bytes:
        with self._lock:
            self.received.append(packet)
            self.received_at.append(time.monotonic())
            self._received_cv.notify_all()
            if self.realtime:
                now = time.monotonic()
                for motor in self.motors.values():
                    motor.step(now - self._last_t)
                self._last_t = now
            statuses = self._answer(packet)
            if self._silent:
                return b""
            out = []
            for raw in statuses:
                if self._drop:
                    self._drop -= 1
                    continue
                if self._corrupt:
                    self._corrupt -= 1
                    raw = raw[:-1] + bytes([raw[-1] ^ 0x5A])  # the CRC's high byte: length and header intact
                self.sent.append(raw)
                out.append(raw)
            return b"".join(out)

    def _motor(self, dxl_id: int) -> EmulatedMotor | None:
        for motor in self.motors.values():
            if motor.id == dxl_id:
                return motor
        return None

    def _status(self, motor: EmulatedMotor, error: int, params: bytes = b"") -> bytes:
        return status_packet(motor.id, error | motor.alert(), params)

    def _answer(self, p: Packet) -> list[bytes]:
        """The status packets for one instruction packet, in the order the motors would send them."""
        unicast = self._motor(p.dxl_id) if p.dxl_id != BROADCAST_ID else None
        if not p.crc_ok:
            return [self._status(unicast, ERR_CRC)] if unicast else []
        handler = {
            INST_PING: self._ping, INST_READ: self._read, INST_WRITE: self._write,
            INST_REG_WRITE: self._reg_write, INST_ACTION: self._action, INST_REBOOT: self._reboot,
            INST_SYNC_READ: self._sync_read, INST_SYNC_WRITE: self._sync_write,
            INST_BULK_READ: self._bulk_read, INST_BULK_WRITE: self._bulk_write,
        }.get(p.instruction)
        if handler is None:
            return [self._status(unicast, ERR_INSTRUCTION)] if unicast else []
        if p.dxl_id != BROADCAST_ID and unicast is None:
            return []
        return handler(p, unicast)

    @staticmethod
    def _replies(motor: EmulatedMotor, instruction: int) -> bool:
        level = motor.get("status_return_level")
        if instruction == INST_PING:
            return True
        if instruction in (INST_READ, INST_SYNC_READ, INST_BULK_READ):
            return level >= 1
        return level >= 2

    def _ping(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        targets = [motor] if motor else sorted(self.motors.values(), key=lambda m: m.id)
        return [self._status(m, 0, m.get("model_number").to_bytes(2, "little") + bytes([m.get("firmware_version")]))
                for m in targets]

    def _read(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is None or not self._replies(motor, INST_READ):
            return []
        if len(p.params) != 4:
            return [self._status(motor, ERR_DATA_LENGTH)]
        address, length = int.from_bytes(p.params[:2], "little"), int.from_bytes(p.params[2:], "little")
        error, data = motor.read(address, length)
        return [self._status(motor, error, data)]

    def _write(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if len(p.params) < 3:
            return [self._status(motor, ERR_DATA_LENGTH)] if motor else []
        address, data = int.from_bytes(p.params[:2], "little"), p.params[2:]
        if motor is None:
            for m in self.motors.values():
                m.write(address, data)
            return []
        error = motor.write(address, data)
        return [self._status(motor, error)] if self._replies(motor, INST_WRITE) else []

    def _reg_write(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if len(p.params) < 3:
            return [self._status(motor, ERR_DATA_LENGTH)] if motor else []
        for m in [motor] if motor else self.motors.values():
            m.registered = (int.from_bytes(p.params[:2], "little"), p.params[2:])
            m.set("registered_instruction", 1)
        return [self._status(motor, 0)] if motor and self._replies(motor, INST_REG_WRITE) else []

    def _action(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        for m in [motor] if motor else self.motors.values():
            if m.registered is not None:
                m.write(*m.registered)
                m.registered = None
                m.set("registered_instruction", 0)
        return []  # the SDK does not wait for a status packet after ACTION

    def _reboot(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is None:
            return []
        reply = [self._status(motor, 0)] if self._replies(motor, INST_REBOOT) else []
        motor.reboot()
        return reply

    def _sync_read(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is not None or len(p.params) < 5:
            return []
        address, length = int.from_bytes(p.params[:2], "little"), int.from_bytes(p.params[2:4], "little")
        out = []
        for dxl_id in p.params[4:]:
            m = self._motor(dxl_id)
            if m is not None and self._replies(m, INST_SYNC_READ):
                error, data = m.read(address, length)
                out.append(self._status(m, error, data))
        return out

    def _sync_write(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is not None or len(p.params) < 4:
            return []
        address, length = int.from_bytes(p.params[:2], "little"), int.from_bytes(p.params[2:4], "little")
        entries = p.params[4:]
        if length < 1 or len(entries) % (length + 1):
            return []  # malformed: motors ignore it, and a broadcast gets no status to say so
        for i in range(0, len(entries), length + 1):
            m = self._motor(entries[i])
            if m is not None:
                m.write(address, entries[i + 1: i + 1 + length])
        return []

    def _bulk_read(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is not None or len(p.params) % 5:
            return []
        out = []
        for i in range(0, len(p.params), 5):
            m = self._motor(p.params[i])
            if m is not None and self._replies(m, INST_BULK_READ):
                address = int.from_bytes(p.params[i + 1: i + 3], "little")
                length = int.from_bytes(p.params[i + 3: i + 5], "little")
                error, data = m.read(address, length)
                out.append(self._status(m, error, data))
        return out

    def _bulk_write(self, p: Packet, motor: EmulatedMotor | None) -> list[bytes]:
        if motor is not None:
            return []
        i = 0
        while i + 5 <= len(p.params):
            m = self._motor(p.params[i])
            address = int.from_bytes(p.params[i + 1: i + 3], "little")
            length = int.from_bytes(p.params[i + 3: i + 5], "little")
            if m is not None:
                m.write(address, p.params[i + 5: i + 5 + length])
            i += 5 + length
        return []

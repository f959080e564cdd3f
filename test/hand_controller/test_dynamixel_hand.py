"""The LEAP Hand's Dynamixel driver against an emulated Protocol 2.0 bus on a pty, through the real dynamixel-sdk.

The emulator's clock is frozen (``realtime=False``) except in the cycle-time test: motion happens only on
``bus.step(dt)``, so every assertion on positions is deterministic.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import random
import re
import statistics
import struct
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import dynamixel_sdk as sdk
import pytest
from hypothesis import given
from hypothesis import strategies as st

from contact_description.paths import urdf_path
from hand_controller.drivers.dynamixel_hand import (
    RAD_PER_TICK,
    DynamixelHand,
    HandBusError,
    HandConfig,
    HandHardwareError,
)
from hand_controller.testing.dxl_emulator import (
    ERR_ACCESS,
    HW_OVERLOAD,
    INST_PING,
    INST_READ,
    INST_SYNC_READ,
    INST_SYNC_WRITE,
    INST_WRITE,
    LATENCY_TIMER_MS,
    EmulatedBus,
    PacketParser,
    crc16,
    instruction_packet,
    status_packet,
    stuff,
    unstuff,
)

ROOT = Path(__file__).resolve().parents[2]
CONFIG_PATH = ROOT / "config" / "hands" / "leap_hand_dynamixel.yaml"
URDF_PATH = urdf_path("leap_hand_right")  # the project's copy (contact_description)
VELOCITY_UNIT_RAD_S = 0.229 * 2 * math.pi / 60


@pytest.fixture
def config() -> HandConfig:
    # The emulator answers from a thread of this process: allow what it may need on a busy machine.
    return dataclasses.replace(HandConfig.from_yaml(CONFIG_PATH), latency_timer_ms=LATENCY_TIMER_MS)


@pytest.fixture
def bus():
    with EmulatedBus(realtime=False) as b:
        yield b


@pytest.fixture
def hand(bus, config):
    with DynamixelHand(bus.port_name, config) as h:
        yield h


def with_ids(config: HandConfig, ids_by_joint: dict[str, int]) -> HandConfig:
    return dataclasses.replace(config, motors=tuple(dataclasses.replace(m, id=ids_by_joint[m.joint])
                                                    for m in config.motors))


def midpoints(config: HandConfig) -> dict[str, float]:
    """Distinct in-limit targets, one per joint."""
    return {m.joint: m.lower_rad + (m.upper_rad - m.lower_rad) * (0.2 + 0.04 * i)
            for i, m in enumerate(config.motors)}


# ---------------------------------------------------------------------------------------------------------------
# Protocol 2.0 framing (the emulator's own implementation, checked against the spec's examples and the SDK)

SPEC_PACKETS = {  # Protocol 2.0 e-manual examples, CRC included
    "ping": "FF FF FD 00 01 03 00 01 19 4E",
    "ping status": "FF FF FD 00 01 07 00 55 00 06 04 26 65 5D",
    "read present position": "FF FF FD 00 01 07 00 02 84 00 04 00 1D 15",
    "read status": "FF FF FD 00 01 08 00 55 00 A6 00 00 00 8C C0",
    "write goal position": "FF FF FD 00 01 09 00 03 74 00 00 02 00 00 CA 89",
    "sync read": "FF FF FD 00 FE 09 00 82 84 00 04 00 01 02 CE FA",
    "sync write": "FF FF FD 00 FE 11 00 83 74 00 04 00 01 96 00 00 00 02 AA 00 00 00 82 87",
}


@pytest.mark.parametrize("name", SPEC_PACKETS)
def test_crc_of_spec_packets(name):
    packet = bytes.fromhex(SPEC_PACKETS[name])
    assert crc16(packet[:-2]) == int.from_bytes(packet[-2:], "little")
    assert sdk.PacketHandler(2.0).updateCRC(0, list(packet), len(packet) - 2) == crc16(packet[:-2])
    # ...and the builder produces the spec's bytes from the fields.
    body = packet[7:-2]
    if body[0] == 0x55:
        assert status_packet(packet[4], body[1], body[2:]) == packet
    else:
        assert instruction_packet(packet[4], body[0], body[1:]) == packet


def test_crc_detects_a_flipped_byte():
    packet = bytes.fromhex(SPEC_PACKETS["ping"])
    assert crc16(packet[:-3] + bytes([packet[-3] ^ 0x01])) != crc16(packet[:-2])


@given(st.binary(max_size=64))
def test_crc_matches_the_sdk(data):
    assert crc16(data) == sdk.PacketHandler(2.0).updateCRC(0, list(data), len(data))


def test_stuffing_of_the_header_pattern():
    assert stuff(b"\x55\x00\xff\xff\xfd\x01") == b"\x55\x00\xff\xff\xfd\xfd\x01"
    assert stuff(b"\xff\xff\xfd\xfd") == b"\xff\xff\xfd\xfd\xfd"
    assert unstuff(b"\x55\x00\xff\xff\xfd\xfd\x01") == b"\x55\x00\xff\xff\xfd\x01"
    packet = status_packet(1, 0, b"\xff\xff\xfd\x07")
    assert packet[5] == 9  # LEN counts the stuffed byte: 55 00 FF FF FD FD 07 + CRC
    assert b"\xff\xff\xfd\xfd" in packet[7:]


bytes_with_headers = st.lists(st.sampled_from([0xFF, 0xFD, 0x00]) | st.integers(0, 255), max_size=48).map(bytes)


@given(bytes_with_headers)
def test_stuffing_round_trip(body):
    stuffed = stuff(body)
    assert unstuff(stuffed) == body
    assert re.search(rb"\xff\xff\xfd(?!\xfd)", stuffed) is None  # no header left inside a packet


class FakePort:
    """Just enough of dynamixel-sdk's PortHandler to run its packet code without a serial port."""

    is_using = False

    def __init__(self, incoming: bytes = b"") -> None:
        self.incoming = bytearray(incoming)
        self.written = b""

    def readPort(self, n):
        out, self.incoming[:n] = bytes(self.incoming[:n]), b""
        return out

    def isPacketTimeout(self):
        return True

    def clearPort(self):
        pass

    def writePort(self, packet):
        self.written = bytes(packet)
        return len(packet)


def sdk_receives(packet: bytes) -> bytes:
    rx, result = sdk.PacketHandler(2.0).rxPacket(FakePort(packet), False)
    assert result == sdk.COMM_SUCCESS
    return bytes(rx[9: rx[5] + 5])  # params, after de-stuffing (LEN is rewritten to the unstuffed length)


# Present current, velocity, position as the sync read returns them, over the values a hand can produce. The
# SDK's in-place de-stuffing (next test) goes wrong only on an FF FD FD after a stuffed FF FF FD, which these
# blocks cannot hold: that would need |velocity| > 2^16 units or a position beyond ±16 turns.
state_blocks = st.tuples(st.integers(-32768, 32767), st.integers(-2000, 2000), st.integers(-5000, 9000)).map(
    lambda t: struct.pack("<hii", *t))


@given(state_blocks)
def test_the_sdk_reads_the_emulators_status_packets(block):
    assert sdk_receives(status_packet(3, 0, block)) == block


@pytest.mark.xfail(strict=True, reason="dynamixel-sdk 4.1.0 removeStuffing de-stuffs in place and then misreads a "
                                       "later FF FD FD as stuffed; the hand's state blocks cannot hold one")
def test_sdk_destuffing_of_a_later_ff_fd_fd():
    params = b"\xff\xff\xfd\xff\xfd\xfd"
    assert sdk_receives(status_packet(3, 0, params)) == params


@pytest.mark.xfail(strict=True, reason="dynamixel-sdk 4.1.0 txPacket drops addStuffing's result and sends "
                                       "instruction packets unstuffed; the driver never sends FF FF FD")
def test_sdk_stuffs_instruction_packets():
    port = FakePort()
    sdk.PacketHandler(2.0).writeTxOnly(port, 1, 116, 4, [0xFF, 0xFF, 0xFD, 0x01])
    assert port.written == instruction_packet(1, INST_WRITE, b"\x74\x00\xff\xff\xfd\x01")


def test_parser_skips_noise_and_reassembles_split_packets():
    stream = b"\x00\xff\x12" + status_packet(1, 0, b"\xff\xff\xfd\x09") + instruction_packet(2, INST_PING)
    parser = PacketParser()
    packets = []
    for i in range(0, len(stream), 3):
        packets += parser.feed(stream[i: i + 3])
    assert [(p.dxl_id, p.instruction, p.params, p.crc_ok) for p in packets] == [
        (1, 0x55, b"\xff\xff\xfd\x09", True), (2, INST_PING, b"", True)]
    corrupted = bytearray(instruction_packet(2, INST_PING))
    corrupted[-1] ^= 0xFF
    assert not parser.feed(bytes(corrupted))[0].crc_ok


# ---------------------------------------------------------------------------------------------------------------
# Configuration


def test_config_maps_every_leap_joint_by_name(config):
    assert sorted(config.joint_names, key=int) == [str(i) for i in range(16)]
    assert sorted(m.id for m in config.motors) == list(range(16))
    m = config.motor("1")
    assert m.ticks(0.0) == 2048  # LEAP: URDF = motor angle - π
    assert m.angle(2048 + 1024) == pytest.approx(math.pi / 2)
    assert config.motor("0").position_p_gain == 450 and config.motor("1").position_p_gain == 600


def test_config_limits_are_the_urdf_limits(config):
    joints = {j.get("name"): j.find("limit") for j in ET.parse(URDF_PATH).getroot().iter("joint")
              if j.get("type") == "revolute"}
    assert set(joints) == set(config.joint_names)
    for m in config.motors:
        assert (m.lower_rad, m.upper_rad) == (float(joints[m.joint].get("lower")), float(joints[m.joint].get("upper")))


@pytest.mark.parametrize("change, message", [
    ({"joints": {"0": {"id": 0, "lower_rad": -1, "upper_rad": 1}, "1": {"id": 0, "lower_rad": -1, "upper_rad": 1}}},
     "duplicate motor ids"),
    ({"joints": {"0": {"id": 0, "lower_rad": -1, "upper_rad": 1, "curent_limit_mA": 5}}},
     "joints.0: unknown key 'curent_limit_mA' \\(did you mean 'current_limit_mA'\\?\\)"),
    ({"joints": {"0": {"id": 0, "lower_rad": -1, "upper_rad": 4}}}, "outside one turn"),
    ({"joints": {"0": {"id": 0, "upper_rad": 1}}}, "missing"),
    ({"joints": {"0": {"id": 0, "lower_rad": -1, "upper_rad": 1, "goal_current_mA": 900}}}, "goal_current_mA"),
    ({"baud_rate": 123}, "baud_rate"),
])
def test_config_rejects_mistakes(change, message):
    data = {"joints": {"0": {"id": 0, "lower_rad": -1.0, "upper_rad": 1.0}}, **change}
    with pytest.raises(ValueError, match=message):
        HandConfig.from_dict(data)


# ---------------------------------------------------------------------------------------------------------------
# Start-up


def test_startup_pings_every_motor_and_configures_current_based_position_control(bus, hand, config):
    pinged = {p.dxl_id for p in bus.instructions(INST_PING)}
    assert pinged == set(range(16))
    for m in config.motors:
        assert bus.register(m.id, "operating_mode") == 5
        assert bus.register(m.id, "torque_enable") == 1
        assert bus.register(m.id, "current_limit") == 550
        assert bus.register(m.id, "goal_current") == 350
        assert bus.register(m.id, "return_delay_time") == 0
        side = m.joint in ("0", "4", "8")
        assert bus.register(m.id, "position_p_gain") == (450 if side else 600)
        assert bus.register(m.id, "position_i_gain") == 0
        assert bus.register(m.id, "position_d_gain") == (150 if side else 200)
        assert bus.register(m.id, "profile_velocity") == 0
    assert hand.connected


def test_eeprom_is_written_only_when_it_differs(bus, hand):
    eeprom = {9, 11, 38}
    first = [p for p in bus.instructions(INST_WRITE) if p.params[0] in eeprom]
    assert len(first) == 3 * 16
    bus.clear_log()
    hand.reconnect()
    assert [p for p in bus.instructions(INST_WRITE) if p.params[0] in eeprom] == []
    assert bus.register(4, "operating_mode") == 5


def test_torque_on_holds_the_present_position_not_an_old_goal(config):
    with EmulatedBus(realtime=False, positions_ticks={3: 1500.0}) as bus:
        bus.set_register(3, "goal_position", 3900)  # left over from another program
        with DynamixelHand(bus.port_name, config):
            assert bus.register(3, "goal_position") == 1500
            bus.step(1.0)
            assert bus.register(3, "present_position") == 1500


def test_missing_motor_is_named(config):
    bus = EmulatedBus(ids=[i for i in range(16) if i != 7], realtime=False)
    with bus, pytest.raises(HandBusError, match=r"1 of 16 motors do not answer a ping: ID 7 \(joint '7'\)"):
        DynamixelHand(bus.port_name, config)


def test_no_motor_at_all_hints_at_power_and_baud(config):
    with EmulatedBus(ids=[], realtime=False) as bus, pytest.raises(HandBusError, match=r"16 of 16.*powered"):
        DynamixelHand(bus.port_name, dataclasses.replace(config, timeout_retries=0))


def test_a_port_that_does_not_exist(config, tmp_path):
    with pytest.raises(HandBusError, match="cannot open the hand's serial port"):
        DynamixelHand(str(tmp_path / "ttyUSB9"), config)


# ---------------------------------------------------------------------------------------------------------------
# Commands and state


def test_goal_positions_go_to_the_motor_of_each_joint_by_name(config):
    joints = list(config.joint_names)
    ids = list(range(16))
    random.Random(3).shuffle(ids)
    permuted = with_ids(config, dict(zip(joints, ids)))
    assert [m.id for m in permuted.motors] != [m.id for m in config.motors]
    targets = midpoints(permuted)
    with EmulatedBus(realtime=False) as bus, DynamixelHand(bus.port_name, permuted) as hand:
        hand.write_positions(targets)
        hand.read_state()  # a request-reply exchange: the bus has applied the sync write before answering
        for m in permuted.motors:
            assert bus.register(m.id, "goal_position") == 2048 + round(targets[m.joint] / RAD_PER_TICK), m.joint
        # ...and state comes back under the same names.
        bus.set_present(permuted.motor("5").id, position_ticks=2048 + 700)
        assert hand.read_state().positions["5"] == pytest.approx(700 * RAD_PER_TICK)


def test_positions_converge_and_read_back_in_radians_within_one_tick(bus, hand, config):
    targets = midpoints(config)
    hand.write_positions(targets)
    moving = hand.read_state()
    bus.step(0.05)
    assert hand.read_state().velocities["1"] > 0.5  # mid-move, towards the target
    bus.step(1.0)
    state = hand.read_state()
    for joint, q in targets.items():
        assert abs(state.positions[joint] - q) <= RAD_PER_TICK, joint
        assert moving.positions[joint] == 0.0
        assert abs(state.velocities[joint]) < 0.05
    assert set(state.efforts) == set(config.joint_names)


def test_velocity_and_current_units_and_sign(bus, config):
    flipped = dataclasses.replace(config, motors=tuple(dataclasses.replace(m, sign=-1) if m.joint == "2" else m
                                                       for m in config.motors))
    with DynamixelHand(bus.port_name, flipped) as hand:
        bus.set_present(1, position_ticks=2048 + 100, velocity_raw=100, current_raw=-200)
        bus.set_present(2, position_ticks=2048 + 100, velocity_raw=100, current_raw=-200)
        state = hand.read_state()
        assert state.positions["1"] == pytest.approx(100 * RAD_PER_TICK)
        assert state.velocities["1"] == pytest.approx(100 * VELOCITY_UNIT_RAD_S)
        assert state.efforts["1"] == pytest.approx(-0.2)  # A
        assert state.positions["2"] == pytest.approx(-100 * RAD_PER_TICK)
        assert state.velocities["2"] == pytest.approx(-100 * VELOCITY_UNIT_RAD_S)
        assert state.efforts["2"] == pytest.approx(0.2)


def test_a_status_packet_that_needs_byte_stuffing_is_read_correctly(bus, hand):
    # Present current -1 (FF FF) then velocity 253 (FD 00 00 00): FF FF FD on the wire, stuffed to FF FF FD FD.
    bus.set_present(6, position_ticks=2048, velocity_raw=0xFD, current_raw=-1)
    bus.clear_log()
    state = hand.read_state()
    assert any(b"\xff\xff\xfd\xfd" in raw[7:] for raw in bus.sent)
    assert state.velocities["6"] == pytest.approx(253 * VELOCITY_UNIT_RAD_S)
    assert state.efforts["6"] == pytest.approx(-0.001)
    assert state.positions["6"] == 0.0


def test_targets_are_clipped_to_the_joint_limits_with_one_warning(bus, hand, config, caplog):
    caplog.set_level(logging.WARNING, logger="hand_controller.drivers.dynamixel_hand")
    commanded = hand.write_positions({"0": 5.0, "1": -3.0, "2": 0.5})
    hand.read_state()
    assert commanded == {"0": 1.047, "1": -0.314, "2": 0.5}
    assert bus.register(config.motor("0").id, "goal_position") == 2048 + round(1.047 / RAD_PER_TICK)
    assert bus.register(config.motor("1").id, "goal_position") == 2048 - round(0.314 / RAD_PER_TICK)
    hand.write_positions({"0": 5.0, "1": -3.0})
    clip_warnings = [r for r in caplog.records if "clipped" in r.getMessage()]
    assert len(clip_warnings) == 2 and "'0'" in clip_warnings[0].getMessage()


def test_bad_targets_send_nothing(bus, hand):
    bus.clear_log()
    with pytest.raises(KeyError, match="thumb"):
        hand.write_positions({"0": 0.1, "thumb": 0.2})
    with pytest.raises(ValueError, match="nan"):
        hand.write_positions({"0": float("nan")})
    hand.read_state()
    assert [p.instruction for p in bus.instructions()] == [INST_SYNC_READ]


def test_write_positions_is_one_sync_write_packet(bus, hand, config):
    targets = midpoints(config)
    bus.clear_log()
    hand.write_positions(targets)
    assert bus.wait_received(1)
    hand.read_state()
    packets = bus.instructions()
    assert [p.instruction for p in packets] == [INST_SYNC_WRITE, INST_SYNC_READ]
    p = packets[0]
    assert (p.dxl_id, p.instruction) == (0xFE, INST_SYNC_WRITE)
    expected = bytearray([116, 0, 4, 0])
    for m in config.motors:
        expected += bytes([m.id]) + (2048 + round(targets[m.joint] / RAD_PER_TICK)).to_bytes(4, "little")
    assert p.raw == instruction_packet(0xFE, INST_SYNC_WRITE, bytes(expected))
    assert len(bus.sent) == 16  # all from the sync read: a sync write gets no status packets


def test_read_state_is_one_sync_read_packet(bus, hand, config):
    bus.clear_log()
    hand.read_state()
    packets = bus.instructions()
    assert [(p.dxl_id, p.instruction) for p in packets] == [(0xFE, INST_SYNC_READ)]
    params = packets[0].params
    assert int.from_bytes(params[:2], "little") == 126 and int.from_bytes(params[2:4], "little") == 10
    assert list(params[4:]) == [m.id for m in config.motors]
    assert len(bus.sent) == 16


def test_profile_velocity_limits_the_speed(config):
    slow = dataclasses.replace(config, motors=tuple(dataclasses.replace(m, profile_velocity_rad_s=1.0)
                                                    for m in config.motors))
    with EmulatedBus(realtime=False) as bus, DynamixelHand(bus.port_name, slow) as hand:
        assert bus.register(0, "profile_velocity") == round(1.0 / VELOCITY_UNIT_RAD_S)
        hand.write_positions({"1": 2.0})
        hand.read_state()
        bus.step(0.5)
        moved = hand.read_state().positions["1"]
        assert 0.45 < moved < 0.51


def test_close_disables_torque(bus, config):
    hand = DynamixelHand(bus.port_name, config)
    hand.close()
    assert all(bus.register(i, "torque_enable") == 0 for i in range(16))
    assert not hand.connected
    with pytest.raises(HandBusError, match="closed"):
        hand.read_state()


def test_torque_off_and_on(bus, hand):
    hand.torque(False)
    assert bus.register(9, "torque_enable") == 0
    hand.write_positions({"9": 1.0})
    hand.read_state()
    bus.step(1.0)
    assert bus.register(9, "present_position") == 2048  # no torque, no motion
    hand.torque(True)
    assert bus.register(9, "goal_position") == 2048  # the stale goal was replaced by the present position


def test_the_emulator_refuses_eeprom_writes_with_torque_on(bus, hand):
    """Why the driver disables torque before configuring: the motors would refuse otherwise."""
    port = sdk.PortHandler(bus.port_name)
    port.openPort()
    try:
        result, error = sdk.PacketHandler(2.0).write1ByteTxRx(port, 0, 11, 3)
    finally:
        port.closePort()
    assert (result, error) == (sdk.COMM_SUCCESS, ERR_ACCESS)
    assert bus.register(0, "operating_mode") == 5


# ---------------------------------------------------------------------------------------------------------------
# Faults


def test_unplugged_port_disconnects_and_refuses_writes_until_reconnect(bus, hand):
    bus.disconnect()
    with pytest.raises(HandBusError, match=r"serial port failed.*marked disconnected.*reconnect\(\)"):
        hand.read_state()
    assert not hand.connected
    with pytest.raises(HandBusError, match=r"is disconnected.*refusing writing goal positions until reconnect"):
        hand.write_positions({"0": 0.1})
    hand.reconnect(bus.reconnect())
    assert hand.connected
    hand.write_positions({"0": 0.1})
    hand.read_state()
    bus.step(1.0)
    assert hand.read_state().positions["0"] == pytest.approx(0.1, abs=RAD_PER_TICK)


def test_unplugged_port_is_noticed_by_a_write(bus, hand):
    bus.disconnect()
    with pytest.raises(HandBusError, match="writing goal positions"):
        hand.write_positions({"0": 0.1})
    assert not hand.connected


def test_silent_bus_times_out_and_disconnects(bus, hand):
    bus.disconnect("silent")
    with pytest.raises(HandBusError, match=r"no status packet from motor 0 \(joint '0'\).*2 attempts"):
        hand.read_state()
    assert not hand.connected
    with pytest.raises(HandBusError, match="refusing"):
        hand.write_positions({"0": 0.1})
    bus.reconnect()
    hand.reconnect()
    assert hand.read_state().positions["0"] == 0.0


def test_one_dropped_reply_is_retried(bus, hand):
    bus.drop_next(1)
    bus.clear_log()
    hand.read_state()
    assert len(bus.instructions(INST_SYNC_READ)) == 2
    assert hand.connected


def test_one_corrupted_reply_is_retried(bus, hand):
    bus.set_present(0, position_ticks=2048 + 50)
    bus.corrupt_next(1)
    bus.clear_log()
    state = hand.read_state()
    assert len(bus.instructions(INST_SYNC_READ)) == 2
    assert state.positions["0"] == pytest.approx(50 * RAD_PER_TICK)


def test_persistent_corruption_fails_clearly_and_recovers(bus, hand, config):
    attempts = config.corrupt_retries + 1
    bus.corrupt_next(16 * attempts)  # every status packet of every attempt
    with pytest.raises(HandBusError, match=rf"corrupted status packet.*motor 0 \(joint '0'\).*{attempts} attempts"):
        hand.read_state()
    assert hand.connected  # the bus answers, just badly: not a disconnect
    assert len(hand.read_state().positions) == 16


def test_corruption_with_no_retries_fails_on_the_first(bus, config):
    with DynamixelHand(bus.port_name, dataclasses.replace(config, corrupt_retries=0)) as hand:
        bus.corrupt_next(1)
        with pytest.raises(HandBusError, match="1 attempts"):
            hand.read_state()


def test_hardware_error_is_reported_with_the_joint_and_the_state(bus, hand, config):
    dxl_id = config.motor("3").id
    bus.set_hardware_error(dxl_id, HW_OVERLOAD)
    with pytest.raises(HandHardwareError, match=r"motor 3 \(joint '3'\): overload \(0x20\)") as info:
        hand.read_state()
    assert info.value.errors == {"3": HW_OVERLOAD}
    assert set(info.value.state.positions) == set(config.joint_names)
    assert bus.register(dxl_id, "torque_enable") == 0  # the motor dropped torque
    assert hand.connected
    assert [p.params[:2] for p in bus.instructions(INST_READ)][-1] == bytes([70, 0])


def test_hardware_error_at_start(config):
    with EmulatedBus(realtime=False) as bus:
        bus.set_hardware_error(12, 0x04)
        with pytest.raises(HandHardwareError, match=r"starting up.*motor 12 \(joint '12'\): overheating"):
            DynamixelHand(bus.port_name, config)


# ---------------------------------------------------------------------------------------------------------------
# Rate


def test_one_read_and_write_cycle_fits_a_100_hz_loop(config):
    with EmulatedBus() as bus, DynamixelHand(bus.port_name, config) as hand:
        targets = midpoints(config)
        cycles = []
        for _ in range(100):
            start = time.perf_counter()
            hand.read_state()
            hand.write_positions(targets)
            cycles.append(time.perf_counter() - start)
    assert statistics.median(cycles) < 0.010


def test_a_goal_that_would_need_byte_stuffing_is_refused(bus, hand):
    """dynamixel-sdk 4.1.0 sends instruction packets unstuffed; the driver refuses the one goal that would
    contain FF FF FD (a position 32 turns away, as FF FF FD FF) instead of sending it."""
    hand.torque(False)
    bus.set_present(0, position_ticks=-131073)
    bus.clear_log()
    with pytest.raises(HandBusError, match="byte stuffing"):
        hand.torque(True)
    assert bus.instructions(INST_SYNC_WRITE) == []


def test_the_reply_deadline_follows_the_configured_latency_timer(config):
    # The SDK's own deadline is 2 x 16 ms + 2 ms + transfer time; the config's latency timer replaces the 16.
    from hand_controller.drivers.dynamixel_hand import _PortHandler

    fast, slow = _PortHandler("/dev/null", 16.0), _PortHandler("/dev/null", LATENCY_TIMER_MS)
    for port in (fast, slow):
        port.tx_time_per_byte = 0.01
        port.setPacketTimeout(20)
    assert fast.packet_timeout == pytest.approx(0.2 + 34.0)
    assert slow.packet_timeout == pytest.approx(0.2 + 2 * LATENCY_TIMER_MS + 2.0)
    with pytest.raises(ValueError, match="latency_timer_ms"):
        dataclasses.replace(config, latency_timer_ms=0.0)


def test_waiting_for_a_reply_sleeps_in_select_instead_of_spinning():
    # dynamixel-sdk's receive loop calls readPort without sleeping until the reply is whole or its deadline
    # passes; on a non-blocking port that spun a whole CPU (and the GIL, starving the driver's ROS executor)
    # for as long as each reply took. The port waits on the line instead: a timed-out reply is a few reads.
    import os

    from hand_controller.drivers.dynamixel_hand import _PortHandler

    master, slave = os.openpty()
    port = _PortHandler(os.ttyname(slave), 20.0)
    try:
        assert port.openPort()
        reads = []
        read = port.readPort
        port.readPort = lambda n: reads.append(n) or read(n)
        port.setPacketTimeout(11)
        _rx, result = sdk.PacketHandler(2.0).rxPacket(port, False)
        assert result == sdk.COMM_RX_TIMEOUT
        assert len(reads) <= 5, f"{len(reads)} reads while waiting 42 ms for a reply that never came"
        os.write(master, status_packet(3, 0, b"\x01\x02"))  # bytes that arrive are read as before
        port.setPacketTimeout(13)
        rx, result = sdk.PacketHandler(2.0).rxPacket(port, False)
        assert result == sdk.COMM_SUCCESS and bytes(rx[9:11]) == b"\x01\x02"
    finally:
        port.closePort()
        os.close(master)
        os.close(slave)

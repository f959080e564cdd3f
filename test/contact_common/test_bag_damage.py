"""Damaged bags: a bit flip inside an MCAP chunk, a wrong MCAP profile, non-CDR topics, empty files and bags
without messages give a clear error naming the problem; what is readable is still read (the chunks before and
after a corrupt one); ``contact_bag info`` shows the readable part and exits 2.  The writer stores each chunk's
CRC, so such damage is seen at all."""

from __future__ import annotations

import binascii
import signal
import struct
from pathlib import Path

import pytest

from contact_common.bag import BagError, BagWriter, make_qos, open_bag
from contact_common.bag_cli import main
from contact_common.testing import wait_until

T0_NS = 1_700_000_000 * 10**9
N = 1200  # 2 KiB strings: a chunk closes after 1 MiB, so 3 chunks


def write_bag(path: Path) -> list[tuple[int, bytes]]:
    writer = BagWriter(path)
    string = writer.typestore.types["std_msgs/msg/String"]
    out = []
    with writer:
        writer.add_topic("/chatter", "std_msgs/msg/String", [make_qos()])
        for i in range(N):
            data = bytes(writer.typestore.serialize_cdr(string(data=f"{i:06d}" * 340), "std_msgs/msg/String"))
            writer.write("/chatter", T0_NS + i * 10**7, data)
            out.append((T0_NS + i * 10**7, data))
    return out


def chunks(data: bytes) -> list[tuple[int, int, int]]:
    """(offset, length, crc) of each chunk record of an MCAP file's data section (read here, independently)."""
    found, pos = [], 8
    while pos + 9 <= len(data):
        opcode, length = data[pos], struct.unpack_from("<Q", data, pos + 1)[0]
        if opcode in (0x02, 0x0F):
            break
        if opcode == 0x06:
            if pos + 9 + 28 > len(data):  # a chunk header still being written (the file is read while it grows)
                break
            found.append((pos, length, struct.unpack_from("<I", data, pos + 9 + 24)[0]))
        pos += 9 + length
    return found


@pytest.fixture
def bag(tmp_path) -> tuple[Path, list]:
    written = write_bag(tmp_path / "bag")
    return tmp_path / "bag", written


def storage(path: Path) -> Path:
    return next(path.glob("*.mcap"))


def test_the_writer_stores_every_chunk_crc(bag):
    path, _ = bag
    data = storage(path).read_bytes()
    found = chunks(data)
    assert len(found) >= 3
    for offset, length, crc in found:
        body = data[offset + 9 : offset + 9 + length]
        (name_len,) = struct.unpack_from("<I", body, 28)
        assert body[32 : 32 + name_len] == b""  # uncompressed, as Jazzy's default
        records = body[32 + name_len + 8 :]
        assert crc != 0 and crc == binascii.crc32(records)


def test_a_bit_flip_in_a_chunk_is_named_and_the_other_chunks_are_read(bag, capsys):
    path, written = bag
    mcap = storage(path)
    data = bytearray(mcap.read_bytes())
    offset, length, _ = chunks(bytes(data))[1]
    data[offset + length // 2] ^= 0x04  # inside the second chunk's messages
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError) as err:
        open_bag(path)
    assert f"chunk 1 at byte {offset}" in str(err.value) and "corrupt: Chunk checksum mismatch" in str(err.value)
    damaged = open_bag(path, salvage=True)
    assert "corrupt chunk(s)" in damaged.problem and "(skipped)" in damaged.problem
    got = []
    with pytest.raises(BagError, match="damaged bag"):
        got.extend((m.timestamp_ns, m.data) for m in damaged.messages())
    assert 0 < len(got) < len(written) and set(got) <= set(written)
    assert got[-1] == written[-1] and got[0] == written[0]  # the chunks before and after the corrupt one
    assert main(["contact_bag", "info", str(path)]) == 2
    out, errors = capsys.readouterr()
    assert f"Messages:          {len(got)}" in out and "Damaged:" in out
    assert errors.count("\n") == 1 and "Chunk checksum mismatch" in errors


def test_a_wrong_mcap_profile_is_refused_by_name(bag):
    path, _ = bag
    mcap = storage(path)
    data = mcap.read_bytes()
    at = data.index(b"ros2")
    mcap.write_bytes(data[:at] + b"ros1" + data[at + 4 :])
    for salvage in (False, True):  # never played: ROS 1 payloads are not ROS 2 CDR
        with pytest.raises(BagError, match=r"MCAP profile 'ros1', not 'ros2': not a rosbag2 recording"):
            open_bag(path, salvage=salvage)


def test_topics_not_in_cdr_are_refused_by_name(bag):
    path, _ = bag
    mcap = storage(path)
    data = bytearray(mcap.read_bytes().replace(b"\x03\x00\x00\x00cdr", b"\x03\x00\x00\x00jsn"))
    for offset, length, _ in chunks(bytes(data)):  # as a writer of such a file would have stored them
        records = data[offset + 9 + 32 + 8 : offset + 9 + length]
        struct.pack_into("<I", data, offset + 9 + 24, binascii.crc32(records))
    mcap.write_bytes(bytes(data))
    for salvage in (False, True):  # the bare file (a bag directory's metadata.yaml names the encoding too)
        with pytest.raises(BagError, match=r"topics not serialised as ROS 2 CDR: /chatter \('jsn'\)"):
            open_bag(mcap, salvage=salvage)


def test_empty_files_and_bags_without_messages(tmp_path, capsys):
    (tmp_path / "empty.mcap").write_bytes(b"")
    for salvage in (False, True):
        with pytest.raises(BagError, match="empty file"):
            open_bag(tmp_path / "empty.mcap", salvage=salvage)
    writer = BagWriter(tmp_path / "silent")
    with writer:
        writer.add_topic("/chatter", "std_msgs/msg/String")
    assert main(["contact_bag", "info", str(tmp_path / "silent")]) == 0
    assert "Messages:          0" in capsys.readouterr().out
    assert main(["contact_bag", "play", str(tmp_path / "silent")]) == 2
    assert "the bag holds no messages (topics: /chatter)" in capsys.readouterr().err


def complete_chunk_messages(data: bytes) -> int:
    """Message records inside the chunks that are wholly in ``data`` (parsed here, independently)."""
    count = 0
    for offset, length, _ in chunks(data):
        if offset + 9 + length > len(data):
            continue
        body = data[offset + 9 : offset + 9 + length]
        (name_len,) = struct.unpack_from("<I", body, 28)
        records, pos = body[32 + name_len + 8 :], 0
        while pos + 9 <= len(records):
            count += records[pos] == 0x05
            pos += 9 + struct.unpack_from("<Q", records, pos + 1)[0]
    return count


@pytest.mark.dds
def test_a_recorder_killed_mid_recording_leaves_its_complete_chunks_readable(ros, launch, tmp_path):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from std_msgs.msg import String

    topic, out = "/sigkill_stream", tmp_path / "killed"
    pub = ros.publisher(String, topic, QoSProfile(depth=200, reliability=ReliabilityPolicy.RELIABLE))
    recorder = launch("contact_bag", "record", "-o", out, topic)
    ros.wait_for_subscribers(topic, timeout=30.0)
    sent = [f"{i:06d} " + "x" * 100_000 for i in range(60)]  # ~100 kB each: a chunk per ~10 messages
    for text in sent:
        pub.publish(String(data=text))
    mcap = out / "killed.mcap"
    wait_until(lambda: mcap.is_file() and complete_chunk_messages(mcap.read_bytes()) >= 40, 30.0,
               "four chunks on disk")
    recorder.send(signal.SIGKILL)  # no footer, no summary, no metadata.yaml
    recorder.wait(10.0)
    with pytest.raises(BagError, match="truncated MCAP file"):
        open_bag(out)
    on_disk = complete_chunk_messages(mcap.read_bytes())
    bag = open_bag(out, salvage=True)
    got = []
    with pytest.raises(BagError, match="damaged bag"):
        got.extend(bag.deserialize(m).data for m in bag.messages())
    assert len(got) >= on_disk >= 40
    assert got == sent[: len(got)]  # in order, intact, nothing missing before the cut

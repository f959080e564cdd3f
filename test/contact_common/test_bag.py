"""``contact_bag`` across processes: play → record round trip, rate, /clock, pause, damaged bags.

Every wait is for DDS matching or for messages (the player's ``--wait-for-subscribers``,
the harness's ``wait_for_*``), never a fixed sleep.
"""

from __future__ import annotations

import dataclasses
import shutil
import signal
from pathlib import Path

import numpy as np
import pytest
from rosbags.interfaces import QosDurability

from contact_common.bag import BagWriter, ensure_types, make_qos, median, open_bag

pytestmark = pytest.mark.dds

T0_NS = 1_700_000_000 * 10**9
DURATION_S = 1.5
TOPICS = ["/chatter", "/pose", "/points", "/objects", "/robot_description"]
PROCESS_TIMEOUT_S = 20.0


def plain(value: object) -> object:
    """A message as nested builtins, so that equality is element-wise (numpy arrays included)."""
    if isinstance(value, np.ndarray):
        return (value.dtype.str, value.shape, value.tobytes())
    if dataclasses.is_dataclass(value):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, list | tuple):
        return [plain(v) for v in value]
    return value


def _header(ts, stamp_ns: int, frame: str):
    t = ts.types
    return t["std_msgs/msg/Header"](
        stamp=t["builtin_interfaces/msg/Time"](sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=frame
    )


def _cloud(ts, stamp_ns: int, n: int, seed: int):
    t = ts.types
    field = t["sensor_msgs/msg/PointField"]
    data = np.random.default_rng(seed).random((n, 4), dtype=np.float32)
    return t["sensor_msgs/msg/PointCloud2"](
        header=_header(ts, stamp_ns, "camera"),
        height=1,
        width=n,
        fields=[field(name=c, offset=4 * k, datatype=7, count=1) for k, c in enumerate(("x", "y", "z", "rgb"))],
        is_bigendian=False,
        point_step=16,
        row_step=16 * n,
        data=np.frombuffer(data.tobytes(), dtype=np.uint8),
        is_dense=True,
    )


@pytest.fixture(scope="module")
def source_bag(tmp_path_factory) -> Path:
    """1.5 s: String at 100 Hz, PoseStamped at 50 Hz, a 1 MiB PointCloud2 at 10 Hz,
    ObjectCloudArray at 4 Hz and one latched (transient-local) String: 247 messages."""
    path = tmp_path_factory.mktemp("source") / "bag"
    writer = BagWriter(path)
    ts = writer.typestore
    ensure_types(ts, ["contact_interfaces/msg/ObjectCloudArray"])
    t = ts.types
    with writer:
        for topic, msgtype in [
            ("/chatter", "std_msgs/msg/String"),
            ("/pose", "geometry_msgs/msg/PoseStamped"),
            ("/points", "sensor_msgs/msg/PointCloud2"),
            ("/objects", "contact_interfaces/msg/ObjectCloudArray"),
        ]:
            writer.add_topic(topic, msgtype, [make_qos()])
        writer.add_topic("/robot_description", "std_msgs/msg/String", [make_qos(durability="transient_local", depth=1)])

        def write(topic: str, stamp: int, msg) -> None:
            writer.write(topic, stamp, bytes(ts.serialize_cdr(msg, msg.__msgtype__)))

        write("/robot_description", T0_NS, t["std_msgs/msg/String"](data="<robot name='leap'/>"))
        for i in range(int(DURATION_S * 100)):
            stamp = T0_NS + i * 10_000_000
            write("/chatter", stamp, t["std_msgs/msg/String"](data=f"hello {i}"))
            if i % 2 == 0:
                pose = t["geometry_msgs/msg/PoseStamped"](
                    header=_header(ts, stamp, "base"),
                    pose=t["geometry_msgs/msg/Pose"](
                        position=t["geometry_msgs/msg/Point"](x=0.001 * i, y=0.0, z=0.5),
                        orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                    ),
                )
                write("/pose", stamp + 500_000, pose)
            if i % 10 == 3:
                write("/points", stamp, _cloud(ts, stamp, 65536, i))  # 1 MiB of points
            if i % 25 == 7:
                objects = [
                    t["contact_interfaces/msg/ObjectCloud"](
                        header=_header(ts, stamp, "base"),
                        id=f"obj{k}",
                        label="cup",
                        score=0.9,
                        cloud=_cloud(ts, stamp, 256, i + k),
                        pose=t["geometry_msgs/msg/Pose"](
                            position=t["geometry_msgs/msg/Point"](x=0.1 * k, y=0.0, z=0.0),
                            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
                        ),
                        size=t["geometry_msgs/msg/Vector3"](x=0.1, y=0.1, z=0.1),
                    )
                    for k in range(2)
                ]
                array = t["contact_interfaces/msg/ObjectCloudArray"](header=_header(ts, stamp, "base"), objects=objects)
                write("/objects", stamp + 250_000, array)
    return path


def _finish(proc, expect: int = 0) -> str:
    rc = proc.wait(PROCESS_TIMEOUT_S)
    out = proc.output()
    assert rc == expect, f"{proc.describe()} exited {rc}, expected {expect}:\n{out}"
    assert "Traceback" not in out, out
    return out


def test_recorded_bag_replays_to_an_identical_stream(ros, launch, source_bag, tmp_path):
    recorded = tmp_path / "recorded"
    recorder = launch("contact_bag", "record", "-o", recorded, *TOPICS)
    ros.wait_for_node("bag_recorder")
    player = launch("contact_bag", "play", source_bag, "--wait-for-subscribers", "15")
    for topic in TOPICS:  # the recorder subscribes once it sees the player's publishers
        ros.wait_for_subscribers(topic, timeout=15.0)
        ros.wait_for_publishers(topic, timeout=15.0)
    advertised = {t: ros.node.get_publishers_info_by_topic(t) for t in TOPICS}
    _finish(player)
    recorder.send(signal.SIGINT)
    out = _finish(recorder)
    with open_bag(source_bag) as src, open_bag(recorded) as rec:
        assert f"5 topics, {src.message_count} messages" in out
        assert rec.storage == "mcap" and rec.problem is None
        assert {t: i.count for t, i in rec.topics.items()} == {t: i.count for t, i in src.topics.items()}
        src_stream, rec_stream = list(src.messages()), list(rec.messages())
        for topic in TOPICS:
            src_msgs = [plain(src.deserialize(m)) for m in src_stream if m.topic == topic]
            rec_msgs = [plain(rec.deserialize(m)) for m in rec_stream if m.topic == topic]
            assert rec_msgs == src_msgs, f"{topic}: recorded messages differ from the source"
            # The hashes rosbags computes are the ones rclpy advertises for the same types.
            hashes = {str(p.topic_type_hash) for p in advertised[topic]}  # only the player publishes
            assert hashes == {rec.topics[topic].type_hash}, topic
        latched = rec.topics["/robot_description"].offered_qos
        assert latched and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in latched)

        # Replay timing: recorded offsets against the source's (the latched message goes
        # out at once and is received whenever the recorder matched, so it is left out).
        def offsets(stream):
            return {
                (m.topic, k): m.timestamp_ns
                for topic in TOPICS[:-1]
                for k, m in enumerate(x for x in stream if x.topic == topic)
            }

        src_t, rec_t = offsets(src_stream), offsets(rec_stream)
        shift = median([rec_t[k] - src_t[k] for k in src_t])
        errors_ms = [abs(rec_t[k] - src_t[k] - shift) / 1e6 for k in src_t]
        print(f"\nreplay timing error: median {median(errors_ms):.3f} ms, max {max(errors_ms):.3f} ms")
        assert median(errors_ms) < 20.0


def _play_chatter(ros, launch, bag: Path, topic: str, *args: str):
    """Play the bag's /chatter as ``topic``, a topic of this test alone.

    The harness node lives for the session and keeps its subscriptions: on a shared topic
    ``--wait-for-subscribers`` could be satisfied by an earlier test's reader before this
    test's reader matched.
    """
    from std_msgs.msg import String

    buffer = ros.subscribe(String, topic, qos=1000)
    args = (*args, "--topics", "/chatter", "--remap", f"/chatter:={topic}", "--wait-for-subscribers")
    return buffer, launch("contact_bag", "play", bag, *args)


def test_rate_two_halves_the_wall_duration(ros, launch, source_bag):
    chatter, player = _play_chatter(ros, launch, source_bag, "/rate_chatter", "--rate", "2")
    messages = chatter.wait_for(150, timeout=PROCESS_TIMEOUT_S)
    _finish(player)
    assert [m.data for m in messages] == [f"hello {i}" for i in range(150)]
    span_s = (chatter.stamps_ns[-1] - chatter.stamps_ns[0]) / 1e9
    bag_span_s = 1.49
    assert 0.3 * bag_span_s < span_s < 0.75 * bag_span_s, span_s


def test_clock_follows_bag_time(ros, launch, source_bag):
    from rosgraph_msgs.msg import Clock

    clock = ros.subscribe(Clock, "/clock", qos=100)
    chatter, player = _play_chatter(ros, launch, source_bag, "/clock_chatter", "--clock", "50")
    # Over the whole playback: while the player waits for its subscribers, its clock stands at the bag's start
    # (the first ten ticks were all one instant on a loaded machine).
    chatter.wait_for(150, timeout=PROCESS_TIMEOUT_S)
    _finish(player)
    end = chatter.stamps_ns[-1]  # the ticks received while the bag's messages played
    received = clock.wait_for(10, timeout=PROCESS_TIMEOUT_S)
    ticks = [m for m, t in zip(received, clock.stamps_ns, strict=False) if t <= end]
    stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in ticks]
    assert stamps == sorted(stamps)
    assert all(T0_NS <= s <= T0_NS + int(DURATION_S * 1e9) for s in stamps)
    assert stamps[-1] > stamps[0]


def test_start_paused_waits_for_resume(ros, launch, source_bag):
    from std_srvs.srv import Trigger

    chatter, player = _play_chatter(ros, launch, source_bag, "/paused_chatter", "--start-paused")
    stepped = ros.call(Trigger, "/bag_player/play_next", Trigger.Request())
    assert stepped.success, stepped.message
    assert [m.data for m in chatter.wait_for(1)] == ["hello 0"]
    assert len(chatter) == 1 and player.alive()  # still paused: nothing but the stepped message
    resumed = ros.call(Trigger, "/bag_player/resume", Trigger.Request())
    assert resumed.success
    messages = chatter.wait_for(150, timeout=PROCESS_TIMEOUT_S)
    _finish(player)
    assert [m.data for m in messages] == [f"hello {i}" for i in range(150)]


def test_corrupt_bag_exits_2_with_one_line(launch, tmp_path):
    garbage = tmp_path / "garbage.mcap"
    garbage.write_bytes(np.random.default_rng(0).bytes(10_000))
    out = _finish(launch("contact_bag", "play", garbage), expect=2)
    assert "not an MCAP file" in out and out.count("\n") == 1
    empty = tmp_path / "empty"
    empty.mkdir()
    out = _finish(launch("contact_bag", "play", empty), expect=2)
    assert "not a rosbag2 bag" in out


def test_unknown_type_and_bad_remap_exit_2(launch, source_bag, tmp_path):
    from rosbags.typesys import get_types_from_msg

    writer = BagWriter(tmp_path / "unknown")
    writer.typestore.register(get_types_from_msg("int32 value", "nope_msgs/msg/Nothing"))
    with writer:
        writer.add_topic("/nothing", "nope_msgs/msg/Nothing")
        msg = writer.typestore.types["nope_msgs/msg/Nothing"](value=1)
        writer.write("/nothing", T0_NS, bytes(writer.typestore.serialize_cdr(msg, "nope_msgs/msg/Nothing")))
    out = _finish(launch("contact_bag", "play", tmp_path / "unknown"), expect=2)
    assert "unknown message type nope_msgs/msg/Nothing" in out and out.count("\n") == 1
    out = _finish(launch("contact_bag", "play", source_bag, "--remap", "/chatter=/other"), expect=2)
    assert "bad remap" in out and out.count("\n") == 1


def test_truncated_bag_plays_what_is_readable_then_exits_2(ros, launch, source_bag, tmp_path):
    damaged = tmp_path / "damaged"
    shutil.copytree(source_bag, damaged)
    mcap = damaged / "bag.mcap"
    with mcap.open("r+b") as f:
        f.truncate(mcap.stat().st_size // 2)
    bag = open_bag(damaged, salvage=True)
    readable = bag.topics["/chatter"].count
    assert readable and readable < 150

    chatter, player = _play_chatter(ros, launch, damaged, "/damaged_chatter", "--rate", "4")
    out = _finish(player, expect=2)
    assert "damaged bag" in out
    assert [m.data for m in chatter.wait_for(readable)] == [f"hello {i}" for i in range(readable)]

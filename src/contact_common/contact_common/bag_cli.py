"""``contact_bag``: record, play and inspect rosbag2 bags without a ROS install.

    contact_bag record [-o OUT_DIR] [--storage mcap|sqlite3] [-a | TOPIC ...] [--exclude REGEX]
                       [--duration S] [--max-messages N] [--ros-args ...]
    contact_bag play BAG [--rate R] [--loop] [--start-paused] [--clock [HZ]] [--topics T ...]
                     [--remap FROM:=TO ...] [--start-offset S] [--wait-for-subscribers [TIMEOUT_S]]
                     [--read-ahead N] [--ros-args ...]
    contact_bag info BAG

``record`` and ``play`` are nodes (``bag_recorder``, ``bag_player``) run by
:func:`contact_common.node.run_node`; the bag handling itself is :mod:`contact_common.bag`.
Bad input (missing path, not a bag, damaged file, unknown type, bad remap) is one line on
stderr and exit code 2.  Damaged MCAP bags (cut, a corrupt chunk): ``info`` prints the
summary of the readable part (with a ``Damaged:`` line) and then the error; ``play`` warns,
plays every readable message (the chunks before and after a corrupt one) and exits 2.  A
bag without messages, an MCAP file whose profile is not ``ros2`` and topics not in CDR are
refused by ``play`` (exit 2).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import importlib
import os
import queue
import re
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime

from contact_common.bag import (
    Bag,
    BagError,
    BagMessage,
    BagWriter,
    PlaybackClock,
    QueuedBagWriter,
    format_info,
    median,
    open_bag,
    playback_qos,
    recording_qos,
    split_type,
)
from contact_common.node import (
    EXIT_OK,
    Endpoint,
    NodeInterface,
    NodeStartError,
    Param,
    declare_parameters,
    run_node,
    split_ros_args,
)

EXIT_BAD_INPUT = 2
PROG = "contact_bag"

RECORDER_INTERFACE = NodeInterface(
    package="contact_common",
    executable=f"{PROG} record [-o OUT_DIR] [--storage mcap|sqlite3] [-a | TOPIC ...] [options]",
    node_name="bag_recorder",
    summary="records topics into a rosbag2 bag (MCAP or SQLite 3) that Jazzy's `ros2 bag` reads",
    parameters=(
        Param("discovery_period_s", 0.5, "how often topics not yet recorded are looked for"),
        Param("queue_depth", 1000, "subscription depth (KEEP_LAST); sized so a lagging writer loses nothing"),
    ),
    subscriptions=(
        Endpoint(
            "<recorded topics>",
            "any",
            "raw CDR; reliability and durability matched to the topic's publishers",
            qos="matched",
        ),
    ),
)

PLAYER_INTERFACE = NodeInterface(
    package="contact_common",
    executable=f"{PROG} play BAG [options]",
    node_name="bag_player",
    summary="publishes a rosbag2 bag's messages (raw CDR) at their recorded times",
    publications=(
        Endpoint("<bag topics>", "as recorded", "the bag's messages at recorded time / rate", qos="as recorded"),
        Endpoint("/clock", "rosgraph_msgs/msg/Clock", "bag time at --clock HZ, for use_sim_time nodes"),
    ),
    services=(
        Endpoint("~/pause", "std_srvs/srv/Trigger", "pause playback (bag time stops)", qos="-"),
        Endpoint("~/resume", "std_srvs/srv/Trigger", "resume playback (also ends --start-paused)", qos="-"),
        Endpoint("~/toggle_paused", "std_srvs/srv/Trigger", "pause if playing, else resume", qos="-"),
        Endpoint("~/play_next", "std_srvs/srv/Trigger", "while paused: publish the next message now", qos="-"),
    ),
)

# Both nodes of this executable, for the README node table.
INTERFACES = (RECORDER_INTERFACE, PLAYER_INTERFACE)


class UnknownMessageType(LookupError):
    pass


def message_class(msgtype: str) -> type:
    """The generated Python class of ``"pkg/msg/Type"`` (rosidl_runtime_py is not available)."""
    try:
        pkg, kind, name = split_type(msgtype)
    except BagError as exc:
        raise UnknownMessageType(str(exc)) from None
    if kind not in ("msg", "srv", "action"):  # srv/action: their _Event/_Feedback... topic types
        raise UnknownMessageType(f"{msgtype!r} is not an interface type name (expected pkg/msg/Type)")
    try:
        module = importlib.import_module(f"{pkg}.{kind}")
    except ImportError:
        raise UnknownMessageType(
            f"unknown message type {msgtype}: Python package {pkg}.{kind} is not installed"
        ) from None
    cls = getattr(module, name, None)
    if not isinstance(cls, type) or not hasattr(cls, "get_fields_and_field_types"):
        raise UnknownMessageType(f"unknown message type {msgtype}: {pkg}.{kind} has no {name}")
    return cls


# --------------------------------------------------------------------------- QoS ↔ rclpy


def to_rclpy_qos(qos: Qos) -> QoSProfile:
    """The history, depth, reliability and durability of a rosbags profile (deadline etc. stay default)."""
    return QoSProfile(
        history=HistoryPolicy[qos.history.name],
        depth=max(qos.depth, 1),
        reliability=ReliabilityPolicy[qos.reliability.name],
        durability=DurabilityPolicy[qos.durability.name],
    )


def _time(duration: Any) -> QosTime:
    return QosTime(*divmod(int(duration.nanoseconds), 10**9))


def _enum(target: Any, name: str) -> Any:
    return target[name] if name in target.__members__ else target.UNKNOWN


def from_rclpy_qos(profile: QoSProfile) -> Qos:
    """A publisher's offered profile (from the graph) as rosbag2 stores it."""
    return Qos(
        _enum(QosHistory, profile.history.name),
        int(profile.depth),
        _enum(QosReliability, profile.reliability.name),
        _enum(QosDurability, profile.durability.name),
        _time(profile.deadline),
        _time(profile.lifespan),
        _enum(QosLiveliness, profile.liveliness.name),
        _time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


# --------------------------------------------------------------------------- record


@dataclasses.dataclass(frozen=True)
class RecordOptions:
    output: Path
    storage: str = "mcap"
    all_topics: bool = False
    topics: tuple[str, ...] = ()
    exclude: re.Pattern | None = None
    duration_s: float | None = None
    max_messages: int | None = None


class BagRecorder(Node):
    """Subscribes (raw) to the wanted topics as they appear and queues every message to the writer."""

    def __init__(self, options: RecordOptions):
        super().__init__(RECORDER_INTERFACE.node_name)
        declare_parameters(self, RECORDER_INTERFACE)
        period_s = float(self.get_parameter("discovery_period_s").value)
        self._depth = int(self.get_parameter("queue_depth").value)
        if period_s <= 0 or self._depth < 1:
            raise NodeStartError("discovery_period_s must be > 0 and queue_depth >= 1")

        self.options = options
        self._wanted = {self.resolve_topic_name(t) for t in options.topics}
        try:
            self.writer = QueuedBagWriter(BagWriter(options.output, options.storage)).start()
        except BagError as exc:
            raise NodeStartError(str(exc)) from None
        self.count = 0
        self._sim_time = bool(self.get_parameter("use_sim_time").value)
        self._recorded: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._started = time.monotonic()
        self._timer = self.create_timer(period_s, self._discover)
        self.get_logger().info(f"recording to {options.output} ({options.storage})")
        self._discover()

    def _wants(self, topic: str) -> bool:
        from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

        if self.options.exclude is not None and self.options.exclude.search(topic):
            return False
        if topic in self._wanted:
            return True
        return self.options.all_topics and not topic_or_service_is_hidden(topic)

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped or not self._wants(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # its QoS is matched to the publishers': wait for one
            self._subscribe(topic, types, [from_rclpy_qos(p.qos_profile) for p in publishers])

    def _subscribe(self, topic: str, types: Sequence[str], offered: list[Qos]) -> None:
        msgtype = types[0]
        if len(types) > 1:
            self.get_logger().warning(f"{topic} has several types {list(types)}; recording {msgtype}")
        try:
            cls = message_class(msgtype)
            self.writer.add_topic(topic, msgtype, offered)
        except (UnknownMessageType, BagError) as exc:
            self.get_logger().error(f"not recording {topic}: {exc}")
            self._skipped.add(topic)
            return
        qos = to_rclpy_qos(recording_qos(offered, self._depth))
        # Two-argument callback: rclpy passes the message info, whose receive stamp is the record time.
        self._recorded[topic] = self.create_subscription(
            cls, topic, functools.partial(self._on_message, topic), qos, raw=True
        )
        self.get_logger().info(
            f"recording {topic} [{msgtype}] ({qos.reliability.name.lower()}, {qos.durability.name.lower()})"
        )

    def _on_message(self, topic: str, data: bytes, info: Any) -> None:
        if self.options.max_messages is not None and self.count >= self.options.max_messages:
            return
        # As rosbag2: the receive time; the DDS reception stamp (system clock) is free of executor
        # delay, under use_sim_time the node's clock is the bag's time base.
        stamp = 0 if self._sim_time else _received_ns(info)
        self.writer.write(topic, stamp or self.get_clock().now().nanoseconds, data)
        self.count += 1

    def _drain(self) -> None:
        """Record what the DDS readers hold but the (now stopped) executor did not hand out."""
        for topic, sub in self._recorded.items():
            with sub.handle:
                while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                    self._on_message(topic, *taken)

    def done(self) -> bool:
        if self.writer.error is not None:
            return True
        if self.options.max_messages is not None and self.count >= self.options.max_messages:
            return True
        return self.options.duration_s is not None and time.monotonic() - self._started >= self.options.duration_s

    def close(self) -> None:
        """Called by run_node after the executor stopped: write what is queued and close the bag."""
        self._timer.cancel()
        try:
            self._drain()
        finally:
            self.writer.close()

    def summary(self) -> str:
        counts = self.writer.writer.counts
        types = self.writer.writer.types
        lines = [
            f"{self.options.output} ({self.options.storage}): {len(counts)} topics, {sum(counts.values())} messages"
        ]
        lines += [f"  {t}  {types[t]}  {counts[t]}" for t in sorted(counts)]
        missing = sorted(self._wanted - set(counts))
        if missing:
            lines.append(f"  never published: {', '.join(missing)}")
        return "\n".join(lines)


def _received_ns(info: Any) -> int:
    if isinstance(info, dict):
        return int(info.get("received_timestamp", 0) or 0)
    return int(getattr(info, "received_timestamp", 0) or 0)


# --------------------------------------------------------------------------- play


@dataclasses.dataclass(frozen=True)
class PlayOptions:
    topics: tuple[str, ...]
    rate: float = 1.0
    loop: bool = False
    start_paused: bool = False
    clock_hz: float | None = None
    remaps: dict[str, str] = dataclasses.field(default_factory=dict)
    start_offset_s: float = 0.0
    wait_for_subscribers_s: float | None = None
    read_ahead: int = 1000
    linger_s: float = 0.0


_END = object()
_LOOP = object()


class BagPlayer(Node):
    """Publishes a bag's raw messages from a playback thread; a reader thread reads ahead."""

    def __init__(self, bag: Bag, options: PlayOptions, classes: dict[str, type]):
        super().__init__(PLAYER_INTERFACE.node_name)
        declare_parameters(self, PLAYER_INTERFACE)
        from rosgraph_msgs.msg import Clock
        from std_srvs.srv import Trigger

        self.bag = bag
        self.options = options
        self._bag_publishers = {}
        for topic in options.topics:
            qos = to_rclpy_qos(playback_qos(bag.topics[topic].offered_qos))
            self._bag_publishers[topic] = self.create_publisher(classes[topic], options.remaps.get(topic, topic), qos)
        self._clock_msg = Clock
        self._clock_pub = self.create_publisher(Clock, "/clock", QoSProfile(depth=1)) if options.clock_hz else None
        self.create_service(Trigger, "~/pause", lambda req, res: self._set_paused(res, True))
        self.create_service(Trigger, "~/resume", lambda req, res: self._set_paused(res, False))
        self.create_service(Trigger, "~/toggle_paused", lambda req, res: self._set_paused(res, None))
        self.create_service(Trigger, "~/play_next", self._play_next)

        self.start_ns = bag.start_ns + int(options.start_offset_s * 1e9)
        # Held until the subscribers are there; then paused only if asked (--start-paused, ~/pause).
        self.playback = PlaybackClock(self.start_ns, options.rate, paused=True)
        self._want_paused = options.start_paused
        self._ready = threading.Event()  # set once playback may start (subscribers there)
        self._state = threading.Lock()
        self._stop = threading.Event()
        self._queue: queue.Queue = queue.Queue(maxsize=options.read_ahead)
        self._steps: queue.SimpleQueue = queue.SimpleQueue()
        self.finished = False
        self.error: str | None = None
        self.played = 0
        self.lateness_ns: list[int] = []
        self.play_wall_s = 0.0
        self._threads = [
            threading.Thread(target=self._read, name="bag-reader", daemon=True),
            threading.Thread(target=self._play, name="bag-player", daemon=True),
        ]
        if self._clock_pub is not None:
            self._threads.append(threading.Thread(target=self._publish_clock, name="bag-clock", daemon=True))
        for thread in self._threads:
            thread.start()

    # ---- services

    def _set_paused(self, response: Any, paused: bool | None) -> Any:
        with self._state:
            self._want_paused = (not self._want_paused) if paused is None else paused
            if self._ready.is_set():
                self.playback.set_paused(self._want_paused)
        response.success = True
        response.message = "paused" if self._want_paused else "playing"
        return response

    def _play_next(self, _request: Any, response: Any) -> Any:
        self._ready.wait(timeout=2.0)  # a call right after start may come while subscribers are awaited
        with self._state:
            stepping = self._ready.is_set() and self._want_paused
        if not stepping:
            response.success = False
            response.message = "not paused"
            return response
        while not self._steps.empty():
            self._steps.get_nowait()
        self.playback.request_step()
        try:
            response.success = self._steps.get(timeout=2.0)
        except queue.Empty:
            response.success = False
        response.message = "published the next message" if response.success else "no message left"
        return response

    # ---- threads

    def _put(self, item: object) -> bool:
        while not self._stop.is_set():
            try:
                self._queue.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    def _read(self) -> None:
        try:
            while True:
                read = 0
                for message in self.bag.messages(list(self.options.topics), start_ns=self.start_ns):
                    if not self._put(message):
                        return
                    read += 1
                if not self.options.loop or read == 0 or not self._put(_LOOP):
                    break
            self._put(_END)
        except BagError as exc:
            self._put(exc)

    def _wait_for_subscribers(self) -> None:
        timeout_s = self.options.wait_for_subscribers_s
        if timeout_s is None:
            return
        deadline = time.monotonic() + timeout_s
        while not self._stop.is_set():
            missing = [p.topic_name for p in self._bag_publishers.values() if p.get_subscription_count() < 1]
            if not missing:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(f"no subscriber after {timeout_s:.1f} s on {', '.join(missing)}; playing")
                return
            self._stop.wait(0.01)

    def _play(self) -> None:
        try:
            self._wait_for_subscribers()
            with self._state:
                self.playback.jump(self.start_ns)
                self.playback.set_paused(self._want_paused)
                self._ready.set()
            started = time.monotonic()
            while not self._stop.is_set():
                try:
                    item = self._queue.get(timeout=0.1)
                except queue.Empty:
                    continue
                if item is _END:
                    break
                if item is _LOOP:
                    self.playback.jump(self.start_ns)
                    continue
                if isinstance(item, BagError):
                    self.error = str(item)
                    break
                self._publish(item)
            self.play_wall_s = time.monotonic() - started
            if not self._stop.is_set():
                self._wait_for_acks()
                # Downstream nodes may still be working on the last messages; a player that
                # ends a graph (contact_launch) keeps the graph up that long.
                self._stop.wait(self.options.linger_s)
        except Exception as exc:  # noqa: BLE001 - reported as the player's error, exit code 2
            self.error = f"playback failed: {type(exc).__name__}: {exc}"
        finally:
            self._steps.put(False)  # a pending ~/play_next gets its answer
            self.finished = True

    def _publish(self, message: BagMessage) -> None:
        reason = self.playback.wait_until(message.timestamp_ns)
        if reason == PlaybackClock.STOPPED:
            return
        if reason == PlaybackClock.DUE:
            self.lateness_ns.append(self.playback.wall_lateness_ns(message.timestamp_ns))
        self._bag_publishers[message.topic].publish(message.data)
        self.played += 1
        if reason == PlaybackClock.STEP:
            self._steps.put(True)

    def _wait_for_acks(self, timeout_s: float = 5.0) -> None:
        """Exit only once reliable subscribers have the last (possibly large) messages."""
        from rclpy.duration import Duration

        deadline = time.monotonic() + timeout_s
        for pub in self._bag_publishers.values():
            left = max(0.0, deadline - time.monotonic())
            if not pub.wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                self.get_logger().warning(f"{pub.topic_name}: not every message acknowledged")

    def _publish_clock(self) -> None:
        period_s = 1.0 / float(self.options.clock_hz or 100.0)
        next_s = time.monotonic()
        while not self._stop.wait(max(0.0, next_s - time.monotonic())):
            sec, nanosec = divmod(self.playback.now(), 10**9)
            msg = self._clock_msg()
            msg.clock.sec, msg.clock.nanosec = int(sec), int(nanosec)
            self._clock_pub.publish(msg)
            next_s += period_s

    def close(self) -> None:
        self._stop.set()
        self.playback.stop()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def summary(self) -> str:
        text = f"played {self.played} messages on {len(self._bag_publishers)} topics in {self.play_wall_s:.2f} s"
        if self.lateness_ns:
            late_ms = [x / 1e6 for x in self.lateness_ns]
            text += f" (publish delay median {median(late_ms):.2f} ms, max {max(late_ms):.2f} ms)"
        return text


# --------------------------------------------------------------------------- command line


def _absolute(topic: str) -> str:
    return topic if topic.startswith(("/", "~")) else "/" + topic


def _validate_topic(name: str, what: str) -> None:
    from rclpy.exceptions import NameValidationException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(name)
    except NameValidationException as exc:
        first = str(exc).splitlines()[0].rstrip(":")
        raise BagError(f"{what} {name!r}: {first}") from None


def parse_remaps(items: Sequence[str]) -> dict[str, str]:
    """``["FROM:=TO", ...]`` → ``{"/FROM": "TO"}``; a malformed item is a :class:`BagError`."""
    remaps: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src or not dst:
            raise BagError(f"bad remap {item!r}: expected FROM:=TO")
        src = _absolute(src)
        _validate_topic(src, f"bad remap {item!r}: source")
        _validate_topic(dst, f"bad remap {item!r}: target")
        if src in remaps:
            raise BagError(f"bad remap {item!r}: {src} is remapped twice")
        remaps[src] = dst
    return remaps


def _positive(kind: type) -> Any:
    def parse(text: str) -> Any:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if value <= 0:
            raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
        return value

    parse.__name__ = kind.__name__
    return parse


def _non_negative(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return value


def build_parser() -> tuple[argparse.ArgumentParser, dict[str, argparse.ArgumentParser]]:
    parser = argparse.ArgumentParser(prog=PROG, description="Record, play and inspect rosbag2 bags (MCAP, SQLite 3).")
    sub = parser.add_subparsers(dest="command", required=True, metavar="{record,play,info}")

    # record/play: --help is the node's (run_node prints the interface with these options).
    rec = sub.add_parser("record", help="record topics into a new bag", add_help=False, usage=argparse.SUPPRESS)
    rec.add_argument("topics", nargs="*", metavar="TOPIC", help="topics to record (relative names get a leading /)")
    rec.add_argument("-a", "--all", action="store_true", help="record every topic (hidden ones excepted)")
    rec.add_argument("-o", "--output", metavar="OUT_DIR", help="bag directory to create (default rosbag2_<date>)")
    rec.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="storage format (default mcap)")
    rec.add_argument("--exclude", metavar="REGEX", help="do not record topics matching this regular expression")
    rec.add_argument("--duration", type=_positive(float), metavar="S", help="stop after S seconds")
    rec.add_argument("--max-messages", type=_positive(int), metavar="N", help="stop after N messages in total")

    play = sub.add_parser("play", help="publish a bag's messages", add_help=False, usage=argparse.SUPPRESS)
    play.add_argument("bag", metavar="BAG", help="bag directory (or a bare .mcap / .db3 file)")
    play.add_argument("--rate", type=_positive(float), default=1.0, metavar="R", help="time scale (2 = twice as fast)")
    play.add_argument("--loop", action="store_true", help="start again at the end (until Ctrl-C)")
    play.add_argument("--start-paused", action="store_true", help="wait for a ~/resume (or ~/play_next) call")
    play.add_argument(
        "--clock", type=_positive(float), nargs="?", const=100.0, metavar="HZ", help="publish /clock (default 100 Hz)"
    )
    play.add_argument("--topics", nargs="+", metavar="T", default=None, help="play only these topics")
    play.add_argument(
        "--remap", nargs="+", metavar="FROM:=TO", default=[], help="publish a bag topic under another name"
    )
    play.add_argument("--start-offset", type=_non_negative, default=0.0, metavar="S", help="skip the first S seconds")
    play.add_argument(
        "--wait-for-subscribers",
        type=_non_negative,
        nargs="?",
        const=10.0,
        metavar="TIMEOUT_S",
        help="start once every played topic has a subscriber (default timeout 10 s)",
    )
    play.add_argument("--read-ahead", type=_positive(int), default=1000, metavar="N", help="messages read ahead")
    play.add_argument(
        "--linger",
        type=_non_negative,
        default=0.0,
        metavar="S",
        help="stay up S seconds after the last message (so downstream nodes finish before a graph ends)",
    )

    info = sub.add_parser("info", help="show a bag's storage, duration and topics")
    info.add_argument("bag", metavar="BAG", help="bag directory (or a bare .mcap / .db3 file)")
    return parser, {"record": rec, "play": play, "info": info}


def _error(text: str) -> int:
    print(f"{PROG}: error: {' '.join(text.split())}", file=sys.stderr)
    return EXIT_BAD_INPUT


def _interface_help(interface: NodeInterface, parser: argparse.ArgumentParser) -> NodeInterface:
    return dataclasses.replace(interface, extra_usage=parser.format_help().strip())


def _record(args: argparse.Namespace, argv: list[str], parser: argparse.ArgumentParser) -> int:
    if not args.all and not args.topics:
        parser.error("give the topics to record, or -a/--all")
    exclude = None
    if args.exclude:
        try:
            exclude = re.compile(args.exclude)
        except re.error as exc:
            return _error(f"bad --exclude {args.exclude!r}: {exc}")
    topics = []
    try:
        for topic in args.topics:
            _validate_topic(topic, "bad topic name")
            topics.append(topic)
    except BagError as exc:
        return _error(str(exc))
    output = Path(args.output or time.strftime("rosbag2_%Y_%m_%d-%H_%M_%S"))
    if output.exists():
        return _error(f"{output} exists already; choose another output directory")
    options = RecordOptions(
        output=output,
        storage=args.storage,
        all_topics=args.all,
        topics=tuple(topics),
        exclude=exclude,
        duration_s=args.duration,
        max_messages=args.max_messages,
    )
    nodes: list[BagRecorder] = []

    def factory() -> BagRecorder:
        nodes.append(BagRecorder(options))
        return nodes[-1]

    rc = run_node(factory, RECORDER_INTERFACE, argv, until=lambda node: node.done())
    if nodes:
        print(f"[{RECORDER_INTERFACE.node_name}] {nodes[0].summary()}", flush=True)
        if nodes[0].writer.error:
            return _error(nodes[0].writer.error)
    return rc


def _play(args: argparse.Namespace, argv: list[str]) -> int:
    try:
        bag = open_bag(args.bag, salvage=True)
    except BagError as exc:
        return _error(str(exc))
    try:
        if bag.problem:
            print(f"[{PLAYER_INTERFACE.node_name}] warning: {bag.problem}; playing the readable part", file=sys.stderr)
        if not bag.message_count:
            return _error(f"{args.bag}: the bag holds no messages (topics: {', '.join(sorted(bag.topics)) or 'none'})")
        topics = [_absolute(t) for t in args.topics] if args.topics is not None else sorted(bag.topics)
        unknown = [t for t in topics if t not in bag.topics]
        if unknown:
            return _error(
                f"{args.bag}: no topic {', '.join(unknown)} in the bag (it has {', '.join(sorted(bag.topics))})"
            )
        remaps = parse_remaps(args.remap)
        for src in remaps:
            if src not in bag.topics:
                print(
                    f"[{PLAYER_INTERFACE.node_name}] warning: remap of {src}: not a topic of the bag", file=sys.stderr
                )
        classes = {}
        for topic in topics:
            try:
                classes[topic] = message_class(bag.topics[topic].msgtype)
            except UnknownMessageType as exc:
                return _error(f"{args.bag}: topic {topic}: {exc}")
        options = PlayOptions(
            topics=tuple(topics),
            rate=args.rate,
            loop=args.loop,
            start_paused=args.start_paused,
            clock_hz=args.clock,
            remaps=remaps,
            start_offset_s=args.start_offset,
            wait_for_subscribers_s=args.wait_for_subscribers,
            read_ahead=args.read_ahead,
            linger_s=args.linger,
        )
        nodes: list[BagPlayer] = []

        def factory() -> BagPlayer:
            nodes.append(BagPlayer(bag, options, classes))
            return nodes[-1]

        rc = run_node(factory, PLAYER_INTERFACE, argv, until=lambda node: node.finished)
        if nodes:
            print(f"[{PLAYER_INTERFACE.node_name}] {nodes[0].summary()}", flush=True)
            if nodes[0].error:
                return _error(nodes[0].error)
        return rc
    except BagError as exc:
        return _error(str(exc))
    finally:
        bag.close()


def _info(args: argparse.Namespace) -> int:
    """The bag's summary; of a damaged bag, the summary of its readable part (with a ``Damaged:`` line), then the
    error, exit 2."""
    try:
        with open_bag(args.bag) as bag:
            print(format_info(bag))
    except BagError as exc:
        try:
            with open_bag(args.bag, salvage=True) as readable:
                print(format_info(readable))
        except BagError:
            pass
        return _error(str(exc))
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv if argv is None else argv)
    user_args, node_argv = split_ros_args(argv)
    parser, subparsers = build_parser()
    command = user_args[0] if user_args else None
    if command in ("record", "play") and ("-h" in user_args or "--help" in user_args):
        interface = RECORDER_INTERFACE if command == "record" else PLAYER_INTERFACE
        return run_node(lambda: None, _interface_help(interface, subparsers[command]), [PROG, "--help"])
    args = parser.parse_args(user_args)
    try:
        if args.command == "record":
            return _record(args, node_argv, subparsers["record"])
        if args.command == "play":
            return _play(args, node_argv)
        return _info(args)
    except KeyboardInterrupt:
        return 130
    except Exception as exc:
        if os.environ.get("CONTACT_DEBUG"):
            raise
        print(f"{PROG}: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main())

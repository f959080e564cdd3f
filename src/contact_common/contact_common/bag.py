"""rosbag2 bags (MCAP or SQLite 3) without a ROS install, through ``rosbags``.

The ROS-free half of ``contact_bag``: everything here works on files and bytes and is
unit-tested without DDS.  The rclpy nodes that record and play live in ``bag_cli``.

- :func:`open_bag` validates a path (bag directory, bare ``.mcap`` / ``.db3``) and returns
  a :class:`Bag`: storage, topics with type, count and offered QoS, and a time-ordered
  message stream.  Every failure is a :class:`BagError` with a one-line reason.  With
  ``salvage=True`` a truncated MCAP file (an interrupted recording) is read up to its last
  complete record, and the stream raises :class:`BagError` once that part is exhausted.
  Every MCAP chunk with a CRC is checked at open: a chunk whose data was altered (a bit
  flip) is named in the error, and with ``salvage`` it is skipped while the chunks before
  and after it are read.  A file whose MCAP profile is not ``ros2``, or a topic whose
  messages are not CDR, is refused (its payloads would be published as garbage).
- :class:`BagWriter` writes a bag the way Jazzy's rosbag2 does (format version 9, MCAP by
  default; each MCAP chunk with its CRC, and flushed to the file when it closes, so a
  recorder killed mid-recording leaves every complete chunk readable);
  :class:`QueuedBagWriter` runs it on its own thread so a recorder's executor never waits
  for the disk.
- Message definitions come from rosbags' Jazzy typestore; types it lacks (this project's
  ``contact_interfaces``) are registered from the installed ``.msg`` files
  (:func:`ensure_types`).
- QoS: :func:`recording_qos` and :func:`playback_qos` choose subscription and publisher
  profiles from the offered profiles stored in the bag (``offered_qos_profiles``).
- :class:`PlaybackClock` maps bag time to wall time under a rate factor, pause and
  single steps.
"""

from __future__ import annotations

import binascii
import contextlib
import dataclasses
import datetime
import heapq
import importlib.util
import io
import os
import queue
import re
import struct
import threading
import time
import types
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.interfaces import (
    Connection,
    ConnectionExtRosbag2,
    MessageDefinitionFormat,
    Nodetype,
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)
from rosbags.rosbag2 import Reader, StoragePlugin, Writer
from rosbags.rosbag2.metadata import dump_qos_v9, parse_qos
from rosbags.rosbag2.storage_mcap import McapWriter
from rosbags.rosbag2.storage_mcap import decompress as mcap_decompress
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

STORAGES = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}
STORAGE_SUFFIXES = {".mcap": "mcap", ".db3": "sqlite3"}
BAG_VERSION = 9  # what Jazzy's rosbag2 writes

# A recorder must not drop what it is sent: KEEP_LAST 5 lost messages when the writer
# lagged (measured on the development machine); this depth covers seconds of a 100 Hz topic.
RECORD_DEPTH = 1000
DEFAULT_PLAY_DEPTH = 10

DURATION_INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE, as rmw reports it in the graph

MCAP_MAGIC = b"\x89MCAP0\r\n"


class BagError(Exception):
    """A bag cannot be opened, read or written; the message is one line for the user."""


# --------------------------------------------------------------------------- message types

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_]*$")


def split_type(msgtype: str) -> tuple[str, str, str]:
    """``"pkg/msg/Type"`` (or ``"pkg/Type"``) → ``("pkg", "msg", "Type")``."""
    parts = msgtype.split("/")
    if len(parts) == 2:
        parts.insert(1, "msg")
    if len(parts) != 3 or not all(_NAME_RE.match(p) for p in parts):
        raise BagError(f"{msgtype!r} is not an interface type name (expected pkg/msg/Type)")
    return parts[0], parts[1], parts[2]


def normalize_type(msgtype: str) -> str:
    return "/".join(split_type(msgtype))


def make_typestore() -> Any:
    """A fresh rosbags typestore with every Jazzy standard message type."""
    return get_typestore(Stores.ROS2_JAZZY)


def _share_dirs() -> list[Path]:
    return [Path(p) / "share" for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]


def find_interface_file(msgtype: str) -> Path | None:
    """The installed ``.msg`` file of ``msgtype``: ament index first, then next to its Python package."""
    pkg, kind, name = split_type(msgtype)
    relative = Path(pkg) / kind / f"{name}.msg"
    for share in _share_dirs():
        if (share / relative).is_file():
            return share / relative
    # Without AMENT_PREFIX_PATH: the generated Python package sits in <prefix>/lib/pythonX/site-packages,
    # its definitions in <prefix>/share.
    with contextlib.suppress(ImportError, ValueError):
        spec = importlib.util.find_spec(pkg)
        if spec is not None and spec.origin:
            for parent in Path(spec.origin).resolve().parents:
                if (parent / "share" / relative).is_file():
                    return parent / "share" / relative
    return None


def _named_types(desc: Any) -> Iterator[str]:
    kind, payload = desc
    if kind == Nodetype.NAME:
        yield payload
    elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
        yield from _named_types(payload[0])


def ensure_types(typestore: Any, msgtypes: Iterable[str]) -> None:
    """Register in ``typestore`` every type of ``msgtypes`` (and what they use) it lacks.

    Definitions come from the installed ``.msg`` files; a type with none is a :class:`BagError`.
    """
    pending = [normalize_type(t) for t in msgtypes]
    found: dict[str, Any] = {}
    while pending:
        msgtype = pending.pop()
        if msgtype in typestore.fielddefs or msgtype in found:
            continue
        path = find_interface_file(msgtype)
        if path is None:
            raise BagError(
                f"unknown message type {msgtype}: not a standard Jazzy type and no {Path(*split_type(msgtype))}.msg "
                "under AMENT_PREFIX_PATH"
            )
        try:
            typs = get_types_from_msg(path.read_text(), msgtype)
        except Exception as exc:  # noqa: BLE001 - any parser failure means an unusable definition
            raise BagError(f"cannot parse {path}: {exc}") from None
        found.update(typs)
        for _name, desc in typs[msgtype][1]:
            pending.extend(_named_types(desc))
    if found:
        typestore.register(found)


def register_bag_types(typestore: Any, connections: Iterable[Connection]) -> None:
    """Register the types a bag carries definitions for (``.msg`` text) that ``typestore`` lacks."""
    for conn in connections:
        if conn.msgtype in typestore.fielddefs or conn.msgdef.format != MessageDefinitionFormat.MSG:
            continue
        with contextlib.suppress(Exception):  # a bad embedded definition: fall back to installed files
            typs = get_types_from_msg(conn.msgdef.data, conn.msgtype)
            typestore.register({k: v for k, v in typs.items() if k not in typestore.fielddefs})


def message_definition(typestore: Any, msgtype: str) -> tuple[str, str]:
    """``(msgdef, rihs01)`` of ``msgtype`` as rosbag2 stores them, registering the type if needed."""
    msgtype = normalize_type(msgtype)
    ensure_types(typestore, [msgtype])
    try:
        msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
        return msgdef, typestore.hash_rihs01(msgtype)
    except Exception as exc:  # noqa: BLE001 - a dependency the definitions do not resolve
        raise BagError(f"cannot build the message definition of {msgtype}: {exc}") from None


# --------------------------------------------------------------------------- QoS


def make_qos(
    reliability: str = "reliable",
    durability: str = "volatile",
    history: str = "keep_last",
    depth: int = DEFAULT_PLAY_DEPTH,
) -> Qos:
    """A rosbags :class:`Qos` from policy names (``reliable``/``best_effort``, ``volatile``/``transient_local``)."""
    infinite = QosTime(*divmod(DURATION_INFINITE_NS, 10**9))
    return Qos(
        QosHistory[history.upper()],
        depth,
        QosReliability[reliability.upper()],
        QosDurability[durability.upper()],
        infinite,
        infinite,
        QosLiveliness.AUTOMATIC,
        infinite,
        False,
    )


def qos_to_metadata(profiles: Sequence[Qos]) -> list[dict[str, Any]]:
    """Offered QoS profiles as rosbag2 (version 9) writes them into ``metadata.yaml``."""
    return list(dump_qos_v9(list(profiles)))


def qos_from_metadata(value: str | list[dict[str, Any]]) -> list[Qos]:
    """Parse ``offered_qos_profiles`` (YAML text of version ≤ 8 or a version 9 list)."""
    try:
        return parse_qos(value)
    except Exception as exc:  # noqa: BLE001 - KeyError/TypeError from a malformed entry included
        raise BagError(f"invalid offered_qos_profiles: {exc}") from None


def recording_qos(offered: Sequence[Qos], depth: int = RECORD_DEPTH) -> Qos:
    """Subscription QoS that matches every offered publisher profile and loses nothing.

    Reliable unless a publisher offers best effort (a reliable request does not match it);
    transient-local when every publisher offers it, so latched messages are recorded
    (a transient-local request does not match a volatile publisher).
    """
    best_effort = any(p.reliability == QosReliability.BEST_EFFORT for p in offered)
    latched = bool(offered) and all(p.durability == QosDurability.TRANSIENT_LOCAL for p in offered)
    return make_qos(
        "best_effort" if best_effort else "reliable",
        "transient_local" if latched else "volatile",
        "keep_last",
        depth,
    )


def playback_qos(offered: Sequence[Qos]) -> Qos:
    """Publisher QoS for replaying a topic recorded with ``offered`` publisher profiles.

    Best effort only where every recorded publisher was best effort; transient-local where
    any was (a late subscriber of a latched topic still gets it); the recorded depth where
    one is known (graph-discovered profiles carry none), else 10.
    """
    if not offered:
        return make_qos()
    best_effort = all(p.reliability == QosReliability.BEST_EFFORT for p in offered)
    latched = any(p.durability == QosDurability.TRANSIENT_LOCAL for p in offered)
    depths = [p.depth for p in offered if p.history == QosHistory.KEEP_LAST and p.depth > 0]
    return make_qos(
        "best_effort" if best_effort else "reliable",
        "transient_local" if latched else "volatile",
        "keep_last",
        max(depths) if depths else DEFAULT_PLAY_DEPTH,
    )


# --------------------------------------------------------------------------- reading


@dataclass(frozen=True)
class TopicInfo:
    name: str
    msgtype: str
    count: int | None  # None where a damaged file does not say
    offered_qos: tuple[Qos, ...] = ()
    msgdef: str = ""
    type_hash: str = ""  # RIHS01_..., where the bag records it
    encoding: str = "cdr"  # the messages' serialisation format (MCAP channel message_encoding)


@dataclass(frozen=True)
class BagMessage:
    topic: str
    msgtype: str
    timestamp_ns: int
    data: bytes


@dataclass
class Bag:
    """An open bag: what ``info`` shows and the time-ordered message stream."""

    path: Path
    storage: str  # "mcap" | "sqlite3"
    files: list[Path]
    topics: dict[str, TopicInfo]
    start_ns: int
    end_ns: int  # timestamp of the last message
    message_count: int
    ros_distro: str | None = None
    problem: str | None = None  # set when the file is damaged and only a part is readable
    _messages: Callable[[Sequence[str] | None, int | None, int | None], Iterator[BagMessage]] | None = None
    _close: Callable[[], None] | None = None
    _connections: list[Connection] = field(default_factory=list)
    _typestore: Any = None

    @property
    def duration_ns(self) -> int:
        return max(0, self.end_ns - self.start_ns) if self.message_count else 0

    @property
    def size_bytes(self) -> int:
        return sum(f.stat().st_size for f in self.files if f.exists())

    def messages(
        self,
        topics: Sequence[str] | None = None,
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Messages in time order, optionally of some topics and in ``[start_ns, stop_ns)``.

        Raises :class:`BagError` when the file turns out to be damaged, after yielding
        everything before the damage.
        """
        if topics is not None:
            unknown = [t for t in topics if t not in self.topics]
            if unknown:
                raise BagError(f"{self.path}: no topic {', '.join(unknown)} in the bag")
        assert self._messages is not None, "bag is closed"
        return self._messages(topics, start_ns, stop_ns)

    @property
    def typestore(self) -> Any:
        """A typestore that knows every type of this bag (for deserialising)."""
        if self._typestore is None:
            self._typestore = make_typestore()
            register_bag_types(self._typestore, self._connections)
        return self._typestore

    def deserialize(self, message: BagMessage) -> Any:
        ensure_types(self.typestore, [message.msgtype])
        return self.typestore.deserialize_cdr(message.data, message.msgtype)

    def close(self) -> None:
        close, self._close, self._messages = self._close, None, None
        if close is not None:
            close()

    def __enter__(self) -> Bag:
        return self

    def __exit__(self, *_exc: object) -> None:
        self.close()


def _load_metadata(path: Path) -> dict[str, Any] | None:
    from ruamel.yaml import YAML

    try:
        doc = YAML(typ="safe").load(path.read_text())
        return doc["rosbag2_bagfile_information"]
    except Exception as exc:  # noqa: BLE001 - unreadable or malformed YAML
        raise BagError(f"{path}: not a rosbag2 metadata file ({exc})") from None


def _locate(path: Path) -> tuple[Path, str, list[Path], dict[str, Any] | None]:
    """Where rosbags should read: ``(reader_path, storage, storage_files, metadata)``."""
    if not path.exists():
        raise BagError(f"{path}: no such file or directory")
    if path.is_dir():
        meta_path = path / "metadata.yaml"
        if meta_path.is_file():
            meta = _load_metadata(meta_path)
            try:
                storage = str(meta["storage_identifier"])
                files = [path / Path(str(p)).name for p in meta["relative_file_paths"]]
            except (KeyError, TypeError) as exc:
                raise BagError(f"{meta_path}: not a rosbag2 metadata file (missing {exc})") from None
            if storage not in STORAGES:
                raise BagError(f"{path}: unsupported storage {storage!r} (supported: mcap, sqlite3)")
            missing = [f.name for f in files if not f.is_file()]
            if missing:
                raise BagError(f"{path}: storage file(s) missing: {', '.join(missing)}")
            return path, storage, files, meta
        files = sorted(p for p in path.iterdir() if p.suffix in STORAGE_SUFFIXES and p.is_file())
        if not files:
            raise BagError(f"{path}: not a rosbag2 bag (no metadata.yaml and no .mcap or .db3 file)")
        if len(files) > 1:
            raise BagError(f"{path}: no metadata.yaml and {len(files)} storage files; their order is unknown")
        return files[0], STORAGE_SUFFIXES[files[0].suffix], files, None
    if path.suffix in STORAGE_SUFFIXES:
        return path, STORAGE_SUFFIXES[path.suffix], [path], None
    raise BagError(f"{path}: not a rosbag2 bag (expected a bag directory, an .mcap or a .db3 file)")


def _describe_open_failure(path: Path, storage: str, files: list[Path], exc: BaseException) -> str:
    text = " ".join(str(exc).split()).rstrip(".") or type(exc).__name__
    if storage == "mcap":
        for f in files:
            kind = _mcap_damage(f)
            if kind:
                return kind if f == path else f"{f.name}: {kind}"
    return text


def _mcap_damage(path: Path) -> str | None:
    """``'not an MCAP file'``, ``'truncated MCAP file'`` or None (looks complete)."""
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                return "not an MCAP file" if head else "empty file"
            size = f.seek(0, io.SEEK_END)
            if size < 2 * len(MCAP_MAGIC) + 29:
                return "truncated MCAP file"
            f.seek(-len(MCAP_MAGIC), io.SEEK_END)
            if f.read() != MCAP_MAGIC:
                return "truncated MCAP file (no footer: the recording was interrupted or the file cut)"
    except OSError as exc:
        return f"unreadable ({exc.strerror})"
    return None


def open_bag(path: str | os.PathLike, *, salvage: bool = False) -> Bag:
    """Open a bag directory, or a bare ``.mcap`` / ``.db3`` file, for reading.

    ``salvage``: read a truncated MCAP file up to its last complete record instead of
    failing; :attr:`Bag.problem` then says what is wrong and the stream ends with a
    :class:`BagError`.
    """
    path = Path(path)
    reader_path, storage, files, meta = _locate(path)
    if storage == "mcap":
        for f in files:
            profile = _mcap_profile(f)
            if profile is not None and profile != "ros2":
                where = "" if f == path else f"{f.name}: "
                raise BagError(f"{path}: cannot read bag: {where}MCAP profile {profile!r}, not 'ros2': not a rosbag2 "
                               "recording (its messages are not ROS 2 CDR); convert it first (e.g. rosbags-convert)")
    try:
        reader = Reader(reader_path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises ReaderError, OSError, AssertionError, ...
        reason = _describe_open_failure(path, storage, files, exc)
        if salvage and storage == "mcap" and all(_mcap_damage(f) != "not an MCAP file" for f in files):
            return _checked_encodings(_salvage_mcap(path, files, meta, reason))
        raise BagError(f"{path}: cannot read bag: {reason}") from None
    if storage == "mcap":
        damage = "; ".join(f"{'' if f == path else f.name + ': '}{d}" for f in files for d in _mcap_chunk_damage(f))
        if damage:
            reader.close()
            if salvage:
                return _checked_encodings(_salvage_mcap(path, files, meta, "corrupt chunk(s)"))
            raise BagError(f"{path}: cannot read bag: {damage}")
    return _checked_encodings(_from_reader(path, storage, files, reader))


def _checked_encodings(bag: Bag) -> Bag:
    """The bag, or a :class:`BagError` naming the topics whose messages are not CDR."""
    other = {t.name: t.encoding for t in bag.topics.values() if t.encoding not in ("", "cdr")}
    if other:
        bag.close()
        listed = ", ".join(f"{name} ({encoding!r})" for name, encoding in sorted(other.items()))
        raise BagError(f"{bag.path}: cannot read bag: topics not serialised as ROS 2 CDR: {listed}")
    return bag


def _mcap_profile(path: Path) -> str | None:
    """The profile of an MCAP file's header record (None: no readable header)."""
    try:
        with path.open("rb") as f:
            head = f.read(len(MCAP_MAGIC) + 9 + 4)
            if len(head) < len(MCAP_MAGIC) + 13 or head[: len(MCAP_MAGIC)] != MCAP_MAGIC or head[len(MCAP_MAGIC)] != 1:
                return None
            size = _u32.unpack(head[-4:])[0]
            return f.read(min(size, 256)).decode(errors="replace") if size <= 256 else None
    except OSError:
        return None


def _mcap_chunk_damage(path: Path) -> list[str]:
    """The chunks of an MCAP file's data section whose contents do not decode to their recorded size and CRC
    (a chunk without a CRC is only checked for its size), read one at a time."""
    found = []
    try:
        with path.open("rb") as f:
            size = f.seek(0, io.SEEK_END)
            pos = len(MCAP_MAGIC)
            index = 0
            while pos + 9 <= size:
                f.seek(pos)
                head = f.read(9)
                opcode, length = head[0], _u64.unpack(head[1:9])[0]
                if opcode in (0x02, 0x0F) or pos + 9 + length > size:  # footer / data end, or the cut
                    break
                if opcode == 0x06:
                    body = memoryview(f.read(length))
                    start, end, raw_size, crc = _CHUNK_HEAD.unpack(body[: _CHUNK_HEAD.size])
                    try:
                        compression, at = _string(body, _CHUNK_HEAD.size)
                        raw, at = _take(body, at, 8)
                        compressed, _ = _take(body, at, _u64.unpack(raw)[0])
                        mcap_decompress(bytes(compressed), compression, raw_size, crc)
                    except Exception as exc:  # noqa: BLE001 - bad lengths, bad compression, CRC mismatch
                        found.append(f"chunk {index} at byte {pos} (messages {start / 1e9:.3f} to {end / 1e9:.3f} s) "
                                     f"is corrupt: {' '.join(str(exc).split()).rstrip('.') or type(exc).__name__}")
                    index += 1
                pos += 9 + length
    except OSError as exc:
        found.append(f"unreadable ({exc.strerror})")
    return found


def _from_reader(path: Path, storage: str, files: list[Path], reader: Reader) -> Bag:
    topics: dict[str, TopicInfo] = {}
    for conn in reader.connections:
        ext = conn.ext
        qos = tuple(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else ()
        have = topics.get(conn.topic)
        encoding = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else "cdr"
        if have is None:
            topics[conn.topic] = TopicInfo(conn.topic, conn.msgtype, conn.msgcount, qos, conn.msgdef.data, conn.digest,
                                           encoding)
        else:  # several connections (publishers) of one topic
            topics[conn.topic] = dataclasses.replace(
                have, count=(have.count or 0) + conn.msgcount, offered_qos=have.offered_qos + qos
            )
    count = reader.message_count

    def messages(selected: Sequence[str] | None, start_ns: int | None, stop_ns: int | None) -> Iterator[BagMessage]:
        conns = [c for c in reader.connections if selected is None or c.topic in selected]
        if not conns:
            return
        done = 0
        try:
            for conn, stamp, data in reader.messages(conns, start=start_ns, stop=stop_ns):
                yield BagMessage(conn.topic, conn.msgtype, stamp, bytes(data))
                done += 1
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - storage errors surface while iterating
            raise BagError(f"{path}: read failed after {done} messages: {exc}") from None

    return Bag(
        path=path,
        storage=storage,
        files=files,
        topics=topics,
        start_ns=reader.start_time if count else 0,
        end_ns=reader.end_time - 1 if count else 0,  # rosbags' end_time is one past the last message
        message_count=count,
        ros_distro=reader.ros_distro,
        _messages=messages,
        _close=reader.close,
        _connections=list(reader.connections),
    )


# ---- salvage of a truncated MCAP file (no summary, no footer: read records front to back)

_u16 = struct.Struct("<H")
_u32 = struct.Struct("<I")
_u64 = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")  # start, end, uncompressed size, crc
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel, sequence, log time, publish time


class _Truncated(Exception):
    pass


def _take(buf: memoryview, pos: int, size: int) -> tuple[memoryview, int]:
    if pos + size > len(buf):
        raise _Truncated(f"record at byte {pos} needs {size} bytes, {len(buf) - pos} present")
    return buf[pos : pos + size], pos + size


def _string(buf: memoryview, pos: int) -> tuple[str, int]:
    raw, pos = _take(buf, pos, 4)
    raw, pos = _take(buf, pos, _u32.unpack(raw)[0])
    return bytes(raw).decode(), pos


def _records(buf: memoryview, start: int = 0) -> Iterator[tuple[int, int, memoryview]]:
    """``(offset, opcode, body)`` of each complete record; raises _Truncated at a partial one."""
    pos = start
    while pos < len(buf):
        offset = pos
        head, pos = _take(buf, pos, 9)
        body, pos = _take(buf, pos, _u64.unpack(head[1:9])[0])
        yield offset, head[0], body


def _complete_records(buf: memoryview) -> list[tuple[int, memoryview]]:
    out = []
    with contextlib.suppress(_Truncated):
        for _off, opcode, body in _records(buf):
            out.append((opcode, body))
    return out


_STREAM_DECOMPRESSORS: dict[str, Callable[[bytes], bytes]] = {
    "": bytes,
    "zstd": lambda data: _zstd_stream(data),
    "lz4": lambda data: _lz4_stream(data),
}


def _zstd_stream(data: bytes) -> bytes:
    from backports import zstd

    return zstd.ZstdDecompressor().decompress(data)


def _lz4_stream(data: bytes) -> bytes:
    import lz4.frame

    return lz4.frame.LZ4FrameDecompressor().decompress(data)


def _chunk_content(data: memoryview, offset: int) -> tuple[list[tuple[int, memoryview]], bool]:
    """Records inside the chunk record at ``offset`` and whether the chunk is complete.

    A complete chunk is decompressed and checked (size, CRC); of a chunk cut by the end of
    the file, the records that are wholly present are returned.
    """
    length = _u64.unpack(data[offset + 1 : offset + 9])[0]
    body = data[offset + 9 : offset + 9 + length]
    complete = len(body) == length
    try:
        _start, _end, size, crc = _CHUNK_HEAD.unpack(body[: _CHUNK_HEAD.size])
        compression, pos = _string(body, _CHUNK_HEAD.size)
        raw, pos = _take(body, pos, 8)
    except (struct.error, _Truncated):
        if complete:
            raise
        return [], False
    if complete:
        compressed, _ = _take(body, pos, _u64.unpack(raw)[0])
        records = mcap_decompress(bytes(compressed), compression, size, crc)
        return _complete_records(memoryview(records)), True
    stream = _STREAM_DECOMPRESSORS.get(compression)
    if stream is None:
        return [], False
    try:
        records = stream(bytes(body[pos:]))
    except Exception:  # noqa: BLE001 - a cut compressed frame may not decode at all
        return [], False
    return _complete_records(memoryview(records)), False


def _message(rec: memoryview) -> tuple[int, int, bytes]:
    """``(log time, channel id, payload)`` of a message record."""
    cid, _seq, log_time, _pub = _MESSAGE_HEAD.unpack(rec[: _MESSAGE_HEAD.size])
    return log_time, cid, bytes(rec[_MESSAGE_HEAD.size :])


@dataclass
class _Chunk:
    start_ns: int
    end_ns: int
    offset: int  # of the chunk record in the file


@dataclass
class _McapScan:
    """What a front-to-back scan of one (possibly truncated) MCAP file found."""

    path: Path
    schemas: dict[int, tuple[str, str]] = field(default_factory=dict)  # id → (type name, definition)
    channels: dict[int, tuple[str, int, bytes, str]] = field(default_factory=dict)  # id → (topic, schema id,
    # metadata, message encoding)
    bad_chunks: list[str] = field(default_factory=list)  # complete chunks that do not decode (skipped)
    chunk_index: int = 0
    counts: dict[int, int] = field(default_factory=dict)
    chunks: list[_Chunk] = field(default_factory=list)
    loose: list[int] = field(default_factory=list)  # offsets of message records outside chunks
    start_ns: int = 2**63 - 1
    end_ns: int = 0
    error: str | None = None

    def read(self) -> None:
        data = memoryview(self.path.read_bytes())
        pos = len(MCAP_MAGIC)
        complete = False
        try:
            while pos < len(data):
                if pos + 9 > len(data):
                    raise _Truncated(f"record header at byte {pos} cut")
                opcode = data[pos]
                end = pos + 9 + _u64.unpack(data[pos + 1 : pos + 9])[0]
                if opcode in (0x02, 0x0F):  # footer / data end: the rest is the summary
                    complete = True
                    break
                if opcode == 0x06:
                    self._chunk(data, pos)
                elif end <= len(data):
                    self._record(opcode, data[pos + 9 : end], pos)
                if end > len(data):
                    raise _Truncated(f"record at byte {pos} cut after {len(data) - pos} of {end - pos} bytes")
                pos = end
        except _Truncated as exc:
            self.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - corrupt record contents (bad lengths, bad compression)
            self.error = f"corrupt record at byte {pos}: {exc}"
        if not complete and self.error is None:
            self.error = "no MCAP footer"

    def _chunk(self, data: memoryview, offset: int) -> None:
        index, self.chunk_index = self.chunk_index, self.chunk_index + 1
        end = offset + 9 + _u64.unpack(data[offset + 1 : offset + 9])[0]
        try:
            records, _complete = _chunk_content(data, offset)
        except Exception as exc:  # a complete chunk that does not decode (CRC, size, compression)
            if end > len(data):
                raise
            self.bad_chunks.append(f"chunk {index} at byte {offset} is corrupt: "
                                   f"{' '.join(str(exc).split()).rstrip('.') or type(exc).__name__} (skipped)")
            return
        for opcode, rec in records:
            self._record(opcode, rec, None)
        stamps = [_message(rec)[0] for op, rec in records if op == 0x05]
        if stamps:
            self.chunks.append(_Chunk(min(stamps), max(stamps), offset))

    def _record(self, opcode: int, body: memoryview, offset: int | None) -> None:
        if opcode == 0x03:
            (sid,) = _u16.unpack(body[:2])
            name, pos = _string(body, 2)
            _encoding, pos = _string(body, pos)
            text, pos = _string(body, pos)
            self.schemas[sid] = (name, text)
        elif opcode == 0x04:
            cid, sid = struct.unpack_from("<HH", body, 0)
            topic, pos = _string(body, 4)
            encoding, pos = _string(body, pos)
            raw, pos = _take(body, pos, 4)
            meta, pos = _take(body, pos, _u32.unpack(raw)[0])
            self.channels[cid] = (topic, sid, bytes(meta), encoding)
        elif opcode == 0x05:
            log_time, cid, _payload = _message(body)
            self.counts[cid] = self.counts.get(cid, 0) + 1
            self.start_ns = min(self.start_ns, log_time)
            self.end_ns = max(self.end_ns, log_time)
            if offset is not None:
                self.loose.append(offset)

    def sources(self, data: memoryview) -> list[Iterator[tuple[int, int, int, int, bytes]]]:
        """Time-ordered message streams (one per chunk, one for loose messages) for heapq.merge.

        Each chunk's stream starts with a placeholder at the chunk's start time so the merge
        decompresses a chunk only when its messages are due.
        """

        def chunk_source(k: int, chunk: _Chunk) -> Iterator[tuple[int, int, int, int, bytes]]:
            yield (chunk.start_ns, k, -1, 0, b"")
            records, _complete = _chunk_content(data, chunk.offset)
            messages = sorted(_message(rec) for op, rec in records if op == 0x05)
            for n, (stamp, cid, payload) in enumerate(messages):
                yield (stamp, k, n, cid, payload)

        def loose_source(k: int) -> Iterator[tuple[int, int, int, int, bytes]]:
            messages = []
            for offset in self.loose:
                length = _u64.unpack(data[offset + 1 : offset + 9])[0]
                messages.append(_message(data[offset + 9 : offset + 9 + length]))
            for n, (stamp, cid, payload) in enumerate(sorted(messages)):
                yield (stamp, k, n, cid, payload)

        return [chunk_source(k, c) for k, c in enumerate(self.chunks)] + [loose_source(len(self.chunks))]


def _salvage_mcap(path: Path, files: list[Path], meta: dict[str, Any] | None, reason: str) -> Bag:
    from rosbags.rosbag2.storage_mcap import get_qos

    scans = []
    for f in files:
        scan = _McapScan(f)
        scan.read()
        scans.append(scan)
    topics: dict[str, TopicInfo] = {}
    channel_topic: dict[tuple[int, int], tuple[str, str]] = {}
    for i, scan in enumerate(scans):
        for cid, (topic, sid, metadata, encoding) in scan.channels.items():
            name, text = scan.schemas.get(sid, ("", ""))
            if not name:
                continue
            try:
                qos = tuple(get_qos(metadata))
            except Exception:  # noqa: BLE001 - damaged channel metadata: play with defaults
                qos = ()
            have = topics.get(topic)
            count = scan.counts.get(cid, 0) + ((have.count or 0) if have else 0)
            topics[topic] = TopicInfo(topic, name, count, have.offered_qos if have else qos, text, encoding=encoding)
            channel_topic[(i, cid)] = (topic, name)
    if not topics:
        raise BagError(f"{path}: cannot read bag: {reason}; no complete channel record in it")
    counted = [s for s in scans if s.counts]
    total = sum(sum(s.counts.values()) for s in scans)
    details = "; ".join(f"{s.path.name}: {e}" for s in scans for e in ([s.error] if s.error else []) + s.bad_chunks)
    problem = f"{reason}; {total} complete messages readable" + (f" ({details})" if details else "")

    def messages(selected: Sequence[str] | None, start: int | None, stop: int | None) -> Iterator[BagMessage]:
        lo = 0 if start is None else start
        hi = 2**63 - 1 if stop is None else stop
        for i, scan in enumerate(scans):
            data = memoryview(scan.path.read_bytes())
            try:
                for stamp, _k, n, cid, payload in heapq.merge(*scan.sources(data)):
                    if n < 0 or (i, cid) not in channel_topic or not lo <= stamp < hi:
                        continue
                    topic, msgtype = channel_topic[(i, cid)]
                    if selected is None or topic in selected:
                        yield BagMessage(topic, msgtype, stamp, payload)
            except Exception as exc:  # noqa: BLE001 - the file changed under us
                raise BagError(f"{path}: read failed: {exc}") from None
        # Everything readable has been yielded; the bag is still damaged.
        raise BagError(f"{path}: damaged bag: {problem}")

    return Bag(
        path=path,
        storage="mcap",
        files=files,
        topics=topics,
        start_ns=min((s.start_ns for s in counted), default=0),
        end_ns=max((s.end_ns for s in counted), default=0),
        message_count=total,
        ros_distro=(meta or {}).get("ros_distro"),
        problem=problem,
        _messages=messages,
        _close=lambda: None,
    )


# ---- info


def _stamp(ns: int) -> str:
    sec, nsec = divmod(ns, 10**9)
    utc = datetime.datetime.fromtimestamp(sec, tz=datetime.UTC).strftime("%Y-%m-%d %H:%M:%S")
    return f"{utc}.{nsec:09d} UTC ({sec}.{nsec:09d})"


def _size(n: int) -> str:
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024 or unit == "GiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{n} B"


def _qos_tag(profiles: Sequence[Qos]) -> str:
    if not profiles:
        return "-"
    tags = []
    for p in profiles:
        rel = p.reliability.name.lower()
        dur = p.durability.name.lower()
        tags.append(f"{rel}/{dur}")
    return ", ".join(sorted(set(tags)))


def format_info(bag: Bag) -> str:
    """What ``contact_bag info`` prints (the layout of ``ros2 bag info``)."""
    lines = [
        f"Files:             {', '.join(f.name for f in bag.files)}",
        f"Bag size:          {_size(bag.size_bytes)}",
        f"Storage id:        {bag.storage}",
        f"ROS distro:        {bag.ros_distro or '-'}",
        f"Duration:          {bag.duration_ns / 1e9:.9f} s",
    ]
    if bag.message_count:
        lines += [f"Start:             {_stamp(bag.start_ns)}", f"End:               {_stamp(bag.end_ns)}"]
    lines.append(f"Messages:          {bag.message_count}")
    if bag.problem:
        lines.append(f"Damaged:           {bag.problem}")
    width = max((len(t) for t in bag.topics), default=0)
    lines.append(f"Topics:            {len(bag.topics)}")
    for info in sorted(bag.topics.values(), key=lambda t: t.name):
        count = "?" if info.count is None else str(info.count)
        lines.append(f"  {info.name:<{width}}  {info.msgtype}  count {count}  qos {_qos_tag(info.offered_qos)}")
    return "\n".join(lines)


# --------------------------------------------------------------------------- writing


class _McapChunkWriter(McapWriter):
    """rosbags' MCAP writer, plus what Jazzy's rosbag2 (the mcap library) does: each chunk's CRC (rosbags writes 0,
    "not computed"), so altered chunk data is detected; and the file flushed as each chunk closes (a recorder
    killed afterwards leaves that chunk readable)."""

    def close_chunk(self) -> None:
        crc = binascii.crc32(self.chunk.bio.getbuffer())
        super().close_chunk()
        chunk_start = _u64.unpack_from(self.chunks[-1].getbuffer(), 16)[0]  # ChunkIndex: start, end, offset, ...
        end = self.bio.tell()
        self.bio.seek(chunk_start + 9 + 24)  # opcode, length; start, end, uncompressed size; then the CRC
        self.bio.write(_u32.pack(crc))
        self.bio.seek(end)
        self.bio.flush()


class _Writer(Writer):
    STORAGE_PLUGINS = types.MappingProxyType({**Writer.STORAGE_PLUGINS, StoragePlugin.MCAP: _McapChunkWriter})


class BagWriter:
    """Writes one rosbag2 bag as Jazzy does (format version 9, MCAP unless told sqlite3)."""

    def __init__(self, path: str | os.PathLike, storage: str = "mcap", typestore: Any = None):
        if storage not in STORAGES:
            raise BagError(f"unknown storage {storage!r} (choose mcap or sqlite3)")
        self.path = Path(path)
        if self.path.exists():
            raise BagError(f"{self.path} exists already; choose another output directory")
        self.storage = storage
        self.typestore = typestore if typestore is not None else make_typestore()
        self._writer = _Writer(self.path, version=BAG_VERSION, storage_plugin=STORAGES[storage])
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}
        self.types: dict[str, str] = {}
        self._open = False

    def open(self) -> BagWriter:
        if not self.path.parent.is_dir():
            raise BagError(f"cannot create {self.path}: {self.path.parent} is not a directory")
        try:
            self._writer.open()
        except Exception as exc:  # noqa: BLE001 - WriterError, PermissionError, ...
            raise BagError(f"cannot create {self.path}: {exc}") from None
        self._open = True
        return self

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        offered_qos: Sequence[Qos] = (),
        definition: tuple[str, str] | None = None,
    ) -> None:
        """Add a topic; ``definition`` is ``(msgdef, rihs01)`` if already known (see :func:`message_definition`)."""
        if topic in self._connections:
            raise BagError(f"topic {topic} added twice")
        msgtype = normalize_type(msgtype)
        msgdef, rihs01 = definition or message_definition(self.typestore, msgtype)
        self._connections[topic] = self._writer.add_connection(
            topic, msgtype, msgdef=msgdef, rihs01=rihs01, offered_qos_profiles=list(offered_qos)
        )
        self.counts[topic] = 0
        self.types[topic] = msgtype

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        self._writer.write(self._connections[topic], timestamp_ns, data)
        self.counts[topic] += 1

    def close(self) -> None:
        if self._open:
            self._open = False
            self._writer.close()

    def abort(self) -> None:
        if self._open:
            self._open = False
            self._writer.abort()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(self, exc_type: object, *_rest: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


class QueuedBagWriter:
    """A :class:`BagWriter` on its own thread, fed by an unbounded queue.

    The writer is opened, written and closed on that thread (SQLite connections must stay
    on the thread that made them).  :meth:`add_topic` resolves the message definition on
    the caller's thread, so an unknown type is the caller's error; :meth:`write` only
    enqueues.  A write failure (disk full) stops writing and is kept in :attr:`error`;
    :meth:`close` still closes the bag so what was written stays readable.
    """

    _STOP = object()

    def __init__(self, writer: BagWriter):
        self.writer = writer
        self.error: str | None = None
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="bag-writer", daemon=True)
        self._opened = threading.Event()
        self._open_error: str | None = None
        self._topics: set[str] = set()
        self._closed = False

    def start(self) -> QueuedBagWriter:
        """Open the bag (on the writer thread); raises :class:`BagError` if it cannot be created."""
        self._thread.start()
        self._opened.wait()
        if self._open_error is not None:
            self._closed = True
            raise BagError(self._open_error)
        return self

    def add_topic(self, topic: str, msgtype: str, offered_qos: Sequence[Qos] = ()) -> None:
        definition = message_definition(self.writer.typestore, msgtype)
        self._topics.add(topic)
        self._queue.put(("topic", topic, normalize_type(msgtype), tuple(offered_qos), definition))

    def write(self, topic: str, timestamp_ns: int, data: bytes) -> None:
        if topic not in self._topics:
            raise KeyError(f"topic {topic} was not added")
        self._queue.put(("msg", topic, timestamp_ns, data))

    def _run(self) -> None:
        try:
            self.writer.open()
        except BagError as exc:
            self._open_error = str(exc)
            return
        finally:
            self._opened.set()
        while (item := self._queue.get()) is not self._STOP:
            if self.error is not None:
                continue  # drain
            try:
                if item[0] == "topic":
                    self.writer.add_topic(item[1], item[2], item[3], definition=item[4])
                else:
                    self.writer.write(item[1], item[2], item[3])
            except Exception as exc:  # noqa: BLE001 - reported by the recorder
                self.error = f"writing {self.writer.path} failed: {exc}"
        try:
            self.writer.close()
        except Exception as exc:  # noqa: BLE001
            self.error = self.error or f"closing {self.writer.path} failed: {exc}"
            with contextlib.suppress(Exception):
                self.writer.abort()

    def close(self) -> None:
        """Write what is queued, close the bag (index, metadata.yaml) and join the thread."""
        if self._closed:
            return
        self._closed = True
        if self._thread.is_alive():
            self._queue.put(self._STOP)
            self._thread.join()


# --------------------------------------------------------------------------- playback timing


class PlaybackClock:
    """Bag time ↔ wall time under a rate factor, with pause, resume, jumps and single steps.

    Thread-safe: a playback thread sleeps in :meth:`wait_until` while service callbacks
    pause, resume or step it.  Wall time is ``time.monotonic_ns`` (never jumps).
    """

    DUE, STEP, STOPPED = "due", "step", "stopped"

    def __init__(self, start_ns: int, rate: float = 1.0, paused: bool = False, now_ns=time.monotonic_ns):
        if rate <= 0:
            raise ValueError("rate must be > 0")
        self.rate = rate
        self._now = now_ns
        self._cond = threading.Condition()
        self._bag_anchor = start_ns
        self._wall_anchor = now_ns()
        self._paused = paused
        self._step = False
        self._stopped = False

    def _bag_now(self) -> int:
        if self._paused:
            return self._bag_anchor
        return self._bag_anchor + int((self._now() - self._wall_anchor) * self.rate)

    def now(self) -> int:
        """Current bag time (ns)."""
        with self._cond:
            return self._bag_now()

    @property
    def paused(self) -> bool:
        return self._paused

    def set_paused(self, paused: bool) -> None:
        with self._cond:
            if paused != self._paused:
                self._bag_anchor = self._bag_now()
                self._wall_anchor = self._now()
                self._paused = paused
                self._step = False
                self._cond.notify_all()

    def jump(self, bag_ns: int) -> None:
        """Set the current bag time (e.g. at a loop's restart)."""
        with self._cond:
            self._bag_anchor = bag_ns
            self._wall_anchor = self._now()
            self._cond.notify_all()

    def request_step(self) -> None:
        """While paused: let the next :meth:`wait_until` return at once (``STEP``)."""
        with self._cond:
            self._step = True
            self._cond.notify_all()

    def stop(self) -> None:
        with self._cond:
            self._stopped = True
            self._cond.notify_all()

    def wait_until(self, bag_ns: int) -> str:
        """Sleep until bag time ``bag_ns``: ``DUE``, ``STEP`` (paused, stepped to it) or ``STOPPED``."""
        with self._cond:
            while True:
                if self._stopped:
                    return self.STOPPED
                if self._paused:
                    if self._step:
                        self._step = False
                        self._bag_anchor = max(self._bag_anchor, bag_ns)
                        return self.STEP
                    self._cond.wait(0.1)
                    continue
                left_ns = (bag_ns - self._bag_now()) / self.rate
                if left_ns <= 0:
                    return self.DUE
                self._cond.wait(min(left_ns / 1e9, 0.1))

    def wall_lateness_ns(self, bag_ns: int) -> int:
        """How late (wall ns, scaled) now is for a message due at ``bag_ns``; 0 while paused."""
        with self._cond:
            if self._paused:
                return 0
            return int((self._bag_now() - bag_ns) / self.rate)


def median(values: Sequence[float]) -> float:
    ordered = sorted(values)
    if not ordered:
        return float("nan")
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])

"""rosbag2-compatible MCAP bags: write, read, recover (docs/design.md §7). No rclpy here.

A bag is a directory holding `metadata.yaml` and `<name>_0.mcap`, laid out the way rosbag2
(Jazzy, storage plugin `mcap`) writes them, so `ros2 bag info/play`, Foxglove, `rosbags` and
the `mcap` readers all open it:

- MCAP profile `ros2`; one schema per type, encoding `ros2msg`, holding the full definition
  text rosbag2 builds (the .msg file, then each dependency after an 80 '=' line and
  `MSG: pkg/Name`); channels with message encoding `cdr` and metadata `offered_qos_profiles`
  (the same YAML as in metadata.yaml) and `topic_type_hash` (RIHS01).
- zstd chunks with CRCs, a data-section CRC, and a `rosbag2` metadata record.
- metadata.yaml version 9 (`rosbag2_bagfile_information`), written when the bag is closed.

Crash safety: a chunk is closed and handed to the OS when it reaches CHUNK_SIZE bytes or has
been open CHUNK_PERIOD_S seconds, whichever comes first, so a SIGKILL loses at most the open
chunk. `recover()` rebuilds the summary and metadata.yaml from what the .mcap file holds.
"""

from __future__ import annotations

import heapq
import importlib
import json
import operator
import os
import re
import signal
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from multiprocessing.connection import Connection
from pathlib import Path

import yaml
import zstandard
from irb1200_plumbing.cdr import leading_stamp_ns
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Channel, Chunk, Header, Message, Schema
from mcap.stream_reader import StreamReader, get_chunk_data_stream
from mcap.summary import Summary
from mcap.writer import CompressionType, Writer

ROS_DISTRO = "jazzy"
METADATA_VERSION = 9
METADATA_FILE = "metadata.yaml"
STORAGE_ID = "mcap"
LIBRARY = "irb1200_bag (mcap-python)"
CLOCK_TOPIC = "/clock"

# A mission streams ~1 MB/s of uncompressed CDR (JointState x3, WrenchStamped and Clock at
# 1 kHz: ~1 kB per tick with MCAP record overhead). 768 KiB (rosbag2_storage_mcap's default)
# is ~0.75 s of that; the time bound covers slower streams.
CHUNK_SIZE = 768 * 1024
CHUNK_PERIOD_S = 1.0
MESSAGE_RECORD_OVERHEAD = 31  # opcode, length, channel, sequence, log and publish time

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}
INFINITE_NS = 2**63 - 1  # RMW_DURATION_INFINITE; also rosbag2's start time of an empty bag

# rosbag2_storage_mcap's message_definition_cache.cpp, to build the same text
_TYPE_NAME = re.compile(r"^([a-zA-Z][a-zA-Z0-9_]*)/(?:(msg|srv)/)?([a-zA-Z][a-zA-Z0-9_]*)$")
_FIELD_TYPE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset(
    "bool byte char float32 float64 int8 uint8 int16 uint16 int32 uint32 int64 uint64 string".split()
)
_DELIMITER = "=" * 80 + "\n"
# libyaml's safe loader where PyYAML was built with it: the same data, parsed in C
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)
# What damage in an MCAP file surfaces as, from the mcap package's readers
_READ_ERRORS = (McapError, OSError, ValueError, KeyError, IndexError, struct.error, zstandard.ZstdError)


class BagError(Exception):
    """A bag that cannot be written, read or recovered. The message names the file."""


# ----------------------------------------------------------------------------------------
# Message definitions and type hashes from the installed interface files


def share_directory(package: str) -> Path:
    """The package's share directory: from the ament index if set up, else the venv's share/."""
    if os.environ.get("AMENT_PREFIX_PATH"):
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

        try:
            return Path(get_package_share_directory(package))
        except PackageNotFoundError:
            pass
    return Path(sys.prefix) / "share" / package


def _split_type(type_name: str) -> tuple[str, str, str]:
    match = _TYPE_NAME.match(type_name)
    if not match:
        raise BagError(f"{type_name}: not a ROS interface type name (pkg/msg/Name)")
    package, kind, name = match.groups()
    return package, kind or "msg", name


def _interface_file(type_name: str, suffix: str) -> Path:
    package, kind, name = _split_type(type_name)
    path = share_directory(package) / kind / f"{name}{suffix}"
    if not path.is_file():
        raise BagError(f"{path}: no {suffix} file for {type_name}")
    return path


def _dependencies(text: str, package: str) -> list[str]:
    found = set()
    for match in _FIELD_TYPE.finditer(text):
        type_name = match.group(1)
        if type_name in _PRIMITIVES:
            continue
        found.add(type_name if "/" in type_name else f"{package}/{type_name}")
    return sorted(found)  # rosbag2 keeps them in a std::set


def message_definition(type_name: str) -> str:
    """The concatenated .msg text rosbag2 stores as a `ros2msg` schema."""
    seen: set[str] = set()

    def text_with_dependencies(name: str, depth: int) -> str:
        if depth == 0:
            raise BagError(f"{type_name}: message definition nests too deep")
        text = _interface_file(name, ".msg").read_text()
        for dependency in _dependencies(text, _split_type(name)[0]):
            if dependency not in seen:
                seen.add(dependency)
                text += "\n" + _DELIMITER + f"MSG: {dependency}\n" + text_with_dependencies(dependency, depth - 1)
        return text

    return text_with_dependencies(type_name, 50)


def message_class(type_name: str):
    """The generated Python class of a message type (imports its package, which needs ROS)."""
    package, kind, name = _split_type(type_name)
    return getattr(importlib.import_module(f"{package}.{kind}"), name)


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash, as rosidl generated it into share/<pkg>/msg/<Name>.json."""
    path = _interface_file(type_name, ".json")
    package, kind, name = _split_type(type_name)
    full_name = f"{package}/{kind}/{name}"
    for entry in json.loads(path.read_text())["type_hashes"]:
        if entry["type_name"] == full_name:
            return entry["hash_string"]
    raise BagError(f"{path}: no type hash for {full_name}")


# ----------------------------------------------------------------------------------------
# QoS profiles as rosbag2 stores them


def _duration(ns: int) -> dict:
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_profile(profile) -> dict:
    """A QoS profile (anything shaped like rclpy's QoSProfile) as a rosbag2 v9 YAML mapping."""
    return {
        "history": profile.history.name.lower(),
        "depth": int(profile.depth),
        "reliability": profile.reliability.name.lower(),
        "durability": profile.durability.name.lower(),
        "deadline": _duration(profile.deadline.nanoseconds),
        "lifespan": _duration(profile.lifespan.nanoseconds),
        "liveliness": profile.liveliness.name.lower(),
        "liveliness_lease_duration": _duration(profile.liveliness_lease_duration.nanoseconds),
        "avoid_ros_namespace_conventions": bool(profile.avoid_ros_namespace_conventions),
    }


def qos_yaml(profiles: list[dict]) -> str:
    """The `offered_qos_profiles` channel metadata: the metadata.yaml list as a YAML document."""
    return yaml.safe_dump(profiles, sort_keys=False, default_flow_style=False).strip() if profiles else ""


def _all(profiles: list[dict], key: str, value: str) -> bool:
    return bool(profiles) and all(p[key] == value for p in profiles)


def request_qos(offered: list[dict]) -> tuple[str, str]:
    """(reliability, durability) a subscription asks for to match every offer (rosbag2's rule)."""
    reliability = "reliable" if _all(offered, "reliability", "reliable") else "best_effort"
    durability = "transient_local" if _all(offered, "durability", "transient_local") else "volatile"
    return reliability, durability


def replay_qos(offered: list[dict]) -> tuple[str, str]:
    """(reliability, durability) the player offers: what every recorded publisher offered, else
    (mixed or unknown offers) rosbag2's default, reliable and volatile."""
    offers = {(p["reliability"], p["durability"]) for p in offered}
    if len(offers) == 1:
        reliability, durability = offers.pop()
        if reliability in ("reliable", "best_effort") and durability in ("volatile", "transient_local"):
            return reliability, durability
    return "reliable", "volatile"


# ----------------------------------------------------------------------------------------
# Bag contents


@dataclass
class TopicInfo:
    name: str
    type: str
    offered_qos_profiles: list[dict]
    type_description_hash: str
    message_count: int = 0


@dataclass
class FileInfo:
    path: str  # relative to the bag directory
    start_ns: int
    end_ns: int
    message_count: int


@dataclass
class BagInfo:
    path: Path
    files: list[FileInfo]
    topics: list[TopicInfo]
    ros_distro: str = ROS_DISTRO

    @property
    def message_count(self) -> int:
        return sum(f.message_count for f in self.files)

    @property
    def start_ns(self) -> int:
        return min((f.start_ns for f in self.files if f.message_count), default=INFINITE_NS)

    @property
    def end_ns(self) -> int:
        return max((f.end_ns for f in self.files if f.message_count), default=0)

    @property
    def duration_ns(self) -> int:
        return self.end_ns - self.start_ns if self.message_count else 0


def _time(ns: int) -> dict:
    return {"nanoseconds_since_epoch": ns}


def metadata(info: BagInfo) -> dict:
    """The `rosbag2_bagfile_information` mapping (version 9)."""
    return {
        "version": METADATA_VERSION,
        "storage_identifier": STORAGE_ID,
        "duration": {"nanoseconds": info.duration_ns},
        "starting_time": _time(info.start_ns),
        "message_count": info.message_count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.type,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": t.offered_qos_profiles,
                    "type_description_hash": t.type_description_hash,
                },
                "message_count": t.message_count,
            }
            for t in info.topics
        ],
        # MCAP compresses inside the file (chunks); these name rosbag2's own file/message compression
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.path for f in info.files],
        "files": [
            {
                "path": f.path,
                "starting_time": _time(f.start_ns if f.message_count else INFINITE_NS),
                "duration": {"nanoseconds": f.end_ns - f.start_ns if f.message_count else 0},
                "message_count": f.message_count,
            }
            for f in info.files
        ],
        "custom_data": None,
        "ros_distro": info.ros_distro,
    }


def _dump(data: dict) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=False)


def write_metadata(info: BagInfo) -> None:
    """metadata.yaml, replaced atomically so a crash never leaves half a file."""
    target = info.path / METADATA_FILE
    temporary = target.with_suffix(".yaml.tmp")
    temporary.write_text(_dump({"rosbag2_bagfile_information": metadata(info)}))
    os.replace(temporary, target)


def _parse_qos(value) -> list[dict]:
    if isinstance(value, str):  # metadata versions < 9 stored the YAML as a string
        value = yaml.safe_load(value) if value else []
    return list(value or [])


def read_metadata(path: str | os.PathLike) -> BagInfo:
    """A bag's metadata.yaml. BagError (naming the file) if missing or not rosbag2 metadata."""
    bag = Path(path)
    file = bag / METADATA_FILE
    if not bag.exists():
        raise BagError(f"{bag}: no such bag directory")
    if not bag.is_dir():
        raise BagError(f"{bag}: not a bag directory")
    if not file.is_file():
        if any(bag.glob("*.mcap")):
            raise BagError(f"{file}: missing (recorder killed?); rebuild it with `irb1200 bag recover {bag}`")
        raise BagError(f"{file}: missing; not a bag directory")
    try:
        data = yaml.load(file.read_text(), Loader=_YAML_LOADER)["rosbag2_bagfile_information"]
        if data["storage_identifier"] != STORAGE_ID:
            raise BagError(f"{file}: storage {data['storage_identifier']!r} is not supported (only mcap)")
        files = []
        for f in data["files"]:
            start = f["starting_time"]["nanoseconds_since_epoch"]
            files.append(FileInfo(f["path"], start, start + f["duration"]["nanoseconds"], f["message_count"]))
        topics = [
            TopicInfo(
                t["topic_metadata"]["name"],
                t["topic_metadata"]["type"],
                _parse_qos(t["topic_metadata"].get("offered_qos_profiles")),
                t["topic_metadata"].get("type_description_hash", ""),
                t["message_count"],
            )
            for t in data["topics_with_message_count"]
        ]
    except BagError:
        raise
    except (yaml.YAMLError, UnicodeDecodeError) as err:
        raise BagError(f"{file}: not valid YAML ({type(err).__name__})") from None
    except (KeyError, TypeError, ValueError) as err:
        raise BagError(f"{file}: not rosbag2 metadata (bad or missing {err})") from None
    return BagInfo(bag, files, topics, data.get("ros_distro", ""))


# ----------------------------------------------------------------------------------------
# Writing


class _McapFile:
    """One .mcap file of a bag: schemas per type, channels per topic, chunked messages."""

    def __init__(self, path: Path, compression: CompressionType, chunk_size: int, chunk_period_s: float,
                 clock: Callable[[], float]):
        self.path = path
        self._stream = open(path, "wb")
        # The writer never closes chunks itself (chunk_size=maxsize): maybe_flush() does, and
        # flushes the file with them, so a closed chunk is always in the OS's hands.
        self._mcap = Writer(self._stream, chunk_size=sys.maxsize, compression=compression,
                            enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile="ros2", library=LIBRARY)
        self._chunk_size = chunk_size
        self._chunk_period_s = chunk_period_s
        self._clock = clock
        self._schemas: dict[str, int] = {}
        self.topics: dict[int, TopicInfo] = {}
        self.start_ns = INFINITE_NS
        self.end_ns = 0
        self.message_count = 0
        self._chunk_bytes = 0
        self._chunk_opened = 0.0

    def add_channel(self, topic: TopicInfo, schema_encoding: str, schema: bytes, channel_metadata: dict) -> int:
        schema_id = self._schemas.get(topic.type)
        if schema_id is None:
            schema_id = self._schemas[topic.type] = self._mcap.register_schema(topic.type, schema_encoding, schema)
        channel_id = self._mcap.register_channel(topic.name, "cdr", schema_id, channel_metadata)
        self.topics[channel_id] = topic
        return channel_id

    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int = 0, sequence: int = 0) -> None:
        self._mcap.add_message(channel_id, log_time, data, publish_time, sequence & 0xFFFFFFFF)
        self.topics[channel_id].message_count += 1
        self.message_count += 1
        self.start_ns = min(self.start_ns, log_time)
        self.end_ns = max(self.end_ns, log_time)
        if not self._chunk_bytes:
            self._chunk_opened = self._clock()
        self._chunk_bytes += len(data) + MESSAGE_RECORD_OVERHEAD
        if self._chunk_bytes >= self._chunk_size:
            self.flush()

    def maybe_flush(self) -> None:
        """Close the open chunk if it has been open CHUNK_PERIOD_S."""
        if self._chunk_bytes and self._clock() - self._chunk_opened >= self._chunk_period_s:
            self.flush()

    def flush(self) -> None:
        self._mcap.flush()
        self._chunk_bytes = 0

    def info(self) -> FileInfo:
        return FileInfo(self.path.name, self.start_ns, self.end_ns, self.message_count)

    def close(self, bag_metadata: dict) -> None:
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": _dump(bag_metadata)})
        self._mcap.finish()
        self._stream.close()


class BagWriter:
    """A new bag directory: add topics, write messages, close() finalizes it."""

    def __init__(self, path: str | os.PathLike, compression: str = "zstd", chunk_size: int = CHUNK_SIZE,
                 chunk_period_s: float = CHUNK_PERIOD_S, clock: Callable[[], float] = time.monotonic):
        self.path = Path(path)
        if compression not in COMPRESSIONS:
            raise BagError(f"{self.path}: unknown compression {compression!r} (use {' or '.join(COMPRESSIONS)})")
        try:
            self.path.mkdir(parents=True)  # refuses an existing directory, as rosbag2 does
        except FileExistsError:
            raise BagError(f"{self.path}: output directory already exists") from None
        except OSError as err:
            raise BagError(f"{self.path}: cannot create the bag directory ({err.strerror})") from None
        self._file = _McapFile(self.path / f"{self.path.name}_0.mcap", COMPRESSIONS[compression], chunk_size,
                               chunk_period_s, clock)

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict]) -> int:
        """Register a topic; returns its channel id. BagError if the type's files are missing."""
        topic = TopicInfo(name, type_name, offered_qos_profiles, type_hash(type_name))
        channel_metadata = {
            "offered_qos_profiles": qos_yaml(offered_qos_profiles),
            "topic_type_hash": topic.type_description_hash,
        }
        return self._file.add_channel(topic, "ros2msg", message_definition(type_name).encode(), channel_metadata)

    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int = 0, sequence: int = 0) -> None:
        self._file.write(channel_id, log_time, data, publish_time, sequence)

    def maybe_flush(self) -> None:
        self._file.maybe_flush()

    def info(self) -> BagInfo:
        return BagInfo(self.path, [self._file.info()], list(self._file.topics.values()))

    def close(self) -> BagInfo:
        info = self.info()
        self._file.close(metadata(info))
        write_metadata(info)
        return info


WRITE_BATCH = 256  # messages a BagWriterProcess queues before it sends them to its child


class BagWriterProcess:
    """A BagWriter whose writing runs in a child process, for a recorder that shares its
    process, and its core, with the graph it records (`irb1200 mission --inprocess`): `write`
    only queues the message; the queue goes to the child in one message on a socket pair
    every WRITE_BATCH messages and before any other call, and the child, on the CPUs given,
    does the MCAP work (records, chunks, compression, the file). The bag is the one a
    BagWriter writes from the same calls. Should this process die, the child closes the bag
    with what it was sent."""

    def __init__(self, path: str | os.PathLike, compression: str = "zstd", cpus: set[int] | None = None):
        self.path = Path(path)
        ours, theirs = socket.socketpair()
        # a new interpreter, not a fork: this process runs DDS's threads
        command = [sys.executable, "-c", _WRITER_MAIN, str(theirs.fileno()), str(path), compression,
                   ",".join(str(cpu) for cpu in sorted(cpus or ()))]
        self._process = subprocess.Popen(command, pass_fds=[theirs.fileno()])
        theirs.close()
        self._conn = Connection(ours.detach())
        self._queue: list[tuple] = []
        try:
            self._reply()  # the bag exists, or BagError
        except BagError:
            self._conn.close()
            self._process.wait()
            raise

    def add_topic(self, name: str, type_name: str, offered_qos_profiles: list[dict]) -> int:
        return self._call("add_topic", name, type_name, offered_qos_profiles)

    def write(self, channel_id: int, log_time: int, data: bytes, publish_time: int = 0, sequence: int = 0) -> None:
        self._queue.append((channel_id, log_time, data, publish_time, sequence))
        if len(self._queue) >= WRITE_BATCH:
            self._send_queue()

    def maybe_flush(self) -> None:
        self._call("maybe_flush")

    def info(self) -> BagInfo:
        return self._call("info")

    def close(self) -> BagInfo:
        try:
            return self._call("close")
        finally:
            self._conn.close()
            self._process.wait()

    def _send_queue(self) -> None:
        if self._queue:
            self._send(("write", self._queue))
            self._queue = []

    def _call(self, name: str, *args):
        self._send_queue()
        self._send((name, args))
        return self._reply()

    def _send(self, request: tuple) -> None:
        try:
            self._conn.send(request)
        except OSError:  # the child is gone (BrokenPipeError)
            raise BagError(f"{self.path}: the bag writer process is gone ({self._exit()})") from None

    def _reply(self):
        try:
            ok, value = self._conn.recv()
        except (EOFError, OSError):
            raise BagError(f"{self.path}: the bag writer process is gone ({self._exit()})") from None
        if not ok:
            raise BagError(value)
        return value

    def _exit(self) -> str:
        try:
            return f"exit code {self._process.wait(timeout=1.0)}"
        except subprocess.TimeoutExpired:
            return "still running"


# the child of a BagWriterProcess: its CPUs first, so every thread it starts inherits them
_WRITER_MAIN = (
    "import os, sys\n"
    "if sys.argv[4]:\n"
    "    os.sched_setaffinity(0, [int(cpu) for cpu in sys.argv[4].split(',')])\n"
    "from irb1200_bag.bag import serve_bag_writer\n"
    "serve_bag_writer(int(sys.argv[1]), sys.argv[2], sys.argv[3])\n"
)


def serve_bag_writer(fd: int, path: str, compression: str) -> None:
    """The child of a BagWriterProcess, on the socket `fd`: a BagWriter doing what the parent's
    calls say; every call but a write answers (True, result) or (False, why); a write that
    fails fails the next call. The end of the socket without a close (the parent died)
    closes the bag."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a Ctrl-C reaches the whole process group: the parent decides
    conn = Connection(fd)
    try:
        writer = BagWriter(path, compression)
    except BagError as err:
        conn.send((False, str(err)))
        return
    conn.send((True, None))
    failed = ""
    try:
        while True:
            try:
                name, args = conn.recv()
            except EOFError:
                return
            if name == "write":
                try:
                    for message in args if not failed else ():
                        writer.write(*message)
                except (OSError, BagError) as err:
                    failed = f"{path}: writing failed: {err}"
                continue
            try:
                if failed:
                    raise BagError(failed)
                result = getattr(writer, name)(*args)
            except (OSError, BagError) as err:
                conn.send((False, str(err)))
                continue
            if name == "close":
                writer = None
            conn.send((True, result))
            if writer is None:
                return
    finally:
        if writer is not None:
            writer.close()


# ----------------------------------------------------------------------------------------
# Reading


def _topic_from_channel(channel: Channel, schema: Schema | None) -> TopicInfo:
    return TopicInfo(
        channel.topic,
        schema.name if schema else "",
        _parse_qos(channel.metadata.get("offered_qos_profiles", "")),
        channel.metadata.get("topic_type_hash", ""),
    )


@dataclass
class TopicMessages:
    """One topic's messages in log-time order: their log times (ns) and serialized (CDR) bytes."""

    log_times: list[int]
    data: list[bytes]


_RECORD = struct.Struct("<BQ")  # a record's opcode and length
_MESSAGE = struct.Struct("<HIQ")  # a message record's channel, sequence and log time


class Bag:
    """An existing, finalized bag: its metadata and its messages in log-time order."""

    def __init__(self, path: str | os.PathLike):
        self.info = read_metadata(path)
        self.path = self.info.path
        self._files = [self.path / Path(f.path).name for f in self.info.files]
        self._summaries = [self._check(file) for file in self._files]

    def _check(self, file: Path) -> Summary:
        if not file.is_file():
            raise BagError(f"{file}: missing (listed in {self.path / METADATA_FILE})")
        try:
            with open(file, "rb") as stream:
                summary = SeekingReader(stream).get_summary()
        except _READ_ERRORS as err:
            raise BagError(f"{file}: not a finalized MCAP file ({_reason(err)}); "
                           f"try `irb1200 bag recover {self.path}`") from None
        if summary is None or summary.statistics is None:
            raise BagError(f"{file}: MCAP file has no summary; try `irb1200 bag recover {self.path}`")
        return summary

    def messages(self, topics: Iterable[str] | None = None, start_ns: int | None = None
                 ) -> Iterator[tuple[str, int, bytes]]:
        """(topic, log time, CDR bytes) in log-time order, from start_ns on."""
        topics = None if topics is None else list(topics)
        yield from heapq.merge(*(self._file_messages(f, topics, start_ns) for f in self._files),
                               key=lambda m: m[1])

    def _file_messages(self, file: Path, topics, start_ns) -> Iterator[tuple[str, int, bytes]]:
        try:
            with open(file, "rb") as stream:
                reader = SeekingReader(stream, validate_crcs=True)
                for _, channel, message in reader.iter_messages(topics=topics, starting_at=start_ns):
                    yield channel.topic, message.log_time, message.data
        except _READ_ERRORS as err:
            raise BagError(f"{file}: unreadable ({_reason(err)})") from None

    def topic_messages(self, topics: Iterable[str]) -> dict[str, TopicMessages]:
        """Each topic's messages, in the order `messages` yields them, for a reader that takes
        a topic at a time: every chunk read once, its records split by channel, no merge of the
        topics into one stream (which costs more than reading the chunks)."""
        out = {topic: TopicMessages([], []) for topic in topics}
        for file, summary in zip(self._files, self._summaries, strict=True):
            if summary.chunk_indexes:
                self._chunk_messages(file, summary, out)
            else:  # messages outside chunks: in the data section, as they come
                for topic, log_time, data in self._file_messages(file, list(out), None):
                    out[topic].log_times.append(log_time)
                    out[topic].data.append(data)
        for messages in out.values():
            # log-time order, ties in file order: a topic's log times never go back (LogClock) but
            # files, or channels of one topic, may interleave
            times = messages.log_times
            if any(map(operator.gt, times, times[1:])):
                order = sorted(range(len(times)), key=times.__getitem__)  # a stable sort
                messages.log_times = [times[i] for i in order]
                messages.data = [messages.data[i] for i in order]
        return out

    def _chunk_messages(self, file: Path, summary: Summary, out: dict[str, TopicMessages]) -> None:
        wanted = {channel_id: out[c.topic] for channel_id, c in summary.channels.items() if c.topic in out}
        if not wanted:
            return
        try:
            with open(file, "rb") as stream:
                for index in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
                    if index.message_index_offsets and wanted.keys().isdisjoint(index.message_index_offsets):
                        continue  # its message indexes name none of the channels
                    stream.seek(index.chunk_start_offset + _RECORD.size)
                    records, size = get_chunk_data_stream(Chunk.read(ReadDataStream(stream)), validate_crc=True)
                    _split_chunk(records.read(size), wanted)
        except _READ_ERRORS as err:
            raise BagError(f"{file}: unreadable ({_reason(err)})") from None


def _split_chunk(data: bytes, wanted: dict[int, TopicMessages]) -> None:
    """Append each message of a chunk's records to its channel's TopicMessages, if wanted."""
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD.unpack_from(data, pos)
        stop = pos + _RECORD.size + length
        if stop > end:
            raise McapError(f"a record of {length} bytes runs past its chunk")
        if opcode == Opcode.MESSAGE:
            if stop < pos + MESSAGE_RECORD_OVERHEAD:
                raise McapError(f"a message record of {length} bytes")
            channel, _, log_time = _MESSAGE.unpack_from(data, pos + _RECORD.size)
            messages = wanted.get(channel)
            if messages is not None:
                messages.log_times.append(log_time)
                messages.data.append(data[pos + MESSAGE_RECORD_OVERHEAD:stop])
        pos = stop


def _reason(err: Exception) -> str:
    return str(err).splitlines()[0] if str(err) else type(err).__name__


# ----------------------------------------------------------------------------------------
# Recovery after a crash: rebuild summary and metadata.yaml from the .mcap file


def _reindex(file: Path) -> tuple[FileInfo, list[TopicInfo]] | None:
    """The file's contents from its summary; None if it has no valid summary (not finalized)."""
    try:
        with open(file, "rb") as stream:
            summary = SeekingReader(stream, validate_crcs=True).get_summary()
    except _READ_ERRORS:
        return None
    if summary is None or summary.statistics is None:
        return None
    stats = summary.statistics
    topics = []
    for channel_id, channel in summary.channels.items():
        topic = _topic_from_channel(channel, summary.schemas.get(channel.schema_id))
        topic.message_count = stats.channel_message_counts.get(channel_id, 0)
        topics.append(topic)
    return FileInfo(file.name, stats.message_start_time, stats.message_end_time, stats.message_count), topics


def _readable_records(file: Path) -> Iterator:
    """The file's records, through the last whole, CRC-valid chunk; damage ends the stream."""
    with open(file, "rb") as stream:
        records = StreamReader(stream, validate_crcs=True).records
        while True:
            try:
                yield next(records)
            except StopIteration:
                return
            except _READ_ERRORS:  # truncated by a kill, or corrupt: the rest is unreadable
                return


def _salvage(file: Path) -> tuple[FileInfo, list[TopicInfo]]:
    """Rewrite the readable part of an unfinished file as a complete MCAP file with a summary."""
    records = _readable_records(file)
    header = next(records, None)
    if not isinstance(header, Header) or header.profile != "ros2":
        raise BagError(f"{file}: not a ros2-profile MCAP file")
    rewritten = file.with_suffix(".mcap.recovering")
    out = _McapFile(rewritten, CompressionType.ZSTD, CHUNK_SIZE, CHUNK_PERIOD_S, time.monotonic)
    schemas: dict[int, Schema] = {}
    channels: dict[int, int] = {}  # channel id in the old file -> in the new one
    for record in records:
        if isinstance(record, Schema):
            schemas[record.id] = record
        elif isinstance(record, Channel) and record.id not in channels:
            schema = schemas.get(record.schema_id)
            topic = _topic_from_channel(record, schema)
            channels[record.id] = out.add_channel(topic, schema.encoding if schema else "",
                                                  schema.data if schema else b"", dict(record.metadata))
        elif isinstance(record, Message) and record.channel_id in channels:
            out.write(channels[record.channel_id], record.log_time, record.data, record.publish_time, record.sequence)
    info, topics = replace(out.info(), path=file.name), list(out.topics.values())
    out.close(metadata(BagInfo(file.parent, [info], topics)))
    os.replace(rewritten, file)
    return info, topics


def recover(path: str | os.PathLike) -> BagInfo:
    """Rebuild metadata.yaml (and, for an unfinished file, the MCAP summary) of a bag."""
    bag = Path(path)
    if not bag.is_dir():
        raise BagError(f"{bag}: no such bag directory")
    files = sorted(bag.glob("*.mcap"))
    if not files:
        raise BagError(f"{bag}: no .mcap file to recover")
    file_infos: list[FileInfo] = []
    topics: dict[str, TopicInfo] = {}
    for file in files:
        file_info, file_topics = _reindex(file) or _salvage(file)
        file_infos.append(file_info)
        for topic in file_topics:
            if topic.name in topics:
                topics[topic.name].message_count += topic.message_count
            else:
                topics[topic.name] = topic
    result = BagInfo(bag, file_infos, list(topics.values()))
    write_metadata(result)
    return result


# ----------------------------------------------------------------------------------------
# Log time of messages taken in batches


STAMP_TYPES = ("std_msgs/Header", "builtin_interfaces/Time")


def opens_with_stamp(type_name: str) -> bool:
    """Whether a message type's first field is a std_msgs/Header or a builtin_interfaces/Time
    (rosgraph_msgs/Clock): then its serialized form opens with that stamp."""
    for line in _interface_file(type_name, ".msg").read_text().splitlines():
        line = line.split("#", 1)[0].strip()
        if line:
            return line.split()[0] in STAMP_TYPES
    return False


class LogClock:
    """Log times for messages taken in batches (docs/design.md §7).

    On sim time a message's log time is its own stamp where it opens with one (a header's stamp,
    /clock's time): exact and deterministic whatever the rate of /clock. Other messages get the
    node clock at their reception. The recorder takes messages in batches (waking the executor
    per message costs more than the message), so "now" at take time would be up to a batch late:
    on wall time the middleware's reception stamp is exactly the node clock at reception; on sim
    time the node clock then read the last /clock message received before the message, so /clock
    is merged, in reception order, with the data. Per channel, log times never go backwards.
    """

    def __init__(self, sim_time: bool, now_ns: Callable[[], int]):
        self.sim_time = sim_time
        self._now_ns = now_ns
        self._sim_ns: int | None = None
        self._last: dict[int, int] = {}

    def on_clock(self, cdr: bytes) -> None:
        self._sim_ns = leading_stamp_ns(cdr)

    def stamp(self, received_ns: int) -> int:
        """The node clock at a message's reception."""
        if self.sim_time:
            return self._now_ns() if self._sim_ns is None else self._sim_ns
        return received_ns or self._now_ns()

    def log_time(self, channel: int, received_ns: int, stamped_cdr: bytes | None = None) -> int:
        """A message's log time on `channel`; stamped_cdr: the message, if it opens with a stamp."""
        own = leading_stamp_ns(stamped_cdr) if stamped_cdr is not None and self.sim_time else 0
        return self.at(channel, own or self.stamp(received_ns))

    def at(self, channel: int, time_ns: int) -> int:
        """The log time on `channel` of a message logged at time_ns (a stamp known to be one,
        zero included): the same unless that would go backwards."""
        t = max(time_ns, self._last.get(channel, 0))
        self._last[channel] = t
        return t


def paced(messages: Iterable[tuple[str, int, bytes]], start_ns: int, rate: float, stopped: Callable[[], bool],
          idle: Callable[[int], None] | None = None, period_ns: int = 10_000_000,
          now_ns: Callable[[], int] = time.monotonic_ns, sleep: Callable[[float], None] = time.sleep
          ) -> Iterator[tuple[str, int, bytes]]:
    """Replay pacing: each (topic, log_time, data) is yielded no earlier than its log time after
    `start_ns`, scaled by `rate`, counted from one start; a late message therefore never delays
    the ones after it. While waiting, `idle(bag_ns)` gets the bag time reached, at least every
    `period_ns` (for /clock); stops waiting when `stopped()`."""
    started = now_ns()
    for topic, log_time, data in messages:
        due = started + (log_time - start_ns) / rate
        while (wait := due - (now := now_ns())) > 0:
            if stopped():
                return
            if idle is not None:
                # the bag time reached, short of this message's own (it carries that one)
                idle(min(start_ns + round((now - started) * rate), log_time - 1))
            sleep(min(wait, period_ns) / 1e9)
        yield topic, log_time, data


# ----------------------------------------------------------------------------------------
# `irb1200 bag info|recover`

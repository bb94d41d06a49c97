"""Writing a bag: the MCAP file as rosbag2_storage_mcap lays it out, and its metadata.yaml.

- MCAP profile `ros2`; one schema per type, encoding `ros2msg`, holding the full definition
  text rosbag2 builds; channels with message encoding `cdr` and metadata `offered_qos_profiles`
  (the same YAML as in metadata.yaml) and `topic_type_hash` (RIHS01).
- zstd chunks with CRCs, a data-section CRC, and a `rosbag2` metadata record.

Crash safety: a chunk is closed and handed to the OS when it reaches CHUNK_SIZE bytes or has
been open CHUNK_PERIOD_S seconds, whichever comes first, so a SIGKILL loses at most the open
chunk. BagWriterProcess does the same writing in a child process, for a recorder sharing its
core with the graph.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable
from multiprocessing.connection import Connection
from pathlib import Path

from mcap.writer import CompressionType, Writer

from irb1200_bag import BagError
from irb1200_bag.message_definitions import message_definition, type_hash
from irb1200_bag.metadata import INFINITE_NS, BagInfo, FileInfo, TopicInfo, serialized_metadata, write_metadata
from irb1200_bag.qos import qos_yaml

LIBRARY = "irb1200_bag (mcap-python)"

# A mission streams ~1 MB/s of uncompressed CDR (JointState x3, WrenchStamped and Clock at
# 1 kHz: ~1 kB per tick with MCAP record overhead). 768 KiB (rosbag2_storage_mcap's default)
# is ~0.75 s of that; the time bound covers slower streams.
CHUNK_SIZE = 768 * 1024
CHUNK_PERIOD_S = 1.0
MESSAGE_RECORD_OVERHEAD = 31  # opcode, length, channel, sequence, log and publish time

COMPRESSIONS = {"zstd": CompressionType.ZSTD, "none": CompressionType.NONE}


class McapFile:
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

    def close(self, bag: BagInfo) -> None:
        """Finish the file, its `rosbag2` metadata record saying what `bag` holds."""
        self._mcap.add_metadata("rosbag2", {"serialized_metadata": serialized_metadata(bag)})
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
        self._file = McapFile(self.path / f"{self.path.name}_0.mcap", COMPRESSIONS[compression], chunk_size,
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
        self._file.close(info)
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
    "from irb1200_bag.writer import serve_bag_writer\n"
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

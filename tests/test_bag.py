"""Bag recorder and player (docs/design.md §7): rosbag2-compatible MCAP bags, crash safety, replay.

The bag modules (irb1200_bag.*) are tested on their own; the nodes run as separate processes (their
console scripts) next to a separate publisher process (tools/bag_publisher.py, every message
numbered per topic), all on this test process's own ROS_DOMAIN_ID (a lease of 100-232). The bags are
read back with three independent readers: rosbags (Jazzy typestore), mcap (CRCs validated)
and mcap_ros2's decoder.
"""

from __future__ import annotations

import functools
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import conftest
import pytest
import rclpy
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from irb1200_bag import BagError
from irb1200_bag.clocks import LogClock, paced
from irb1200_bag.message_definitions import message_definition, opens_with_stamp, type_hash
from irb1200_bag.metadata import BagInfo, TopicInfo
from irb1200_bag.qos import qos_profile, qos_yaml, replay_qos, request_qos
from irb1200_bag.reader import Bag
from irb1200_bag.recovery import recover
from irb1200_bag.writer import (
    CHUNK_SIZE,
    COMPRESSIONS,
    MESSAGE_RECORD_OVERHEAD,
    WRITE_BATCH,
    BagWriter,
    BagWriterProcess,
    McapFile,
)
from mcap.reader import NonSeekingReader, make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from rosbags.rosbag2 import Reader
from rosbags.rosbag2.metadata import parse_qos
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Header, String

BIN = Path(sys.executable).parent
PUBLISHER = Path(__file__).resolve().parents[1] / "tools" / "bag_publisher.py"
DOMAIN = conftest.leased_domain()
ENV = {**os.environ, "ROS_DOMAIN_ID": str(DOMAIN), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # for the in-process listener
TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
TYPES = {"joint_states": JointState, "wrench": WrenchStamped, "float64": Float64, "string": String}
MS = 1_000_000


def index_of(topic: str, msg) -> int:
    """The number the test publisher put in a message (from any reader's decoded object)."""
    kind = topic.rsplit("/", 1)[1]
    if kind == "joint_states":
        return int(msg.position[0])
    if kind == "wrench":
        return int(msg.wrench.force.x)
    return int(float(msg.data))


# ----------------------------------------------------------------------------------------
# processes


class Publisher:
    """tools/bag_publisher.py in its own process; knows when it started streaming."""

    def __init__(self, *args: str):
        self.proc = subprocess.Popen([sys.executable, str(PUBLISHER), *args], env=ENV, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True)
        self.lines: list[str] = []
        self.started = threading.Event()
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line)
            if line.startswith("START"):
                self.started.set()

    def wait_started(self, timeout: float = 30.0) -> None:
        if not self.started.wait(timeout):
            self.proc.kill()
            pytest.fail(f"publisher never matched its readers: {self.proc.communicate()[1]}")

    def counts(self, timeout: float = 60.0) -> dict[str, int]:
        self.proc.wait(timeout)
        self.reader.join()
        assert self.proc.returncode == 0, self.proc.stderr.read()
        return json.loads(self.lines[-1])["counts"]


def start_node(executable: str, **params) -> subprocess.Popen:
    """A node of the pip install on this module's domain."""
    return conftest.start_node(BIN / executable, ENV, params)


def stop(proc: subprocess.Popen, sig=signal.SIGINT, timeout: float = 30.0) -> tuple[int, str]:
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=timeout)
    return proc.returncode, err


def run(*args: str, timeout: float = 30.0) -> subprocess.CompletedProcess:
    return subprocess.run([str(a) for a in args], env=ENV, capture_output=True, text=True, timeout=timeout)


def record(bag: Path, publisher_args: list[str], recorder_params: dict | None = None, sig=signal.SIGINT):
    """Record a publisher's whole stream, then stop the recorder with `sig`."""
    recorder = start_node("bag_recorder", output=bag, **(recorder_params or {}))
    publisher = Publisher(*publisher_args)
    counts = publisher.counts()
    returncode, err = stop(recorder, sig)
    assert returncode == 0 and "Traceback" not in err, err
    return counts


# ----------------------------------------------------------------------------------------
# the three readers


def read_rosbags(bag: Path) -> dict[str, list]:
    """topic -> [(log time, CDR bytes, message)] via rosbags (metadata.yaml + MCAP, Jazzy types)."""
    out: dict[str, list] = {}
    with Reader(bag) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = TYPESTORE.deserialize_cdr(raw, connection.msgtype)
            out.setdefault(connection.topic, []).append((timestamp, bytes(raw), msg))
    return out


def read_mcap(bag: Path) -> dict[str, list]:
    """topic -> [(log time, CDR bytes)] via mcap, chunk and data-section CRCs validated."""
    (file,) = bag.glob("*.mcap")
    out: dict[str, list] = {}
    with open(file, "rb") as stream:
        for _, channel, message in make_reader(stream, validate_crcs=True).iter_messages():
            out.setdefault(channel.topic, []).append((message.log_time, message.data))
    with open(file, "rb") as stream:  # the linear reader also checks the data section CRC
        assert sum(1 for _ in NonSeekingReader(stream, validate_crcs=True).iter_messages()) == \
            sum(len(v) for v in out.values())
    return out


def read_mcap_ros2(bag: Path) -> dict[str, list]:
    """topic -> [(log time, decoded message)] via mcap_ros2's decoder (parses our schemas)."""
    (file,) = bag.glob("*.mcap")
    out: dict[str, list] = {}
    with open(file, "rb") as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        for _, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((message.log_time, decoded))
    return out


def readers_agree(bag: Path, topics: list[str]) -> dict[str, list[int]]:
    """Check the three readers agree message by message; return each topic's indices."""
    by_rosbags, by_mcap, by_decoder = read_rosbags(bag), read_mcap(bag), read_mcap_ros2(bag)
    indices = {}
    for topic in topics:
        ours = by_rosbags.get(topic, [])
        assert [(t, raw) for t, raw, _ in ours] == by_mcap.get(topic, []), topic
        indices[topic] = [index_of(topic, msg) for _, _, msg in ours]
        assert [(t, index_of(topic, m)) for t, m in by_decoder.get(topic, [])] == \
            [(t, i) for (t, _, _), i in zip(ours, indices[topic], strict=True)], topic
    return indices


# ----------------------------------------------------------------------------------------
# core, no ROS graph


def test_definition_text_is_rosbag2s_concatenation():
    text = message_definition("geometry_msgs/msg/WrenchStamped")
    share = Path(sys.prefix) / "share"
    sections = text.split("\n" + "=" * 80 + "\n")
    assert sections[0] == (share / "geometry_msgs/msg/WrenchStamped.msg").read_text()
    # dependencies depth-first, each level sorted, each once
    names = [s.split("\n", 1)[0] for s in sections[1:]]
    assert names == ["MSG: geometry_msgs/Wrench", "MSG: geometry_msgs/Vector3", "MSG: std_msgs/Header",
                     "MSG: builtin_interfaces/Time"]
    for name, section in zip(names, sections[1:], strict=True):
        package, msg = name[5:].split("/")
        assert section.split("\n", 1)[1] == (share / package / "msg" / f"{msg}.msg").read_text()


@pytest.mark.parametrize("type_name", ["sensor_msgs/msg/JointState", "geometry_msgs/msg/WrenchStamped",
                                       "std_msgs/msg/String", "std_msgs/msg/Float64", "rosgraph_msgs/msg/Clock"])
def test_type_hash_is_the_rihs01_rosbags_computes(type_name):
    assert type_hash(type_name) == TYPESTORE.hash_rihs01(type_name)


def test_qos_yaml_reads_back_as_the_same_profiles():
    profiles = [qos_profile(QoSProfile(depth=7, reliability=ReliabilityPolicy.BEST_EFFORT)),
                qos_profile(QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1))]
    assert profiles[0]["reliability"] == "best_effort" and profiles[1]["history"] == "keep_all"
    # rosbags silently skips a channel whose QoS differs from metadata.yaml's
    assert parse_qos(qos_yaml(profiles)) == parse_qos(profiles)
    assert request_qos(profiles) == ("best_effort", "volatile")
    assert replay_qos(profiles) == ("reliable", "volatile")  # mixed offers: rosbag2's default


def test_log_clock_is_reception_time_or_last_sim_clock():
    clock = serialize_message(Clock(clock=Time(sec=12, nanosec=500)))
    assert clock == b"\x00\x01\x00\x00" + struct.pack("<iI", 12, 500)  # the layout LogClock reads
    wall = LogClock(False, lambda: 5)
    assert wall.stamp(1234) == 1234
    sim = LogClock(True, lambda: 7)
    assert sim.stamp(1234) == 7  # no /clock yet: the node clock
    sim.on_clock(clock)
    assert sim.stamp(99999) == 12_000_000_500


def test_log_times_are_header_stamps_on_sim_time_and_never_go_back_per_channel():
    """docs/design.md §7: a message's own stamp where it opens with one; else the node clock (the last
    /clock) at reception; per channel never backwards."""
    def state(ns: int) -> bytes:
        return serialize_message(WrenchStamped(header=Header(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9))))

    sim = LogClock(True, lambda: 7)
    sim.on_clock(serialize_message(Clock(clock=Time(sec=1))))  # /clock every 10 ms: behind the stamps
    assert sim.log_time(0, 555, state(1_004_000_000)) == 1_004_000_000
    assert sim.log_time(0, 556, state(1_003_000_000)) == 1_004_000_000  # an older stamp: held
    assert sim.log_time(1, 557) == 1_000_000_000  # no stamp of its own: the last /clock
    assert sim.log_time(0, 558, state(0)) == 1_004_000_000  # unstamped (0): the clock, but never back
    assert sim.log_time(2, 559, state(0)) == 1_000_000_000
    assert sim.at(3, 0) == 0  # a stamp known to be one (a bus stream's): zero is tick 0
    assert sim.at(3, 2_000_000) == 2_000_000 and sim.at(3, 1_000_000) == 2_000_000
    wall = LogClock(False, lambda: 5)
    assert wall.log_time(0, 1234, state(1_004_000_000)) == 1234  # on wall time: reception time


class FakeClock:
    """A monotonic clock that a sleep moves, and each read by `per_read` ns (the code's own time);
    `late` adds one sleep's overshoot (ns) by index."""

    def __init__(self, late: dict[int, int] | None = None, per_read: int = 0):
        self.ns, self.sleeps, self.late, self.per_read = 1_000_000_000_000, 0, late or {}, per_read

    def now(self) -> int:
        self.ns += self.per_read
        return self.ns

    def sleep(self, seconds: float) -> None:
        self.ns += round(seconds * 1e9) + self.late.get(self.sleeps, 0)
        self.sleeps += 1


def test_pacing_is_the_bags_time_over_rate_from_one_start_and_lateness_does_not_accumulate():
    start, rate, period = 5_000_000_000, 2.0, 10_000_000
    log_times = [start + k * 1_000_000 for k in (0, 1, 2, 3, 250, 251, 252, 1000)]  # 1 ms steps, 0.25 s gaps
    messages = [("/t", t, b"%d" % t) for t in log_times]
    for late in ({}, {2: 40_000_000}):  # one sleep 40 ms late: that message is late, the others are not
        clock, idle = FakeClock(late), []
        started = clock.now()
        sent = [(clock.now(), t, data) for _, t, data in paced(
            messages, start, rate, lambda: False, idle.append, period, clock.now, clock.sleep)]
        assert [data for _, _, data in sent] == [data for _, _, data in messages]
        due = [started + (t - start) / rate for t in log_times]
        for (wall, _, _), d in zip(sent, due, strict=True):
            assert wall >= d  # never early
        on_time = [wall == d for (wall, _, _), d in zip(sent, due, strict=True)]
        assert on_time.count(False) == (1 if late else 0)  # only the overslept message is late
        # /clock between messages: the bag time reached, never past the next message, >= every period
        assert idle == sorted(idle) and idle[-1] <= log_times[-1]
        gaps = [b - a for a, b in zip(idle, idle[1:], strict=False)]
        assert max(gaps) <= period * rate + (max(late.values()) * rate if late else 0)


def test_the_clock_between_messages_stays_short_of_the_next_message():
    """The idle /clock never reaches the time of the message still waited for, however long
    the code takes between reading the clock and publishing: that message carries its own time."""
    log_times = [k * 10_000_000 for k in range(1, 40)]
    clock, events = FakeClock(per_read=3_000_000), []
    for _, t, _ in paced([("/t", t, b"") for t in log_times], 0, 1.0, lambda: False,
                         lambda bag_ns: events.append(("idle", bag_ns)), 4_000_000, clock.now, clock.sleep):
        events.append(("message", t))
    idle = [(i, t) for i, (kind, t) in enumerate(events) if kind == "idle"]
    assert len(idle) >= len(log_times)
    for i, t in idle:
        next_message = next(m for kind, m in events[i:] if kind == "message")
        assert t < next_message


def test_pacing_stops_waiting_when_stopped():
    clock = FakeClock()
    messages = [("/t", t, b"") for t in (0, 10_000_000_000)]
    calls = iter([False] * 3 + [True] * 100)
    sent = list(paced(messages, 0, 1.0, lambda: next(calls), None, 10_000_000, clock.now, clock.sleep))
    assert len(sent) == 1 and clock.sleeps == 3  # three 10 ms waits, then stopped: the 10 s message never goes


@pytest.mark.parametrize("type_name, stamped", [
    ("sensor_msgs/msg/JointState", True), ("rosgraph_msgs/msg/Clock", True), ("geometry_msgs/msg/WrenchStamped", True),
    ("std_msgs/msg/String", False), ("diagnostic_msgs/msg/DiagnosticStatus", False)])
def test_types_that_open_with_a_stamp(type_name, stamped):
    assert opens_with_stamp(type_name) is stamped


def write_numbered(writer: BagWriter, n: int) -> None:
    channel = writer.add_topic("/numbers", "std_msgs/msg/Float64", [])
    for i in range(n):
        writer.write(channel, 1_000_000_000 + i * MS, serialize_message(Float64(data=float(i))))


@pytest.mark.cli
def test_kill_leaves_closed_chunks_and_recover_rebuilds_the_bag(tmp_path):
    writer = BagWriter(tmp_path / "live", chunk_size=4096)
    file = tmp_path / "live" / "live_0.mcap"
    channel = writer.add_topic("/numbers", "std_msgs/msg/Float64", [])
    on_disk, size = 0, file.stat().st_size
    for i in range(1000):
        writer.write(channel, 1_000_000_000 + i * MS, serialize_message(Float64(data=float(i))))
        if file.stat().st_size != size:  # a chunk was closed and written
            on_disk, size = i + 1, file.stat().st_size
    assert 0 < on_disk < 1000, "several chunks closed, the last one still open"
    # what a SIGKILL leaves: the bytes written so far, plus a chunk record cut short
    (tmp_path / "killed").mkdir()
    shutil.copy(file, tmp_path / "killed" / "killed_0.mcap")
    with open(tmp_path / "killed" / "killed_0.mcap", "ab") as out:
        out.write(b"\x06" + struct.pack("<Q", 5000) + b"\x00" * 100)
    writer.close()
    assert run(BIN / "irb1200", "bag", "info", tmp_path / "killed").returncode != 0
    info = recover(tmp_path / "killed")
    assert info.message_count == on_disk
    assert readers_agree(tmp_path / "killed", ["/numbers"])["/numbers"] == list(range(on_disk))


def test_a_bag_written_by_a_child_process_is_the_bag_a_writer_writes(tmp_path):
    """bag.BagWriterProcess (the recorder's writer in a one-process graph): from the same calls,
    byte for byte the same files, also across its batches and an explicit flush."""
    written = {}
    for kind, writer_class in (("here", BagWriter), ("child", BagWriterProcess)):
        writer = writer_class(tmp_path / kind / "bag")
        numbers = writer.add_topic("/numbers", "std_msgs/msg/Float64", [])
        for i in range(3 * WRITE_BATCH + 7):
            writer.write(numbers, 1_000_000_000 + i * MS, serialize_message(Float64(data=float(i))), i, i)
            if i == 100:
                writer.maybe_flush()
        strings = writer.add_topic("/words", "std_msgs/msg/String", [])  # a topic that comes later
        writer.write(strings, 2_000_000_000, serialize_message(String(data="last")))
        assert writer.info().message_count == 3 * WRITE_BATCH + 8
        info = writer.close()
        assert info.message_count == 3 * WRITE_BATCH + 8
        written[kind] = [(tmp_path / kind / "bag" / name).read_bytes() for name in ("bag_0.mcap", "metadata.yaml")]
    assert written["child"] == written["here"]
    with pytest.raises(BagError, match="already exists"):
        BagWriterProcess(tmp_path / "child" / "bag")


@pytest.mark.cli
def test_a_bag_writer_process_closes_the_bag_when_its_parent_dies(tmp_path):
    """A SIGKILL of the process that records leaves its child a bag to close: what was sent is
    in it, readable without recovery."""
    script = (
        "import os, signal, struct, sys\n"
        "from irb1200_bag.writer import BagWriterProcess\n"
        "writer = BagWriterProcess(sys.argv[1])\n"
        "channel = writer.add_topic('/numbers', 'std_msgs/msg/Float64', [])\n"
        "for i in range(1000):\n"
        "    writer.write(channel, 1_000_000_000 + i * 1_000_000, b'\\x00\\x01\\x00\\x00' + struct.pack('<d', i))\n"
        "writer.maybe_flush()\n"
        "os.kill(os.getpid(), signal.SIGKILL)\n"
    )
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "bag")], timeout=60)
    assert proc.returncode == -signal.SIGKILL
    deadline = time.monotonic() + 30
    while not (tmp_path / "bag" / "metadata.yaml").exists() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert Bag(tmp_path / "bag").info.message_count == 1000
    assert readers_agree(tmp_path / "bag", ["/numbers"])["/numbers"] == list(range(1000))


def test_uncompressed_bags_read_back_and_unknown_compression_is_refused(tmp_path):
    writer = BagWriter(tmp_path / "plain", compression="none")
    write_numbered(writer, 20)
    writer.close()
    with open(tmp_path / "plain" / "plain_0.mcap", "rb") as stream:
        assert {c.compression for c in make_reader(stream).get_summary().chunk_indexes} == {""}
    assert readers_agree(tmp_path / "plain", ["/numbers"])["/numbers"] == list(range(20))
    with pytest.raises(BagError, match="lz4"):
        BagWriter(tmp_path / "other", compression="lz4")
    assert not (tmp_path / "other").exists()


@pytest.mark.parametrize("compression", ["zstd", "none"])
def test_each_topics_messages_read_at_once_are_the_ones_messages_yields(tmp_path, compression):
    """Bag.topic_messages: every chunk read once, each topic's messages in the order Bag.messages
    gives them: log-time order, ties in file order, across the chunks (small here: many) and
    across two channels of one topic whose log times interleave."""
    writer = BagWriter(tmp_path / "bag", compression=compression, chunk_size=4096)
    numbers = writer.add_topic("/numbers", "std_msgs/msg/Float64", [])
    words = writer.add_topic("/words", "std_msgs/msg/String", [])
    other = writer.add_topic("/numbers", "std_msgs/msg/Float64", [])  # a second publisher's channel
    for i in range(3000):
        writer.write(numbers, 1_000_000_000 + (i // 3) * MS, serialize_message(Float64(data=float(i))))
        if i % 7 == 0:
            writer.write(words, 1_000_000_000 + i * MS, serialize_message(String(data=f"w{i}")))
        if i % 11 == 0:  # a second channel of /numbers, half a millisecond apart from the first
            writer.write(other, 1_000_000_000 + (i // 3) * MS + MS // 2, serialize_message(Float64(data=-float(i))))
    writer.close()
    bag = Bag(tmp_path / "bag")
    with open(tmp_path / "bag" / "bag_0.mcap", "rb") as stream:
        assert len(make_reader(stream).get_summary().chunk_indexes) > 10
    read = bag.topic_messages(["/numbers", "/words", "/absent"])
    for topic in ("/numbers", "/words"):
        expected = [(log_time, data) for name, log_time, data in bag.messages([topic])]
        assert list(zip(read[topic].log_times, read[topic].data, strict=True)) == expected, topic
    assert len(read["/numbers"].data) == 3000 + 273 and read["/absent"].data == []


def test_recover_of_a_finished_bag_reproduces_its_metadata(tmp_path):
    writer = BagWriter(tmp_path / "bag")
    write_numbered(writer, 50)
    writer.close()
    original = yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text())
    (tmp_path / "bag" / "metadata.yaml").unlink()
    recover(tmp_path / "bag")
    assert yaml.safe_load((tmp_path / "bag" / "metadata.yaml").read_text()) == original


# ----------------------------------------------------------------------------------------
# recorder: a 1 kHz JointState stream and friends from a separate process


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 5 s recording of all topics (SIGINT at the end); String appears 1 s late."""
    bag = tmp_path_factory.mktemp("recorded") / "bag"
    counts = record(bag, ["--prefix", "/bag_test", "--duration", "5", "--string-after", "1"])
    return bag, counts


@pytest.mark.ros
def test_recorder_keeps_every_message_and_three_readers_agree(recorded):
    bag, counts = recorded
    assert counts["/bag_test/joint_states"] == 5000 and counts["/bag_test/string"] > 10
    indices = readers_agree(bag, list(counts))
    for topic, n in counts.items():
        assert indices[topic] == list(range(n)), f"{topic}: gaps or losses"
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert (meta["version"], meta["storage_identifier"], meta["ros_distro"]) == (9, "mcap", "jazzy")
    assert meta["relative_file_paths"] == ["bag_0.mcap"]
    assert meta["message_count"] == sum(t["message_count"] for t in meta["topics_with_message_count"])
    topics = {t["topic_metadata"]["name"]: t for t in meta["topics_with_message_count"]}
    for topic, n in counts.items():
        assert topics[topic]["message_count"] == n
        assert topics[topic]["topic_metadata"]["serialization_format"] == "cdr"
    assert topics["/bag_test/string"]["topic_metadata"]["offered_qos_profiles"][0]["durability"] == "transient_local"
    with open(bag / "bag_0.mcap", "rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        for channel in summary.channels.values():
            schema = summary.schemas[channel.schema_id]
            assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
            assert schema.data.decode() == message_definition(schema.name)
            assert channel.metadata["topic_type_hash"] == TYPESTORE.hash_rihs01(schema.name)
            assert parse_qos(channel.metadata["offered_qos_profiles"]) == \
                parse_qos(topics[channel.topic]["topic_metadata"]["offered_qos_profiles"])
        (rosbag2,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
        assert yaml.safe_load(rosbag2.metadata["serialized_metadata"]) == meta


@pytest.mark.ros
def test_bag_info_lists_duration_counts_and_types(recorded):
    bag, counts = recorded
    out = run(BIN / "irb1200", "bag", "info", bag)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    duration = float(next(line for line in lines if line.startswith("Duration:")).split()[1].rstrip("s"))
    assert duration == pytest.approx(Bag(bag).info.duration_ns / 1e9, abs=1e-9)
    assert duration >= 4.99  # 5000 JointStates 1 ms apart
    for topic, n in counts.items():
        (line,) = [line for line in lines if f"Topic: {topic} " in line]
        msg_type = TYPES[topic.rsplit("/", 1)[1]]
        assert f"Count: {n} " in line
        assert f"Type: {msg_type.__module__.split('.')[0]}/msg/{msg_type.__name__} " in line


@pytest.mark.ros
def test_sigterm_finalizes_a_filtered_sim_time_recording(tmp_path):
    wanted = ["/bag_test2/joint_states", "/bag_test2/wrench", "/clock"]
    counts = record(tmp_path / "bag", ["--prefix", "/bag_test2", "--duration", "2", "--clock", "1000",
                                       "--clock-subscribers", "2", "--float-every", "0", "--string-every", "0"],
                    {"topics": f"[{','.join(wanted)}]", "use_sim_time": "true"}, sig=signal.SIGTERM)
    info = Bag(tmp_path / "bag").info
    assert sorted(t.name for t in info.topics) == sorted(wanted)  # not /rosout, /parameter_events
    indices = readers_agree(tmp_path / "bag", wanted[:2])
    for topic in wanted[:2]:
        assert indices[topic] == list(range(counts[topic]))
    # log time is the sim clock at reception: the tick's /clock, published just before
    for log_time, _, msg in read_rosbags(tmp_path / "bag")["/bag_test2/joint_states"]:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert abs(log_time - stamp) <= 2 * MS
    assert 1000 * 10**9 <= info.start_ns <= info.end_ns < 1010 * 10**9


@pytest.mark.ros
def test_sigkill_then_recover_keeps_everything_up_to_the_last_chunk(tmp_path):
    bag = tmp_path / "bag"
    topics = ["/bag_test3/joint_states", "/bag_test3/wrench", "/bag_test3/float64"]
    recorder = start_node("bag_recorder", output=bag, topics=f"[{','.join(topics)}]")
    publisher = Publisher("--prefix", "/bag_test3", "--duration", "6", "--string-every", "0")
    publisher.wait_started()
    # kill it mid-recording, once the file has grown twice past its header: chunks (~0.75 s of
    # these streams each) are closed behind the one still open
    mcap_file = bag / f"{bag.name}_0.mcap"
    deadline = time.monotonic() + 30
    sizes = set()
    while len(sizes) < 3:
        assert time.monotonic() < deadline and publisher.proc.poll() is None, f"the bag grew only to {sizes}"
        if mcap_file.exists():
            sizes.add(mcap_file.stat().st_size)
        time.sleep(0.01)  # polling the file's size: the event is a write by another process
    recorder.kill()
    recorder.wait()
    publisher.proc.send_signal(signal.SIGINT)
    counts = publisher.counts()
    assert not (bag / "metadata.yaml").exists()
    complete = messages_in_complete_chunks(mcap_file)
    out = run(BIN / "irb1200", "bag", "info", bag)
    assert out.returncode != 0 and "recover" in out.stderr
    out = run(BIN / "irb1200", "bag", "recover", bag)
    assert out.returncode == 0, out.stderr
    indices = readers_agree(bag, topics)
    for topic in topics:
        n = len(indices[topic])
        assert indices[topic] == list(range(n)), f"{topic}: not a gap-free prefix"
        # exactly what the killed recorder had finished writing: every message of every
        # complete chunk on disk (read independently, below), nothing of the one cut short
        assert n == complete[topic] and n <= counts[topic], (topic, n, complete[topic], counts[topic])
        assert n > 0
    assert Bag(bag).info.message_count == sum(len(v) for v in indices.values())


def messages_in_complete_chunks(mcap_file: Path) -> dict[str, int]:
    """Per topic, the messages inside the complete chunks of a file a writer was killed in
    the middle of (mcap's own stream reader, up to the first record cut short)."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    topics: dict[int, str] = {}
    counts: dict[str, int] = {}
    with open(mcap_file, "rb") as stream:
        try:
            for record in StreamReader(stream).records:  # a chunk's records come once it is whole
                if isinstance(record, Channel):
                    topics[record.id] = record.topic
                elif isinstance(record, Message):
                    counts[topics[record.channel_id]] = counts.get(topics[record.channel_id], 0) + 1
        except (EndOfFile, ValueError, EOFError):
            pass
    return counts


# ----------------------------------------------------------------------------------------
# player


class Listener:
    """Raw subscriptions in this process (own context and domain): bytes and reception times."""

    def __init__(self, topics: list[str], types: dict[str, type]):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=DOMAIN, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bag_test_listener", context=self.context)
        self.received: dict[str, list[tuple[bytes, int]]] = {t: [] for t in topics}
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
        self.subs = {t: self.node.create_subscription(types[t], t, functools.partial(self._on, t), qos, raw=True)
                     for t in topics}
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _on(self, topic: str, data: bytes, info: dict) -> None:
        self.received[topic].append((data, info["received_timestamp"]))
        handle = self.subs[topic].handle  # take the backlog now: one executor wake per message is too slow
        with handle:
            while (taken := handle.take_message(self.subs[topic].msg_type, True)) is not None:
                self.received[topic].append((taken[0], taken[1]["received_timestamp"]))

    def _spin(self) -> None:
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.05)

    def wait_for(self, counts: dict[str, int], timeout: float = 10.0) -> None:
        """Until every topic has its count of messages (the time-out only bounds a hang)."""
        deadline = time.monotonic() + timeout
        while any(len(self.received[t]) < n for t, n in counts.items()):
            assert time.monotonic() < deadline, f"received {[len(self.received[t]) for t in counts]} of {counts}"
            time.sleep(0.01)  # the listener's own thread takes them

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.executor.shutdown(timeout_sec=0)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


def bag_messages(bag: Path, topic: str, start_ns: int = 0) -> list[tuple[int, bytes]]:
    return [(t, data) for name, t, data in Bag(bag).messages([topic], start_ns) if name == topic]


def play(bag: Path, listener: Listener, **params) -> str | None:
    """Run bag_player to its end; returns the durability it offered on /bag_test/string."""
    player = start_node("bag_player", bag=bag, wait_for_subscribers=1, **params)
    durability = None
    while player.poll() is None:  # what the player offers, asked while it runs
        infos = listener.node.get_publishers_info_by_topic("/bag_test/string")
        durability = durability or (infos and infos[0].qos_profile.durability.name)
        time.sleep(0.05)
    _, err = player.communicate()
    assert player.returncode == 0, err
    return durability


@pytest.mark.ros
def test_player_reproduces_bytes_order_and_timing_at_rate_2(recorded):
    bag, counts = recorded
    topics = list(counts)
    listener = Listener(topics, {t: TYPES[t.rsplit("/", 1)[1]] for t in topics})
    try:
        durability = play(bag, listener, rate=2.0, topics=f"[{','.join(topics)}]")
        listener.wait_for({topic: len(bag_messages(bag, topic)) for topic in topics})
    finally:
        listener.close()
    for topic in topics:
        assert [data for data, _ in listener.received[topic]] == [data for _, data in bag_messages(bag, topic)], topic
    assert durability == "TRANSIENT_LOCAL"
    recorded_span = (lambda m: m[-1][0] - m[0][0])(bag_messages(bag, "/bag_test/joint_states"))
    received = listener.received["/bag_test/joint_states"]
    played_span = received[-1][1] - received[0][1]
    # The pacing itself is exact and unit-tested (test_pacing_*); over DDS the span also carries the
    # first and last deliveries' latencies, unbounded on a busy machine. What the live graph must
    # show is the rate: half the recorded span, told apart from its neighbours (rate 1 gives the
    # whole span, no pacing ~0) by splitting the difference: within a quarter of the span.
    assert abs(played_span - recorded_span / 2.0) < recorded_span / 4.0


@pytest.mark.ros
def test_player_topic_filter_start_offset_and_clock(recorded):
    bag, _ = recorded
    info = Bag(bag).info
    topics = ["/bag_test/float64", "/bag_test/joint_states", "/clock"]
    listener = Listener(topics, {"/bag_test/float64": Float64, "/bag_test/joint_states": JointState, "/clock": Clock})
    start = info.start_ns + int(4.5e9)
    try:
        play(bag, listener, rate=2.0, topics="[/bag_test/float64]", start_offset=4.5, clock="true")
        listener.wait_for({"/bag_test/float64": len(bag_messages(bag, "/bag_test/float64", start))})
    finally:
        listener.close()
    expected = bag_messages(bag, "/bag_test/float64", start)
    assert expected and [d for d, _ in listener.received["/bag_test/float64"]] == [d for _, d in expected]
    assert listener.received["/bag_test/joint_states"] == []
    clock = [TYPESTORE.deserialize_cdr(d, "rosgraph_msgs/msg/Clock").clock for d, _ in listener.received["/clock"]]
    times = [c.sec * 1_000_000_000 + c.nanosec for c in clock]
    assert len(times) >= 10 and times == sorted(times)
    assert start <= times[0] and times[-1] <= info.end_ns
    assert {t for t, _ in expected} <= set(times)  # /clock reads each message's time as it goes out


# ----------------------------------------------------------------------------------------
# bad input


def corrupt_bags(tmp_path: Path, good: Path) -> dict[str, tuple[Path, Path]]:
    """name -> (bag directory, the file the error must name)."""
    missing = tmp_path / "no_such_bag"
    garbage_mcap = tmp_path / "garbage_mcap"
    garbage_mcap.mkdir()
    meta = yaml.safe_load((good / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"]["relative_file_paths"] = ["garbage_mcap_0.mcap"]
    meta["rosbag2_bagfile_information"]["files"][0]["path"] = "garbage_mcap_0.mcap"
    (garbage_mcap / "metadata.yaml").write_text(yaml.safe_dump(meta))
    (garbage_mcap / "garbage_mcap_0.mcap").write_bytes(os.urandom(4096))
    garbage_yaml = tmp_path / "garbage_yaml"
    shutil.copytree(good, garbage_yaml)
    (garbage_yaml / "metadata.yaml").write_text("rosbag2_bagfile_information: [\x00 not: yaml")
    return {"missing": (missing, missing), "garbage_mcap": (garbage_mcap, garbage_mcap / "garbage_mcap_0.mcap"),
            "garbage_yaml": (garbage_yaml, garbage_yaml / "metadata.yaml")}


def assert_one_line_error(result, names: Path, case: str = "") -> None:
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    assert result.returncode != 0, case
    assert "Traceback" not in result.stderr, (case, result.stderr)
    assert len(lines) == 1 and str(names) in lines[0], (case, result.stderr)


@pytest.mark.ros
@pytest.mark.parametrize("tool", ["player", "info"])
def test_missing_or_corrupt_bag_is_a_one_line_error(tool, tmp_path):
    good = tmp_path / "good"
    writer = BagWriter(good)
    write_numbered(writer, 10)
    writer.close()
    for name, (bag, names) in corrupt_bags(tmp_path, good).items():
        if tool == "player":
            result = run(BIN / "bag_player", "--ros-args", "-p", f"bag:={bag}")
        else:
            result = run(BIN / "irb1200", "bag", "info", bag)
        assert_one_line_error(result, names, name)


@pytest.mark.ros
def test_player_rejects_a_rate_that_is_not_positive(tmp_path):
    writer = BagWriter(tmp_path / "bag")
    write_numbered(writer, 3)
    writer.close()
    assert_one_line_error(run(BIN / "bag_player", "--ros-args", "-p", f"bag:={tmp_path / 'bag'}", "-p", "rate:=0.0"),
                          tmp_path / "bag")


@pytest.mark.ros
def test_recorder_refuses_an_existing_output_directory(tmp_path):
    (tmp_path / "bag").mkdir()
    (tmp_path / "bag" / "precious.txt").write_text("keep me")
    result = run(BIN / "bag_recorder", "--ros-args", "-p", f"output:={tmp_path / 'bag'}")
    assert_one_line_error(result, tmp_path / "bag")
    assert sorted(p.name for p in (tmp_path / "bag").iterdir()) == ["precious.txt"]


FLOAT64 = "std_msgs/msg/Float64"


def _offer(reliability: str, durability: str) -> dict:
    return {"reliability": reliability, "durability": durability}


def _float64(x: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)  # a std_msgs/Float64 in CDR


def _chunk_sizes(path) -> list[int]:
    """How many messages each chunk of a finalized MCAP file holds, in file order (the messages
    here are logged 1 ns apart: a chunk's first and last log time count them)."""
    from mcap.reader import SeekingReader

    with open(path, "rb") as stream:
        chunks = SeekingReader(stream).get_summary().chunk_indexes
    return [c.message_end_time - c.message_start_time + 1 for c in sorted(chunks, key=lambda c: c.chunk_start_offset)]


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_qos_asked_for_and_replayed_follow_rosbag2s_rules_with_no_or_mixed_offers():
    assert request_qos([]) == ("best_effort", "volatile")  # nobody offers yet: match anyone
    assert request_qos([_offer("reliable", "transient_local")] * 2) == ("reliable", "transient_local")
    mixed = [_offer("best_effort", "volatile"), _offer("reliable", "transient_local")]
    assert request_qos(mixed) == ("best_effort", "volatile")
    for offers in (mixed, mixed[::-1]):
        assert replay_qos(offers) == ("reliable", "volatile")  # rosbag2's default, neither offer
    assert replay_qos([_offer("best_effort", "transient_local")] * 3) == ("best_effort", "transient_local")


def test_a_chunk_closes_chunk_period_s_after_its_first_message(tmp_path):
    """Crash safety (docs/design.md §7): a chunk goes to the OS at most chunk_period_s after its
    first message, however often messages come (exactly at the period counts)."""
    clock = _Clock()
    writer = BagWriter(tmp_path / "b", compression="none", chunk_period_s=2.0, clock=clock)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(7):  # a message every 0.5 s, the flush check after each
        clock.now = 0.5 * k
        writer.write(channel, 1_000_000_000 + k, _float64(k))
        writer.maybe_flush()
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [5, 2]  # 0 to 2.0 s, then the rest at close


def test_a_chunk_closes_when_it_reaches_chunk_size_bytes(tmp_path):
    size = len(_float64(0.0)) + MESSAGE_RECORD_OVERHEAD
    writer = BagWriter(tmp_path / "b", compression="none", chunk_size=2 * size, clock=_Clock())
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(5):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [2, 2, 1]


def test_recover_adds_up_a_topics_messages_over_the_bags_files(tmp_path):
    path = tmp_path / "two"
    writer = BagWriter(path)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(3):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    second = McapFile(path / "two_1.mcap", COMPRESSIONS["zstd"], CHUNK_SIZE, 1.0, time.monotonic)
    topic = TopicInfo("/x", FLOAT64, [], type_hash(FLOAT64))
    channel = second.add_channel(topic, "ros2msg", message_definition(FLOAT64).encode(),
                                 {"offered_qos_profiles": "", "topic_type_hash": topic.type_description_hash})
    for k in range(4):
        second.write(channel, 2_000_000_000 + k, _float64(k))
    second.close(BagInfo(path, [second.info()], [topic]))
    info = recover(path)
    assert [(t.name, t.message_count) for t in info.topics] == [("/x", 7)]
    assert info.message_count == 7 and [f.message_count for f in info.files] == [3, 4]

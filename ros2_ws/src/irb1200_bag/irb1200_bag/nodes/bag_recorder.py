"""bag_recorder: every (or the listed) topic -> a rosbag2-compatible MCAP bag (docs/design.md §7).

Subscribes raw (CDR bytes, no deserialization) with each topic's publishers' reliability and
durability and keep-all history, so a reliable stream loses nothing. Topics appearing later
are picked up by periodic discovery. Off the lockstep chain, it never wakes per message: every
BATCH_PERIOD_S it takes everything queued. On sim time a message's log time is its own header
stamp where it has one (/clock's time for /clock), else the sim time /clock said when it
arrived. SIGINT/SIGTERM finalize the bag; after a SIGKILL, `irb1200 bag recover` rebuilds it
up to the last closed chunk.

In a graph sharing one process and one executor (`irb1200 mission --inprocess`), the 1 kHz
streams of the intra-process bus (irb1200_plumbing/intra.py) come as the CDR bytes their
publishers wrote, the bytes a DDS writer sends, without a DDS delivery per message: those
that open with their stamp, on sim time, wait in bus inboxes for the batch (their log time
is that stamp); /clock and the rest come one by one, in the order of arrival, since a
message without a stamp is logged at the sim time of the /clock before it. A
child process writes the bag (bag.BagWriterProcess), off the graph's core; should the graph's
process be killed, the child closes the bag with what it was sent.
"""

from __future__ import annotations

import datetime
import functools
import heapq
import sys
import time
from dataclasses import dataclass, field

import rclpy
from irb1200_plumbing.cdr import leading_stamp_ns
from irb1200_plumbing.common import init_ros, wall_timer
from irb1200_plumbing.environment import take_cpus
from irb1200_plumbing.intra import BusInbox, IntraProcess
from irb1200_plumbing.rclpy_internals import take_all
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.subscription import Subscription
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden

from irb1200_bag import BagError
from irb1200_bag.clocks import CLOCK_TOPIC, LogClock
from irb1200_bag.message_definitions import message_class, opens_with_stamp
from irb1200_bag.qos import qos_profile, request_qos
from irb1200_bag.writer import BagWriter, BagWriterProcess

DISCOVERY_PERIOD_S = 0.1  # rosbag2's topic polling interval
# An executor wake costs rclpy more than taking a message, so the loop wakes at
# this period and takes everything queued (keep-all readers hold it meanwhile).
BATCH_PERIOD_S = 0.01


@dataclass
class Recording:
    topic: str
    subscription: Subscription | None  # None: a bus reader
    channel_id: int | None  # None: /clock taken only to know the sim time
    stamped: bool  # the message opens with its stamp: that is its log time on sim time
    taken: list = field(default_factory=list)  # (recording, CDR bytes, message info)
    inbox: BusInbox | None = None  # a bus stream taken in batches


class BagRecorder(Node):
    def __init__(self, intra_process: IntraProcess | None = None, writer_cpus: set[int] | None = None,
                 **node_options):
        """intra_process: the bus of the graph whose executor this node shares; a timer then
        writes the batches of the bus inboxes and of what came to callbacks one message at a
        time, and a child process (bag.BagWriterProcess, on `writer_cpus`) does the writing."""
        super().__init__("bag_recorder", **node_options)
        self.bus = intra_process
        output = self.declare_parameter("output", "", ParameterDescriptor(read_only=True,
            description="bag directory to create (refused if it exists); empty: rosbag2_<date>-<time>")).value
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, ParameterDescriptor(read_only=True,
            description="topics to record; empty: every topic discovered, also those that appear later")).value
        compression = self.declare_parameter("compression", "zstd", ParameterDescriptor(read_only=True,
            description="MCAP chunk compression: zstd or none")).value
        self.wanted = {self.resolve_topic_name(t) for t in topics or []}
        path = output or datetime.datetime.now().strftime("rosbag2_%Y_%m_%d-%H_%M_%S")
        if self.bus is None:
            self.bag = BagWriter(path, compression)
        else:
            self.bag = BagWriterProcess(path, compression, writer_cpus)
        self.log_clock = LogClock(self.get_parameter("use_sim_time").value,
                                  lambda: self.get_clock().now().nanoseconds)
        self.recordings: dict[str, Recording] = {}
        self.arrived: list[tuple[Recording, bytes, int]] = []  # on a shared executor: (recording, CDR, received)
        self.unrecordable: set[str] = set()
        # wall-clock timers: sim time may stand still (lockstep start-up) while topics appear
        wall_timer(self, DISCOVERY_PERIOD_S, self.on_discovery_timer)
        if self.bus is not None:
            wall_timer(self, BATCH_PERIOD_S, self.write_taken)
        self.discover()
        self.get_logger().info(f"recording to {self.bag.path}")

    def discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self.recordings or topic in self.unrecordable:
                continue
            record = topic in self.wanted if self.wanted else not topic_or_service_is_hidden(topic)
            needed_for_time = topic == CLOCK_TOPIC and self.log_clock.sim_time
            if not (record or needed_for_time):
                continue
            offers = [qos_profile(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)]
            if not offers:
                continue  # no publisher yet, so nothing to match QoS to
            if len(types) != 1:
                self.unrecordable.add(topic)
                self.get_logger().warning(f"not recording {topic}: published with several types {types}")
                continue
            try:
                msg_type = message_class(types[0])
                stamped = opens_with_stamp(types[0])
                channel_id = self.bag.add_topic(topic, types[0], offers) if record else None
            except (BagError, ImportError, AttributeError, ValueError) as err:
                self.unrecordable.add(topic)
                self.get_logger().warning(f"not recording {topic} ({types[0]}): {err}")
                continue
            self.subscribe(topic, msg_type, offers, channel_id, stamped)

    def subscribe(self, topic: str, msg_type, offers: list[dict], channel_id: int | None, stamped: bool) -> None:
        reliability, durability = request_qos(offers)
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1,
                         reliability=ReliabilityPolicy[reliability.upper()],
                         durability=DurabilityPolicy[durability.upper()])
        if self.bus is None:
            subscription = self.create_subscription(msg_type, topic, functools.partial(self.on_message, topic), qos,
                                                    raw=True)
        elif self.bus.carries(topic) and stamped and topic != CLOCK_TOPIC and self.log_clock.sim_time:
            self.recordings[topic] = Recording(topic, None, channel_id, stamped,
                                               inbox=self.bus.create_inbox(self, msg_type, topic, qos))
            self.get_logger().info(f"subscribed to {topic} (the bus)")
            return
        elif self.bus.carries(topic):
            subscription = self.bus.create_subscription(self, msg_type, topic, functools.partial(self.on_event, topic),
                                                        qos)
        else:
            subscription = self.create_subscription(msg_type, topic, functools.partial(self.on_event, topic), qos,
                                                    raw=True)
        self.recordings[topic] = Recording(topic, subscription, channel_id, stamped)
        self.get_logger().info(f"subscribed to {topic} ({reliability}, {durability})")

    def on_message(self, topic: str, data: bytes, info: dict) -> None:
        """The executor of the recorder's own process takes a message now and then; it joins the
        next batch."""
        recording = self.recordings[topic]
        recording.taken.append((recording, data, info))

    def on_event(self, topic: str, data: bytes) -> None:
        """On a shared executor every message comes here (without its MessageInfo), in the
        order of arrival: the order to write them in."""
        self.arrived.append((self.recordings[topic], data, time.time_ns()))

    def write_taken(self) -> None:
        """Write everything received so far in reception order: on a shared executor what the
        callbacks were handed and the bus inboxes hold, else everything queued on every
        subscription, taken now."""
        for recording, data, received_ns in self.arrived:
            self.write(recording, data, received_ns)
        self.arrived.clear()
        for recording in self.recordings.values() if self.bus is not None else ():
            if recording.inbox is not None:
                # the graph's own publishers stamp them (tick 0's stamp is 0, not "none")
                channel = recording.channel_id
                for data in recording.inbox.take():
                    self.bag.write(channel, self.log_clock.at(channel, leading_stamp_ns(data)), data, 0, 0)
        for recording in self.recordings.values() if self.bus is None else ():
            recording.taken += [(recording, data, info) for data, info in take_all(recording.subscription)]
        batches = [r.taken for r in self.recordings.values() if r.taken]
        # merge, not sort: each topic keeps its own order even if the wall clock steps back
        for recording, data, info in heapq.merge(*batches, key=lambda m: m[2]["received_timestamp"]):
            self.write(recording, data, info["received_timestamp"], info.get("source_timestamp") or 0,
                       info.get("publication_sequence_number") or 0)
        for batch in batches:
            batch.clear()

    def write(self, recording: Recording, data: bytes, received_ns: int, publish_time: int = 0,
              sequence: int = 0) -> None:
        if recording.topic == CLOCK_TOPIC and self.log_clock.sim_time:
            self.log_clock.on_clock(data)
        if recording.channel_id is not None:
            log_time = self.log_clock.log_time(recording.channel_id, received_ns, data if recording.stamped else None)
            self.bag.write(recording.channel_id, log_time, data, publish_time, sequence)

    def on_discovery_timer(self) -> None:
        self.discover()
        self.bag.maybe_flush()

    def destroy_node(self) -> None:
        for recording in self.recordings.values():
            if recording.inbox is not None:
                recording.inbox.destroy()
        super().destroy_node()

    def close(self) -> None:
        self.write_taken()
        info = self.bag.close()
        self.get_logger().info(f"{self.bag.path}: {info.message_count} messages on {len(info.topics)} topics")


def main(args=None) -> int:
    stop = init_ros(args)  # rclpy's own handlers would stop the context mid-write
    try:
        recorder = BagRecorder()
    except (BagError, ParameterException, NameValidationException) as err:
        print(f"bag_recorder: error: {err}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    take_cpus()
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0)
            recorder.write_taken()
            time.sleep(BATCH_PERIOD_S)
    except ExternalShutdownException:
        pass
    finally:
        recorder.close()
        executor.shutdown(timeout_sec=0)
        recorder.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

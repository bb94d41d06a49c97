"""Intra-process delivery of the lockstep streams, for a graph whose nodes share one process
and one executor (`irb1200 mission --inprocess`), in the spirit of rclcpp's intra-process
communication, which rclpy lacks.

The streams (STREAMS) travel as CDR bytes (irb1200_plumbing/cdr.py) on both paths: through DDS
their readers take them raw, and on this bus a publisher's bytes go to the in-process readers
as they are, in publication order, dispatched from one timer on the shared executor. They are
also published through DDS whenever a reader outside the bus is matched (`ros2 topic echo`,
another process's recorder), so the topics look the same from outside. A publisher may hand
over a message's fields beside its bytes (what `cdr.read_joint_state` would decode from them),
and a reader that takes fields (`on_fields`) gets those instead of decoding the bytes again:
the lockstep chain's three hops a tick decode nothing in one process. Only topics whose one
publisher is in the process belong here: an external publisher on them would not be heard by
the bus readers. Bytes are immutable, so a reader may keep what it was handed. A node off
the lockstep chain reads a stream from a BusInbox instead (`create_inbox`): the publisher
appends each message to it and nothing is dispatched, as its DDS inbox (irb1200_plumbing/common.py Inbox)
does for it in a process of its own.

The nodes' sim-time clocks follow the bus's /clock too (`share_clock`): every rclpy node on
sim time has a TimeSource with a /clock reader of its own, and each /clock taken through DDS
and handed to each of them would cost the shared executor a delivery per node.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

from rclpy.event_handler import PublisherEventCallbacks
from rclpy.time_source import TimeSource  # the type share_clock returns
from rosgraph_msgs.msg import Clock

from irb1200_plumbing.cdr import leading_stamp_ns
from irb1200_plumbing.common import CLOCK, STREAMS, wall_timer
from irb1200_plumbing.rclpy_internals import attach_clock, drop_time_source_reader, feed_clock, shared_time_source

# deliveries per executor turn: the executor serves goals, services and timers between
DELIVERIES_PER_TURN = 200
WAKE_PERIOD_S = 1e-6


class IntraPublisher:
    """A node's publisher on a bus topic; `publish` as rclpy's. Whether a reader outside the
    bus is matched comes from the publisher's matched events (asking DDS at every publish
    would cost more than the rest of it): a reader that joins is served from the executor
    turn that handles its event, as it would miss what was published before discovery
    matched it."""

    def __init__(self, bus: IntraProcess, node, msg_type, topic: str, qos):
        self.bus = bus
        self.outside_readers = 0
        self.publisher = node.create_publisher(msg_type, topic, qos,
                                               event_callbacks=PublisherEventCallbacks(matched=self.on_matched))
        self.readers = bus.readers.setdefault(topic, [])
        self.inboxes = bus.inboxes.setdefault(topic, [])

    def on_matched(self, info) -> None:
        self.outside_readers = info.current_count

    def publish(self, msg: bytes, fields: tuple | None = None) -> None:
        """msg: the CDR bytes; fields: the same message decoded, for the readers that take fields."""
        if not isinstance(msg, bytes):
            raise TypeError(f"the bus carries CDR bytes, not {type(msg).__name__}")
        if self.outside_readers:
            self.publisher.publish(msg)
        for messages in self.inboxes:
            messages.append(msg)
        if self.readers:
            queue = self.bus.queue
            for on_bytes, on_fields in self.readers:
                queue.append((on_bytes, msg) if on_fields is None or fields is None else (on_fields, fields))
            self.bus.wake()

    def get_subscription_count(self) -> int:
        """Readers outside the bus (asked of DDS now) and on it."""
        self.outside_readers = self.publisher.get_subscription_count()
        return self.outside_readers + len(self.readers) + len(self.inboxes)


class BusInbox:
    """A bus stream that a node off the lockstep chain takes in batches, as common.Inbox takes
    it from DDS: every publication is appended here, and `take` hands over all of them."""

    def __init__(self, bus: IntraProcess, topic: str):
        self.messages: list[bytes] = []
        self.boxes = bus.inboxes.setdefault(topic, [])
        self.boxes.append(self.messages)

    def take(self) -> list[bytes]:
        """Every message published since the last take, oldest first."""
        taken = self.messages[:]
        self.messages.clear()
        return taken

    def destroy(self) -> None:
        if self.messages in self.boxes:
            self.boxes.remove(self.messages)


class IntraProcess:
    def __init__(self):
        # per topic, its readers' callbacks: (on the bytes, on the fields or None)
        self.readers: dict[str, list[tuple[Callable, Callable | None]]] = {}
        self.inboxes: dict[str, list[list[bytes]]] = {}  # per topic, the message lists of its BusInboxes
        self.queue: deque[tuple[Callable, object]] = deque()
        self.timer = None
        self.woken = False

    def attach(self, node) -> None:
        """Dispatch from a timer of one node on the shared executor (call once). A timer, as
        rclpy's EventsExecutor takes no guard conditions: armed on a publish, it fires at
        the executor's next turn and is disarmed while the queue is being delivered."""
        self.timer = wall_timer(node, WAKE_PERIOD_S, self.dispatch)
        self.timer.cancel()

    def create_publisher(self, node, msg_type, topic: str, qos):
        if topic in STREAMS:
            return IntraPublisher(self, node, msg_type, topic, qos)
        return node.create_publisher(msg_type, topic, qos)

    def create_subscription(self, node, msg_type, topic: str, callback: Callable, qos,
                            on_fields: Callable | None = None):
        """callback: a stream message's bytes; on_fields: its decoded fields instead, whenever
        its publisher hands them over."""
        if topic not in STREAMS:
            return node.create_subscription(msg_type, topic, callback, qos)
        self.readers.setdefault(topic, []).append((callback, on_fields))
        return None

    def create_inbox(self, node, msg_type, topic: str, qos) -> BusInbox:
        """A BusInbox on a bus topic (the arguments as common.Inbox's)."""
        if topic not in STREAMS:
            raise ValueError(f"{topic} is not on the bus")
        return BusInbox(self, topic)

    def count_subscribers(self, node, topic: str) -> int:
        return node.count_subscribers(topic) + len(self.readers.get(topic, ())) + len(self.inboxes.get(topic, ()))

    @staticmethod
    def carries(topic: str) -> bool:
        return topic in STREAMS

    def share_clock(self, nodes) -> TimeSource:
        """One TimeSource, fed from the bus's /clock, drives the clocks of the `nodes` on sim
        time (rclpy's TimeSource.attach_clock), and their own time sources' /clock readers go
        (call before the first spin). use_sim_time keeps its meaning: set to false, a node's
        own time source makes its clock the system clock again; set back to true, it reads
        /clock itself (as well: the same times)."""
        shared = shared_time_source()
        for node in nodes:
            if not node.get_parameter("use_sim_time").value:
                continue
            drop_time_source_reader(node)
            attach_clock(shared, node.get_clock())
        msg = Clock()

        def on_clock(data: bytes) -> None:
            msg.clock.sec, msg.clock.nanosec = divmod(leading_stamp_ns(data), 1_000_000_000)
            feed_clock(shared, msg)

        self.readers.setdefault(CLOCK, []).append((on_clock, None))
        return shared

    def wake(self) -> None:
        if not self.woken:
            if self.timer is None:
                raise RuntimeError("IntraProcess.attach(node) was not called")
            self.woken = True
            self.timer.reset()

    def dispatch(self) -> None:
        """Deliver in order, including what the readers publish meanwhile, up to a turn's worth."""
        self.timer.cancel()
        self.woken = False
        queue = self.queue
        try:
            for _ in range(DELIVERIES_PER_TURN):
                if not queue:
                    break
                reader, msg = queue.popleft()
                reader(msg)
        finally:
            if queue:
                self.wake()

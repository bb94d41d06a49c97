"""Intra-process delivery of the lockstep streams, for a graph whose nodes share one process
and one executor (`irb1200 mission --inprocess`), in the spirit of rclcpp's intra-process
communication, which rclpy lacks.

The streams (STREAMS) travel as CDR bytes (irb1200_control/cdr.py) on both paths: through DDS
their readers take them raw, and on this bus a publisher's bytes go to the in-process readers
as they are, in publication order, dispatched from one timer on the shared executor. They are
also published through DDS whenever a reader outside the bus is matched (`ros2 topic echo`,
another process's recorder), so the topics look the same from outside. Only topics whose one
publisher is in the process belong here: an external publisher on them would not be heard by
the bus readers. Bytes are immutable, so a reader may keep what it was handed.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable

from irb1200_control.nodes.common import CLOCK, ENCODER_STATES, FT_WRENCH, JOINT_COMMANDS, JOINT_STATES, wall_timer

STREAMS = frozenset({CLOCK, JOINT_STATES, ENCODER_STATES, JOINT_COMMANDS, FT_WRENCH})
# deliveries per executor turn: the executor serves goals, services and timers between
DELIVERIES_PER_TURN = 200
WAKE_PERIOD_S = 1e-6
OUTSIDE_READERS_PERIOD_S = 0.05


class DDS:
    """The plain rclpy path, with the bus's interface: what a node uses when it has no bus."""

    @staticmethod
    def create_publisher(node, msg_type, topic: str, qos):
        return node.create_publisher(msg_type, topic, qos)

    @staticmethod
    def create_subscription(node, msg_type, topic: str, callback: Callable, qos):
        """On a stream the callback gets each message's CDR bytes."""
        return node.create_subscription(msg_type, topic, callback, qos, raw=topic in STREAMS)

    @staticmethod
    def count_subscribers(node, topic: str) -> int:
        return node.count_subscribers(topic)

    @staticmethod
    def carries(topic: str) -> bool:
        return False


class IntraPublisher:
    """A node's publisher on a bus topic; `publish` as rclpy's. Whether a reader outside the
    bus is matched is asked of DDS every OUTSIDE_READERS_PERIOD_S (asking costs more than the
    rest of a publish): a reader that joins later misses at most that much, as it would miss
    what was published before discovery matched it."""

    def __init__(self, bus: IntraProcess, publisher, topic: str):
        self.bus = bus
        self.publisher = publisher
        self.readers = bus.readers.setdefault(topic, [])
        self.outside_readers = 0
        self.asked = -math.inf

    def publish(self, msg: bytes) -> None:
        if not isinstance(msg, bytes):
            raise TypeError(f"the bus carries CDR bytes, not {type(msg).__name__}")
        if time.monotonic() - self.asked >= OUTSIDE_READERS_PERIOD_S:
            self.ask_outside_readers()
        if self.outside_readers:
            self.publisher.publish(msg)
        if self.readers:
            self.bus.queue.extend((reader, msg) for reader in self.readers)
            self.bus.wake()

    def ask_outside_readers(self) -> int:
        self.outside_readers, self.asked = self.publisher.get_subscription_count(), time.monotonic()
        return self.outside_readers

    def get_subscription_count(self) -> int:
        return self.ask_outside_readers() + len(self.readers)


class IntraProcess:
    def __init__(self):
        self.readers: dict[str, list[Callable]] = {}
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
        publisher = node.create_publisher(msg_type, topic, qos)
        return IntraPublisher(self, publisher, topic) if topic in STREAMS else publisher

    def create_subscription(self, node, msg_type, topic: str, callback: Callable, qos):
        if topic not in STREAMS:
            return node.create_subscription(msg_type, topic, callback, qos)
        self.readers.setdefault(topic, []).append(callback)
        return None

    def count_subscribers(self, node, topic: str) -> int:
        return node.count_subscribers(topic) + len(self.readers.get(topic, ()))

    @staticmethod
    def carries(topic: str) -> bool:
        return topic in STREAMS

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

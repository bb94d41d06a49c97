"""bag_player: a bag's messages -> their original topics, types, QoS and timing (docs/design.md §7).

Publishes the recorded CDR bytes unchanged, paced by the messages' log times (scaled by
`rate`), optionally from `start_offset` seconds in, in a `loop`, and with `/clock` following
the bag's time. Exits when the bag is played (and every reliable message acknowledged).
"""

from __future__ import annotations

import sys
import threading
import time

import rclpy
from builtin_interfaces.msg import Time
from irb1200_plumbing.common import init_ros
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.exceptions import NameValidationException, ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from irb1200_bag import BagError
from irb1200_bag.clocks import CLOCK_TOPIC, paced
from irb1200_bag.message_definitions import message_class
from irb1200_bag.qos import replay_qos
from irb1200_bag.reader import Bag

CLOCK_PERIOD_NS = 10_000_000  # /clock keeps ticking at least this often (wall time) between messages
ACK_TIMEOUT = Duration(seconds=5)


def replay_profile(offered: list[dict]) -> QoSProfile:
    reliability, durability = replay_qos(offered)
    # keep-all so a slow reliable subscriber slows the replay instead of losing messages;
    # a latched topic keeps only what a late joiner should get
    history = HistoryPolicy.KEEP_LAST if durability == "transient_local" else HistoryPolicy.KEEP_ALL
    return QoSProfile(history=history, depth=10, reliability=ReliabilityPolicy[reliability.upper()],
                      durability=DurabilityPolicy[durability.upper()])


def clock_message(ns: int) -> Clock:
    sec, nanosec = divmod(ns, 1_000_000_000)
    return Clock(clock=Time(sec=sec, nanosec=nanosec))


class BagPlayer(Node):
    def __init__(self, **node_options):
        super().__init__("bag_player", **node_options)
        path = self.declare_parameter("bag", "", ParameterDescriptor(read_only=True,
            description="bag directory to play")).value
        self.rate = self.declare_parameter("rate", 1.0, ParameterDescriptor(read_only=True,
            description="playback speed factor (> 0): 2.0 plays twice as fast")).value
        self.loop = self.declare_parameter("loop", False, ParameterDescriptor(read_only=True,
            description="start over when the bag ends")).value
        topics = self.declare_parameter("topics", Parameter.Type.STRING_ARRAY, ParameterDescriptor(read_only=True,
            description="topics to play; empty: all")).value
        start_offset = self.declare_parameter("start_offset", 0.0, ParameterDescriptor(read_only=True,
            description="seconds into the bag to start playing from")).value
        publish_clock = self.declare_parameter("clock", False, ParameterDescriptor(read_only=True,
            description="publish /clock from the bag's time (the recorded /clock is then not replayed)")).value
        self.wait_for_subscribers = self.declare_parameter("wait_for_subscribers", 0, ParameterDescriptor(
            read_only=True,
            description="before playing, wait until every played topic has this many subscribers")).value
        if not path:
            raise BagError("no bag given (-p bag:=DIR)")
        if self.rate <= 0:
            raise BagError(f"{path}: rate must be > 0, got {self.rate}")
        self.bag = Bag(path)
        self.start_ns = self.bag.info.start_ns + round(start_offset * 1e9)
        wanted = {self.resolve_topic_name(t) for t in topics or []}
        for missing in sorted(wanted - {t.name for t in self.bag.info.topics}):
            self.get_logger().warning(f"{missing} is not in {self.bag.path}")
        self.pubs = {}
        for topic in self.bag.info.topics:
            if (wanted and topic.name not in wanted) or (publish_clock and topic.name == CLOCK_TOPIC):
                continue
            try:
                msg_type = message_class(topic.type)
            except (ImportError, AttributeError, ValueError):
                raise BagError(f"{self.bag.path}: message type {topic.type} of {topic.name} is not installed") from None
            self.pubs[topic.name] = self.create_publisher(msg_type, topic.name,
                                                          replay_profile(topic.offered_qos_profiles))
        # /clock is played like the bag's topics: a slow reliable reader slows it, loses none
        clock_qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.clock_pub = self.create_publisher(Clock, CLOCK_TOPIC, clock_qos) if publish_clock else None
        self.clock_ns = -1  # last bag time published on /clock, and when (wall)
        self.clock_wall_ns = 0

    def play(self, stop: threading.Event) -> None:
        while not stop.is_set() and any(p.get_subscription_count() < self.wait_for_subscribers
                                        for p in self.pubs.values()):
            time.sleep(0.01)
        self.get_logger().info(f"playing {self.bag.path} at rate {self.rate}")
        while not stop.is_set():
            self.play_once(stop)
            if not self.loop:
                break
        # a reliable writer that goes away at once can take its last samples with it
        for publisher in [*self.pubs.values(), *([self.clock_pub] if self.clock_pub else [])]:
            publisher.wait_for_all_acked(ACK_TIMEOUT)

    def play_once(self, stop: threading.Event) -> None:
        self.clock_ns = -1  # a loop starts the bag's time over
        idle = self.clock_between_messages if self.clock_pub else None
        for topic, log_time, data in paced(self.bag.messages(self.pubs, self.start_ns), self.start_ns, self.rate,
                                           stop.is_set, idle, CLOCK_PERIOD_NS):
            if self.clock_pub:
                self.publish_clock(log_time)
            self.pubs[topic].publish(data)

    def clock_between_messages(self, bag_ns: int) -> None:
        if time.monotonic_ns() - self.clock_wall_ns >= CLOCK_PERIOD_NS:
            self.publish_clock(bag_ns)

    def publish_clock(self, bag_ns: int) -> None:
        """/clock never runs backwards within a pass: one message per new bag time."""
        if bag_ns > self.clock_ns:
            self.clock_pub.publish(clock_message(bag_ns))
            self.clock_ns = bag_ns
            self.clock_wall_ns = time.monotonic_ns()


def main(args=None) -> int:
    stop = init_ros(args)
    player = None
    try:
        player = BagPlayer()
        player.play(stop)
    except (BagError, ParameterException, NameValidationException) as err:
        print(f"bag_player: error: {err}", file=sys.stderr)
        return 1
    finally:
        if player is not None:
            player.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The bag recorder's test and bench publisher: a separate process streaming counted messages.

Every message carries its index k on its topic (JointState position[0] and header stamp,
WrenchStamped force.x, Float64 data, String data), so a reader can check for gaps. Waits
until every publisher has --subscribers matched readers before it starts, prints `START` when
it does, and on exit (end of --duration, or SIGINT/SIGTERM) a JSON line with the counts.
"""

from __future__ import annotations

import argparse
import json
import signal
import threading
import time

import rclpy
from geometry_msgs.msg import WrenchStamped
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String

STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, depth=1, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
JOINTS = [f"joint_{i}" for i in range(1, 7)]


def arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--prefix", default="/bag_test", help="namespace of the topics")
    parser.add_argument("--duration", type=float, default=5.0, help="seconds of streaming")
    parser.add_argument("--rate", type=float, default=1000.0, help="JointState rate (Hz); the tick of all topics")
    parser.add_argument("--joint-state-topics", type=int, default=1, help="JointState topics (a mission has 3)")
    parser.add_argument("--wrench-every", type=int, default=1, help="WrenchStamped every N ticks (0: none)")
    parser.add_argument("--float-every", type=int, default=20, help="Float64 every N ticks (0: none)")
    parser.add_argument("--string-every", type=int, default=100, help="String (latched) every N ticks (0: none)")
    parser.add_argument("--string-after", type=float, default=0.0, help="create the String publisher this late (s)")
    parser.add_argument("--clock", type=float, default=None, help="also publish /clock, starting at this sim time")
    parser.add_argument("--subscribers", type=int, default=1, help="matched readers to wait for per topic")
    parser.add_argument("--clock-subscribers", type=int, default=1,
                        help="matched /clock readers to wait for (a sim-time recorder has two: time source, recording)")
    return parser.parse_args()


class CountingPublisher:
    def __init__(self, node, msg_type, topic, qos, fill):
        self.publisher = node.create_publisher(msg_type, topic, qos)
        self.msg = msg_type()
        self.fill = fill  # (msg, k, stamp_ns) -> None
        self.count = 0

    def publish(self, stamp_ns: int) -> None:
        self.fill(self.msg, self.count, stamp_ns)
        self.publisher.publish(self.msg)
        self.count += 1


def set_stamp(stamp, ns: int) -> None:
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def fill_joint_state(msg, k, ns):
    set_stamp(msg.header.stamp, ns)
    msg.name = JOINTS
    msg.position = [float(k), 0.1, 0.2, 0.3, 0.4, 0.5]
    msg.velocity = [0.01 * k] * 6
    msg.effort = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]


def fill_wrench(msg, k, ns):
    set_stamp(msg.header.stamp, ns)
    msg.header.frame_id = "tool0"
    msg.wrench.force.x = float(k)


def fill_float(msg, k, ns):
    msg.data = float(k)


def fill_string(msg, k, ns):
    msg.data = str(k)


def fill_clock(msg, k, ns):
    set_stamp(msg.clock, ns)


def main() -> None:
    args = arguments()
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    node = rclpy.create_node("bag_test_publisher")
    streams = {}  # tick divisor -> publishers
    clock = CountingPublisher(node, Clock, "/clock", STREAM_QOS, fill_clock) if args.clock is not None else None
    streams[1] = [CountingPublisher(node, JointState, f"{args.prefix}/joint_states{f'_{i}' if i else ''}", STREAM_QOS,
                                    fill_joint_state) for i in range(args.joint_state_topics)]
    if args.wrench_every:
        streams.setdefault(args.wrench_every, []).append(
            CountingPublisher(node, WrenchStamped, f"{args.prefix}/wrench", STREAM_QOS, fill_wrench))
    if args.float_every:
        streams.setdefault(args.float_every, []).append(
            CountingPublisher(node, Float64, f"{args.prefix}/float64", STREAM_QOS, fill_float))
    everyone = [p for group in streams.values() for p in group] + ([clock] if clock else [])
    readers = {p: args.clock_subscribers if p is clock else args.subscribers for p in everyone}
    while not stop.is_set() and any(p.publisher.get_subscription_count() < n for p, n in readers.items()):
        time.sleep(0.01)
    string = None
    print("START", flush=True)
    started = time.monotonic()
    ticks = round(args.duration * args.rate)
    base_ns = round((args.clock or 0.0) * 1e9)
    for k in range(ticks):
        if stop.is_set():
            break
        due = started + k / args.rate
        if (wait := due - time.monotonic()) > 0:
            time.sleep(wait)
        stamp_ns = base_ns + round(k * 1e9 / args.rate)
        if clock:
            clock.publish(stamp_ns)  # before the data of its tick, as the lockstep plant does
        for every, group in streams.items():
            if k % every == 0:
                for p in group:
                    p.publish(stamp_ns)
        if args.string_every and string is None and time.monotonic() - started >= args.string_after:
            string = CountingPublisher(node, String, f"{args.prefix}/string", LATCHED_QOS, fill_string)
        if string and k % args.string_every == 0 and string.publisher.get_subscription_count() >= args.subscribers:
            string.publish(stamp_ns)
    publish_seconds = time.monotonic() - started
    if not stop.is_set():
        for p in everyone + ([string] if string else []):
            p.publisher.wait_for_all_acked(Duration(seconds=10))
    counts = {p.publisher.topic_name: p.count for p in everyone + ([string] if string else [])}
    print(json.dumps({"counts": counts, "publish_seconds": publish_seconds}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()

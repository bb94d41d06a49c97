"""irb1200_control/cdr.py: stamps and F/T numbers read from CDR bytes, and the writers that
give the bytes a DDS writer sends (what the in-process recorder stores)."""

from __future__ import annotations

import math
import time

import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import WrenchStamped
from irb1200_control import cdr
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

NAN = float("nan")


def joint_states() -> list[JointState]:
    """The shapes the lockstep streams take: full state, encoder (positions only), commands with
    NaN for the other interfaces, a hold (all empty), odd frame_id lengths, non-ASCII names."""
    names = [f"joint_{i}" for i in range(1, 7)]
    return [
        JointState(name=names, position=[0.1] * 6, velocity=[-0.2] * 6, effort=[3.5] * 6),
        JointState(name=names, position=[0.0017453292519943296 * k for k in range(6)]),
        JointState(name=names, position=[1.0, NAN, 2.0, NAN, NAN, 3.0], velocity=[NAN] * 6,
                   effort=[NAN, 4.0] + [NAN] * 4),
        JointState(name=names),
        JointState(name=["a", "bc", "déf"], position=[1.0, 2.0, 3.0]),
        JointState(),
    ]


def stamped(msg, sec: int, nanosec: int, frame_id: str = ""):
    msg.header.stamp = Time(sec=sec, nanosec=nanosec)
    msg.header.frame_id = frame_id
    return msg


def same(a, b) -> bool:
    """Field by field, NaN equal to NaN."""
    if hasattr(a, "get_fields_and_field_types"):
        return all(same(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, float | int | str):
        return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
    return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))


@pytest.mark.parametrize("frame_id", ["", "tool0", "abc", "a_longer_frame"])
def test_writers_round_trip_through_rmw(frame_id):
    messages = [stamped(m, 12, 345_000_000, frame_id) for m in joint_states()]
    wrench = stamped(WrenchStamped(), 3, 7, frame_id)
    f, t = wrench.wrench.force, wrench.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = 1.5, -2.25, 3.0, 0.1, 0.2, -0.3
    for msg in messages:
        assert same(deserialize_message(cdr.joint_state(msg), JointState), msg)
    assert same(deserialize_message(cdr.wrench_stamped(wrench), WrenchStamped), wrench)
    clock = Clock(clock=Time(sec=5, nanosec=999_999_999))
    assert same(deserialize_message(cdr.clock(clock), Clock), clock)


def test_stamp_and_wrench_read_from_the_bytes():
    wrench = stamped(WrenchStamped(), 3, 7_000_000, "tool0")
    f, t = wrench.wrench.force, wrench.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = 1.5, -2.25, 3.0, 0.1, 0.2, -0.3
    for data in (serialize_message(wrench), cdr.wrench_stamped(wrench)):
        assert cdr.leading_stamp_ns(data) == 3_007_000_000
        assert cdr.wrench_stamped_values(data) == [1.5, -2.25, 3.0, 0.1, 0.2, -0.3]
    assert cdr.leading_stamp_ns(serialize_message(Clock(clock=Time(sec=-1, nanosec=5)))) == -1_000_000_000 + 5


def test_the_same_message_gives_the_same_bytes():
    """rmw's serializer leaves alignment padding as it found it; the writers zero it."""
    for msg in joint_states():
        assert cdr.joint_state(msg) == cdr.joint_state(deserialize_message(cdr.joint_state(msg), JointState))


@pytest.mark.ros
def test_writers_give_the_bytes_a_dds_writer_sends(ros_context):
    import rclpy
    from irb1200_control.nodes.common import STATE_QOS
    from rclpy.executors import SingleThreadedExecutor

    context = ros_context
    node = rclpy.create_node("cdr_probe", context=context)
    cases = {"/cdr/joint_states": (JointState, cdr.joint_state, [stamped(m, 1, 2, "x") for m in joint_states()]),
             "/cdr/wrench": (WrenchStamped, cdr.wrench_stamped, [stamped(WrenchStamped(), 4, 5, "tool0")]),
             "/cdr/clock": (Clock, cdr.clock, [Clock(clock=Time(sec=6, nanosec=7))])}
    received: dict[str, list[bytes]] = {topic: [] for topic in cases}
    pubs = {}
    for topic, (msg_type, _, _) in cases.items():
        pubs[topic] = node.create_publisher(msg_type, topic, STATE_QOS)
        node.create_subscription(msg_type, topic, received[topic].append, STATE_QOS, raw=True)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    deadline = time.monotonic() + 30
    while any(p.get_subscription_count() < 1 for p in pubs.values()):
        assert time.monotonic() < deadline, "publishers never matched their readers"
        executor.spin_once(timeout_sec=0.05)
    for topic, (_, _, messages) in cases.items():
        for msg in messages:
            pubs[topic].publish(msg)
    while any(len(received[t]) < len(c[2]) for t, c in cases.items()):
        assert time.monotonic() < deadline, "messages never arrived"
        executor.spin_once(timeout_sec=0.05)
    for topic, (_, write, messages) in cases.items():
        assert received[topic] == [write(m) for m in messages], topic

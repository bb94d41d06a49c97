"""The rclpy API beyond its stable surface that the project uses (nodes/rclpy_internals.py),
each call tried on real rclpy objects: after an rclpy upgrade, the failing test names the
call that changed."""

from __future__ import annotations

import subprocess
import sys
import time

import pytest
from irb1200_plumbing import rclpy_internals as internals

pytestmark = pytest.mark.ros


def _wait(condition, what: str, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout  # bounds a hang only; the verdict is the condition
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.005)


def test_events_executor_is_rclpys_experimental_executor_and_runs_callbacks(ros_context):
    import rclpy

    node = rclpy.create_node("internals_executor", context=ros_context)
    executor = internals.events_executor(context=ros_context)
    fired = []
    node.create_timer(0.001, lambda: fired.append(1))
    executor.add_node(node)
    try:
        _wait(lambda: executor.spin_once(timeout_sec=0.01) or fired, "a timer callback on rclpy.experimental."
              "EventsExecutor.spin_once")
    finally:
        executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)
        node.destroy_node()


def test_take_all_takes_every_waiting_message_raw_and_in_order(ros_context):
    import rclpy
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Int32

    node = rclpy.create_node("internals_take", context=ros_context)
    sub = node.create_subscription(Int32, "/internals_take", lambda _: None, 100, raw=True)
    pub = node.create_publisher(Int32, "/internals_take", 100)
    _wait(lambda: pub.get_subscription_count() == 1, "the reader to match")
    for i in range(5):
        pub.publish(Int32(data=i))
    taken: list = []
    _wait(lambda: taken.extend(internals.take_all(sub)) or len(taken) >= 5,
          "Subscription.handle.take_message(msg_type, raw=True) to return five messages")
    assert [deserialize_message(data, Int32).data for data, _ in taken] == [0, 1, 2, 3, 4]
    assert all(isinstance(data, bytes) and "received_timestamp" in info for data, info in taken), (
        "take_message's (bytes, message info dict with received_timestamp)")
    assert internals.take_all(sub) == []
    node.destroy_node()


def test_parameter_overridden_sees_the_overrides_a_node_was_started_with(ros_context):
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    given = Node("internals_given", context=ros_context, parameter_overrides=[Parameter("use_sim_time", value=False)])
    plain = Node("internals_plain", context=ros_context)
    try:
        assert internals.parameter_overridden(given, "use_sim_time"), "Node._parameter_overrides holds the override"
        assert not internals.parameter_overridden(plain, "use_sim_time")
    finally:
        given.destroy_node()
        plain.destroy_node()


def test_a_shared_time_source_sets_the_clocks_it_is_given_from_clock_messages():
    from rclpy.clock import Clock, ClockType
    from rosgraph_msgs.msg import Clock as ClockMsg

    source = internals.shared_time_source()
    clock = Clock(clock_type=ClockType.ROS_TIME)
    internals.attach_clock(source, clock)
    msg = ClockMsg()
    msg.clock.sec, msg.clock.nanosec = 12, 345
    internals.feed_clock(source, msg)
    assert clock.ros_time_is_active, "TimeSource.attach_clock with ros_time_is_active set"
    assert clock.now().nanoseconds == 12_000_000_345, "TimeSource.clock_callback sets the attached clocks"


def test_the_time_sources_own_clock_reader_is_found_and_dropped(ros_context):
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    node = Node("internals_sim_time", context=ros_context, parameter_overrides=[Parameter("use_sim_time", value=True)])
    try:
        readers = [s for s in node.subscriptions if s.topic_name == internals.CLOCK_TOPIC]
        assert len(readers) == 1, "a sim-time node's TimeSource subscribes to rclpy.time_source.CLOCK_TOPIC"
        assert internals.drop_time_source_reader(node) == 1, "its callback is a bound method of the TimeSource"
        assert not [s for s in node.subscriptions if s.topic_name == internals.CLOCK_TOPIC]
    finally:
        node.destroy_node()


def test_type_support_loads_without_the_message_code_generator():
    """rosidl_generator_py's __init__ imports its code generator (rosidl_parser, lark); a
    process that has loaded the project's plumbing loads the messages' type support without it."""
    code = ("import sys, rclpy\n"
            "from irb1200_plumbing import rclpy_internals\n"
            "from sensor_msgs.msg import JointState\n"
            "rclpy.init()\n"
            "node = rclpy.create_node('internals_type_support')\n"
            "node.create_publisher(JointState, '/internals_type_support', 10).publish(JointState())\n"
            "print('lark' in sys.modules)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.split() == ["False"], out.stderr

"""The rclpy API the project uses beyond rclpy's documented, stable surface, all of it here.

rclpy may change any of these in a release without notice: an experimental executor, a
private attribute, a handle's method its executors call, the time source driven without a
node. Nothing else in the project touches them, so an rclpy upgrade that changes one breaks
this module alone, and tests/test_rclpy_internals.py names the call that changed.
"""

from __future__ import annotations

import importlib.util
import sys

from rclpy.experimental import EventsExecutor as _EventsExecutor
from rclpy.time_source import CLOCK_TOPIC, TimeSource


def type_support_without_generator() -> None:
    """rosidl_generator_py without its package __init__: every message loads its type
    support through the package's import_type_support, and the __init__ also imports the
    message code generator (rosidl_parser, lark), which only a build uses and which costs
    each node process much of its start-up CPU. The package is made from its spec, with
    import_type_support alone; a process that has imported it already keeps it."""
    if "rosidl_generator_py" in sys.modules or (spec := importlib.util.find_spec("rosidl_generator_py")) is None:
        return
    package = importlib.util.module_from_spec(spec)
    sys.modules["rosidl_generator_py"] = package
    from rosidl_generator_py.import_type_support_impl import import_type_support

    package.import_type_support = import_type_support


type_support_without_generator()  # before any node of this process loads a message's type support


def events_executor(context=None):
    """rclpy.experimental.EventsExecutor: it dispatches several times faster than the
    SingleThreadedExecutor; its spin() busy-loops and ignores SIGINT, so callers spin_once
    with a timeout in a loop of their own (common.spin_nodes)."""
    return _EventsExecutor(context=context)


def take_all(subscription) -> list[tuple[bytes, dict]]:
    """Every message waiting in a raw subscription's reader, oldest first, as (CDR bytes,
    message info). rclpy has no batch take; the subscription handle's take_message is what its
    executors call for one message."""
    taken = []
    handle = subscription.handle
    with handle:
        while (message := handle.take_message(subscription.msg_type, True)) is not None:
            taken.append(message)
    return taken


def parameter_overridden(node, name: str) -> bool:
    """Whether the node was started with a value for `name` (`-p name:=value`, or
    parameter_overrides): rclpy keeps them in the private Node._parameter_overrides."""
    return name in node._parameter_overrides


def shared_time_source() -> TimeSource:
    """A TimeSource of no node, on ROS time: `feed_clock` drives it, `attach_clock` gives it
    the clocks it sets. rclpy builds one per node, each with its own /clock reader."""
    source = TimeSource()
    source.ros_time_is_active = True  # with no node of its own it reads no topic
    return source


def attach_clock(source: TimeSource, clock) -> None:
    source.attach_clock(clock)


def feed_clock(source: TimeSource, msg) -> None:
    """Hand a rosgraph_msgs/Clock to the time source as its own /clock reader would."""
    source.clock_callback(msg)


def drop_time_source_reader(node) -> int:
    """Destroy the /clock subscription(s) the node's own TimeSource made (recognised by their
    callback, a bound method of a TimeSource); returns how many went."""
    dropped = 0
    for sub in list(node.subscriptions):
        if sub.topic_name == CLOCK_TOPIC and isinstance(getattr(sub.callback, "__self__", None), TimeSource):
            node.destroy_subscription(sub)
            dropped += 1
    return dropped

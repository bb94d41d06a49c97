"""What the nodes share: topic names, QoS profiles, sim-time stamps, the spin loop."""

from __future__ import annotations

import faulthandler
import signal
import sys
import threading
import time
from collections.abc import Callable

import rclpy
from builtin_interfaces.msg import Time
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from irb1200_plumbing.cdr import leading_stamp_ns
from irb1200_plumbing.environment import take_cpus, use_discovery_profile
from irb1200_plumbing.rclpy_internals import events_executor, parameter_overridden, take_all

# the topic names (topics.py), found here as well, with the rest the nodes share
from irb1200_plumbing.topics import CELL_MARKERS as CELL_MARKERS
from irb1200_plumbing.topics import CLOCK as CLOCK
from irb1200_plumbing.topics import ENCODER_STATES as ENCODER_STATES
from irb1200_plumbing.topics import FORCE_REFERENCE as FORCE_REFERENCE
from irb1200_plumbing.topics import FT_WRENCH as FT_WRENCH
from irb1200_plumbing.topics import GRIPPER_COMMAND as GRIPPER_COMMAND
from irb1200_plumbing.topics import JOINT_COMMANDS as JOINT_COMMANDS
from irb1200_plumbing.topics import JOINT_STATES as JOINT_STATES
from irb1200_plumbing.topics import PAYLOAD_ESTIMATE as PAYLOAD_ESTIMATE
from irb1200_plumbing.topics import PAYLOAD_INERTIA as PAYLOAD_INERTIA
from irb1200_plumbing.topics import PAYLOAD_MASS as PAYLOAD_MASS
from irb1200_plumbing.topics import PAYLOAD_STATUS as PAYLOAD_STATUS
from irb1200_plumbing.topics import PLANT_STATUS as PLANT_STATUS
from irb1200_plumbing.topics import REFERENCE as REFERENCE
from irb1200_plumbing.topics import ROBOT_DESCRIPTION as ROBOT_DESCRIPTION
from irb1200_plumbing.topics import TASK_GOAL as TASK_GOAL
from irb1200_plumbing.topics import TASK_STATUS as TASK_STATUS
from irb1200_plumbing.topics import TF as TF
from irb1200_plumbing.topics import TF_STATIC as TF_STATIC
from irb1200_plumbing.topics import TRAJECTORY as TRAJECTORY

# The 1 kHz streams, written and read as CDR bytes (irb1200_plumbing/cdr.py); in one process
# they travel on the intra-process bus (irb1200_plumbing/intra.py)
STREAMS = frozenset({CLOCK, JOINT_STATES, ENCODER_STATES, JOINT_COMMANDS, FT_WRENCH})

# Lockstep state/command topics: reliable, and deep enough that a slow reader (a bag
# recorder) never makes the writer drop a sample.
STATE_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# Goals, statuses, references: reliable, ordered, no late-joiner replay.
EVENT_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
# The last value matters to whoever joins later (estimate, plant status).
LATCHED_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.TRANSIENT_LOCAL,
)
# tf2's: /tf reliable and volatile, /tf_static latched
TF_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=100, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
CLOCK_QOS = QoSProfile(
    history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


class StreamPublisher:
    """A stream's rclpy publisher with the bus's `publish(bytes, fields)`: DDS carries the
    bytes; the rest is the rclpy publisher's (topic_name, wait_for_all_acked, ...)."""

    def __init__(self, publisher):
        self.publisher = publisher

    def publish(self, msg: bytes, fields: tuple | None = None) -> None:
        self.publisher.publish(msg)

    def __getattr__(self, name: str):
        return getattr(self.publisher, name)


class DDS:
    """The plain rclpy path, with the bus's interface: what a node uses when it has no bus."""

    @staticmethod
    def create_publisher(node, msg_type, topic: str, qos):
        publisher = node.create_publisher(msg_type, topic, qos)
        return StreamPublisher(publisher) if topic in STREAMS else publisher

    @staticmethod
    def create_subscription(node, msg_type, topic: str, callback: Callable, qos, on_fields: Callable | None = None):
        """On a stream the callback gets each message's CDR bytes (on_fields is the bus's: DDS
        carries bytes alone)."""
        return node.create_subscription(msg_type, topic, callback, qos, raw=topic in STREAMS)

    @staticmethod
    def count_subscribers(node, topic: str) -> int:
        return node.count_subscribers(topic)

    @staticmethod
    def carries(topic: str) -> bool:
        return False


def tick_stamp(tick: int, dt_ns: int, out: Time | None = None) -> Time:
    """Sim time of a tick as builtin_interfaces/Time (exact integer nanoseconds)."""
    ns = tick * dt_ns
    out = out or Time()
    out.sec, out.nanosec = divmod(ns, 1_000_000_000)
    return out


def stamp_ns_tick(stamp_ns: int, dt_ns: int) -> int:
    """The tick a stamp in nanoseconds names (stamps are always on the tick grid)."""
    return round(stamp_ns / dt_ns)


def stamp_tick(stamp: Time, dt_ns: int) -> int:
    """The tick a builtin_interfaces/Time names."""
    return stamp_ns_tick(stamp.sec * 1_000_000_000 + stamp.nanosec, dt_ns)


def cdr_tick(data: bytes, dt_ns: int) -> int:
    """The tick a serialized message's opening stamp names (its bytes not decoded further)."""
    return stamp_ns_tick(leading_stamp_ns(data), dt_ns)


def wall_timer(node, period: float, callback):
    """A timer on the steady wall clock: sim time stands still while the plant waits for a node."""
    from rclpy.clock import Clock, ClockType

    return node.create_timer(period, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))


def default_to_sim_time(node) -> None:
    """Nodes run on sim time unless the user says otherwise (`-p use_sim_time:=false`)."""
    if not parameter_overridden(node, "use_sim_time"):
        node.set_parameters([Parameter("use_sim_time", Parameter.Type.BOOL, True)])


def spin_nodes(nodes, stop: threading.Event | None = None, timeout_sec: float = 0.1, drain: bool = False) -> None:
    """Spin until SIGINT/SIGTERM or `stop`.

    On rclpy's EventsExecutor (rclpy_internals.events_executor), spun once at a time with a
    timeout: its spin() ignores SIGINT. drain: once stopped, wait until every reader has what
    the nodes published, and handle what reached these nodes meanwhile (a graph in one process
    recording itself)."""
    executor = events_executor()
    for node in nodes:
        executor.add_node(node)
    stop = stop or threading.Event()
    try:
        while rclpy.ok() and not stop.is_set():
            executor.spin_once(timeout_sec=timeout_sec)
        if drain and rclpy.ok():
            deadline = time.monotonic() + DRAIN_TIMEOUT_S  # for all of them: a stuck reader only delays
            for node in nodes:
                for publisher in node.publishers:
                    publisher.wait_for_all_acked(Duration(seconds=max(deadline - time.monotonic(), 0.0)))
            run_queued(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        for node in nodes:
            executor.remove_node(node)
        executor.shutdown(timeout_sec=0.0)


DRAIN_TIMEOUT_S = 5.0


class Inbox:
    """A 1 kHz stream that a node off the lockstep chain reads in batches, as CDR bytes: its
    messages wait in the DDS reader until `take` hands over all of them at once (rclpy has no
    batch take: the subscription handle's take_message is what its executors call), and the
    node takes them every `period` wall seconds, or whenever it needs the latest. The reader
    sits on a hidden node of the same context that no executor spins, so no message wakes
    the process, and none is turned into a Python message unless the node asks
    (rclpy.serialization.deserialize_message): a batch take costs far less CPU a message than
    the executor's dispatch of each."""

    def __init__(self, node, msg_type, topic: str, qos):
        from rclpy.node import Node

        self.msg_type = msg_type
        self.reader = Node(f"_{node.get_name()}_inbox_{topic.strip('/').replace('/', '_')}",
                           namespace=node.get_namespace(), context=node.context, start_parameter_services=False)
        self.subscription = self.reader.create_subscription(msg_type, topic, lambda _: None, qos, raw=True)

    def take(self) -> list[bytes]:
        """Every message received since the last take, oldest first."""
        return [data for data, _ in take_all(self.subscription)]

    def destroy(self) -> None:
        self.reader.destroy_node()


def run_queued(executor) -> None:
    """Handle everything queued on the executor now: a marker queued behind it is done last."""
    marker = Future()
    executor.create_task(lambda: marker.set_result(None))
    executor.spin_until_future_complete(marker)


def init_ros(args=None) -> threading.Event:
    """rclpy.init without rclpy's signal handlers (they would stop the context mid-callback):
    SIGINT and SIGTERM set the returned event, and the node finishes cleanly."""
    use_discovery_profile()
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    # SIGUSR1 prints every thread's Python stack to stderr, even while the main thread is in
    # C++ (a node that does not stop: `kill -USR1 <pid>` says where it is)
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def run_node(node_class, args=None) -> int:
    """`main()` of a node executable: init, spin, clean shutdown on SIGINT or SIGTERM; a bad
    parameter is one line on stderr and exit code 1."""
    from rclpy.exceptions import ParameterException

    stop = init_ros(args)
    node = None
    try:
        try:
            node = node_class()
        except (ValueError, ParameterException) as err:
            print(f"{node_class.__name__}: error: {err}", file=sys.stderr)
            return 1
        take_cpus()
        spin_nodes([node], stop)
    finally:
        if node is not None:
            node.destroy_node()
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def typed_parameter_value(value, kind, where: str):
    """`value` as a parameter of rclpy type `kind` (a Parameter.Type or its number) takes it:
    an integer for a double is a double, a number must be finite; ValueError naming `where`
    and what is wrong otherwise."""
    import math

    T = Parameter.Type
    kind = T(kind)
    scalar = {T.BOOL: bool, T.INTEGER: int, T.DOUBLE: float, T.STRING: str}
    arrays = {T.BOOL_ARRAY: T.BOOL, T.INTEGER_ARRAY: T.INTEGER, T.DOUBLE_ARRAY: T.DOUBLE, T.STRING_ARRAY: T.STRING}
    want = kind.name.lower().replace("_array", "[]")
    if kind in arrays:
        if not isinstance(value, list | tuple) or not value:
            raise ValueError(f"{where} takes a non-empty list ({want}), got {value!r}")
        return [typed_parameter_value(v, arrays[kind], f"{where}[{i}]") for i, v in enumerate(value)]
    if kind not in scalar:
        raise ValueError(f"{where} cannot be set this way ({want})")
    if kind is T.DOUBLE and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if type(value) is not scalar[kind]:
        raise ValueError(f"{where} is a {want}, got {value!r}")
    if kind is T.DOUBLE and not math.isfinite(value):
        raise ValueError(f"{where} must be finite, got {value!r}")
    return value


def declare(node, name: str, default, description: str, dynamic: bool = False):
    """Declare a parameter with its description; return its value. One the node reads only at
    start is read-only: a set at run time is refused (rclpy says why) instead of changing
    nothing; `dynamic` ones the node applies when they are set."""
    from rcl_interfaces.msg import ParameterDescriptor

    descriptor = ParameterDescriptor(description=description, read_only=not dynamic)
    return node.declare_parameter(name, default, descriptor).value


def stream_inputs(node, intra_process, period: float, poll, streams) -> tuple | None:
    """The 1 kHz `streams` ((msg_type, topic, callback), STATE_QOS) of a node off the lockstep
    chain. With period > 0: inboxes, returned, that `poll` takes every `period` wall seconds
    (and the node destroys with itself): DDS's (Inbox) when the node runs alone, the bus's
    (BusInbox) when it shares a graph's process. Else message by message to each callback,
    and None."""
    if period > 0.0:
        wall_timer(node, period, poll)
        make = Inbox if intra_process is None else intra_process.create_inbox
        return tuple(make(node, msg_type, topic, STATE_QOS) for msg_type, topic, _ in streams)
    for msg_type, topic, callback in streams:
        (intra_process or DDS).create_subscription(node, msg_type, topic, callback, STATE_QOS)
    return None


def trajectory_arrays(data: bytes, joint_names: list[str], dt: float):
    """(start tick, (q, qd, qdd)) of a serialized JointTrajectory sampled one point per tick
    from time_from_start 0 (ValueError naming what is wrong); (its stamp's tick, None) for an
    empty one (a stop). The bytes are read by cdr.read_joint_trajectory; any other layout a
    writer may give (efforts, rmw's padding, big-endian) through rclpy's deserializer."""
    import numpy as np

    from irb1200_plumbing.cdr import CDRError, read_joint_trajectory

    try:
        stamp_ns, names, times, q, qd, qdd = read_joint_trajectory(data)
    except CDRError:
        from rclpy.serialization import deserialize_message
        from trajectory_msgs.msg import JointTrajectory

        msg = deserialize_message(data, JointTrajectory)
        stamp_ns = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        names = list(msg.joint_names)
        times = [pt.time_from_start.sec * 1_000_000_000 + pt.time_from_start.nanosec for pt in msg.points]
        q, qd, qdd = ([getattr(pt, field) for pt in msg.points] for field in ("positions", "velocities",
                                                                             "accelerations"))
    start = stamp_ns_tick(stamp_ns, round(dt * 1e9))
    if len(times) == 0:
        return start, None
    if names != joint_names:
        raise ValueError(f"joint names {names[:8]} are not {joint_names}")
    n = len(times)
    if not np.allclose(np.array(times) * 1e-9, np.arange(n) * dt, atol=1e-7):
        raise ValueError("points must be one per control tick from time_from_start = 0")
    try:
        q, qd, qdd = (np.array(values, dtype=float) for values in (q, qd, qdd))
    except ValueError as err:
        raise ValueError("every point needs positions, velocities and accelerations for all joints") from err
    if q.shape != (n, len(joint_names)) or qd.shape != q.shape or qdd.shape != q.shape:
        raise ValueError("every point needs positions, velocities and accelerations for all joints")
    return start, (q, qd, qdd)

"""The intra-process bus (irb1200_plumbing/intra.py): order, DDS for outside readers,
reader counts, and the executor still serving its other work during a long chain."""

from __future__ import annotations

import time

import pytest
import rclpy
from irb1200_plumbing.cdr import joint_state_head, leading_stamp_ns, write_joint_state
from irb1200_plumbing.common import JOINT_COMMANDS, JOINT_STATES, STATE_QOS, TASK_STATUS
from irb1200_plumbing.intra import DELIVERIES_PER_TURN, IntraProcess
from irb1200_plumbing.rclpy_internals import events_executor
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import JointState
from std_msgs.msg import String

pytestmark = pytest.mark.ros


@pytest.fixture
def graph(ros_context):
    context = ros_context
    executor = events_executor(context=context)
    bus = IntraProcess()
    nodes = []

    def node(name, **options):
        n = rclpy.create_node(name, context=context, **options)
        executor.add_node(n)
        nodes.append(n)
        return n

    bus.attach(node("bus_owner"))
    yield bus, node, executor
    for n in nodes:
        executor.remove_node(n)
        n.destroy_node()
    executor.shutdown(timeout_sec=0)


def spin_until(executor, done, timeout=10.0):
    end = time.monotonic() + timeout
    while not done() and time.monotonic() < end:
        executor.spin_once(timeout_sec=0.01)
    return done()


HEAD = joint_state_head(["joint_1"])


def state(tick: int) -> bytes:
    """A state as the bus carries it: its CDR bytes (the tick as the stamp, in ns)."""
    return write_joint_state(tick, HEAD, [0.001 * tick])


def tick_of(data: bytes) -> int:
    return leading_stamp_ns(data)


def test_a_ping_pong_chain_keeps_publication_order_and_lets_timers_run(graph):
    """Two nodes answering each other 3000 times: every message once, in order, to every
    reader; a wall timer on the same executor keeps firing while the chain runs."""
    bus, node, executor = graph
    a, b = node("a"), node("b")
    to_b = bus.create_publisher(a, JointState, JOINT_STATES, STATE_QOS)
    to_a = bus.create_publisher(b, JointState, JOINT_COMMANDS, STATE_QOS)
    seen_b, seen_a, watcher, timer_ticks = [], [], [], []
    n = 3000

    def on_b(data):
        seen_b.append(tick_of(data))
        to_a.publish(state(tick_of(data)))

    def on_a(data):
        seen_a.append(tick_of(data))
        if tick_of(data) + 1 < n:
            to_b.publish(state(tick_of(data) + 1))

    bus.create_subscription(b, JointState, JOINT_STATES, on_b, STATE_QOS)
    bus.create_subscription(a, JointState, JOINT_COMMANDS, on_a, STATE_QOS)
    bus.create_subscription(b, JointState, JOINT_STATES, lambda data: watcher.append(tick_of(data)), STATE_QOS)
    steady = Clock(clock_type=ClockType.STEADY_TIME)
    a.create_timer(0.001, lambda: timer_ticks.append(len(seen_a)), clock=steady)
    assert DELIVERIES_PER_TURN < 3 * n  # the chain takes many executor turns
    to_b.publish(state(0))
    assert spin_until(executor, lambda: len(seen_a) == n)
    assert seen_b == seen_a == watcher == list(range(n))
    during = [k for k in timer_ticks if 0 < k < n]
    assert len(during) >= 2, f"the timer fired at {timer_ticks[:10]} only"


def test_a_reader_outside_the_bus_gets_the_stream_through_dds(graph):
    bus, node, executor = graph
    plant, outside = node("plant"), node("outside")
    pub = bus.create_publisher(plant, JointState, JOINT_STATES, STATE_QOS)
    local, remote = [], []
    bus.create_subscription(plant, JointState, JOINT_STATES, lambda data: local.append(tick_of(data)), STATE_QOS)
    outside_msgs = []
    outside.create_subscription(JointState, JOINT_STATES, lambda m: (outside_msgs.append(m), remote.append(
        m.header.stamp.nanosec)), STATE_QOS)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 2)
    assert bus.count_subscribers(plant, JOINT_STATES) == 2
    for k in range(50):
        pub.publish(state(k))
    assert spin_until(executor, lambda: len(remote) == 50 and len(local) == 50)
    assert local == remote == list(range(50))
    assert remote[-1] == 49 and outside_msgs[-1].position.tolist() == [0.049]  # the bytes decode as the message


def test_a_reader_of_fields_gets_what_the_publisher_decoded_and_the_others_its_bytes(graph):
    """The lockstep chain's hops in one process: a reader that takes fields gets the
    publisher's own (what read_joint_state would decode from the bytes, which the other
    readers get), and the bytes when a publisher hands over none."""
    from irb1200_plumbing.cdr import read_joint_state

    bus, node, executor = graph
    plant, reader = node("plant"), node("reader")
    pub = bus.create_publisher(plant, JointState, JOINT_STATES, STATE_QOS)
    as_fields, as_bytes, of_both = [], [], []
    bus.create_subscription(reader, JointState, JOINT_STATES, as_bytes.append, STATE_QOS)
    bus.create_subscription(reader, JointState, JOINT_STATES, of_both.append, STATE_QOS, on_fields=as_fields.append)
    data = state(7)
    fields = read_joint_state(data, HEAD)
    pub.publish(data, fields)
    pub.publish(state(8))
    assert spin_until(executor, lambda: len(as_bytes) == 2 and len(as_fields) + len(of_both) == 2)
    assert as_bytes == [data, state(8)]
    assert as_fields == [fields] and as_fields[0][2] == (0.007,)
    assert of_both == [state(8)]


def test_the_bus_refuses_anything_but_bytes(graph):
    bus, node, _ = graph
    pub = bus.create_publisher(node("plant"), JointState, JOINT_STATES, STATE_QOS)
    with pytest.raises(TypeError, match="CDR bytes"):
        pub.publish(JointState())


def test_topics_outside_the_streams_stay_on_dds(graph):
    bus, node, executor = graph
    a, b = node("a"), node("b")
    pub = bus.create_publisher(a, String, TASK_STATUS, STATE_QOS)
    got = []
    sub = bus.create_subscription(b, String, TASK_STATUS, lambda m: got.append(m.data), STATE_QOS)
    assert sub is not None and not bus.carries(TASK_STATUS)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
    pub.publish(String(data="hello"))
    assert spin_until(executor, lambda: got == ["hello"])


def test_a_bus_without_an_executor_turn_refuses_to_queue():
    bus = IntraProcess()
    bus.readers[JOINT_STATES] = [(lambda m: None, None)]
    with pytest.raises(RuntimeError, match="attach"):
        bus.wake()


def test_a_bus_inbox_keeps_every_message_in_order_until_taken_and_wakes_nothing(graph):
    """Off the chain in one process, a node reads a stream from a BusInbox: each publication is
    appended to it, none is dispatched (the executor is not woken), the inbox counts as a
    reader (the plant's start gate waits for it) and leaves the topic when destroyed."""
    bus, node, executor = graph
    plant, owner = node("plant"), node("owner")
    pub = bus.create_publisher(plant, JointState, JOINT_STATES, STATE_QOS)
    inbox = bus.create_inbox(owner, JointState, JOINT_STATES, STATE_QOS)
    assert bus.count_subscribers(owner, JOINT_STATES) == 1 and pub.get_subscription_count() == 1
    for k in range(300):
        pub.publish(state(k))
    assert not bus.queue and not bus.woken
    assert [tick_of(data) for data in inbox.take()] == list(range(300))
    assert inbox.take() == []
    pub.publish(state(300))
    assert [tick_of(data) for data in inbox.take()] == [300]
    inbox.destroy()
    pub.publish(state(301))
    assert inbox.take() == [] and bus.count_subscribers(owner, JOINT_STATES) == 0
    with pytest.raises(ValueError, match="not on the bus"):
        bus.create_inbox(owner, String, TASK_STATUS, STATE_QOS)


def test_an_inbox_keeps_every_message_in_order_as_cdr_until_taken(graph):
    """Off the chain, a node reads a 1 kHz stream from an Inbox: nothing is dispatched per
    message (its hidden reader is spun by no executor), and a take hands over everything
    received since the last one, oldest first, as the bytes DDS carried (the stamp readable
    from them without decoding the rest)."""
    from irb1200_plumbing.common import Inbox
    from rclpy.serialization import deserialize_message

    _, node, executor = graph
    owner, writer = node("owner"), node("writer")
    inbox = Inbox(owner, JointState, JOINT_STATES, STATE_QOS)
    assert inbox.reader.get_name().startswith("_"), "a hidden node: `ros2 node list` leaves it out"
    pub = writer.create_publisher(JointState, JOINT_STATES, STATE_QOS)
    deadline = time.monotonic() + 10
    while pub.get_subscription_count() < 1:
        assert time.monotonic() < deadline, "the inbox's reader never matched"
        executor.spin_once(timeout_sec=0.01)
    msg = JointState(name=["joint_1"], position=[0.0])
    for tick in range(1, 301):
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(tick * 1_000_000, 1_000_000_000)
        msg.position = [0.001 * tick]
        pub.publish(msg)
    taken: list[bytes] = []
    while len(taken) < 300:
        assert time.monotonic() < deadline, f"{len(taken)} of 300 messages taken"
        executor.spin_once(timeout_sec=0.01)  # the executor runs; the inbox is not its business
        taken += inbox.take()
    assert [leading_stamp_ns(data) for data in taken] == [tick * 1_000_000 for tick in range(1, 301)]
    assert deserialize_message(taken[-1], JointState).position.tolist() == [0.3]
    assert inbox.take() == []
    inbox.destroy()


def test_the_nodes_clocks_follow_the_bus_clock_without_readers_of_their_own(graph):
    """share_clock: every sim-time node's clock reads the time of the last /clock published
    on the bus, none of them takes /clock through DDS, a node on wall time is left alone, and
    use_sim_time still switches a node between the two."""
    from irb1200_plumbing.cdr import write_clock
    from irb1200_plumbing.common import CLOCK, CLOCK_QOS
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock as ClockMsg

    bus, node, executor = graph
    sim = [node(f"sim_{i}", parameter_overrides=[Parameter("use_sim_time", value=True)]) for i in range(3)]
    wall = node("on_wall_time")
    year_2001_ns = 1_000_000_000 * 1_000_000_000

    def at(t_ns):
        return lambda: all(n.get_clock().now().nanoseconds == t_ns for n in sim)

    def readers():
        return [n for n in sim if any(s.topic_name == CLOCK for s in n.subscriptions)]

    assert readers() == sim  # rclpy's time sources read /clock themselves
    bus.share_clock(sim + [wall])
    assert readers() == []
    pub = bus.create_publisher(sim[0], ClockMsg, CLOCK, CLOCK_QOS)
    for t_ns in (1_000_000, 10_000_000, 2_500_000_000):
        pub.publish(write_clock(t_ns))
        assert spin_until(executor, at(t_ns))
    assert wall.get_clock().now().nanoseconds > year_2001_ns
    sim[1].set_parameters([Parameter("use_sim_time", value=False)])
    assert sim[1].get_clock().now().nanoseconds > year_2001_ns
    sim[1].set_parameters([Parameter("use_sim_time", value=True)])
    assert readers() == [sim[1]]  # its own time source reads /clock again
    pub.publish(write_clock(3_000_000_000))
    assert spin_until(executor, at(3_000_000_000))


def test_a_command_on_the_bus_is_stepped_as_it_came_and_a_bad_one_named_as_its_bytes_would_be(ros_context):
    """The controller hands the plant the Command its arrays encode: a good one integrates
    as its bytes would, a bad one (a NaN torque) is refused, the state untouched, with the
    reason the arrays' decoding gives, and the plant brakes."""
    import numpy as np
    from irb1200_control.nodes.plant_simulator import BRAKING, RUNNING, PlantSimulator
    from irb1200_control.plant import EFFORT, POSITION, Command
    from irb1200_plumbing.cdr import read_joint_state

    nan = float("nan")

    def fields_of(node, cmd):
        data = write_joint_state(node.plant.tick * node.dt_ns, node.state_head, *cmd.to_arrays())
        return data, (*read_joint_state(data, node.state_head), cmd)

    interface = np.array([EFFORT] * 3 + [POSITION] * 3)
    good = Command(interface, np.array([1.0, -2.0, 3.0, 0.001, 0.002, 0.003]))
    plants = [PlantSimulator(intra_process=IntraProcess(), context=ros_context) for _ in range(3)]
    try:
        for plant in plants:
            plant.phase = RUNNING
        by_fields, by_bytes, refused = plants
        by_fields.on_command_fields(fields_of(by_fields, good)[1])
        by_bytes.on_command(fields_of(by_bytes, good)[0])
        assert by_fields.plant.tick == by_bytes.plant.tick == 1
        assert by_fields.plant.q.tolist() == by_bytes.plant.q.tolist()
        assert by_fields.plant.tau.tolist() == by_bytes.plant.tau.tolist()
        before = (refused.plant.q.tolist(), refused.plant.tick)
        refused.on_command_fields(fields_of(refused, Command(interface, np.array([nan, -2.0, 3.0, 0.0, 0.0, 0.0])))[1])
        assert (refused.plant.q.tolist(), refused.plant.tick) == before
        assert refused.phase == BRAKING and refused.problem == "rejected command: joint 1 has no finite value"
    finally:
        for plant in plants:
            plant.destroy_node()

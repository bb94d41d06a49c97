"""irb1200_plumbing/cdr.py: the lockstep streams' (and /tf's) CDR bytes written and read without rclpy
messages: the bytes a DDS writer sends, readable by rmw, and rmw's bytes (and big-endian
ones) readable here."""

from __future__ import annotations

import math
import struct
import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import TransformStamped, WrenchStamped
from irb1200_control.plant import Command, CommandError
from irb1200_plumbing import cdr
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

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


def stamp_ns(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def written(msg: JointState) -> bytes:
    return cdr.write_joint_state(stamp_ns(msg), cdr.joint_state_head(msg.name, msg.header.frame_id),
                                 msg.position, msg.velocity, msg.effort)


def wrench_written(msg: WrenchStamped) -> bytes:
    f, t = msg.wrench.force, msg.wrench.torque
    return cdr.write_wrench_stamped(stamp_ns(msg), cdr.wrench_stamped_head(msg.header.frame_id),
                                    [f.x, f.y, f.z, t.x, t.y, t.z])


def same(a, b) -> bool:
    """Field by field, NaN equal to NaN."""
    if hasattr(a, "get_fields_and_field_types"):
        return all(same(getattr(a, f), getattr(b, f)) for f in a.get_fields_and_field_types())
    if isinstance(a, float | int | str):
        return a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))
    return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))


def a_wrench(frame_id: str) -> WrenchStamped:
    wrench = stamped(WrenchStamped(), 3, 7_000_000, frame_id)
    f, t = wrench.wrench.force, wrench.wrench.torque
    f.x, f.y, f.z, t.x, t.y, t.z = 1.5, -2.25, 3.0, 0.1, 0.2, -0.3
    return wrench


NAMES = [f"joint_{i}" for i in range(1, 7)]


def trajectory(count: int, frame_id: str = "", efforts: bool = False) -> JointTrajectory:
    """`count` points one tick (1 ms) apart, as the sequencer sends them (or with efforts)."""
    msg = stamped(JointTrajectory(joint_names=NAMES), 2, 5_000_000, frame_id)
    for k in range(count):
        point = JointTrajectoryPoint(positions=[0.1 * k + j for j in range(6)], velocities=[-0.5 * k] * 6,
                                     accelerations=[1e-3 * j - k for j in range(6)])
        point.effort = [1.0] * 6 if efforts else []
        point.time_from_start.sec, point.time_from_start.nanosec = divmod(k * 1_000_000, 1_000_000_000)
        msg.points.append(point)
    return msg


def trajectory_written(msg: JointTrajectory) -> bytes:
    arrays = [[getattr(pt, f).tolist() for pt in msg.points] or [[]] for f in ("positions", "velocities",
                                                                             "accelerations")]
    q, qd, qdd = (np.array(a, dtype=float).reshape(len(msg.points), len(msg.joint_names)) for a in arrays)
    return cdr.write_joint_trajectory(stamp_ns(msg), msg.joint_names, 1_000_000, q, qd, qdd, msg.header.frame_id)


def tf_message(stamp: tuple[int, int], frames: list[tuple[str, str]]) -> TFMessage:
    """Transforms between frames of odd name lengths (every padding case), one stamp."""
    msg = TFMessage()
    for k, (parent, child) in enumerate(frames):
        t = TransformStamped(child_frame_id=child)
        t.header.stamp, t.header.frame_id = Time(sec=stamp[0], nanosec=stamp[1]), parent
        v, r = t.transform.translation, t.transform.rotation
        v.x, v.y, v.z, r.x, r.y, r.z, r.w = 0.1 * k, -0.2, 0.3 + k, 0.0, 0.6, 0.0, 0.8
        msg.transforms.append(t)
    return msg


TF_FRAMES = [("base_link", "link_1"), ("a", "bc"), ("link_1", "link_2"), ("abc", "d"), ("", "tool0")]


def tf_written(msg: TFMessage) -> bytes:
    rows = [(t.header.frame_id, t.child_frame_id, (t.transform.translation.x, t.transform.translation.y,
                                                   t.transform.translation.z),
             (t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w))
            for t in msg.transforms]
    return cdr.write_tf_message(stamp_ns(msg.transforms[0]) if msg.transforms else 0, rows)


def test_tf_messages_round_trip_through_rmw():
    for frames in (TF_FRAMES, TF_FRAMES[:1], TF_FRAMES[1:3], []):
        msg = tf_message((12, 345), frames)
        assert same(deserialize_message(tf_written(msg), TFMessage), msg)
        assert tf_written(msg) == tf_written(deserialize_message(tf_written(msg), TFMessage))


# frame_id lengths that start the points 0 and 4 bytes past an 8-byte boundary
@pytest.mark.parametrize("frame_id", ["", "x", "base_link"])
@pytest.mark.parametrize("count", [0, 1, 2, 1001])
def test_trajectories_round_trip_through_rmw(frame_id, count):
    msg = trajectory(count, frame_id)
    data = trajectory_written(msg)
    assert same(deserialize_message(data, JointTrajectory), msg)
    stamp, names, times, q, qd, qdd = cdr.read_joint_trajectory(data)
    assert (stamp, names, list(times)) == (stamp_ns(msg), NAMES, [k * 1_000_000 for k in range(count)])
    for rows, field in ((q, "positions"), (qd, "velocities"), (qdd, "accelerations")):
        assert [list(r) for r in rows] == [getattr(pt, field).tolist() for pt in msg.points]


def test_trajectories_in_another_layout_are_refused_for_rclpy_to_read():
    """rmw's serializer aligns the empty efforts' data (8 more bytes a point); efforts, big-endian
    bytes and trailing bytes are not the sequencer's layout either: CDRError, never wrong values."""
    for data in (serialize_message(trajectory(3)), serialize_message(trajectory(2, efforts=True)),
                 trajectory_written(trajectory(3)) + bytes(8),
                 b"\x00\x00" + trajectory_written(trajectory(3))[2:], trajectory_written(trajectory(3))[:-5]):
        with pytest.raises(cdr.CDRError):
            cdr.read_joint_trajectory(data)


def test_a_trajectory_reaches_the_controller_the_same_whoever_wrote_it():
    """irb1200_plumbing/common.trajectory_arrays: the sequencer's bytes, rmw's and a message with efforts
    give the same reference; a stop (no points) its stamp's tick; bad ones a ValueError."""
    from irb1200_plumbing.common import trajectory_arrays

    msg = trajectory(50)
    expected = trajectory_arrays(trajectory_written(msg), NAMES, 1e-3)
    assert expected[0] == 2005 and expected[1][0].shape == (50, 6)
    for data in (serialize_message(msg), serialize_message(trajectory(50, efforts=True))):
        start, arrays = trajectory_arrays(data, NAMES, 1e-3)
        assert start == expected[0] and all(np.array_equal(a, b) for a, b in zip(arrays, expected[1], strict=True))
    assert trajectory_arrays(serialize_message(trajectory(0)), NAMES, 1e-3) == (2005, None)
    with pytest.raises(ValueError, match="joint names"):
        trajectory_arrays(trajectory_written(msg), NAMES[::-1], 1e-3)
    with pytest.raises(ValueError, match="one per control tick"):
        trajectory_arrays(trajectory_written(msg), NAMES, 2e-3)
    short = trajectory(3)
    short.points[1].velocities = [0.0] * 5
    with pytest.raises(ValueError, match="for all joints"):
        trajectory_arrays(serialize_message(short), NAMES, 1e-3)


def big_endian(msg: JointState) -> bytes:
    """The message as a big-endian CDR writer would send it."""
    out = bytearray(b"\x00\x00\x00\x00")

    def align(size):
        out.extend(bytes(-(len(out) - 4) % size))

    def string(text):
        align(4)
        data = text.encode()
        out.extend(struct.pack(">I", len(data) + 1) + data + b"\x00")

    out += struct.pack(">iI", msg.header.stamp.sec, msg.header.stamp.nanosec)
    string(msg.header.frame_id)
    align(4)
    out += struct.pack(">I", len(msg.name))
    for name in msg.name:
        string(name)
    for values in (msg.position, msg.velocity, msg.effort):
        align(4)
        out += struct.pack(">I", len(values))
        if len(values):
            align(8)
            out += struct.pack(f">{len(values)}d", *values)
    return bytes(out)


@pytest.mark.parametrize("frame_id", ["", "tool0", "abc", "a_longer_frame"])
def test_writers_round_trip_through_rmw(frame_id):
    for msg in (stamped(m, 12, 345_000_000, frame_id) for m in joint_states()):
        assert same(deserialize_message(written(msg), JointState), msg)
    wrench = a_wrench(frame_id)
    assert same(deserialize_message(wrench_written(wrench), WrenchStamped), wrench)
    clock = Clock(clock=Time(sec=5, nanosec=999_999_999))
    assert same(deserialize_message(cdr.write_clock(5_999_999_999), Clock), clock)


@pytest.mark.parametrize("frame_id", ["", "tool0", "abc"])
def test_joint_states_are_read_from_any_writers_bytes(frame_id):
    """rmw's serializer, the writer here and a big-endian writer: the same fields, and the head
    as the writer here writes it, with the expected head given or not (or a wrong one)."""
    other_head = cdr.joint_state_head(["x"], frame_id)
    for msg in (stamped(m, 7, 5_000_000, frame_id) for m in joint_states()):
        head = cdr.joint_state_head(msg.name, frame_id)
        for data in (serialize_message(msg), written(msg), big_endian(msg)):
            for hint in (None, b"", head, other_head):
                ns, got_head, position, velocity, effort = cdr.read_joint_state(data, hint)
                assert ns == 7_005_000_000 and got_head == head
                assert same(position, msg.position) and same(velocity, msg.velocity) and same(effort, msg.effort)
        assert cdr.head_names(head) == (frame_id, list(msg.name))


def test_a_reader_that_knows_one_layout_reads_every_other():
    """The reader keeps the layout a message of its length had last: messages of one length
    and head but other array lengths (a command with efforts, one without) are each read right."""
    import itertools

    names = ["a", "b", "c"]
    head = cdr.joint_state_head(names)
    messages = [stamped(JointState(name=names, position=[1.0] * p, velocity=[2.0] * v, effort=[3.0] * e), 4, k)
                for k, (p, v, e) in enumerate(itertools.product((0, 3), (0, 3), (0, 3)))]
    by_length: dict[int, list] = {}
    for msg in messages:
        by_length.setdefault(len(written(msg)), []).append(msg)
    assert max(len(group) for group in by_length.values()) > 1  # same length, other layouts
    for msg in [m for group in by_length.values() for m in group] * 2:
        ns, _, position, velocity, effort = cdr.read_joint_state(written(msg), head)
        assert ns == 4_000_000_000 + msg.header.stamp.nanosec
        assert (list(position), list(velocity), list(effort)) == (list(msg.position), list(msg.velocity),
                                                                 list(msg.effort))


def test_bytes_that_are_no_joint_state_are_refused_by_name():
    msg = stamped(joint_states()[0], 1, 2)
    data = written(msg)
    head = cdr.joint_state_head(msg.name)
    cdr.read_joint_state(data, head)  # its layout known
    for broken in (data[:40], data[:-8], data[:12] + b"\xff\xff\xff\x7f" + data[16:]):
        for hint in (None, head):
            with pytest.raises(cdr.CDRError, match="not a serialized sensor_msgs/JointState: "):
                cdr.read_joint_state(broken, hint)


def test_stamp_and_wrench_read_from_the_bytes():
    wrench = a_wrench("tool0")
    for data in (serialize_message(wrench), wrench_written(wrench)):
        assert cdr.leading_stamp_ns(data) == 3_007_000_000
        assert cdr.wrench_stamped_values(data) == [1.5, -2.25, 3.0, 0.1, 0.2, -0.3]
    assert cdr.leading_stamp_ns(serialize_message(Clock(clock=Time(sec=-1, nanosec=5)))) == -1_000_000_000 + 5


def test_the_same_message_gives_the_same_bytes():
    """rmw's serializer leaves alignment padding as it found it; the writers zero it."""
    for msg in joint_states():
        assert written(msg) == written(deserialize_message(written(msg), JointState))


def test_numpy_and_array_values_are_written_as_lists_are():
    import array

    head = cdr.joint_state_head(["a", "b", "c"])
    values = [0.5, -1.25, 3.0]
    expected = cdr.write_joint_state(42, head, values, values, values)
    for kind in (np.array, lambda v: array.array("d", v), tuple):
        assert cdr.write_joint_state(42, head, kind(values), kind(values), kind(values)) == expected


@pytest.mark.ros
def test_writers_give_the_bytes_a_dds_writer_sends(ros_context):
    import rclpy
    from irb1200_plumbing.common import STATE_QOS
    from rclpy.executors import SingleThreadedExecutor

    context = ros_context
    node = rclpy.create_node("cdr_probe", context=context)
    clock = Clock(clock=Time(sec=6, nanosec=7))
    cases = {"/cdr/joint_states": (JointState, written, [stamped(m, 1, 2, "x") for m in joint_states()]),
             "/cdr/wrench": (WrenchStamped, wrench_written, [a_wrench("tool0")]),
             "/cdr/clock": (Clock, lambda _: cdr.write_clock(6_000_000_007), [clock]),
             "/cdr/trajectory": (JointTrajectory, trajectory_written,
                                 [trajectory(n, f) for n in (0, 3) for f in ("", "x")]),
             "/cdr/tf": (TFMessage, tf_written, [tf_message((4, 5), TF_FRAMES), tf_message((4, 5), TF_FRAMES[1:3])])}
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
    executor.shutdown(timeout_sec=0)
    node.destroy_node()


def test_a_head_with_other_joints_is_told_from_one_with_another_frame_id():
    names = [f"joint_{i}" for i in range(1, 7)]
    expected = cdr.joint_state_head(names)
    assert cdr.other_names(expected, expected) is None
    assert cdr.other_names(cdr.joint_state_head(names, "base_link"), expected) is None
    assert cdr.other_names(cdr.joint_state_head(names[::-1]), expected) == names[::-1]
    assert cdr.other_names(cdr.joint_state_head(names[:5]), expected) == names[:5]


# -- a recorded stream read in bulk -------------------------------------------------------------
def a_stream(count: int) -> list[JointState]:
    """Full joint states, one a tick, of varied values (NaN among them)."""
    rng = np.random.default_rng(3)
    out = []
    for k in range(count):
        values = rng.normal(size=18)
        values[k % 18] = NAN if k % 5 == 0 else values[k % 18]
        out.append(stamped(JointState(name=NAMES, position=values[:6].tolist(), velocity=values[6:12].tolist(),
                                      effort=values[12:].tolist()), 10 + k // 1000, (k % 1000) * 1_000_000))
    return out


def test_a_stream_of_joint_states_read_in_bulk_is_read_as_each_message_is():
    """The bulk reader equals the per-message one on every message: those of the first one's
    layout (read as one numpy array) and those of another (rmw's bytes, a big-endian writer's,
    other joint names, another frame_id: read one by one), in their places."""
    msgs = a_stream(200)
    records = [written(m) for m in msgs]
    records[17] = serialize_message(msgs[17])
    records[50] = big_endian(msgs[50])
    msgs[90].name = ["a", "b", "c", "d", "e", "f"]
    records[90] = written(msgs[90])
    msgs[120].header.frame_id = "base_link"
    records[120] = written(msgs[120])
    stamps, position, velocity, effort = cdr.joint_state_arrays(records)
    assert position.shape == velocity.shape == effort.shape == (200, 6)
    for k, data in enumerate(records):
        ns, _, p, v, e = cdr.read_joint_state(data)
        assert stamps[k] == ns == stamp_ns(msgs[k])
        for got, want in ((position[k], p), (velocity[k], v), (effort[k], e)):
            assert np.array_equal(got, want, equal_nan=True), k


def test_a_stream_with_a_corrupted_message_is_refused_naming_its_place():
    msgs = a_stream(30)
    records = [written(m) for m in msgs]
    for broken in (records[7][:-8], records[7][:12] + b"\xff\xff\xff\x7f" + records[7][16:]):
        with pytest.raises(cdr.CDRError, match="message 7: not a serialized sensor_msgs/JointState"):
            cdr.joint_state_arrays(records[:7] + [broken] + records[8:])
    positions_only = written(stamped(JointState(name=NAMES, position=[1.0] * 6), 1, 0))
    with pytest.raises(cdr.CDRError, match=r"message 3: arrays of \(6, 0, 0\) values, the first's of \(6, 6, 6\)"):
        cdr.joint_state_arrays(records[:3] + [positions_only])
    assert [a.shape for a in cdr.joint_state_arrays([])] == [(0,), (0, 0), (0, 0), (0, 0)]


def test_a_stream_of_wrenches_read_in_bulk_is_read_as_each_message_is():
    wrenches = [a_wrench("tool0") for _ in range(60)]
    for k, w in enumerate(wrenches):
        w.header.stamp.nanosec = k * 1_000_000
        w.wrench.force.x, w.wrench.torque.z = 0.5 * k, -float(k) ** 2
    records = [wrench_written(w) for w in wrenches]
    records[5] = serialize_message(wrenches[5])
    wrenches[9].header.frame_id = "ft_sensor_link"
    records[9] = wrench_written(wrenches[9])
    stamps, values = cdr.wrench_stamped_arrays(records)
    for k, data in enumerate(records):
        assert stamps[k] == cdr.leading_stamp_ns(data) == stamp_ns(wrenches[k])
        assert values[k].tolist() == cdr.wrench_stamped_values(data)
    with pytest.raises(cdr.CDRError, match="message 4: "):
        cdr.wrench_stamped_arrays(records[:4] + [records[4][:30]])


def test_tf_messages_are_read_as_rmw_reads_them():
    for frames in (TF_FRAMES, TF_FRAMES[:1], []):
        msg = tf_message((12, 345), frames)
        for data in (serialize_message(msg), tf_written(msg)):
            got = cdr.read_tf_message(data)
            assert [(ns, parent, child) for ns, parent, child, _, _ in got] == [
                (12_000_000_345, t.header.frame_id, t.child_frame_id) for t in msg.transforms]
            for (_, _, _, xyz, quat), t in zip(got, msg.transforms, strict=True):
                v, r = t.transform.translation, t.transform.rotation
                assert xyz == (v.x, v.y, v.z) and quat == (r.x, r.y, r.z, r.w)
    with pytest.raises(cdr.CDRError, match="not a serialized tf2_msgs/TFMessage"):
        cdr.read_tf_message(tf_written(tf_message((1, 2), TF_FRAMES))[:-9])


def test_a_joint_state_of_a_known_length_whose_arrays_split_otherwise_is_read_as_written():
    """read_joint_state keeps the layout of the last JointState of each length: another of that
    length with other array lengths (a bad command: 4 velocities, 2 efforts for 6 joints) is
    read as it is, so that the plant sees what is wrong with it."""
    head = cdr.joint_state_head([f"joint_{i}" for i in range(1, 7)])

    def arrays_of(counts):
        return [[float(10 * k + i) for i in range(n)] for k, n in enumerate(counts)]

    splits = ((6, 3, 3), (6, 4, 2), (6, 2, 4))
    messages = {counts: cdr.write_joint_state(7, head, *arrays_of(counts)) for counts in splits}
    assert len({len(data) for data in messages.values()}) == 1
    for _ in range(2):
        for counts, data in messages.items():
            stamp, _, *arrays = cdr.read_joint_state(data, head)
            assert stamp == 7 and [list(a) for a in arrays] == arrays_of(counts)
            with pytest.raises(CommandError, match="values for 6 joints"):
                Command.from_arrays(6, *arrays)

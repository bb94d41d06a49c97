"""The lockstep streams as serialized (CDR) messages, written and read without rclpy: the
chain's nodes and the bus between them pass these bytes, never message objects (building and
converting a sensor_msgs/JointState costs a node more than its whole tick's other work).
No ROS here.

CDR: a 4-byte encapsulation header (its second byte's low bit: little-endian), then the
fields, each aligned to its size counted from the end of that header. The writers give the
bytes a Fast DDS writer sends for the same message (rmw's own serializer,
rclpy.serialization.serialize_message, differs: it aligns the data of an empty float64
sequence too, and leaves alignment padding as it found it in a fresh buffer); the readers
take either, in either byte order.

A JointState here is (stamp in ns, head, position, velocity, effort): the head is the bytes
between the stamp and the arrays (frame_id, then the names), the same for every message of a
publisher, so it is written once (`joint_state_head`) and compared, not decoded, on reading.

A recorded stream (a bag's JointStates or WrenchStampeds, tens of thousands of one layout)
is read in bulk (`joint_state_arrays`, `wrench_stamped_arrays`): the messages laid out as the
first one is, byte for byte outside the stamp and the values, as one numpy record array; any
other through the per-message reader.

A tf2_msgs/TFMessage (the state publisher's /tf, 50 Hz) is written: publishing its bytes costs
rclpy a fraction of publishing the message object (docs/performance.md); and read, for a
report (rclpy builds a message object per transform, and per field of it).

A segment's trajectory_msgs/JointTrajectory (one point a tick, thousands of them) is written
and read as a numpy record array: past the first point every point starts 4 bytes past an
8-byte boundary, so all have one layout. rclpy's message objects cost tens of microseconds a
point to build and as much again to serialize or to convert back, while the plant waits at
the segment's start for it (docs/performance.md).
"""

from __future__ import annotations

import functools
import struct

import numpy as np

LITTLE = b"\x00\x01\x00\x00"  # CDR, little-endian, no options
HEAD_OFFSET = 12  # the encapsulation header and the stamp (int32 sec, uint32 nanosec) come first
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_STAMP_BIG = struct.Struct(">iI")
_WRENCH = struct.Struct("<6d")
_TRANSFORM = struct.Struct("<7d")


class CDRError(ValueError):
    """Bytes that are not the serialized message they should be."""


def _endian(data: bytes) -> str:
    return "<" if data[1] & 1 else ">"


def leading_stamp_ns(data: bytes) -> int:
    """The stamp a serialized message opens with (int32 sec, uint32 nanosec): a header's
    stamp, or a rosgraph_msgs/Clock's time."""
    sec, nanosec = (_STAMP if data[1] & 1 else _STAMP_BIG).unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec


def _stamp(stamp_ns: int) -> bytes:
    return _STAMP.pack(*divmod(stamp_ns, 1_000_000_000))


def _align(out: bytearray, size: int) -> None:
    out += bytes(-(len(out) - 4) % size)


def _string(out: bytearray, text: str) -> None:
    data = text.encode()
    _align(out, 4)
    out += _U32.pack(len(data) + 1)
    out += data
    out += b"\x00"


def joint_state_head(names, frame_id: str = "") -> bytes:
    """A JointState's bytes between its stamp and its arrays: frame_id, then the names."""
    out = bytearray(LITTLE) + bytes(8)
    _string(out, frame_id)
    _align(out, 4)
    out += _U32.pack(len(names))
    for name in names:
        _string(out, name)
    return bytes(out[HEAD_OFFSET:])


def _arrays_offsets(start: int, counts: tuple[int, int, int]) -> list[tuple[int, int]]:
    """Where each of a JointState's three float64 arrays has its length and its values, from
    byte `start` of the message (CDR aligns from the end of the encapsulation header); an empty
    array's values are not aligned."""
    out, offset = [], start
    for n in counts:
        offset += -(offset - 4) % 4
        length_at = offset
        offset += 4
        if n:
            offset += -(offset - 4) % 8
        out.append((length_at, offset))
        offset += 8 * n
    return out


@functools.lru_cache(maxsize=256)
def _arrays_layout(start: int, counts: tuple[int, int, int]) -> str:
    """struct format of a JointState's three float64 arrays, each with its length, from byte
    `start` of the message."""
    fmt, offset = "", start
    for n, (length_at, values_at) in zip(counts, _arrays_offsets(start, counts), strict=True):
        fmt += f"{length_at - offset}xI"
        if n:
            fmt += f"{values_at - length_at - 4}x{n}d"
        offset = values_at + 8 * n
    return fmt


@functools.lru_cache(maxsize=256)
def _joint_state_writer(head_size: int, counts: tuple[int, int, int]) -> struct.Struct:
    """A whole JointState in one struct: encapsulation, stamp, head, arrays."""
    return struct.Struct(f"<4siI{head_size}s" + _arrays_layout(HEAD_OFFSET + head_size, counts))


@functools.lru_cache(maxsize=256)
def _joint_state_reader(head_size: int, counts: tuple[int, int, int]) -> struct.Struct:
    """A JointState from its stamp on, the head skipped: sec, nanosec, then each array's length and values."""
    return struct.Struct(f"<iI{head_size}x" + _arrays_layout(HEAD_OFFSET + head_size, counts))


# the layout a JointState of (its length, its head's length) had last: most readers see one or two
_known_layouts: dict[tuple[int, int], tuple[struct.Struct, int, int, int]] = {}


def _float_list(values):
    # struct packs Python floats fastest; numpy's tolist makes them in one call
    return values.tolist() if hasattr(values, "tolist") else values


def write_joint_state(stamp_ns: int, head: bytes, position=(), velocity=(), effort=()) -> bytes:
    """sensor_msgs/msg/JointState; each array empty or one value per name."""
    p, v, e = _float_list(position), _float_list(velocity), _float_list(effort)
    writer = _joint_state_writer(len(head), (len(p), len(v), len(e)))
    sec, nanosec = divmod(stamp_ns, 1_000_000_000)
    return writer.pack(LITTLE, sec, nanosec, head, len(p), *p, len(v), *v, len(e), *e)


def read_joint_state(data: bytes, head: bytes | None = None) -> tuple[int, bytes, tuple, tuple, tuple]:
    """(stamp ns, head, position, velocity, effort) of a serialized sensor_msgs/JointState, the
    head as `joint_state_head` writes it whatever the bytes' order and padding. `head`: the one
    expected (only compared, not decoded, when the bytes carry it). CDRError if the bytes are
    no JointState."""
    known = head and data[1:2] == b"\x01" and data.startswith(head, HEAD_OFFSET)
    if known and (layout := _known_layouts.get((len(data), len(head)))):
        reader, a, b, c = layout
        values = reader.unpack_from(data, 4)
        if values[2] == a and values[3 + a] == b and values[4 + a + b] == c:
            return (values[0] * 1_000_000_000 + values[1], head, values[3:3 + a], values[4 + a:4 + a + b],
                    values[5 + a + b:5 + a + b + c])
    stamp_ns, head, *arrays = _read_joint_state(data, head)
    if known:
        counts = tuple(len(x) for x in arrays)
        if len(_known_layouts) >= 256:  # a writer of ever new lengths does not grow it without bound
            _known_layouts.clear()
        _known_layouts[len(data), len(head)] = (_joint_state_reader(len(head), counts), *counts)
    return stamp_ns, head, *arrays


def _read_joint_state(data: bytes, head: bytes | None) -> tuple[int, bytes, tuple, tuple, tuple]:
    """read_joint_state for any layout, field by field."""
    try:
        endian = _endian(data)
        sec, nanosec = struct.unpack_from(endian + "iI", data, 4)
        if head and endian == "<" and data.startswith(head, HEAD_OFFSET):
            offset = HEAD_OFFSET + len(head)  # a head is prefix-free: every part carries its length
        else:
            frame_id, names, offset = _read_head(data, endian)
            head = joint_state_head(names, frame_id)  # written anew: the padding as this module writes it
        arrays = []
        for _ in range(3):
            offset += -(offset - 4) % 4
            (n,) = struct.unpack_from(endian + "I", data, offset)
            offset += 4
            if n:
                offset += -(offset - 4) % 8
                arrays.append(struct.unpack_from(f"{endian}{n}d", data, offset))
                offset += 8 * n
            else:
                arrays.append(())
    except (struct.error, IndexError, UnicodeDecodeError, CDRError) as err:
        raise CDRError(f"not a serialized sensor_msgs/JointState: {err}") from None
    return sec * 1_000_000_000 + nanosec, head, *arrays


def _read_head(data: bytes, endian: str) -> tuple[str, list[str], int]:
    """frame_id, names, and the offset where the arrays begin."""
    u32 = struct.Struct(endian + "I")
    frame_id, offset = _read_string(data, HEAD_OFFSET, u32)
    offset += -(offset - 4) % 4
    (count,) = u32.unpack_from(data, offset)
    offset += 4
    if count > len(data):
        raise CDRError("more names than bytes")
    names = []
    for _ in range(count):
        name, offset = _read_string(data, offset, u32)
        names.append(name)
    return frame_id, names, offset


def _read_string(data: bytes, offset: int, u32: struct.Struct) -> tuple[str, int]:
    """The string at offset (aligned to 4 first) and the offset after it."""
    offset += -(offset - 4) % 4
    (n,) = u32.unpack_from(data, offset)
    if n < 1 or offset + 4 + n > len(data):
        raise CDRError("a string runs past the message")
    return data[offset + 4:offset + 3 + n].decode(), offset + 4 + n


def head_names(head: bytes) -> tuple[str, list[str]]:
    """frame_id and names of a JointState head (to say what is wrong with one)."""
    frame_id, names, _ = _read_head(LITTLE + bytes(8) + head, "<")
    return frame_id, names


def other_names(head: bytes, expected: bytes) -> list[str] | None:
    """None when a JointState head names the joints the expected one does (whatever its
    frame_id), else the names it has."""
    if head == expected:
        return None
    names = head_names(head)[1]
    return None if names == head_names(expected)[1] else names


JOINT_STATE_ARRAYS = ("position", "velocity", "effort")


def _joint_state_dtype(head_size: int, counts: tuple[int, int, int]) -> np.dtype:
    """A little-endian JointState with a head of head_size bytes and these array lengths as a
    numpy record: the stamp, then each array's length and values where `_arrays_offsets` puts them."""
    names, formats, offsets = ["sec", "nanosec"], ["<i4", "<u4"], [4, 8]
    end = HEAD_OFFSET + head_size
    for field, n, (length_at, values_at) in zip(JOINT_STATE_ARRAYS, counts,
                                                _arrays_offsets(end, counts), strict=True):
        names += [field + "_n", field]
        formats += ["<u4", ("<f8", (n,))]
        offsets += [length_at, values_at]
        end = values_at + 8 * n
    return np.dtype({"names": names, "formats": formats, "offsets": offsets, "itemsize": end})


def _laid_out_as(records, first: bytes, head_end: int) -> tuple[np.ndarray, np.ndarray]:
    """The records laid out as `first` is: as long, with its encapsulation header and its bytes
    from the stamp's end to head_end. Their indices, and their bytes as rows of a uint8 array."""
    lengths = np.fromiter(map(len, records), dtype=np.int64, count=len(records))
    picked = np.flatnonzero(lengths == len(first))
    joined = b"".join(records) if len(picked) == len(records) else b"".join(records[i] for i in picked.tolist())
    rows = np.frombuffer(joined, dtype=np.uint8).reshape(len(picked), len(first))
    model = np.frombuffer(first, dtype=np.uint8)
    same = ((rows[:, :4] == model[:4]).all(axis=1)
            & (rows[:, HEAD_OFFSET:head_end] == model[HEAD_OFFSET:head_end]).all(axis=1))
    return picked[same], rows[same]


def _stamps_ns(records: np.ndarray) -> np.ndarray:
    return records["sec"].astype(np.int64) * 1_000_000_000 + records["nanosec"]


def _read_one(reader, records, i: int):
    """reader(records[i]), a failure named by the message's place in the stream."""
    try:
        return reader(records[i])
    except (struct.error, IndexError, CDRError) as err:
        raise CDRError(f"message {i}: {err}") from None


def joint_state_arrays(records) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stamps (ns) and position, velocity and effort (a row per message) of a stream of serialized
    sensor_msgs/JointStates, each as `read_joint_state` reads it. The arrays' lengths are the
    first message's: CDRError for a message with others, or that is no JointState (naming its place)."""
    count = len(records)
    if not count:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 0)), np.zeros((0, 0)), np.zeros((0, 0))
    first = records[0]
    _, head, *arrays = _read_one(read_joint_state, records, 0)
    counts = tuple(len(a) for a in arrays)
    stamps = np.empty(count, dtype=np.int64)
    values = [np.empty((count, n)) for n in counts]
    done = np.zeros(count, dtype=bool)
    if first[1:2] == b"\x01":  # little-endian: the numpy record's byte order
        picked, rows = _laid_out_as(records, first, HEAD_OFFSET + len(head))
        bulk = rows.view(_joint_state_dtype(len(head), counts))[:, 0]
        same = np.logical_and.reduce([bulk[field + "_n"] == n for field, n in zip(JOINT_STATE_ARRAYS, counts,
                                                                                   strict=True)])
        picked, bulk = picked[same], bulk[same]
        stamps[picked] = _stamps_ns(bulk)
        for out, field in zip(values, JOINT_STATE_ARRAYS, strict=True):
            out[picked] = bulk[field]
        done[picked] = True
    for i in np.flatnonzero(~done).tolist():
        stamp_ns, _, *arrays = _read_one(read_joint_state, records, i)
        if tuple(len(a) for a in arrays) != counts:
            raise CDRError(f"message {i}: arrays of {tuple(len(a) for a in arrays)} values, the first's of {counts}")
        stamps[i] = stamp_ns
        for out, a in zip(values, arrays, strict=True):
            out[i] = a
    return stamps, *values


def wrench_stamped_head(frame_id: str) -> bytes:
    """A WrenchStamped's bytes between its stamp and its six numbers: frame_id and padding."""
    out = bytearray(LITTLE) + bytes(8)
    _string(out, frame_id)
    _align(out, 8)
    return bytes(out[HEAD_OFFSET:])


def write_wrench_stamped(stamp_ns: int, head: bytes, values) -> bytes:
    """geometry_msgs/msg/WrenchStamped: force x, y, z, torque x, y, z."""
    return LITTLE + _stamp(stamp_ns) + head + _WRENCH.pack(*values)


def _wrench_values_at(data: bytes, endian: str) -> int:
    """Where a serialized geometry_msgs/WrenchStamped's six float64 begin: after the stamp comes
    frame_id (uint32 length counting its NUL, then the characters), then the values, aligned to 8."""
    (length,) = struct.unpack_from(endian + "I", data, 12)
    offset = 16 + length
    return offset + -(offset - 4) % 8


def wrench_stamped_values(data: bytes) -> list[float]:
    """force x, y, z, torque x, y, z of a serialized geometry_msgs/WrenchStamped."""
    endian = _endian(data)
    return list(struct.unpack_from(endian + "6d", data, _wrench_values_at(data, endian)))


def wrench_stamped_arrays(records) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (ns) and force x, y, z, torque x, y, z (a row per message) of a stream of serialized
    WrenchStampeds, each as `leading_stamp_ns` and `wrench_stamped_values` read it. CDRError for
    a message too short to be one (naming its place)."""
    count = len(records)
    stamps, values = np.empty(count, dtype=np.int64), np.empty((count, 6))
    done = np.zeros(count, dtype=bool)
    first = records[0] if count else b""
    if first[1:2] == b"\x01" and len(first) >= HEAD_OFFSET + 4:
        values_at = _wrench_values_at(first, "<")
        if len(first) == values_at + _WRENCH.size:  # nothing after the values: the record's layout is all known
            picked, rows = _laid_out_as(records, first, values_at)
            dtype = np.dtype({"names": ["sec", "nanosec", "values"], "formats": ["<i4", "<u4", ("<f8", (6,))],
                              "offsets": [4, 8, values_at], "itemsize": len(first)})
            bulk = rows.view(dtype)[:, 0]
            stamps[picked] = _stamps_ns(bulk)
            values[picked] = bulk["values"]
            done[picked] = True
    for i in np.flatnonzero(~done).tolist():
        stamps[i] = _read_one(leading_stamp_ns, records, i)
        values[i] = _read_one(wrench_stamped_values, records, i)
    return stamps, values


def write_tf_message(stamp_ns: int, transforms) -> bytes:
    """tf2_msgs/msg/TFMessage: one TransformStamped, stamped stamp_ns, per (frame_id,
    child_frame_id, translation x, y, z, rotation x, y, z, w) in `transforms`."""
    out = bytearray(LITTLE)
    out += _U32.pack(len(transforms))
    stamp = _stamp(stamp_ns)
    for parent, child, xyz, quat in transforms:
        _align(out, 4)
        out += stamp
        _string(out, parent)
        _string(out, child)
        _align(out, 8)
        out += _TRANSFORM.pack(*xyz, *quat)
    return bytes(out)


def read_tf_message(data: bytes) -> list[tuple[int, str, str, tuple, tuple]]:
    """(stamp ns, frame_id, child_frame_id, translation x, y, z, rotation x, y, z, w) of each
    TransformStamped of a serialized tf2_msgs/TFMessage, in either byte order. CDRError if the
    bytes are no TFMessage."""
    try:
        endian = _endian(data)
        u32, stamp, values = struct.Struct(endian + "I"), struct.Struct(endian + "iI"), struct.Struct(endian + "7d")
        (count,) = u32.unpack_from(data, 4)
        if count > len(data):
            raise CDRError("more transforms than bytes")
        out, offset = [], 8
        for _ in range(count):
            offset += -(offset - 4) % 4
            sec, nanosec = stamp.unpack_from(data, offset)
            parent, offset = _read_string(data, offset + stamp.size, u32)
            child, offset = _read_string(data, offset, u32)
            offset += -(offset - 4) % 8
            xyz_quat = values.unpack_from(data, offset)
            offset += values.size
            out.append((sec * 1_000_000_000 + nanosec, parent, child, xyz_quat[:3], xyz_quat[3:]))
    except (struct.error, IndexError, UnicodeDecodeError, CDRError) as err:
        raise CDRError(f"not a serialized tf2_msgs/TFMessage: {err}") from None
    return out


def _point_struct(n: int) -> struct.Struct:
    """A JointTrajectoryPoint of n positions, velocities and accelerations and no efforts that
    starts on an 8-byte boundary: the three arrays' lengths and values, the efforts' length (0,
    its empty data not aligned), time_from_start (sec, nanosec). 24 n + 36 bytes: the next
    point starts 4 bytes past a boundary, as `_point_dtype`'s do."""
    fmt = "<" + f"I4x{n}d" * 3 + "IiI"
    return struct.Struct(fmt)


def _point_dtype(n: int) -> np.dtype:
    """The same point starting 4 bytes past an 8-byte boundary: 24 n + 32 bytes, so that every
    further point starts there too (a numpy record; its gaps are the alignment padding)."""
    return np.dtype({
        "names": ["positions_n", "positions", "velocities_n", "velocities", "accelerations_n", "accelerations",
                  "effort_n", "sec", "nanosec"],
        "formats": ["<u4", ("<f8", n), "<u4", ("<f8", n), "<u4", ("<f8", n), "<u4", "<i4", "<u4"],
        "offsets": [0, 4, 4 + 8 * n, 8 * n + 12, 16 * n + 12, 16 * n + 20, 24 * n + 20, 24 * n + 24, 24 * n + 28],
        "itemsize": 24 * n + 32,
    })


def write_joint_trajectory(stamp_ns: int, names, dt_ns: int, q, qd, qdd, frame_id: str = "") -> bytes:
    """trajectory_msgs/msg/JointTrajectory: one point per row of q, qd, qdd (len(names)
    columns each), `dt_ns` apart from time_from_start 0, without efforts."""
    n, count = len(names), len(q)
    q, qd, qdd = (np.asarray(a, dtype=float).reshape(count, n) for a in (q, qd, qdd))
    out = bytearray(LITTLE)
    out += _stamp(stamp_ns)
    _string(out, frame_id)
    _align(out, 4)
    out += _U32.pack(n)
    for name in names:
        _string(out, name)
    _align(out, 4)
    out += _U32.pack(count)
    first = 1 if count and (len(out) - 4) % 8 == 0 else 0
    if first:
        out += _point_struct(n).pack(n, *q[0], n, *qd[0], n, *qdd[0], 0, 0, 0)
    points = np.zeros(count - first, dtype=_point_dtype(n))
    for field, values in (("positions", q), ("velocities", qd), ("accelerations", qdd)):
        points[field + "_n"] = n
        points[field] = values[first:]
    points["sec"], points["nanosec"] = np.divmod(np.arange(first, count, dtype=np.int64) * dt_ns, 1_000_000_000)
    return bytes(out) + points.tobytes()


def read_joint_trajectory(data: bytes) -> tuple[int, list[str], np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(stamp ns, joint names, each point's time_from_start in ns, positions, velocities,
    accelerations (points x joints)) of a serialized JointTrajectory laid out as
    `write_joint_trajectory` (and Fast DDS) write it: little-endian, every point with one
    position, velocity and acceleration per joint and no efforts. CDRError for anything else
    (a reader then falls back on rclpy's deserializer, which takes every valid message)."""
    try:
        if _endian(data) != "<":
            raise CDRError("big-endian")
        stamp_ns = leading_stamp_ns(data)
        _, names, offset = _read_head(data, "<")  # a JointTrajectory opens like a JointState
        offset += -(offset - 4) % 4
        (count,) = _U32.unpack_from(data, offset)
        offset += 4
        n = len(names)
        head = []  # a first point that starts on an 8-byte boundary
        if count and (offset - 4) % 8 == 0:
            unpacker = _point_struct(n)
            head = [unpacker.unpack_from(data, offset)]
            offset += unpacker.size
        dtype = _point_dtype(n)
        if len(data) != offset + (count - len(head)) * dtype.itemsize:
            raise CDRError(f"{len(data) - offset} bytes for {count - len(head)} points of {dtype.itemsize}")
        points = np.frombuffer(data, dtype=dtype, count=count - len(head), offset=offset)
    except (struct.error, IndexError, UnicodeDecodeError, ValueError) as err:
        raise CDRError(f"not a serialized trajectory_msgs/JointTrajectory: {err}") from None
    lengths = [row[k * (n + 1)] for row in head for k in range(4)]
    if any(x != n for x in lengths[:3]) or lengths[3:] != [0] * len(head) or not (
            (points["positions_n"] == n).all() and (points["velocities_n"] == n).all()
            and (points["accelerations_n"] == n).all() and (points["effort_n"] == 0).all()):
        raise CDRError("a point without one position, velocity and acceleration per joint, or with efforts")
    arrays = [points[field] for field in ("positions", "velocities", "accelerations")]
    times = points["sec"].astype(np.int64) * 1_000_000_000 + points["nanosec"]
    if head:
        row = head[0]
        arrays = [np.vstack([row[k * (n + 1) + 1:(k + 1) * (n + 1)], a]) for k, a in enumerate(arrays)]
        times = np.concatenate([[row[-2] * 1_000_000_000 + row[-1]], times])
    return stamp_ns, names, times, *arrays


def write_clock(stamp_ns: int) -> bytes:
    """rosgraph_msgs/msg/Clock"""
    return LITTLE + _stamp(stamp_ns)

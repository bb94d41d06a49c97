"""Serialized (CDR) messages without rclpy: a message's opening stamp and a WrenchStamped's
six numbers read straight from the bytes, and the lockstep streams' types written to the
bytes a Fast DDS writer sends. No ROS here.

CDR: a 4-byte encapsulation header (its second byte's low bit: little-endian), then the
fields, each aligned to its size counted from the end of that header. rmw's own serializer
(rclpy.serialization.serialize_message) differs from what DDS writers send: it aligns the
data of an empty float64 sequence too, and leaves alignment padding as it found it in a fresh
buffer (so the same message need not give the same bytes twice). The writers below give the
wire bytes, so a recorder that serializes messages itself stores what DDS would have carried.
"""

from __future__ import annotations

import struct
import sys
from array import array


def _endian(data: bytes) -> str:
    return "<" if data[1] & 1 else ">"


def leading_stamp_ns(data: bytes) -> int:
    """The stamp a serialized message opens with (int32 sec, uint32 nanosec): a header's
    stamp, or a rosgraph_msgs/Clock's time."""
    sec, nanosec = struct.unpack_from(_endian(data) + "iI", data, 4)
    return sec * 1_000_000_000 + nanosec


def wrench_stamped_values(data: bytes) -> list[float]:
    """force x, y, z, torque x, y, z of a serialized geometry_msgs/WrenchStamped: after the
    stamp comes frame_id (uint32 length counting its NUL, then the characters), then the six
    float64, aligned to 8."""
    endian = _endian(data)
    (length,) = struct.unpack_from(endian + "I", data, 12)
    offset = 16 + length
    offset += -(offset - 4) % 8
    return list(struct.unpack_from(endian + "6d", data, offset))


LITTLE = b"\x00\x01\x00\x00"  # CDR, little-endian, no options
_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_NATIVE_DOUBLES = sys.byteorder == "little"


def _align(out: bytearray, size: int) -> None:
    out += bytes(-(len(out) - 4) % size)


def _string(out: bytearray, text: str) -> None:
    data = text.encode()
    _align(out, 4)
    out += _U32.pack(len(data) + 1)
    out += data
    out += b"\x00"


def _header(out: bytearray, header) -> None:
    out += _STAMP.pack(header.stamp.sec, header.stamp.nanosec)
    _string(out, header.frame_id)


def _float64s(out: bytearray, values) -> None:
    _align(out, 4)
    out += _U32.pack(len(values))
    if len(values):
        _align(out, 8)
        # an array.array of doubles is the wire form already on a little-endian machine
        out += values.tobytes() if _NATIVE_DOUBLES and isinstance(values, array) else struct.pack(
            f"<{len(values)}d", *values)


def _names(names: tuple[str, ...]) -> bytes:
    """A string sequence that starts 4-aligned: its bytes do not depend on where it starts."""
    out = bytearray(LITTLE)
    out += _U32.pack(len(names))
    for name in names:
        _string(out, name)
    return bytes(out[4:])


_NAMES_CACHE: dict[tuple[str, ...], bytes] = {}


def joint_state(msg) -> bytes:
    """sensor_msgs/msg/JointState"""
    out = bytearray(LITTLE)
    _header(out, msg.header)
    _align(out, 4)
    names = tuple(msg.name)
    block = _NAMES_CACHE.get(names)
    if block is None:
        block = _names(names)
        if len(_NAMES_CACHE) < 64:  # a graph has a few name lists; anything else is built each time
            _NAMES_CACHE[names] = block
    out += block
    for values in (msg.position, msg.velocity, msg.effort):
        _float64s(out, values)
    return bytes(out)


def wrench_stamped(msg) -> bytes:
    """geometry_msgs/msg/WrenchStamped"""
    out = bytearray(LITTLE)
    _header(out, msg.header)
    _align(out, 8)
    f, t = msg.wrench.force, msg.wrench.torque
    out += struct.pack("<6d", f.x, f.y, f.z, t.x, t.y, t.z)
    return bytes(out)


def clock(msg) -> bytes:
    """rosgraph_msgs/msg/Clock"""
    return LITTLE + _STAMP.pack(msg.clock.sec, msg.clock.nanosec)


WRITERS = {
    "sensor_msgs/msg/JointState": joint_state,
    "geometry_msgs/msg/WrenchStamped": wrench_stamped,
    "rosgraph_msgs/msg/Clock": clock,
}

"""What the Foxglove server decides without ROS or a socket: the rate each topic is served at,
a client's message turned into a ROS one, and the parameter names it shows.

A topic's rate: the 1 kHz streams at `stream_rate` (a viewer draws at tens of hertz; the
lockstep chain runs at a thousand), everything else as published, and any topic at its own
`max_rate` entry (TOPIC=HZ, 0 = as published). A client's message: a ROS message's fields as
JSON (Foxglove's Publish panel), or its CDR bytes. A parameter: NODE.PARAM, as
foxglove_bridge names them.
"""

from __future__ import annotations

import json
import math


class BridgeError(ValueError):
    """Something a client or a parameter asked for that the server refuses, with the reason."""


def parse_rates(entries) -> dict[str, float]:
    """TOPIC=HZ entries -> {topic: Hz}; BridgeError naming a malformed entry."""
    out = {}
    for entry in entries or ():
        topic, sep, value = str(entry).partition("=")
        try:
            hz = float(value)
        except ValueError:
            hz = math.nan
        if not sep or not topic.startswith("/") or not (math.isfinite(hz) and hz >= 0.0):
            raise BridgeError(f"max_rate entry {entry!r} is not TOPIC=HZ (a topic, a rate >= 0)")
        out[topic] = hz
    return out


def topic_rates(streams, stream_rate: float, overrides: dict[str, float]) -> dict[str, float]:
    """{topic: Hz} of the topics served at a limited rate (0 or absent: as published)."""
    if not (math.isfinite(stream_rate) and stream_rate >= 0.0):
        raise BridgeError(f"stream_rate must be a rate >= 0, got {stream_rate}")
    rates = {topic: stream_rate for topic in streams} | overrides
    return {topic: hz for topic, hz in rates.items() if hz > 0.0}


class Decimator:
    """At most `hz` messages a second of wall time on each limited topic: the latest one when
    the period is up."""

    def __init__(self, rates: dict[str, float]):
        self.period = {topic: 1.0 / hz for topic, hz in rates.items()}
        self.last: dict[str, float] = {}

    def limited(self, topic: str) -> bool:
        return topic in self.period

    def due(self, topic: str, now: float) -> bool:
        """Whether a message of `topic` at wall time `now` (s) is served; if so, counted."""
        period = self.period.get(topic)
        if period is None:
            return True
        last = self.last.get(topic)
        if last is not None and now - last < period:
            return False
        self.last[topic] = now
        return True


_INTEGERS = ("int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "byte", "char", "octet")


def _fits(field_type: str, value) -> bool:
    """Whether a JSON value can be a field of this ROS IDL type (rclpy's setters do not
    always check, and a wrong type would fail only at serialization)."""
    if field_type.startswith("sequence<") or field_type.endswith("]"):
        return isinstance(value, list)
    if field_type.startswith(("string", "wstring")):
        return isinstance(value, str)
    if field_type == "boolean":
        return isinstance(value, bool)
    if field_type in ("float", "double", "float32", "float64"):
        return isinstance(value, int | float) and not isinstance(value, bool)
    if field_type in _INTEGERS:
        return isinstance(value, int) and not isinstance(value, bool)
    return True


def fill_message(msg, fields) -> object:
    """A ROS message (any object with get_fields_and_field_types) with the JSON object's
    fields set, nested messages included; BridgeError for a field it does not have."""
    if not isinstance(fields, dict):
        raise BridgeError(f"{type(msg).__name__} takes a JSON object of its fields, got {fields!r}")
    known = msg.get_fields_and_field_types()
    for name, value in fields.items():
        if name not in known:
            raise BridgeError(f"{type(msg).__name__} has no field {name!r} (fields: {', '.join(known)})")
        current = getattr(msg, name)
        if hasattr(current, "get_fields_and_field_types"):
            fill_message(current, value)
            continue
        if not _fits(known[name], value):
            raise BridgeError(f"{type(msg).__name__}.{name}: {value!r} does not fit ({known[name]})")
        try:
            setattr(msg, name, value)
        except (TypeError, ValueError, AssertionError) as err:
            raise BridgeError(f"{type(msg).__name__}.{name}: {value!r} does not fit ({err})") from None
    return msg


def client_message(msg_class, encoding: str, payload: bytes):
    """What a client published, ready for a ROS publisher: CDR bytes as they came, JSON as the
    message it describes."""
    if encoding == "cdr":
        return bytes(payload)
    if encoding == "json":
        try:
            fields = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as err:
            raise BridgeError(f"the message is not JSON: {err}") from None
        return fill_message(msg_class(), fields)
    raise BridgeError(f"encoding {encoding!r} is not served (cdr or json)")


def split_parameter(full: str, nodes) -> tuple[str, str]:
    """NODE.PARAM -> (node, param), for a node of `nodes`; BridgeError otherwise."""
    node, dot, name = full.partition(".")
    if not dot or not name or node not in nodes:
        raise BridgeError(f"parameter {full!r} is not NODE.PARAM of a node served ({', '.join(nodes)})")
    return node, name

"""`--set NODE.PARAM=VALUE`: any node's parameter from the command line, checked before
anything starts.

The value is read as YAML, as `ros2 run ... -p PARAM:=VALUE` reads it; it must have the type
the node declares for the parameter (an integer does for a double), and a number must be
finite. What a node declares comes from the node itself, made standalone in a private
context (standalone.py), never from a copy of its parameter list.
"""

from __future__ import annotations

import yaml

from .registry import BY_NAME


class OverrideError(ValueError):
    """A --set that names no node or parameter, or gives a value of the wrong type."""


def parse(text: str) -> tuple[str, str, object]:
    """NODE.PARAM=VALUE -> (node, parameter, value read as YAML)."""
    key, sep, raw = text.partition("=")
    node, dot, name = key.strip().partition(".")
    if not sep or not dot or not node or not name:
        raise OverrideError(f"{text!r} is not NODE.PARAM=VALUE")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError as err:
        raise OverrideError(f"{key}: {raw!r} is not a value ({err.problem})") from None
    return node, name, value


def declared(nodes) -> dict[str, dict[str, int]]:
    """{node: {parameter: rclpy Parameter.Type value}} for the registry's nodes named."""
    import rclpy
    from irb1200_plumbing.common import use_discovery_profile

    from .standalone import standalone

    use_discovery_profile()
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        out = {}
        for name in nodes:
            with standalone(BY_NAME[name], context) as (node, _):
                names = node.list_parameters([], 0).names
                out[name] = {p: node.describe_parameter(p).type for p in names}
        return out
    finally:
        rclpy.shutdown(context=context)


def check(texts, nodes, reserved: dict[tuple[str, str], str]) -> dict[str, dict[str, object]]:
    """{node: {parameter: value}} from NODE.PARAM=VALUE texts, for the `nodes` (names) a run
    starts; `reserved` maps (node, parameter) to the option that sets it instead."""
    parsed = [parse(text) for text in texts]
    for node, name, _ in parsed:
        if node not in nodes:
            raise OverrideError(f"--set {node}.{name}: no node {node!r} in this graph "
                                f"(nodes: {', '.join(nodes)})")
        if (node, name) in reserved:
            raise OverrideError(f"--set {node}.{name}: use {reserved[node, name]} for it")
    if not parsed:
        return {}  # and ROS not loaded: a run without --set starts its nodes sooner
    from irb1200_plumbing.common import typed_parameter_value

    kinds = declared(dict.fromkeys(node for node, _, _ in parsed))
    out: dict[str, dict[str, object]] = {}
    for node, name, value in parsed:
        if name not in kinds[node]:
            raise OverrideError(f"--set {node}.{name}: {node} has no parameter {name!r}")
        try:
            out.setdefault(node, {})[name] = typed_parameter_value(value, kinds[node][name], f"--set {node}.{name}")
        except ValueError as err:
            raise OverrideError(str(err)) from None
    return out

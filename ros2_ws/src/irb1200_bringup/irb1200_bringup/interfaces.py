"""`irb1200 interfaces`: docs/interfaces.md, written from the nodes themselves.

Each node of the registry is made as `ros2 run` makes it (its own parameters' defaults, no
graph around it, nothing spun), and what it declares is read back through rclpy's public
graph and parameter API, as `ros2 node info` and `ros2 param describe` would show it: the
topics it subscribes to and publishes (its batch readers, hidden `_<node>_inbox_<topic>` nodes,
included) with their types and QoS, and every parameter with its type, default and
description. The goals come from the task parser's own tables. tests/test_interfaces.py
fails when docs/interfaces.md is not what this writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from .registry import CHAIN, MISSION_CLIENT, NODES, PLAYER, RECORDER, SERVER, TASKS, VIEW, GraphNode
from .standalone import ros_context, standalone

INFRASTRUCTURE = {"/rosout", "/parameter_events"}  # every rclpy node's
RCLPY_PARAMETERS = {"start_type_description_service"}  # rclpy's own, on every node
HEADER = """# Interfaces

Every node of the graph: the topics it reads and writes (type, QoS) and its parameters
(type, default, when a set applies, description), then the goals `/task_goal` takes. Written by
`irb1200 interfaces > docs/interfaces.md` from the nodes themselves; `tests/test_interfaces.py`
fails when this page and the nodes differ. The design behind them is [design.md](design.md).

All nodes but the plant (and the player) run on sim time by default (`use_sim_time` true).
QoS: *reliable*/*best effort*, *volatile*/*transient local* (latched: a late joiner gets the
last message). Streams at 1 kHz keep up to 1000 messages per reader, events 100.

Parameters: *at start* ones are read when the node starts (`ros2 run ... -p NAME:=VALUE`,
`irb1200 mission --set NODE.NAME=VALUE`) and are read-only after: a set at run time (`ros2
param set`, Foxglove, a parameter client) is refused with the reason. *At once* ones apply
when they are set, to what is running. The joint controller's gains are its own: a segment
the task sequencer sends names its law, and only the gains its goal or task names
(`segment_gains`: for that segment alone; a set of one of those while it runs is refused);
every other gain is the controller's parameter. In a mission the sequencer sets the
controller's payload model at every segment, so `irb1200 mission` refuses a `--set` of it
(and of `law`, `rate_gain` and `segment_gains`) and names the option to use.
"""


def _qos(profile) -> str:
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy

    reliability = {ReliabilityPolicy.RELIABLE: "reliable", ReliabilityPolicy.BEST_EFFORT: "best effort"}
    durability = {DurabilityPolicy.VOLATILE: "volatile", DurabilityPolicy.TRANSIENT_LOCAL: "transient local"}
    return (f"{reliability.get(profile.reliability, profile.reliability.name.lower())}, "
            f"{durability.get(profile.durability, profile.durability.name.lower())}")


def _value(value) -> str:
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        return "[" + ", ".join(_value(v) for v in list(value)) + "]"
    return repr(value)


def _cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def endpoints(probe, name: str) -> dict[str, list[tuple[str, str, str]]]:
    """{"reads"/"writes": [(topic, type, QoS)]} of the node called `name` and its inbox nodes,
    as the graph sees them."""
    owners = [name] + [n for n, ns in probe.get_node_names_and_namespaces() if n.startswith(f"_{name}_inbox_")]
    found: dict[str, set] = {"reads": set(), "writes": set()}
    for owner in owners:
        for kind, by_node, info in (
            ("reads", probe.get_subscriber_names_and_types_by_node, probe.get_subscriptions_info_by_topic),
            ("writes", probe.get_publisher_names_and_types_by_node, probe.get_publishers_info_by_topic),
        ):
            for topic, types in by_node(owner, "/"):
                if topic in INFRASTRUCTURE:
                    continue
                qos = {_qos(e.qos_profile) for e in info(topic) if e.node_name == owner}
                found[kind].add((topic, ", ".join(types), "; ".join(sorted(qos))))
    return {kind: sorted(entries) for kind, entries in found.items()}


def parameters(node, required: tuple[str, ...] = ()) -> list[tuple[str, str, str, str, str]]:
    """(name, type, value at start, when a set applies, description) of every parameter the
    node declared; the `required` ones, which the node was given to be made at all, show as such."""
    from rclpy.exceptions import ParameterUninitializedException
    from rclpy.parameter import Parameter

    out = []
    for name in sorted(node.list_parameters([], 0).names):
        if name in RCLPY_PARAMETERS:
            continue
        descriptor = node.describe_parameter(name)
        try:
            value = "(required)" if name in required else _value(node.get_parameter(name).value)
        except ParameterUninitializedException:
            value = "(unset)"
        description = descriptor.description or ("run on the /clock's time" if name == "use_sim_time" else "")
        kind = Parameter.Type(descriptor.type).name.lower().replace("_array", "[]")
        out.append((name, kind, value, "at start" if descriptor.read_only else "at once", description))
    return out


def describe(spec: GraphNode, context) -> dict:
    """What one node declares, read back through a probe node beside it."""
    import rclpy

    with standalone(spec, context) as (node, given):
        probe = rclpy.create_node(f"_interfaces_probe_{spec.name}", context=context)
        try:
            doc = (sys.modules[type(node).__module__].__doc__ or "").strip().split("\n\n")[0]
            # a recorder's readers are whatever it found on the graph: its doc says what it reads
            found = endpoints(probe, spec.name) if spec.role != RECORDER else {"reads": [], "writes": []}
            return {"doc": " ".join(doc.split()), "params": parameters(node, given), **found}
        finally:
            probe.destroy_node()


def goals_section() -> list[str]:
    from irb1200_control.law_names import LAWS
    from irb1200_tasks import goals

    lines = ["## Goals (`/task_goal`, std_msgs/msg/String)", "",
             "A task name, or a JSON object `{\"task\": NAME, option: value, ...}`. Tasks: "
             + ", ".join(f"`{t}`" for t in goals.TASKS) + "; commands: " + ", ".join(f"`{c}`" for c in goals.COMMANDS)
             + ". Every goal gets `accepted`/`running` statuses and one final `succeeded`, `failed` or `rejected` "
             "on `/task_status` (JSON: `task`, `state`, `reason`, `stamp` in sim seconds).", "",
             "| option | values |", "|---|---|",
             f"| `controller` | {', '.join(f'`{law}`' for law in LAWS)} (default `{goals.DEFAULT_CONTROLLER}`) |"]
    for key, (lo, hi) in goals.NUMBER_OPTIONS.items():
        lines.append(f"| `{key}` | a number in [{lo:g}, {hi:g}] |")
    for key in goals.BOOL_OPTIONS:
        lines.append(f"| `{key}` | true or false |")
    lines.append(f"| `payload` | {', '.join(f'`{c}`' for c in goals.PAYLOAD_CHOICES)}, or a known mass in "
                 f"[0, {goals.MAX_PAYLOAD:g}] kg |")
    lines.append("| `joints` (move) | six joint angles, rad |")
    lines.append("| `pose` (move) | `{\"position\": [x, y, z], \"orientation\": [qx, qy, qz, qw]}`: tool0 in the base "
                 "frame, m |")
    lines.append(f"| `path` (move, with `pose`) | {', '.join(f'`{p}`' for p in goals.MOVE_PATHS)} |")
    lines.append(f"| `parts` (cycle) | how many parts of the input tray, 1 to {goals.MAX_PARTS} (default 1; the tray "
                 "must hold them) |")
    lines.append(f"| `timing` (cycle) | {', '.join(f'`{t}`' for t in goals.TIMINGS)}: the free-space segments "
                 "time-optimal, or at the config's durations |")
    lines.append("| `speed_scale` (cycle) | the time-optimal segments' speed override, in (0, 1] (default "
                 "`tasks.time_optimal.speed_scale`) |")
    lines += ["", "A cycle's statuses: per part a `part` status (`running`, then `succeeded` or `rejected` with the "
              "reason) carrying `part`, `cycle_time` (s) and `tasks` (s per task); the cycle's final status carries "
              "`parts` (placed), `rejected`, `cycle_time` and `parts_per_hour`. /plant/status's `parts` gives every "
              "part's centre (x y z qx qy qz qw in base_link, \"held\" for the gripped one; \"; \" between) "
              "and `held_part` its number."]
    return lines


def markdown(context) -> str:
    lines = [HEADER]
    for spec in (*NODES, PLAYER):
        d = describe(spec, context)
        lines += [f"## {spec.name}", "", f"`ros2 run {spec.package} {spec.name}` — {d['doc']}", ""]
        if spec.role == RECORDER:
            lines += ["Reads every topic it discovers (or the `topics` it is given), with its publishers' "
                      "reliability and durability and keep-all history.", ""]
        if spec is PLAYER:
            lines += ["Writes the bag's topics with their recorded types and QoS (and `/clock` with `clock`).", ""]
        for kind in ("reads", "writes"):
            if d[kind]:
                lines += [f"| {kind} | type | QoS |", "|---|---|---|"]
                lines += [f"| `{t}` | {ty} | {q} |" for t, ty, q in d[kind]]
                lines.append("")
        lines += ["| parameter | type | default | set | description |", "|---|---|---|---|---|"]
        lines += [f"| `{n}` | {k} | `{_cell(v)}` | {when} | {_cell(desc)} |" for n, k, v, when, desc in d["params"]]
        lines.append("")
    lines += goals_section()
    return "\n".join(lines).rstrip() + "\n"


ROLE_TITLES = {CHAIN: "lockstep chain, 1 kHz", TASKS: "tasks", VIEW: "3-D view", RECORDER: "bag",
               SERVER: "live view"}


def mermaid() -> str:
    """The node graph as a mermaid flowchart (docs/design.md), from the registry: a box per node,
    grouped by its part of the graph, and an arrow per writer and reader of a topic (the
    recorder and the live view's server read every topic: said, not drawn)."""
    nodes = [*NODES, MISSION_CLIENT]
    lines = ["flowchart LR"]
    for role, title in ROLE_TITLES.items():
        lines.append(f'  subgraph {role}["{title}"]')
        for node in nodes:
            if node.role == role:
                note = "<br>reads every topic" if role in (RECORDER, SERVER) else ""
                lines.append(f'    {node.name}["{node.name}{note}"]')
        lines.append("  end")
    lines.append(f'  {MISSION_CLIENT.name}(["{MISSION_CLIENT.name} (irb1200 mission)"])')
    links: dict[tuple[str, str], list[str]] = {}
    for writer in nodes:
        for topic in writer.writes:
            for reader in nodes:
                if topic in reader.reads and reader is not writer:
                    links.setdefault((writer.name, reader.name), []).append(topic)
    for (writer, reader), topics in links.items():
        lines.append(f'  {writer} -->|"{"<br>".join(topics)}"| {reader}')
    return "\n".join(lines) + "\n"


def run(args) -> int:
    if args.graph:
        sys.stdout.write(mermaid())
        return 0
    with ros_context() as context:
        text = markdown(context)
    if args.out:
        Path(args.out).write_text(text, encoding="utf-8")
    else:
        sys.stdout.write(text)
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("interfaces", help="every node's topics, QoS and parameters, and the goals, "
                                 "as Markdown (docs/interfaces.md)")
    parser.add_argument("--out", help="write to this file instead of standard output")
    parser.add_argument("--graph", action="store_true",
                        help="the node graph as a mermaid flowchart instead (docs/design.md)")
    parser.set_defaults(func=run)

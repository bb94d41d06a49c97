"""`irb1200 launch-files`: the package's launch/cell.launch.yaml and config/<node>.yaml, for
`ros2 launch irb1200_bringup cell.launch.yaml` on a full ROS 2 install.

The launch file is the registry's graph as `irb1200 up` starts it (registry.py, cell.py):
every node with its package and executable, its parameters file, and the launch arguments
for what `irb1200 up`'s options set (the load, the real-time factor, the bag, the Foxglove
server), the plant's start gate among them: one for each graph the arguments can make
(registry.start_gate), so a recording starts at tick 0 as it does with `irb1200 up`. Each
config/<node>.yaml (ROS 2's --params-file format) holds the node's parameters as the node
itself declares them by default (standalone.py): the place to change one. tests/test_launch_files.py
fails when the checked-in files differ from what this writes.
"""

from __future__ import annotations

import sys
from argparse import ArgumentParser, Namespace
from pathlib import Path

import yaml
from irb1200_description import params as params_mod
from irb1200_tasks.goals import DEFAULT_CONTROLLER

from . import cell
from .registry import NODES, RECORDER, SERVER, graph, start_gate
from .standalone import ros_context

PACKAGE = "irb1200_bringup"
LAUNCH_FILE = "launch/cell.launch.yaml"
GATE = "start_gate"  # the launch configuration holding the plant's wait_for_subscribers
HEADER = f"""\
# The IRB 1200 work cell as `irb1200 up` starts it: ros2 launch {PACKAGE} cell.launch.yaml [ARG:=VALUE ...]
# (ros2 launch {PACKAGE} cell.launch.yaml --show-args lists them). Written by `irb1200 launch-files`
# from the node registry (irb1200_bringup/registry.py); tests/test_launch_files.py fails when they differ.
"""


def config_file(name: str) -> str:
    return f"config/{name}.yaml"


def _loads() -> dict[str, dict]:
    """The plant's payload parameters for each load `--load` takes (cell.true_load)."""
    names = [cell.WORKPIECE, *params_mod.load().payload.example_loads]
    out = {}
    for name in names:
        load = cell.true_load(Namespace(load=name, payload_mass=None, payload_com=None, payload_inertia=None))
        out[name] = {"payload_mass": load.mass, "payload_com": load.com.tolist(),
                     "payload_inertia": load.inertia_values()}
    return out


def _arg(name: str, default: str, description: str, choices: list[str] | None = None) -> dict:
    arg = {"name": name, "default": default, "description": description}
    if choices:
        arg["choice"] = [{"value": c} for c in choices]
    return {"arg": arg}


def _value(value) -> str:
    """A parameter value as launch reads it (a string it loads as YAML), every digit of a float kept."""
    return yaml.safe_dump(value, default_flow_style=True, width=10_000).removesuffix("\n...\n").strip()


# the launch arguments that set a node's parameter: (node, parameter) -> argument; each is one
# `irb1200 up` sets from an option of its own (cell.RESERVED)
NODE_ARGUMENTS = {
    ("plant_simulator", "payload_mass"): "payload_mass",
    ("plant_simulator", "payload_com"): "payload_com",
    ("plant_simulator", "payload_inertia"): "payload_inertia",
    ("plant_simulator", "real_time_factor"): "real_time_factor",
    ("plant_simulator", "parts"): "parts",
    ("plant_simulator", "part_masses"): "part_masses",
    ("plant_simulator", "wait_for_subscribers"): GATE,
    ("task_sequencer", "default_controller"): "controller",
    ("bag_recorder", "output"): "bag",
    ("foxglove_server", "port"): "foxglove_port",
}
# the nodes only some graphs have: the argument that starts each
OPTIONAL = {RECORDER: "record", SERVER: "foxglove"}


def arguments() -> list[dict]:
    """The launch arguments and what their defaults come from: the load's parameters are
    `let`s, one per load, that the payload arguments default to."""
    loads = _loads()
    first = loads[cell.WORKPIECE]
    out = [_arg("config_dir", f"$(find-pkg-share {PACKAGE})/config",
                "directory of the nodes' parameter files, <node>.yaml (copy the package's to change them)"),
           _arg("load", cell.WORKPIECE, "the workpiece the plant carries: the config's cylinder or one of its "
                "payload.example_loads (payload_mass, payload_com, payload_inertia change it further)", list(loads))]
    for key in first:
        out.append({"let": {"name": f"load_{key}", "value": _value(first[key])}})
        out += [{"let": {"name": f"load_{key}", "value": _value(values[key]), "if": f"$(equals $(var load) {name})"}}
                for name, values in loads.items() if name != cell.WORKPIECE]
    out += [_arg("payload_mass", "$(var load_payload_mass)", "true workpiece mass on the plant, kg"),
            _arg("payload_com", "$(var load_payload_com)", "true workpiece COM in tool0, m: [X, Y, Z]"),
            _arg("payload_inertia", "$(var load_payload_inertia)",
                 "true workpiece inertia about its COM, tool0 axes, kg m^2: [IXX, IYY, IZZ, IXY, IXZ, IYZ] "
                 "(not scaled with payload_mass, as irb1200 up scales the cylinder's)"),
            _arg("controller", DEFAULT_CONTROLLER, "the control law of goals that name none",
                 list(cell.CONTROLLERS)),
            _arg("real_time_factor", "1.0", "sim seconds per wall second; 0.0 = as fast as possible"),
            _arg("parts", str(params_mod.load().cell.trays.parts), "parts in the input tray at start (its first "
                 "slots; a cycle goal takes them)"),
            _arg("part_masses", "[0.0]", "true masses of the first parts, kg (0: the workpiece's): [M1, M2, ...]"),
            _arg("record", "false", "record everything to a bag (the bag_recorder node)", ["true", "false"]),
            _arg("bag", "", "bag directory to write (must not exist); empty: rosbag2_<date>-<time> here"),
            _arg("foxglove", "false", "serve the graph to Foxglove (the foxglove_server node)", ["true", "false"]),
            _arg("foxglove_port", str(cell.FOXGLOVE_PORT), "the Foxglove server's port on 127.0.0.1")]
    return out


def gates() -> list[dict]:
    """The plant's start gate for each graph the arguments can make, the last that applies
    winning: without the optional nodes, with each, with both."""
    def gate(recorder: bool, server: bool) -> str:
        entries = start_gate(graph(recorder=recorder, server=server))
        return _value([f"{topic}={n}" for topic, n in entries.items()])

    record, foxglove = (f"$(var {OPTIONAL[role]})" for role in (RECORDER, SERVER))
    return [{"let": {"name": GATE, "value": gate(False, False)}},
            {"let": {"name": GATE, "value": gate(True, False), "if": record}},
            {"let": {"name": GATE, "value": gate(False, True), "if": foxglove}},
            {"let": {"name": GATE, "value": gate(True, True), "if": f"$(and {record} {foxglove})"}}]


def nodes() -> list[dict]:
    out = []
    for spec in graph(recorder=True, server=True):
        params = [{"from": f"$(var config_dir)/{spec.name}.yaml"}]
        params += [{"name": param, "value": f"$(var {arg})"} for (node, param), arg in NODE_ARGUMENTS.items()
                   if node == spec.name]
        # no `name`: a node-name remap would rename every node of the process, its hidden inbox nodes too
        entry = {"pkg": spec.package, "exec": spec.name, "param": params}
        if spec.role in OPTIONAL:
            entry["if"] = f"$(var {OPTIONAL[spec.role]})"
        out.append({"node": entry})
    return out


def cell_launch() -> str:
    """launch/cell.launch.yaml."""
    body = {"launch": [*arguments(), *gates(), *nodes()]}
    return HEADER + yaml.safe_dump(body, sort_keys=False, width=120)


class _Dumper(yaml.SafeDumper):
    """Lists on one line, as parameter files write them."""


_Dumper.add_representer(list, lambda dumper, data: dumper.represent_sequence("tag:yaml.org,2002:seq", data,
                                                                             flow_style=True))


def up_parameters() -> dict[str, dict]:
    """What `irb1200 up` at its defaults gives each node beyond its own defaults (the recorder
    and the server in the graph), but for what the launch arguments set."""
    from . import up

    parser = ArgumentParser()
    up.add_commands(parser.add_subparsers())
    args = parser.parse_args(["up", "--bag", "", "--foxglove"])
    args.overrides = {}
    params = cell.node_parameters(args, Path(args.bag))
    return {node: {k: v for k, v in values.items() if (node, k) not in NODE_ARGUMENTS}
            for node, values in params.items()}


def parameters_file(spec, context, given: dict) -> str:
    """config/<node>.yaml: every parameter the node declares, at its default, or at what
    `irb1200 up` gives it (`given`)."""
    from rclpy.exceptions import ParameterUninitializedException

    from .interfaces import RCLPY_PARAMETERS
    from .standalone import standalone

    with standalone(spec, context) as (node, _):
        values = {}
        for name in sorted(node.list_parameters([], 0).names):
            try:
                value = node.get_parameter(name).value
            except ParameterUninitializedException:
                continue  # no default: the node's own "unset"
            if name not in RCLPY_PARAMETERS and (spec.name, name) not in NODE_ARGUMENTS:
                values[name] = given.get(name, list(value) if isinstance(value, list | tuple) else value)
    head = (f"# {spec.name}'s parameters in the cell (ros2 run {spec.package} {spec.name} --ros-args --params-file "
            f"THIS),\n# but those cell.launch.yaml's arguments set; written by `irb1200 launch-files`. "
            f"What each does: docs/interfaces.md.\n")
    return head + yaml.dump({spec.name: {"ros__parameters": values}}, Dumper=_Dumper, sort_keys=False, width=120)


def files(context) -> dict[str, str]:
    """{path in the package: text} of every file this writes."""
    out = {LAUNCH_FILE: cell_launch()}
    given = up_parameters()
    for spec in NODES:
        out[config_file(spec.name)] = parameters_file(spec, context, given[spec.name])
    return out


def run(args) -> int:
    with ros_context() as context:
        texts = files(context)
    for path, text in texts.items():
        target = Path(args.out) / path
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        print(target, file=sys.stderr)
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("launch-files", help="write the bringup package's launch/cell.launch.yaml and "
                                 "config/<node>.yaml from the node registry and the nodes")
    parser.add_argument("--out", default=f"ros2_ws/src/{PACKAGE}",
                        help=f"the package's source directory (default ros2_ws/src/{PACKAGE})")
    parser.set_defaults(func=run)

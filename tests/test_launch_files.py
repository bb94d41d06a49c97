"""The bringup package's launch/cell.launch.yaml and config/<node>.yaml against the registry and
the nodes: the launch file read with plain PyYAML (no `launch` needed), every node of the graph
in it with its package, executable, parameters file and the arguments that set its
parameters; the parameter files as rcl reads a --params-file."""

from __future__ import annotations

import re
from argparse import Namespace
from pathlib import Path

import pytest
import yaml
from irb1200_bringup import cell, launch_files
from irb1200_bringup.registry import NODES, RECORDER, SERVER, graph, start_gate
from irb1200_description import params

PACKAGE = Path(__file__).resolve().parents[1] / "ros2_ws" / "src" / "irb1200_bringup"
LAUNCH = PACKAGE / launch_files.LAUNCH_FILE
REGENERATE = "`irb1200 launch-files` writes them again"


def entries(kind: str) -> list[dict]:
    return [entry[kind] for entry in yaml.safe_load(LAUNCH.read_text())["launch"] if kind in entry]


def test_the_launch_file_is_what_the_generator_writes():
    assert LAUNCH.read_text(encoding="utf-8") == launch_files.cell_launch(), f"{LAUNCH.name} is stale: {REGENERATE}"


def test_every_node_of_the_graph_is_launched_from_its_package_with_its_parameters_file():
    launched = entries("node")
    assert [(n["pkg"], n["exec"]) for n in launched] == [(s.package, s.name) for s in graph(recorder=True, server=True)]
    optional = {"bag_recorder": "$(var record)", "foxglove_server": "$(var foxglove)"}
    assert {n["exec"]: n["if"] for n in launched if "if" in n} == optional
    assert {s.name for s in NODES if s.role in (RECORDER, SERVER)} == set(optional)
    for node in launched:
        assert node["param"][0] == {"from": f"$(var config_dir)/{node['exec']}.yaml"}
        assert (PACKAGE / "config" / f"{node['exec']}.yaml").is_file()
        assert "name" not in node  # a __node remap would rename the process's inbox nodes too


def test_every_parameter_an_argument_sets_is_one_irb1200_up_sets_from_an_option():
    declared = {arg["name"] for arg in entries("arg")} | {let["name"] for let in entries("let")}
    set_by_arguments = {}
    for node in entries("node"):
        for param in node["param"][1:]:
            (var,) = re.fullmatch(r"\$\(var (\w+)\)", param["value"]).groups()
            assert var in declared, f"{node['exec']}.{param['name']} takes $(var {var}), which nothing declares"
            set_by_arguments[node["exec"], param["name"]] = var
    assert set_by_arguments == launch_files.NODE_ARGUMENTS
    assert set(set_by_arguments) <= set(cell.RESERVED)
    assert {arg["name"] for arg in entries("arg")} == {
        "config_dir", "load", "payload_mass", "payload_com", "payload_inertia", "controller", "real_time_factor",
        "parts", "part_masses", "record", "bag", "foxglove", "foxglove_port"}


def test_the_plants_start_gate_is_the_registrys_for_each_graph_the_arguments_make():
    gates = {let.get("if", ""): yaml.safe_load(let["value"]) for let in entries("let") if let["name"] == "start_gate"}

    def gate(recorder: bool, server: bool) -> list[str]:
        return [f"{topic}={n}" for topic, n in start_gate(graph(recorder=recorder, server=server)).items()]

    assert gates == {"": gate(False, False), "$(var record)": gate(True, False), "$(var foxglove)": gate(False, True),
                     "$(and $(var record) $(var foxglove))": gate(True, True)}


def test_each_load_the_launch_takes_is_irb1200_ups():
    (load,) = [arg for arg in entries("arg") if arg["name"] == "load"]
    assert [c["value"] for c in load["choice"]] == [cell.WORKPIECE, *params.load().payload.example_loads]
    for name in [c["value"] for c in load["choice"]]:
        truth = cell.true_load(Namespace(load=name, payload_mass=None, payload_com=None, payload_inertia=None))
        for key, expected in (("mass", truth.mass), ("com", truth.com.tolist()), ("inertia", truth.inertia_values())):
            values = [let for let in entries("let") if let["name"] == f"load_payload_{key}"
                      and let.get("if", f"$(equals $(var load) {name})") == f"$(equals $(var load) {name})"]
            assert yaml.safe_load(values[-1]["value"]) == expected, (name, key)


@pytest.mark.ros
def test_the_parameter_files_are_the_nodes_own_and_rcl_reads_them(ros_env):
    """Each checked-in config/<node>.yaml is what the generator writes, and a node made with it
    as its --params-file has every value it holds."""
    import rclpy
    from irb1200_bringup.standalone import standalone

    context = rclpy.Context()
    rclpy.init(context=context, domain_id=int(ros_env["ROS_DOMAIN_ID"]))
    try:
        written = launch_files.files(context)
    finally:
        rclpy.shutdown(context=context)
    for spec in NODES:
        path = launch_files.config_file(spec.name)
        assert (PACKAGE / path).read_text(encoding="utf-8") == written[path], f"{path} is stale: {REGENERATE}"
        values = yaml.safe_load(written[path])[spec.name]["ros__parameters"]
        context = rclpy.Context()
        rclpy.init(args=["--ros-args", "--params-file", str(PACKAGE / path)], context=context,
                   domain_id=int(ros_env["ROS_DOMAIN_ID"]))
        try:
            with standalone(spec, context) as (node, _):
                held = {name: node.get_parameter(name).value for name in values}
        finally:
            rclpy.shutdown(context=context)
        assert {k: list(v) if isinstance(v, list | tuple) else v for k, v in held.items()} == values, spec.name


def test_the_laws_the_command_line_and_the_launch_files_offer_are_the_sequencers():
    """The command line's and the launch files' default law is the sequencer's, and every law
    they offer is one."""
    from irb1200_bringup.cli import build_parser
    from irb1200_control.law_names import LAWS
    from irb1200_tasks.goals import DEFAULT_CONTROLLER

    for command in ("up", "mission"):
        assert build_parser().parse_args([command]).controller == DEFAULT_CONTROLLER
    assert set(cell.CONTROLLERS) <= set(LAWS)
    controller = next(arg for arg in entries("arg") if arg["name"] == "controller")
    assert controller["default"] == DEFAULT_CONTROLLER
    assert [c["value"] for c in controller["choice"]] == list(cell.CONTROLLERS)

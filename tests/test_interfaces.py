"""docs/interfaces.md and the node registry against the nodes themselves: every node is made
in this process (as `ros2 run` makes it, nothing spun) and read back through rclpy's graph
and parameter API."""

from __future__ import annotations

from pathlib import Path

import pytest
from irb1200_bringup import interfaces
from irb1200_bringup.registry import BY_NAME, NODES, PLAYER, RECORDER
from irb1200_bringup.standalone import standalone
from irb1200_plumbing.common import CLOCK

pytestmark = pytest.mark.ros
DOC = Path(__file__).resolve().parents[1] / "docs" / "interfaces.md"
DESIGN_PAGE = Path(__file__).resolve().parents[1] / "docs" / "design.md"


def test_the_interfaces_page_is_what_the_nodes_declare(ros_context):
    assert DOC.read_text(encoding="utf-8") == interfaces.markdown(ros_context), (
        "docs/interfaces.md differs from the nodes: `irb1200 interfaces --out docs/interfaces.md`")


def test_the_design_draws_the_registrys_graph():
    """docs/design.md's node graph is the registry's, every node and every writer-reader link."""
    graph = interfaces.mermaid()
    assert f"```mermaid\n{graph}```" in DESIGN_PAGE.read_text(encoding="utf-8"), (
        "docs/design.md's graph differs from the registry: paste `irb1200 interfaces --graph`")
    for node in NODES:
        assert f'    {node.name}["{node.name}' in graph
    assert 'plant_simulator -->|"/joint_states"| encoder_quantizer' in graph
    assert 'joint_controller -->|"/joint_commands"| plant_simulator' in graph


@pytest.mark.parametrize("spec", [n for n in NODES if n.role != RECORDER], ids=lambda n: n.name)
def test_the_registry_names_the_topics_each_node_reads_and_writes(ros_context, spec):
    found = interfaces.describe(spec, ros_context)
    reads = {topic for topic, _, _ in found["reads"]} - {CLOCK}  # the sim-time clock's own reader
    assert reads == set(spec.reads)
    assert {topic for topic, _, _ in found["writes"]} == set(spec.writes)


def test_every_parameter_has_a_description(ros_context):
    for spec in (*NODES, PLAYER):
        for name, _, _, _, description in interfaces.describe(spec, ros_context)["params"]:
            assert description.strip(), f"{spec.name}: parameter {name} has no description"


def another_value(value):
    """A value of the same parameter type, different from `value`."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, int | float):
        return value + 1
    if isinstance(value, str):
        return value + "x"
    return [*value, value[0] if len(value) else "/x"]


@pytest.mark.parametrize("spec", [*NODES, PLAYER], ids=lambda n: n.name)
def test_a_parameter_read_only_at_start_refuses_a_set_at_run_time_and_keeps_its_value(ros_context, spec):
    """No parameter silently does nothing: one the node reads only at start is read-only,
    and a run-time set (ros2 param set, Foxglove, a sweep's client) gets the reason back."""
    from rclpy.parameter import Parameter

    with standalone(spec, ros_context) as (node, _):
        for name, kind, value, when, _ in interfaces.parameters(node):
            if when != "at start":
                continue
            if value == "(unset)":  # declared by type only (a topic list): any value of it
                assert kind == "string[]", name
                attempt = Parameter(name, Parameter.Type.STRING_ARRAY, ["/elsewhere"])
            else:
                before = node.get_parameter(name)
                attempt = Parameter(name, before.type_, another_value(before.value))
            result = node.set_parameters([attempt])[0]
            assert not result.successful and "read-only" in result.reason, (name, result)
            if value != "(unset)":
                assert node.get_parameter(name).value == before.value


def test_every_gain_the_controller_applies_at_once_reaches_the_running_segment(ros_context):
    """Each of the joint controller's at-once gains, set while a segment that names none
    runs, is the segment's gain from that tick on."""
    import numpy as np
    from irb1200_control.laws import GAIN_NAMES
    from irb1200_control.nodes.joint_controller import JointControllerNode
    from irb1200_plumbing.cdr import joint_state_head, write_joint_state, write_joint_trajectory
    from rclpy.parameter import Parameter

    changed = {"law": "torque", "rate_gain": 61.0, "rate_feedforward": True, "kp": 2401.0, "kd": 98.0,
               "torque_joints": 6, "force_reference": 4.5, "force_ramp": 0.25, "force_kp": 1.5, "force_ki": 25.0,
               "normal_damping": 35.0, "approach_speed": 0.004, "contact_threshold": 0.3}
    assert set(changed) == set(GAIN_NAMES)
    node = JointControllerNode(context=ros_context)
    node.cmd_pub = type("Commands", (), {"publish": staticmethod(lambda data, fields=None: None)})()
    try:
        rest = np.zeros((50, 6))
        node.on_trajectory(write_joint_trajectory(0, node.joint_names, node.dt_ns, rest, rest, rest))
        node.on_state(write_joint_state(0, joint_state_head(node.joint_names), [0.0] * 6))
        for name, value in changed.items():
            assert getattr(node.core.reference.gains, name) != value
            assert node.set_parameters([Parameter(name, value=value)])[0].successful, name
            assert getattr(node.core.reference.gains, name) == value, name
    finally:
        node.destroy_node()


def test_the_sequencers_default_controller_is_the_law_of_the_goals_after_it_and_refuses_what_is_no_law(ros_context):
    """`default_controller` (irb1200 up --controller, the cell launch's `controller`): a goal
    that names no controller runs under it, one that names its own keeps it, and a set that
    is no law is refused with the reason and changes nothing."""
    from rclpy.parameter import Parameter

    with standalone(BY_NAME["task_sequencer"], ros_context) as (node, _):
        assert node.parse("mission").controller == "torque"
        assert node.set_parameters([Parameter("default_controller", value="rate")])[0].successful
        assert node.parse("mission").controller == "rate"
        assert node.parse('{"task": "pick"}').controller == "rate"
        assert node.parse('{"task": "pick", "controller": "angle"}').controller == "angle"
        result = node.set_parameters([Parameter("default_controller", value="stiff")])[0]
        assert not result.successful and "'stiff' is no law" in result.reason
        assert node.get_parameter("default_controller").value == "rate"

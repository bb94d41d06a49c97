"""docs/interfaces.md and the node registry against the nodes themselves: every node is made
in this process (as `ros2 run` makes it, nothing spun) and read back through rclpy's graph
and parameter API."""

from __future__ import annotations

from pathlib import Path

import pytest
from irb1200_bringup import interfaces
from irb1200_bringup.registry import NODES, RECORDER
from irb1200_control.nodes.common import CLOCK

pytestmark = pytest.mark.ros
DOC = Path(__file__).resolve().parents[1] / "docs" / "interfaces.md"


def test_the_interfaces_page_is_what_the_nodes_declare(ros_context):
    assert DOC.read_text(encoding="utf-8") == interfaces.markdown(ros_context), (
        "docs/interfaces.md differs from the nodes: `irb1200 interfaces --out docs/interfaces.md`")


@pytest.mark.parametrize("spec", [n for n in NODES if n.role != RECORDER], ids=lambda n: n.name)
def test_the_registry_names_the_topics_each_node_reads_and_writes(ros_context, spec):
    found = interfaces.describe(spec, ros_context)
    reads = {topic for topic, _, _ in found["reads"]} - {CLOCK}  # the sim-time clock's own reader
    assert reads == set(spec.reads)
    assert {topic for topic, _, _ in found["writes"]} == set(spec.writes)


def test_every_parameter_has_a_description(ros_context):
    for spec in (*NODES, interfaces.PLAYER):
        for name, _, _, description in interfaces.describe(spec, ros_context)["params"]:
            assert description.strip(), f"{spec.name}: parameter {name} has no description"

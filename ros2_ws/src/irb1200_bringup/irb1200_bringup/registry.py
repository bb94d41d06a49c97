"""The work cell's graph, once: every node with its package, its class (to run it in one
process), its part of the graph, and the topics it reads and writes.

The executables are the packages' console scripts of the same names (setup.py, where
`ros2 run` and pip find them); the plant's start gate (`start_gate`) and docs/interfaces.md
(`irb1200 interfaces`) come from here, and tests/test_interfaces.py checks this table
against the topics the nodes really subscribe to and publish.
"""

from __future__ import annotations

import importlib
from collections import Counter
from dataclasses import dataclass

from irb1200_plumbing.topics import (
    CELL_MARKERS,
    CLOCK,
    ENCODER_STATES,
    FORCE_REFERENCE,
    FT_WRENCH,
    GRIPPER_COMMAND,
    JOINT_COMMANDS,
    JOINT_STATES,
    PAYLOAD_ESTIMATE,
    PAYLOAD_INERTIA,
    PAYLOAD_MASS,
    PAYLOAD_STATUS,
    PLANT_STATUS,
    REFERENCE,
    ROBOT_DESCRIPTION,
    TASK_GOAL,
    TASK_STATUS,
    TF,
    TF_STATIC,
    TRAJECTORY,
)

CHAIN, TASKS, VIEW, RECORDER, SERVER, CLIENT = "chain", "tasks", "view", "recorder", "server", "client"


@dataclass(frozen=True)
class GraphNode:
    name: str  # the node's name, and its executable's
    node_class: str  # "module:Class"; empty for a client outside the registry's packages
    role: str  # CHAIN: the lockstep chain; TASKS: the rest of the mission; VIEW: the 3-D view;
    # RECORDER: the bag; SERVER: the live view's server (only when asked for)
    reads: tuple[str, ...] = ()  # topics it subscribes to (its sim-time clock's /clock aside)
    writes: tuple[str, ...] = ()
    bus: bool = True  # takes `intra_process` in one process (it reads or writes the bus's streams)

    @property
    def package(self) -> str:
        return self.node_class.split(".", 1)[0]

    @property
    def module(self) -> str:
        return self.node_class.split(":", 1)[0]

    def load(self) -> type:
        """The node's class (imported now: ROS message code comes with it)."""
        module, _, name = self.node_class.partition(":")
        return getattr(importlib.import_module(module), name)


NODES = (
    GraphNode("plant_simulator", "irb1200_control.nodes.plant_simulator:PlantSimulator", CHAIN,
              reads=(JOINT_COMMANDS, GRIPPER_COMMAND),
              writes=(CLOCK, JOINT_STATES, FT_WRENCH, PLANT_STATUS)),
    GraphNode("encoder_quantizer", "irb1200_control.nodes.encoder_quantizer:EncoderQuantizer", CHAIN,
              reads=(JOINT_STATES,), writes=(ENCODER_STATES,)),
    GraphNode("joint_controller", "irb1200_control.nodes.joint_controller:JointControllerNode", CHAIN,
              reads=(ENCODER_STATES, FT_WRENCH, TRAJECTORY, PAYLOAD_INERTIA, FORCE_REFERENCE),
              writes=(JOINT_COMMANDS, REFERENCE)),
    GraphNode("payload_estimator", "irb1200_control.nodes.payload_estimator:PayloadEstimatorNode", TASKS,
              reads=(ENCODER_STATES, JOINT_COMMANDS, TRAJECTORY, TASK_STATUS),
              writes=(PAYLOAD_MASS, PAYLOAD_ESTIMATE, PAYLOAD_STATUS, PAYLOAD_INERTIA)),
    GraphNode("task_sequencer", "irb1200_tasks.nodes.task_sequencer:TaskSequencer", TASKS,
              reads=(JOINT_STATES, TASK_GOAL, PLANT_STATUS, PAYLOAD_STATUS),
              writes=(TRAJECTORY, GRIPPER_COMMAND, TASK_STATUS)),
    GraphNode("state_publisher", "irb1200_control.nodes.state_publisher:StatePublisher", VIEW,
              reads=(JOINT_STATES, PLANT_STATUS), writes=(ROBOT_DESCRIPTION, TF_STATIC, TF)),
    GraphNode("cell_markers", "irb1200_control.nodes.cell_markers:CellMarkers", VIEW,
              reads=(PLANT_STATUS,), writes=(CELL_MARKERS,), bus=False),
    # reads every topic it discovers; the start gate counts it on each topic the graph writes
    GraphNode("bag_recorder", "irb1200_bag.nodes.bag_recorder:BagRecorder", RECORDER),
    # serves every topic it discovers to Foxglove; writes what its clients publish (/task_goal)
    GraphNode("foxglove_server", "irb1200_foxglove.nodes.foxglove_server:FoxgloveServer", SERVER),
)
BY_NAME = {node.name: node for node in NODES}
# beside the graph: the player of recorded bags
PLAYER = GraphNode("bag_player", "irb1200_bag.nodes.bag_player:BagPlayer", "tool")
# the mission CLI's own node: it sends the goal and follows the statuses
MISSION_CLIENT = GraphNode("irb1200_mission", "", CLIENT, reads=(TASK_STATUS,), writes=(TASK_GOAL,))


def graph(view: bool = True, recorder: bool = True, server: bool = False) -> list[GraphNode]:
    """The graph's nodes in start order: the chain, the tasks, the view, the recorder, the
    live view's server."""
    return [n for n in NODES if (view or n.role != VIEW) and (recorder or n.role != RECORDER)
            and (server or n.role != SERVER)]


def start_gate(nodes: list[GraphNode]) -> dict[str, int]:
    """The plant's `wait_for_subscribers` (as TOPIC=N entries): every topic the nodes write,
    with as many readers as the nodes have on it (a recorder and a live view's server among
    them read each), so no reader the graph has misses what it publishes from its first tick
    on — and a reader of everything is never taken for one the gate waits for."""
    readers = Counter(topic for node in nodes for topic in node.reads)
    everything = sum(node.role in (RECORDER, SERVER) for node in nodes)
    written = dict.fromkeys(topic for node in nodes for topic in node.writes)  # in order, once each
    return {topic: n for topic in written if (n := readers[topic] + everything)}

"""The cell's graph as the options of `irb1200 mission` and `irb1200 up` make it: which nodes
run (registry.graph), the load the plant carries, and each node's parameters: the plant's
start gate (registry.start_gate) among them, so a recording starts at tick 0 every time.
"""

from __future__ import annotations

import sys
import threading
from pathlib import Path

from irb1200_description import params as params_mod
from irb1200_description.load import Load, LoadError
from irb1200_plumbing.topics import TASK_GOAL
from irb1200_tasks.goals import DEFAULT_CONTROLLER

from . import launcher
from .client import Progress, make_client_node
from .registry import MISSION_CLIENT, GraphNode, graph, start_gate

CONTROLLERS = ("angle", "rate", "torque")  # the laws a goal may name on the command line and in the launch files
# node parameters the mission sets from its own options (a --set of one is refused)
RESERVED = {
    ("task_sequencer", "default_controller"): "--controller",
    ("plant_simulator", "payload_mass"): "--payload-mass",
    ("plant_simulator", "payload_com"): "--payload-com",
    ("plant_simulator", "payload_inertia"): "--payload-inertia",
    ("plant_simulator", "belt_friction"): "--belt-friction",
    ("plant_simulator", "real_time_factor"): "--real-time-factor",
    ("plant_simulator", "wait_for_subscribers"): "nothing (the mission's start gate)",
    ("plant_simulator", "parts"): "--parts",
    ("plant_simulator", "part_masses"): "--part-masses",
    ("joint_controller", "law"): "--controller",
    ("joint_controller", "rate_gain"): "nothing (a mission's tasks name it: tasks.rate_gain in the config)",
    ("joint_controller", "segment_gains"): "nothing (the task sequencer names each segment's gains)",
    ("joint_controller", "payload_mass"): "--payload-model",
    ("joint_controller", "payload_com"): "--payload-model",
    ("joint_controller", "payload_inertia"): "--payload-model",
    ("bag_recorder", "output"): "--bag",
    ("foxglove_server", "port"): "--foxglove PORT",
}
FOXGLOVE_PORT = 8765  # Foxglove's own default


def graph_nodes(args) -> list[GraphNode]:
    return graph(view=args.view, recorder=args.bag is not None, server=args.foxglove is not None)


WORKPIECE = "workpiece"  # --load's name for the config's own cylinder


def true_load(args) -> Load:
    """The plant's workpiece: --load's (the config's cylinder or one of its example loads),
    then --payload-mass/--payload-com/--payload-inertia over it (the cylinder's inertia scaled
    with a given mass); LoadError if no body has it."""
    payload = params_mod.load().payload
    name = args.load or WORKPIECE
    if name != WORKPIECE and name not in payload.example_loads:
        raise LoadError(f"no load {name!r} in the config (loads: {', '.join([WORKPIECE, *payload.example_loads])})")
    if name == WORKPIECE:
        base = payload.load(args.payload_mass)
    else:
        base = payload.example_load(name)
        if args.payload_mass is not None:
            base = Load(float(args.payload_mass), base.com, base.inertia)
    com = base.com if args.payload_com is None else args.payload_com
    inertia = base.inertia_values() if args.payload_inertia is None else args.payload_inertia
    return Load.from_values(base.mass, com, inertia).checked()


def node_parameters(args, bag: Path) -> dict[str, dict]:
    gate = start_gate([*graph_nodes(args), MISSION_CLIENT])
    plant = {"real_time_factor": float(args.real_time_factor),
             "wait_for_subscribers": [f"{topic}={n}" for topic, n in gate.items()]}
    load = true_load(args)
    plant.update(payload_mass=load.mass, payload_com=load.com.tolist(), payload_inertia=load.inertia_values())
    if args.belt_friction is not None:
        plant["belt_friction"] = float(args.belt_friction)
    if args.parts is not None:
        plant["parts"] = int(args.parts)
    if args.part_masses:
        plant["part_masses"] = [float(m) for m in args.part_masses]
    params: dict[str, dict] = {node.name: {} for node in graph_nodes(args)}
    params["plant_simulator"] = plant
    params["task_sequencer"] = {"default_controller": args.controller}
    if bag is not None:
        params["bag_recorder"] = {"output": str(bag), "use_sim_time": True}
    if args.foxglove is not None:
        params["foxglove_server"] = {"port": int(args.foxglove)}
    for node, values in args.overrides.items():
        params[node].update(values)
    return params


def goal_readers(args) -> int:
    """How many readers /task_goal has in the mission's graph, the recorder among them."""
    return start_gate([*graph_nodes(args), MISSION_CLIENT])[TASK_GOAL]


def output_directories(args, command: str) -> bool:
    """Make the bag's parent and the log directory; False, said on stderr, when the bag
    directory exists already (a bag is never written over)."""
    if args.bag is not None and Path(args.bag).exists():
        print(f"{command}: bag directory {args.bag} already exists", file=sys.stderr)
        return False
    if args.bag is not None:
        Path(args.bag).parent.mkdir(parents=True, exist_ok=True)
    if args.log_dir:
        Path(args.log_dir).mkdir(parents=True, exist_ok=True)
    return True


def add_graph_options(parser, real_time_factor: float) -> None:
    """The options of the graph itself, shared by `irb1200 mission` and `irb1200 up`."""
    # the names are checked with the load (true_load): reading the config here would cost
    # every sub-command of the CLI its start-up and its warnings
    parser.add_argument("--load", default=WORKPIECE, metavar="NAME",
                        help=f"the workpiece the plant carries: {WORKPIECE} (the config's cylinder) or one of the "
                             "config's payload.example_loads (--payload-mass/--payload-com/--payload-inertia change "
                             "it further)")
    parser.add_argument("--controller", choices=CONTROLLERS, default=DEFAULT_CONTROLLER,
                        help="the control law of goals that name none (the task sequencer's default_controller; "
                             f"default {DEFAULT_CONTROLLER})")
    parser.add_argument("--payload-mass", type=float, help="true workpiece mass on the plant, kg (default: config)")
    parser.add_argument("--payload-com", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        help="true workpiece COM in tool0, m (default: config)")
    parser.add_argument("--payload-inertia", type=float, nargs=6, metavar=("IXX", "IYY", "IZZ", "IXY", "IXZ", "IYZ"),
                        help="true workpiece inertia about its COM, tool0 axes, kg m^2 (default: the config's "
                             "cylinder, scaled with --payload-mass)")
    parser.add_argument("--belt-friction", type=float, help="belt friction coefficient on the plant (default: config)")
    parser.add_argument("--parts", type=int, metavar="N",
                        help="parts in the input tray (default: config); `irb1200 mission --parts N` runs the "
                             "cycle: each part picked, lasered, polished and placed on the output tray")
    parser.add_argument("--part-masses", type=float, nargs="+", metavar="KG",
                        help="true masses of the first parts, kg (0: the workpiece's): an odd part in a batch")
    parser.add_argument("--real-time-factor", type=float, default=real_time_factor,
                        help=f"sim seconds per wall second; 0 = as fast as possible (default {real_time_factor:g})")
    parser.add_argument("--inprocess", action="store_true", help="all nodes in this process on one executor")
    parser.add_argument("--no-view", dest="view", action="store_false",
                        help="leave out the 3-D view's nodes (state_publisher, cell_markers)")
    parser.add_argument("--no-pin", dest="pin", action="store_false",
                        help="do not pin the lockstep chain to one CPU and the other nodes to the others")
    parser.add_argument("--log-dir", help="write each node's output to DIR/<node>.log")
    parser.add_argument("--set", action="append", default=[], metavar="NODE.PARAM=VALUE",
                        help="set any node's parameter (repeatable; the value read as YAML, e.g. "
                             "--set encoder_quantizer.resolution_deg=0.05 --set joint_controller.kp=1600)")
    parser.add_argument("--foxglove", type=int, nargs="?", const=FOXGLOVE_PORT, metavar="PORT",
                        help=f"serve the graph to Foxglove on ws://127.0.0.1:PORT (default {FOXGLOVE_PORT}): "
                             "the foxglove_server node")



def run(args, bag: Path | None, progress: Progress, stop: threading.Event, goal: str | None) -> None:
    """The graph the options make, with the mission's client node sending `goal` (if any),
    until `stop`."""
    readers = goal_readers(args)
    launcher.run(graph_nodes(args), node_parameters(args, bag), lambda: make_client_node(progress, goal, readers),
                 stop, inprocess=args.inprocess, pin=args.pin, log_dir=Path(args.log_dir) if args.log_dir else None,
                 on_exit=progress.node_exited)


def foxglove_hint(port: int) -> str:
    """How to watch the graph: the address and the layout file."""
    from irb1200_description.params import share_dir

    layout = share_dir("irb1200_foxglove") / "layouts" / "irb1200_cell.json"
    return (f"Foxglove: Open connection -> Foxglove WebSocket -> ws://localhost:{port}; "
            f"Layout -> Import from file: {layout}")

"""`irb1200 mission`: start the whole graph, record it, run the mission, shut down.

Every node runs as its own process (the executables `ros2 run` starts), or with
--inprocess all in this process on one executor, the 1 kHz streams on the intra-process
bus (the recorder too: it serializes them itself). The nodes are the registry's
(registry.py). The plant does not tick until every topic the graph writes has all its
readers, the bag recorder among them (registry.start_gate), so a recording starts at tick 0
every time; the exit code is 0 only when the mission succeeded.

On a machine with two CPUs or more the lockstep chain (plant, encoder, controller: three
hops a tick, one after the other) is pinned to one CPU and everything else to the others
(--no-pin leaves the scheduler alone): handing a message to a process on the same core is
much cheaper than waking one on another, and the chain never waits for a core the recorder holds.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from irb1200_description import params as params_mod
from irb1200_description.load import Load, LoadError
from irb1200_plumbing.common import TASK_GOAL

from . import overrides
from .registry import BY_NAME, CHAIN, MISSION_CLIENT, RECORDER, SERVER, TASKS, VIEW, GraphNode, graph, start_gate

FINAL_STATES = ("succeeded", "failed", "rejected")
EXIT_INTERRUPTED = 130
# node parameters the mission sets from its own options (a --set of one is refused)
RESERVED = {
    ("plant_simulator", "payload_mass"): "--payload-mass",
    ("plant_simulator", "payload_com"): "--payload-com",
    ("plant_simulator", "payload_inertia"): "--payload-inertia",
    ("plant_simulator", "belt_friction"): "--belt-friction",
    ("plant_simulator", "real_time_factor"): "--real-time-factor",
    ("plant_simulator", "wait_for_subscribers"): "nothing (the mission's start gate)",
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
# in one process on a pinned executor: the option that puts a node's own threads or process
# (the bag's writing, the WebSocket server's) on the other CPUs
OFF_CHAIN_CPUS = {RECORDER: "writer_cpus", SERVER: "server_cpus"}


@dataclass
class MissionResult:
    state: str = "unknown"
    reason: str = ""
    statuses: list[dict] = field(default_factory=list)
    wall_time: float = 0.0
    sim_time: float = 0.0


def executable(name: str) -> str:
    """The console script next to this Python (pip install), else the colcon install's."""
    beside = Path(sys.executable).parent / name
    if beside.is_file():
        return str(beside)
    pkg = BY_NAME[name].package
    for prefix in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        candidate = Path(prefix) / "lib" / pkg / name
        if prefix and candidate.is_file():
            return str(candidate)
    found = shutil.which(name)
    if not found:
        raise FileNotFoundError(f"executable {name} not found (is the workspace installed?)")
    return found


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
    params: dict[str, dict] = {node.name: {} for node in graph_nodes(args)}
    params["plant_simulator"] = plant
    if bag is not None:
        params["bag_recorder"] = {"output": str(bag), "use_sim_time": True}
    if args.foxglove is not None:
        params["foxglove_server"] = {"port": int(args.foxglove)}
    for node, values in args.overrides.items():
        params[node].update(values)
    return params


def _yaml(value) -> str:
    """A parameter value as `-p NAME:=VALUE` takes it (YAML): every digit of a float kept, a
    list's strings quoted (rcl reads a list of unquoted strings as one string); a string
    outside a list goes as it is: it is YAML text already."""
    if isinstance(value, list):
        return "[" + ",".join("'" + v.replace("'", "''") + "'" if isinstance(v, str) else _yaml(v)
                              for v in value) + "]"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return repr(value)
    return str(value)


def ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for key, value in params.items():
        out += ["-p", f"{key}:={_yaml(value)}"]
    return out


def options_record(args) -> dict:
    """Every option the mission ran with, and its --set values as NODE.PARAM: value."""
    record = {key: getattr(args, key) for key in (
        "controller", "load", "payload_mass", "payload_com", "payload_inertia", "payload_model", "belt_friction",
        "real_time_factor", "inprocess", "view", "pin", "foxglove")}
    record["set"] = {f"{node}.{name}": value for node, values in args.overrides.items()
                     for name, value in values.items()}
    return record


def goal_readers(args) -> int:
    """How many readers /task_goal has in the mission's graph, the recorder among them."""
    return start_gate([*graph_nodes(args), MISSION_CLIENT])[TASK_GOAL]


def goal_text(args) -> str:
    goal = {"task": "mission", "controller": args.controller}
    model = args.payload_model
    if model is not None:
        goal["payload"] = model if model in ("estimate", "none") else float(model)
    return json.dumps(goal)


class Progress:
    """Status lines on the terminal and the final result; with `task`, the end of that task's
    goal ends the run."""

    def __init__(self, done: threading.Event, stream=sys.stdout, task: str | None = "mission"):
        self.stream = stream
        self.result = MissionResult()
        self.done = done
        self.task = task
        self.start = time.monotonic()

    def on_status(self, status: dict) -> None:
        self.result.statuses.append(status)
        elapsed = time.monotonic() - self.start
        stamp = float(status.get("stamp", 0.0))
        reason = f" ({status['reason']})" if status.get("reason") else ""
        rtf = stamp / elapsed if elapsed > 0 else 0.0
        print(
            f"[{elapsed:6.1f} s wall | sim {stamp:7.3f} s | x{rtf:4.2f}] "
            f"{status.get('task')}: {status.get('state')}{reason}",
            file=self.stream,
            flush=True,
        )
        if self.task is not None and status.get("task") == self.task and status.get("state") in FINAL_STATES:
            self.result.state = status["state"]
            self.result.reason = status.get("reason", "")
            self.result.sim_time = stamp
            self.result.wall_time = elapsed
            self.done.set()


def make_client_node(progress: Progress, goal: str | None, goal_readers: int, **node_options):
    """A node that sends the goal (if any) once its `goal_readers` listen (the sequencer, the
    recorder), and follows /task_status."""
    from irb1200_plumbing.common import EVENT_QOS, TASK_GOAL, TASK_STATUS
    from rclpy.node import Node
    from std_msgs.msg import String

    class MissionClient(Node):
        def __init__(self):
            super().__init__(MISSION_CLIENT.name, **node_options)
            self.goal_pub = self.create_publisher(String, TASK_GOAL, EVENT_QOS)
            self.create_subscription(String, TASK_STATUS, self.on_status, EVENT_QOS)
            self.sent = goal is None
            self.create_timer(0.05, self.send_when_ready)

        def send_when_ready(self) -> None:
            if not self.sent and self.goal_pub.get_subscription_count() >= goal_readers:
                self.goal_pub.publish(String(data=goal))
                self.sent = True

        def on_status(self, msg: String) -> None:
            try:
                progress.on_status(json.loads(msg.data))
            except (ValueError, TypeError):
                self.get_logger().warning(f"unreadable status {msg.data[:80]!r}")

    return MissionClient()


def cpu_sets(pin: bool) -> tuple[set[int], set[int]] | None:
    """(the chain's CPU, everyone else's) when pinning applies: at least two CPUs to use."""
    cpus = sorted(os.sched_getaffinity(0))
    if not pin or len(cpus) < 2:
        return None
    return {cpus[0]}, set(cpus[1:])


def start_process(name: str, params: dict, log_dir: Path | None, cpus: set[int] | None) -> subprocess.Popen:
    out = open(log_dir / f"{name}.log", "w") if log_dir else subprocess.DEVNULL  # noqa: SIM115
    # the affinity is set in the child before it starts, so every thread it makes inherits it
    pin = (lambda: os.sched_setaffinity(0, cpus)) if cpus else None
    return subprocess.Popen([executable(name), *ros_args(params[name])], stdout=out, stderr=out, preexec_fn=pin)


def stop_processes(procs: dict[str, subprocess.Popen]) -> None:
    """Producers first so the recorder sees everything, the recorder last."""
    def named(role: str) -> list[str]:
        return [node.name for node in graph(server=True) if node.role == role]

    for name in [*reversed(named(TASKS)), *reversed(named(CHAIN)), *named(VIEW), *named(SERVER), *named(RECORDER)]:
        proc = procs.get(name)
        if proc and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()


def run_separate(args, bag: Path | None, progress: Progress, stop: threading.Event, goal: str | None) -> int:
    import rclpy
    from irb1200_plumbing.common import spin_nodes, use_discovery_profile

    use_discovery_profile()  # for this process and the node processes it starts
    params = node_parameters(args, bag)
    pinning = cpu_sets(args.pin)
    procs: dict[str, subprocess.Popen] = {}
    log_dir = Path(args.log_dir) if args.log_dir else None
    try:
        for node in graph_nodes(args):
            cpus = (pinning[0] if node.role == CHAIN else pinning[1]) if pinning else None
            procs[node.name] = start_process(node.name, params, log_dir, cpus)
        if pinning:
            os.sched_setaffinity(0, pinning[1])
        rclpy.init(signal_handler_options=_no_signal_handlers())
        client = make_client_node(progress, goal, goal_readers(args))
        watcher = threading.Thread(target=_watch, args=(procs, progress, stop), daemon=True)
        watcher.start()
        spin_nodes([client], stop)
        client.destroy_node()
    finally:
        stop_processes(procs)
        if rclpy.ok():
            rclpy.shutdown()
    return 0


def run_inprocess(args, bag: Path | None, progress: Progress, stop: threading.Event, goal: str | None) -> int:
    import rclpy
    from irb1200_plumbing.common import spin_nodes, use_discovery_profile
    from irb1200_plumbing.intra import IntraProcess
    from rclpy.parameter import Parameter

    use_discovery_profile()
    params = node_parameters(args, bag)
    saved_affinity = os.sched_getaffinity(0)
    pinning = cpu_sets(args.pin)
    if pinning:
        os.sched_setaffinity(0, pinning[0])  # one executor: one core; DDS's threads stay near it
    rclpy.init(signal_handler_options=_no_signal_handlers())
    nodes, recorders = [], []
    bus = IntraProcess()  # the 1 kHz streams between these nodes skip DDS
    try:
        for spec in graph_nodes(args):
            overrides = [Parameter(k, value=v) for k, v in params[spec.name].items()]
            options = {"intra_process": bus} if spec.bus else {}
            if spec.role in OFF_CHAIN_CPUS and pinning:
                options[OFF_CHAIN_CPUS[spec.role]] = pinning[1]
            nodes.append(spec.load()(parameter_overrides=overrides, **options))
            if spec.role == RECORDER:
                recorders.append(nodes[-1])
        bus.attach(nodes[0])  # before the first spin: nothing is published on the bus until then
        bus.share_clock(nodes)
        nodes.append(make_client_node(progress, goal, goal_readers(args)))
        spin_nodes(nodes, stop, drain=True)  # the recorder gets what the last callbacks published
    finally:
        for node in reversed(nodes):
            if node in recorders:
                node.close()  # finalize the bag
            node.destroy_node()
        rclpy.shutdown()
        os.sched_setaffinity(0, saved_affinity)
    return 0


def _no_signal_handlers():
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO


def _watch(procs: dict, progress: Progress, stop: threading.Event) -> None:
    """A node process that dies ends the mission."""
    while not stop.is_set():
        for name, proc in procs.items():
            if proc.poll() is not None:
                progress.result.state = "failed"
                progress.result.reason = f"{name} exited with code {proc.returncode}"
                stop.set()
                return
        time.sleep(0.1)


def summary_table(data: dict) -> str:
    """The closing summary: per segment tracking, then the task figures."""
    lines = [f"{'segment':30s} {'law':7s} {'RMS err j1-3 (deg)':>24s} {'max err j1-3 (deg)':>24s}"]
    for seg in data.get("segments", []):
        t = seg["tracking_after_50ms"]
        if not t.get("samples"):
            continue
        rms = " ".join(f"{x:7.3f}" for x in t["rms_deg"][:3])
        worst = " ".join(f"{x:7.3f}" for x in t["max_deg"][:3])
        lines.append(f"{seg['label']:30s} {seg['law']:7s} {rms:>24s} {worst:>24s}")
    if "grip" in data:
        g = data["grip"]
        lines.append(f"grip pose error: {g['position_error_mm']:.3f} mm, {g['angle_error_deg']:.3f} deg")
    if "payload" in data:
        p = data["payload"]
        lines.append(f"payload estimate: {p['mass']:.4f} +- {p['mass_std']:.4f} kg")
    if "truth" in data.get("load", {}):
        d = data["load"]
        com = ", ".join(f"{e:+.3f}" for e in d["com_error_mm"])
        moments = ", ".join(f"{e:+.1f}" for e in d["moment_error_pct"])
        lines.append(f"load identified against the truth: mass {d['mass_error_pct']:+.3f} %, COM ({com}) mm, "
                     f"principal moments ({moments}) %, condition number {d['condition']}")
    if data.get("polish", {}).get("contact"):
        p = data["polish"]
        lines.append(
            f"polishing: force RMS error {p['force_rms_error_n']:.3f} N (min {p['force_min_n']:.2f}, "
            f"peak {p['force_peak_n']:.2f} N), arc {p['arc_min_deg']:.1f}..{p['arc_max_deg']:.1f} deg"
        )
    if data.get("clearance"):
        cells = ", ".join(f"{task} {c['clearance_mm']:.1f} mm ({c['closest']})" for task, c in
                          data["clearance"].items())
        lines.append(f"clearance outside the planned contacts: {cells}")
    m = data.get("mission", {})
    if "wall_time_s" in m:
        lines.append(
            f"mission {m['state']}: {m['sim_time_s']:.3f} s simulated in {m['wall_time_s']:.1f} s "
            f"(real-time factor {m.get('real_time_factor', 0):.2f})"
        )
    return "\n".join(lines)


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


def run(args) -> int:
    if args.bag is None:
        # the demo's layout: runs/<timestamp>/{bag,report,logs}
        run_dir = Path("runs") / time.strftime("%Y%m%d-%H%M%S")
        args.bag = str(run_dir / "bag")
        args.report = args.report or str(run_dir / "report")
        args.log_dir = args.log_dir or str(run_dir / "logs")
    try:
        true_load(args)
    except LoadError as err:
        print(f"irb1200 mission: the payload given is refused: {err}", file=sys.stderr)
        return 2
    try:
        args.overrides = overrides.check(args.set, [node.name for node in graph_nodes(args)], RESERVED)
    except overrides.OverrideError as err:
        print(f"irb1200 mission: {err}", file=sys.stderr)
        return 2
    if not output_directories(args, "irb1200 mission"):
        return 2
    bag = Path(args.bag)
    stop = threading.Event()  # set by the final status, a dying node, or a signal
    progress = Progress(stop)
    interrupted = threading.Event()

    def on_signal(*_):
        interrupted.set()
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    mode = "one process" if args.inprocess else "separate processes"
    print(f"irb1200 mission: {args.controller} control, {mode}, recording to {bag}", flush=True)
    if args.foxglove is not None:
        print(foxglove_hint(args.foxglove), flush=True)
    runner = run_inprocess if args.inprocess else run_separate
    runner(args, bag, progress, stop, goal_text(args))
    result = progress.result
    if args.report and (bag / "metadata.yaml").is_file():
        from irb1200_report.report import write_report

        data = write_report(bag, Path(args.report), result, true_load(args), options=options_record(args),
                            with_plots=args.plots)
        print(summary_table(data))
        print(f"bag: {bag}\nreport: {Path(args.report) / ('report.md' if args.plots else 'metrics.json')}")
    if interrupted.is_set():
        print("irb1200 mission: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"irb1200 mission: {result.state}" + (f" ({result.reason})" if result.reason else ""))
    return 0 if result.state == "succeeded" else 1


def add_commands(commands) -> None:
    parser = commands.add_parser(
        "mission", help="pick -> identify_load -> laser -> polish -> home on the whole graph, recorded in a bag"
    )
    parser.add_argument("--bag", help="bag directory to write (must not exist; default runs/<timestamp>/bag)")
    parser.add_argument("--report", help="directory for the report (metrics.json, plots)")
    parser.add_argument("--controller", choices=("angle", "rate", "torque"), default="torque")
    parser.add_argument(
        "--payload-model", help="what the controller's model carries: estimate (default), none, or a mass in kg"
    )
    add_graph_options(parser, real_time_factor=0.0)
    parser.add_argument("--no-plots", dest="plots", action="store_false",
                        help="write only metrics.json to the report directory (no plots, no page)")
    parser.set_defaults(func=run)


def add_graph_options(parser, real_time_factor: float) -> None:
    """The options of the graph itself, shared by `irb1200 mission` and `irb1200 up`."""
    # the names are checked with the load (true_load): reading the config here would cost
    # every sub-command of the CLI its start-up and its warnings
    parser.add_argument("--load", default=WORKPIECE, metavar="NAME",
                        help=f"the workpiece the plant carries: {WORKPIECE} (the config's cylinder) or one of the "
                             "config's payload.example_loads (--payload-mass/--payload-com/--payload-inertia change "
                             "it further)")
    parser.add_argument("--payload-mass", type=float, help="true workpiece mass on the plant, kg (default: config)")
    parser.add_argument("--payload-com", type=float, nargs=3, metavar=("X", "Y", "Z"),
                        help="true workpiece COM in tool0, m (default: config)")
    parser.add_argument("--payload-inertia", type=float, nargs=6, metavar=("IXX", "IYY", "IZZ", "IXY", "IXZ", "IYZ"),
                        help="true workpiece inertia about its COM, tool0 axes, kg m^2 (default: the config's "
                             "cylinder, scaled with --payload-mass)")
    parser.add_argument("--belt-friction", type=float, help="belt friction coefficient on the plant (default: config)")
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


def foxglove_hint(port: int) -> str:
    """How to watch the graph: the address and the layout file."""
    from irb1200_description.params import share_dir

    layout = share_dir("irb1200_foxglove") / "layouts" / "irb1200_cell.json"
    return (f"Foxglove: Open connection -> Foxglove WebSocket -> ws://localhost:{port}; "
            f"Layout -> Import from file: {layout}")

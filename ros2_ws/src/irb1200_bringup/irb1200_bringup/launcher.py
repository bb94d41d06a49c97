"""Starting the graph's nodes and stopping them: each as its own process (the executables
`ros2 run` starts) or all in this process on one executor, the 1 kHz streams on the
intra-process bus (the recorder too: it serializes them itself). `irb1200 mission`, `up` and
`sweep` start what they run through here.

On a machine with two CPUs or more the lockstep chain (plant, encoder, controller: three
hops a tick, one after the other) is pinned to one CPU and everything else to the others:
handing a message to a process on the same core is much cheaper than waking one on another,
and the chain never waits for a core the recorder holds.
"""

from __future__ import annotations

import ctypes
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from irb1200_plumbing.environment import CPUS_VARIABLE, move_threads, use_discovery_profile

from .registry import BY_NAME, CHAIN, RECORDER, SERVER, TASKS, VIEW, GraphNode, graph

PR_SET_PDEATHSIG = 1
# in one process on a pinned executor: the option that puts a node's own threads or process
# (the bag's writing, the WebSocket server's) on the other CPUs
OFF_CHAIN_CPUS = {RECORDER: "writer_cpus", SERVER: "server_cpus"}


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


def cpu_sets(pin: bool) -> tuple[set[int], set[int]] | None:
    """(the chain's CPU, everyone else's) when pinning applies: at least two CPUs to use."""
    cpus = sorted(os.sched_getaffinity(0))
    if not pin or len(cpus) < 2:
        return None
    return {cpus[0]}, set(cpus[1:])


def child_setup(cpus: set[int] | None, die_with_parent: bool = False) -> Callable[[], None] | None:
    """What a child process does before it runs (Popen's preexec_fn): take its CPUs, so every
    thread it makes inherits them, and with `die_with_parent` get SIGKILL when the thread
    that started it ends."""
    if not cpus and not die_with_parent:
        return None
    libc = ctypes.CDLL(None, use_errno=True) if die_with_parent else None

    def setup() -> None:
        if libc is not None:
            libc.prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
        if cpus:
            os.sched_setaffinity(0, cpus)

    return setup


def start_process(name: str, params: dict, log_dir: Path | None, cpus: set[int] | None) -> subprocess.Popen:
    """The node's executable, on every CPU until it has made its node: then it moves onto
    `cpus` (environment.take_cpus), so that the nodes' start-ups share all the CPUs."""
    out = open(log_dir / f"{name}.log", "w") if log_dir else subprocess.DEVNULL  # noqa: SIM115
    env = {key: value for key, value in os.environ.items() if key != CPUS_VARIABLE}  # none inherited
    if cpus:
        env[CPUS_VARIABLE] = ",".join(map(str, sorted(cpus)))
    return subprocess.Popen([executable(name), *ros_args(params[name])], stdout=out, stderr=out, env=env)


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


def run_separate(nodes: list[GraphNode], params: dict[str, dict], make_client: Callable, stop: threading.Event,
                 pin: bool, log_dir: Path | None, on_exit: Callable[[str, int], None]) -> None:
    """Every node its own process, the client node (`make_client()`, made once rclpy is up)
    in this one, until `stop`; a node process that exits calls `on_exit(name, code)` and
    stops the rest."""
    use_discovery_profile()  # for this process and the node processes it starts
    pinning = cpu_sets(pin)
    procs: dict[str, subprocess.Popen] = {}
    rclpy = None
    try:
        for node in nodes:
            cpus = (pinning[0] if node.role == CHAIN else pinning[1]) if pinning else None
            procs[node.name] = start_process(node.name, params, log_dir, cpus)
        # ROS loaded here only once the node processes are on their way: they start meanwhile
        import rclpy
        from irb1200_plumbing.common import spin_nodes

        rclpy.init(signal_handler_options=_no_signal_handlers())
        client = make_client()
        if pinning:  # off the chain's CPU once made, as the node processes
            move_threads(pinning[1])
        watcher = threading.Thread(target=_watch, args=(procs, on_exit, stop), daemon=True)
        watcher.start()
        spin_nodes([client], stop)
        client.destroy_node()
    finally:
        stop_processes(procs)
        if rclpy is not None and rclpy.ok():
            rclpy.shutdown()


def run_inprocess(nodes: list[GraphNode], params: dict[str, dict], make_client: Callable, stop: threading.Event,
                  pin: bool) -> None:
    """Every node and the client node in this process on one executor, until `stop`."""
    import rclpy
    from irb1200_plumbing.common import spin_nodes, use_discovery_profile
    from irb1200_plumbing.intra import IntraProcess
    from rclpy.parameter import Parameter

    use_discovery_profile()
    saved_affinity = os.sched_getaffinity(0)
    pinning = cpu_sets(pin)
    if pinning:
        os.sched_setaffinity(0, pinning[0])  # one executor: one core; DDS's threads stay near it
    rclpy.init(signal_handler_options=_no_signal_handlers())
    made, recorders = [], []
    bus = IntraProcess()  # the 1 kHz streams between these nodes skip DDS
    try:
        for spec in nodes:
            overrides = [Parameter(k, value=v) for k, v in params[spec.name].items()]
            options = {"intra_process": bus} if spec.bus else {}
            if spec.role in OFF_CHAIN_CPUS and pinning:
                options[OFF_CHAIN_CPUS[spec.role]] = pinning[1]
            made.append(spec.load()(parameter_overrides=overrides, **options))
            if spec.role == RECORDER:
                recorders.append(made[-1])
        bus.attach(made[0])  # before the first spin: nothing is published on the bus until then
        bus.share_clock(made)
        made.append(make_client())
        spin_nodes(made, stop, drain=True)  # the recorder gets what the last callbacks published
    finally:
        for node in reversed(made):
            if node in recorders:
                node.close()  # finalize the bag
            node.destroy_node()
        rclpy.shutdown()
        os.sched_setaffinity(0, saved_affinity)


def run(nodes: list[GraphNode], params: dict[str, dict], make_client: Callable, stop: threading.Event, *,
        inprocess: bool, pin: bool, log_dir: Path | None, on_exit: Callable[[str, int], None]) -> None:
    """The nodes with their parameters, in one process or each in its own, until `stop`."""
    if inprocess:
        run_inprocess(nodes, params, make_client, stop, pin)
    else:
        run_separate(nodes, params, make_client, stop, pin, log_dir, on_exit)


def _no_signal_handlers():
    from rclpy.signals import SignalHandlerOptions

    return SignalHandlerOptions.NO


def _watch(procs: dict, on_exit: Callable[[str, int], None], stop: threading.Event) -> None:
    """A node process that dies ends the run."""
    while not stop.is_set():
        for name, proc in procs.items():
            if proc.poll() is not None:
                on_exit(name, proc.returncode)
                stop.set()
                return
        time.sleep(0.1)

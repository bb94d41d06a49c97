"""Lockstep graph speed, all in one run: the bare-chain floor (plant -> encoder -> controller
with bare rclpy, bench/bare_chain.py), the project's chain tick (its three node processes
holding a pose), the separate-process mission and the in-process mission (real-time factor
after start-up, start-up to the first tick, CPU per process), each with the 3-D view's nodes
(state_publisher, cell_markers) and without them (--no-view), each the median of N runs.
The chain's processes are pinned to one CPU in both chain figures, as `irb1200 mission`
pins them (--no-pin: neither). With --foxglove, also both missions with the Foxglove server
(`--foxglove PORT`) and one client subscribed to every channel it advertises, reading
everything: what the live view costs the in-process mission, and the server's CPU per
second of sim time (its own process in the separate mission). Prints a table, then one
JSON line.

With --old-src OLD_TREE/ros2_ws/src, every mission also runs on that tree's packages and
config (interleaved with this tree's, which then runs from its own source as well): old and
new code compared in one run, beside one floor.

    .venv/bin/python bench/graph_bench.py [--runs 3] [--ticks 20000] [--skip-mission] [--skip-no-view]
        [--no-pin] [--foxglove] [--domain D] [--old-src DIR]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from irb1200_bringup.registry import graph

sys.path.insert(0, str(Path(__file__).parent))
import bare_chain  # noqa: E402
from source_tree import tree_environment  # noqa: E402

BIN = Path(sys.executable).parent
ROOT_SRC = Path(__file__).resolve().parents[1] / "ros2_ws" / "src"
NODES = {node.name for node in graph(server=True)}  # the processes whose CPU a separate mission reports


def env(domain: int, src: Path | None = None) -> dict:
    """The runs' environment; with `src`, running that source tree's packages and config."""
    out = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    return out if src is None else tree_environment(src, out)


def median_run(runs: list[dict], key: str) -> dict:
    """The run with the median `key`, with every run's `key` beside it."""
    ordered = sorted(runs, key=lambda r: r[key])
    return dict(ordered[len(ordered) // 2], every_run=[r[key] for r in runs])


CHAIN_TICKS = r"""
import json, os, signal, subprocess, sys, time
from pathlib import Path
import numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from diagnostic_msgs.msg import DiagnosticStatus
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import JointTrajectory
from irb1200_plumbing.common import CLOCK, CLOCK_QOS, EVENT_QOS, LATCHED_QOS, PLANT_STATUS, TRAJECTORY
from irb1200_plumbing.cdr import write_joint_trajectory
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner
ticks, pin, BENCH = int(sys.argv[1]), sys.argv[2] == "pin", sys.argv[3]
BIN = Path(sys.executable).parent
cpu = sorted(os.sched_getaffinity(0))
def pinned():
    os.sched_setaffinity(0, {cpu[0]})
procs = [subprocess.Popen([str(BIN / exe)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                          preexec_fn=pinned if pin and len(cpu) > 1 else None)
         for exe in ("plant_simulator", "encoder_quantizer", "joint_controller")]
try:
    rclpy.init()
    node = rclpy.create_node("chain_bench")
    ex = EventsExecutor()
    ex.add_node(node)
    clock = []  # (wall, sim ns) of each /clock: every clock_period ticks, nothing per tick
    node.create_subscription(Clock, CLOCK, lambda m: clock.append(
        (time.perf_counter(), m.clock.sec * 1_000_000_000 + m.clock.nanosec)), CLOCK_QOS)
    pub = node.create_publisher(JointTrajectory, TRAJECTORY, EVENT_QOS)
    phase = []  # the plant pauses at tick 0 once the controller has answered with a hold
    node.create_subscription(DiagnosticStatus, PLANT_STATUS, lambda m: phase.append(m.message), LATCHED_QOS)
    while pub.get_subscription_count() < 1 or not phase or not phase[-1].startswith("paused"):
        ex.spin_once(timeout_sec=0.05)
    robot = Robot()
    hold = Planner(robot).hold(np.zeros(6), ticks / 1000)
    pub.publish(write_joint_trajectory(0, robot.params.robot.joint_names, 1_000_000, hold.q, hold.qd, hold.qdd))
    end = time.monotonic() + 300
    while (not clock or clock[-1][1] < ticks * 1_000_000) and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
finally:  # never leave a graph running on the domain
    sys.path.insert(0, BENCH)
    from graph_bench import cpu_seconds
    cpu_s = []
    for p in procs:
        cpu_s.append(cpu_seconds(p.pid))
        p.send_signal(signal.SIGINT)
        p.wait()
moving = [(w, s) for w, s in clock if s > 0]
(w0, s0), (w1, s1) = moving[len(moving) // 10], moving[-1]  # after the first tenth
print(json.dumps({"tick_ms": round((w1 - w0) / ((s1 - s0) / 1e6) * 1e3, 4), "ticks": (s1 - s0) // 1_000_000,
                  "cpu_s_per_process": dict(zip(("plant_simulator", "encoder_quantizer", "joint_controller"),
                                                cpu_s))}))
"""


def chain_tick(ticks: int, pin: bool, domain: int) -> dict:
    """The project's plant, encoder and controller holding a pose under the angle law; the
    tick period from an outside /clock listener (every clock_period ticks)."""
    args = [str(ticks), "pin" if pin else "free", str(Path(__file__).parent)]
    out = subprocess.run([sys.executable, "-c", CHAIN_TICKS, *args], env=env(domain), capture_output=True, text=True,
                         timeout=600)
    if out.returncode:
        raise RuntimeError(out.stderr[-2000:])
    result = json.loads(out.stdout.strip().splitlines()[-1])
    result["ticks_per_s"] = round(1e3 / result["tick_ms"], 1)
    return result


FIRST_TICK_LOG = r"\[INFO\] \[([\d.]+)\] \[plant_simulator\]: every reader is there"


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def children(parent: int) -> list[int]:
    """The processes `parent` started (not another run's nodes of the same names)."""
    out = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == parent:
                out.append(int(entry.name))
        except (OSError, ValueError, IndexError):
            pass
    return out


def process_name(pid: int) -> str:
    argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    # console scripts run as `python <script>`
    return next((Path(a.decode()).name for a in argv[:2] if not a.endswith(b"python")), "")


def foxglove_viewer(port: int, stop: threading.Event, seen: dict, cpus: set[int] | None) -> None:
    """A Foxglove client (the protocol's own frames over `websockets`): subscribes to every
    channel the server advertises, as it advertises it, and reads every frame until `stop`;
    on `cpus` (where a pinned mission puts all but its chain), else anywhere."""
    import asyncio

    import websockets

    if cpus:
        os.sched_setaffinity(0, cpus)  # this thread only

    async def watch() -> None:
        while not stop.is_set():
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{port}", subprotocols=["foxglove.sdk.v1"],
                                              max_size=None)
                break
            except OSError:
                await asyncio.sleep(0.2)
        else:
            return
        subscription = 0
        async with ws:
            while not stop.is_set():
                try:
                    frame = await asyncio.wait_for(ws.recv(), 0.5)
                except TimeoutError:
                    continue
                except websockets.ConnectionClosed:
                    return
                if isinstance(frame, bytes):
                    seen["frames"] += 1
                    seen["bytes"] += len(frame)
                    continue
                msg = json.loads(frame)
                if msg.get("op") == "advertise":
                    subs = []
                    for channel in msg["channels"]:
                        subscription += 1
                        subs.append({"id": subscription, "channelId": channel["id"]})
                    seen["channels"] += len(subs)
                    await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    asyncio.run(watch())


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def mission(inprocess: bool, pin: bool, domain: int, view: bool = True, foxglove: bool = False,
            src: Path | None = None) -> dict:
    """Run the mission CLI (of the source tree `src`, else the installed one); the real-time
    factor from its progress lines, CPU per process (sampled at every progress line, so a
    process's last sample is its CPU near its end); with `foxglove`, served to a client that
    reads everything."""
    viewer, seen, stop = None, {"frames": 0, "bytes": 0, "channels": 0}, threading.Event()
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(BIN / "irb1200"), "mission", "--bag", f"{tmp}/bag", "--log-dir", f"{tmp}/logs"]
        args += ["--inprocess"] if inprocess else []
        args += [] if view else ["--no-view"]
        args += [] if pin else ["--no-pin"]
        if foxglove:
            port = free_port()
            args += ["--foxglove", str(port)]
            off_chain = set(sorted(os.sched_getaffinity(0))[1:]) if pin else None
            viewer = threading.Thread(target=foxglove_viewer, args=(port, stop, seen, off_chain), daemon=True)
            viewer.start()
        start, spawned = time.monotonic(), time.time()
        with open(f"{tmp}/stderr.log", "w") as stderr:
            proc = subprocess.Popen(args, env=env(domain, src), stdout=subprocess.PIPE, stderr=stderr, text=True)
            cpu: dict[str, float] = {}
            lines = []
            for line in proc.stdout:
                lines.append(line)
                for pid in [proc.pid, *children(proc.pid)]:
                    try:
                        name = "irb1200 mission" if pid == proc.pid else process_name(pid)
                        if name in NODES or pid == proc.pid:
                            cpu[name] = cpu_seconds(pid)
                    except (OSError, ValueError):
                        pass
            proc.wait()
        wall = time.monotonic() - start
        stop.set()
        if viewer is not None:
            viewer.join(timeout=10)
        plant_log = Path(tmp) / ("stderr.log" if inprocess else "logs/plant_simulator.log")
        first_tick = re.search(FIRST_TICK_LOG, plant_log.read_text())
        startup = round(float(first_tick.group(1)) - spawned, 2) if first_tick else None
    if proc.returncode != 0:
        raise RuntimeError(f"mission exited {proc.returncode}:\n{''.join(lines[-20:])}")
    progress = [(re.match(r"\[\s*([\d.]+) s wall \| sim\s+([\d.]+) s", ln), ln) for ln in lines]
    points = [(float(m.group(1)), float(m.group(2)), ln) for m, ln in progress if m]
    started = next((w for w, _, ln in points if "mission: running" in ln), 0.0)
    wall_end, sim_end, _ = points[-1] if points else (0.0, 0.0, "")
    steady = sim_end / (wall_end - started) if wall_end > started else 0.0
    out = {"foxglove_client": seen} if foxglove else {}
    return out | {
        "sim_s": sim_end,
        "wall_s": round(wall, 2),
        "rtf_with_startup": round(sim_end / wall, 3),
        "rtf_after_start": round(steady, 3),
        "startup_to_first_tick_s": startup,
        "cpu_s_per_process": {k: round(v, 2) for k, v in cpu.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3, help="runs of each figure (the median run is shown)")
    parser.add_argument("--ticks", type=int, default=20000, help="ticks of each chain run")
    parser.add_argument("--skip-mission", action="store_true")
    parser.add_argument("--skip-no-view", action="store_true",
                        help="only the missions with the 3-D view's nodes, not also those without")
    parser.add_argument("--no-pin", dest="pin", action="store_false", help="pin nothing, in the chains and missions")
    parser.add_argument("--foxglove", action="store_true",
                        help="also the missions served to a Foxglove client that reads everything")
    parser.add_argument("--domain", type=int, default=60 + os.getpid() % 20,
                        help="the first of the ROS domains the runs use (four in a row)")
    parser.add_argument("--old-src", type=Path,
                        help="also every mission on this source tree (an older checkout's ros2_ws/src), interleaved")
    args = parser.parse_args()
    trees = {"": ROOT_SRC, "_old": args.old_src} if args.old_src else {"": None}
    base = args.domain
    cpus = sorted(os.sched_getaffinity(0))
    pin_cpu = cpus[0] if args.pin and len(cpus) > 1 else None
    floors, chains = [], []
    kinds = ("mission_separate", "mission_inprocess", "mission_separate_no_view", "mission_inprocess_no_view",
             "mission_separate_foxglove", "mission_inprocess_foxglove")
    missions: dict[str, list] = {kind + tree: [] for tree in trees for kind in kinds}
    for _ in range(args.runs):  # interleaved, so that every figure sees the machine alike
        floors.append(bare_chain.measure(args.ticks, pin=pin_cpu, env=env(base)))
        chains.append(chain_tick(args.ticks, pin_cpu is not None, base + 1))
        if args.skip_mission:
            continue
        for tree, src in trees.items():
            missions["mission_separate" + tree].append(mission(False, args.pin, base + 2, src=src))
            missions["mission_inprocess" + tree].append(mission(True, args.pin, base + 3, src=src))
            if not args.skip_no_view:
                missions["mission_separate_no_view" + tree].append(
                    mission(False, args.pin, base + 2, view=False, src=src))
                missions["mission_inprocess_no_view" + tree].append(
                    mission(True, args.pin, base + 3, view=False, src=src))
            if args.foxglove:
                missions["mission_separate_foxglove" + tree].append(
                    mission(False, args.pin, base + 2, foxglove=True, src=src))
                missions["mission_inprocess_foxglove" + tree].append(
                    mission(True, args.pin, base + 3, foxglove=True, src=src))
    result = {"pinned": pin_cpu is not None, "bare_chain": median_run(floors, "tick_ms"),
              "chain": median_run(chains, "tick_ms")}
    result["chain"]["vs_bare_chain"] = round(result["chain"]["tick_ms"] / result["bare_chain"]["tick_ms"], 3)
    for key, runs in missions.items():
        if runs:
            result[key] = median_run(runs, "rtf_after_start")
            # the mission's tick after start-up (ms: 1 / real-time factor) against the project chain's
            result[key]["tick_vs_chain"] = round(1.0 / result[key]["rtf_after_start"] / result["chain"]["tick_ms"], 3)
    for mode in ("separate", "inprocess"):
        with_view, without = result.get(f"mission_{mode}"), result.get(f"mission_{mode}_no_view")
        if with_view and without:
            result[f"view_cost_{mode}"] = round(1.0 - with_view["rtf_after_start"] / without["rtf_after_start"], 3)
        served = result.get(f"mission_{mode}_foxglove")
        if with_view and served:
            result[f"foxglove_cost_{mode}"] = round(1.0 - served["rtf_after_start"] / with_view["rtf_after_start"], 3)
    separate = result.get("mission_separate_foxglove")
    if separate and "foxglove_server" in separate["cpu_s_per_process"]:
        result["foxglove_server_cpu_per_sim_s"] = round(
            separate["cpu_s_per_process"]["foxglove_server"] / separate["sim_s"], 4)
    print(f"{'measure (median of ' + str(args.runs) + ')':44s} {'value':>12s}   every run")
    for key, label in (("bare_chain", "bare chain (floor), tick"), ("chain", "project chain, tick")):
        r = result[key]
        print(f"{label:44s} {r['tick_ms']:9.3f} ms   {', '.join(f'{x:.3f}' for x in r['every_run'])}")
    print(f"{'project chain / bare chain':44s} {result['chain']['vs_bare_chain']:9.3f}")
    for key in missions:
        if key not in result:
            continue
        m = result[key]
        print(f"{key + ': rtf after start':44s} {m['rtf_after_start']:9.3f}      "
              f"{', '.join(f'{x:.2f}' for x in m['every_run'])}")
        print(f"{key + ': tick / project chain tick':44s} {m['tick_vs_chain']:9.3f}")
        print(f"{key + ': rtf with start-up':44s} {m['rtf_with_startup']:9.3f}")
        print(f"{key + ': start-up to first tick':44s} {m['startup_to_first_tick_s']:9.2f} s")
        for name, cpu in m["cpu_s_per_process"].items():
            print(f"{'  cpu ' + name:44s} {cpu:9.2f} s")
    for mode in ("separate", "inprocess"):
        if f"view_cost_{mode}" in result:
            print(f"{'3-D view nodes slow the ' + mode + ' mission by':44s} {100 * result[f'view_cost_{mode}']:8.1f} %")
        if f"foxglove_cost_{mode}" in result:
            print(f"{'a Foxglove client slows the ' + mode + ' mission by':44s} "
                  f"{100 * result[f'foxglove_cost_{mode}']:8.1f} %")
    if "foxglove_server_cpu_per_sim_s" in result:
        print(f"{'foxglove_server CPU per second of sim time':44s} {result['foxglove_server_cpu_per_sim_s']:9.4f} s")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

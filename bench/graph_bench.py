"""Lockstep graph speed: the DDS floor, the tick period across processes and in one, the
mission's real-time factor and start-up to the first tick, CPU per node. Prints a table, then one JSON line.

    .venv/bin/python bench/graph_bench.py [--ticks 6000] [--skip-mission] [--missions N]
"""

from __future__ import annotations

import argparse
import json
import os
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent
PING = r"""
import sys, time, rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from irb1200_control.nodes.common import STATE_QOS
rclpy.init()
node = rclpy.create_node("pong")
pub = node.create_publisher(JointState, "/bench/pong", STATE_QOS)
node.create_subscription(JointState, "/bench/ping", pub.publish, STATE_QOS)
ex = EventsExecutor(); ex.add_node(node)
end = time.monotonic() + float(sys.argv[1])
while time.monotonic() < end:
    ex.spin_once(timeout_sec=0.1)
"""


def env(domain: int) -> dict:
    return dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")


def stats(periods_s: np.ndarray) -> dict:
    """mean = elapsed / count (a reader that lags receives in bursts, which the median hides)"""
    ms = periods_s * 1e3
    return {"mean_ms": round(float(np.mean(ms)), 4), "median_ms": round(float(np.median(ms)), 4),
            "p99_ms": round(float(np.percentile(ms, 99)), 4)}


def floor(n: int, domain: int) -> dict:
    """Two-process JointState ping-pong: one round trip = two hops."""
    os.environ.update(env(domain))
    import rclpy
    from irb1200_control.nodes.common import STATE_QOS
    from rclpy.experimental import EventsExecutor
    from sensor_msgs.msg import JointState

    peer = subprocess.Popen([sys.executable, "-c", PING, "120"], env=env(domain))
    rclpy.init()
    node = rclpy.create_node("ping")
    pub = node.create_publisher(JointState, "/bench/ping", STATE_QOS)
    times: list[float] = []
    zeros = [0.0] * 6
    msg = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=zeros, velocity=zeros, effort=zeros)

    def on_pong(_):
        times.append(time.perf_counter())
        if len(times) < n:
            pub.publish(msg)

    node.create_subscription(JointState, "/bench/pong", on_pong, STATE_QOS)
    ex = EventsExecutor()
    ex.add_node(node)
    while pub.get_subscription_count() < 1 or node.count_publishers("/bench/pong") < 1:
        ex.spin_once(timeout_sec=0.05)
    time.sleep(0.5)
    pub.publish(msg)
    deadline = time.monotonic() + 60
    while len(times) < n and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.1)
    node.destroy_node()
    rclpy.shutdown()
    peer.send_signal(signal.SIGTERM)
    peer.wait()
    rt = np.diff(np.array(times[n // 10 :]))
    out = stats(rt)
    out["three_hop_floor_ms"] = round(1.5 * out["median_ms"], 4)
    return out


def tick_period(separate: bool, ticks: int, domain: int) -> dict:
    """Plant, encoder and controller holding a pose under the angle law for `ticks` ticks;
    the period between successive commands, seen by a reader of /joint_commands (through DDS
    across processes; on the bus, in the chain, in one process)."""
    code = TICKS.replace("SEPARATE", str(separate)).replace("TICKS", str(ticks))
    out = subprocess.run([sys.executable, "-c", code], env=env(domain), capture_output=True, text=True, timeout=300)
    periods = np.array(json.loads(out.stdout.strip().splitlines()[-1]))
    return stats(periods[len(periods) // 10 :])


TICKS = r"""
import json, signal, subprocess, sys, time
from pathlib import Path
import numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from diagnostic_msgs.msg import DiagnosticStatus
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from irb1200_control.nodes.common import EVENT_QOS, LATCHED_QOS, PLANT_STATUS, STATE_QOS, TRAJECTORY
from irb1200_tasks.nodes.task_sequencer import trajectory_msg
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner
BIN = Path(sys.executable).parent
rclpy.init()
node = rclpy.create_node("bench")
ex = EventsExecutor()
from irb1200_control.nodes.intra import DDS
procs, nodes = [], []
try:
    if SEPARATE:
        procs = [subprocess.Popen([str(BIN / exe)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
                 for exe in ("plant_simulator", "encoder_quantizer", "joint_controller")]
    else:
        from irb1200_control.nodes.plant_simulator import PlantSimulator
        from irb1200_control.nodes.encoder_quantizer import EncoderQuantizer
        from irb1200_control.nodes.joint_controller import JointControllerNode
        from irb1200_control.nodes.intra import IntraProcess
        bus = IntraProcess()  # as `irb1200 mission --inprocess` runs them
        nodes = [cls(intra_process=bus) for cls in (PlantSimulator, EncoderQuantizer, JointControllerNode)]
        bus.attach(nodes[0])
    for n in nodes + [node]:
        ex.add_node(n)
    stamps = []
    # in one process the reader sits on the bus, in the chain, as the graph's own readers do
    (DDS if SEPARATE else bus).create_subscription(
        node, JointState, "/joint_commands", lambda m: stamps.append(time.perf_counter()), STATE_QOS)
    pub = node.create_publisher(JointTrajectory, TRAJECTORY, EVENT_QOS)
    robot = Robot()
    phase = []  # the plant pauses at tick 0 once the controller has answered with a hold
    node.create_subscription(DiagnosticStatus, PLANT_STATUS, lambda m: phase.append(m.message), LATCHED_QOS)
    while pub.get_subscription_count() < 1 or not phase or not phase[-1].startswith("paused"):
        ex.spin_once(timeout_sec=0.05)
    hold = Planner(robot).hold(np.zeros(6), TICKS / 1000 + 1.0)  # outlasts the count if a first command is missed
    pub.publish(trajectory_msg(robot.params.robot.joint_names, 0, 1_000_000, hold))
    end = time.monotonic() + 120
    while len(stamps) < TICKS and time.monotonic() < end:
        ex.spin_once(timeout_sec=0.05)
finally:  # never leave a graph running on the domain
    for p in procs:
        p.send_signal(signal.SIGINT)
        p.wait()
print(json.dumps(np.diff(stamps[2:]).tolist()))
"""


FIRST_TICK_LOG = r"\[INFO\] \[([\d.]+)\] \[plant_simulator\]: every reader is there"


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def mission(inprocess: bool, domain: int) -> dict:
    """Run the mission CLI; the real-time factor from its progress lines."""
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(BIN / "irb1200"), "mission", "--bag", f"{tmp}/bag", "--log-dir", f"{tmp}/logs"]
        if inprocess:
            args.append("--inprocess")
        start, spawned = time.monotonic(), time.time()
        stderr = open(f"{tmp}/stderr.log", "w")  # noqa: SIM115 (closed below)
        proc = subprocess.Popen(args, env=env(domain), stdout=subprocess.PIPE, stderr=stderr, text=True)
        cpu: dict[str, float] = {}
        lines = []
        for line in proc.stdout:
            lines.append(line)
            if not inprocess:
                for child in Path("/proc").glob("[0-9]*"):
                    try:
                        argv = (child / "cmdline").read_bytes().split(b"\0")
                    except OSError:
                        continue
                    # console scripts run as `python <script>`
                    name = next((Path(a.decode()).name for a in argv[:2] if not a.endswith(b"python")), "")
                    if name in ("plant_simulator", "encoder_quantizer", "joint_controller", "payload_estimator",
                                "task_sequencer", "bag_recorder"):
                        try:
                            cpu[name] = cpu_seconds(int(child.name))
                        except OSError:
                            pass
        proc.wait()
        stderr.close()
        wall = time.monotonic() - start
        plant_log = Path(tmp) / ("stderr.log" if inprocess else "logs/plant_simulator.log")
        first_tick = re.search(FIRST_TICK_LOG, plant_log.read_text())
        startup = round(float(first_tick.group(1)) - spawned, 2) if first_tick else None
    progress = [(re.match(r"\[\s*([\d.]+) s wall \| sim\s+([\d.]+) s", ln), ln) for ln in lines]
    points = [(float(m.group(1)), float(m.group(2)), ln) for m, ln in progress if m]
    started = next((w for w, _, ln in points if "mission: running" in ln), 0.0)
    wall_end, sim_end, _ = points[-1] if points else (0.0, 0.0, "")
    steady = sim_end / (wall_end - started) if wall_end > started else 0.0
    return {
        "sim_s": sim_end,
        "wall_s": round(wall, 2),
        "rtf_with_startup": round(sim_end / wall, 3),
        "rtf_after_start": round(steady, 3),
        "startup_to_first_tick_s": startup,
        "cpu_s_per_node": {k: round(v, 2) for k, v in cpu.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=6000)
    parser.add_argument("--skip-mission", action="store_true")
    parser.add_argument("--missions", type=int, default=1, help="mission runs per mode (the median run is shown)")
    args = parser.parse_args()
    base = 60 + os.getpid() % 20
    result = {"floor": floor(args.ticks, base)}
    result["tick_separate"] = tick_period(True, args.ticks, base + 3)
    result["tick_inprocess"] = tick_period(False, args.ticks, base + 4)
    result["tick_separate"]["vs_floor"] = round(
        result["tick_separate"]["mean_ms"] / result["floor"]["three_hop_floor_ms"], 3)
    if not args.skip_mission:
        runs = {"mission_separate": [], "mission_inprocess": []}
        for _ in range(args.missions):  # alternating, so that both modes see the machine alike
            runs["mission_separate"].append(mission(False, base + 1))
            runs["mission_inprocess"].append(mission(True, base + 2))
        for key, done in runs.items():
            done.sort(key=lambda m: m["rtf_after_start"])
            result[key] = dict(done[len(done) // 2], runs=[
                {k: m[k] for k in ("rtf_after_start", "rtf_with_startup", "startup_to_first_tick_s")} for m in done])
    f = result["floor"]
    print(f"{'measure':42s} {'value':>12s}")
    print(f"{'2-process JointState round trip, median':42s} {f['median_ms']:9.3f} ms")
    print(f"{'  p99':42s} {f['p99_ms']:9.3f} ms")
    print(f"{'three-hop floor (1.5 round trips)':42s} {f['three_hop_floor_ms']:9.3f} ms")
    for key in ("tick_separate", "tick_inprocess"):
        print(f"{key + ' period, mean':42s} {result[key]['mean_ms']:9.3f} ms")
        print(f"{key + ' period, median':42s} {result[key]['median_ms']:9.3f} ms")
        print(f"{key + ' period, p99':42s} {result[key]['p99_ms']:9.3f} ms")
    print(f"{'separate tick (mean) / three-hop floor':42s} {result['tick_separate']['vs_floor']:9.3f}")
    for key in ("mission_separate", "mission_inprocess"):
        if key in result:
            m = result[key]
            print(f"{key + ': rtf after start':42s} {m['rtf_after_start']:9.3f}")
            print(f"{key + ': rtf with start-up':42s} {m['rtf_with_startup']:9.3f}")
            print(f"{key + ': start-up to first tick':42s} {m['startup_to_first_tick_s']:9.2f} s")
            if len(m["runs"]) > 1:
                spread = ", ".join(f"x{r['rtf_after_start']:.2f}/{r['startup_to_first_tick_s']:.1f} s"
                                   for r in m["runs"])
                print(f"{'  every run (rtf after start/start-up)':42s} {spread}")
            for node, cpu in m["cpu_s_per_node"].items():
                print(f"{'  cpu ' + node:42s} {cpu:9.2f} s")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Lockstep graph speed: the DDS floor, the tick period across processes and in one, the
mission's real-time factor, CPU per node. Prints a table, then one JSON line.

    .venv/bin/python bench/graph_bench.py [--ticks 6000] [--skip-mission]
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
    ms = periods_s * 1e3
    return {"median_ms": round(float(np.median(ms)), 4), "p99_ms": round(float(np.percentile(ms, 99)), 4)}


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
    the period between successive commands, seen by a reader of /joint_commands."""
    code = TICKS.replace("SEPARATE", str(separate)).replace("TICKS", str(ticks))
    out = subprocess.run([sys.executable, "-c", code], env=env(domain), capture_output=True, text=True, timeout=300)
    periods = np.array(json.loads(out.stdout.strip().splitlines()[-1]))
    return stats(periods[len(periods) // 10 :])


TICKS = r"""
import json, signal, subprocess, sys, time
from pathlib import Path
import numpy as np, rclpy
from rclpy.experimental import EventsExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from irb1200_control.nodes.common import EVENT_QOS, STATE_QOS, TRAJECTORY
from irb1200_tasks.nodes.task_sequencer import trajectory_msg
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner
BIN = Path(sys.executable).parent
rclpy.init()
node = rclpy.create_node("bench")
ex = EventsExecutor()
procs, nodes = [], []
if SEPARATE:
    procs = [subprocess.Popen([str(BIN / exe)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
             for exe in ("plant_simulator", "encoder_quantizer", "joint_controller")]
else:
    from irb1200_control.nodes.plant_simulator import PlantSimulator
    from irb1200_control.nodes.encoder_quantizer import EncoderQuantizer
    from irb1200_control.nodes.joint_controller import JointControllerNode
    nodes = [PlantSimulator(), EncoderQuantizer(), JointControllerNode()]
for n in nodes + [node]:
    ex.add_node(n)
stamps = []
node.create_subscription(JointState, "/joint_commands", lambda m: stamps.append(time.perf_counter()), STATE_QOS)
pub = node.create_publisher(JointTrajectory, TRAJECTORY, EVENT_QOS)
robot = Robot()
while pub.get_subscription_count() < 1 or not stamps:
    ex.spin_once(timeout_sec=0.05)
hold = Planner(robot).hold(np.zeros(6), TICKS / 1000)
pub.publish(trajectory_msg(robot.params.robot.joint_names, 0, 1_000_000, hold))
end = time.monotonic() + 120
while len(stamps) < TICKS and time.monotonic() < end:
    ex.spin_once(timeout_sec=0.05)
for p in procs:
    p.send_signal(signal.SIGINT)
    p.wait()
print(json.dumps(np.diff(stamps[2:]).tolist()))
"""


def cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def mission(inprocess: bool, domain: int) -> dict:
    """Run the mission CLI; the real-time factor from its progress lines."""
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(BIN / "irb1200"), "mission", "--bag", f"{tmp}/bag", "--log-dir", f"{tmp}/logs"]
        if inprocess:
            args.append("--inprocess")
        start = time.monotonic()
        proc = subprocess.Popen(args, env=env(domain), stdout=subprocess.PIPE, text=True)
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
        wall = time.monotonic() - start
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
        "cpu_s_per_node": {k: round(v, 2) for k, v in cpu.items()},
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=6000)
    parser.add_argument("--skip-mission", action="store_true")
    args = parser.parse_args()
    base = 60 + os.getpid() % 20
    result = {"floor": floor(args.ticks, base)}
    result["tick_separate"] = tick_period(True, args.ticks, base + 3)
    result["tick_inprocess"] = tick_period(False, args.ticks, base + 4)
    result["tick_separate"]["vs_floor"] = round(
        result["tick_separate"]["median_ms"] / result["floor"]["three_hop_floor_ms"], 3)
    if not args.skip_mission:
        result["mission_separate"] = mission(False, base + 1)
        result["mission_inprocess"] = mission(True, base + 2)
    f = result["floor"]
    print(f"{'measure':42s} {'value':>12s}")
    print(f"{'2-process JointState round trip, median':42s} {f['median_ms']:9.3f} ms")
    print(f"{'  p99':42s} {f['p99_ms']:9.3f} ms")
    print(f"{'three-hop floor (1.5 round trips)':42s} {f['three_hop_floor_ms']:9.3f} ms")
    for key in ("tick_separate", "tick_inprocess"):
        print(f"{key + ' period, median':42s} {result[key]['median_ms']:9.3f} ms")
        print(f"{key + ' period, p99':42s} {result[key]['p99_ms']:9.3f} ms")
    print(f"{'separate tick / three-hop floor':42s} {result['tick_separate']['vs_floor']:9.3f}")
    for key in ("mission_separate", "mission_inprocess"):
        if key in result:
            m = result[key]
            print(f"{key + ': rtf after start':42s} {m['rtf_after_start']:9.3f}")
            print(f"{key + ': rtf with start-up':42s} {m['rtf_with_startup']:9.3f}")
            for node, cpu in m["cpu_s_per_node"].items():
                print(f"{'  cpu ' + node:42s} {cpu:9.2f} s")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

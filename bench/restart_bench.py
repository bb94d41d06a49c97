"""Kill a lockstep node and restart it, over and over, on each of two Fast DDS transports: how
often the restarted node brings the graph back, and how long that takes.

The graph (plant, encoder, controller, estimator, sequencer) runs as separate processes on a
private domain; a probe in this process sends `move` goals back and forth. Each cycle: the
arm moving, the victim gets SIGKILL, the plant brakes and the goal fails, the victim is
started again, and the cycle has resumed once the plant says `paused` (the restarted chain
answered its held ticks with a hold), within --timeout wall seconds, and the next goal
runs (the restarted node answers everything it serves: the controller's parameters too). A
cycle passes when both hold the first time; one whose restart does not answer has its victim
killed and started again until the graph answers, and a goal the graph fails is sent again.
The transports: `default`, the project's profile (under LOCALHOST
irb1200_plumbing/fastdds_localhost.xml: UDPv4 alone), and `shm`, rmw_fastrtps's own for
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST, shared memory and UDPv4 (the nodes get a profile of
their own with the project's announcements alone, the project's profile before UDPv4 alone;
FASTDDS_BUILTIN_TRANSPORTS does nothing under LOCALHOST: rmw_fastrtps sets the transports
itself). With --busy N, N busy loops keep the cores loaded all along. Prints a table, then
one JSON line.

    .venv/bin/python bench/restart_bench.py [--cycles 100] [--busy 2] [--transports default,shm]
        [--victims joint_controller,encoder_quantizer] [--timeout 30] [--domain D]
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from irb1200_bringup.launcher import executable, ros_args, stop_processes
from irb1200_bringup.registry import CLIENT, GraphNode, graph, start_gate
from irb1200_plumbing.common import (
    ENCODER_STATES,
    EVENT_QOS,
    JOINT_COMMANDS,
    LATCHED_QOS,
    PLANT_STATUS,
    TASK_GOAL,
    TASK_STATUS,
)

# the nodes' FASTRTPS_DEFAULT_PROFILES_FILE: the project's (None), or one with its announcements alone
TRANSPORTS = {"default": None, "shm": """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="announce_only" is_default_profile="true"><rtps><builtin><discovery_config>
    <initialAnnouncements><count>30</count><period><nanosec>100000000</nanosec></period></initialAnnouncements>
  </discovery_config></builtin></rtps></participant>
</profiles>
"""}
CHAIN = ("plant_simulator", "encoder_quantizer", "joint_controller")
NODES = graph(view=False, recorder=False)
PROBE = GraphNode("restart_probe", "", CLIENT, reads=(TASK_STATUS, PLANT_STATUS), writes=(TASK_GOAL,))
GATE = [f"{topic}={n}" for topic, n in start_gate([*NODES, PROBE]).items()]
TARGETS = ([0.3, -0.1, 0.1, 0.0, 0.2, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0])


class Probe:
    """Sends goals; keeps every /task_status and /plant/status message."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticStatus
        from irb1200_plumbing.rclpy_internals import events_executor
        from rclpy.qos import HistoryPolicy, QoSProfile
        from std_msgs.msg import String

        self.String = String
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(PROBE.name, context=self.context)
        self.goals = self.node.create_publisher(String, TASK_GOAL, EVENT_QOS)
        self.statuses: list[dict] = []
        self.plant: list[str] = []
        self.node.create_subscription(String, TASK_STATUS, lambda m: self.statuses.append(json.loads(m.data)),
                                      EVENT_QOS)
        every = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=LATCHED_QOS.reliability,
                           durability=LATCHED_QOS.durability)
        self.node.create_subscription(DiagnosticStatus, PLANT_STATUS, lambda m: self.plant.append(m.message), every)
        self.executor = events_executor(context=self.context)
        self.executor.add_node(self.node)

    def until(self, condition, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while not condition():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.01)
        return True

    def plant_says(self, prefix: str, since: int, timeout: float) -> bool:
        """Whether a /plant/status from the `since`-th on starts with `prefix` within `timeout`."""
        return self.until(lambda: any(m.startswith(prefix) for m in self.plant[since:]), timeout)

    def task_says(self, since: int, timeout: float, **fields) -> bool:
        """Whether a /task_status from the `since`-th on has these fields within `timeout`."""
        return self.until(lambda: any(all(s.get(k) == v for k, v in fields.items()) for s in self.statuses[since:]),
                          timeout)

    def endpoints(self, topics) -> str:
        """Who writes and reads each topic as this probe's participant has discovered them (the
        node and the endpoint's GID), to see whether a restarted node's endpoints are known."""
        lines = []
        for topic in topics:
            for kind, found in (("writer", self.node.get_publishers_info_by_topic(topic)),
                                ("reader", self.node.get_subscriptions_info_by_topic(topic))):
                for info in found:
                    gid = bytes(info.endpoint_gid[:16]).hex()
                    lines.append(f"    {topic} {kind}: {info.node_name} {gid}")
        return "\n".join(lines)

    def close(self) -> None:
        import rclpy

        self.executor.remove_node(self.node)
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)


class Graph:
    def __init__(self, env: dict, log_dir: Path):
        self.env, self.log_dir, self.procs, self.starts = env, log_dir, {}, 0
        for spec in NODES:
            self.start(spec.name)

    def start(self, name: str) -> None:
        self.starts += 1
        params = {"wait_for_subscribers": GATE} if name == "plant_simulator" else {}
        with open(self.log_dir / f"{name}.{self.starts}.log", "w") as log:
            self.procs[name] = subprocess.Popen([executable(name), *ros_args(params)], env=self.env,
                                                stdout=log, stderr=log)

    def stacks(self, names) -> str:
        """Each node's threads' stacks (SIGUSR1 has a node print them) and the end of its log."""
        for name in names:
            if self.procs[name].poll() is None:
                self.procs[name].send_signal(signal.SIGUSR1)
        time.sleep(1.0)
        return "\n".join(f"--- {name}.{self.starts}\n" + max(self.log_dir.glob(f"{name}.*.log"),
                                                             key=lambda p: int(p.suffixes[0][1:])).read_text(
            errors="replace")[-2000:] for name in names)

    def kill(self, name: str) -> None:
        self.procs[name].kill()
        self.procs[name].wait()

    def stop(self) -> None:
        stop_processes(self.procs)


def cycles(transport: str, victim: str, count: int, timeout: float, domain: int) -> dict:
    # the probe's participant (this process) has rmw_fastrtps's localhost transports on every
    # row (a process reads one profile): it hears nodes on UDPv4 alone over UDPv4
    os.environ.update(ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env = dict(os.environ)
    env.pop("FASTRTPS_DEFAULT_PROFILES_FILE", None)
    resumed, failed, refused, lost, retries = [], [], [], [], 0

    def started(logs: str) -> tuple[Graph, Probe]:
        nodes, probe = Graph(env, Path(logs)), Probe(domain)
        if not probe.plant_says("paused", 0, 60) or not probe.until(
                lambda: probe.goals.get_subscription_count() >= 1, 30):
            raise RuntimeError(f"{transport}: the graph never started")
        return nodes, probe

    with tempfile.TemporaryDirectory() as logs:
        if TRANSPORTS[transport]:
            env["FASTRTPS_DEFAULT_PROFILES_FILE"] = str(Path(logs) / "profile.xml")
            Path(env["FASTRTPS_DEFAULT_PROFILES_FILE"]).write_text(TRANSPORTS[transport])
        nodes, probe = started(logs)
        try:
            for k in range(count):
                # the graph takes a goal (after a restart: the restarted node answers all it
                # serves, the controller's parameters too); one it fails is the cycle before's failure
                for _ in range(3):
                    start, plant = len(probe.statuses), len(probe.plant)
                    probe.goals.publish(probe.String(data=json.dumps(
                        {"task": "move", "joints": TARGETS[k % 2], "duration": 4.0})))
                    # killed while the arm moves (killed while the plant is paused, nothing brakes)
                    moving = probe.task_says(start, 60, task="move", segment="move")
                    if moving and probe.plant_says("running", plant, 60):
                        break
                    refused.append((k, [s.get("reason") for s in probe.statuses[start:] if s.get("reason")]))
                    probe.task_says(start, 30, task="move", state="failed")
                else:
                    # the graph lost for good: counted, and a new one started for the cycles left
                    print(f"  {transport}/{victim} cycle {k}: the graph takes no goal: {refused[-3:]}", flush=True)
                    lost.append(k)
                    probe.close()
                    nodes.stop()
                    nodes, probe = started(logs)
                    continue
                time.sleep(0.2)
                plant = len(probe.plant)
                nodes.kill(victim)
                if not probe.plant_says("braking", plant, 20):
                    raise RuntimeError(f"{transport}/{victim} cycle {k}: the plant did not brake")
                plant = len(probe.plant)
                t0 = time.monotonic()
                nodes.start(victim)
                while not probe.plant_says("paused", plant, timeout):
                    print(f"  {transport}/{victim} cycle {k + 1}: the restart did not answer; the plant said "
                          f"{probe.plant[-3:]}; the endpoints the probe knows:\n"
                          + probe.endpoints((ENCODER_STATES, JOINT_COMMANDS)) + "\n" + nodes.stacks(CHAIN), flush=True)
                    failed.append(k)
                    retries += 1
                    nodes.kill(victim)
                    plant = len(probe.plant)
                    nodes.start(victim)
                    if retries > count:
                        raise RuntimeError(f"{transport}/{victim}: the graph does not come back")
                resumed.append(time.monotonic() - t0)
                # the goal is over before the next (it failed on the brake)
                if not probe.task_says(start, 60, task="move", state="failed"):
                    raise RuntimeError(f"{transport}/{victim} cycle {k}: the move did not fail on the brake: "
                                       f"{probe.statuses[start:]}")
                print(f"  {transport:7s} {victim:17s} cycle {k + 1:3d}: resumed in {resumed[-1]:.2f} s"
                      f"{' after ' + str(failed.count(k)) + ' failed restart(s)' if k in failed else ''}", flush=True)
        finally:
            probe.close()
            nodes.stop()
    bad = set(failed) | {k for k, _ in refused} | set(lost)
    return {"transport": transport, "victim": victim, "cycles": count, "passed": count - len(bad),
            "restarts_not_answering": sorted(set(failed)), "goals_refused_after_a_restart": refused,
            "graphs_lost": lost,
            "resume_s_median": round(statistics.median(resumed), 3), "resume_s_max": round(max(resumed), 3)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=100)
    parser.add_argument("--busy", type=int, default=2, help="busy loops beside it")
    parser.add_argument("--transports", default="default,shm")
    parser.add_argument("--victims", default="joint_controller,encoder_quantizer")
    parser.add_argument("--timeout", type=float, default=30.0, help="wall seconds for a restart to resume")
    parser.add_argument("--domain", type=int, default=120)
    args = parser.parse_args()
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(args.busy)]
    try:
        rows = [cycles(transport, victim, args.cycles, args.timeout, args.domain)
                for transport in args.transports.split(",") for victim in args.victims.split(",")]
    finally:
        for proc in busy:
            proc.kill()
    print(f"\n{'transport':9s} {'victim':17s} {'cycles':>6s} {'passed':>7s} {'restart silent':>15s} "
          f"{'goal failed':>12s} {'resume median s':>16s} {'max s':>6s}")
    for r in rows:
        print(f"{r['transport']:9s} {r['victim']:17s} {r['cycles']:6d} {r['passed']:7d} "
              f"{len(r['restarts_not_answering']):15d} {len(r['goals_refused_after_a_restart']):12d} "
              f"{r['resume_s_median']:16.2f} {r['resume_s_max']:6.2f}")
    print(json.dumps({"busy": args.busy, "rows": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The lockstep chain's floor: plant -> encoder -> controller -> plant with bare rclpy, none of
the project's code. Three roles pass a stamped sensor_msgs/JointState around the loop on the
project's QoS (reliable, depth 1000) with EventsExecutor, one message per hop, as
separate processes (optionally pinned to one core, as `irb1200 mission` pins the chain) or
as three nodes in one process. Prints a table, then one JSON line.

    .venv/bin/python bench/bare_chain.py [--ticks 20000] [--inprocess] [--pin CPU]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

ROLE = {"plant": ("/bare/command", "/bare/state"), "encoder": ("/bare/state", "/bare/encoder"),
        "controller": ("/bare/encoder", "/bare/command")}


def make_role(role: str, ticks: int, done: list):
    """A node of the loop: answers each message on its input with one on its output, the
    plant starting the loop and counting ticks."""
    from rclpy.node import Node
    from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    node = Node(f"bare_{role}")
    source, sink = ROLE[role]
    out = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=[0.0] * 6, velocity=[0.0] * 6,
                     effort=[0.0] * 6)
    pub = node.create_publisher(JointState, sink, qos)

    def answer(msg: JointState) -> None:
        out.header.stamp.sec, out.header.stamp.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
        if role == "plant":
            tick = msg.header.stamp.nanosec // 1_000_000 + 1000 * msg.header.stamp.sec + 1
            if tick == 1:
                done.append(time.perf_counter())  # the loop is closed: time from here
            if tick > ticks:
                done.append(time.perf_counter())
                return
            out.header.stamp.sec, out.header.stamp.nanosec = divmod(tick * 1_000_000, 1_000_000_000)
        out.position = list(msg.position)
        pub.publish(out)

    node.create_subscription(JointState, source, answer, qos)
    return node, pub, out


def run_role(role: str, ticks: int, duration: float) -> None:
    import rclpy
    from rclpy.experimental import EventsExecutor

    rclpy.init()
    done: list[float] = []
    node, pub, out = make_role(role, ticks, done)
    executor = EventsExecutor()
    executor.add_node(node)
    cpu0 = time.process_time()
    end = time.monotonic() + duration
    if role == "plant":
        # start once both others are there and matched (their own links too: a grace period)
        while pub.get_subscription_count() < 1 or node.count_publishers("/bare/command") < 1:
            executor.spin_once(timeout_sec=0.05)
        time.sleep(1.0)
        pub.publish(out)  # tick 0
    while time.monotonic() < end and len(done) < 2:
        executor.spin_once(timeout_sec=0.05)
    if role == "plant":
        elapsed = done[1] - done[0] if len(done) == 2 else float("nan")
        print(json.dumps({"ticks": ticks, "ticks_per_s": round(ticks / elapsed, 1),
                          "tick_ms": round(1e3 * elapsed / ticks, 4), "cpu_s": round(time.process_time() - cpu0, 3)}))
    else:
        print(json.dumps({"cpu_s": round(time.process_time() - cpu0, 3)}))
    node.destroy_node()
    rclpy.shutdown()


def run_inprocess(ticks: int) -> dict:
    import rclpy
    from rclpy.experimental import EventsExecutor

    rclpy.init()
    done: list[float] = []
    roles = {role: make_role(role, ticks, done) for role in ROLE}
    executor = EventsExecutor()
    for node, _, _ in roles.values():
        executor.add_node(node)
    _, pub, out = roles["plant"]
    while pub.get_subscription_count() < 1:
        executor.spin_once(timeout_sec=0.05)
    for _ in range(20):
        executor.spin_once(timeout_sec=0.05)
    cpu0 = time.process_time()
    pub.publish(out)
    end = time.monotonic() + 300
    while time.monotonic() < end and len(done) < 2:
        executor.spin_once(timeout_sec=0.05)
    elapsed = done[1] - done[0]
    for node, _, _ in roles.values():
        node.destroy_node()
    rclpy.shutdown()
    return {"ticks": ticks, "ticks_per_s": round(ticks / elapsed, 1), "tick_ms": round(1e3 * elapsed / ticks, 4),
            "cpu_s": round(time.process_time() - cpu0, 3)}


def measure(ticks: int, inprocess: bool = False, pin: int | None = None, env: dict | None = None) -> dict:
    """One run of the loop; separate processes unless `inprocess`, pinned to CPU `pin` if given."""
    cmd = [sys.executable, __file__, "--ticks", str(ticks)] + (["--inprocess"] if inprocess else [])
    if inprocess:
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])
    duration = 30 + ticks / 500
    procs = {}
    for role in ROLE:
        procs[role] = subprocess.Popen(cmd[:2] + ["--role", role, "--ticks", str(ticks), "--duration", str(duration)],
                                       env=env, stdout=subprocess.PIPE, text=True)
        if pin is not None:
            os.sched_setaffinity(procs[role].pid, {pin})
    results = {role: json.loads(p.communicate(timeout=duration + 30)[0].strip().splitlines()[-1])
               for role, p in procs.items()}
    out = results["plant"]
    out["cpu_s_per_process"] = {role: r["cpu_s"] for role, r in results.items()}
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ticks", type=int, default=20000)
    parser.add_argument("--inprocess", action="store_true")
    parser.add_argument("--pin", type=int, help="pin the three processes to this CPU")
    parser.add_argument("--role", choices=tuple(ROLE), help=argparse.SUPPRESS)
    parser.add_argument("--duration", type=float, default=120.0, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role:
        run_role(args.role, args.ticks, args.duration)
        return 0
    result = run_inprocess(args.ticks) if args.inprocess else measure(args.ticks, pin=args.pin)
    print(f"{'bare chain, ' + ('one process' if args.inprocess else 'separate processes'):42s} "
          f"{result['tick_ms']:9.3f} ms/tick ({result['ticks_per_s']:.0f} ticks/s)")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Start and stop every node executable, over and over, with the machine loaded on purpose:
how long each takes to be in the graph and to exit after SIGINT, and any that does not exit
within the limit (its every thread's stack, from the SIGUSR1 dump each node has, is printed).
Prints a table, then one JSON line.

    .venv/bin/python bench/start_stop.py [--cycles 50] [--busy 2] [--limit 20]

Each cycle starts the registry's nodes (the bag recorder writing to a scratch directory) as
their own processes on a domain of their own, waits until a probe sees all of them, sends
each SIGINT and waits for it to exit.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from irb1200_bringup.launcher import executable, ros_args
from irb1200_bringup.registry import NODES


def busy() -> None:
    while True:
        pass


def cycle(domain: int, limit: float, scratch: Path) -> dict:
    import rclpy

    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    procs = {}
    start = time.monotonic()
    for node in NODES:
        params = {"bag_recorder": {"output": str(scratch / f"bag_{domain}")},
                  "foxglove_server": {"port": 0}}.get(node.name, {})
        args = [executable(node.name), *(ros_args(params) if params else [])]
        procs[node.name] = subprocess.Popen(args, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    probe = rclpy.create_node("start_stop_probe", context=context)
    try:
        while not set(procs) <= set(probe.get_node_names()):
            dead = {n: p.returncode for n, p in procs.items() if p.poll() is not None}
            if dead:
                raise RuntimeError(f"exited before they were up: {dead}")
            if time.monotonic() - start > 120:
                raise RuntimeError(f"not all up after 120 s: {probe.get_node_names()}")
            time.sleep(0.02)
    finally:
        probe.destroy_node()
        rclpy.shutdown(context=context)
    up = time.monotonic() - start
    sent = {}
    for name, proc in procs.items():
        proc.send_signal(signal.SIGINT)
        sent[name] = time.monotonic()
    exits, hung = {}, {}
    for name, proc in procs.items():
        try:
            _, err = proc.communicate(timeout=max(limit - (time.monotonic() - sent[name]), 0.1))
            exits[name] = time.monotonic() - sent[name]
            if proc.returncode != 0 or "Traceback" in err:
                hung[name] = f"exit code {proc.returncode}: {err[-2000:]}"
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGUSR1)  # every thread's Python stack to stderr
            time.sleep(1.0)
            proc.kill()
            _, err = proc.communicate()
            hung[name] = f"still running {limit:.0f} s after SIGINT; its threads:\n{err[-6000:]}"
    return {"up_s": up, "exit_s": exits, "failed": hung}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=50)
    parser.add_argument("--busy", type=int, default=2, help="busy-loop processes keeping the cores loaded")
    parser.add_argument("--limit", type=float, default=20.0, help="seconds a node has to exit after SIGINT")
    args = parser.parse_args()
    loads = [multiprocessing.Process(target=busy, daemon=True) for _ in range(args.busy)]
    for load in loads:
        load.start()
    rows, failures = [], []
    try:
        with tempfile.TemporaryDirectory() as scratch:
            for k in range(args.cycles):
                row = cycle(180 + k % 50, args.limit, Path(scratch))
                rows.append(row)
                slowest = max(row["exit_s"].items(), key=lambda kv: kv[1], default=("-", 0.0))
                print(f"cycle {k + 1:3d}: up in {row['up_s']:5.2f} s, slowest exit {slowest[0]} {slowest[1]:5.2f} s"
                      + (f", FAILED: {sorted(row['failed'])}" if row["failed"] else ""), flush=True)
                for name, why in row["failed"].items():
                    failures.append({"cycle": k + 1, "node": name, "why": why})
                    print(f"--- {name}\n{why}", flush=True)
    finally:
        for load in loads:
            load.terminate()
    print(f"\n{'node':20s} {'median exit (s)':>16s} {'max exit (s)':>13s}")
    for node in NODES:
        times = [r["exit_s"][node.name] for r in rows if node.name in r["exit_s"]]
        if times:
            print(f"{node.name:20s} {statistics.median(times):16.3f} {max(times):13.3f}")
    ups = [r["up_s"] for r in rows]
    print(f"up: median {statistics.median(ups):.2f} s, max {max(ups):.2f} s; {len(failures)} failures in "
          f"{len(rows)} cycles of {len(NODES)} nodes, {args.busy} busy loops")
    print(json.dumps({"cycles": len(rows), "nodes": len(NODES), "busy": args.busy, "failures": failures,
                      "up_median_s": round(statistics.median(ups), 3), "up_max_s": round(max(ups), 3),
                      "exit_max_s": round(max(max(r["exit_s"].values()) for r in rows), 3)}))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())

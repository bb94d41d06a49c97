"""Start-up to the first tick of `irb1200 mission`, as bench/graph_bench.py measures it (from
the command's spawn to the plant's log line "every reader is there: first tick"), without the
rest of the mission: once the plant has logged its first tick the mission is sent SIGINT.
Separate processes, one process (--inprocess) or both, N runs each; with --tree, each run of
the source trees given in turn (each tree's ros2_ws/src on PYTHONPATH, the rest of the
environment this one's), so that code before and after a change sees the machine alike.
The mission starts as from a shell: without the ROS wheels' bootstrap variables this Python
runs with, so it re-executes itself as a user's `irb1200 mission` does.

    .venv/bin/python bench/startup_bench.py [--runs 5] [--mode separate|inprocess|both]
        [--tree DIR ...] [--domain D]
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from source_tree import tree_environment  # noqa: E402

BIN = Path(sys.executable).parent
ROOT = Path(__file__).resolve().parents[1]
FIRST_TICK_LOG = r"\[INFO\] \[([\d.]+)\] \[plant_simulator\]: every reader is there"
BOOTSTRAP = ("_ROS_WHEELS_BOOTSTRAP_COMPLETE", "LD_LIBRARY_PATH")  # set by the wheels' .pth for its re-exec
TIMEOUT_S = 120.0


def tree_env(tree: Path, domain: int) -> dict:
    env = {key: value for key, value in os.environ.items() if key not in BOOTSTRAP}
    return tree_environment(tree / "ros2_ws" / "src", env | {"ROS_DOMAIN_ID": str(domain),
                                                               "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"})


def startup(tree: Path, inprocess: bool, domain: int) -> float | None:
    """Seconds from the mission's spawn to the plant's first tick (None: no first tick)."""
    with tempfile.TemporaryDirectory() as tmp:
        args = [str(BIN / "irb1200"), "mission", "--bag", f"{tmp}/bag", "--log-dir", f"{tmp}/logs"]
        args += ["--inprocess"] if inprocess else []
        log = Path(tmp) / ("stderr.log" if inprocess else "logs/plant_simulator.log")
        first = None
        with open(f"{tmp}/stderr.log", "w") as stderr:
            spawned = time.time()
            proc = subprocess.Popen(args, env=tree_env(tree, domain), stdout=subprocess.DEVNULL, stderr=stderr)
            deadline = time.monotonic() + TIMEOUT_S
            while first is None and proc.poll() is None and time.monotonic() < deadline:
                if log.is_file() and (found := re.search(FIRST_TICK_LOG, log.read_text())):
                    first = float(found.group(1))
                time.sleep(0.02)
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(timeout=60)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        return None if first is None else first - spawned


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--mode", choices=("separate", "inprocess", "both"), default="both")
    parser.add_argument("--tree", type=Path, action="append",
                        help="a source tree to run (repeatable, run in turn); default this one")
    parser.add_argument("--domain", type=int, default=80 + os.getpid() % 10,
                        help="the ROS domain of the first tree; each further tree the next")
    args = parser.parse_args()
    trees = args.tree or [ROOT]
    modes = {"separate": [False], "inprocess": [True], "both": [False, True]}[args.mode]
    results: dict[tuple[str, bool], list] = {(str(t), m): [] for t in trees for m in modes}
    for run in range(args.runs):
        for inprocess in modes:
            for k, tree in enumerate(trees):
                seconds = startup(tree, inprocess, args.domain + k)
                results[str(tree), inprocess].append(None if seconds is None else round(seconds, 2))
                print(f"run {run + 1}: {'one process' if inprocess else 'separate':11s} {tree}: {seconds}", flush=True)
    for (tree, inprocess), runs in results.items():
        done = [s for s in runs if s is not None]
        median = f"{statistics.median(done):.2f} s" if done else "-"
        print(f"{'one process' if inprocess else 'separate':11s} {tree}: median {median}, each run {runs}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Where a tick's time goes, node by node: the in-process mission under cProfile, each node's
callbacks summed (cumulative time, so a callback's own numpy/Pinocchio/publish work is in
it), per tick. The rest of the executor's time is rclpy and DDS: taking, deserializing and
dispatching messages. cProfile slows Python ~3x; the shares are what to read, and the
unprofiled mission's wall time per tick is printed beside them.

    .venv/bin/python bench/node_profile.py [--top 12]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import tempfile
import time

EXTRA: list[str] = []  # more mission options
# node -> its callbacks, by (module file name, function name)
CALLBACKS = {
    "plant_simulator": ("plant_simulator.py", ("on_command", "supervise", "on_gripper")),
    "encoder_quantizer": ("encoder_quantizer.py", ("on_state",)),
    "joint_controller": ("joint_controller.py", ("on_state", "on_wrench", "on_trajectory", "on_payload")),
    "payload_estimator": ("payload_estimator.py", ("on_state", "on_command", "on_task_status")),
    "task_sequencer": ("task_sequencer.py", ("on_state", "on_goal", "on_plant_status", "on_payload_status",
                                             "on_gains_set", "watchdog")),
    "bag_recorder": ("bag_recorder.py", ("on_event", "on_bus_message", "write_taken", "on_discovery_timer")),
    "state_publisher": ("state_publisher.py", ("on_state", "on_plant_status")),
    "cell_markers": ("cell_markers.py", ("on_plant_status",)),
}


def run_mission(tmp: str) -> float:
    from irb1200_bringup.cli import main

    start = time.perf_counter()
    code = main(["mission", "--inprocess", "--bag", f"{tmp}/bag", *EXTRA])
    if code != 0:
        raise SystemExit(f"mission exited {code}")
    return time.perf_counter() - start


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--top", type=int, default=12, help="also print the top functions by own time")
    parser.add_argument("--no-view", action="store_true", help="the mission without the 3-D view's nodes")
    args = parser.parse_args()
    if args.no_view:
        EXTRA.append("--no-view")
    os.environ.setdefault("ROS_DOMAIN_ID", str(80 + os.getpid() % 10))
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    from irb1200_bag.reader import Bag

    with tempfile.TemporaryDirectory() as tmp:
        wall_plain = run_mission(f"{tmp}/plain")
        profiler = cProfile.Profile()
        profiler.enable()
        wall_profiled = run_mission(f"{tmp}/profiled")
        profiler.disable()
        ticks = next(t.message_count for t in Bag(f"{tmp}/plain/bag").info.topics if t.name == "/joint_states")
    stats = pstats.Stats(profiler)
    by_node = {}
    for node, (module, names) in CALLBACKS.items():
        total = sum(ct for (path, _, fn), (_, _, _, ct, _) in stats.stats.items()
                    if os.path.basename(path) == module and fn in names)
        by_node[node] = total
    spin = sum(ct for (path, _, fn), (_, _, _, ct, _) in stats.stats.items() if fn == "spin_nodes")
    by_node["rclpy, DDS, bus (executor minus callbacks)"] = spin - sum(by_node.values())
    result = {
        "ticks": ticks,
        "wall_s": round(wall_plain, 2),
        "us_per_tick": round(1e6 * wall_plain / ticks, 1),
        "rtf": round(ticks * 1e-3 / wall_plain, 3),
        "profiled_wall_s": round(wall_profiled, 2),
        "profiled_us_per_tick": {k: round(1e6 * v / ticks, 1) for k, v in by_node.items()},
    }
    print(f"in-process mission: {ticks} ticks in {wall_plain:.1f} s = {result['us_per_tick']:.0f} us/tick "
          f"(x{result['rtf']:.2f} real time); under cProfile {wall_profiled:.1f} s")
    print(f"{'node':40s} {'us/tick (profiled)':>20s} {'share':>7s}")
    for node, seconds in by_node.items():
        print(f"{node:40s} {1e6 * seconds / ticks:20.1f} {100 * seconds / spin:6.1f}%")
    if args.top:
        stats.sort_stats("tottime").print_stats(args.top)
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

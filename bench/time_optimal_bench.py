"""What time-optimal parameterization gains on the mission's free-space segments, without ROS.

The mission is planned as the task sequencer plans it (`tasks.dry_run`); each free-space
segment is cut where its plan comes to rest into its legs (a Cartesian segment's straight
lines, the joint moves' single line), and each leg is timed again by TOPP-RA along the same
geometry (time_optimal.Toppra: `joint` for the joint moves, `path` for the legs' sampled
joints). Per segment and load: the hand-timed moving time (the planner's segment_duration
per leg; the settle holds left out of both), the time-optimal one, their ratio, and the
largest |tau| / effort_limit over the time-optimal samples (Robot.rne with the load). Every
segment carries the load, the pick approach too (it carries nothing in the mission): the
heavier case. The loads: the workpiece (payload.mass) and payload.example_loads' heavy.

Prints a table, then one JSON line.

    .venv/bin/python bench/time_optimal_bench.py [--speed-scale 1.0]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time

import numpy as np

FREE_SPACE = ("pick", "pick/lift", "identify_load/approach", "laser/approach", "polish/approach",
              "polish/retract", "home")
JOINT_MOVES = ("identify_load/approach", "home")  # Planner.joint: a straight line in joint space


def legs(traj) -> list[np.ndarray]:
    """The q of each stretch between two rests (a hold is no leg)."""
    moving = np.flatnonzero(np.abs(traj.qd).max(axis=1) > 0.0)
    if not len(moving):
        return []
    breaks = np.flatnonzero(np.diff(moving) > 1)
    starts = np.concatenate([[moving[0]], moving[breaks + 1]]) - 1
    ends = np.concatenate([moving[breaks], [moving[-1]]]) + 1
    return [traj.q[a : b + 1] for a, b in zip(starts, ends, strict=True)]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speed-scale", type=float, default=None, help="speed override (default: the config's)")
    args = parser.parse_args()
    logging.disable(logging.WARNING)  # the config's inertia notes; toppra's chatter
    from irb1200_description.model import Robot
    from irb1200_description.time_optimal import Toppra
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.planning import Planner
    from irb1200_tasks.tasks import Context, Move, Observation, dry_run

    robot = Robot()
    planner = Planner(robot)
    topp = Toppra(robot)
    payload = robot.params.payload
    heavy = payload.example_load("heavy")
    loads = {f"workpiece {payload.mass:g} kg": payload.load(), f"heavy {heavy.mass:g} kg": heavy}
    actions = dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
    segments = [a for a in actions if isinstance(a, Move) and a.label in FREE_SPACE]
    tau_max = robot.params.robot.tau_max
    dynamics = Robot(robot.params)
    rows = []
    for load_name, load in loads.items():
        dynamics.attach_load(load)
        for move in segments:
            pieces = legs(move.traj)
            hand = sum(len(q) - 1 for q in pieces) / planner.rate
            start = time.perf_counter()
            timed = [topp.joint(q[[0, -1]], load, args.speed_scale) if move.label in JOINT_MOVES
                     else topp.path(q, load, args.speed_scale) for q in pieces]
            solve = time.perf_counter() - start
            fast = sum(t.t[-1] for t in timed)
            tau = max(float(np.max(np.abs(dynamics.rne(*x)) / tau_max))
                      for t in timed for x in zip(t.q, t.qd, t.qdd, strict=True))
            rows.append({"load": load_name, "segment": move.label, "legs": len(pieces), "hand_s": round(hand, 3),
                         "optimal_s": round(fast, 3), "speedup": round(hand / fast, 2), "tau_ratio": round(tau, 3),
                         "solve_ms": round(1e3 * solve, 1)})
    print(f"{'load':16s} {'segment':24s} {'legs':>4s} {'hand-timed s':>12s} {'optimal s':>10s} {'speed-up':>9s} "
          f"{'max |tau|/tau_max':>18s} {'solve ms':>9s}")
    for r in rows:
        print(f"{r['load']:16s} {r['segment']:24s} {r['legs']:4d} {r['hand_s']:12.3f} {r['optimal_s']:10.3f} "
              f"{r['speedup']:8.2f}x {r['tau_ratio']:18.3f} {r['solve_ms']:9.1f}")
    for load_name in loads:
        mine = [r for r in rows if r["load"] == load_name]
        hand, fast = sum(r["hand_s"] for r in mine), sum(r["optimal_s"] for r in mine)
        print(f"{load_name:16s} {'all free-space':24s} {'':4s} {hand:12.3f} {fast:10.3f} {hand / fast:8.2f}x")
    scale = topp.speed_scale if args.speed_scale is None else args.speed_scale
    print(json.dumps({"speed_scale": scale, "torque_margin": robot.params.tasks.time_optimal.torque_margin,
                      "segments": rows}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

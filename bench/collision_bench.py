"""What collision safety costs: the plan-time check of a mission's segments, and the plant's
run-time guard per tick. Without ROS:

- planning: the mission's `dry_run` (every segment planned and checked), and the share of
  it spent in the collision check, median of --repeat runs;
- run time: the whole mission in a closed loop of the pure cores (plant, F/T, encoder,
  controller on each segment's law, the grip and the estimate as the mission has them),
  the plant's step timed with the guard and without, the guard's own share timed inside the
  guarded step (the difference of two runs is below this machine's noise), and its checks
  counted.

Prints a table, then one JSON line.

    .venv/bin/python bench/collision_bench.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import statistics
import sys
import time

import numpy as np

ENCODER_STEP_DEG = 0.1  # encoder_quantizer's default resolution_deg


def planning_seconds(planner) -> tuple[float, float]:
    """A mission's dry run (every segment planned and checked): its wall time, and the time
    spent in the collision check."""
    from irb1200_description import scene as scene_mod
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.tasks import Context, Observation, dry_run

    real = scene_mod.Scene.check_path
    spent = [0.0]

    def timed(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return real(self, *args, **kwargs)
        finally:
            spent[0] += time.perf_counter() - t0

    scene_mod.Scene.check_path = timed
    try:
        t0 = time.perf_counter()
        dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
        return time.perf_counter() - t0, spent[0]
    finally:
        scene_mod.Scene.check_path = real


def timed(method, spent: list[float], after=None):
    """The bound method, timed into spent[0] (after(result) sees each result)."""

    def call(*args):
        t0 = time.perf_counter()
        out = method(*args)
        spent[0] += time.perf_counter() - t0
        if after is not None:
            after(out)
        return out

    return call


def closed_loop_mission(actions, guarded: bool, payload_mass: float) -> dict:
    """The mission's moves in a closed loop; the plant's step time per tick and the checks."""
    from irb1200_control.encoder import Quantizer
    from irb1200_control.laws import JointController, Reference, default_gains
    from irb1200_control.loop import run_closed_loop
    from irb1200_control.plant import Gripper, Plant, PulleyContact
    from irb1200_description.model import Robot
    from irb1200_description.scene import Guard, Scene
    from irb1200_tasks.tasks import Move

    robot_plant, robot_ctrl = Robot(), Robot()
    plant = Plant(robot_plant, 1e-3)
    plant.contact = PulleyContact(robot_plant)
    step_time, guard_time, collisions = [0.0], [0.0], []
    if guarded:
        plant.guard = Guard(Scene(robot_plant))
        plant.guard.step = timed(plant.guard.step, guard_time)
    plant.step = timed(plant.step, step_time, lambda report: report.collision and collisions.append(report.collision))
    plant.reset(np.zeros(6))
    gripper = Gripper(robot_plant, payload_mass)
    quantize = Quantizer(math.radians(ENCODER_STEP_DEG))
    ctrl = JointController(robot_ctrl, 1e-3)
    gains = default_gains(robot_ctrl.params)  # the controller's parameters, as the node declares them
    ticks = 0
    for action in actions:
        if not isinstance(action, Move):
            gripper.command(action.close, robot_plant.kin.fkine(plant.q))
            plant.set_holding(gripper.holding, gripper.grip_pose)
            continue
        # the model carries what the mission's segment carries (the estimate: the true mass here)
        robot_ctrl.attach_payload(payload_mass if plant.holding and action.label != "pick/lift" else 0.0)
        ctrl.set_reference(Reference(plant.tick, action.traj.q, action.traj.qd, action.traj.qdd,
                                      gains.with_(**action.gains)))
        ticks += run_closed_loop(plant, quantize, ctrl)
    return {
        "ticks": ticks,
        "plant_us_per_tick": 1e6 * step_time[0] / ticks,
        "guard_us_per_tick": 1e6 * guard_time[0] / ticks,
        "checks": plant.guard.checks if guarded else 0,
        "collisions": collisions,
    }


def main() -> int:
    logging.disable(logging.WARNING)
    from irb1200_description.model import Robot
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.planning import Planner
    from irb1200_tasks.tasks import Context, Observation, dry_run

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    planner = Planner(Robot())
    timings = [planning_seconds(planner) for _ in range(args.repeat)]
    plan = {"total": statistics.median(t for t, _ in timings), "check": statistics.median(c for _, c in timings)}
    actions = dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
    mass = float(planner.robot.params.payload.mass)
    runs = {True: [], False: []}
    for _ in range(args.repeat):
        for guarded in (False, True):
            runs[guarded].append(closed_loop_mission(actions, guarded, mass))
    step = {g: statistics.median(r["plant_us_per_tick"] for r in rs) for g, rs in runs.items()}
    guard_share = statistics.median(r["guard_us_per_tick"] for r in runs[True])
    guarded = runs[True][0]
    result = {
        "planning_s": round(plan["total"], 4),
        "planning_check_s": round(plan["check"], 4),
        "plant_us_per_tick": {"guard": round(step[True], 2), "no_guard": round(step[False], 2)},
        "guard_us_per_tick": round(guard_share, 2),
        "ticks": guarded["ticks"],
        "guard_checks": guarded["checks"],
        "collisions": len(guarded["collisions"]),
    }
    print(f"{'mission planning (dry run), s':44s}{plan['total']:>10.3f}")
    print(f"{'  of which the collision check, s':44s}{plan['check']:>10.3f}")
    print(f"{'plant step, us per tick':44s}{step[True]:>10.2f} guard   {step[False]:>10.2f} none")
    print(f"{'  the guard inside it, us per tick':44s}{guard_share:>10.2f}")
    print(f"{'  guard checks / ticks':44s}{guarded['checks']:>10d} / {guarded['ticks']}")
    print(f"{'  unplanned contacts in the closed loop':44s}{len(guarded['collisions']):>10d}")
    print(json.dumps(result))
    return 0


if __name__ == "__main__":
    sys.exit(main())

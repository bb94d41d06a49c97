"""What the lockstep chain's pure cores cost per tick, without ROS: the plant step, the F/T
reading, the encoder and the controller (observe + law), in a closed loop over a segment of
each law the mission runs (torque pick, torque with the payload, hybrid polish sweep).
Prints a table, then one JSON line.

    .venv/bin/python bench/chain_core_bench.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
import time

import numpy as np

ENCODER_STEP_DEG = 0.1  # encoder_quantizer's default resolution_deg


def run_segment(robot_plant, robot_ctrl, q0, traj, gains, holding: bool, repeat: int) -> dict:
    from irb1200_control.encoder import Quantizer
    from irb1200_control.laws import JointController, Reference
    from irb1200_control.plant import Plant, PulleyContact

    best = None
    for _ in range(repeat):
        plant = Plant(robot_plant, 1e-3)
        plant.reset(q0)
        plant.contact = PulleyContact(robot_plant)
        plant.holding = holding
        quantize = Quantizer(math.radians(ENCODER_STEP_DEG))
        ctrl = JointController(robot_ctrl, 1e-3)
        ctrl.set_reference(Reference(0, traj.q, traj.qd, traj.qdd, gains))
        spent = dict.fromkeys(("sense", "encoder", "controller", "plant"), 0.0)
        ticks = 0
        clock = time.perf_counter
        while True:
            t0 = clock()
            wrench = plant.sense_contact()
            t1 = clock()
            y = quantize(plant.q)
            t2 = clock()
            ctrl.wrench = wrench
            ctrl.observe(plant.tick, y)
            cmd = ctrl.command(plant.tick)
            t3 = clock()
            if cmd is None:
                break
            plant.step(cmd)
            t4 = clock()
            spent["sense"] += t1 - t0
            spent["encoder"] += t2 - t1
            spent["controller"] += t3 - t2
            spent["plant"] += t4 - t3
            ticks += 1
        per_tick = {k: 1e6 * v / ticks for k, v in spent.items()}
        per_tick["total"] = sum(per_tick.values())
        if best is None or per_tick["total"] < best["total"]:
            best = per_tick
    return {k: round(v, 2) for k, v in best.items()}


def main() -> int:
    logging.disable(logging.WARNING)
    from irb1200_control.laws import Gains
    from irb1200_description.model import Robot
    from irb1200_tasks.planning import Planner

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    robot_plant, robot_ctrl = Robot(), Robot()
    planner = Planner(Robot())
    force = robot_plant.params.tasks.polish.force
    q0 = np.zeros(6)
    pick = planner.pick(q0.copy(), None)
    results = {"torque_pick": run_segment(robot_plant, robot_ctrl, q0, pick, Gains(law="torque"), False, args.repeat)}
    q_pick = pick.q[-1]
    robot_plant.attach_payload(2.0)
    robot_ctrl.attach_payload(2.0)
    laser = planner.laser_approach(q_pick.copy(), None)
    results["torque_payload"] = run_segment(robot_plant, robot_ctrl, q_pick, laser, Gains(law="torque"), True,
                                            args.repeat)
    q_laser = laser.q[-1]
    approach = planner.polish_approach(q_laser.copy(), None)
    sweep = planner.polish_sweep(approach.q[-1].copy())
    results["hybrid_sweep"] = run_segment(robot_plant, robot_ctrl, approach.q[-1], sweep,
                                          Gains(law="hybrid", force_reference=force), True, args.repeat)
    cols = ("sense", "encoder", "controller", "plant", "total")
    print(f"{'segment (us per tick, best of ' + str(args.repeat) + ')':34s}" + "".join(f"{c:>12s}" for c in cols))
    for name, row in results.items():
        print(f"{name:34s}" + "".join(f"{row[c]:12.1f}" for c in cols))
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())

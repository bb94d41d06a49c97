"""Laser-stroke tracking with all six joints under computed torque, by the load the
controller's model carries: the truth, the full identified load, the mass only (on the grip's
nominal COM and shape), and nothing. No ROS: the cores' closed loop (plant + 0.1 deg encoders +
controller), from the laser pose, the stroke out (joint 6 turning a full turn) for each load:
the design's cylinder and the parameter file's example loads. The identified load comes from
the identification motion run first on the same plant (LoadIdentifier, as in the tests).

Prints a table (RMS tracking error per joint, degrees) and one JSON line.
Usage: .venv/bin/python bench/load_tracking.py
"""

from __future__ import annotations

import json
import logging
import math
import time

import numpy as np
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains
from irb1200_control.loop import carrying, logged_closed_loop, run_closed_loop
from irb1200_control.payload import LoadIdentifier
from irb1200_description import params as params_mod
from irb1200_description.load import Load
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner

GAINS = Gains(law="torque", torque_joints=6)
STEP = math.radians(0.1)
DT = 1.0 / params_mod.load().tasks.rate


def identified(planner: Planner, truth: Load) -> Load:
    traj, _ = planner.identification(planner.identification_pose(np.zeros(6)).q[-1])
    mass_only = planner.robot.params.payload.load(truth.mass)
    plant, controller = carrying(traj, truth, mass_only, GAINS, DT)
    y, tau, driven = logged_closed_loop(plant, Quantizer(STEP), controller)
    n = len(y)
    return LoadIdentifier(Robot(), DT).identify(y, tau, driven, (traj.q[:n], traj.qd[:n], traj.qdd[:n])).load


def stroke_rms(planner: Planner, truth: Load, model: Load | None) -> list[float]:
    q0 = planner.robot.ikine(planner.poses["laser"])
    stroke = planner.laser_strokes(q0)[0]
    plant, controller = carrying(stroke, truth, model, GAINS, DT)
    errors = []
    run_closed_loop(plant, Quantizer(STEP), controller,
                    lambda plant, y, cmd: errors.append(plant.q - stroke.q[plant.tick]))
    return np.degrees(np.sqrt(np.mean(np.square(errors), axis=0))).round(4).tolist()


def main() -> None:
    logging.disable(logging.WARNING)
    t0 = time.perf_counter()
    robot = Robot()
    planner = Planner(robot)
    pl = robot.params.payload
    loads = {"cylinder": pl.load(), **{name: pl.example_load(name) for name in pl.example_loads}}
    rows = []
    for name, truth in loads.items():
        models = {"truth": truth, "identified": identified(planner, truth),
                  "mass only": pl.load(truth.mass), "none": None}
        for label, model in models.items():
            rows.append({"load": name, "model": label, "rms_deg": stroke_rms(planner, truth, model)})
    head = f"{'load':<10}{'model':<12}" + "".join(f"{'j' + str(j + 1) + ' °':>10}" for j in range(6))
    print("laser stroke, all six joints under computed torque: RMS tracking error")
    print(head)
    print("-" * len(head))
    for r in rows:
        print(f"{r['load']:<10}{r['model']:<12}" + "".join(f"{e:>10.4f}" for e in r["rms_deg"]))
    print(json.dumps({"bench": "load_tracking", "seconds": round(time.perf_counter() - t0, 1), "rows": rows}))


if __name__ == "__main__":
    main()

"""Payload estimate sensitivity: error vs encoder step, number of samples and smoother.

Two scenarios, both through irb1200_control.payload (no ROS):

(a) excitation: the 2 kg workpiece gripped at the pick pose, the 3 s identification motion
    under computed torque (joints 1-3; wrist position-driven) on quantized encoders. One
    closed-loop batch per encoder step; each sample count is an evenly spaced pick from it
    (after smoothing the whole batch).
(b) report: the report's section V experiment (21 kg lumped at the wrist centre, 19 kg
    compensated, the arm moving under the imbalance from rest), `samples` ticks long. The arm
    falls onto joint 2's -100 deg limit at ~1.6 s: 3000-tick rows include the limit's reaction,
    which the rigid-body model cannot explain.
"used" is the samples left after the estimator drops the batch ends (10% each side at most).

(c) load: the full load identification (irb1200_control.payload.LoadIdentifier): the 2 kg
    cylinder, the identification motion (two sin^3 terms per joint, two joint-6 configurations)
    under computed torque on all six joints, the controller carrying the true mass on the grip's
    nominal COM and shape. One closed loop per encoder step; "samples" is the rows per joint
    the regression keeps (every 40th, 20th, 10th or 5th tick of the filtered rows). Errors in
    mass, each COM coordinate and each principal moment.

Smoothers: savgol (local cubic fit, zero phase; window 201 in (a), the whole batch in (b)) and
lowpass (the report's eq. 27 first-order low-pass, tau 0.01 s, then backward differences). The
estimator passes the torques through the same filter as the angles.

Prints a table and one JSON line. Usage: .venv/bin/python bench/payload_sensitivity.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import time
from functools import partial

import numpy as np
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains, JointController, Reference
from irb1200_control.loop import carrying, logged_closed_loop, run_closed_loop
from irb1200_control.payload import SMOOTHERS, EstimationError, LoadIdentifier, PayloadEstimator, report_experiment
from irb1200_control.plant import EFFORT, Gripper, Plant
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner

WORKPIECE_KG = 2.0
REPORT_KG = 21.0
STEPS_DEG = (0.01, 0.1, 0.5)
SAMPLES = (100, 300, 1000, 3000)
QUICK_STEPS_DEG = (0.1,)
QUICK_SAMPLES = (300, 1000)


def excitation_batch(step_deg: float, mass: float = WORKPIECE_KG):
    """(quantized q, commanded values, torque-driven joints) of the identification motion."""
    robot = Robot()
    dt = 1.0 / robot.params.tasks.rate
    q0 = robot.ikine(robot.params.pose("pick_pose"))
    plant = Plant(Robot(), dt)
    plant.reset(q0)
    gripper = Gripper(plant.robot, mass)
    gripper.command(True, plant.robot.kin.fkine(plant.q))
    if not gripper.holding:
        raise RuntimeError("the gripper missed the workpiece at the pick pose")
    motion = Planner(robot).excitation(q0)
    controller = JointController(Robot(), dt)
    controller.set_reference(Reference(0, motion.q, motion.qd, motion.qdd, Gains(law="torque")))
    q_log, value_log, driven = [], [], []

    def log(plant, y, cmd):
        q_log.append(y)
        value_log.append(cmd.value.copy())
        driven[:] = cmd.interface == EFFORT

    run_closed_loop(plant, Quantizer(math.radians(step_deg)), controller, log)
    return np.array(q_log), np.array(value_log), np.array(driven, dtype=bool), dt


def row(scenario: str, step_deg: float, samples: int, smoother: str, truth: float, run) -> dict:
    """One estimate as a table/JSON row; a refused batch is reported, not raised."""
    t0 = time.perf_counter()
    out = {"scenario": scenario, "step_deg": step_deg, "samples": samples, "smoother": smoother, "truth_kg": truth}
    try:
        est = run()
    except EstimationError as exc:
        return {**out, "error": str(exc)}
    return {
        **out,
        "used": est.samples,
        "mass_kg": round(est.mass, 5),
        "error_kg": round(est.mass - truth, 5),
        "error_pct": round(100.0 * (est.mass - truth) / truth, 3),
        "std_kg": round(est.mass_std, 5),
        "residual_nm": round(est.residual_rms, 4),
        "seconds": round(time.perf_counter() - t0, 3),
    }


def excitation_rows(steps_deg, sample_counts) -> list[dict]:
    rows = []
    for step in steps_deg:
        q, tau, driven, dt = excitation_batch(step)  # one closed loop per encoder step
        for smoother in SMOOTHERS:
            estimator = PayloadEstimator(Robot(), dt, smoother=smoother)
            for n in sample_counts:
                run = partial(estimator.estimate, q, tau, driven, samples=n)
                rows.append(row("excitation", step, n, smoother, WORKPIECE_KG, run))
    return rows


def report_rows(steps_deg, sample_counts) -> list[dict]:
    rows = []
    for step in steps_deg:
        for smoother in SMOOTHERS:
            for n in sample_counts:
                run = partial(report_experiment, resolution_deg=step, samples=n, smoother=smoother)
                rows.append(row("report", step, n, smoother, REPORT_KG, run))
    return rows


def load_rows(steps_deg, decimations) -> list[dict]:
    robot = Robot()
    dt = 1.0 / robot.params.tasks.rate
    planner = Planner(robot)
    traj, cond = planner.identification(planner.identification_pose(np.zeros(6)).q[-1])
    truth = robot.params.payload.load()
    rows = []
    for step in steps_deg:
        mass_only = robot.params.payload.load(truth.mass)
        plant, controller = carrying(traj, truth, mass_only, Gains(law="torque", torque_joints=6), dt)
        y, tau, driven = logged_closed_loop(plant, Quantizer(math.radians(step)), controller)
        n = len(y)
        for decimate in decimations:
            est = LoadIdentifier(Robot(), dt, decimate=decimate).identify(
                y, tau, driven, (traj.q[:n], traj.qd[:n], traj.qdd[:n]))
            moments, true_moments = est.load.principal_moments(), truth.principal_moments()
            rows.append({
                "scenario": "load", "step_deg": step, "samples": est.samples, "condition": round(cond, 3),
                "mass_error_pct": round(100 * (est.load.mass - truth.mass) / truth.mass, 4),
                "com_error_mm": [round(1000 * e, 4) for e in est.load.com - truth.com],
                "moment_error_pct": [round(100 * e, 2) for e in (moments - true_moments) / true_moments],
                "projected": est.projected,
            })
    return rows


def print_load_table(rows: list[dict]) -> None:
    print(f"\nfull load identification (2 kg cylinder; regressor condition number {rows[0]['condition']})")
    head = f"{'step°':>6}{'rows':>6}{'mass %':>9}  {'COM error x, y, z (mm)':<24}{'principal moments error %':<26}"
    print(head)
    print("-" * len(head))
    for r in rows:
        com = ", ".join(f"{e:+.3f}" for e in r["com_error_mm"])
        moments = ", ".join(f"{e:+.1f}" for e in r["moment_error_pct"])
        print(f"{r['step_deg']:>6g}{r['samples']:>6}{r['mass_error_pct']:>+9.3f}  {com:<24}{moments:<26}")


def print_table(rows: list[dict]) -> None:
    head = f"{'scenario':<11}{'step°':>6}{'n':>6}{'used':>6}  {'smoother':<8}{'estimate kg':>12}{'error kg':>10}" \
           f"{'error %':>9}{'std kg':>9}{'resid N m':>10}"
    print(head)
    print("-" * len(head))
    for r in rows:
        lead = f"{r['scenario']:<11}{r['step_deg']:>6g}{r['samples']:>6}"
        if "error" in r:
            print(f"{lead}{'':>6}  {r['smoother']:<8}refused: {r['error']}")
            continue
        print(f"{lead}{r['used']:>6}  {r['smoother']:<8}{r['mass_kg']:>12.4f}{r['error_kg']:>+10.4f}"
              f"{r['error_pct']:>+9.2f}{r['std_kg']:>9.4f}{r['residual_nm']:>10.3f}")


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help=f"only {QUICK_STEPS_DEG} deg and {QUICK_SAMPLES} samples")
    args = parser.parse_args(argv)
    logging.disable(logging.WARNING)  # the model's inertia notes would interleave with the table
    steps, counts = (QUICK_STEPS_DEG, QUICK_SAMPLES) if args.quick else (STEPS_DEG, SAMPLES)
    t0 = time.perf_counter()
    rows = excitation_rows(steps, counts) + report_rows(steps, counts)
    print_table(rows)
    loads = load_rows(steps, (10,) if args.quick else (40, 20, 10, 5))
    print_load_table(loads)
    rows += loads
    seconds = round(time.perf_counter() - t0, 1)
    print(json.dumps({"bench": "payload_sensitivity", "quick": args.quick, "seconds": seconds, "rows": rows}))


if __name__ == "__main__":
    main()

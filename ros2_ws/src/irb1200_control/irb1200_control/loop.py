"""The lockstep chain's cores in one closed loop, without ROS: each tick the plant's F/T
reading and quantized state go to the controller, whose command the plant integrates, in
the order the nodes run them. For tests, benchmarks and studies of the cores."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from irb1200_description.load import Load
from irb1200_description.model import Robot

from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains, JointController, Reference
from irb1200_control.plant import EFFORT, Command, Plant


def run_closed_loop(
    plant: Plant,
    quantize: Quantizer,
    controller: JointController,
    on_tick: Callable[[Plant, np.ndarray, Command], None] | None = None,
) -> int:
    """Tick until the controller's reference is over (it has no command); `on_tick(plant,
    measured angles, command)` sees each tick before the plant integrates it. The ticks run."""
    ticks = 0
    while True:
        if plant.contact is not None:
            controller.wrench[:] = plant.sense_contact()
        y = quantize(plant.q)
        controller.observe(plant.tick, y)
        cmd = controller.command(plant.tick)
        if cmd is None:
            return ticks
        if on_tick is not None:
            on_tick(plant, y, cmd)
        plant.step(cmd)
        ticks += 1


def logged_closed_loop(plant: Plant, quantize: Quantizer, controller: JointController):
    """run_closed_loop, logging what the payload estimator sees: (quantized angles (N, 6),
    commanded values (N, 6), torque-driven joints (6,) bool) of each tick."""
    angles, values = [], []
    driven = np.zeros(plant.n, dtype=bool)

    def log(plant, y, cmd):
        angles.append(y)
        values.append(cmd.value.copy())
        driven[:] = cmd.interface == EFFORT

    run_closed_loop(plant, quantize, controller, log)
    return np.array(angles), np.array(values), driven


def carrying(traj, truth: Load, model: Load | None, gains: Gains, dt: float) -> tuple[Plant, JointController]:
    """A plant holding `truth` at the start of `traj` (a JointTrajectory), and a controller
    tracking it under `gains` whose model carries `model` (None: no payload)."""
    plant = Plant(Robot(), dt)
    plant.reset(traj.q[0])
    plant.robot.attach_load(truth)
    controller_robot = Robot()
    if model is not None:
        controller_robot.attach_load(model)
    controller = JointController(controller_robot, dt)
    controller.set_reference(Reference(0, traj.q, traj.qd, traj.qdd, gains))
    return plant, controller

"""What the lockstep chain costs per tick in one process, node handlers included: the plant,
encoder and controller nodes on an intra-process bus, ticked by the bus's dispatch alone (no
executor, no other node), against the same segment through the pure cores alone
(bench/chain_core_bench.py's loop). The difference is the nodes' glue: the CDR writing, the
bus, the lockstep checks. Segments: the pick under computed torque, the laser approach with
the payload. Best of --repeat runs each, interleaved. Prints a table, then one JSON line.

    .venv/bin/python bench/lockstep_bench.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
import chain_core_bench  # noqa: E402


def node_ticks(q0, traj, payload: float, holding: bool) -> float:
    """µs per tick of the three nodes answering each other over the bus until the segment ends."""
    from irb1200_control.nodes.encoder_quantizer import EncoderQuantizer
    from irb1200_control.nodes.joint_controller import JointControllerNode
    from irb1200_control.nodes.plant_simulator import RUNNING, PlantSimulator
    from irb1200_plumbing.cdr import write_joint_trajectory
    from irb1200_plumbing.common import JOINT_STATES
    from irb1200_plumbing.intra import IntraProcess
    from rclpy.parameter import Parameter

    bus = IntraProcess()
    plant = PlantSimulator(intra_process=bus, parameter_overrides=[
        Parameter("initial_positions", value=[float(x) for x in q0])])
    encoder = EncoderQuantizer(intra_process=bus)
    controller = JointControllerNode(intra_process=bus, parameter_overrides=[Parameter("law", value="torque")])
    try:
        bus.attach(plant)
        bus.create_inbox(plant, None, JOINT_STATES, None)  # a recorder's share of the publication
        if payload:
            plant.robot.attach_payload(payload)
            controller.robot.attach_payload(payload)
        plant.plant.holding = holding
        controller.on_trajectory(write_joint_trajectory(0, controller.joint_names, controller.dt_ns,
                                                        traj.q, traj.qd, traj.qdd))
        plant.phase = RUNNING
        start = time.perf_counter()
        plant.publish_state()
        while bus.queue:
            bus.dispatch()
        return 1e6 * (time.perf_counter() - start) / plant.plant.tick
    finally:
        for node in (plant, encoder, controller):
            node.destroy_node()


def main() -> int:
    logging.disable(logging.WARNING)
    import rclpy
    from irb1200_control.laws import Gains
    from irb1200_description.model import Robot
    from irb1200_tasks.planning import Planner

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    planner = Planner(Robot())
    q0 = np.zeros(6)
    pick = planner.pick(q0.copy(), None)
    laser = planner.laser_approach(pick.q[-1].copy(), None)
    mass = Robot().params.payload.load().mass
    segments = {"torque_pick": (q0, pick, 0.0, False), "torque_payload": (pick.q[-1], laser, mass, True)}
    rclpy.init()
    results = {}
    try:
        for name, (start, traj, payload, holding) in segments.items():
            nodes, cores = [], []
            for _ in range(args.repeat):
                nodes.append(node_ticks(start, traj, payload, holding))
                robot_plant, robot_ctrl = Robot(), Robot()
                if payload:
                    robot_plant.attach_payload(payload)
                    robot_ctrl.attach_payload(payload)
                cores.append(chain_core_bench.run_segment(robot_plant, robot_ctrl, start, traj, Gains(law="torque"),
                                                          holding, 1)["total"])
            best_nodes, best_cores = min(nodes), min(cores)
            results[name] = {"nodes_us": round(best_nodes, 1), "cores_us": round(best_cores, 1),
                             "glue_us": round(best_nodes - best_cores, 1), "ticks": len(traj.q)}
    finally:
        rclpy.shutdown()
    print(f"{'segment (us per tick, best of ' + str(args.repeat) + ')':36s}{'nodes':>10s}{'cores':>10s}{'glue':>10s}")
    for name, row in results.items():
        print(f"{name:36s}{row['nodes_us']:10.1f}{row['cores_us']:10.1f}{row['glue_us']:10.1f}")
    print(json.dumps(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""`irb1200 poses`: the model's answers for the report's task poses (FK at zero, IK of each)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from irb1200_description.kinematics import rotation_error

if TYPE_CHECKING:
    from irb1200_description.model import Robot

TASK_POSES = ("pick_pose", "laser_pose", "polish_pose")


def _matrix(T: np.ndarray, indent: str = "    ") -> str:
    return "\n".join(indent + "[" + ", ".join(f"{x:8.4f}" for x in row) + "]" for row in T)


def report(robot: Robot) -> str:
    zero = np.zeros(robot.n)
    lines = ["Forward kinematics at q = 0 (tool0 in world):", _matrix(robot.kin.fkine(zero))]
    for name in TASK_POSES:
        T = robot.params.pose(name)
        sols = robot.kin.ikine_solutions(T, zero)
        q = robot.ikine(T, zero)
        E = robot.kin.fkine(q)
        lines += [
            "",
            f"{name}: target",
            _matrix(T),
            f"  {len(robot.kin.ikine_all(T))} closed-form solutions, {len(sols)} within the joint limits",
            "  nearest to q = 0 (rad): [" + ", ".join(f"{x:.4f}" for x in q) + "]",
            "                  (deg): [" + ", ".join(f"{x:.1f}" for x in np.degrees(q)) + "]",
            f"  FK check: position error {np.abs(E[:3, 3] - T[:3, 3]).max():.1e} m, "
            f"rotation error {rotation_error(E[:3, :3], T[:3, :3]):.1e} rad",
        ]
    return "\n".join(lines)


def run(args) -> int:
    # the model (Pinocchio) only for this sub-command: `irb1200` loads this module for every one
    from irb1200_description.model import Robot

    print(report(Robot()))
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("poses", help="print FK at zero and IK of the task poses")
    parser.set_defaults(func=run)

"""Task planning (no ROS): joint references for pick, laser, home from the current joints.

Every plan is checked before it is used: joint limits, and speeds below `speed_margin` of
the limits. An unreachable pose or a plan that breaks a limit raises PlanError.
"""

from __future__ import annotations

import math

import numpy as np
from irb1200_description import trajectory as tr
from irb1200_description.kinematics import IKError, rotation_error
from irb1200_description.model import Robot


class PlanError(ValueError):
    """A task that cannot be planned from here (unreachable, limits)."""


def translate_tool(T: np.ndarray, dz: float) -> np.ndarray:
    """T * Trans_z(dz): move along the tool's own z axis."""
    out = T.copy()
    out[:3, 3] += dz * T[:3, 2]
    return out


class Planner:
    def __init__(self, robot: Robot):
        self.robot = robot
        p = robot.params
        self.rate = float(p.tasks["rate"])
        self.duration = float(p.tasks["segment_duration"])
        self.settle = float(p.tasks["settle_time"])
        self.margin = float(p.tasks["speed_margin"])
        self.r = p.robot
        self.poses = {name: p.pose(name + "_pose") for name in ("pick", "laser", "polish")}
        self.stroke = float(p.tasks["laser_stroke"])
        self.excite = p.tasks["excitation"]

    # -- checks --------------------------------------------------------------------
    def check(self, traj: tr.JointTrajectory, what: str) -> tr.JointTrajectory:
        if not np.all(np.isfinite(traj.q)):
            raise PlanError(f"{what}: plan is not finite")
        low = traj.q < self.r.q_min - 1e-9
        high = traj.q > self.r.q_max + 1e-9
        if low.any() or high.any():
            j = int(np.flatnonzero((low | high).any(axis=0))[0])
            raise PlanError(f"{what}: joint {j + 1} would leave its limits")
        speed = np.abs(traj.qd).max(axis=0) / self.r.v_max
        if speed.max() > self.margin:
            j = int(np.argmax(speed))
            raise PlanError(f"{what}: joint {j + 1} would need {100 * speed[j]:.0f}% of its speed limit")
        return traj

    def pose_error(self, q: np.ndarray, T: np.ndarray) -> tuple[float, float]:
        """Tool position (m) and orientation (rad) error at joints q."""
        E = self.robot.kin.fkine(q)
        return float(np.linalg.norm(E[:3, 3] - T[:3, 3])), rotation_error(E[:3, :3], T[:3, :3])

    # -- primitives ----------------------------------------------------------------
    def hold(self, q: np.ndarray, duration: float) -> tr.JointTrajectory:
        t = tr.sample_times(duration, self.rate)
        zeros = np.zeros((len(t), len(q)))
        return tr.JointTrajectory(t, np.tile(q, (len(t), 1)), zeros, zeros.copy())

    def cartesian(self, q0: np.ndarray, T_goal: np.ndarray, duration: float, what: str) -> tr.JointTrajectory:
        """ctraj from the tool pose at q0 to T_goal, followed in joint space."""
        try:
            self.robot.ikine(T_goal, q0)  # reject an unreachable goal before the path
            path = tr.ctraj(self.robot.kin.fkine(q0), T_goal, duration, self.rate)
            traj = tr.cartesian_to_joint(self.robot, path, q0)
        except IKError as err:
            raise PlanError(f"{what}: {err}") from err
        return self.check(traj, what)

    def joint(self, q0: np.ndarray, q1: np.ndarray, duration: float | None, what: str) -> tr.JointTrajectory:
        """jtraj, stretched if needed so the quintic's peak speed (1.875 x mean) fits the limits."""
        needed = float(np.max(1.875 * np.abs(np.asarray(q1) - q0) / (self.margin * self.r.v_max)))
        T = max(duration or self.duration, math.ceil(needed * 10) / 10)
        return self.check(tr.jtraj(q0, q1, T, self.rate), what)

    # -- tasks ---------------------------------------------------------------------
    def pick(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        traj = self.cartesian(q, self.poses["pick"], duration or self.duration, "pick")
        return traj.then(self.hold(traj.q[-1], self.settle))

    def laser_approach(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        traj = self.cartesian(q, self.poses["laser"], duration or self.duration, "laser approach")
        return traj.then(self.hold(traj.q[-1], self.settle))

    def laser_strokes(self, q: np.ndarray, duration: float | None = None) -> list[tr.JointTrajectory]:
        """Along tool -z by the stroke and back, joint 6 turning a full turn and back.

        The turn's direction comes from joint 6's range: +2 pi where it fits, else -2 pi."""
        duration = duration or self.duration
        T_start = self.robot.kin.fkine(q)
        T_end = translate_tool(T_start, -self.stroke)
        out_path = self.cartesian(q, T_end, duration, "laser stroke")
        back_path = self.cartesian(out_path.q[-1], T_start, duration, "laser stroke back")
        s, sd, sdd = tr.trapezoidal(duration, out_path.t)
        for turn in (2 * math.pi, -2 * math.pi):
            q6 = out_path.q[:, 5] + turn * s
            if q6.min() >= self.r.q_min[5] and q6.max() <= self.r.q_max[5]:
                break
        else:
            raise PlanError("laser stroke: joint 6 has no room for a full turn either way")
        strokes = []
        for traj, sign in ((out_path, 1.0), (back_path, -1.0)):
            # back: the turn unwinds along the same time law (s runs 0 -> 1 again)
            offset = turn * (s if sign > 0 else 1.0 - s)
            traj.q[:, 5] += offset
            traj.qd[:, 5] += sign * turn * sd
            traj.qdd[:, 5] += sign * turn * sdd
            strokes.append(self.check(traj, "laser stroke"))
        return strokes

    def excitation(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        """Identification motion: joints 2, 3 and 5 swing A sin^2(pi k t / T) with k = 1, 2, 3
        (rest to rest, distinct frequencies so the samples span the payload's effect), lifting
        the workpiece away from the desk."""
        T = duration or float(self.excite["duration"])
        t = tr.sample_times(T, self.rate)
        traj = self.hold(q, T)
        for joint, amplitude, k in self.excite["joints"]:
            w = np.pi * k / T
            traj.q[:, joint - 1] += amplitude * np.sin(w * t) ** 2
            traj.qd[:, joint - 1] = amplitude * w * np.sin(2 * w * t)
            traj.qdd[:, joint - 1] = 2 * amplitude * w * w * np.cos(2 * w * t)
        return self.check(traj, "payload excitation")

    def home(self, q: np.ndarray, duration: float | None = None) -> tr.JointTrajectory:
        return self.joint(q, np.zeros_like(q), duration, "home")

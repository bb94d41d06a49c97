"""Time-optimal time parameterization of joint paths (TOPP-RA: Pham and Pham, 2018, with the
`toppra` package), no ROS.

A geometric joint path is kept as it is and only the timing along it is chosen: as fast as
the joint speeds (`tasks.speed_margin` of the limits), the joint accelerations
(`robot.acceleration_limits_deg_s2`) and the joint torques (the inverse dynamics `Robot.rne`
with the load, within `tasks.time_optimal.torque_margin` of `robot.effort_limit`) allow,
from rest to rest. A speed override scales the speed and acceleration limits, not the
torques (the drives' limit does not change with it).

TOPP-RA holds the constraints at its grid's stations; the trajectory is then sampled at the
control rate, its duration rounded up to whole samples, and every sample is checked against
every limit: where one is passed (between stations) the whole timing is slowed uniformly
by just enough and sampled again. Slowing a path's timing by k divides the speeds by k and
the accelerations and the dynamic part of the torques by k^2: the torques move towards the
gravity torques, which must be within the limits for the path to be held at rest at all.
"""

from __future__ import annotations

import math

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from .load import Load
from .model import Robot
from .trajectory import JointTrajectory

__all__ = ["Toppra"]

RETRIES = 8  # uniform slow-downs tried before a timing is given up (the cell's moves need none)
UNHOLDABLE = ("the path cannot be held at rest with this load: its gravity torques pass the torque margin "
              "of the effort limits")


class Toppra:
    """The cell's time-optimal parameterization: `joint` for straight joint-space moves
    between waypoints (the geometry of jtraj), `path` for a densely sampled joint path (the
    q of a Cartesian segment, as Planner.cartesian follows it). Both return a
    JointTrajectory sampled at the control rate, at rest at both ends, whose last sample is
    exactly the path's end."""

    def __init__(self, robot: Robot):
        p = robot.params
        cfg = p.tasks.time_optimal
        self.rate = p.tasks.rate
        self.q_min, self.q_max = p.robot.q_min, p.robot.q_max
        self.v_max = p.tasks.speed_margin * p.robot.v_max
        self.a_max = p.robot.a_max
        self.tau_max = cfg.torque_margin * p.robot.tau_max
        self.speed_scale = cfg.speed_scale
        self.grid_points = cfg.grid_points
        # a model of its own: the load of a call is attached here, not to the caller's robot
        self.robot = Robot(p)
        self.n = self.robot.n

    # -- paths ---------------------------------------------------------------------
    def joint(self, waypoints, load: Load | None = None, speed_scale: float | None = None) -> JointTrajectory:
        """Straight lines in joint space from each waypoint (rows) to the next, at rest at
        each: a corner of the path can only be turned at rest."""
        q = self._checked(waypoints)
        out = None
        for q0, q1 in zip(q[:-1], q[1:], strict=True):
            s = np.array([0.0, float(np.linalg.norm(q1 - q0))])
            segment = self._timed(s, np.array([q0, q1]), load, speed_scale)
            out = segment if out is None else out.then(segment)
        return out

    def path(self, q, load: Load | None = None, speed_scale: float | None = None) -> JointTrajectory:
        """Along a densely sampled smooth joint path (rows), kept as sampled: a cubic spline
        through the samples nearest `grid_points` equal steps of joint-space arc length (a
        ctraj's samples crowd at its ends, where its time law is slow, not its geometry).
        One leg: a path with a corner (two ctraj legs) is timed leg by leg, at rest at the
        corner, as `joint` turns its waypoints."""
        q = self._checked(q)
        arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        picks = np.searchsorted(arc, np.linspace(0.0, arc[-1], self.grid_points + 1))
        picks = np.unique(np.append(picks, len(q) - 1))
        s, keep = np.unique(arc[picks], return_index=True)  # a repeated sample adds nothing
        return self._timed(s, q[picks[keep]], load, speed_scale)

    # -- the parameterization ------------------------------------------------------------
    def _checked(self, q) -> np.ndarray:
        q = np.array(q, dtype=float)
        if q.ndim != 2 or q.shape[1] != self.n or len(q) < 2:
            raise ValueError(f"a joint path needs at least two rows of {self.n} joint values, got shape {q.shape}")
        if not np.isfinite(q).all():
            raise ValueError("the joint path is not finite (NaN or inf)")
        outside = (q < self.q_min - 1e-9) | (q > self.q_max + 1e-9)
        if outside.any():
            k, j = np.argwhere(outside)[0]
            raise ValueError(f"the joint path leaves joint {j + 1}'s limits at its row {k} "
                             f"({math.degrees(q[k, j]):.2f} deg)")
        return q

    def _timed(self, s: np.ndarray, q: np.ndarray, load: Load | None, speed_scale: float | None) -> JointTrajectory:
        """The time-optimal rest-to-rest trajectory along the spline q(s) through the knots."""
        scale = self.speed_scale if speed_scale is None else float(speed_scale)
        if not 0.0 < scale <= 1.0:
            raise ValueError(f"speed_scale must be in (0, 1], got {speed_scale}")
        if s[-1] == 0.0:  # nowhere to go: at the goal already
            return JointTrajectory(np.zeros(1), q[-1:].copy(), np.zeros((1, self.n)), np.zeros((1, self.n)))
        if load is None:
            self.robot.detach_payload()
        else:
            self.robot.attach_load(load.checked())
        v_max, a_max = scale * self.v_max, scale * self.a_max
        path = toppra.SplineInterpolator(s, q)
        zero = np.zeros(self.n)
        # the torque constraint evaluates tau(q, q', q'') and its parts at each station
        torque = toppra.constraint.JointTorqueConstraint(
            self.robot.rne, np.column_stack([-self.tau_max, self.tau_max]), zero,
            discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)
        constraints = [toppra.constraint.JointVelocityConstraint(v_max),
                       toppra.constraint.JointAccelerationConstraint(a_max), torque]
        grid = np.linspace(0.0, s[-1], self.grid_points + 1)
        solver = toppra.algorithm.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")
        timing = solver.compute_trajectory(0.0, 0.0)
        if timing is None:
            g = np.array([self.robot.gravload(qk) for qk in path(grid)])
            if (np.abs(g) > self.tau_max).any():
                raise ValueError(UNHOLDABLE)
            raise ValueError(f"no timing of the path within the limits ({solver.problem_data.return_code})")
        samples = math.ceil(timing.duration * self.rate - 1e-9)
        for _ in range(RETRIES):
            traj = self._sampled(timing, samples)
            k = self._excess(traj, v_max, a_max)
            if k <= 1.0:
                traj.q[[0, -1]] = q[[0, -1]]  # the ends themselves, not the spline's rounding of them
                return traj
            samples = max(math.ceil(samples * k), samples + 1)
        raise ValueError(f"the timing still passes a limit after {RETRIES} slow-downs")

    def _sampled(self, timing, samples: int) -> JointTrajectory:
        """The timing slowed uniformly to last `samples` control periods, sampled."""
        t = np.arange(samples + 1) / self.rate
        k = t[-1] / timing.duration
        u = np.minimum(t / k, timing.duration)
        qd, qdd = timing(u, 1) / k, timing(u, 2) / k**2
        qd[[0, -1]] = 0.0
        qdd[-1] = 0.0  # at rest from the last sample on (as trajectory.stop)
        return JointTrajectory(t, timing(u), qd, qdd)

    def _excess(self, traj: JointTrajectory, v_max: np.ndarray, a_max: np.ndarray) -> float:
        """The least uniform slow-down that brings every sample within the limits (1: none)."""
        k2 = max(float(np.max(np.abs(traj.qd) / v_max)) ** 2, float(np.max(np.abs(traj.qdd) / a_max)))
        tau = np.array([self.robot.rne(*x) for x in zip(traj.q, traj.qd, traj.qdd, strict=True)])
        g = np.array([self.robot.gravload(qk) for qk in traj.q])
        if (np.abs(g) >= self.tau_max).any():
            raise ValueError(UNHOLDABLE)
        dynamic = tau - g
        # |g + dynamic / k^2| <= tau_max  <=>  k^2 >= |dynamic| / (tau_max - sign(dynamic) g)
        k2 = max(k2, float(np.max(np.abs(dynamic) / (self.tau_max - np.sign(dynamic) * g))))
        return math.sqrt(k2)

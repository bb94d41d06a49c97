"""Trajectories with the Robotics Toolbox's names: jtraj (quintic joint space) and ctraj
(SE(3) straight line: position linear, rotation by slerp about a fixed axis), sampled at
the control rate with velocities and accelerations."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from .kinematics import angle_axis


@dataclass
class JointTrajectory:
    """Joint references sampled at t (N,), each (N, 6)."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray

    def __len__(self) -> int:
        return len(self.t)

    def then(self, other: JointTrajectory) -> JointTrajectory:
        """Concatenate; `other` starts where this one ends (its first sample is dropped)."""
        t = np.concatenate([self.t, other.t[1:] - other.t[0] + self.t[-1]])
        return JointTrajectory(
            t,
            np.vstack([self.q, other.q[1:]]),
            np.vstack([self.qd, other.qd[1:]]),
            np.vstack([self.qdd, other.qdd[1:]]),
        )


@dataclass
class CartesianPath:
    """Tool poses (N, 4, 4), world-frame velocity (N, 6: [v; omega]) and acceleration."""

    t: np.ndarray
    T: np.ndarray
    twist: np.ndarray
    accel: np.ndarray


def sample_times(duration: float, rate: float) -> np.ndarray:
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a positive number of seconds, got {duration}")
    n = int(round(duration * rate))
    return np.arange(n + 1) / rate


def stop(q: np.ndarray, qd: np.ndarray, stop_time: float, hold_time: float, rate: float) -> JointTrajectory:
    """From (q, qd) every joint decelerates uniformly to rest within stop_time (rounded up
    to whole samples), then holds for hold_time."""
    t = sample_times(stop_time + hold_time, rate)
    T = math.ceil(stop_time * rate - 1e-9) / rate
    s = np.minimum(t, T)[:, None]
    braking = (t < T)[:, None]
    return JointTrajectory(t, q + qd * (s - s * s / (2 * T)), qd * (1 - s / T), np.where(braking, -qd / T, 0.0))


def quintic(duration: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """s(t) from 0 to 1 with zero velocity and acceleration at both ends."""
    tau = np.clip(t / duration, 0.0, 1.0)
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / duration
    sdd = (60 * tau - 180 * tau**2 + 120 * tau**3) / duration**2
    return s, sd, sdd


def trapezoidal(duration: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The Toolbox's trapezoidal (LSPB) law from 0 to 1: cruise speed 1.5/T, blends of T/3."""
    V = 1.5 / duration
    tb = duration - 1.0 / V
    a = V / tb
    t = np.clip(t, 0.0, duration)
    cruise_or_end = np.where(t <= duration - tb, V * t - 0.5 * V * tb, 1.0 - 0.5 * a * (duration - t) ** 2)
    s = np.where(t <= tb, 0.5 * a * t**2, cruise_or_end)
    sd = np.where(t <= tb, a * t, np.where(t <= duration - tb, V, a * (duration - t)))
    sdd = np.where(t < tb, a, np.where(t < duration - tb, 0.0, -a))
    sdd = np.where(t >= duration, 0.0, sdd)
    return s, sd, sdd


TIME_LAWS = {"quintic": quintic, "trapezoidal": trapezoidal}


def jtraj(q0: np.ndarray, q1: np.ndarray, duration: float, rate: float) -> JointTrajectory:
    """Quintic joint-space trajectory from q0 to q1 (rest to rest)."""
    t = sample_times(duration, rate)
    s, sd, sdd = quintic(duration, t)
    dq = np.asarray(q1, float) - np.asarray(q0, float)
    return JointTrajectory(t, q0 + np.outer(s, dq), np.outer(sd, dq), np.outer(sdd, dq))


def ctraj(T0: np.ndarray, T1: np.ndarray, duration: float, rate: float, law: str = "trapezoidal") -> CartesianPath:
    """Straight-line SE(3) path: p = p0 + s (p1 - p0), R = R0 exp(s log(R0^T R1))."""
    t = sample_times(duration, rate)
    s, sd, sdd = TIME_LAWS[law](duration, t)
    p0, p1 = T0[:3, 3], T1[:3, 3]
    R0 = T0[:3, :3]
    angle, axis_local = angle_axis(R0.T @ T1[:3, :3])
    axis_world = R0 @ axis_local
    T = np.empty((len(t), 4, 4))
    T[:] = np.eye(4)
    T[:, :3, 3] = p0 + np.outer(s, p1 - p0)
    for k, sk in enumerate(s):
        T[k, :3, :3] = R0 @ pin.exp3(axis_local * angle * sk)
    T[-1] = T1  # exact endpoint
    T[0] = T0
    twist = np.hstack([np.outer(sd, p1 - p0), np.outer(sd, axis_world * angle)])
    accel = np.hstack([np.outer(sdd, p1 - p0), np.outer(sdd, axis_world * angle)])
    return CartesianPath(t, T, twist, accel)


def cartesian_to_joint(robot, path: CartesianPath, q_start: np.ndarray) -> JointTrajectory:
    """Follow a Cartesian path in joint space: IK nearest the previous sample, then
    qd = J^+ V and qdd = J^+ (A - Jdot qd) (least squares at the wrist singularity)."""
    model, data, frame = robot.model, robot.data, robot.tool_id
    q = robot.kin.ikine_path(path.T, q_start)
    J = np.array([pin.computeFrameJacobian(model, data, qk, frame, pin.LOCAL_WORLD_ALIGNED) for qk in q])
    J_pinv = np.linalg.pinv(J, rcond=1e-10)  # lstsq's cutoff, for every sample at once
    qd = (J_pinv @ path.twist[:, :, None])[:, :, 0]
    zeros = np.zeros(robot.n)
    drift = np.empty_like(path.accel)
    for k in range(len(q)):
        pin.forwardKinematics(model, data, q[k], qd[k], zeros)
        drift[k] = pin.getFrameClassicalAcceleration(model, data, frame, pin.LOCAL_WORLD_ALIGNED).vector
    qdd = (J_pinv @ (path.accel - drift)[:, :, None])[:, :, 0]
    return JointTrajectory(path.t.copy(), q, qd, qdd)

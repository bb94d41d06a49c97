"""Joint control laws and the controller core (no ROS).

Laws (DESIGN.md §5), chosen per trajectory segment:
- angle:  position command q_d (the report's joint angle control),
- rate:   velocity command v = -k (q - q_d) [+ qd_d if feed-forward is on],
- torque: computed torque tau = M(q)(qdd_d - K_d (qd - qd_d) - K_p (q - q_d)) + C qd + g on the
          first `torque_joints` joints, the rest position-driven; evaluated as one RNEA call
          with the wrist's reference acceleration, so the coupling of the driven joints is in.
Feedback is the quantized angle only; velocity comes from `state_estimation`.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pinocchio as pin
from irb1200_description.model import Robot

from .plant import EFFORT, POSITION, VELOCITY, Command
from .state_estimation import make_estimator

LAWS = ("angle", "rate", "torque")


@dataclass(frozen=True)
class Gains:
    law: str = "angle"
    rate_gain: float = 60.0  # 1/s
    rate_feedforward: bool = False
    kp: float = 2500.0  # 1/s^2
    kd: float = 100.0  # 1/s (kd^2 = 4 kp: critically damped)
    torque_joints: int = 3

    def validated(self) -> Gains:
        if self.law not in LAWS:
            raise ValueError(f"unknown controller {self.law!r} (one of {', '.join(LAWS)})")
        for name in ("rate_gain", "kp", "kd"):
            value = getattr(self, name)
            if not (np.isfinite(value) and 0.0 < value < 1e6):
                raise ValueError(f"{name} must be a positive finite number below 1e6, got {value}")
        if self.torque_joints not in (3, 6):
            raise ValueError(f"torque_joints must be 3 or 6, got {self.torque_joints}")
        return self

    def with_(self, **changes) -> Gains:
        return replace(self, **changes).validated()


@dataclass
class Reference:
    """A joint trajectory segment: samples every dt from tick `start`."""

    start: int
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    gains: Gains

    @property
    def end(self) -> int:
        return self.start + len(self.q) - 1

    def covers(self, tick: int) -> bool:
        return self.start <= tick <= self.end


class JointController:
    """Answers each measured state (tick, quantized q) with a command for that tick."""

    def __init__(self, robot: Robot, dt: float, estimator: str = "observer", bandwidth: float = 150.0):
        self.robot = robot
        self.n = robot.n
        self.dt = dt
        self.estimator = make_estimator(estimator, self.n, dt, bandwidth)
        self.reference: Reference | None = None
        self.q_pred = np.zeros(self.n)  # prediction for the next tick, from the command sent
        self.v_pred = np.zeros(self.n)
        self.q_prior = np.zeros(self.n)  # that prediction for the current tick, before correction
        self.last_tick: int | None = None
        self.q_hat = np.zeros(self.n)
        self.v_hat = np.zeros(self.n)
        self._zero = np.zeros(self.n)

    def set_reference(self, ref: Reference) -> None:
        if ref.q.shape[1] != self.n or not (np.isfinite(ref.q).all() and np.isfinite(ref.qd).all()
                                            and np.isfinite(ref.qdd).all()):
            raise ValueError("reference must hold finite positions, velocities and accelerations for every joint")
        self.reference = ref

    def observe(self, tick: int, y: np.ndarray) -> None:
        """Feed the measurement of `tick` (once per tick)."""
        if self.last_tick is not None and tick == self.last_tick:
            return
        self.q_prior[:] = self.q_pred if self.last_tick is not None else y
        self.q_hat, self.v_hat = self.estimator.update(y, self.q_pred, self.v_pred)
        self.last_tick = tick

    def command(self, tick: int) -> Command | None:
        """The command for the observed tick, or None when no reference covers it (hold)."""
        ref = self.reference
        if ref is None or not ref.covers(tick):
            # predict rest: the plant pauses, nothing moves
            self.q_pred[:] = self.q_hat
            self.v_pred[:] = self.v_hat
            return None
        k = tick - ref.start
        q_d, qd_d, qdd_d = ref.q[k], ref.qd[k], ref.qdd[k]
        # a position command is reached at the end of the tick: send the next sample
        q_next = ref.q[min(k + 1, len(ref.q) - 1)]
        g = ref.gains
        q, v, dt = self.q_hat, self.v_hat, self.dt
        # a position-driven joint is where it was last sent (q_prior): its speed is exact
        if g.law == "angle":
            self.q_pred[:] = q_next
            self.v_pred[:] = (q_next - self.q_prior) / dt
            return Command(np.full(self.n, POSITION), q_next.copy())
        if g.law == "rate":
            v_cmd = -g.rate_gain * (q - q_d)
            if g.rate_feedforward:
                v_cmd += qd_d
            self.q_pred[:] = q + v_cmd * dt
            self.v_pred[:] = v_cmd
            return Command(np.full(self.n, VELOCITY), v_cmd)
        # computed torque on the first m joints, the others position-driven at q_d
        m = g.torque_joints
        a = qdd_d.copy()
        a[:m] = qdd_d[:m] - g.kd * (v[:m] - qd_d[:m]) - g.kp * (q[:m] - q_d[:m])
        q_eval = q.copy()
        v_eval = v.copy()
        if m < self.n:
            # the wrist follows its reference exactly: use it rather than the noisy estimate
            q_eval[m:] = q_d[m:]
            v_eval[m:] = qd_d[m:]
        tau = pin.rnea(self.robot.model, self.robot.data, q_eval, v_eval, a)
        interface = np.full(self.n, EFFORT)
        value = tau.copy()
        interface[m:] = POSITION
        value[m:] = q_next[m:]
        self.q_pred[:m] = q[:m] + v[:m] * dt + 0.5 * dt * dt * a[:m]
        self.v_pred[:m] = v[:m] + a[:m] * dt
        self.q_pred[m:] = q_next[m:]
        self.v_pred[m:] = (q_next[m:] - self.q_prior[m:]) / dt
        return Command(interface, value)

"""Joint velocity from quantized angles.

Encoders measure angle only. Two estimators, both per joint and allocation-free per tick:
- `LowPassDifferentiator`: the report's eq. 27 first-order low-pass
  x_f,n = tau/(tau+ts) x_f,n-1 + ts/(tau+ts) x_n, then a backward difference. Simple, but
  lags by about tau.
- `VelocityObserver` (default for control): a Luenberger observer. The controller predicts
  the next state from what it commanded (the double integrator q'' = a for effort joints,
  the commanded motion for position/velocity joints) and the quantized angle corrects the
  prediction. Knowing the input removes the lag; the correction gains set how much
  quantization noise gets through (error poles at -omega, critically damped).
"""

from __future__ import annotations

import numpy as np


class _JointEstimate:
    """Angle and speed estimates per joint; the first sample starts them at rest."""

    def __init__(self, n: int, dt: float):
        self.dt = dt
        self.q = np.zeros(n)
        self.v = np.zeros(n)
        self.started = False

    def reset(self, q: np.ndarray) -> None:
        self.q[:] = q
        self.v[:] = 0.0
        self.started = True


class LowPassDifferentiator(_JointEstimate):
    def __init__(self, n: int, dt: float, tau: float):
        super().__init__(n, dt)
        self.alpha = tau / (tau + dt)

    def update(self, y: np.ndarray, q_pred=None, v_pred=None) -> tuple[np.ndarray, np.ndarray]:
        if not self.started:
            self.reset(y)
            return self.q, self.v
        q_prev = self.q.copy()
        self.q *= self.alpha
        self.q += (1.0 - self.alpha) * y
        self.v[:] = (self.q - q_prev) / self.dt
        return self.q, self.v


class VelocityObserver(_JointEstimate):
    def __init__(self, n: int, dt: float, omega: float):
        super().__init__(n, dt)
        self.l1 = 2.0 * omega * dt
        self.l2 = omega * omega * dt

    def update(self, y: np.ndarray, q_pred: np.ndarray, v_pred: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Take the predicted state for this tick and correct it with the measured angle."""
        if not self.started:
            self.reset(y)
            return self.q, self.v
        self.q[:] = q_pred
        self.v[:] = v_pred
        r = y - self.q
        self.q += self.l1 * r
        self.v += self.l2 * r
        return self.q, self.v


ESTIMATORS = ("observer", "lowpass")


def make_estimator(kind: str, n: int, dt: float, bandwidth: float):
    """`bandwidth` (rad/s): the observer's omega, or 1/tau of the low-pass."""
    if kind == "observer":
        return VelocityObserver(n, dt, bandwidth)
    if kind == "lowpass":
        return LowPassDifferentiator(n, dt, 1.0 / bandwidth)
    raise ValueError(f"unknown velocity estimator {kind!r} (one of {', '.join(ESTIMATORS)})")

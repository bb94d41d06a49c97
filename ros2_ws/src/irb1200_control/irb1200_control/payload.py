"""Payload identification from quantized joint angles and the applied torques (no ROS).

With the robot's own parameters known, the payload enters the dynamics linearly:
    tau - tau_robot(q, qd, qdd) = Y(q, qd, qdd) theta        (report eq. 21-23)
Stacking the rows of the torque-driven joints over n samples and solving by least squares
gives theta: the mass alone with the grip's known COM and shape (`model="mass"`), or the
mass and its first moment m*c (`model="mass_com"`, COM free). qd and qdd come from the
quantized angles by a batch smoother: Savitzky-Golay (a local polynomial fit, zero phase)
or the report's causal low-pass + differencing. The torques pass through the same filter:
the applied torque carries the controller's high-frequency noise, which the real motion
follows but the smoothed derivatives do not, so filtering only one side would leave it
in the residual (and the low-pass's lag, in the torques too, then matches).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from irb1200_description.model import Robot

SMOOTHERS = ("savgol", "lowpass")
MODELS = ("mass", "mass_com")


class EstimationError(ValueError):
    """Not enough (or not usable) data for an estimate."""


def savgol_derivatives(y: np.ndarray, dt: float, window: int, order: int = 3):
    """Position, velocity and acceleration from a local polynomial fit over `window` samples
    around each sample (shifted at the ends to stay inside the batch). y: (N, n)."""
    N = len(y)
    window = min(window, N)
    if window < order + 2:
        raise EstimationError(f"need at least {order + 2} samples for an order-{order} fit, got {N}")
    half = window // 2
    starts = np.clip(np.arange(N) - half, 0, N - window)
    offsets = np.arange(N) - starts  # where the sample sits inside its window
    out = np.empty((3,) + y.shape)
    cache: dict[int, np.ndarray] = {}
    for i in range(N):
        off = int(offsets[i])
        if off not in cache:
            t = (np.arange(window) - off) * dt
            V = np.vander(t, order + 1, increasing=True)
            cache[off] = np.linalg.pinv(V)[:3] * np.array([[1.0], [1.0], [2.0]])
        s = starts[i]
        out[:, i] = cache[off] @ y[s : s + window]
    return out[0], out[1], out[2]


def lowpass_derivatives(y: np.ndarray, dt: float, tau: float):
    """The report's eq. 27 low-pass, then backward differences (causal: lags by ~tau)."""
    alpha = tau / (tau + dt)
    f = np.empty_like(y)
    f[0] = y[0]
    for k in range(1, len(y)):
        f[k] = alpha * f[k - 1] + (1.0 - alpha) * y[k]
    v = np.vstack([np.zeros((1, y.shape[1])), np.diff(f, axis=0) / dt])
    a = np.vstack([np.zeros((1, y.shape[1])), np.diff(v, axis=0) / dt])
    return f, v, a


@dataclass
class Estimate:
    mass: float
    mass_std: float  # standard error of the mass, kg
    com_in_tool: np.ndarray  # the COM used (model "mass") or found (model "mass_com")
    samples: int
    rows: int
    residual_rms: float  # N m


class PayloadEstimator:
    """Least squares over a batch of (quantized q, applied tau) samples at a fixed rate."""

    def __init__(self, robot: Robot, dt: float, model: str = "mass", smoother: str = "savgol",
                 window: int = 201, lowpass_tau: float = 0.01, unit_payload: np.ndarray | None = None):
        if model not in MODELS:
            raise ValueError(f"unknown payload model {model!r} (one of {', '.join(MODELS)})")
        if smoother not in SMOOTHERS:
            raise ValueError(f"unknown smoother {smoother!r} (one of {', '.join(SMOOTHERS)})")
        if robot.payload_mass != 0.0:
            raise ValueError("the estimator's robot model must carry no payload")
        self.robot = robot
        self.dt = dt
        self.model = model
        self.smoother = smoother
        self.window = window
        self.lowpass_tau = lowpass_tau
        # dynamic parameters of 1 kg of the payload (regressor order): shape and COM known
        self.unit = robot.payload_parameters(1.0) if unit_payload is None else np.asarray(unit_payload, float)
        self.com_in_tool = robot.params.payload.com_in_tool

    def derivatives(self, x: np.ndarray):
        """The smoother's (value, rate, acceleration) of a batch."""
        if self.smoother == "savgol":
            return savgol_derivatives(x, self.dt, self.window)
        return lowpass_derivatives(x, self.dt, self.lowpass_tau)

    def estimate(self, q: np.ndarray, tau: np.ndarray, driven: np.ndarray, samples: int | None = None) -> Estimate:
        """q, tau: (N, 6) at consecutive ticks; driven: (6,) bool, the joints whose torque was
        commanded (their rows enter the regression). `samples` picks that many evenly spaced
        ticks from the batch (after smoothing, which uses them all)."""
        q = np.asarray(q, float)
        tau = np.asarray(tau, float)
        driven = np.asarray(driven, bool)
        if q.shape != tau.shape or q.ndim != 2 or not driven.any():
            raise EstimationError("need matching (N, 6) angle and torque batches and at least one driven joint")
        if not (np.isfinite(q).all() and np.isfinite(tau[:, driven]).all()):
            raise EstimationError("batch holds non-finite values")
        if len(q) < 5:
            raise EstimationError(f"need at least 5 samples, got {len(q)}")
        qs, qd, qdd = self.derivatives(q)
        tau = self.derivatives(tau)[0]
        N = len(q)
        # drop the ends, where a causal filter has not settled or a fit runs out of data
        settle = self.window // 2 if self.smoother == "savgol" else int(5 * self.lowpass_tau / self.dt)
        margin = min(N // 10, settle)
        idx = np.arange(margin, N - margin)
        if samples is not None:
            if samples < 2:
                raise EstimationError("need at least 2 samples")
            idx = idx[np.linspace(0, len(idx) - 1, min(samples, len(idx))).round().astype(int)]
        model, data = self.robot.model, self.robot.data
        cols = 1 if self.model == "mass" else 4
        A = np.empty((len(idx), int(driven.sum()), cols))
        b = np.empty((len(idx), int(driven.sum())))
        for row, k in enumerate(idx):
            tau_robot = pin.rnea(model, data, qs[k], qd[k], qdd[k])
            Y = pin.computeJointTorqueRegressor(model, data, qs[k], qd[k], qdd[k])[:, -10:]
            if self.model == "mass":
                A[row] = (Y @ self.unit)[driven, None]
            else:
                # m and m c free; the second moments scale with m as the nominal grip's would
                A[row, :, 0] = Y[driven, 0] + Y[driven, 4:] @ self.unit[4:]
                A[row, :, 1:] = Y[driven, 1:4]
            b[row] = tau[k, driven] - tau_robot[driven]
        A = A.reshape(-1, cols)
        b = b.reshape(-1)
        # per-kg payload torques (N m/kg) that vanish, or columns that are alike: nothing to identify
        column_rms = np.linalg.norm(A, axis=0) / np.sqrt(max(len(b), 1))
        if len(b) < cols + 2 or column_rms.min() < 1e-6 or np.linalg.cond(A) > 1e8:
            raise EstimationError("the batch does not excite the payload (move the arm through different poses)")
        theta, *_ = np.linalg.lstsq(A, b, rcond=None)
        r = b - A @ theta
        dof = max(len(b) - cols, 1)
        cov = (r @ r / dof) * np.linalg.inv(A.T @ A)
        mass = float(theta[0])
        if self.model == "mass":
            com = self.com_in_tool.copy()
        else:
            # m c is in the link_6 frame; express the COM in the tool frame
            c_link6 = theta[1:4] / mass
            com = self.robot.tool_in_link6.actInv(c_link6)
        return Estimate(mass, float(np.sqrt(cov[0, 0])), com, len(idx), len(b), float(np.sqrt(np.mean(r**2))))


def report_experiment(
    resolution_deg: float = 0.1, samples: int = 300, smoother: str = "savgol", lumped: float = 21.0,
    compensated: float = 19.0, q0: np.ndarray | None = None,
) -> Estimate:
    """The report's section V: bodies 4-6 (19 kg) and the 2 kg workpiece lumped as one unknown
    point mass at the wrist centre, the wrist locked; joints 1-3 torque-driven with gravity
    compensation of the arm and of `compensated` kg, so the remaining imbalance moves the arm.
    `samples` ticks (1 kHz) of quantized angles and the applied torques give the estimate."""
    import dataclasses

    from irb1200_description import params as params_mod

    from .encoder import Quantizer
    from .plant import EFFORT, POSITION, Command, Plant

    p = params_mod.load()
    arm = dataclasses.replace(p.robot, mass=np.concatenate([p.robot.mass[:3], np.zeros(3)]))
    pa = dataclasses.replace(p, robot=arm)
    dt = 1.0 / float(p.tasks["rate"])
    wrist_in_tool = np.array([0.0, 0.0, -p.robot.d[5]])  # the wrist centre, seen from tool0
    point = np.zeros((3, 3))
    plant_robot = Robot(pa)
    plant_robot.attach_payload(lumped, wrist_in_tool, point)
    model_robot = Robot(pa)  # what the estimator knows: the arm without the lumped mass
    comp_robot = Robot(pa)
    comp_robot.attach_payload(compensated, wrist_in_tool, point)
    plant = Plant(plant_robot, dt)
    plant.reset(np.zeros(6) if q0 is None else q0)
    quantize = Quantizer(np.radians(resolution_deg))
    interface = np.array([EFFORT] * 3 + [POSITION] * 3)
    q_log, tau_log = [], []
    for k in range(samples):
        y = quantize(plant.q)
        tau = comp_robot.gravload(y)  # compensation computed from what the encoders say
        value = np.concatenate([tau[:3], plant.q[3:]])  # the wrist held where it is
        q_log.append(y)
        tau_log.append(value)
        if plant.step(Command(interface, value)).limited:
            raise EstimationError(f"the free motion ran into a joint limit after {k + 1} samples")
    unit = model_robot.payload_parameters(1.0, wrist_in_tool, point)
    # a short free motion: one polynomial over (up to 0.3 s of) the batch is the best smoother
    est = PayloadEstimator(model_robot, dt, smoother=smoother, window=min(samples, 300), unit_payload=unit)
    return est.estimate(np.array(q_log), np.array(tau_log), np.array([True] * 3 + [False] * 3), samples)

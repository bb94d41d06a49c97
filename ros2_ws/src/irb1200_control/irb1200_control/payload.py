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

import functools
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from irb1200_description.load import Load, pseudo_inertia, theta_of
from irb1200_description.model import Robot

SMOOTHERS = ("savgol", "lowpass")
MODELS = ("mass", "mass_com")


class EstimationError(ValueError):
    """Not enough (or not usable) data for an estimate."""


@functools.lru_cache(maxsize=8)
def savgol_coefficients(window: int, order: int, dt: float) -> np.ndarray:
    """(window, 3, window): for a sample at each offset inside its window, the rows that give
    its position, velocity and acceleration from the window's samples (computed once per
    window: a mission's identifications share them)."""
    V = np.array([np.vander((np.arange(window) - off) * dt, order + 1, increasing=True) for off in range(window)])
    coefficients = np.linalg.pinv(V)[:, :3] * np.array([[1.0], [1.0], [2.0]])  # one stacked SVD
    coefficients.flags.writeable = False
    return coefficients


def savgol_derivatives(y: np.ndarray, dt: float, window: int, order: int = 3, at: np.ndarray | None = None):
    """Position, velocity and acceleration from a local polynomial fit over `window` samples
    around each sample (shifted at the ends to stay inside the batch). y: (N, n); at: only
    these samples (indices), in this order."""
    N = len(y)
    window = min(window, N)
    if window < order + 2:
        raise EstimationError(f"need at least {order + 2} samples for an order-{order} fit, got {N}")
    half = window // 2
    samples = np.arange(N) if at is None else np.asarray(at)
    starts = np.clip(samples - half, 0, N - window)
    offsets = samples - starts  # where the sample sits inside its window
    coefficients = savgol_coefficients(window, order, float(dt))
    windows = np.moveaxis(np.lib.stride_tricks.sliding_window_view(y, window, axis=0), -1, 1)
    out = np.empty((3, len(samples)) + y.shape[1:])
    fitted = np.zeros(len(samples), dtype=bool)
    if at is None:  # the samples with a whole window around them: one stacked product
        inner = slice(half, N - window + half + 1)
        out[:, inner] = np.moveaxis(np.matmul(coefficients[half], windows), 1, 0)
        fitted[inner] = True
    for i in np.flatnonzero(~fitted):
        out[:, i] = coefficients[offsets[i]] @ windows[starts[i]]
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


def checked_batch(q, tau, driven) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, tau, driven) as arrays, or EstimationError: matching (N, 6) batches, at least one
    driven joint, finite angles and driven torques."""
    q = np.asarray(q, float)
    tau = np.asarray(tau, float)
    driven = np.asarray(driven, bool)
    if q.shape != tau.shape or q.ndim != 2 or not driven.any():
        raise EstimationError("need matching (N, 6) angle and torque batches and at least one driven joint")
    if not (np.isfinite(q).all() and np.isfinite(tau[:, driven]).all()):
        raise EstimationError("batch holds non-finite values")
    return q, tau, driven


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
        q, tau, driven = checked_batch(q, tau, driven)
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


@dataclass
class LoadEstimate:
    """The ten inertial parameters of the payload, identified."""

    load: Load  # mass, COM in tool0, inertia about the COM in tool0 axes
    theta: np.ndarray  # (10,) dynamic parameters about link_6's origin (Pinocchio's order)
    theta_std: np.ndarray  # their standard errors
    load_std: np.ndarray  # standard errors of LOAD_KEYS (first order through the change of frame)
    projected: bool  # the plain least squares was not a rigid body: the constrained solve's answer
    samples: int  # rows per joint in the regression
    residual_rms: np.ndarray  # (6,) N m per joint, of the smoothed rows


class LoadIdentifier:
    """All ten inertial parameters of the payload from quantized angles and applied torques.

    Derivatives: the batch's smooth part is the reference the controller tracked (known
    exactly, with its analytic rates); only the tracking error y - q_ref, a small signal, is
    smoothed (Savitzky-Golay, `window`) and differentiated. Smoothing the whole angle would
    bias the accelerations of a fast excitation, and through the arm's inertia (kg m^2 against
    the payload's g m^2) the payload's parameters with them.
    Rows: at every tick the regression tau - tau_robot(q, qd, qdd) = Y(q, qd, qdd) theta holds
    up to the noise of the estimated acceleration; both sides are then low-passed by the same
    linear filter (a Savitzky-Golay fit over `row_window`, "parallel filtering"), which leaves
    the equation intact and removes the noise's high frequencies (the applied torque carries
    the feedback's reaction to every encoder step, which the smoothed angles do not follow).
    Weighted least squares: each joint's rows are weighted by the inverse of their residual's
    RMS (two passes), since the arm's joints carry ~100x the wrist's noise.
    Physical consistency: if the solution's pseudo-inertia is not positive definite, the
    weighted least squares is solved again over J = L L^T (Gauss-Newton on L), from the
    nearest consistent J."""

    def __init__(self, robot: Robot, dt: float, window: int = 101, row_window: int = 401, decimate: int = 10):
        if robot.payload_mass != 0.0:
            raise ValueError("the estimator's robot model must carry no payload")
        self.robot = robot
        self.dt = dt
        self.window = window
        self.row_window = row_window
        self.decimate = decimate

    def identify(self, q: np.ndarray, tau: np.ndarray, driven: np.ndarray, reference=None) -> LoadEstimate:
        """q, tau: (N, 6) at consecutive ticks; driven: (6,) bool, the torque-driven joints;
        reference: (q, qd, qdd) the controller tracked over the same ticks (None: smooth q)."""
        q, tau, driven = checked_batch(q, tau, driven)
        N = len(q)
        if N < self.row_window + 10 * self.decimate:
            raise EstimationError(f"need at least {self.row_window + 10 * self.decimate} samples, got {N}")
        if reference is None:
            qs, qd, qdd = savgol_derivatives(q, self.dt, self.window)
        else:
            ref = [np.asarray(r, float) for r in reference]
            if any(r.shape != q.shape or not np.isfinite(r).all() for r in ref):
                raise EstimationError("the reference must hold finite (N, 6) positions, rates and accelerations")
            e, ed, edd = savgol_derivatives(q - ref[0], self.dt, self.window)
            qs, qd, qdd = ref[0] + e, ref[1] + ed, ref[2] + edd
        model, data = self.robot.model, self.robot.data
        A = np.empty((N, 6, 10))
        b = np.empty((N, 6))
        for k in range(N):
            A[k] = pin.computeJointTorqueRegressor(model, data, qs[k], qd[k], qdd[k])[:, -10:]
            b[k] = tau[k] - pin.rnea(model, data, qs[k], qd[k], qdd[k])
        keep = np.arange(self.row_window // 2, N - self.row_window // 2, self.decimate)
        A = savgol_derivatives(A.reshape(N, 60), self.dt, self.row_window, at=keep)[0].reshape(len(keep), 6, 10)
        b = savgol_derivatives(b, self.dt, self.row_window, at=keep)[0]
        A, b = A[:, driven], b[:, driven]
        stacked = A.reshape(-1, 10)
        if np.linalg.cond(stacked / np.maximum(np.linalg.norm(stacked, axis=0), 1e-300)) > 1e6:
            raise EstimationError("the batch does not excite all ten parameters (move every joint, two joint-6 turns)")
        weights = np.ones(A.shape[1])
        for _ in range(2):
            theta = np.linalg.lstsq((A * weights[None, :, None]).reshape(-1, 10),
                                    (b * weights).reshape(-1), rcond=None)[0]
            rms = np.sqrt(np.mean((b - A @ theta) ** 2, axis=0))
            weights = 1.0 / np.maximum(rms, 1e-9)
        Aw = (A * weights[None, :, None]).reshape(-1, 10)
        bw = (b * weights).reshape(-1)
        projected = np.linalg.eigvalsh(pseudo_inertia(theta))[0] <= 0.0
        if projected:
            theta = consistent_least_squares(Aw, bw, theta)
        r = bw - Aw @ theta
        # the filtered rows are correlated over ~row_window ticks: the plain formula would count
        # each kept row as independent; inflate by the residuals' own long-run variance (Bartlett)
        cov = (r @ r / max(len(bw) - 10, 1)) * np.linalg.inv(Aw.T @ Aw) * correlation_factor(
            r.reshape(len(keep), -1), self.row_window // self.decimate)
        rms = np.zeros(6)
        rms[driven] = np.sqrt(np.mean((b - A @ theta) ** 2, axis=0))
        load = self.load_of(theta)
        J = np.empty((10, 10))  # d(load data)/d(theta), by central differences
        for i in range(10):
            h = 1e-7 * max(abs(theta[i]), 1e-3)
            up, down = theta.copy(), theta.copy()
            up[i] += h
            down[i] -= h
            J[:, i] = (self._values(up) - self._values(down)) / (2 * h)
        load_std = np.sqrt(np.diag(J @ cov @ J.T))
        return LoadEstimate(load, theta, np.sqrt(np.diag(cov)), load_std, bool(projected), len(keep), rms)

    def load_of(self, theta: np.ndarray) -> Load:
        """Dynamic parameters about link_6's origin -> load data in tool0 (COM, inertia about it)."""
        in_tool = self.robot.tool_in_link6.actInv(pin.Inertia.FromDynamicParameters(np.asarray(theta, float)))
        return Load(float(in_tool.mass), in_tool.lever.copy(), in_tool.inertia.copy())

    def _values(self, theta: np.ndarray) -> np.ndarray:
        return self.load_of(theta).vector()


def correlation_factor(residuals: np.ndarray, lags: int) -> float:
    """1 + 2 sum_l (1 - l/(lags+1)) rho(l): how much a correlated residual series (n, joints)
    inflates the variance of a mean, against independent rows (Newey-West's Bartlett weights)."""
    r = residuals - residuals.mean(axis=0)
    var = np.sum(r * r)
    if var <= 0.0:
        return 1.0
    factor = 1.0
    for lag in range(1, min(lags, len(r) - 1) + 1):
        factor += 2.0 * (1.0 - lag / (lags + 1)) * np.sum(r[lag:] * r[:-lag]) / var
    return max(factor, 1.0)


def consistent_least_squares(A: np.ndarray, b: np.ndarray, theta0: np.ndarray, iterations: int = 50) -> np.ndarray:
    """min |A theta - b| over physically consistent theta: theta = theta_of(L L^T), L lower
    triangular with a positive (exponential) diagonal; Gauss-Newton with Levenberg damping,
    from the eigenvalue-clipped pseudo-inertia of theta0."""
    J0 = pseudo_inertia(theta0)
    w, V = np.linalg.eigh(J0)
    floor = 1e-6 * max(w.max(), 1e-9)
    L = np.linalg.cholesky((V * np.maximum(w, floor)) @ V.T)
    rows, cols = np.tril_indices(4)
    diagonal = rows == cols

    def theta_from(x):
        M = np.zeros((4, 4))
        M[rows, cols] = np.where(diagonal, np.exp(x), x)
        return theta_of(M @ M.T)

    x = L[rows, cols].copy()
    x[diagonal] = np.log(x[diagonal])
    cost = np.sum((A @ theta_from(x) - b) ** 2)
    damping = 1e-3
    for _ in range(iterations):
        th = theta_from(x)
        Jt = np.empty((10, len(x)))  # d theta / d x
        for i in range(len(x)):
            dx = np.zeros_like(x)
            dx[i] = 1e-7
            Jt[:, i] = (theta_from(x + dx) - th) / 1e-7
        G = A @ Jt
        r = b - A @ th
        H = G.T @ G
        step = np.linalg.solve(H + damping * np.diag(np.diag(H) + 1e-12), G.T @ r)
        trial = np.sum((A @ theta_from(x + step) - b) ** 2)
        if trial < cost:
            x, cost, damping = x + step, trial, damping / 3
            if np.linalg.norm(step) < 1e-10:
                break
        else:
            damping *= 10
    return theta_from(x)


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
    dt = 1.0 / p.tasks.rate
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

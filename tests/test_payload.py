"""Unit tests of the payload estimation core (irb1200_control.payload), no ROS: the batch
smoothers, the least squares on a simulated closed loop (plant + 0.1 deg encoders + computed
torque, the excitation motion at the pick pose), the report's experiment, and bad input."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pytest
from conftest import DT, STEP
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains, JointController, Reference
from irb1200_control.loop import run_closed_loop
from irb1200_control.payload import (
    EstimationError,
    PayloadEstimator,
    lowpass_derivatives,
    report_experiment,
    savgol_derivatives,
)
from irb1200_control.plant import Gripper, Plant
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner

MASSES = (0.5, 2.0, 5.0)


@dataclass
class Batch:
    """What the estimator node logs: quantized angles, commanded values, torque-driven joints."""

    q: np.ndarray  # (N, 6) rad, as the encoders report them
    tau: np.ndarray  # (N, 6) commanded values: N m on the driven joints, rad on the others
    driven: np.ndarray  # (6,) bool


@pytest.fixture(scope="module")
def pick_q(robot):
    return robot.ikine(robot.params.pose("pick_pose"))


def closed_loop_batch(mass: float, q0: np.ndarray) -> Batch:
    """Grip `mass` kg at the pick pose, then run the excitation under computed torque (joints
    1-3, wrist position-driven) on 0.1 deg encoders; the plant alone knows the payload."""
    plant = Plant(Robot(), DT)
    plant.reset(q0)
    gripper = Gripper(plant.robot, mass)
    gripper.command(True, plant.robot.kin.fkine(plant.q))
    assert gripper.holding, "the tool must be on the workpiece at the pick pose"
    controller = JointController(Robot(), DT)
    motion = Planner(Robot()).excitation(q0)
    controller.set_reference(Reference(0, motion.q, motion.qd, motion.qdd, Gains(law="torque")))
    q_log, tau_log = [], []

    def log(plant, y, cmd):
        q_log.append(y)
        tau_log.append(cmd.value.copy())

    run_closed_loop(plant, Quantizer(STEP), controller, log)
    return Batch(np.array(q_log), np.array(tau_log), driven_joints(controller))


def driven_joints(controller: JointController) -> np.ndarray:
    # the torque law drives the first `torque_joints` joints, the wrist follows positions
    driven = np.zeros(controller.n, bool)
    driven[: controller.reference.gains.torque_joints] = True
    return driven


@pytest.fixture(scope="module")
def batches(pick_q) -> dict[float, Batch]:
    # one simulated excitation per mass (~0.7 s each), shared by every test below
    return {mass: closed_loop_batch(mass, pick_q) for mass in MASSES}


# -- smoothers -------------------------------------------------------------------------------


def cubic_batch(t: np.ndarray):
    """Two cubics (value, rate, acceleration), the second with its coefficients reversed."""
    coeffs = [np.array([0.3, -1.2, 2.5, -0.7]), np.array([-0.7, 2.5, -1.2, 0.3])]
    cols = [[np.polyval(np.polyder(c, d), t) for c in coeffs] for d in range(3)]
    return [np.column_stack(c) for c in cols]


@pytest.mark.parametrize("ticks, window", [(3001, 201), (400, 1000)])  # window > N: one fit over the batch
def test_savgol_is_exact_on_a_cubic_including_the_batch_ends(ticks, window):
    t = np.arange(ticks) * DT
    y, yd, ydd = cubic_batch(t)
    value, rate, accel = savgol_derivatives(y, DT, window)
    # a cubic fit reproduces a cubic wherever the window sits: only round-off remains
    np.testing.assert_allclose(value, y, rtol=0, atol=1e-11)
    np.testing.assert_allclose(rate, yd, rtol=0, atol=1e-10)
    np.testing.assert_allclose(accel, ydd, rtol=0, atol=1e-9)


def test_savgol_error_on_a_sine_is_the_cubic_fit_bias():
    """A centred cubic least-squares fit over +-h of sin(w t) keeps the t^4, t^5 Taylor terms'
    projections: relative errors x^4/280 (value), x^4/504 (rate), x^2/14 (acceleration) with
    x = w h. At 1 Hz (the excitation's joint 5) the default 201-sample window takes 2.8% off
    the acceleration. Off-centre windows at the ends: |error| <= (3/7 x^2 + x^3/9) w^2 (the
    P4 and P5 Legendre components' curvature at the window's edge)."""
    window = 201
    h = (window // 2) * DT
    omega = 2 * math.pi * 1.0
    x = omega * h
    t = np.arange(3001) * DT
    value, rate, accel = (d[:, 0] for d in savgol_derivatives(np.sin(omega * t)[:, None], DT, window))
    value_err = value - np.sin(omega * t)
    rate_err = (rate - omega * np.cos(omega * t)) / omega
    accel_err = (accel + omega**2 * np.sin(omega * t)) / omega**2
    inner = slice(window // 2, -(window // 2))
    assert np.abs(value_err[inner]).max() == pytest.approx(x**4 / 280, rel=0.05)
    assert np.abs(rate_err[inner]).max() == pytest.approx(x**4 / 504, rel=0.05)
    assert np.abs(accel_err[inner]).max() == pytest.approx(x**2 / 14, rel=0.05)
    ends = np.r_[accel_err[: window // 2], accel_err[-(window // 2) :]]
    assert np.isfinite(ends).all() and np.abs(ends).max() <= 3 / 7 * x**2 + x**3 / 9


def test_savgol_needs_order_plus_two_samples():
    with pytest.raises(EstimationError, match="need at least 5 samples for an order-3 fit, got 4"):
        savgol_derivatives(np.zeros((4, 6)), DT, 201, order=3)
    value, _, _ = savgol_derivatives(np.ones((5, 6)), DT, 201, order=3)
    np.testing.assert_allclose(value, 1.0)


def test_lowpass_on_a_ramp_lags_by_tau_and_differences_to_the_slope():
    tau, slope = 0.01, 0.7
    t = np.arange(2000) * DT
    value, rate, accel = lowpass_derivatives((slope * t)[:, None], DT, tau)
    settled = slice(1000, None)  # 100 tau: the start transient is gone
    # the discrete first-order filter lags a ramp by exactly alpha/(1-alpha) dt = tau
    np.testing.assert_allclose(value[settled, 0], slope * (t[settled] - tau), atol=1e-9)
    np.testing.assert_allclose(rate[settled, 0], slope, atol=1e-9)
    np.testing.assert_allclose(accel[settled, 0], 0.0, atol=1e-6)


# -- mass in the closed loop -----------------------------------------------------------------


@pytest.mark.parametrize("mass", MASSES)
def test_mass_from_the_excitation_within_one_percent(robot, batches, mass):
    batch = batches[mass]
    est = PayloadEstimator(robot, DT).estimate(batch.q, batch.tau, batch.driven)
    print(f"\n{mass} kg -> {est.mass:.4f} kg ({100 * (est.mass / mass - 1):+.3f}%), "
          f"std {est.mass_std:.4f} kg, {est.samples} samples, residual {est.residual_rms:.3f} N m")
    assert est.mass == pytest.approx(mass, rel=0.01)
    assert 0.0 < est.mass_std < 0.01 * mass
    # at 0.1 deg the encoder noise, which the standard error measures, dominates the error
    assert abs(est.mass - mass) < 4 * est.mass_std
    assert est.rows == 3 * est.samples  # one row per driven joint and sample
    np.testing.assert_allclose(est.com_in_tool, robot.params.payload.com_in_tool)


def test_torques_of_position_driven_joints_are_ignored(robot, batches):
    batch = batches[2.0]
    tau = batch.tau.copy()
    tau[:, ~batch.driven] = np.nan  # position-driven: no torque was commanded
    clean = PayloadEstimator(robot, DT).estimate(batch.q, batch.tau, batch.driven, samples=300)
    masked = PayloadEstimator(robot, DT).estimate(batch.q, tau, batch.driven, samples=300)
    assert masked.mass == clean.mass


def test_fewer_samples_widen_the_standard_error(robot, batches):
    batch = batches[2.0]
    estimator = PayloadEstimator(robot, DT)
    few = estimator.estimate(batch.q, batch.tau, batch.driven, samples=100)
    many = estimator.estimate(batch.q, batch.tau, batch.driven, samples=1000)
    assert few.samples == 100 and many.samples == 1000
    # std ~ 1/sqrt(n) for uncorrelated residuals (1000 samples are still 2.8 ms apart)
    assert few.mass_std / many.mass_std == pytest.approx(math.sqrt(1000 / 100), rel=0.2)


# -- mass and COM ----------------------------------------------------------------------------

# The excitation swings joints 2, 3 and 5, all about parallel axes: the COM's offset along the
# tool axis shows only weakly in the torques of joints 1-3. Measured on the configured motion
# (lifting the workpiece): 3 s, window 101 -> 2.034 kg, COM z 39 mm (of 60); 30 s on exact
# torques -> 2.032 kg, 8.5 mm off. The mass-only model with the grip's COM (the mission's) is
# within 0.4 %. These bounds are what mass_com reaches, not the 1 % of the mass-only figure.
COM_MASS_REL = 0.025
COM_TOL_EXCITATION = 0.025  # m
COM_TOL_SLOW = 0.010  # m


def test_mass_com_from_the_excitation(robot, batches):
    """COM free: the poorly conditioned COM directions need the sharper 101-sample window
    (the 201 window's 2.8 % loss of the 1 Hz accelerations leaks into them)."""
    batch = batches[2.0]
    est = PayloadEstimator(robot, DT, model="mass_com", window=101).estimate(batch.q, batch.tau, batch.driven)
    print(f"\nmass_com on the excitation: {est.mass:.4f} kg, COM {np.round(est.com_in_tool * 1e3, 1)} mm")
    assert est.mass == pytest.approx(2.0, rel=COM_MASS_REL)
    np.testing.assert_allclose(est.com_in_tool, robot.params.payload.com_in_tool, atol=COM_TOL_EXCITATION)


def test_mass_com_on_a_slow_motion(robot, pick_q):
    """mass_com on a slow (30 s) version of the excitation, where the dynamic terms fade and
    gravity dominates: 2.032 kg, COM 8.5 mm off with 0.1 deg encoders (see the bounds above).
    The torques are the plant's exact inverse dynamics along the plan (no controller: 30 000
    closed-loop ticks would cost ~7 s)."""
    mass, duration = 2.0, 30.0
    motion = Planner(robot).excitation(pick_q, duration)
    loaded = Robot()
    loaded.attach_payload(mass)
    samples = zip(motion.q, motion.qd, motion.qdd, strict=True)
    tau = np.array([pin.rnea(loaded.model, loaded.data, q, v, a) for q, v, a in samples])
    driven = np.array([True] * 3 + [False] * 3)
    est = PayloadEstimator(robot, DT, model="mass_com").estimate(Quantizer(STEP)(motion.q), tau, driven)
    print(f"\nmass_com, {duration:.0f} s excitation: {est.mass:.4f} kg, COM {np.round(est.com_in_tool * 1e3, 2)} mm")
    assert est.mass == pytest.approx(mass, rel=COM_MASS_REL)
    np.testing.assert_allclose(est.com_in_tool, robot.params.payload.com_in_tool, atol=COM_TOL_SLOW)


# -- the report's experiment -----------------------------------------------------------------


def test_report_experiment_lumped_wrist_mass():
    est = report_experiment()  # 21 kg at the wrist centre, 19 kg compensated, 300 samples, 0.1 deg
    print(f"\nreport experiment: {est.mass:.4f} kg (the report: 21.13 kg), std {est.mass_std:.4f} kg, "
          f"{est.samples} samples")
    assert abs(est.mass - 21.0) <= 0.05
    assert 0.0 < est.mass_std < 0.05


# -- bad input -------------------------------------------------------------------------------


def bad_inputs(batch: Batch):
    """(name, q, tau, driven, samples) cases the estimator must refuse."""
    q, tau, driven = batch.q[:500], batch.tau[:500], batch.driven
    nan_q = q.copy()
    nan_q[100, 4] = np.nan
    inf_tau = tau.copy()
    inf_tau[200, 1] = np.inf
    return [  # with the reason each must give
        ("nan angle", nan_q, tau, driven, None, "non-finite"),
        ("inf torque on a driven joint", q, inf_tau, driven, None, "non-finite"),
        ("no driven joint", q, tau, np.zeros(6, bool), None, "at least one driven joint"),
        ("shape mismatch", q, tau[:, :3], driven, None, "matching"),
        ("one sample", q, tau, driven, 1, "at least 2 samples"),
        ("batch shorter than the fit", q[:4], tau[:4], driven, None, "at least 5 samples"),
    ]


def test_bad_input_raises_estimation_error(robot, batches):
    estimator = PayloadEstimator(robot, DT)
    for name, q, tau, driven, samples, reason in bad_inputs(batches[2.0]):
        with pytest.raises(EstimationError, match=reason):
            estimator.estimate(q, tau, driven, samples)
            pytest.fail(f"accepted: {name}")


def test_a_robot_model_carrying_a_payload_is_refused():
    loaded = Robot()
    loaded.attach_payload(2.0)
    with pytest.raises(ValueError, match="no payload"):
        PayloadEstimator(loaded, DT)
    with pytest.raises(ValueError, match="unknown payload model 'inertia'"):
        PayloadEstimator(Robot(), DT, model="inertia")
    with pytest.raises(ValueError, match="unknown smoother 'kalman'"):
        PayloadEstimator(Robot(), DT, smoother="kalman")


def static_batch(robot: Robot, n: int = 50):
    """The arm resting at one pose, holding gravity: no motion to identify anything from."""
    q = np.tile([0.0, 0.3, 0.2, 0.0, 0.5, 0.0], (n, 1))
    return q, np.array([robot.gravload(x) for x in q])


def test_an_unexcited_batch_is_refused(robot):
    q, tau = static_batch(robot)
    with pytest.raises(EstimationError, match="does not excite the payload"):
        # joint 1's axis is vertical: at rest its torque carries no trace of the payload
        PayloadEstimator(robot, DT).estimate(q, tau, np.array([True] + [False] * 5))


@pytest.mark.parametrize("ticks", [0, 1])
def test_lowpass_refuses_a_too_short_batch(robot, ticks):
    q, tau = static_batch(robot, ticks)
    with pytest.raises(EstimationError, match="need at least 5 samples"):
        PayloadEstimator(robot, DT, smoother="lowpass").estimate(q.reshape(-1, 6), tau.reshape(-1, 6),
                                                                 np.array([True] * 3 + [False] * 3))


@pytest.mark.ros
def test_the_estimator_node_estimates_from_a_window_announced_late(ros_context, batches):
    """A window's announcement may be handled after its samples came (the chain runs on as soon
    as the controller has the segment's trajectory): the node keeps the last RECENT_S of
    samples and finds the window in them, also one that is over before it is announced."""
    import json

    from diagnostic_msgs.msg import DiagnosticStatus
    from irb1200_control.nodes.payload_estimator import RECENT_S, PayloadEstimatorNode
    from irb1200_plumbing.cdr import joint_state_head, write_joint_state
    from std_msgs.msg import String

    batch = batches[2.0]
    node = PayloadEstimatorNode(context=ros_context)
    published = []
    node.publish_status = lambda level, message, values: published.append((level, values))
    head = joint_state_head(node.joint_names)
    first = 1000
    assert len(batch.q) + 100 <= RECENT_S / DT
    try:
        for k, (q, tau) in enumerate(zip(batch.q, batch.tau, strict=True)):
            stamp_ns = (first + k) * node.dt_ns
            effort = [x if driven else math.nan for x, driven in zip(tau, batch.driven, strict=True)]
            node.on_state(write_joint_state(stamp_ns, head, q))
            node.on_command(write_joint_state(stamp_ns, head, [math.nan] * 6, [math.nan] * 6, effort))
        for k in range(100):  # the arm goes on to the next segment
            node.on_state(write_joint_state((first + len(batch.q) + k) * node.dt_ns, head, batch.q[-1]))
        assert not published
        node.on_task_status(String(data=json.dumps({"segment": "estimate_payload/excitation", "state": "running",
                                                    "stamp": first * DT, "samples": len(batch.q)})))
    finally:
        node.destroy_node()
    assert len(published) == 1, published
    level, values = published[0]
    assert level == DiagnosticStatus.OK and abs(float(values["mass"]) - 2.0) <= 0.02, values

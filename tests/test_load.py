"""Unit tests of the full load identification (no ROS): load data and its physical
consistency, the identification motion (irb1200_tasks.planning), and the ten-parameter
estimate from 0.1 deg encoders in the closed loop of the cores (plant + quantizer + computed
torque on all six joints), for the default cylinder and the three example loads of the
parameter file. The plant alone knows the load; the controller carries only the mass, on the
grip's nominal COM and shape, as after the mission's mass estimate."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import DT, STEP
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains
from irb1200_control.loop import carrying, logged_closed_loop
from irb1200_control.payload import EstimationError, LoadIdentifier, consistent_least_squares
from irb1200_description.load import Load, LoadError, consistency_error, pseudo_inertia, theta_of
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner

LOAD_NAMES = ("cylinder", "off_axis", "heavy", "products")


def named_load(robot: Robot, name: str) -> Load:
    pl = robot.params.payload
    return pl.load() if name == "cylinder" else pl.example_load(name)


# -- load data ---------------------------------------------------------------------------
def test_the_workpiece_is_the_cylinder_of_the_design(robot):
    load = robot.params.payload.load()
    # docs/design.md §3: 2 kg, h 0.12 m, d 0.06 m: m (3 r^2 + h^2) / 12 and m r^2 / 2
    assert load.mass == 2.0
    assert np.allclose(load.principal_moments(), [0.0009, 0.00285, 0.00285], rtol=1e-12)
    assert load.checked() is load


@pytest.mark.parametrize("name", LOAD_NAMES[1:])
def test_example_loads_are_what_the_readme_states(robot, name):
    load = named_load(robot, name).checked()
    if name == "off_axis":
        assert math.hypot(load.com[0], load.com[1]) >= 0.020
    if name == "heavy":
        assert load.mass > 4.0
    if name == "products":
        assert np.count_nonzero(load.inertia - np.diag(np.diag(load.inertia))) == 6


@pytest.mark.parametrize(
    "mass, inertia, reason",
    [
        (0.0, np.diag([1.0, 1.0, 1.0]), "mass must be positive"),
        (-1.0, np.diag([1.0, 1.0, 1.0]), "mass must be positive"),
        (1.0, np.diag([1.0, 1.0, -0.1]), "positive definite"),
        (1.0, np.diag([0.1, 0.1, 0.3]), "triangle inequality"),  # 0.3 > 0.1 + 0.1: no body has it
        (1.0, np.array([[1.0, 0.1, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]), "symmetric"),
        (math.nan, np.eye(3), "finite"),
    ],
)
def test_inconsistent_loads_are_refused_by_name(mass, inertia, reason):
    assert reason in consistency_error(mass, np.zeros(3), inertia)
    with pytest.raises(LoadError, match=reason):
        Load(mass, np.zeros(3), inertia).checked()


def test_the_triangle_inequality_holds_at_equality_for_a_flat_plate():
    # a thin square plate of side a: Ix = Iy = m a^2 / 12, Iz = m a^2 / 6 = Ix + Iy (the bound)
    assert consistency_error(1.0, np.zeros(3), np.diag([1.0, 1.0, 2.0]) / 12) is None
    assert consistency_error(1.0, np.zeros(3), np.diag([1.0, 1.0, 2.0 + 1e-9]) / 12) is not None
    # on the bound to the rounding of a parallel-axis shift (a point 6 cm off the frame: the
    # identified point mass's case), and clearly past it
    point = (1e-9, 3.6e-5 - 1e-9 / 2, 3.6e-5 + 1e-9 / 2 + 1e-15)
    assert consistency_error(2.0, np.array([0.0, 0.0, 0.06]), np.diag(point)) is None
    assert consistency_error(2.0, np.array([0.0, 0.0, 0.06]), np.diag([*point[:2], point[2] + 1e-12])) is not None


def test_pseudo_inertia_is_positive_definite_exactly_for_consistent_bodies(robot):
    rng = np.random.default_rng(3)
    for _ in range(200):
        m = rng.uniform(0.1, 5.0)
        c = rng.uniform(-0.1, 0.1, 3)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        I = R @ np.diag(rng.uniform(1e-4, 1e-2, 3)) @ R.T
        theta = robot.payload_parameters(m, c, I / m)
        assert np.allclose(theta_of(pseudo_inertia(theta)), theta, rtol=1e-12, atol=1e-15)
        consistent = consistency_error(m, c, I) is None
        assert consistent == (np.linalg.eigvalsh(pseudo_inertia(theta))[0] > 0.0)


# -- the identification motion -----------------------------------------------------------
@pytest.fixture(scope="module")
def identification(robot):
    planner = Planner(robot)
    q0 = planner.identification_pose(np.zeros(6)).q[-1]
    traj, cond = planner.identification(q0)
    return planner, q0, traj, cond


def test_identification_starts_and_ends_at_rest_in_two_joint_6_turns(identification):
    planner, q0, traj, cond = identification
    cfg = planner.identify
    T, turn = cfg.duration, math.radians(cfg.turn.angle_deg)
    n = round(T * planner.rate)
    assert np.array_equal(traj.q[0], q0)
    turned = q0 + np.eye(6)[5] * turn
    assert np.allclose(traj.q[-1], turned, atol=1e-12) and np.allclose(traj.q[-1 - n], turned, atol=1e-12)
    for k in (0, n, len(traj) - 1 - n, len(traj) - 1):  # each configuration's ends: rest, zero acceleration
        assert np.abs(traj.qd[k]).max() < 1e-9 and np.abs(traj.qdd[k]).max() < 1e-6
    # every joint moves in each configuration
    assert (np.ptp(traj.q[:n], axis=0) > 0.05).all() and (np.ptp(traj.q[-n:], axis=0) > 0.05).all()


def test_identification_rates_are_the_derivatives_of_its_angles(identification):
    _, _, traj, _ = identification
    h = DT
    qd_fd = (traj.q[2:] - traj.q[:-2]) / (2 * h)
    qdd_fd = (traj.q[2:] - 2 * traj.q[1:-1] + traj.q[:-2]) / h**2
    # central differences err by h^2/6 q''' (rates) and, where the jerk jumps (each piece is C2,
    # not C3, where the turn meets an excitation), by h/6 |jerk+ - jerk-| <= h/3 max|jerk| (accelerations)
    jerk = np.abs(np.diff(traj.qdd, axis=0)).max() / h
    assert np.abs(qd_fd - traj.qd[1:-1]).max() <= h * h / 6 * jerk * 1.1 + 1e-12
    assert np.abs(qdd_fd - traj.qdd[1:-1]).max() <= h / 3 * jerk * 1.1


def test_identification_is_the_best_conditioned_candidate(identification):
    planner, q0, traj, cond = identification
    assert cond == planner.regressor_condition(traj)
    # the mass excitation (three joints, the wrist position-driven) tells the ten parameters
    # apart far worse than the chosen motion
    mass_excitation = planner.excitation(planner.robot.ikine(planner.poses["pick"]))
    assert cond < planner.regressor_condition(mass_excitation) / 4
    within = np.abs(traj.qd).max(axis=0) <= planner.margin * planner.r.v_max
    assert within.all()
    assert (traj.q >= planner.r.q_min).all() and (traj.q <= planner.r.q_max).all()


# -- the estimate --------------------------------------------------------------------------
ALL_SIX = Gains(law="torque", torque_joints=6)


def identify(robot: Robot, traj, load: Load, step: float = STEP):
    # the controller carries the mass estimate, on the grip's nominal COM and shape
    plant, controller = carrying(traj, load, robot.params.payload.load(load.mass), ALL_SIX, DT)
    y, tau, driven = logged_closed_loop(plant, Quantizer(step), controller)
    n = len(y)
    assert driven.all(), "the identification drives every joint by torque"
    return LoadIdentifier(Robot(), DT).identify(y, tau, driven, (traj.q[:n], traj.qd[:n], traj.qdd[:n]))


@pytest.mark.parametrize("name", LOAD_NAMES)
def test_ten_parameters_from_tenth_of_a_degree_encoders(robot, identification, name):
    """The issue's figures: mass within 0.5 %, every COM coordinate within 1 mm, each
    principal moment within 10 %."""
    truth = named_load(robot, name)
    est = identify(robot, identification[2], truth)
    found = est.load
    assert consistency_error(found.mass, found.com, found.inertia) is None
    assert abs(found.mass - truth.mass) <= 0.005 * truth.mass
    assert np.abs(found.com - truth.com).max() <= 0.001
    moments, true_moments = found.principal_moments(), truth.principal_moments()
    assert (np.abs(moments - true_moments) <= 0.10 * true_moments).all(), (moments, true_moments)
    # the standard errors: finite and positive; the mass's error (noise-dominated) within 5 of its
    # sigmas (the COM's tiny errors, ~0.05 mm, are biases of the quantization, not noise)
    assert np.isfinite(est.load_std).all() and (est.load_std > 0).all()
    assert abs(found.mass - truth.mass) <= 5 * est.load_std[0]


def test_coarser_encoders_give_larger_errors_and_larger_standard_errors(robot, identification):
    truth = robot.params.payload.load()
    fine = identify(robot, identification[2], truth, math.radians(0.01))
    coarse = identify(robot, identification[2], truth, math.radians(0.5))
    assert (coarse.theta_std > fine.theta_std).all()
    assert abs(coarse.load.mass - truth.mass) > abs(fine.load.mass - truth.mass)


def test_the_consistent_solve_keeps_a_rigid_body_where_least_squares_breaks_it(robot):
    # a thin rod (moments 1e-6, 1e-3, 1e-3 kg m^2) seen through noisy rows: the plain least
    # squares gives a negative moment; the constrained solve a body, no worse than needed
    rng = np.random.default_rng(7)
    rod = Load(1.0, np.array([0.0, 0.0, 0.05]), np.diag([1e-3, 1e-3, 1e-6]))
    theta_true = robot.payload_parameters(rod.mass, rod.com, rod.inertia / rod.mass)
    A = rng.normal(size=(400, 10))
    b = A @ theta_true + 0.02 * rng.normal(size=400)
    plain = np.linalg.lstsq(A, b, rcond=None)[0]
    assert np.linalg.eigvalsh(pseudo_inertia(plain))[0] < 0.0, "the example must break consistency"
    fixed = consistent_least_squares(A, b, plain)
    assert np.linalg.eigvalsh(pseudo_inertia(fixed))[0] > 0.0
    cost = lambda th: float(np.sum((A @ th - b) ** 2))  # noqa: E731
    # its start: the plain solution's pseudo-inertia with the negative eigenvalue clipped
    w, V = np.linalg.eigh(pseudo_inertia(plain))
    start = theta_of((V * np.maximum(w, 1e-6 * w.max())) @ V.T)
    # no consistent body fits better than the plain least squares; the truth is one consistent
    # body, so the constrained optimum fits at least as well; and the solve improves on its start
    assert cost(plain) <= cost(fixed) <= cost(theta_true)
    assert cost(fixed) < cost(start)


def test_a_point_mass_is_identified_through_the_consistent_solve(robot, identification):
    """A load with (almost) no rotational inertia: the plain least squares finds a negative
    moment within its noise, so the estimate is the constrained one, and still a body with the
    point's mass and position."""
    point = Load(2.0, np.array([0.0, 0.0, 0.06]), np.diag([1e-7, 1e-7, 1e-7]))
    est = identify(robot, identification[2], point)
    assert est.projected
    assert consistency_error(est.load.mass, est.load.com, est.load.inertia) is None
    assert abs(est.load.mass - point.mass) <= 0.005 * point.mass
    assert np.abs(est.load.com - point.com).max() <= 0.001


def test_rows_of_joints_not_torque_driven_are_left_out(robot, identification):
    """A position-driven joint's command is an angle, not a torque: its rows must not enter.
    Joint 6's column holding its angles, and marked not driven: the figures still hold."""
    traj = identification[2]
    truth = robot.params.payload.load()
    plant, controller = carrying(traj, truth, robot.params.payload.load(truth.mass), ALL_SIX, DT)
    y, tau, driven = logged_closed_loop(plant, Quantizer(STEP), controller)
    n = len(y)
    tau[:, 5] = traj.q[:n, 5]
    driven[5] = False
    est = LoadIdentifier(Robot(), DT).identify(y, tau, driven, (traj.q[:n], traj.qd[:n], traj.qdd[:n]))
    assert est.residual_rms[5] == 0.0  # no rows of joint 6
    assert abs(est.load.mass - truth.mass) <= 0.005 * truth.mass
    assert np.abs(est.load.com - truth.com).max() <= 0.001
    moments, true_moments = est.load.principal_moments(), truth.principal_moments()
    assert (np.abs(moments - true_moments) <= 0.10 * true_moments).all()


@pytest.mark.parametrize(
    "change, reason",
    [
        (lambda q, tau, d: (q, tau, np.zeros(6, bool)), "at least one driven joint"),
        (lambda q, tau, d: (q[:300], tau[:300], d), "need at least"),
        (lambda q, tau, d: (np.where(np.arange(len(q))[:, None] == 9, np.nan, q), tau, d), "non-finite"),
        (lambda q, tau, d: (np.repeat(q[:1], len(q), 0), np.repeat(tau[:1], len(q), 0), d), "does not excite"),
    ],
)
def test_unusable_batches_are_refused_by_name(robot, identification, change, reason):
    traj = identification[2]
    q = traj.q[:2000]
    tau = np.ones_like(q)
    q, tau, driven = change(q, tau, np.ones(6, bool))
    with pytest.raises(EstimationError, match=reason):
        LoadIdentifier(Robot(), DT).identify(q, tau, driven)


# -- the plant and the mission take the true load ---------------------------------------
@pytest.mark.parametrize(
    "flags, reason",
    [
        (["--payload-inertia", "0.1", "0.1", "0.3", "0", "0", "0"], "triangle inequality"),
        (["--payload-mass", "-1"], "mass must be positive"),
        (["--payload-inertia", "0.01", "0.01", "-0.01", "0", "0", "0"], "positive definite"),
    ],
)
def test_the_mission_refuses_a_load_no_body_has_before_anything_starts(tmp_path, capsys, flags, reason):
    from irb1200_bringup.cli import main

    bag = tmp_path / "bag"
    assert main(["mission", "--bag", str(bag), *flags]) == 2
    assert reason in capsys.readouterr().err
    assert not bag.exists()


def test_the_gripped_workpiece_is_the_plants_load(robot):
    from irb1200_control.plant import Gripper

    load = named_load(robot, "products")
    plant_robot = Robot()
    gripper = Gripper(plant_robot, load)
    gripper.command(True, gripper.grip_poses[0])
    assert gripper.holding
    expected = robot.payload_parameters(load.mass, load.com, load.inertia / load.mass)
    body6 = Robot().model.inertias[6].toDynamicParameters()
    assert np.allclose(plant_robot.model.inertias[6].toDynamicParameters() - body6, expected, atol=1e-15)
    with pytest.raises(LoadError, match="triangle"):
        Gripper(Robot(), Load(1.0, np.zeros(3), np.diag([0.1, 0.1, 0.3])))


# -- the task ------------------------------------------------------------------------------
@pytest.mark.parametrize("choice", ["estimate", "none", 3.0])
def test_identify_load_measures_the_mass_first_then_drives_all_six_joints_carrying_it(robot, choice):
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.tasks import Context, Move, Observation, run_task

    planner = Planner(robot)
    q_lift = planner.lift(robot.ikine(planner.poses["pick"])).q[-1]
    goal = parse_goal(json.dumps({"task": "identify_load", "payload": choice}))
    ctx = Context(planner, goal, q_lift, holding=True)
    task = run_task(ctx, Observation(0, q_lift, True))
    whole = named_load(robot, "products")  # stand-ins for what the estimator gives: 2.1 kg, then this
    moves, action, estimates = [], next(task), 0
    try:
        while True:
            if isinstance(action, Move):
                moves.append(action)
                obs = Observation(0, action.traj.q[-1], True)
            elif type(action).__name__ == "AwaitEstimate":
                estimates += 1
                obs = Observation(0, moves[-1].traj.q[-1], True, (2.1, 0.002) if estimates == 1 else (3.0, 0.003),
                                  None if estimates == 1 else whole)
            else:
                obs = Observation(0, moves[-1].traj.q[-1] if moves else q_lift, True)
            action = task.send(obs)
    except StopIteration:
        pass
    labels = [m.label for m in moves]
    assert labels == ["identify_load/mass", "identify_load/approach", "identify_load/excitation"]
    mass_move, _, excitation = moves
    assert mass_move.gains == {"law": "torque", "torque_joints": 3}  # the wrist position-driven
    assert excitation.gains == {"law": "torque", "torque_joints": 6}
    # the excitation carries the mass just found, on the grip's nominal COM and shape, whatever the choice
    assert excitation.payload.mass == 2.1 and np.array_equal(excitation.payload.com, robot.params.payload.com_in_tool)
    # afterwards: the whole load, nothing, or the mass named
    if choice == "estimate":
        assert ctx.payload is whole
    elif choice == "none":
        assert ctx.payload is None
    else:
        assert ctx.payload.mass == 3.0 and np.array_equal(ctx.payload.com, robot.params.payload.com_in_tool)

"""Unit tests of the control cores: encoder, plant, command decoding, estimators, laws."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import DT, STEP
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains, JointController, Reference
from irb1200_control.loop import run_closed_loop
from irb1200_control.plant import EFFORT, POSITION, VELOCITY, Command, CommandError, Gripper, Plant, PulleyContact
from irb1200_control.state_estimation import LowPassDifferentiator, VelocityObserver, make_estimator
from irb1200_description import trajectory as tr
from irb1200_description.model import Robot
from irb1200_plumbing.watchdog import Watchdog


def test_quantizer_error_and_grid():
    quantize = Quantizer(STEP)
    q = np.random.default_rng(0).uniform(-7, 7, (10000, 6))
    y = quantize(q)
    assert np.abs(y - q).max() <= STEP / 2 + 1e-15
    steps = y / STEP
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    with pytest.raises(ValueError, match="encoder step must be positive"):
        Quantizer(0.0)


def test_command_decoding():
    n = 6
    nan = float("nan")
    cmd = Command.from_arrays(n, [1, 2, 3, nan, nan, nan], [], [nan, nan, nan, 4, 5, 6])
    assert cmd.interface.tolist() == [POSITION] * 3 + [EFFORT] * 3
    assert cmd.value.tolist() == [1, 2, 3, 4, 5, 6]  # bad commands: test_command_decoding_names_the_problem
    position, velocity, effort = cmd.to_arrays()  # what decodes as it: NaN off each joint's interface
    assert position[:3] == [1, 2, 3] and effort[3:] == [4, 5, 6]
    assert all(math.isnan(x) for x in position[3:] + velocity + effort[:3])


def test_plant_position_and_velocity_interfaces(robot):
    plant = Plant(robot, DT)
    target = np.array([0.001, -0.002, 0.003, 0.0, 0.004, -0.001])
    plant.step(Command(np.full(6, POSITION), target))
    np.testing.assert_allclose(plant.q, target, atol=1e-15)  # the joint follows exactly
    np.testing.assert_allclose(plant.v, target / DT)
    v = np.full(6, 0.5)
    q0 = plant.q.copy()
    plant.step(Command(np.full(6, VELOCITY), v))
    np.testing.assert_allclose(plant.q, q0 + v * DT)  # q_{n+1} = q_n + v dt
    assert plant.tick == 2


def test_plant_effort_interface_follows_the_dynamics(robot):
    plant = Plant(robot, DT)
    q = np.array([0.2, -0.3, -0.4, 0.1, -0.6, 0.2])
    plant.reset(q)
    tau = robot.gravload(q) + np.array([5.0, -3.0, 1.0, 0.0, 0.0, 0.0])
    qdd = robot.accel(q, np.zeros(6), tau)
    plant.step(Command(np.full(6, EFFORT), tau))
    np.testing.assert_allclose(plant.v, qdd * DT, rtol=1e-12)
    np.testing.assert_allclose(plant.q, q + qdd * DT * DT, rtol=1e-9)  # semi-implicit Euler
    np.testing.assert_allclose(plant.tau, tau, atol=1e-9)


def test_gravity_compensation_holds_the_arm(robot):
    plant = Plant(robot, DT)
    q = np.array([0.3, -0.5, -0.2, 0.4, -0.7, 0.1])
    plant.reset(q)
    for _ in range(500):
        plant.step(Command(np.full(6, EFFORT), robot.gravload(plant.q)))
    assert np.abs(plant.q - q).max() < 1e-9


def test_each_plant_limit_acts_just_past_it_and_not_just_inside(robot):
    """Speed, torque and joint range, asked a hair past each limit and a hair inside it:
    past, the plant holds the limit and reports it; inside, it does what it was asked."""
    plant = Plant(robot, DT)
    p = robot.params.robot
    hair = 1e-9
    for scale, past in ((1.0 - hair, False), (1.0 + hair, True)):
        plant.reset(np.zeros(6))
        report = plant.step(Command(np.full(6, VELOCITY), -p.v_max * scale))
        np.testing.assert_allclose(plant.v, -p.v_max * min(scale, 1.0), rtol=1e-15)
        assert ("speed:1,2,3,4,5,6" in report.limited) == past, report.limited
        plant.reset(np.zeros(6))
        report = plant.step(Command(np.full(6, EFFORT), p.tau_max * scale))
        np.testing.assert_allclose(plant.tau, p.tau_max * min(scale, 1.0), rtol=1e-12)
        assert ("torque:1,2,3,4,5,6" in report.limited) == past, report.limited
    # a joint whose tick ends a hair inside its range gets there; a hair past, it stops at the limit
    v = 0.25 * p.v_max
    for limit, sign in ((p.q_max, 1.0), (p.q_min, -1.0)):
        for offset, past in ((-hair, False), (hair, True)):
            plant.reset(limit - sign * (v * DT - offset))
            report = plant.step(Command(np.full(6, VELOCITY), sign * v))
            assert ("position:1,2,3,4,5,6" in report.limited) == past, (limit, offset, report.limited)
            if past:
                np.testing.assert_array_equal(plant.q, limit)
                np.testing.assert_array_equal(plant.v, np.zeros(6))
            else:
                assert np.all(np.abs(plant.q - limit) > 0.5 * hair) and np.all(plant.v == sign * v)


def test_gripper_closes_only_on_the_workpiece(robot):
    r = Robot()
    gripper = Gripper(r, 2.0)
    T = r.params.pose("pick_pose")
    far = T.copy()
    far[2, 3] += 0.01
    gripper.command(True, far)
    assert gripper.closed and not gripper.holding and r.payload_mass == 0.0
    gripper.command(False, far)
    gripper.command(True, T)
    assert gripper.holding and r.payload_mass == 2.0
    gripper.command(False, T)
    assert r.payload_mass == 0.0


def _track(robot, law: str, estimator: str, traj, start_q=None):
    plant = Plant(Robot(), DT)
    if start_q is not None:
        plant.reset(start_q)
    quantize = Quantizer(STEP)
    ctrl = JointController(Robot(), DT, estimator)
    ref = Reference(0, traj.q, traj.qd, traj.qdd, Gains(law=law, rate_gain=60.0))
    ctrl.set_reference(ref)
    errors = []
    run_closed_loop(plant, quantize, ctrl, lambda plant, y, cmd: errors.append(plant.q - ref.q[plant.tick]))
    return np.degrees(np.abs(np.array(errors)))


@pytest.fixture(scope="module")
def pick_traj(robot):
    T0 = robot.kin.fkine(np.zeros(6))
    return tr.cartesian_to_joint(robot, tr.ctraj(T0, robot.params.pose("pick_pose"), 1.0, 1000.0), np.zeros(6))


def test_angle_law_tracks_exactly(robot, pick_traj):
    assert _track(robot, "angle", "observer", pick_traj).max() < 1e-9


def test_rate_law_converges_exponentially(robot, pick_traj):
    err = _track(robot, "rate", "observer", pick_traj)
    # v = -k (q - q_d) lags by qd_d / k while moving and closes in once the reference stops
    assert err.max() < 2.0
    assert err[-1].max() < err.max() / 2


def test_computed_torque_with_quantized_feedback(robot, pick_traj):
    err = _track(robot, "torque", "observer", pick_traj)
    assert err[50:].max() < 0.2, f"max error after 50 ms: {err[50:].max():.3f} deg"
    lowpass = _track(robot, "torque", "lowpass", pick_traj)
    assert lowpass[50:].max() > err[50:].max()  # the observer beats the report's low-pass


def test_velocity_estimators_on_a_quantized_sine():
    t = np.arange(2000) * DT
    q = 0.5 * np.sin(2 * np.pi * 1.0 * t)[:, None] * np.ones(6)
    v = 0.5 * 2 * np.pi * np.cos(2 * np.pi * 1.0 * t)[:, None] * np.ones(6)
    a = -0.5 * (2 * np.pi) ** 2 * np.sin(2 * np.pi * 1.0 * t)[:, None] * np.ones(6)
    quantize = Quantizer(STEP)
    obs = VelocityObserver(6, DT, 150.0)
    low = LowPassDifferentiator(6, DT, 1 / 150.0)
    obs.reset(q[0])
    low.reset(q[0])
    e_obs, e_low = [], []
    for k in range(1, len(t)):
        # the observer is told the acceleration applied over the last tick
        q_pred = obs.q + obs.v * DT + 0.5 * DT * DT * a[k - 1]
        v_pred = obs.v + a[k - 1] * DT
        _, v_obs = obs.update(quantize(q[k]), q_pred, v_pred)
        _, v_low = low.update(quantize(q[k]))
        if k > 200:
            e_obs.append(np.abs(v_obs - v[k]).max())
            e_low.append(np.abs(v_low - v[k]).max())
    assert max(e_obs) < 0.1
    assert max(e_obs) < max(e_low)


def test_stop_profile_comes_to_rest_in_time():
    q0, qd0 = np.array([0.1, -0.2, 0.3, 0.0, 0.5, -1.0]), np.array([1.0, -0.5, 0.8, 0.0, 2.0, -3.0])
    stop = tr.stop(q0, qd0, 0.008, 0.1, 1000.0)
    np.testing.assert_allclose(stop.q[0], q0)
    np.testing.assert_allclose(stop.qd[0], qd0)
    assert len(stop.t) == 109 and np.all(stop.qd[8:] == 0.0) and np.all(stop.qdd[8:] == 0.0)
    np.testing.assert_allclose(stop.q[-1], q0 + qd0 * 0.008 / 2, atol=1e-15)  # uniform deceleration
    np.testing.assert_allclose(np.diff(stop.qd, axis=0), stop.qdd[:-1] * DT, atol=1e-12)
    np.testing.assert_allclose(np.diff(stop.q, axis=0), (stop.qd[:-1] + stop.qd[1:]) / 2 * DT, atol=1e-12)


def test_controller_stop_starts_from_the_running_reference(robot, pick_traj):
    ctrl = JointController(Robot(), DT)
    ctrl.observe(5, np.zeros(6))
    assert not ctrl.stop(0.008, 0.1)  # nothing running: nothing to stop
    gains = Gains(law="torque")
    ctrl.set_reference(Reference(100, pick_traj.q, pick_traj.qd, pick_traj.qdd, gains))
    ctrl.observe(400, pick_traj.q[300])
    assert ctrl.stop(0.008, 0.1)
    ref = ctrl.reference
    assert ref.start == 400 and ref.gains is gains and ref.covers(508) and not ref.covers(509)
    np.testing.assert_allclose(ref.q[0], pick_traj.q[300])
    np.testing.assert_allclose(ref.qd[0], pick_traj.qd[300])
    assert np.all(ref.qd[8:] == 0.0)
    # issued 5 ticks before: at rest 8 ms after the issue, i.e. 3 ticks from now; at least 2 ticks
    ctrl.set_reference(Reference(100, pick_traj.q, pick_traj.qd, pick_traj.qdd, gains))
    assert ctrl.stop(0.008, 0.1, issued=395)
    assert np.any(ctrl.reference.qd[2] != 0.0) and np.all(ctrl.reference.qd[3:] == 0.0)
    ctrl.set_reference(Reference(100, pick_traj.q, pick_traj.qd, pick_traj.qdd, gains))
    assert ctrl.stop(0.008, 0.1, issued=300)
    assert np.any(ctrl.reference.qd[1] != 0.0) and np.all(ctrl.reference.qd[2:] == 0.0)


def _press(plant_robot: Robot, ctrl_robot: Robot, q0: np.ndarray, normal: np.ndarray, n_ticks: int):
    """Hold q0 under the hybrid law at the polishing force through 0.1 deg encoders, the
    plant against the pulley: the contact force along `normal` at every tick, and the law."""
    plant = Plant(plant_robot, DT)
    plant.contact = PulleyContact(plant_robot)
    plant.holding = True
    plant.reset(q0)
    hold = np.tile(q0, (n_ticks, 1))
    zeros = np.zeros_like(hold)
    gains = Gains(law="hybrid", force_reference=ctrl_robot.params.tasks.polish.force)
    ctrl = JointController(ctrl_robot, DT)
    ctrl.set_reference(Reference(0, hold, zeros, zeros, gains))
    quantize = Quantizer(STEP)
    forces = []
    while plant.tick < n_ticks - 1:
        ctrl.wrench[:] = plant.sense_contact()
        forces.append(float(plant_robot.kin.fkine(plant.q)[:3, :3] @ ctrl.wrench[:3] @ normal))
        ctrl.observe(plant.tick, quantize(plant.q))
        plant.step(ctrl.command(plant.tick))
    return np.array(forces), gains


@pytest.mark.parametrize("angle_deg", [-45.0, 45.0])
def test_hybrid_law_presses_with_the_reference_force_under_an_unmodelled_payload(angle_deg):
    """The arm holds the 2 kg workpiece 1 mm off the pulley at either end of the polishing
    arc; the controller's model carries no payload. At -45 deg the weight presses the
    workpiece on by ~14 N, more than the 5 N asked for: the law must hold it back. At +45 deg
    the weight pulls it off: the approach must still reach the pulley."""
    from irb1200_tasks.planning import Planner

    plant_robot = Robot()
    plant_robot.attach_payload(plant_robot.params.payload.mass)
    ctrl_robot = Robot()
    planner = Planner(ctrl_robot)
    pose, normal, *_ = planner.polish_geometry()
    theta = math.radians(angle_deg)
    q0 = ctrl_robot.ikine(pose(theta, planner.polish_reach() + 0.001), ctrl_robot.ikine(planner.poses["polish"]))
    gravity = ctrl_robot.params.robot.gravity
    # the weight's share towards the pulley (the normal points away from its axis)
    weight_on = -plant_robot.params.payload.mass * float(np.asarray(gravity) @ normal(theta))
    assert abs(weight_on) > 10.0 and np.sign(weight_on) == -np.sign(angle_deg)

    n_ticks = 1500
    force = ctrl_robot.params.tasks.polish.force
    forces, gains = _press(plant_robot, ctrl_robot, q0, normal(theta), n_ticks)
    in_contact = np.flatnonzero(forces > 0.0)
    assert len(in_contact), "never reached the pulley"
    first = int(in_contact[0])
    ramp_down = n_ticks - 1 - round(gains.force_ramp / DT)
    settled = forces[800:ramp_down]
    print(f"\n{angle_deg:+.0f} deg: weight towards the pulley {weight_on:+.1f} N; first contact at {first} ms, "
          f"then {forces[first:ramp_down].min():.3f}-{forces[first:ramp_down].max():.3f} N; from 0.8 s "
          f"{settled.mean():.3f} N ({settled.min():.3f}-{settled.max():.3f})")
    assert first < 800
    assert np.all(forces[first:ramp_down] > 0.0), "the workpiece left the pulley"
    assert np.abs(settled - force).max() <= 0.25


def test_hybrid_first_contact_peak_does_not_depend_on_where_the_encoders_step():
    """The approach from the polishing standoff, started at five points across one encoder
    step's distance at the workpiece (~0.8 mm): where the steps fall decides the speed the
    workpiece touches the belt with (several times the approach speed: the distance feedback
    moves in steps), and the force loop must not pass that on. The force ramp's curvature is
    fed forward (F = k x), so what is left of the contact's speed in the peak is its early
    transient, which the force loop absorbs: every start's peak within half the force band
    (0.25 N) of the target, all within 0.1 N of each other. Without that feed-forward, the
    peak came at the ramp's end, 5.19-5.37 N depending on the start."""
    from irb1200_tasks.planning import Planner

    plant_robot = Robot()
    plant_robot.attach_payload(plant_robot.params.payload.mass)
    ctrl_robot = Robot()
    ctrl_robot.attach_payload(ctrl_robot.params.payload.mass)
    planner = Planner(ctrl_robot)
    pose, normal, *_ = planner.polish_geometry()
    standoff = ctrl_robot.params.tasks.polish.standoff
    force = ctrl_robot.params.tasks.polish.force
    start = ctrl_robot.ikine(planner.poses["polish"])
    n_ticks = 1600
    peaks = []
    for offset in np.linspace(0.0, 0.8e-3, 5):
        q0 = ctrl_robot.ikine(pose(0.0, planner.polish_reach() + standoff + offset), start)
        forces, gains = _press(plant_robot, ctrl_robot, q0, normal(0.0), n_ticks)
        first = int(np.flatnonzero(forces > 0.0)[0])
        ramp_down = n_ticks - 1 - round(gains.force_ramp / DT)
        assert ramp_down - first >= 2 * round(gains.force_ramp / DT), "the hold ends before the ramp has settled"
        peaks.append(float(forces[first:ramp_down].max()))
    print(f"\nfirst-contact peaks {np.round(peaks, 3)} N")
    assert max(peaks) <= force + 0.25
    assert max(peaks) - min(peaks) <= 0.1


def test_quantizer_values_are_the_array_quantization_bit_for_bit():
    """The encoder node's float path and the numpy core round alike (half to even)."""
    quantize = Quantizer(STEP)
    rng = np.random.default_rng(3)
    q = np.concatenate([rng.uniform(-7, 7, 3000), (np.arange(-50, 50) + 0.5) * STEP])  # ties included
    assert quantize.values(q.tolist()) == quantize(q).tolist()


@pytest.mark.parametrize("arrays, reason", [
    (([1] * 5, [], []), "position has 5 values for 6 joints"),
    (([1, 2, 3, 4, 5, float("inf")], [], []), "position holds an infinite value"),
    (([float("nan")] * 6, [], []), "joint 1 has no finite value"),
    (([1] * 6, [1] * 6, []), "joint 1 has values on several interfaces"),
    (([], [], []), "joint 1 has no finite value"),
])
def test_command_decoding_names_the_problem(arrays, reason):
    with pytest.raises(CommandError, match=reason):
        Command.from_arrays(6, *arrays)


def test_the_plant_refuses_a_command_exactly_when_the_arrays_that_encode_it_do_not_decode(robot):
    """On the bus the plant steps the controller's Command itself, beside the arrays that
    encode it (NaN off each joint's interface): step refuses it, untouched, exactly where
    decoding those arrays fails (which then names the problem), and a command it takes
    integrates as its decoding does."""
    nan = float("nan")
    good = Command(np.array([EFFORT] * 3 + [POSITION] * 3), np.array([1.0, -2.0, 3.0, 0.001, 0.002, 0.003]))
    direct, decoded = Plant(robot, DT), Plant(robot, DT)
    direct.step(good)
    decoded.step(Command.from_arrays(6, *good.to_arrays()))
    assert direct.q.tolist() == decoded.q.tolist() and direct.tau.tolist() == decoded.tau.tolist()
    for bad in (Command(good.interface, np.array([nan, -2.0, 3.0, 0.1, 0.2, 0.3])),
                Command(good.interface, np.array([float("inf"), -2.0, 3.0, 0.1, 0.2, 0.3])),
                Command(np.array([EFFORT, 7, EFFORT, POSITION, POSITION, POSITION]), good.value),
                Command(good.interface[:5], good.value[:5])):
        before = (direct.q.tolist(), direct.v.tolist(), direct.tick)
        with pytest.raises(CommandError):
            direct.step(bad)
        assert (direct.q.tolist(), direct.v.tolist(), direct.tick) == before
        with pytest.raises(CommandError):
            Command.from_arrays(6, *bad.to_arrays())


def test_plant_saturates_at_exactly_the_limits(robot):
    """Torque saturates at tau_max itself; a joint driven past its position limit stops there
    with zero speed."""
    p = robot.params.robot
    plant = Plant(robot, DT)
    plant.reset(np.array([0.2, -0.3, -0.4, 0.1, -0.6, 0.2]))
    asked = np.array([1.0, -1.0, 1.0, 0.0, 0.0, 0.0]) * p.tau_max * (1.0 + 1e-9)
    interface = np.array([EFFORT] * 3 + [POSITION] * 3)
    report = plant.step(Command(interface, np.where(interface == EFFORT, asked, plant.q)))
    np.testing.assert_allclose(plant.tau[:3], np.sign(asked[:3]) * p.tau_max[:3], rtol=1e-12)
    assert report.limited == ["torque:1,2,3"]
    plant.reset(p.q_max - 1e-4)
    report = plant.step(Command(np.full(6, VELOCITY), p.v_max * 0.5))
    np.testing.assert_array_equal(plant.q, p.q_max)
    np.testing.assert_array_equal(plant.v, np.zeros(6))
    assert report.limited == ["position:1,2,3,4,5,6"]


def test_substeps_integrate_semi_implicit_euler_on_the_sub_step(robot):
    """substeps = 4: four semi-implicit Euler steps of dt/4 under the same torque, by hand."""
    q0 = np.array([0.2, -0.3, -0.4, 0.1, -0.6, 0.2])
    tau = robot.gravload(q0) + np.array([5.0, -3.0, 1.0, 0.5, -0.2, 0.1])
    plant = Plant(robot, DT, substeps=4)
    plant.reset(q0)
    plant.step(Command(np.full(6, EFFORT), tau))
    q, v, h = q0.copy(), np.zeros(6), DT / 4
    for _ in range(4):
        v = v + robot.accel(q, v, tau) * h
        q = q + v * h
    np.testing.assert_allclose(plant.v, v, rtol=1e-9)
    np.testing.assert_allclose(plant.q, q, rtol=1e-12)


def test_hold_stops_the_joints_where_they_are(robot):
    plant = Plant(robot, DT)
    plant.step(Command(np.full(6, VELOCITY), np.full(6, 0.5)))
    q = plant.q.copy()
    plant.hold()
    assert plant.tick == 2
    np.testing.assert_array_equal(plant.q, q)
    np.testing.assert_array_equal(plant.v, np.zeros(6))
    np.testing.assert_allclose(plant.tau, robot.gravload(q))  # the servos hold gravity


def pressed_contact(depth_mm: float = 1.0):
    """A PulleyContact and joints that put the workpiece depth_mm into the pulley along its
    normal n from the polishing pose (which is short of touching)."""
    r = Robot()
    r.attach_payload(2.0)
    contact = PulleyContact(r)
    pose = r.params.pose("polish_pose")
    q = r.ikine(pose, np.zeros(6))
    centre = r.fkine(q)[:3, :3] @ r.params.payload.com_in_tool + r.fkine(q)[:3, 3]
    rel = centre - contact.centre
    radial = rel - (rel @ contact.axis) * contact.axis
    n = radial / np.linalg.norm(radial)
    inside = pose.copy()
    gap = np.linalg.norm(radial) - contact.reach
    assert gap > 0
    inside[:3, 3] -= n * (gap + depth_mm * 1e-3)
    return r, contact, r.ikine(inside, q), n


def test_pulley_contact_force_is_stiffness_times_penetration_at_rest():
    """At rest (no slip, no penetration rate) the normal force is k delta, along the normal from
    the pulley axis to the workpiece centre; none at the polishing pose itself, short of touching."""
    r, contact, q_in, n = pressed_contact()
    q = r.ikine(r.params.pose("polish_pose"), np.zeros(6))
    assert contact.update(q, np.zeros(6)) is None and contact.normal_force == 0.0
    assert contact.update(q_in, np.zeros(6)) is not None
    assert contact.normal_force == pytest.approx(contact.k * 1e-3, rel=1e-6)
    R = r.fkine(q_in)[:3, :3]
    np.testing.assert_allclose(R @ contact.wrench_tool[:3], contact.k * 1e-3 * n, atol=1e-9)  # no friction at rest


def test_pulley_contact_never_pulls():
    """Leaving fast (c |v_n| > k delta) the damping would pull: the force is 0, not negative."""
    r, contact, q, n = pressed_contact()
    J = r.jacob0(q)
    v_out = contact.k * 1e-3 / contact.c * 2  # twice the speed at which damping cancels stiffness
    qd = np.linalg.lstsq(J, np.concatenate([n * v_out, np.zeros(3)]), rcond=None)[0]
    contact.update(q, qd)
    assert contact.normal_force == 0.0
    R = r.fkine(q)[:3, :3]
    assert (R @ contact.wrench_tool[:3]) @ n >= 0.0


def test_the_workpiece_centre_moves_no_farther_than_its_levers_say():
    """The bound the contact skips its kinematics by: |c(q1) - c(q0)| <= sum lever_j |dq_j|."""
    r, contact, q, _ = pressed_contact()
    rng = np.random.default_rng(7)

    def centre(q):
        T = r.fkine(q)
        return T[:3, :3] @ r.params.payload.com_in_tool + T[:3, 3]

    for _ in range(300):
        q0 = rng.uniform(r.params.robot.q_min, r.params.robot.q_max)
        q1 = q0 + rng.normal(0.0, 10.0 ** rng.uniform(-4, 0), 6)
        assert np.linalg.norm(centre(q1) - centre(q0)) <= np.dot(contact.levers, np.abs(q1 - q0))


def test_a_contact_that_skips_its_kinematics_far_away_answers_as_a_fresh_one():
    """Along a path from 50 mm out into the pulley and back, with jitter: every answer (force,
    wrench, Pinocchio's external force) equals that of a contact evaluated from scratch, and
    far away most ticks skip the kinematics."""
    r, contact, q_in, n = pressed_contact(depth_mm=2.0)
    _, fresh, _, _ = pressed_contact(depth_mm=2.0)
    rng = np.random.default_rng(3)
    skipped = touches = 0
    for s in np.concatenate([np.linspace(0.05, 0.0, 400), np.linspace(0.0, 0.05, 400)]):
        T = r.fkine(q_in)
        T[:3, 3] += s * n
        q = r.ikine(T, q_in) + rng.normal(0.0, 1e-5, 6)
        v = rng.normal(0.0, 0.05, 6)
        before = contact.far
        got = contact.update(q, v)
        skipped += contact.far is before and before is not None
        fresh.far = None
        want = fresh.update(q, v)
        assert (got is None) == (want is None)
        touches += want is not None
        assert contact.normal_force == fresh.normal_force
        np.testing.assert_array_equal(contact.wrench_tool, fresh.wrench_tool)
        if got is not None:
            np.testing.assert_array_equal(got[6].vector, want[6].vector)
    assert contact.normal_force == 0.0 and touches > 20 and skipped > 400, (touches, skipped)


def test_belt_friction_opposes_the_slip_with_mu_times_the_normal_force():
    """Sliding along the pulley axis at 10 mm/s (well above the 1 mm/s regularisation)."""
    r, contact, q, n = pressed_contact()
    J = r.jacob0(q)
    slip = 0.01 * contact.axis
    qd = np.linalg.lstsq(J, np.concatenate([slip, np.zeros(3)]), rcond=None)[0]
    contact.update(q, qd)
    f = r.fkine(q)[:3, :3] @ contact.wrench_tool[:3]
    tangential = f - (f @ n) * n
    assert contact.normal_force == pytest.approx(contact.k * 1e-3, rel=1e-3)
    np.testing.assert_allclose(tangential, -contact.mu * contact.normal_force * contact.axis, rtol=1e-3, atol=1e-9)


def test_gains_refuse_what_the_laws_do_not_have():
    with pytest.raises(ValueError, match="torque_joints must be 3 or 6"):
        Gains(torque_joints=4).validated()
    with pytest.raises(ValueError, match="unknown controller"):
        Gains(law="pid").validated()
    with pytest.raises(ValueError, match="kp must be a positive finite number"):
        Gains(kp=-1.0).validated()


def test_a_watchdog_trips_on_silence_but_not_on_its_own_process_being_held_up():
    period = 0.02
    watch = Watchdog(0.5, period, 0.0, "command_timeout")
    checks = [k * period for k in range(1, 40)]
    tripped = [t for t in checks if watch.check(t)]
    assert tripped and math.isclose(tripped[0], 0.52)  # the first check past the time-out
    watch.progress(checks[-1])  # progress restarts the window
    assert not any(watch.check(checks[-1] + k * period) for k in range(1, 26))
    assert watch.check(checks[-1] + 26 * period)
    # the process held up for 2 s: what it waits for may be in its inbox, unread: start over
    assert not watch.check(3.52)
    assert not any(watch.check(3.52 + k * period) for k in range(1, 26))
    assert watch.check(3.52 + 26 * period)
    with pytest.raises(ValueError, match="command_timeout must be > 0"):
        Watchdog(0.0, period, 0.0, "command_timeout")


def test_a_segment_names_gains_of_their_own_type_only():
    """`segment_gains`: a JSON object of gain names; an integer does for a float gain, a bool
    for nothing but a bool gain; anything else is refused by name."""
    from irb1200_control.laws import named_gains

    assert named_gains('{"law": "hybrid", "kp": 400, "torque_joints": 6, "rate_feedforward": true}') == {
        "law": "hybrid", "kp": 400.0, "torque_joints": 6, "rate_feedforward": True}
    assert isinstance(named_gains('{"kp": 400}')["kp"], float)
    for bad, reason in (('{"kq": 1}', "'kq' is no gain"), ('{"kp": "stiff"}', "kp must be of type float"),
                        ('{"kp": true}', "kp must be of type float"), ('{"torque_joints": 6.0}', "must be of type int"),
                        ('{"rate_feedforward": 1}', "must be of type bool"), ('["kp"]', "JSON object"),
                        ("{", "not JSON")):
        with pytest.raises(ValueError, match=reason):
            named_gains(bad)


def test_the_heaviest_load_polishes_within_the_band_from_the_missions_own_approach():
    """The config's 5 kg load (the arm's payload limit) through the mission's own polish
    segments (approach, sweep, retract), the controller carrying it, in closed loop through
    the 0.1 deg encoders, started a hair off the plan (0.08 deg on joint 2, where the encoder
    steps fall differently): the first contact stays within the 0.5 N band above the 5 N
    target. The approach's effort goes on into the contact averaged over the force ramp:
    averaged over the damping's 25 ms, the last kick an encoder step gave the distance
    feedback went on pressing it in (5.8 N here)."""
    from irb1200_control.laws import default_gains
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.planning import Planner
    from irb1200_tasks.tasks import Context, Move, Observation, dry_run

    planner = Planner(Robot())
    moves = [a for a in dry_run(Context(planner, parse_goal("mission"), np.zeros(6)), Observation(0, np.zeros(6)))
             if isinstance(a, Move) and a.label.startswith("polish/")]
    assert [m.label for m in moves] == ["polish/approach", "polish/sweep", "polish/retract"]
    heavy = planner.robot.params.payload.example_load("heavy")
    plant_robot, ctrl_robot = Robot(), Robot()
    plant_robot.attach_load(heavy)
    ctrl_robot.attach_load(heavy)
    plant = Plant(plant_robot, DT)
    plant.contact = PulleyContact(plant_robot)
    plant.reset(moves[0].traj.q[0] + np.radians([0.0, 0.08, 0.0, 0.0, 0.0, 0.0]))
    plant.holding = True
    ctrl = JointController(ctrl_robot, DT)
    gains = default_gains(ctrl_robot.params)
    forces = {}
    for move in moves:
        ctrl.set_reference(Reference(plant.tick, move.traj.q, move.traj.qd, move.traj.qdd, gains.with_(**move.gains)))
        forces[move.label] = []
        run_closed_loop(plant, Quantizer(STEP), ctrl, lambda p, y, c, f=forces[move.label]: f.append(
            p.contact.normal_force))
    target = planner.robot.params.tasks.polish.force
    print(f"\n5 kg: first-contact peak {max(forces['polish/sweep']):.3f} N")
    assert max(forces["polish/sweep"]) <= target + 0.5
    assert not any(forces["polish/approach"]) and not any(forces["polish/retract"])


def test_the_lowpass_estimator_is_eq_27_then_a_backward_difference_on_numbers():
    """x_f,n = tau/(tau+ts) x_f,n-1 + ts/(tau+ts) x_n on a unit step with tau = 10 ts: the
    filtered angle is 1 - (10/11)^n, its speed the backward difference of that over ts."""
    ts, tau = 1e-3, 1e-2
    est = LowPassDifferentiator(1, ts, tau)
    q, v = est.update(np.zeros(1))
    assert q[0] == 0.0 and v[0] == 0.0  # the first sample starts it, at rest
    q, v = est.update(np.ones(1))
    assert q[0] == pytest.approx(1 / 11, rel=1e-12)  # ts/(tau+ts) of the step
    assert v[0] == pytest.approx(1000 / 11, rel=1e-9)
    previous = q[0]
    for n in range(2, 60):
        q, v = est.update(np.ones(1))
        assert q[0] == pytest.approx(1 - (10 / 11) ** n, rel=1e-12)
        assert v[0] == pytest.approx((q[0] - previous) / ts, rel=1e-9)
        previous = q[0]


def test_the_lowpass_time_constant_is_one_over_the_bandwidth():
    est = make_estimator("lowpass", 2, DT, 100.0)  # tau = 10 ms = 10 ticks
    est.update(np.zeros(2))
    q, _ = est.update(np.array([1.0, -2.0]))
    np.testing.assert_allclose(q, np.array([1.0, -2.0]) / 11, rtol=1e-12)


@pytest.mark.parametrize("kind", ["lowpass", "observer"])
def test_an_estimator_started_again_starts_at_rest_on_the_angle(kind):
    """After a gap in the ticks (JointController.observe) the next sample starts the estimate
    anew, at rest, whatever speed it had."""
    est = make_estimator(kind, 1, DT, 150.0)
    est.update(np.zeros(1), np.zeros(1), np.zeros(1))
    for k in range(1, 20):  # a ramp at 1 rad/s, the prediction told
        q, v = est.update(np.array([k * DT]), est.q + est.v * DT, est.v.copy())
    assert v[0] > 0.5
    est.started = False
    q, v = est.update(np.array([0.3]), np.array([9.0]), np.array([9.0]))
    assert q[0] == 0.3 and v[0] == 0.0


def test_the_closed_loop_runs_each_tick_of_the_reference_on_the_encoders_angles(robot):
    q0 = np.array([0.12341, -0.32172, 0.27713, 0.05131, 0.44417, -0.20293])  # between encoder steps
    plant = Plant(robot, DT)
    plant.reset(q0)
    controller = JointController(robot, DT)
    q = np.tile(q0, (25, 1))
    controller.set_reference(Reference(0, q, np.zeros_like(q), np.zeros_like(q), Gains(law="torque")))
    seen = []
    ticks = run_closed_loop(plant, Quantizer(STEP), controller, lambda p, y, cmd: seen.append((p.q.copy(), y.copy())))
    assert ticks == 25 == len(seen) == plant.tick  # the reference's first tick to its last, both run
    for q, y in seen:
        np.testing.assert_allclose(y, np.round(q / STEP) * STEP, rtol=0, atol=1e-15)  # what the encoders read
        assert np.abs(y - q).max() > 1e-6

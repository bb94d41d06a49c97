"""Contracts of the pure cores (no rclpy) that the mutation test (bench/mutation.py) found
unguarded: each test here catches at least one fault of its FAULTS list that the other unit
tests let through. They check the physics or the documented contract on numbers (a limit
enforced at the limit, the eq.-27 low-pass filter's own step response, a bound that holds for
every point, a figure computed against the truth), fast and without ROS."""

from __future__ import annotations

import json
import math
import re
import struct
import time

import numpy as np
import pinocchio as pin
import pytest
from irb1200_bag.message_definitions import message_definition, type_hash
from irb1200_bag.metadata import BagInfo, TopicInfo
from irb1200_bag.qos import replay_qos, request_qos
from irb1200_bag.recovery import recover
from irb1200_bag.writer import CHUNK_SIZE, COMPRESSIONS, MESSAGE_RECORD_OVERHEAD, BagWriter, McapFile
from irb1200_control.encoder import Quantizer
from irb1200_control.laws import Gains, JointController, Reference
from irb1200_control.loop import run_closed_loop
from irb1200_control.plant import Command, CommandError, Plant
from irb1200_control.state_estimation import LowPassDifferentiator, make_estimator
from irb1200_description import trajectory as tr
from irb1200_description.frames import compose, quaternion, rpy_matrix
from irb1200_description.kinematics import rotx, rotz
from irb1200_description.load import LOAD_KEYS, Load
from irb1200_description.model import PAYLOAD_JOINT, Robot
from irb1200_description.params import Primitive
from irb1200_plumbing import cdr
from irb1200_report import metrics
from irb1200_report.page import Table, html_table, load_table, payload_table, segment_table
from irb1200_tasks import tasks
from irb1200_tasks.planning import PlanError, Planner
from irb1200_tasks.poses import TASK_POSES, report

DT = 1e-3  # the lockstep tick, s
STEP = math.radians(0.1)  # the encoders' resolution


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def planner(robot) -> Planner:
    return Planner(robot)


def _roty(t: float) -> np.ndarray:
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _pose(R: np.ndarray, p) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, p
    return T


# -- irb1200_description: params.py --------------------------------------------------------


def _cylinder_rims(prim: Primitive, count: int = 64) -> np.ndarray:
    """Points on both rims of a cylinder primitive, in its body's frame."""
    radius, length = prim.size
    angles = np.linspace(0.0, 2 * np.pi, count, endpoint=False)
    local = [[radius * math.cos(a), radius * math.sin(a), z, 1.0] for a in angles for z in (-length / 2, length / 2)]
    return (prim.pose @ np.array(local).T).T[:, :3]


@pytest.mark.parametrize("radius, start, end", [
    (0.1, (0.0, 0.0, 0.0), (0.0, 0.0, 1.0)),  # a long rod from the origin: its far rim is the farthest
    (0.3, (0.2, -0.1, 0.05), (0.2, 0.1, 0.05)),  # a short wide disc off the origin
])
def test_a_cylinders_bounding_radius_bounds_every_point_of_it(radius, start, end):
    """The collision levers rest on it: no point of the body may lie farther out."""
    prim = Primitive.cylinder("c", radius, start, end)
    assert np.linalg.norm(_cylinder_rims(prim), axis=1).max() <= prim.bounding_radius() + 1e-12


@pytest.mark.parametrize("radius, end", [(0.0, (0.0, 0.0, 1.0)), (0.1, (0.1, 0.2, 0.3))])
def test_a_cylinder_without_radius_or_length_is_refused(radius, end):
    with pytest.raises(ValueError, match="positive radius and length"):
        Primitive.cylinder("c", radius, (0.1, 0.2, 0.3), end)


# -- irb1200_description: model.py ---------------------------------------------------------


@pytest.mark.parametrize("mass", [-1e-3, -0.5])
def test_a_negative_payload_mass_is_refused(robot, mass):
    with pytest.raises(ValueError, match="payload mass"):
        robot.attach_payload(mass)
    assert robot.payload_mass == 0.0
    robot.attach_payload(0.0)  # no payload at all is a payload of 0 kg
    robot.detach_payload()


def test_a_point_of_a_body_moves_no_farther_per_radian_of_its_own_joint_than_its_lever(robot):
    """levers(body, reach): the body's own joint moves a point within `reach` of its origin by up
    to `reach` per radian (no chain lies between them); a point of link 6 `reach` off joint 6's
    axis moves exactly that much."""
    reach = 0.25
    lever = robot.levers(PAYLOAD_JOINT, reach)[PAYLOAD_JOINT - 1]
    rng = np.random.default_rng(3)
    for _ in range(5):
        pin.forwardKinematics(robot.model, robot.data, rng.uniform(robot.params.robot.q_min, robot.params.robot.q_max))
        joint = robot.data.oMi[PAYLOAD_JOINT]
        point = joint.act(np.array([reach, 0.0, 0.0]))  # in link 6, off the joint's z axis
        speed = np.linalg.norm(np.cross(joint.rotation[:, 2], point - joint.translation))  # m per rad of joint 6
        assert speed == pytest.approx(reach)
        assert speed <= lever + 1e-12


def test_the_energy_changes_at_the_power_the_joint_torques_put_in(robot):
    """dE/dt = qd . tau along the dynamics, with gravity (kinetic and potential energy trade)."""
    rng = np.random.default_rng(8)
    q, qd, tau = rng.uniform(-1.0, 1.0, 6), rng.uniform(-2.0, 2.0, 6), rng.uniform(-30.0, 30.0, 6)
    qdd = robot.accel(q, qd, tau)
    h = 1e-6  # s: the truncation error goes as h^2, the rounding as 1/h

    def energy(s: float) -> float:  # at time s h along the motion (to second order)
        return robot.energy(q + s * h * qd + 0.5 * (s * h) ** 2 * qdd, qd + s * h * qdd)

    assert (energy(1.0) - energy(-1.0)) / (2 * h) == pytest.approx(qd @ tau, rel=1e-6, abs=1e-6)


# -- irb1200_description: frames.py --------------------------------------------------------


@pytest.mark.parametrize("roll, pitch, yaw", [(0.3, -0.7, 1.9), (-2.0, 0.4, -0.6), (0.0, 1.2, 0.0)])
def test_urdf_rpy_is_yaw_about_z_after_pitch_about_y_after_roll_about_x(roll, pitch, yaw):
    np.testing.assert_allclose(rpy_matrix(roll, pitch, yaw), rotz(yaw) @ _roty(pitch) @ rotx(roll), atol=1e-15)


def test_compose_gives_the_target_frames_pose_in_the_source_frame():
    """A tree world -> a -> b, world -> c: a point given in b, seen from c, is where the chain of
    transforms puts it (the pose of b in c maps b's coordinates to c's)."""
    T_wa = _pose(rotz(0.7) @ rotx(0.3), [0.5, -0.2, 0.1])
    T_ab = _pose(rotx(-1.1), [0.0, 0.3, 0.4])
    T_wc = _pose(_roty(0.9), [-0.4, 0.6, 0.2])
    tf = [(parent, child, tuple(T[:3, 3]), quaternion(T[:3, :3]))
          for parent, child, T in (("world", "a", T_wa), ("a", "b", T_ab), ("world", "c", T_wc))]
    point_in_b = np.array([0.1, -0.3, 0.25, 1.0])
    point_in_c = np.linalg.inv(T_wc) @ T_wa @ T_ab @ point_in_b
    np.testing.assert_allclose(compose(tf, "c", "b") @ point_in_b, point_in_c, atol=1e-12)
    np.testing.assert_allclose(compose(tf, "a", "b"), T_ab, atol=1e-12)
    np.testing.assert_allclose(compose(tf, "b", "world"), np.linalg.inv(T_wa @ T_ab), atol=1e-12)


# -- irb1200_control: state_estimation.py --------------------------------------------------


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


# -- irb1200_control: cdr.py ---------------------------------------------------------------


def test_a_joint_state_of_a_known_length_whose_arrays_split_otherwise_is_read_as_written():
    """read_joint_state keeps the layout of the last JointState of each length: another of that
    length with other array lengths (a bad command: 4 velocities, 2 efforts for 6 joints) is
    read as it is, so that the plant sees what is wrong with it."""
    head = cdr.joint_state_head([f"joint_{i}" for i in range(1, 7)])

    def arrays_of(counts):
        return [[float(10 * k + i) for i in range(n)] for k, n in enumerate(counts)]

    splits = ((6, 3, 3), (6, 4, 2), (6, 2, 4))
    messages = {counts: cdr.write_joint_state(7, head, *arrays_of(counts)) for counts in splits}
    assert len({len(data) for data in messages.values()}) == 1
    for _ in range(2):
        for counts, data in messages.items():
            stamp, _, *arrays = cdr.read_joint_state(data, head)
            assert stamp == 7 and [list(a) for a in arrays] == arrays_of(counts)
            with pytest.raises(CommandError, match="values for 6 joints"):
                Command.from_arrays(6, *arrays)


# -- irb1200_control: loop.py --------------------------------------------------------------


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


# -- irb1200_tasks: planning.py ------------------------------------------------------------


def _constant(planner: Planner, q: np.ndarray, qd: np.ndarray) -> tr.JointTrajectory:
    t = tr.sample_times(0.01, planner.rate)
    return tr.JointTrajectory(t, np.tile(q, (len(t), 1)), np.tile(qd, (len(t), 1)), np.zeros((len(t), 6)))


@pytest.mark.parametrize("joint", [1, 5])
def test_a_plan_may_reach_a_joint_limit_but_not_pass_it(planner, joint):
    r = planner.r
    for bound, beyond in ((r.q_max, 1e-6), (r.q_min, -1e-6)):
        q = np.zeros(6)
        q[joint] = bound[joint]
        planner.check(_constant(planner, q, np.zeros(6)), "at the limit")
        q[joint] += beyond
        with pytest.raises(PlanError, match=f"joint {joint + 1} would leave its limits"):
            planner.check(_constant(planner, q, np.zeros(6)), "beyond")


def test_a_plan_keeps_its_speeds_within_the_margin_of_the_limits(planner):
    r = planner.r
    assert planner.margin < 1.0
    qd = np.zeros(6)
    qd[2] = 0.999 * planner.margin * r.v_max[2]
    planner.check(_constant(planner, np.zeros(6), qd), "within")
    qd[2] = 0.5 * (1.0 + planner.margin) * r.v_max[2]  # past the margin, still below the limit
    with pytest.raises(PlanError, match="joint 3 would need"):
        planner.check(_constant(planner, np.zeros(6), qd), "past the margin")


def test_the_identification_motion_is_the_best_conditioned_of_the_candidates_it_tried(robot):
    """Planner.identification: of its seeded candidates that stay within the limits, the one
    whose stacked payload regressor has the smallest condition number (here of 4)."""
    planner = Planner(robot)
    planner.identify = {**planner.identify, "candidates": 4}
    tried, condition = [], planner.regressor_condition

    def recorded(traj) -> float:
        tried.append(condition(traj))
        return tried[-1]

    planner.regressor_condition = recorded
    traj, cond = planner.identification(np.radians(np.asarray(planner.identify["pose_deg"], dtype=float)))
    assert len(set(tried)) >= 2
    assert cond == min(tried) == condition(traj)


# -- irb1200_tasks: tasks.py ---------------------------------------------------------------


@pytest.mark.parametrize("key", ["duration", "rate_gain", "kp", "kd"])
def test_number_options_take_their_bounds_and_nothing_beyond(key):
    lo, hi = tasks.NUMBER_OPTIONS[key]
    for value in (lo, hi):
        assert tasks.parse_goal(json.dumps({"task": "home", key: value})).options[key] == value
    for value in (lo * (1 - 1e-6), hi * (1 + 1e-6)):
        with pytest.raises(tasks.GoalError, match="outside"):
            tasks.parse_goal(json.dumps({"task": "home", key: value}))


def test_a_payload_mass_goes_up_to_the_maximum_and_no_further():
    for mass in (0.0, tasks.MAX_PAYLOAD):
        assert tasks.parse_goal(json.dumps({"task": "pick", "payload": mass})).options["payload"] == mass
    for mass in (tasks.MAX_PAYLOAD + 0.01, -0.01):
        with pytest.raises(tasks.GoalError, match="outside"):
            tasks.parse_goal(json.dumps({"task": "pick", "payload": mass}))


def test_a_pose_goal_needs_a_unit_quaternion_to_a_thousandth():
    def goal(norm: float) -> str:
        return json.dumps({"task": "move", "pose": {"position": [0.4, 0.0, 0.5], "orientation": [0.0, norm, 0.0, 0.0]}})

    assert tasks.parse_goal(goal(1.0009)).options["pose"][1] == (0.0, 1.0, 0.0, 0.0)  # normalized
    for norm in (1.002, 0.998):
        with pytest.raises(tasks.GoalError, match="unit quaternion"):
            tasks.parse_goal(goal(norm))


@pytest.mark.parametrize("position_error, angle_error", [(0.0, 2.0), (2.0, 0.0)])
def test_the_gripper_stays_open_when_either_grip_tolerance_is_broken(planner, position_error, angle_error):
    """pick: the tool must be within grip_tolerance of g_pick in position and in orientation
    before the gripper closes; twice either tolerance (the other one met) fails the task."""
    ctx = tasks.Context(planner, tasks.Goal("pick"), np.zeros(6))
    ctx.plan = lambda *args: None  # only the decision to close is tested here
    ctx.move = lambda *args, **kwargs: "move"
    q_pick = planner.robot.ikine(planner.poses["pick"], np.zeros(6))
    T = planner.robot.kin.fkine(q_pick)
    T[:3, 3] += position_error * ctx.grip_position * T[:3, 0]  # along the tool's x axis
    q = planner.robot.ikine(T, q_pick)
    q[5] += angle_error * ctx.grip_angle  # joint 6 turns the tool about its own z axis: no shift
    dp, da = planner.pose_error(q, planner.poses["pick"])
    assert dp == pytest.approx(position_error * ctx.grip_position, abs=1e-9)
    assert da == pytest.approx(angle_error * ctx.grip_angle, abs=1e-9)
    for at, then in ((q, None), (q_pick, tasks.Grip(True))):
        task = tasks.pick(ctx, tasks.Observation(0, np.zeros(6)))
        assert next(task) == tasks.Grip(False)
        assert task.send(tasks.Observation(0, np.zeros(6))) == "move"
        if then is None:
            with pytest.raises(tasks.TaskFailed, match="gripper left open"):
                task.send(tasks.Observation(100, at))
        else:
            assert task.send(tasks.Observation(100, at)) == then  # within both: it closes


# -- irb1200_tasks: poses.py ---------------------------------------------------------------


def test_the_poses_report_gives_each_poses_nearest_solution_and_how_many_are_within_the_limits(robot):
    blocks = report(robot).split("\n\n")[1:]
    assert len(blocks) == len(TASK_POSES)
    for name, block in zip(TASK_POSES, blocks, strict=True):
        T = robot.params.pose(name)
        assert block.startswith(f"{name}: target")
        counts = re.search(r"(\d+) closed-form solutions, (\d+) within the joint limits", block)
        solutions = robot.kin.ikine_all(T)
        inside = [q for q in solutions if robot.kin.nearest_equivalent(q, np.zeros(6)) is not None]
        assert (int(counts[1]), int(counts[2])) == (len(solutions), len(inside))
        q = robot.ikine(T, np.zeros(6))  # the nearest solution within the limits
        rad = [float(x) for x in re.search(r"\(rad\): \[([^\]]*)\]", block)[1].split(",")]
        deg = [float(x) for x in re.search(r"\(deg\): \[([^\]]*)\]", block)[1].split(",")]
        np.testing.assert_allclose(rad, q, atol=5e-5)
        np.testing.assert_allclose(deg, np.degrees(q), atol=0.05)


# -- irb1200_bag: qos.py, writer.py, recovery.py -------------------------------------------

FLOAT64 = "std_msgs/msg/Float64"


def _offer(reliability: str, durability: str) -> dict:
    return {"reliability": reliability, "durability": durability}


def _float64(x: float) -> bytes:
    return b"\x00\x01\x00\x00" + struct.pack("<d", x)  # a std_msgs/Float64 in CDR


def _chunk_sizes(path) -> list[int]:
    """How many messages each chunk of a finalized MCAP file holds, in file order (the messages
    here are logged 1 ns apart: a chunk's first and last log time count them)."""
    from mcap.reader import SeekingReader

    with open(path, "rb") as stream:
        chunks = SeekingReader(stream).get_summary().chunk_indexes
    return [c.message_end_time - c.message_start_time + 1 for c in sorted(chunks, key=lambda c: c.chunk_start_offset)]


class _Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def test_qos_asked_for_and_replayed_follow_rosbag2s_rules_with_no_or_mixed_offers():
    assert request_qos([]) == ("best_effort", "volatile")  # nobody offers yet: match anyone
    assert request_qos([_offer("reliable", "transient_local")] * 2) == ("reliable", "transient_local")
    mixed = [_offer("best_effort", "volatile"), _offer("reliable", "transient_local")]
    assert request_qos(mixed) == ("best_effort", "volatile")
    for offers in (mixed, mixed[::-1]):
        assert replay_qos(offers) == ("reliable", "volatile")  # rosbag2's default, neither offer
    assert replay_qos([_offer("best_effort", "transient_local")] * 3) == ("best_effort", "transient_local")


def test_a_chunk_closes_chunk_period_s_after_its_first_message(tmp_path):
    """Crash safety (docs/design.md §7): a chunk goes to the OS at most chunk_period_s after its
    first message, however often messages come (exactly at the period counts)."""
    clock = _Clock()
    writer = BagWriter(tmp_path / "b", compression="none", chunk_period_s=2.0, clock=clock)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(7):  # a message every 0.5 s, the flush check after each
        clock.now = 0.5 * k
        writer.write(channel, 1_000_000_000 + k, _float64(k))
        writer.maybe_flush()
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [5, 2]  # 0 to 2.0 s, then the rest at close


def test_a_chunk_closes_when_it_reaches_chunk_size_bytes(tmp_path):
    size = len(_float64(0.0)) + MESSAGE_RECORD_OVERHEAD
    writer = BagWriter(tmp_path / "b", compression="none", chunk_size=2 * size, clock=_Clock())
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(5):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    assert _chunk_sizes(tmp_path / "b" / "b_0.mcap") == [2, 2, 1]


def test_recover_adds_up_a_topics_messages_over_the_bags_files(tmp_path):
    path = tmp_path / "two"
    writer = BagWriter(path)
    channel = writer.add_topic("/x", FLOAT64, [])
    for k in range(3):
        writer.write(channel, 1_000_000_000 + k, _float64(k))
    writer.close()
    second = McapFile(path / "two_1.mcap", COMPRESSIONS["zstd"], CHUNK_SIZE, 1.0, time.monotonic)
    topic = TopicInfo("/x", FLOAT64, [], type_hash(FLOAT64))
    channel = second.add_channel(topic, "ros2msg", message_definition(FLOAT64).encode(),
                                 {"offered_qos_profiles": "", "topic_type_hash": topic.type_description_hash})
    for k in range(4):
        second.write(channel, 2_000_000_000 + k, _float64(k))
    second.close(BagInfo(path, [second.info()], [topic]))
    info = recover(path)
    assert [(t.name, t.message_count) for t in info.topics] == [("/x", 7)]
    assert info.message_count == 7 and [f.message_count for f in info.files] == [3, 4]


# -- irb1200_report: metrics.py ------------------------------------------------------------


class _Segment:
    """What metrics reads of irb1200_report.run.Segment."""

    def __init__(self, start: int, q: np.ndarray):
        self.label, self.law, self.start, self.q, self.allowed = "seg", "torque", start, q, ()

    @property
    def end(self) -> int:
        return self.start + len(self.q) - 1


class _Run:
    """What metrics reads of irb1200_report.run.Run: the joint states of every tick."""

    def __init__(self, dt: float, ticks: np.ndarray, q: np.ndarray):
        self.dt, self.ticks, self.q = dt, ticks, q

    def states_between(self, start: int, end: int):
        sel = (self.ticks >= start) & (self.ticks <= end)
        return self.ticks[sel], self.q[sel]


def test_tracking_compares_each_tick_with_its_own_reference_sample_after_the_skip():
    start, n = 400, 300
    reference = np.outer(np.arange(n) * DT, np.arange(1, 7))  # every joint moving, each at its own speed
    errors_deg = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]
    q = np.zeros((1000, 6))
    q[start:start + n] = reference + np.radians(errors_deg)  # a constant error
    run = _Run(DT, np.arange(1000), q)
    for skip, samples in ((0.0, n), (0.05, n - 50)):
        figures = metrics.tracking(run, _Segment(start, reference), skip)
        assert figures["samples"] == samples
        np.testing.assert_allclose(figures["rms_deg"], errors_deg, atol=1e-5)
        np.testing.assert_allclose(figures["max_deg"], errors_deg, atol=1e-5)


def test_the_polishing_force_figures_start_0_3_s_after_first_contact(monkeypatch):
    """polish_metrics: the force figures leave out the contact's first 0.3 s (the impact) and the
    final ramp-down; the peak is the whole sweep's."""
    t = np.arange(3000) * DT
    force = np.where(t < 0.5, 0.0, 10.0)
    force[(t >= 0.5) & (t < 0.75)] = 25.0  # the impact, within 0.3 s of the first contact
    force[t > 2.85] = 3.0  # the ramp-down, within the last `ramp`
    series = {"t": t, "force": force, "angle_deg": np.zeros_like(t), "radius": np.full_like(t, 0.1),
              "target_force": 10.0, "target_radius": 0.1, "ramp": 0.2}
    monkeypatch.setattr(metrics, "polish_series", lambda run: series)
    figures = metrics.polish_metrics(None)
    assert figures["first_contact_s"] == 0.5
    assert figures["force_min_n"] == figures["force_max_n"] == 10.0 and figures["force_rms_error_n"] == 0.0
    assert figures["force_peak_n"] == 25.0


def test_the_load_comparison_gives_errors_relative_to_the_truth():
    truth = Load(2.0, np.array([0.0, 0.0, 0.05]), np.diag([0.002, 0.003, 0.004]))
    found = Load(2.2, np.array([0.001, 0.0, 0.05]), np.diag([0.0021, 0.003, 0.0038]))
    figures = metrics.load_comparison(found.named(), truth)
    assert figures["mass_error_pct"] == pytest.approx(10.0)
    np.testing.assert_allclose(figures["com_error_mm"], [1.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(figures["moment_error_pct"], [5.0, 0.0, -5.0], atol=1e-9)


def test_the_payload_estimate_is_the_last_one_that_succeeded():
    statuses = [
        {"task": "estimate_payload", "state": "succeeded", "mass": 1.9, "mass_std": 0.02},
        {"task": "identify_load", "state": "succeeded", "mass": 2.01, "mass_std": 0.01},
        {"task": "identify_load", "state": "failed", "mass": 7.0, "mass_std": 3.0},
        {"task": "mission", "state": "succeeded", "mass": 9.0},
    ]
    assert metrics.payload_estimate(statuses) == (2.01, 0.01)
    assert metrics.payload_estimate(statuses[2:]) is None


# -- irb1200_report: page.py ---------------------------------------------------------------


def test_the_payload_table_gives_the_two_sigma_interval():
    table = payload_table([{"task": "identify_load", "state": "succeeded", "mass": 2.0, "mass_std": 0.01}])
    assert table.rows == [["estimated mass ± standard error", "2.0000 ± 0.0100 kg"],
                          ["± 2σ interval (≈ 95 %)", "1.9800 … 2.0200 kg"]]


def test_the_load_table_gives_the_mass_in_kg_the_com_in_mm_and_the_inertia_in_g_m2():
    found = Load(2.0, np.array([0.001, -0.002, 0.05]), np.diag([0.002, 0.003, 0.004])).named()
    found.update({key + "_std": 0.5 * abs(value) for key, value in found.items()})
    rows = {row[0]: row[1:] for row in load_table({"load": {"identified": found}}).rows}
    assert list(rows) == list(LOAD_KEYS)
    assert rows["mass"] == ["2.0000 ± 1.0000", "not recorded", "kg"]
    assert rows["com_z"] == ["50.0000 ± 25.0000", "not recorded", "mm"]
    assert rows["izz"] == ["4.0000 ± 2.0000", "not recorded", "g m²"]


def test_the_segment_table_lists_joints_1_to_3_each_in_its_own_column():
    seg = {"label": "pick", "law": "torque", "start_s": 0.0, "duration_s": 2.0,
           "tracking": {"samples": 2001, "rms_deg": [0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
                        "max_deg": [1.1, 1.2, 1.3, 1.4, 1.5, 1.6]}}
    table = segment_table({"segments": [seg]})
    row = dict(zip(table.header, table.rows[0], strict=True))
    assert [row[f"RMS θ{i} (deg)"] for i in (1, 2, 3)] == ["0.1000", "0.2000", "0.3000"]
    assert [row[f"max θ{i} (deg)"] for i in (1, 2, 3)] == ["1.1000", "1.2000", "1.3000"]


def test_html_tables_escape_what_they_show():
    page = html_table(Table(["a<b"], [["<script>x & y</script>"]], ["l"]))
    assert "<script>" not in page
    assert '<th class="l">a&lt;b</th>' in page
    assert '<td class="l">&lt;script&gt;x &amp; y&lt;/script&gt;</td>' in page

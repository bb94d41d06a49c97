"""The lockstep graph end to end: `irb1200 mission` starts every node as its own process
(or all in one), records a bag, and the bag is checked against the task figures."""

from __future__ import annotations

import functools
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import EXAMPLE_LOADS, MISSIONS
from irb1200_bag.reader import Bag
from irb1200_description import params as params_mod
from irb1200_description.kinematics import Kinematics
from irb1200_description.load import Load
from irb1200_report.metrics import metrics as run_metrics
from irb1200_report.metrics import tracking
from irb1200_report.run import load_run as read_run

pytestmark = pytest.mark.ros
IRB1200 = str(Path(sys.executable).parent / "irb1200")
P = params_mod.load()
KIN = Kinematics(P.robot)
load_run = functools.cache(read_run)  # each mission's bag read once per session; tests only read the runs
_METRICS: dict[int, dict] = {}


def metrics(run) -> dict:
    """The report's metrics of a run, computed once per run (the clearance traces every tick)."""
    if id(run) not in _METRICS:
        _METRICS[id(run)] = run_metrics(run)
    return _METRICS[id(run)]


@pytest.mark.parametrize("controller", ["angle", "rate", "torque"])
def test_grip_pose(missions, controller):
    """The angle law meets the planned joints exactly, so the grip pose is the IK's to rounding.
    The feedback laws settle within half an encoder step per joint, which at the pick pose
    bounds the tool's error by sum_j |J_v,j| 0.05 deg = 1.36 mm and 6 x 0.05 deg: looser than
    the pick task's own tolerance (1 mm, 0.5 deg), which a succeeded mission has met."""
    m = metrics(load_run(missions[controller]))
    if controller == "angle":
        assert m["grip"]["position_error_mm"] <= 1e-6 and m["grip"]["angle_error_deg"] <= 1e-6
    else:
        assert m["grip"]["position_error_mm"] <= 1.0 and m["grip"]["angle_error_deg"] <= 0.5


def _laser_poses(run):
    segs = {s.label: s for s in run.segments}
    start, end = segs["laser/stroke"].start, segs["laser/return"].end
    _, q = run.states_between(start, end)
    return np.array([KIN.fkine(qk) for qk in q]), segs["laser/stroke"].end - start


@pytest.mark.parametrize("controller", ["angle", "rate", "torque"])
def test_laser_sweep(missions, controller):
    run = load_run(missions[controller])
    poses, turn_index = _laser_poses(run)
    p = poses[:, :3, 3]
    assert np.abs(p[:, 0] - 0.32).max() <= 1e-3, f"x off by {np.abs(p[:, 0] - 0.32).max() * 1e3:.2f} mm"
    assert np.abs(p[:, 2] - 0.60).max() <= 1e-3, f"z off by {np.abs(p[:, 2] - 0.60).max() * 1e3:.2f} mm"
    assert abs(p[:, 1].min() - 0.28) <= 1e-3, f"stroke reaches y = {p[:, 1].min():.4f}"
    # the workpiece's turn about its own axis (tool z), unwrapped sample by sample
    R0 = poses[0, :3, :3]
    twist = np.unwrap([math.atan2(*(R0.T @ T[:3, :3])[[1, 0], 0]) for T in poses])
    turned = math.degrees(twist[turn_index] - twist[0])
    back = math.degrees(twist[-1] - twist[0])
    assert abs(abs(turned) - 360.0) <= 0.5, f"turned {turned:.2f} deg"
    assert abs(back) <= 0.5, f"came back to {back:.2f} deg"


def test_encoder_output_is_quantized_truth(missions):
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    bag = Bag(missions["torque"])
    truth, enc = {}, {}
    for topic, _, data in bag.messages(["/joint_states", "/encoder/joint_states"]):
        msg = deserialize_message(data, JointState)
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        (truth if topic == "/joint_states" else enc)[key] = np.array(msg.position)
    assert truth.keys() == enc.keys()
    step = math.radians(0.1)
    for key, y in enc.items():
        assert np.abs(y - truth[key]).max() <= step / 2 + 1e-12
        np.testing.assert_allclose(y / step, np.round(y / step), atol=1e-9)


LOCKSTEP = ("/joint_states", "/encoder/joint_states", "/joint_commands", "/ft_sensor/wrench")


def lockstep_records(bag: Path) -> dict[str, list[tuple[int, bytes]]]:
    records = {topic: [] for topic in LOCKSTEP}
    for topic, log_time, data in Bag(bag).messages(LOCKSTEP):
        records[topic].append((log_time, data))
    return records


def test_runs_are_bit_identical(missions):
    """The same mission as separate processes alone, and twice in one process each, both at
    once on two ROS domains: the same lockstep streams, byte for byte and with the same log
    times (no cross-talk; the in-process recorder writes what DDS carries), the same statuses."""
    first = lockstep_records(missions["torque"])
    ticks = len(load_run(missions["torque"]).ticks)
    assert len(first["/joint_states"]) == ticks  # one state per tick
    assert lockstep_records(missions["torque_inprocess"]) == first
    assert lockstep_records(missions["torque_twin"]) == first
    statuses = load_run(missions["torque"]).statuses
    assert load_run(missions["torque_inprocess"]).statuses == statuses
    assert load_run(missions["torque_twin"]).statuses == statuses
    assert sum(s["task"] == "mission" and s["state"] == "succeeded" for s in statuses) == 1


@pytest.mark.parametrize("name", ["torque", "torque_inprocess"])
def test_log_times_are_header_stamps_and_clock_follows_every_tenth_tick(missions, name):
    """docs/design.md §5/§7: the bag's log time of a stamped message is its stamp; /clock comes every
    clock_period (10) ticks and on the ticks where the plant pauses, never for a tick twice."""
    from irb1200_plumbing.cdr import leading_stamp_ns

    records = lockstep_records(missions[name])
    for topic, messages in records.items():
        assert all(t == leading_stamp_ns(data) for t, data in messages), topic
    clock = [t for _, t, _ in Bag(missions[name]).messages(["/clock"])]
    state_ticks = [t // 1_000_000 for t, _ in records["/joint_states"]]
    assert clock == sorted(set(clock)), "a tick's /clock twice, or out of order"
    ticks = {t // 1_000_000 for t in clock}
    pauses = pause_ticks(missions[name])
    assert pauses, "the mission never paused: the test proves nothing about pause ticks"
    assert {t for t in state_ticks if t % 10 == 0} <= ticks  # every tenth tick
    assert pauses <= ticks  # and every pause
    assert all(t % 10 == 0 or t in pauses for t in ticks)  # and nothing else


def pause_ticks(bag: Path) -> set[int]:
    """Ticks at which the plant said it paused (/plant/status)."""
    from diagnostic_msgs.msg import DiagnosticStatus
    from rclpy.serialization import deserialize_message

    ticks = set()
    for _, _, data in Bag(bag).messages(["/plant/status"]):
        msg = deserialize_message(data, DiagnosticStatus)
        if msg.message.startswith("paused"):
            ticks.add(int(next(kv.value for kv in msg.values if kv.key == "tick")))
    return ticks


def test_no_tick_skipped_or_doubled(missions):
    run = load_run(missions["torque"])
    np.testing.assert_array_equal(run.ticks, np.arange(len(run.ticks)))


def test_tracking_table(missions):
    """The analogue of the report's Fig. 6, 10, 13 (printed with -s), and the start-up figure."""
    print("\ncontroller segment                       RMS / max error after 50 ms (deg, joints 1-3)")
    for controller in ("angle", "rate", "torque"):
        for seg in metrics(load_run(missions[controller]))["segments"]:
            t = seg["tracking_after_50ms"]
            rms, worst = np.round(t["rms_deg"][:3], 3), np.round(t["max_deg"][:3], 3)
            print(f"{controller:10s} {seg['label']:30s} {rms} {worst}")
    # the figure asked of computed torque with quantized feedback: pick and laser <= 0.2 deg.
    # Not asked of the lift after the grip: like the identification motion it carries the
    # workpiece before the model knows it (measured 0.27 deg on joint 3)
    for seg in metrics(load_run(missions["torque"]))["segments"]:
        if seg["label"] in ("pick", "laser/approach", "laser/stroke", "laser/return"):
            assert max(seg["tracking_after_50ms"]["max_deg"]) <= 0.2, seg


def test_gains_set_on_the_controller_are_the_gains_the_mission_runs_with(missions):
    """`--set joint_controller.kp=400 --set joint_controller.kd=40` (the defaults: 2500, 100):
    where the model lacks the load it carries (the lift right after the grip, the mass
    excitation) the stiffness alone rejects the load's torque, and the error grows as 1/kp
    (6.25x in steady state; these short segments reach part of it). A quarter of the force
    loop's proportional gain (`force_kp=0.5`) rejects the belt's friction and the encoders'
    distance steps less: the polishing force's error grows."""
    def worst_joint_3(name: str) -> dict[str, float]:
        segments = run_metrics(read_run(missions[name]))["segments"]
        return {seg["label"]: seg["tracking_after_50ms"]["max_deg"][2] for seg in segments}

    default, soft = worst_joint_3("torque_inprocess"), worst_joint_3("soft_gains")
    for label in ("pick/lift", "identify_load/mass"):
        assert soft[label] >= 2.0 * default[label], (label, soft[label], default[label])
    polish = {name: run_metrics(read_run(missions[name]))["polish"]["force_rms_error_n"]
              for name in ("torque_inprocess", "soft_force")}
    assert polish["soft_force"] >= 2.0 * polish["torque_inprocess"], polish


def test_angle_law_tracks_exactly_and_the_rate_law_lags_by_speed_over_gain(missions):
    """Angle law: each tick's state is the position sent for it (the plant's position interface
    meets it), so the error is rounding once the segment's start is behind it: its first state
    is where the segment before (under torque or hybrid control) left the arm, and the first
    commands take that error up at the joints' speed limits (>= 240 deg/s: 2.4 deg in 10 ms).
    Rate law v = -k (q_enc - q_d): in steady state it lags
    by |qd_d| / k (a first-order lag, no overshoot), and it feeds back the encoder, which may be
    off by half a step (0.05 deg); what the segment before left decays as exp(-k t) (judged
    from 50 ms on)."""
    rate_gain = params_mod.load().tasks.rate_gain
    angle, rate = load_run(missions["angle"]), load_run(missions["rate"])
    angle_segments = [seg for seg in angle.segments if seg.law == "angle"]
    assert angle_segments
    for seg in angle_segments:
        assert max(tracking(angle, seg, skip=0.01)["max_deg"]) <= 1e-9, seg.label
    rate_segments = [seg for seg in rate.segments if seg.law == "rate"]
    assert rate_segments
    skip = 0.05
    for seg in rate_segments:
        k = float(rate_gain[seg.label.split("/")[0]])
        speed = np.abs(np.diff(seg.q, axis=0)).max(axis=0) / rate.dt
        # what the segment before left (a hybrid sweep's error, say) has decayed as exp(-k t)
        ticks, q = rate.states_between(seg.start, seg.start)
        left = np.degrees(np.abs(q[0] - seg.q[0])) * math.exp(-k * skip)
        bound = np.degrees(speed / k) + 0.05 + left
        worst = np.array(tracking(rate, seg, skip)["max_deg"])
        assert np.all(worst <= bound + 1e-9), (seg.label, worst, bound)


def payload_status(bag: Path) -> dict:
    statuses = load_run(bag).statuses
    return next(s for s in statuses if s["task"] == "identify_load" and s["state"] == "succeeded")


def true_load(name: str) -> Load:
    payload = params_mod.load().payload
    return payload.example_load(name) if name in EXAMPLE_LOADS else payload.load()


@pytest.mark.parametrize("name", ["torque", *EXAMPLE_LOADS])
def test_load_identified_from_the_encoders_in_the_mission(missions, name):
    """Issue 16's figures, from the real nodes (the truth given to the plant only): mass within
    0.5 %, every COM coordinate within 1 mm, each principal moment within 10 %; the identified
    load on /payload/inertia (tool0, latched) is the one the task reported."""
    truth = true_load(name)
    status = payload_status(missions[name])
    values = status["load"]
    found = Load.from_named(values)
    moments, true_moments = found.principal_moments(), truth.principal_moments()
    print(f"\n{name}: mass {found.mass:.5f} (true {truth.mass}), COM error "
          f"{np.round(1000 * (found.com - truth.com), 3)} mm, moments {moments} (true {true_moments}), "
          f"condition {status['condition']}")
    assert abs(found.mass - truth.mass) <= 0.005 * truth.mass
    assert np.abs(found.com - truth.com).max() <= 0.001
    assert (np.abs(moments - true_moments) <= 0.10 * true_moments).all()
    assert 0 < values["mass_std"] < 0.005 * truth.mass
    from geometry_msgs.msg import InertiaStamped
    from rclpy.serialization import deserialize_message

    published = [data for _, _, data in Bag(missions[name]).messages(["/payload/inertia"])]
    assert len(published) == 2, "one load data message per estimate: the mass, then the whole load"
    last = deserialize_message(published[-1], InertiaStamped)
    assert last.header.frame_id == "tool0"
    assert last.inertia.m == pytest.approx(found.mass, rel=1e-8)
    assert [last.inertia.com.x, last.inertia.com.y, last.inertia.com.z] == pytest.approx(found.com, abs=1e-9)
    i = last.inertia
    assert [i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz] == pytest.approx(found.inertia_values(), rel=1e-6, abs=1e-12)


def laser_rms(bag: Path) -> float:
    m = metrics(load_run(bag))
    rms = [np.array(s["tracking"]["rms_deg"][:3]) for s in m["segments"] if s["label"].startswith("laser")]
    return float(np.sqrt(np.mean(np.square(rms))))


def test_identified_payload_tracks_like_the_true_one(missions):
    identified = laser_rms(missions["torque_inprocess"])
    true = laser_rms(missions["known_payload"])
    none = laser_rms(missions["no_payload_model"])
    print(f"\nlaser RMS error (deg, joints 1-3): identified {identified:.5f}, true {true:.5f}, none {none:.5f}")
    assert abs(identified - true) <= 0.10 * true
    assert none > 2 * identified


def test_polishing_without_a_payload_model_keeps_the_contact(missions):
    """The controller's model lacks the 2 kg workpiece: its weight's share along the contact
    normal (up to +-14 N over the arc, changing at up to ~20 N/s) is the force loop's to
    reject, with a lag of about rate / force_ki = 0.7 N; the contact must hold throughout."""
    run = load_run(missions["no_payload_model"])
    final = [s for s in run.statuses if s["task"] == "mission" and s["state"] in ("succeeded", "failed")]
    assert final[-1]["state"] == "succeeded", final[-1]
    polish = metrics(run)["polish"]
    print(f"\nno payload model: {polish}")
    assert polish["contact"]
    assert polish["force_rms_error_n"] <= 1.0
    assert 3.0 <= polish["force_min_n"] and polish["force_peak_n"] <= 7.0
    assert abs(polish["arc_min_deg"] + 45.0) <= 2.0 and abs(polish["arc_max_deg"] - 45.0) <= 2.0


@pytest.mark.parametrize("name", ["torque", "no_friction"])
def test_polishing_force_and_arc(missions, name):
    """The bounds, from the cell's numbers: pressing by position through 0.1 deg encoders
    knows the distance to the belt only to half a step at the workpiece, ~0.4 mm, i.e.
    k * 0.4 mm = 2 N of force; the force loop (which reads the F/T sensor) must do four times
    better at every tick of the sweep: within 0.5 N of the 5 N target (10 %), 0.1 N RMS.
    The radius then follows from the contact law: a force within 0.5 N puts the workpiece
    centre within 0.5 N / k = 0.1 mm of reach - F/k. The arc's ends: half an encoder step's
    distance (0.4 mm) at the 0.13 m radius is 0.18 deg; allowed 0.5 deg."""
    polish = metrics(load_run(missions[name]))["polish"]
    print(f"\n{name}: {polish}")
    k = P.cell.pulley.contact_stiffness
    target = P.tasks.polish.force
    band = 0.5  # N
    assert polish["contact"]
    assert polish["force_rms_error_n"] <= band / 5
    assert target - band <= polish["force_min_n"] and polish["force_max_n"] <= target + band
    assert abs(polish["arc_min_deg"] + 45.0) <= 0.5
    assert abs(polish["arc_max_deg"] - 45.0) <= 0.5
    assert polish["radius_error_max_mm"] <= 1000 * band / k


@pytest.mark.parametrize("name", ["torque", "no_friction"])
def test_polishing_first_contact_stays_within_the_force_band(missions, name):
    """The same band as the sweep's (0.5 N around the 5 N target) at the first contact too.
    The approach reaches the belt at a speed the encoders' last bits decide (the distance to
    the pulley is quantized in ~0.8 mm steps); the force loop keeps that out of the peak
    (test_control's test_hybrid_first_contact_peak_does_not_depend_on_where_the_encoders_step
    holds it within 0.25 N of the target across a step's worth of starts)."""
    polish = metrics(load_run(missions[name]))["polish"]
    target = P.tasks.polish.force
    print(f"\n{name}: first-contact peak {polish['force_peak_n']} N")
    assert polish["force_peak_n"] <= target + 0.5


@pytest.mark.parametrize("name", ["torque", *EXAMPLE_LOADS])
def test_every_example_load_polishes_within_the_band_and_leaves_the_belt_for_good(missions, name):
    """Every load of the config polishes as the workpiece does: the peak within the 0.5 N
    band above the 5 N target (the first contact included), the force's RMS error within a
    fifth of it, and once the sweep has let go, no touch on the retract (the F/T sensor reads
    nothing)."""
    run = load_run(missions[name])
    polish = metrics(run)["polish"]
    target, band = P.tasks.polish.force, 0.5
    print(f"\n{name}: peak {polish['force_peak_n']} N, RMS error {polish['force_rms_error_n']} N")
    assert polish["force_rms_error_n"] <= band / 5
    retract = next(seg for seg in run.segments if seg.label == "polish/retract")
    retract_ticks = np.arange(retract.start, retract.end + 1)
    touching = retract_ticks[np.any(run.wrench_at(retract_ticks)[:, :3] != 0.0, axis=1)].tolist()
    assert not touching, f"touches the belt on the retract at ticks {touching[:5]}"
    assert polish["force_peak_n"] <= target + band


def test_controller_feedback_is_encoder_and_ft_only(ros_context):
    """The joint controller's inputs: references and parameters aside, only the quantized
    angles and the F/T wrench; never the plant's true /joint_states. Its inboxes (hidden
    nodes `_joint_controller_inbox_<topic>`) are its subscriptions too."""
    import time

    import rclpy
    from irb1200_control.nodes.joint_controller import JointControllerNode

    node = JointControllerNode(context=ros_context)
    probe = rclpy.create_node("probe", context=ros_context)
    # until both feedback topics are in the graph (the time-out only bounds a hang); any
    # other subscription the node made at the same time is there by then too
    deadline = time.monotonic() + 30.0
    topics = set()
    while not {"/encoder/joint_states", "/ft_sensor/wrench"} <= topics:
        assert time.monotonic() < deadline, f"joint_controller's subscriptions seen: {topics}"
        names = ["joint_controller"] + [n for n, _ in probe.get_node_names_and_namespaces()
                                        if n.startswith("_joint_controller_inbox_")]
        topics = {t for name in names for t, _ in probe.get_subscriber_names_and_types_by_node(name, "/")}
        time.sleep(0.05)
    feedback = topics - {"/joint_controller/joint_trajectory", "/joint_controller/force_reference",
                         "/payload/inertia", "/parameter_events", "/clock"}
    assert feedback == {"/encoder/joint_states", "/ft_sensor/wrench"}
    node.destroy_node()
    probe.destroy_node()


def test_the_controllers_gains_are_its_parameters_and_a_segment_names_its_own_for_itself(ros_context):
    """A gain set on the joint controller is the one it runs with, at once, the running
    segment too: the torque it answers a state with moves by M(q) times the change of
    kp times the error. What a segment names (`segment_gains`, set before it is sent) is
    for that segment alone, and a set of a named gain while it runs is refused with the
    reason; a bad `segment_gains` is refused and changes nothing."""
    import pinocchio as pin
    from irb1200_control.laws import SEGMENT_GAINS
    from irb1200_control.nodes.joint_controller import JointControllerNode
    from irb1200_plumbing.cdr import joint_state_head, read_joint_state, write_joint_state, write_joint_trajectory
    from rclpy.parameter import Parameter

    node = JointControllerNode(context=ros_context,
                               parameter_overrides=[Parameter("kp", value=400.0), Parameter("law", value="torque")])
    sent = []
    node.cmd_pub = type("Commands", (), {"publish": staticmethod(lambda data, fields=None: sent.append(data))})()

    def set_(**values):
        return node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])

    head = joint_state_head(node.joint_names)
    rest = np.zeros((50, 6))
    segment = write_joint_trajectory(0, node.joint_names, node.dt_ns, rest, rest, rest)
    try:
        node.on_trajectory(segment)
        assert (node.core.reference.gains.law, node.core.reference.gains.kp) == ("torque", 400.0)
        assert set_(segment_gains='{"kd": 60, "law": "torque"}').successful
        node.on_trajectory(segment)
        assert (node.core.reference.gains.kp, node.core.reference.gains.kd) == (400.0, 60.0)
        assert node.get_parameter(SEGMENT_GAINS).value == "{}"  # taken by the segment

        error = 0.01  # rad on joint 2, the others on the reference, at rest
        state = write_joint_state(0, head, [0.0, error, 0.0, 0.0, 0.0, 0.0])
        node.on_state(state)
        assert set_(kp=1600.0).successful
        node.on_state(state)  # the same tick answered again, with the new kp
        before, after = (np.array(read_joint_state(cmd, head)[4][:3]) for cmd in sent)
        model, data = node.robot.model, node.robot.data
        M = pin.crba(model, data, np.array([0.0, error, 0.0, 0.0, 0.0, 0.0]))
        np.testing.assert_allclose(after - before, M[:3, 1] * -(1600.0 - 400.0) * error, rtol=1e-9, atol=1e-12)

        refused = set_(kd=80.0)
        assert not refused.successful and "names kd" in refused.reason
        assert node.get_parameter("kd").value == 100.0
        for bad, reason in (('{"kq": 1}', "'kq' is no gain"), ('{"kp": "stiff"}', "kp must be of type float"),
                            ('{"kp": -1}', "kp must be a positive"), ("[1]", "JSON object"), ("{", "not JSON")):
            result = set_(segment_gains=bad)
            assert not result.successful and reason in result.reason, (bad, result.reason)
        node.on_state(write_joint_state(60 * node.dt_ns, head, [0.0] * 6))  # past the segment's end
        assert set_(kd=80.0).successful
        node.on_trajectory(segment)  # names nothing: the node's own gains
        assert (node.core.reference.gains.kp, node.core.reference.gains.kd) == (1600.0, 80.0)
    finally:
        node.destroy_node()


def test_plant_integrates_only_the_command_for_its_tick(ros_context):
    """A slow controller that first sends a stale command (last tick's stamp, wrong values),
    then, 20 ms later, the real one: the plant waits, ignores the stale one, and each state
    k+1 is exactly the position commanded for tick k."""
    import time

    import rclpy
    from irb1200_control.nodes.plant_simulator import PlantSimulator
    from irb1200_plumbing.common import JOINT_COMMANDS, JOINT_STATES, STATE_QOS, stamp_tick, tick_stamp
    from irb1200_plumbing.rclpy_internals import events_executor
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    names = list(P.robot.joint_names)

    def target(tick: int) -> list[float]:
        return [1e-4 * tick * (j + 1) for j in range(6)]

    def header(tick: int) -> Header:
        return Header(stamp=tick_stamp(tick, 1_000_000))

    from rclpy.parameter import Parameter

    # the slow answers must not read as a dead controller on a loaded machine: no brake here
    plant = PlantSimulator(context=ros_context, parameter_overrides=[Parameter("command_timeout", value=60.0)])
    ctrl = rclpy.create_node("slow_controller", context=ros_context)
    pub = ctrl.create_publisher(JointState, JOINT_COMMANDS, STATE_QOS)
    states: list[tuple[int, list[float], float]] = []
    pending: list[tuple[float, int]] = []

    def on_state(msg):
        tick = stamp_tick(msg.header.stamp, 1_000_000)
        states.append((tick, list(msg.position), time.monotonic()))
        if tick > 0:  # stale: the previous tick's stamp, values that must never show up
            pub.publish(JointState(header=header(tick - 1), name=names, position=[0.5] * 6))
        pending.append((time.monotonic() + 0.02, tick))

    ctrl.create_subscription(JointState, JOINT_STATES, on_state, STATE_QOS)
    sent: dict[int, float] = {}

    def answer():
        now = time.monotonic()
        while pending and pending[0][0] <= now:
            _, tick = pending.pop(0)
            sent[tick] = time.monotonic()
            pub.publish(JointState(header=header(tick), name=names, position=target(tick)))

    ctrl.create_timer(0.002, answer)
    ex = events_executor(context=ros_context)
    ex.add_node(plant)
    ex.add_node(ctrl)
    deadline = time.monotonic() + 20
    while len(states) < 30 and time.monotonic() < deadline:
        ex.spin_once(timeout_sec=0.01)
    ticks = [t for t, _, _ in states]
    assert ticks == list(range(len(ticks))) and len(ticks) >= 30
    for tick, q, arrived in states[1:]:
        np.testing.assert_allclose(q, target(tick - 1), atol=1e-15)  # the command for tick - 1
        assert arrived >= sent[tick - 1]  # never before that command was sent
    plant.destroy_node()
    ctrl.destroy_node()


@pytest.mark.parametrize("mode", [[], ["--inprocess"]])
def test_sigint_of_the_mission_cli_finalizes_everything(ros_env, tmp_path, mode):
    """Ctrl-C mid-mission: every node stops (and in one process the bag's writer), the bag is
    finalized, the exit code says so."""
    import signal

    bag = tmp_path / "bag"
    proc = subprocess.Popen(
        [IRB1200, "mission", "--bag", str(bag), "--log-dir", str(tmp_path / "logs"), *mode],
        env=ros_env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    for line in proc.stdout:
        if "laser: running" in line:  # mid-mission: the arm is moving
            break
    proc.send_signal(signal.SIGINT)
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, out
    info = Bag(bag).info  # finalized: metadata and summary are there
    assert info.message_count > 1000
    # the nodes were started with this test's ROS domain in their environment
    marker = f"ROS_DOMAIN_ID={ros_env['ROS_DOMAIN_ID']}".encode()
    left = []
    for child in Path("/proc").glob("[0-9]*"):
        try:
            environ = (child / "environ").read_bytes().split(b"\0")
            cmdline = (child / "cmdline").read_bytes()
        except OSError:
            continue
        if marker in environ and b"/bin/" in cmdline and b"pytest" not in cmdline:
            left.append(cmdline.replace(b"\0", b" ")[:120])
    assert not left, f"node processes still running: {left}"


@pytest.mark.parametrize("name", ["torque", "no_friction", "no_payload_model", "heavy"])
def test_the_polish_leaves_the_belt_and_never_touches_it_again(missions, name):
    """Issue 17: the retract pressed the finished part onto the belt again. From the sweep's
    last tick (its force ramped down to zero) to the end of the polish task the F/T sensor
    reads exactly nothing."""
    run = load_run(missions[name])
    sweep = next(s for s in run.segments if s.label == "polish/sweep")
    retract = next(s for s in run.segments if s.label == "polish/retract")
    after = run.wrench_ticks[(run.wrench_ticks >= sweep.end) & (run.wrench_ticks <= retract.end)]
    assert len(after) == retract.end - sweep.end + 1
    touching = after[np.any(run.wrench_at(after) != 0.0, axis=1)].tolist()
    assert not touching, f"in contact after the release at {len(touching)} ticks from {touching[0]}"
    # while the sweep pressed, it did touch
    assert np.any(run.wrench_at(np.arange(sweep.start, sweep.end)) != 0.0)


@pytest.mark.parametrize("name", list(MISSIONS))
def test_every_mission_clears_the_cell_outside_its_planned_contacts(missions, name):
    """From the recorded joint states, every tick: each task keeps a positive distance
    between any two bodies outside the contacts it plans; each segment's running status
    carried its planned clearance and closest pair."""
    run = load_run(missions[name])
    clearance = metrics(run)["clearance"]
    print(f"\n{name}: {clearance}")
    tasks = {"pick", "identify_load", "laser", "polish", "home"}
    assert set(clearance) == tasks | ({"estimate_payload", "place"} if name == "cycle" else set())
    for task, c in clearance.items():
        assert c["clearance_mm"] > 0.0, (task, c)
    running = [s for s in run.statuses if s.get("segment")]
    assert len(running) == len(run.segments) and all(s["clearance"] > 0 and s["closest"] for s in running)
    # the only planned contacts: the gripper on the workpiece in the pick, the workpiece on the belt in the sweep
    planned = {s["segment"]: s["allowed"] for s in running if s["allowed"]}
    assert planned == {"pick": [["gripper", "workpiece"]], "polish/sweep": [["workpiece", "pulley"]]}

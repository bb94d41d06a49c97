"""The lockstep graph end to end: `irb1200 mission` starts every node as its own process
(or all in one), records a bag, and the bag is checked against the task figures."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from irb1200_description import params as params_mod
from irb1200_description.kinematics import Kinematics
from irb1200_tasks import bag as bag_mod
from irb1200_tasks.report import load_run, metrics

pytestmark = pytest.mark.slow
IRB1200 = str(Path(sys.executable).parent / "irb1200")
P = params_mod.load()
KIN = Kinematics(P.robot)


def run_mission(env, out: Path, *extra: str) -> Path:
    bag = out / "bag"
    proc = subprocess.run(
        [IRB1200, "mission", "--bag", str(bag), "--report", str(out / "report"), "--log-dir", str(out / "logs")]
        + list(extra),
        env=env,
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert proc.returncode == 0, f"mission failed:\n{proc.stdout}\n{proc.stderr}"
    return bag


@pytest.fixture(scope="module")
def missions(tmp_path_factory):
    """One mission per controller in separate processes, a second torque run, and one in-process."""
    import os

    from conftest import next_domain

    runs = {}
    for name, extra in (
        ("angle", ("--controller", "angle")),
        ("rate", ("--controller", "rate")),
        ("torque", ("--controller", "torque")),
        ("torque_again", ("--controller", "torque")),
        ("torque_inprocess", ("--controller", "torque", "--inprocess")),
    ):
        env = dict(os.environ, ROS_DOMAIN_ID=str(next_domain()), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        runs[name] = run_mission(env, tmp_path_factory.mktemp(name), *extra)
    return runs


def joint_states_bytes(bag: Path) -> list[bytes]:
    return [data for _, _, data in bag_mod.Bag(bag).messages(["/joint_states"])]


@pytest.mark.parametrize("controller", ["angle", "rate", "torque"])
def test_grip_pose(missions, controller):
    m = metrics(load_run(missions[controller]))
    assert m["grip"]["position_error_mm"] <= 1.0
    assert m["grip"]["angle_error_deg"] <= 0.5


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

    bag = bag_mod.Bag(missions["torque"])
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


def test_runs_are_bit_identical(missions):
    first = joint_states_bytes(missions["torque"])
    assert len(first) > 5000
    assert joint_states_bytes(missions["torque_again"]) == first
    assert joint_states_bytes(missions["torque_inprocess"]) == first


def test_no_tick_skipped_or_doubled(missions):
    run = load_run(missions["torque"])
    np.testing.assert_array_equal(run.ticks, np.arange(len(run.ticks)))


def test_computed_torque_tracking_after_start_up(missions):
    m = metrics(load_run(missions["torque"]))
    print("\nsegment            law     max error after 50 ms (deg, joints 1-6)")
    for seg in m["segments"]:
        print(f"{seg['label']:18s} {seg['law']:7s} {seg['tracking_after_50ms']['max_deg']}")
    # without a payload model the gripped 2 kg shows after the pick; the pick itself is clean
    pick = next(s for s in m["segments"] if s["label"] == "pick")
    assert max(pick["tracking_after_50ms"]["max_deg"]) <= 0.2

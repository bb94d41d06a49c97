"""Unit tests of the time-optimal parameterization (irb1200_description/time_optimal.py): every
limit checked on the samples independently of the solver (speeds, finite-difference
accelerations, Robot.rne torques with the load), the path kept, rest to rest onto the exact
goal, the speed-up over the hand-timed segments, and bad input refused."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import DT
from irb1200_description import params as params_mod
from irb1200_description.load import Load
from irb1200_description.model import Robot
from irb1200_description.time_optimal import Toppra
from irb1200_tasks.planning import Planner


@pytest.fixture(scope="module")
def robot() -> Robot:
    return Robot()


@pytest.fixture(scope="module")
def planner(robot) -> Planner:
    return Planner(robot)


@pytest.fixture(scope="module")
def topp(robot) -> Toppra:
    return Toppra(robot)


@pytest.fixture(scope="module")
def q_pick(robot) -> np.ndarray:
    return robot.ikine(robot.params.pose("pick_pose"), np.zeros(6))


@pytest.fixture(scope="module")
def cartesian(planner) -> np.ndarray:
    """The q samples of the pick approach: ctraj from home to g_pick, followed in joint space."""
    return planner.cartesian(np.zeros(6), planner.poses["pick"], planner.duration, "pick").q


def loads(robot) -> dict[str, Load]:
    payload = robot.params.payload
    return {"workpiece": payload.load(), "heavy": payload.example_load("heavy")}


def torques(robot: Robot, traj, load: Load | None) -> tuple[np.ndarray, np.ndarray]:
    """tau and the gravity torques of the samples by the project's inverse dynamics, the load
    attached to a robot of its own."""
    dynamics = Robot(robot.params)
    if load is not None:
        dynamics.attach_load(load)
    tau = np.array([dynamics.rne(*x) for x in zip(traj.q, traj.qd, traj.qdd, strict=True)])
    return tau, np.array([dynamics.gravload(q) for q in traj.q])


def assert_within_limits(robot: Robot, traj, load: Load | None, speed_scale: float = 1.0) -> None:
    p = robot.params
    rounding = 1e-9  # relative: a limit that binds is met to the float rounding of the samples
    fd_v = np.diff(traj.q, axis=0) / DT
    fd_a = (traj.q[2:] - 2 * traj.q[1:-1] + traj.q[:-2]) / DT**2
    v_max = speed_scale * p.tasks.speed_margin * p.robot.v_max
    assert (np.abs(traj.qd) <= v_max * (1 + rounding)).all()
    assert (np.abs(fd_v) <= v_max * (1 + rounding)).all()
    assert (np.abs(fd_a) <= speed_scale * p.robot.a_max * (1 + 1e-6)).all()  # 1e-16 rad / DT^2 of rounding
    assert (np.abs(traj.qdd) <= speed_scale * p.robot.a_max * (1 + rounding)).all()
    tau, _ = torques(robot, traj, load)
    assert (np.abs(tau) <= p.tasks.time_optimal.torque_margin * p.robot.tau_max * (1 + rounding)).all()


def assert_consistent(traj) -> None:
    """qd and qdd are the derivatives of q (central differences; the tolerance as in
    test_planning: the difference's own error where qdd jumps between TOPP-RA's stations)."""
    jerk = np.abs(np.diff(traj.qdd, axis=0)).max() / DT
    fd_v = (traj.q[2:] - traj.q[:-2]) / (2 * DT)
    np.testing.assert_allclose(fd_v, traj.qd[1:-1], rtol=0, atol=jerk * DT**2 / 2 + 1e-9)
    fd_a = (traj.q[2:] - 2 * traj.q[1:-1] + traj.q[:-2]) / DT**2
    np.testing.assert_allclose(fd_a, traj.qdd[1:-1], rtol=0, atol=jerk * DT + 1e-6)


def assert_rest_to_rest_onto(traj, goal: np.ndarray, start: np.ndarray) -> None:
    assert np.array_equal(traj.q[-1], goal)  # exactly the goal
    assert np.array_equal(traj.q[0], start)
    assert not traj.qd[0].any() and not traj.qd[-1].any()
    np.testing.assert_allclose(np.diff(traj.t), DT, rtol=1e-12)
    assert traj.t[0] == 0.0 and round(traj.t[-1] / DT) * DT == pytest.approx(traj.t[-1], abs=1e-12)


def distance_to_polyline(points: np.ndarray, vertices: np.ndarray) -> np.ndarray:
    """Each point's distance to the polyline through the vertices."""
    a, b = vertices[:-1], vertices[1:]
    ab = b - a
    length2 = np.maximum((ab * ab).sum(axis=1), 1e-300)
    rel = points[:, None, :] - a[None, :, :]
    s = np.clip((rel * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    gap = rel - s[:, :, None] * ab[None]
    return np.sqrt((gap * gap).sum(axis=2)).min(axis=1)


@pytest.mark.parametrize("load_name", ["workpiece", "heavy"])
def test_a_joint_move_keeps_every_limit_its_line_and_stops_exactly_at_the_goal(robot, planner, topp, q_pick, load_name):
    load = loads(robot)[load_name]
    traj = topp.joint([np.zeros(6), q_pick], load)
    assert_within_limits(robot, traj, load)
    assert_consistent(traj)
    assert_rest_to_rest_onto(traj, q_pick, np.zeros(6))
    # on the straight joint-space line, and along it without turning back
    s = traj.q @ q_pick / (q_pick @ q_pick)
    np.testing.assert_allclose(traj.q, np.outer(s, q_pick), rtol=0, atol=1e-12)
    assert (np.diff(s) >= -1e-15).all()
    planner.check(traj, "time-optimal joint move")  # what the tasks will check of it


@pytest.mark.parametrize("load_name", ["workpiece", "heavy"])
def test_a_cartesian_path_keeps_every_limit_its_line_and_stops_exactly_at_the_goal(
        robot, planner, topp, cartesian, load_name):
    load = loads(robot)[load_name]
    traj = topp.path(cartesian, load)
    assert_within_limits(robot, traj, load)
    assert_consistent(traj)
    assert_rest_to_rest_onto(traj, cartesian[-1], cartesian[0])
    assert distance_to_polyline(traj.q, cartesian).max() < 1e-6  # rad: on the sampled path
    # and so the tool on the straight line from home to g_pick
    p0, p1 = robot.kin.fkine(cartesian[0])[:3, 3], planner.poses["pick"][:3, 3]
    tool = np.array([robot.kin.fkine(q)[:3, 3] for q in traj.q])
    assert distance_to_polyline(tool, np.array([p0, p1])).max() < 1e-6  # m
    planner.check(traj, "time-optimal Cartesian path")


def test_the_cells_free_space_moves_are_well_over_twice_as_fast_as_hand_timed(robot, planner, topp, q_pick, cartesian):
    """The issue's goal: free-space moves at least 2x faster than the hand-timed ones
    (segment_duration 1 s); measured with the workpiece, printed (pytest -s)."""
    load = loads(robot)["workpiece"]
    hand_joint = planner.joint(np.zeros(6), q_pick, None, "pick pose").t[-1]
    hand_line = planner.duration
    joint, line = topp.joint([np.zeros(6), q_pick], load).t[-1], topp.path(cartesian, load).t[-1]
    print(f"\nhome -> pick IK, joint line: {hand_joint:.3f} s hand-timed, {joint:.3f} s time-optimal "
          f"({hand_joint / joint:.2f}x); home -> g_pick, Cartesian line: {hand_line:.3f} s, {line:.3f} s "
          f"({hand_line / line:.2f}x)")
    assert hand_joint / joint >= 2.0
    assert hand_line / line >= 2.0


def test_a_lower_speed_scale_takes_longer_and_keeps_its_scaled_limits(robot, topp, q_pick, cartesian):
    load = loads(robot)["workpiece"]
    for full, half in ((topp.joint([np.zeros(6), q_pick], load), topp.joint([np.zeros(6), q_pick], load, 0.5)),
                       (topp.path(cartesian, load), topp.path(cartesian, load, 0.5))):
        assert half.t[-1] > 1.3 * full.t[-1]
        assert_within_limits(robot, half, load, speed_scale=0.5)
        assert np.array_equal(half.q[-1], full.q[-1])


def stressed(robot: Robot, accel: float = 4.0, torque_margin: float | None = None) -> Robot:
    """The cell's robot with `accel` times the acceleration limits, so that with the heavy load
    the torques, not the accelerations, bind (at the config's limits they do not: see
    bench/time_optimal_bench.py), and with another torque margin if given."""
    p = robot.params
    cfg = p.tasks.time_optimal
    if torque_margin is not None:
        cfg = dataclasses.replace(cfg, torque_margin=torque_margin)
    return Robot(dataclasses.replace(p, robot=dataclasses.replace(p.robot, a_max=accel * p.robot.a_max),
                                     tasks=dataclasses.replace(p.tasks, time_optimal=cfg)))


def test_the_torque_limit_binds_for_a_heavy_load_and_is_kept(robot, q_pick):
    """Where the drives are the bound, the heavy load is moved more slowly than the workpiece,
    at the torque margin and within it; timed without the torque constraint it would pass the
    margin, and slowing that timing uniformly until it does not (all the final check could
    do) would take longer than TOPP-RA with the constraint."""
    fast = stressed(robot)
    topp = Toppra(fast)
    heavy, light = loads(robot)["heavy"], loads(robot)["workpiece"]
    path = [np.zeros(6), q_pick]
    slow, quick = topp.joint(path, heavy), topp.joint(path, light)
    assert slow.t[-1] > quick.t[-1] + 10 * DT
    assert_within_limits(fast, slow, heavy)
    margin = robot.params.tasks.time_optimal.torque_margin * robot.params.robot.tau_max
    assert (np.abs(torques(robot, slow, heavy)[0]) / margin).max() > 0.98
    unbound = Toppra(stressed(robot, torque_margin=1e3)).joint(path, heavy)
    tau, g = torques(robot, unbound, heavy)
    assert (np.abs(tau) > margin).any()
    dynamic = tau - g  # slowing by k divides it by k^2
    k = math.sqrt((np.abs(dynamic) / (margin - np.sign(dynamic) * g)).max())
    assert unbound.t[-1] < slow.t[-1] < k * unbound.t[-1] - 10 * DT


def test_a_load_that_cannot_be_held_on_the_path_is_refused(robot, topp, q_pick):
    payload = robot.params.payload
    anvil = Load(200.0, payload.com_in_tool.copy(), 200.0 * payload.inertia_per_kg())
    with pytest.raises(ValueError, match="cannot be held at rest with this load"):
        topp.joint([np.zeros(6), q_pick], anvil)


def test_the_callers_robot_keeps_its_payload(robot, topp, q_pick):
    assert robot.payload_mass == 0.0
    topp.joint([np.zeros(6), q_pick], loads(robot)["heavy"])
    assert robot.payload_mass == 0.0


def test_waypoints_are_each_reached_at_rest(robot, topp, q_pick):
    via = 0.5 * q_pick
    via[0] = 0.3
    traj = topp.joint([np.zeros(6), via, q_pick])
    assert_within_limits(robot, traj, None)
    at_via = np.flatnonzero((traj.q == via).all(axis=1))
    assert len(at_via) == 1 and not traj.qd[at_via[0]].any()
    assert np.array_equal(traj.q[-1], q_pick)


def test_a_move_of_no_length_is_its_goal_at_once(topp, q_pick):
    traj = topp.joint([q_pick, q_pick])
    assert len(traj) == 1 and np.array_equal(traj.q[0], q_pick) and not traj.qd.any()


@pytest.mark.parametrize("speed_scale", [0.0, -0.5, 1.5, math.nan, math.inf])
def test_a_speed_scale_outside_zero_to_one_is_refused(topp, q_pick, speed_scale):
    with pytest.raises(ValueError, match=re.escape("speed_scale must be in (0, 1]")):
        topp.joint([np.zeros(6), q_pick], speed_scale=speed_scale)


def test_a_path_that_is_not_finite_or_leaves_the_limits_or_has_no_shape_is_refused(robot, topp, q_pick, cartesian):
    bad = cartesian.copy()
    bad[10, 2] = math.nan
    with pytest.raises(ValueError, match="not finite"):
        topp.path(bad)
    beyond = q_pick.copy()
    beyond[4] = robot.params.robot.q_max[4] + 0.01
    with pytest.raises(ValueError, match="leaves joint 5's limits at its row 1"):
        topp.joint([np.zeros(6), beyond])
    with pytest.raises(ValueError, match="at least two rows of 6 joint values"):
        topp.path(q_pick)


def test_the_acceleration_limits_and_the_block_are_read_typed_and_misspelt_keys_fail(tmp_path):
    p = params_mod.load()
    np.testing.assert_allclose(p.robot.a_max, np.radians([1200, 1000, 1200, 1800, 1800, 2400]))
    assert p.tasks.time_optimal.torque_margin == 0.8 and isinstance(p.tasks.time_optimal.grid_points, int)
    text = params_mod.default_config_path().read_text(encoding="utf-8")
    path = tmp_path / "irb1200.yaml"
    path.write_text(text.replace("    torque_margin: 0.8", "    torque_margn: 0.8", 1), encoding="utf-8")
    with pytest.raises(ValueError, match="tasks.time_optimal: unknown torque_margn; missing torque_margin"):
        params_mod.load(path)


def test_planning_imports_toppra_only_when_a_segment_is_timed_by_it():
    """toppra (and SciPy) take about a second to import: the sequencer, the report and the CLI
    that plan no time-optimal segment do not pay it."""
    import subprocess
    import sys

    code = ("import sys, numpy as np; from irb1200_tasks.planning import Fastest, Planner; "
            "from irb1200_description.model import Robot; p = Planner(Robot()); "
            "p.home(np.full(6, 0.1)); print('toppra' in sys.modules); "
            "p.home(np.full(6, 0.1), Fastest(1.0)); print('toppra' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    assert out == ["False", "True"]

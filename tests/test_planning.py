"""Unit tests of the planner (irb1200_tasks/planning.py): the laser turn's direction from joint
6's limits, and every planned segment's velocities and accelerations against its positions."""

from __future__ import annotations

import dataclasses
import math
import re

import numpy as np
import pytest
from conftest import DT
from irb1200_description import trajectory as tr
from irb1200_description.model import Robot
from irb1200_tasks import tasks
from irb1200_tasks.goals import Goal
from irb1200_tasks.planning import PlanError, Planner
from irb1200_tasks.poses import TASK_POSES, report


@pytest.fixture(scope="module")
def planner() -> Planner:
    return Planner(Robot())


@pytest.fixture(scope="module")
def q_laser(planner) -> np.ndarray:
    """The natural IK solution of g_laser (from q = 0)."""
    return planner.robot.ikine(planner.robot.params.pose("laser_pose"), np.zeros(6))


def turn_of(stroke) -> float:
    """Joint 6's travel over a stroke: the full turn plus the little the straight line needs."""
    return float(stroke.q[-1, 5] - stroke.q[0, 5])


def test_laser_turn_is_minus_two_pi_at_the_natural_solution(planner, q_laser):
    """docs/design.md §4: at the natural IK of g_laser joint 6 is ~42.7 deg; +2 pi would end at
    ~402.7 deg, past its 400 deg limit, so the stroke turns -2 pi and the return +2 pi."""
    assert math.degrees(q_laser[5]) == pytest.approx(42.7, abs=0.1)
    assert math.degrees(q_laser[5] + 2 * math.pi) > math.degrees(planner.r.q_max[5])
    out, back = planner.laser_strokes(q_laser)
    assert turn_of(out) == pytest.approx(-2 * math.pi, abs=0.2)
    assert turn_of(back) == pytest.approx(2 * math.pi, abs=0.2)


def test_laser_turn_is_plus_two_pi_where_it_fits(planner, q_laser):
    """With joint 6 at 0 both turns fit its +-400 deg: the planner takes +2 pi."""
    q = q_laser.copy()
    q[5] = 0.0
    out, back = planner.laser_strokes(q)
    assert turn_of(out) == pytest.approx(2 * math.pi, abs=0.2)
    assert turn_of(back) == pytest.approx(-2 * math.pi, abs=0.2)


def segments(planner, q_laser):
    q_pick = planner.pick(np.zeros(6)).q[-1]
    out, back = planner.laser_strokes(q_laser)
    approach = planner.polish_approach(back.q[-1])
    yield "pick", planner.pick(np.zeros(6))
    yield "excitation", planner.excitation(q_pick)
    yield "laser stroke", out
    yield "laser return", back
    yield "polish approach", approach
    yield "polish sweep", planner.polish_sweep(approach.q[-1])
    yield "home", planner.home(approach.q[-1])


def test_velocities_and_accelerations_are_the_derivatives_of_the_positions(planner, q_laser):
    """Central differences of q against the planned qd and qdd. The tolerance is the central
    difference's own error: |q'''| dt^2 / 6 where q is smooth, up to (jump of q'') dt / 4
    where q'' jumps (trapezoid corners, segment joins); with |q'''| taken as the largest
    change of the planned qdd per tick, jerk dt^2 / 2 covers both. For qdd: the second
    difference errs by up to jerk dt where q'' jumps, plus float rounding (1e-6 rad/s^2 for
    positions of order 1 rad: 1e-16 / dt^2)."""
    for name, traj in segments(planner, q_laser):
        q, qd, qdd = traj.q, traj.qd, traj.qdd
        assert np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(qdd).all(), name
        jerk = np.abs(np.diff(qdd, axis=0)).max() / DT
        fd_v = (q[2:] - q[:-2]) / (2 * DT)
        np.testing.assert_allclose(fd_v, qd[1:-1], rtol=0, atol=jerk * DT**2 / 2 + 1e-9, err_msg=name)
        fd_a = (q[2:] - 2 * q[1:-1] + q[:-2]) / DT**2
        np.testing.assert_allclose(fd_a, qdd[1:-1], rtol=0, atol=jerk * DT + 1e-6, err_msg=name)


def test_a_segment_names_its_law_and_what_its_goal_or_task_names_and_nothing_else(planner):
    """The controller's parameters are the gains: a mission's segments name their law (the
    goal's controller, hybrid for the sweep), torque_joints where the task needs it, the
    gains the goal names, and under the rate law the task's configured rate gain; nothing
    else, so a gain set on the controller is the one its segments run with."""
    from irb1200_tasks.goals import parse_goal
    from irb1200_tasks.tasks import Context, Move, Observation, dry_run

    def named(goal: str) -> dict[str, dict]:
        actions = dry_run(Context(planner, parse_goal(goal), np.zeros(6)), Observation(0, np.zeros(6)))
        return {a.label: a.gains for a in actions if isinstance(a, Move)}

    torque = named("mission")
    assert torque["polish/sweep"] == {"law": "hybrid"}
    assert torque["identify_load/mass"] == {"law": "torque", "torque_joints": 3}
    assert torque["identify_load/excitation"] == {"law": "torque", "torque_joints": 6}
    assert torque["laser/stroke"] == torque["home"] == {"law": "torque"}
    stiff = named('{"task": "mission", "kp": 900, "kd": 60}')
    assert all(gains == {**torque[label], "kp": 900.0, "kd": 60.0} for label, gains in stiff.items())
    rate_gains = planner.robot.params.tasks.rate_gain
    rate = named('{"task": "mission", "controller": "rate"}')
    assert rate["laser/stroke"] == {"law": "rate", "rate_gain": float(rate_gains["laser"])}
    assert rate["pick"] == {"law": "rate", "rate_gain": float(rate_gains["pick"])}
    assert rate["polish/sweep"] == {"law": "hybrid"}  # no rate law: no rate gain named
    assert named('{"task": "home", "controller": "rate", "rate_gain": 7}')["home"] == {"law": "rate", "rate_gain": 7.0}
    # a task without a configured rate gain leaves it to the controller
    move = named('{"task": "move", "controller": "rate", "joints": [0.1, 0, 0, 0, 0, 0]}')
    assert move["move"] == {"law": "rate"}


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
    planner.identify = dataclasses.replace(planner.identify, candidates=4)
    tried, condition = [], planner.regressor_condition

    def recorded(traj) -> float:
        tried.append(condition(traj))
        return tried[-1]

    planner.regressor_condition = recorded
    traj, cond = planner.identification(np.radians(planner.identify.pose_deg))
    assert len(set(tried)) >= 2
    assert cond == min(tried) == condition(traj)


@pytest.mark.parametrize("position_error, angle_error", [(0.0, 2.0), (2.0, 0.0)])
def test_the_gripper_stays_open_when_either_grip_tolerance_is_broken(planner, position_error, angle_error):
    """pick: the tool must be within grip_tolerance of g_pick in position and in orientation
    before the gripper closes; twice either tolerance (the other one met) fails the task."""
    ctx = tasks.Context(planner, Goal("pick"), np.zeros(6))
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

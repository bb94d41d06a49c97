"""Unit tests of the planner (irb1200_tasks/planning.py): the laser turn's direction from joint
6's limits, and every planned segment's velocities and accelerations against its positions."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import DT
from irb1200_description.model import Robot
from irb1200_tasks.planning import Planner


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
    from irb1200_tasks.tasks import Context, Move, Observation, dry_run, parse_goal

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
    rate_gains = planner.robot.params.tasks["rate_gain"]
    rate = named('{"task": "mission", "controller": "rate"}')
    assert rate["laser/stroke"] == {"law": "rate", "rate_gain": float(rate_gains["laser"])}
    assert rate["pick"] == {"law": "rate", "rate_gain": float(rate_gains["pick"])}
    assert rate["polish/sweep"] == {"law": "hybrid"}  # no rate law: no rate gain named
    assert named('{"task": "home", "controller": "rate", "rate_gain": 7}')["home"] == {"law": "rate", "rate_gain": 7.0}
    # a task without a configured rate gain leaves it to the controller
    move = named('{"task": "move", "controller": "rate", "joints": [0.1, 0, 0, 0, 0, 0]}')
    assert move["move"] == {"law": "rate"}

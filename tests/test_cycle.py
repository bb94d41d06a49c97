"""The production cycle: parts in the trays, the place task, the cycle goal, the odd part set aside."""

from __future__ import annotations

import functools
import json
import math

import numpy as np
import pytest
from irb1200_control.plant import Gripper
from irb1200_description import params as params_mod
from irb1200_description.model import Robot
from irb1200_description.scene import Scene, parse_parts_text, parts_text
from irb1200_report.run import load_run as read_run
from irb1200_tasks.goals import GoalError, parse_goal
from irb1200_tasks.planning import PlanError, Planner
from irb1200_tasks.tasks import AwaitEstimate, Context, Grip, Move, Observation, Report, run_task

P = params_mod.load()
TRAYS = P.cell.trays
load_run = functools.cache(read_run)


@pytest.fixture(scope="module")
def planner():
    return Planner(Robot())


def play(planner, parts: int, masses, **options) -> tuple[Context, list]:
    """A cycle goal played against its own plans, the estimator saying `masses` (kg) in turn
    (the first part's identification asks twice: its mass, then its whole load)."""
    goal = parse_goal(json.dumps({"task": "cycle", "parts": parts, **options}))
    ctx = Context(planner, goal, np.zeros(6), False, Scene.start_grip_poses(P, parts))
    task = run_task(ctx, Observation(0, np.zeros(6)))
    tick, q, holding, said, actions = 0, np.zeros(6), False, list(masses), []
    action = next(task)
    try:
        while True:
            actions.append(action)
            if isinstance(action, Move):
                tick += len(action.traj.t)
                q = action.traj.q[-1].copy()
            elif isinstance(action, Grip):
                holding = action.close
            if isinstance(action, AwaitEstimate):
                mass = said.pop(0)
                action = task.send(Observation(tick, q, holding, (mass, 0.001), P.payload.load(mass)))
            else:
                action = task.send(Observation(tick, q, holding))
    except StopIteration:
        return ctx, actions


def test_a_gripper_closes_on_the_part_at_the_tool_and_a_part_let_go_low_settles_on_the_desk():
    robot = Robot()
    gripper = Gripper(robot, P.payload.mass, parts=3, part_masses=[0.0, 2.5])
    assert [load.mass for load in gripper.loads] == [P.payload.mass, 2.5, P.payload.mass]
    second = gripper.grip_poses[1].copy()
    gripper.command(True, second)
    assert gripper.held == 1 and robot.payload_mass == 2.5
    # let go just inside the drop (the place task's height) over the output tray: it stands there
    put = Scene.slot_grip_pose(P, TRAYS.output[0])
    put[2, 3] += P.tasks.cycle.place_drop
    gripper.command(False, put)
    assert gripper.held is None and robot.payload_mass == 0.0
    assert np.allclose(gripper.grip_poses[1], Scene.slot_grip_pose(P, TRAYS.output[0]), atol=1e-12)
    # let go in the air, it stays where it was let go (the cell simulates no fall)
    gripper.command(True, gripper.grip_poses[1])
    high = put.copy()
    high[2, 3] += 0.01
    gripper.command(False, high)
    assert gripper.grip_poses[1][2, 3] == high[2, 3]
    # closing between parts grips nothing
    between = Scene.slot_grip_pose(P, 0.5 * (TRAYS.input[0] + TRAYS.input[2]))
    gripper.command(True, between)
    assert gripper.closed and not gripper.holding
    with pytest.raises(ValueError, match="a mass for part 4"):
        Gripper(robot, P.payload.mass, parts=3, part_masses=[0.0, 0.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="do not fit"):
        Gripper(robot, P.payload.mass, parts=len(TRAYS.input) + 1)


def test_the_plants_parts_read_back_as_grip_poses():
    poses = Scene.start_grip_poses(P, 3)
    back = parse_parts_text(P, parts_text(P, [poses[0], None, poses[2]]))
    assert back[1] is None
    assert np.allclose(back[0], poses[0], atol=1e-6) and np.allclose(back[2], poses[2], atol=1e-6)
    with pytest.raises(ValueError, match="is not x y z"):
        parse_parts_text(P, "0.1 0.2; held")


def test_cycle_goals_name_a_whole_number_of_parts_a_timing_and_a_speed_scale():
    assert parse_goal('{"task": "cycle", "parts": 3}').options["parts"] == 3
    assert parse_goal("cycle").task == "cycle"  # one part
    goal = parse_goal('{"task": "cycle", "timing": "fixed", "speed_scale": 1}')
    assert goal.options == {"timing": "fixed", "speed_scale": 1.0}
    for bad in ('{"task": "cycle", "parts": 0}', '{"task": "cycle", "parts": 2.5}', '{"task": "cycle", "parts": true}',
                '{"task": "pick", "parts": 2}', '{"task": "cycle", "timing": "slow"}',
                '{"task": "cycle", "speed_scale": 0}', '{"task": "cycle", "speed_scale": 1.01}',
                '{"task": "mission", "speed_scale": 0.5}'):
        with pytest.raises(GoalError):
            parse_goal(bad)


PROCESS = ("identify_load/mass", "identify_load/excitation", "laser/stroke", "laser/return", "polish/sweep")


def test_a_time_optimal_cycle_is_faster_where_it_moves_freely_and_keeps_the_process_speeds(planner):
    durations = {}
    for timing in ("fixed", "optimal"):
        _, actions = play(planner, 1, [P.payload.mass] * 2, timing=timing)
        durations[timing] = [(a.label, len(a.traj.t)) for a in actions if isinstance(a, Move)]
    fixed, fastest = durations["fixed"], durations["optimal"]
    assert [label for label, _ in fixed] == [label for label, _ in fastest]
    for (label, n_fixed), (_, n_fast) in zip(fixed, fastest, strict=True):
        if label in PROCESS:
            assert n_fast == n_fixed, label
        else:
            assert n_fast < n_fixed, label
    free = [(n_fixed, n_fast) for (label, n_fixed), (_, n_fast) in zip(fixed, fastest, strict=True)
            if label not in PROCESS]
    assert sum(a for a, _ in free) >= 2.0 * sum(b for _, b in free)  # the 2x on free-space motion
    _, slower = play(planner, 1, [P.payload.mass] * 2, speed_scale=0.5)
    assert sum(len(a.traj.t) for a in slower if isinstance(a, Move)) > sum(n for _, n in fastest)


def test_five_parts_plan_through_the_cell_and_fill_the_output_tray_in_order(planner):
    ctx, actions = play(planner, 5, [P.payload.mass] * 6)
    out = [json.dumps(a.extra) for a in actions if isinstance(a, Report) and a.task == "part" and a.state != "running"]
    assert len(out) == 5
    standing = [T for T in ctx.parts if T is not None]
    assert len(standing) == 5 and ctx.held is None
    for T, xy in zip(standing, TRAYS.output, strict=True):
        assert np.allclose(T[:2, 3], xy, atol=1e-6)  # each on its slot, on the desk
        assert T[2, 3] == pytest.approx(P.cell.desk.top_z + P.payload.height, abs=1e-9)
    summary = next(a for a in reversed(actions) if isinstance(a, Report) and a.task == "cycle").extra
    assert summary["parts"] == 5 and summary["rejected"] == 0
    assert summary["parts_per_hour"] == pytest.approx(3600 * 5 / summary["cycle_time"], rel=1e-3)
    # the place was checked against the scene: only its own slot, no other part touched
    placed = [a for a in actions if isinstance(a, Move) and a.label == "place"]
    assert len(placed) == 5 and all(a.clearance > 0.0 for a in placed)
    ctx = Context(planner, parse_goal('{"task": "cycle", "parts": 3}'), np.zeros(6), False,
                  Scene.start_grip_poses(P, 2))
    task = run_task(ctx, Observation(0, np.zeros(6)))
    assert next(task).state == "running"
    with pytest.raises(PlanError, match="holds 2 parts, the goal asks for 3"):
        next(task)


def test_a_part_whose_mass_differs_goes_to_the_reject_slot_and_skips_the_process(planner):
    tol = P.tasks.cycle.mass_tolerance
    first = P.payload.mass
    ctx, actions = play(planner, 3, [first, first, first + 1.5 * tol, first - 0.5 * tol])
    parts = [a for a in actions if isinstance(a, Report) and a.task == "part" and a.state != "running"]
    assert [a.state for a in parts] == ["succeeded", "rejected", "succeeded"]
    assert f"tolerance {tol} kg" in parts[1].reason and "part 2" in parts[1].reason
    assert set(parts[1].extra["tasks"]) == {"pick", "estimate_payload", "place"}  # no laser, no polish
    assert set(parts[2].extra["tasks"]) == {"pick", "estimate_payload", "laser", "polish", "place"}
    assert np.allclose(ctx.parts[1][:2, 3], TRAYS.reject, atol=1e-6)
    assert np.allclose(ctx.parts[2][:2, 3], TRAYS.output[1], atol=1e-6)


@pytest.mark.mission
def test_a_two_part_cycle_places_the_first_and_sets_the_heavier_second_aside(missions):
    run = load_run(missions["cycle"])
    states = [(s["task"], s["state"]) for s in run.statuses]
    assert ("cycle", "succeeded") in states
    parts = [s for s in run.statuses if s["task"] == "part" and s["state"] != "running"]
    assert [s["state"] for s in parts] == ["succeeded", "rejected"]
    assert "mass 2.4" in parts[1]["reason"] or "mass 2.5" in parts[1]["reason"]
    summary = next(s for s in run.statuses if s["task"] == "cycle" and s["state"] == "succeeded")
    assert summary["parts"] == 1 and summary["rejected"] == 1
    assert summary["parts_per_hour"] == pytest.approx(3600 / summary["cycle_time"], rel=1e-3)
    # where the plant says the parts ended: standing on their slots (the place's tolerance)
    where = parse_parts_text(P, run.parts[-1][1])
    for T, xy in ((where[0], TRAYS.output[0]), (where[1], TRAYS.reject)):
        assert math.dist(T[:2, 3], xy) <= P.tasks.grip_tolerance.position
        assert T[2, 3] == pytest.approx(P.cell.desk.top_z + P.payload.height, abs=1e-6)  # on the desk (the status: µm)
        tilt = math.degrees(math.acos(min(1.0, -T[2, 2])))
        assert tilt <= P.tasks.grip_tolerance.angle_deg


def test_the_next_pick_finds_the_part_where_the_last_place_left_it(planner):
    ctx = Context(planner, parse_goal("place"), np.zeros(6), False, Scene.start_grip_poses(P, 1))
    # the one-part mission's workpiece picked at the pick pose, then placed on the output tray
    _, actions = play_goal(ctx, "pick")
    assert ctx.held == 0
    _, actions = play_goal(ctx, "place")
    placed = ctx.parts[0]
    assert np.allclose(placed[:2, 3], TRAYS.output[0], atol=1e-6)
    _, actions = play_goal(ctx, "pick")
    grip = next(a for a in actions if isinstance(a, Move) and a.label == "pick")
    assert np.allclose(planner.robot.kin.fkine(grip.traj.q[-1])[:3, 3], placed[:3, 3], atol=1e-6)
    assert ctx.held == 0


def play_goal(ctx: Context, text: str) -> tuple[Context, list]:
    """One goal played against its plans on `ctx`'s cell (the parts as the goals before left them)."""
    ctx.goal = parse_goal(text)
    task = run_task(ctx, Observation(0, ctx.q_ref.copy(), ctx.holding))
    actions, action = [], next(task)
    try:
        while True:
            actions.append(action)
            action = task.send(Observation(0, ctx.q_ref.copy(), ctx.holding))
    except StopIteration:
        return ctx, actions


@pytest.mark.mission
def test_the_cycles_figures_give_each_part_its_time_its_tasks_and_where_it_rests(missions):
    from irb1200_report.metrics import metrics
    from irb1200_report.page import cycle_table

    data = metrics(load_run(missions["cycle"]))
    cycle = data["cycle"]
    first, second = cycle["parts"]
    assert (first["state"], second["state"]) == ("succeeded", "rejected")
    assert set(first["tasks_s"]) == {"pick", "identify_load", "laser", "polish", "place"}
    assert set(second["tasks_s"]) == {"pick", "estimate_payload", "place"}
    for part in cycle["parts"]:
        # the tasks are the whole of a part's time: each status spans its segments end to end
        assert sum(part["tasks_s"].values()) == pytest.approx(part["cycle_time_s"], abs=1e-3)
        assert part["place_error_mm"] <= 1000 * P.tasks.grip_tolerance.position
        assert part["tilt_deg"] <= P.tasks.grip_tolerance.angle_deg and part["height_above_desk_mm"] == 0.0
    assert first["polish"]["force_peak_n"] <= 5.5 and first["polish"]["force_rms_error_n"] <= 0.1
    assert cycle["parts_per_hour"] == pytest.approx(3600 / cycle["cycle_time_s"], rel=1e-3)
    # the time-optimal segments kept the drives within their limits, and the report says so per segment
    assert data["torque"]["saturated_segments"] == 0 and data["torque"]["peak_ratio"] < 1.0
    assert all(s["peak_torque_ratio"] is not None and not s["torque_saturated"] for s in data["segments"])
    table = cycle_table(cycle, P)
    assert table.header == ["part", "1", "2"]
    assert {row[0]: row[1:] for row in table.rows}["result"] == ["succeeded", "rejected"]

"""Goal parsing: anything on /task_goal is either a goal or a GoalError naming the problem."""

from __future__ import annotations

import json

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from irb1200_tasks import goals
from irb1200_tasks.goals import TASKS, Goal, GoalError, parse_goal


@pytest.mark.parametrize(
    "text,problem",
    [
        ("Pick", "unknown task"),
        ("fly", "unknown task"),
        ("", "unknown task"),
        ("{not json", "not valid JSON"),
        ("[1, 2]", "must be an object"),
        ('{"task": "pick", "controller": "pid"}', "unknown controller"),
        ('{"task": "pick", "duration": NaN}', "not a number"),
        ('{"task": "pick", "duration": Infinity}', "not a number"),
        ('{"task": "pick", "duration": -1}', "outside"),
        ('{"task": "pick", "kp": 100000.1}', "outside"),
        ('{"task": "pick", "duration": "1"}', "must be a number"),
        ('{"task": "pick", "rate_feedforward": 1}', "true or false"),
        ('{"task": "pick", "payload": -2}', "outside"),
        ('{"task": "pick", "speed": 2}', "unknown option"),
        ('{"task": null}', "unknown task"),
        ("pick" * 2000, "characters long"),
        ("pïck", "unknown task"),
        ("move", "JSON object"),
        ('{"task": "move"}', 'either "joints" or "pose"'),
        ('{"task": "move", "joints": [0, 0, 0, 0, 0]}', "list of 6 finite numbers"),
        ('{"task": "move", "joints": [0, 0, 0, 0, 0, NaN]}', "not a number"),
        ('{"task": "move", "joints": [0, 0, 0, 0, 0, true]}', "list of 6 finite numbers"),
        ('{"task": "move", "joints": [0, 0, 0, 0, 0, 0], "path": "line"}', "joint path"),
        ('{"task": "move", "joints": [0, 0, 0, 0, 0, 0], "pose": {}}', 'either "joints" or "pose"'),
        ('{"task": "move", "pose": {"position": [0.5, 0, 0.5]}}', "pose must be"),
        ('{"task": "move", "pose": {"position": [0.5, 0], "orientation": [0, 0, 0, 1]}}', "3 finite numbers"),
        ('{"task": "move", "pose": {"position": [0.5, 0, 0.5], "orientation": [0, 0, 0, 2]}}', "unit quaternion"),
        ('{"task": "move", "pose": {"position": [0.5, 0, 0.5], "orientation": [0, 0, 0, 1]}, "path": "arc"}',
         "path must be one of"),
        ('{"task": "pick", "joints": [0, 0, 0, 0, 0, 0]}', "unknown option"),
    ],
)
def test_bad_goals_are_rejected_with_the_reason(text, problem):
    with pytest.raises(GoalError, match=problem):
        parse_goal(text)


def test_good_goals():
    assert parse_goal("mission") == Goal("mission")
    goal = parse_goal('{"task": "laser", "controller": "rate", "rate_gain": 100, "payload": 2}')
    assert (goal.task, goal.controller, goal.options) == ("laser", "rate", {"rate_gain": 100.0, "payload": 2.0})
    goal = parse_goal('{"task": "move", "joints": [0, 0.1, 0, 0, 0, 1], "duration": 2}')
    assert goal.options == {"joints": (0.0, 0.1, 0.0, 0.0, 0.0, 1.0), "path": "joint", "duration": 2.0}
    goal = parse_goal('{"task": "move", "pose": {"position": [0.5, 0, 0.6], "orientation": [0, 0.0006, 0, 1]},'
                      ' "path": "line"}')
    (position, quat), path = goal.options["pose"], goal.options["path"]
    assert position == (0.5, 0.0, 0.6) and path == "line"
    assert sum(x * x for x in quat) == pytest.approx(1.0, abs=1e-15)  # normalised


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=12), children, max_size=4),
    max_leaves=12,
)
GOAL_OBJECTS = st.fixed_dictionaries(
    {"task": st.sampled_from(TASKS + ("abort", "Pick", "")) | JSON_VALUES},
    optional={
        "controller": st.sampled_from(("angle", "rate", "torque", "hybrid", "PID")) | JSON_VALUES,
        "duration": JSON_VALUES,
        "kp": JSON_VALUES,
        "payload": st.sampled_from(("estimate", "none")) | JSON_VALUES,
    },
)


@settings(max_examples=1500, deadline=None)
@given(st.one_of(st.text(max_size=200), JSON_VALUES.map(json.dumps), GOAL_OBJECTS.map(json.dumps)))
def test_any_text_is_a_goal_or_a_goal_error(text):
    try:
        goal = parse_goal(text)
    except GoalError as err:
        assert str(err)  # a reason to report
        return
    assert goal.task in TASKS + ("abort",)


@pytest.mark.parametrize("key", ["duration", "rate_gain", "kp", "kd"])
def test_number_options_take_their_bounds_and_nothing_beyond(key):
    lo, hi = goals.NUMBER_OPTIONS[key]
    for value in (lo, hi):
        assert goals.parse_goal(json.dumps({"task": "home", key: value})).options[key] == value
    for value in (lo * (1 - 1e-6), hi * (1 + 1e-6)):
        with pytest.raises(goals.GoalError, match="outside"):
            goals.parse_goal(json.dumps({"task": "home", key: value}))


def test_a_payload_mass_goes_up_to_the_maximum_and_no_further():
    for mass in (0.0, goals.MAX_PAYLOAD):
        assert goals.parse_goal(json.dumps({"task": "pick", "payload": mass})).options["payload"] == mass
    for mass in (goals.MAX_PAYLOAD + 0.01, -0.01):
        with pytest.raises(goals.GoalError, match="outside"):
            goals.parse_goal(json.dumps({"task": "pick", "payload": mass}))


def test_a_pose_goal_needs_a_unit_quaternion_to_a_thousandth():
    def goal(norm: float) -> str:
        return json.dumps({"task": "move", "pose": {"position": [0.4, 0.0, 0.5], "orientation": [0.0, norm, 0.0, 0.0]}})

    assert goals.parse_goal(goal(1.0009)).options["pose"][1] == (0.0, 1.0, 0.0, 0.0)  # normalized
    for norm in (1.002, 0.998):
        with pytest.raises(goals.GoalError, match="unit quaternion"):
            goals.parse_goal(goal(norm))

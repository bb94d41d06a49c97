"""Goals (no ROS, no model): what a /task_goal text may ask for, parsed and checked.

The command line checks a goal with it before it starts the graph, without loading what
carries a goal out (tasks.py: the planner, the model, the control laws).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field

from irb1200_control.law_names import LAWS

TASKS = ("pick", "estimate_payload", "identify_load", "laser", "polish", "place", "home", "move", "mission", "cycle")
COMMANDS = ("abort",)
MAX_GOAL_LENGTH = 4096
# option name -> (type, lower bound, upper bound) for numbers
NUMBER_OPTIONS = {
    "duration": (0.2, 30.0),
    "rate_gain": (1.0, 1000.0),
    "kp": (1.0, 1e5),
    "kd": (1.0, 1e4),
}
BOOL_OPTIONS = ("rate_feedforward",)
MOVE_PATHS = ("joint", "line")  # a pose goal: jtraj to the nearest IK solution, or ctraj
PAYLOAD_CHOICES = ("estimate", "none")  # or a known mass in kg
MAX_PAYLOAD = 20.0
MAX_PARTS = 100  # a cycle goal's bound before the trays are asked
TIMINGS = ("optimal", "fixed")  # a cycle's free-space segments: time-optimal (the default), or the config's durations
DEFAULT_CONTROLLER = "torque"


class GoalError(ValueError):
    """A goal that is not understood: rejected, nothing moves."""


@dataclass
class Goal:
    task: str
    controller: str = DEFAULT_CONTROLLER
    options: dict = field(default_factory=dict)


def goal_label(text: str) -> str:
    """The task name the sequencer will report the goal under."""
    try:
        obj = json.loads(text)
        if isinstance(obj, dict) and isinstance(obj.get("task"), str):
            return obj["task"][:40]
    except (ValueError, RecursionError):
        pass
    return text.strip()[:40]


def parse_goal(text: str, default_controller: str = DEFAULT_CONTROLLER) -> Goal:
    """The goal a /task_goal text asks for; a goal that names no controller runs under
    `default_controller`. GoalError naming what is wrong."""
    if not isinstance(text, str):
        raise GoalError("goal must be a string")
    if len(text) > MAX_GOAL_LENGTH:
        raise GoalError(f"goal is {len(text)} characters long (at most {MAX_GOAL_LENGTH})")
    stripped = text.strip()
    if not stripped.startswith("{"):
        if stripped == "move":
            raise GoalError('a move goal is a JSON object with "joints" or "pose"')
        if stripped in TASKS or stripped in COMMANDS:
            return Goal(stripped, default_controller)
        try:
            json.loads(stripped)
        except (ValueError, RecursionError):
            raise GoalError(f"unknown task {stripped[:40]!r} (one of {', '.join(TASKS + COMMANDS)})") from None
        raise GoalError("a JSON goal must be an object")
    try:
        obj = json.loads(stripped, parse_constant=_reject_constant)
    except (json.JSONDecodeError, GoalError) as err:
        raise GoalError(f"goal is not valid JSON: {err}") from None
    if not isinstance(obj, dict):
        raise GoalError("a JSON goal must be an object")
    obj = dict(obj)
    task = obj.pop("task", None)
    if not isinstance(task, str) or task not in TASKS + COMMANDS:
        raise GoalError(f"unknown task {str(task)[:40]!r} (one of {', '.join(TASKS + COMMANDS)})")
    controller = obj.pop("controller", default_controller)
    if not isinstance(controller, str) or controller not in LAWS:
        raise GoalError(f"unknown controller {str(controller)[:40]!r} (one of {', '.join(LAWS)})")
    options = {}
    for key, value in obj.items():
        if key in NUMBER_OPTIONS:
            lo, hi = NUMBER_OPTIONS[key]
            if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
                raise GoalError(f"{key} must be a number")
            if not lo <= value <= hi:
                raise GoalError(f"{key} = {value} is outside [{lo}, {hi}]")
            options[key] = float(value)
        elif key == "payload":
            if isinstance(value, str) and value in PAYLOAD_CHOICES:
                options[key] = value
            elif isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value):
                if not 0.0 <= value <= MAX_PAYLOAD:
                    raise GoalError(f"payload = {value} kg is outside [0, {MAX_PAYLOAD}]")
                options[key] = float(value)
            else:
                raise GoalError(f"payload must be {' or '.join(PAYLOAD_CHOICES)} or a mass in kg")
        elif key in BOOL_OPTIONS:
            if not isinstance(value, bool):
                raise GoalError(f"{key} must be true or false")
            options[key] = value
        elif key in ("joints", "pose", "path") and task == "move":
            options[key] = value
        elif key == "timing" and task == "cycle":
            if value not in TIMINGS:
                raise GoalError(f"timing must be one of {', '.join(TIMINGS)}")
            options[key] = value
        elif key == "speed_scale" and task == "cycle":
            if isinstance(value, bool) or not isinstance(value, int | float) or not 0.0 < value <= 1.0:
                raise GoalError("speed_scale must be a number in (0, 1]")
            options[key] = float(value)
        elif key == "parts" and task == "cycle":
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_PARTS:
                raise GoalError(f"parts must be a whole number from 1 to {MAX_PARTS}")
            options[key] = value
        else:
            raise GoalError(f"unknown option {str(key)[:40]!r}")
    if task == "move":
        options.update(_move_target(options))
    return Goal(task, controller, options)


def _numbers(value, count: int, what: str) -> tuple[float, ...]:
    if (
        not isinstance(value, list)
        or len(value) != count
        or any(isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x) for x in value)
    ):
        raise GoalError(f"{what} must be a list of {count} finite numbers")
    return tuple(float(x) for x in value)


def _move_target(options: dict) -> dict:
    """A move goal's target: six joint angles (rad), or a tool0 pose in the base frame
    ({"position": [x, y, z], "orientation": [qx, qy, qz, qw]}) reached along `path`."""
    if ("joints" in options) == ("pose" in options):
        raise GoalError('a move goal needs either "joints" or "pose"')
    path = options.get("path", "joint")
    if path not in MOVE_PATHS:
        raise GoalError(f"path must be one of {', '.join(MOVE_PATHS)}")
    if "joints" in options:
        if "path" in options and path != "joint":
            raise GoalError('a "joints" target moves along a joint path')
        return {"joints": _numbers(options["joints"], 6, "joints"), "path": "joint"}
    pose = options["pose"]
    if not isinstance(pose, dict) or set(pose) != {"position", "orientation"}:
        raise GoalError('pose must be {"position": [x, y, z], "orientation": [qx, qy, qz, qw]}')
    position = _numbers(pose["position"], 3, "pose position")
    quat = _numbers(pose["orientation"], 4, "pose orientation")
    norm = math.sqrt(sum(x * x for x in quat))
    if abs(norm - 1.0) > 1e-3:
        raise GoalError(f"pose orientation must be a unit quaternion (its norm is {norm:.4g})")
    return {"pose": (position, tuple(x / norm for x in quat)), "path": path}


def _reject_constant(name: str):
    raise GoalError(f"{name} is not a number a goal may hold")

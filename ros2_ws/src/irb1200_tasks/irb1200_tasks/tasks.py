"""Goals and tasks (no ROS).

A goal is a task name or a JSON object {"task": name, options...}. A task is a generator
of actions (Move, Grip, Report); the sequencer node carries each action out and sends
the resulting Observation back in. `dry_run` plays a task against its own plans, so a goal
that cannot be planned is rejected before anything moves.
"""

from __future__ import annotations

import json
import math
from collections.abc import Generator
from dataclasses import dataclass, field

import numpy as np
from irb1200_control.laws import LAWS, Gains
from irb1200_description import trajectory as tr

from .planning import PlanError, Planner

TASKS = ("pick", "laser", "home", "mission")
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
DEFAULT_CONTROLLER = "torque"


class GoalError(ValueError):
    """A goal that is not understood: rejected, nothing moves."""


class TaskFailed(RuntimeError):
    """A task that started and could not finish."""


@dataclass
class Goal:
    task: str
    controller: str = DEFAULT_CONTROLLER
    options: dict = field(default_factory=dict)


def parse_goal(text: str) -> Goal:
    if not isinstance(text, str):
        raise GoalError("goal must be a string")
    if len(text) > MAX_GOAL_LENGTH:
        raise GoalError(f"goal is {len(text)} characters long (at most {MAX_GOAL_LENGTH})")
    stripped = text.strip()
    if not stripped.startswith("{"):
        if stripped in TASKS or stripped in COMMANDS:
            return Goal(stripped)
        raise GoalError(f"unknown task {stripped[:40]!r} (one of {', '.join(TASKS + COMMANDS)})")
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
    controller = obj.pop("controller", DEFAULT_CONTROLLER)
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
        elif key in BOOL_OPTIONS:
            if not isinstance(value, bool):
                raise GoalError(f"{key} must be true or false")
            options[key] = value
        else:
            raise GoalError(f"unknown option {str(key)[:40]!r}")
    return Goal(task, controller, options)


def _reject_constant(name: str):
    raise GoalError(f"{name} is not a number a goal may hold")


# -- actions -------------------------------------------------------------------------
@dataclass
class Observation:
    tick: int
    q: np.ndarray
    holding: bool = False


@dataclass
class Move:
    label: str  # task segment name, e.g. "pick", "laser/stroke"
    traj: tr.JointTrajectory
    gains: Gains


@dataclass
class Grip:
    close: bool


@dataclass
class Report:
    task: str
    state: str  # running | succeeded | failed
    reason: str = ""


Task = Generator[Move | Grip | Report, Observation, None]


class Context:
    """What the tasks need: the planner, the goal's options, the tolerances."""

    def __init__(self, planner: Planner, goal: Goal):
        self.planner = planner
        self.goal = goal
        p = planner.robot.params
        self.rate_gains = p.tasks["rate_gain"]
        tol = p.tasks["grip_tolerance"]
        self.grip_position = float(tol["position"])
        self.grip_angle = math.radians(float(tol["angle_deg"]))

    @property
    def duration(self) -> float | None:
        return self.goal.options.get("duration")

    def gains(self, task: str) -> Gains:
        o = self.goal.options
        return Gains(
            law=self.goal.controller,
            rate_gain=o.get("rate_gain", float(self.rate_gains.get(task, 60.0))),
            rate_feedforward=o.get("rate_feedforward", False),
            kp=o.get("kp", Gains.kp),
            kd=o.get("kd", Gains.kd),
        ).validated()


def pick(ctx: Context, obs: Observation) -> Task:
    obs = yield Grip(False)
    obs = yield Move("pick", ctx.planner.pick(obs.q, ctx.duration), ctx.gains("pick"))
    dp, da = ctx.planner.pose_error(obs.q, ctx.planner.poses["pick"])
    if dp > ctx.grip_position or da > ctx.grip_angle:
        raise TaskFailed(
            f"tool is {1000 * dp:.2f} mm / {math.degrees(da):.2f} deg from the pick pose "
            f"(allowed {1000 * ctx.grip_position:.1f} mm / {math.degrees(ctx.grip_angle):.1f} deg): gripper left open"
        )
    obs = yield Grip(True)
    if not obs.holding:
        raise TaskFailed("gripper closed but holds no workpiece")
    return obs


def laser(ctx: Context, obs: Observation) -> Task:
    gains = ctx.gains("laser")
    obs = yield Move("laser/approach", ctx.planner.laser_approach(obs.q, ctx.duration), gains)
    out, back = ctx.planner.laser_strokes(obs.q, ctx.duration)
    obs = yield Move("laser/stroke", out, gains)
    obs = yield Move("laser/return", back, gains)
    return obs


def home(ctx: Context, obs: Observation) -> Task:
    obs = yield Move("home", ctx.planner.home(obs.q, ctx.duration), ctx.gains("home"))
    return obs


MISSION = ("pick", "laser", "home")
TASK_FUNCTIONS = {"pick": pick, "laser": laser, "home": home}


def run_task(ctx: Context, obs: Observation) -> Task:
    """The goal's task, with a Report for it (and for each sub-task of a mission)."""
    names = MISSION if ctx.goal.task == "mission" else (ctx.goal.task,)
    yield Report(ctx.goal.task, "running")
    for name in names:
        if len(names) > 1:
            yield Report(name, "running")
        try:
            obs = yield from TASK_FUNCTIONS[name](ctx, obs)
        except (TaskFailed, PlanError) as err:
            if len(names) > 1:
                yield Report(name, "failed", str(err))
            raise
        if len(names) > 1:
            yield Report(name, "succeeded")
    yield Report(ctx.goal.task, "succeeded")


def dry_run(ctx: Context, obs: Observation) -> None:
    """Play the task against its own plans (each Move ends exactly on its last sample, every
    grip holds); raises PlanError or TaskFailed if the real run could not go through."""
    task = run_task(ctx, obs)
    action = next(task)
    tick, q = obs.tick, obs.q.copy()
    holding = False
    try:
        while True:
            if isinstance(action, Move):
                tick += len(action.traj.t)
                q = action.traj.q[-1].copy()
            elif isinstance(action, Grip):
                holding = action.close
            action = task.send(Observation(tick, q, holding))
    except StopIteration:
        return

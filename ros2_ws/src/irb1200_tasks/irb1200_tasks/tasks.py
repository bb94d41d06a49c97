"""Goals and tasks (no ROS).

A goal is a task name or a JSON object {"task": name, options...}. A task is a generator
of actions (Move, Grip, Report); the sequencer node carries each action out and sends
the resulting Observation back in. `dry_run` plays a task against its own plans, so a goal
that cannot be planned is rejected before anything moves.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Generator
from dataclasses import dataclass, field, replace

import numpy as np
from irb1200_control.laws import GAIN_NAMES, LAWS, Gains
from irb1200_description import trajectory as tr
from irb1200_description.load import Load
from irb1200_description.scene import Collision

from .planning import PlanError, Planner

TASKS = ("pick", "estimate_payload", "identify_load", "laser", "polish", "home", "move", "mission")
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
GOAL_GAINS = tuple(name for name in (*NUMBER_OPTIONS, *BOOL_OPTIONS) if name in GAIN_NAMES)  # for its own segments
MOVE_PATHS = ("joint", "line")  # a pose goal: jtraj to the nearest IK solution, or ctraj
PAYLOAD_CHOICES = ("estimate", "none")  # or a known mass in kg
MAX_PAYLOAD = 20.0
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


# -- actions -------------------------------------------------------------------------
@dataclass
class Observation:
    tick: int
    q: np.ndarray
    holding: bool = False
    payload: tuple[float, float] | None = None  # the last estimate: mass, standard error (kg)
    load: Load | None = None  # the last estimate's load data (the grip's shape after a mass estimate)
    load_status: dict | None = None  # its values and standard errors, as the estimator gave them


@dataclass
class Move:
    label: str  # task segment name, e.g. "pick", "laser/stroke"
    traj: tr.JointTrajectory
    gains: dict  # the gains this segment names (its law always) over the controller's own parameters
    payload: Load | None  # what the controller's model carries during the segment (None: nothing)
    clearance: float = math.inf  # m: the planned path's smallest distance outside the planned contacts
    closest: tuple[str, str] | None = None  # the pair at that distance
    allowed: tuple = ()  # the planned contacts: pairs of body names


@dataclass
class Grip:
    close: bool


@dataclass
class AwaitEstimate:
    """Wait for the payload estimate of the identification segment that ended at `tick`."""

    tick: int


@dataclass
class Report:
    task: str
    state: str  # running | succeeded | failed
    reason: str = ""
    extra: dict = field(default_factory=dict)


Task = Generator[Move | Grip | AwaitEstimate | Report, Observation, None]


class Context:
    """What the tasks need: the planner, the goal's options, the tolerances, and where the
    reference stands: each segment starts where the previous one's reference ended (the
    controller takes up the tracking error), so a goal's plans do not depend on how well
    the arm tracked, and the plans made by `dry_run` are the ones the run uses.
    It also follows the gripper as planned (holding, and where a free workpiece stands:
    `workpiece` is the tool0 pose that grips it), so that every path is checked against the
    scene as it will be."""

    def __init__(
        self, planner: Planner, goal: Goal, q: np.ndarray, holding: bool = False, workpiece: np.ndarray | None = None
    ):
        self.planner = planner
        self.goal = goal
        self.q_ref = np.array(q, dtype=float)
        self.holding = holding
        self.workpiece = planner.scene.desk_grip_pose(planner.robot.params) if workpiece is None else workpiece
        self._plans: dict = {}
        self._checks: dict = {}
        # what the controller's model carries: a goal may name a mass (or "none"); a mission
        # always identifies the payload, then carries the estimate unless told otherwise
        self.payload_choice = goal.options.get("payload", "estimate")
        known = self.payload_choice if isinstance(self.payload_choice, float) else 0.0
        self.payload_params = planner.robot.params.payload
        self.payload = self.payload_params.load(known) if known > 0.0 and goal.task != "mission" else None
        self.identification_condition = math.nan  # of the load identification's motion, once planned
        p = planner.robot.params
        self.rate_gains = p.tasks.rate_gain
        tol = p.tasks.grip_tolerance
        self.grip_position = tol.position
        self.grip_angle = math.radians(tol.angle_deg)

    @property
    def duration(self) -> float | None:
        return self.goal.options.get("duration")

    def plan(self, method: str, *args) -> tr.JointTrajectory | list[tr.JointTrajectory]:
        """planner.<method>(q_ref, *args), made once per start point."""
        key = (method, self.q_ref.tobytes(), args)
        if key not in self._plans:
            self._plans[key] = getattr(self.planner, method)(self.q_ref.copy(), *args)
        return self._plans[key]

    def move(self, label: str, traj: tr.JointTrajectory, task: str, law: str | None = None, allowed=(),
             torque_joints: int | None = None) -> Move:
        """The segment, checked for collisions along its whole path: only the `allowed`
        contacts (pairs of names) may happen (PlanError names the pair and the time)."""
        key = (label, id(traj), self.holding, self.workpiece.tobytes(), tuple(allowed))
        if key not in self._checks:
            scene = self.planner.scene
            scene.set_workpiece(self.workpiece)
            try:
                self._checks[key] = scene.check_path(traj.q, 1.0 / self.planner.rate, self.holding, allowed)
            except Collision as err:
                raise PlanError(f"{label}: {err}") from None
        check = self._checks[key]
        self.q_ref = traj.q[-1].copy()
        return Move(label, traj, self.gains(task, law, torque_joints), self.payload, check.clearance, check.closest,
                    tuple(map(tuple, allowed)))

    def carry(self, estimate: Load) -> None:
        """What later segments carry, by the goal's payload choice: the estimate, nothing, or
        the named mass on the grip's shape."""
        choice = self.payload_choice
        if choice == "estimate":
            self.payload = estimate
        else:
            self.payload = None if choice == "none" else self.payload_params.load(choice)

    def grip(self, close: bool) -> Grip:
        """The gripper action; what the plan assumes from here on (a release leaves the
        workpiece where the tool is)."""
        if not close and self.holding:
            self.workpiece = self.planner.robot.kin.fkine(self.q_ref)
        self.holding = close
        return Grip(close)

    def gains(self, task: str, law: str | None = None, torque_joints: int | None = None) -> dict:
        """The gains a segment of `task` names; every other gain is the controller's parameter.
        Its law always (the task's, else the goal's controller), `torque_joints` where the task
        needs it, the gains the goal names, and under the rate law the task's rate gain from
        the config (the report's k per task, where it has one) unless the goal names one."""
        law = law or self.goal.controller
        named = {"law": law}
        if torque_joints is not None:
            named["torque_joints"] = torque_joints
        named.update((k, v) for k, v in self.goal.options.items() if k in GOAL_GAINS)
        if law == "rate" and "rate_gain" not in named and task in self.rate_gains:
            named["rate_gain"] = float(self.rate_gains[task])
        Gains().with_(**named)  # a bad value fails the plan, not the segment
        return named


def pick(ctx: Context, obs: Observation) -> Task:
    """To the workpiece's top (the gripper may touch it), close, lift it off the desk."""
    obs = yield ctx.grip(False)
    obs = yield ctx.move("pick", ctx.plan("pick", ctx.duration), "pick", allowed=[("gripper", "workpiece")])
    dp, da = ctx.planner.pose_error(obs.q, ctx.planner.poses["pick"])
    if dp > ctx.grip_position or da > ctx.grip_angle:
        raise TaskFailed(
            f"tool is {1000 * dp:.2f} mm / {math.degrees(da):.2f} deg from the pick pose "
            f"(allowed {1000 * ctx.grip_position:.1f} mm / {math.degrees(ctx.grip_angle):.1f} deg): gripper left open"
        )
    obs = yield ctx.grip(True)
    if not obs.holding:
        raise TaskFailed("gripper closed but holds no workpiece")
    obs = yield ctx.move("pick/lift", ctx.plan("lift"), "pick")
    return obs


def estimate_payload(ctx: Context, obs: Observation, label: str = "estimate_payload/excitation") -> Task:
    """Identification motion under computed torque (the controller's model as it stands),
    then the estimator's mass (on the grip's COM and shape); later segments carry it."""
    excitation = ctx.plan("excitation")
    # the wrist position-driven: computed torque on its light bodies would let the load the
    # model lacks throw it about
    obs = yield ctx.move(label, excitation, "estimate_payload", law="torque", torque_joints=3)
    obs = yield AwaitEstimate(obs.tick - 1)
    ctx.carry(ctx.payload_params.load(obs.payload[0]))
    return obs


def identify_load(ctx: Context, obs: Observation) -> Task:
    """The whole load, as ABB's LoadIdentify: the mass first (the wrist position-driven, so
    that the unknown load cannot throw it about), then, carrying that mass on the grip's shape,
    the identification motion (Planner.identification) with all six joints under computed
    torque, and the estimator's ten parameters; later segments carry the identified load."""
    obs = yield from estimate_payload(ctx, obs, "identify_load/mass")
    mass_only = ctx.payload_params.load(obs.payload[0])
    obs = yield ctx.move("identify_load/approach", ctx.plan("identification_pose"), "identify_load")
    traj, condition = ctx.plan("identification")
    ctx.identification_condition = condition
    move = ctx.move("identify_load/excitation", traj, "identify_load", law="torque", torque_joints=6)
    obs = yield replace(move, payload=mass_only)
    obs = yield AwaitEstimate(obs.tick - 1)
    ctx.carry(obs.load)
    return obs


def laser(ctx: Context, obs: Observation) -> Task:
    obs = yield ctx.move("laser/approach", ctx.plan("laser_approach", ctx.duration), "laser")
    out, back = ctx.plan("laser_strokes", ctx.duration)
    obs = yield ctx.move("laser/stroke", out, "laser")
    obs = yield ctx.move("laser/return", back, "laser")
    return obs


def polish(ctx: Context, obs: Observation) -> Task:
    """To a standoff short of the pulley, then the hybrid law approaches, presses with the
    polishing force and slides the workpiece over the arc; then retract."""
    obs = yield ctx.move("polish/approach", ctx.plan("polish_approach", ctx.duration), "polish")
    sweep = ctx.plan("polish_sweep")
    obs = yield ctx.move("polish/sweep", sweep, "polish", law="hybrid", allowed=[("workpiece", "pulley")])
    obs = yield ctx.move("polish/retract", ctx.plan("polish_retract"), "polish")
    return obs


def home(ctx: Context, obs: Observation) -> Task:
    obs = yield ctx.move("home", ctx.plan("home", ctx.duration), "home")
    return obs


def move(ctx: Context, obs: Observation) -> Task:
    """Anywhere in the cell: to six joint angles, or to a tool0 pose along a joint path (to
    the IK solution nearest the current joints) or a straight line."""
    o = ctx.goal.options
    if "joints" in o:
        traj = ctx.plan("move_joints", o["joints"], ctx.duration)
    else:
        traj = ctx.plan("move_pose", o["pose"], o["path"], ctx.duration)
    obs = yield ctx.move("move", traj, "move")
    return obs


MISSION = ("pick", "identify_load", "laser", "polish", "home")
TASK_FUNCTIONS = {
    "pick": pick,
    "estimate_payload": estimate_payload,
    "identify_load": identify_load,
    "laser": laser,
    "polish": polish,
    "home": home,
    "move": move,
}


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
        extra = {}
        if name in ("estimate_payload", "identify_load"):
            extra = {"mass": round(obs.payload[0], 6), "mass_std": round(obs.payload[1], 6)}
        if name == "identify_load":
            extra["load"] = obs.load_status or {}
            extra["condition"] = round(ctx.identification_condition, 4)
        if len(names) > 1:
            yield Report(name, "succeeded", extra=extra)
    yield Report(ctx.goal.task, "succeeded", extra=extra if len(names) == 1 else {})


def dry_run(ctx: Context, obs: Observation) -> list[Move | Grip]:
    """Play the task against its own plans (each Move ends exactly on its last sample, every
    grip holds); raises PlanError or TaskFailed if the real run could not go through, else
    returns its moves and grips in order. Plays on a copy of ctx that shares its plan cache:
    ctx is left as it was, its plans made."""
    ctx = copy.copy(ctx)
    task = run_task(ctx, obs)
    action = next(task)
    tick, q = obs.tick, obs.q.copy()
    holding = False
    actions = []
    try:
        while True:
            if isinstance(action, Move):
                tick += len(action.traj.t)
                q = action.traj.q[-1].copy()
            elif isinstance(action, Grip):
                holding = action.close
            if isinstance(action, Move | Grip):
                actions.append(action)
            if isinstance(action, AwaitEstimate):  # stands in for any estimate: the nominal workpiece
                nominal = ctx.payload_params.load()
                action = task.send(Observation(tick, q, holding, (nominal.mass, 0.0), nominal))
                continue
            action = task.send(Observation(tick, q, holding))
    except StopIteration:
        return actions

"""Tasks (no ROS): what a goal (goals.py) asks for, carried out.

A task is a generator of actions (Move, Grip, Report); the sequencer node carries each
action out and sends the resulting Observation back in. `dry_run` plays a task against its
own plans, so a goal that cannot be planned is rejected before anything moves.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Generator
from dataclasses import dataclass, field, replace

import numpy as np
from irb1200_control.laws import GAIN_NAMES, Gains
from irb1200_description import trajectory as tr
from irb1200_description.load import Load
from irb1200_description.scene import Collision, settled_grip_pose

from .goals import BOOL_OPTIONS, NUMBER_OPTIONS, TIMINGS, Goal
from .planning import Fastest, PlanError, Planner

GOAL_GAINS = tuple(name for name in (*NUMBER_OPTIONS, *BOOL_OPTIONS) if name in GAIN_NAMES)  # for its own segments
WHOLE_RUNS = ("mission", "cycle")  # goals that identify the load themselves
ESTIMATING_TASKS = ("estimate_payload", "identify_load")  # the tasks whose statuses carry the load's estimate


class TaskFailed(RuntimeError):
    """A task that started and could not finish."""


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
    It also follows the gripper and the parts as planned (`parts`: per part, the tool0 pose
    that grips it where it stands, None while it is held; `held`: which one the gripper
    holds), so that every path is checked against the scene as it will be."""

    def __init__(self, planner: Planner, goal: Goal, q: np.ndarray, holding: bool = False, parts=None):
        self.planner = planner
        self.goal = goal
        self.q_ref = np.array(q, dtype=float)
        p = planner.robot.params
        self.parts = [None if T is None else np.array(T, dtype=float)
                      for T in (planner.scene.start_grip_poses(p) if parts is None else parts)]
        self.held = next((k for k, T in enumerate(self.parts) if T is None), None) if holding else None
        if holding and self.held is None and self.parts:  # the part that stood nearest the tool
            tool = planner.robot.kin.fkine(self.q_ref)[:3, 3]
            self.held = int(np.argmin([np.linalg.norm(T[:3, 3] - tool) for T in self.parts]))
            self.parts[self.held] = None
        self.holding = holding
        self._plans: dict = {}
        self._checks: dict = {}
        # what the controller's model carries: a goal may name a mass (or "none"); a mission
        # always identifies the payload, then carries the estimate unless told otherwise
        self.payload_choice = goal.options.get("payload", "estimate")
        known = self.payload_choice if isinstance(self.payload_choice, float) else 0.0
        self.payload_params = p.payload
        self.payload = self.payload_params.load(known) if known > 0.0 and goal.task not in WHOLE_RUNS else None
        self.identification_condition = math.nan  # of the load identification's motion, once planned
        self.rate_gains = p.tasks.rate_gain
        tol = p.tasks.grip_tolerance
        self.grip_position = tol.position
        self.grip_angle = math.radians(tol.angle_deg)

    def check_pose(self, q: np.ndarray, target: np.ndarray, what: str, otherwise: str) -> None:
        """TaskFailed unless tool0 at q is within the grip tolerance of `target` (the `what`
        pose); `otherwise` says what then stays as it is."""
        dp, da = self.planner.pose_error(q, target)
        if dp > self.grip_position or da > self.grip_angle:
            raise TaskFailed(
                f"tool is {1000 * dp:.2f} mm / {math.degrees(da):.2f} deg from the {what} pose (allowed "
                f"{1000 * self.grip_position:.1f} mm / {math.degrees(self.grip_angle):.1f} deg): {otherwise}"
            )

    def free_parts(self) -> list[np.ndarray]:
        return [T for T in self.parts if T is not None]

    def slot_taken(self, xy) -> bool:
        """Whether a free part stands on (or over) the slot at xy."""
        reach = self.payload_params.diameter
        return any(math.dist(T[:2, 3], xy) < reach for T in self.free_parts())

    def free_slot(self, tray: str) -> np.ndarray:
        """The grip pose of the first free slot of a tray ("output", or "reject": one slot)."""
        p = self.planner.robot.params
        slots = p.cell.trays.output if tray == "output" else [p.cell.trays.reject]
        for xy in slots:
            if not self.slot_taken(xy):
                return self.planner.scene.slot_grip_pose(p, xy)
        raise PlanError(f"the {tray} tray is full")

    def waiting_parts(self) -> list[int]:
        """The parts standing in input slots, in the slots' order."""
        out = []
        for xy in self.planner.robot.params.cell.trays.input:
            out += [k for k, T in enumerate(self.parts)
                    if T is not None and math.dist(T[:2, 3], xy) < self.grip_position and k not in out]
        return out

    @property
    def duration(self) -> float | None:
        return self.goal.options.get("duration")

    @property
    def free(self) -> float | Fastest | None:
        """A free-space segment's timing: a cycle's are time-optimal (unless its goal asks for
        the fixed durations), with the load the arm carries now; others take `duration`."""
        o = self.goal.options
        if self.goal.task != "cycle" or o.get("timing", TIMINGS[0]) != TIMINGS[0]:
            return self.duration
        return Fastest(o.get("speed_scale", self.planner.robot.params.tasks.time_optimal.speed_scale), self.payload)

    def plan(self, method: str, *args) -> tr.JointTrajectory | list[tr.JointTrajectory]:
        """planner.<method>(q_ref, *args), made once per start point."""
        key = (method, self.q_ref.tobytes(), tuple(a.tobytes() if isinstance(a, np.ndarray) else a for a in args))
        if key not in self._plans:
            self._plans[key] = getattr(self.planner, method)(self.q_ref.copy(), *args)
        return self._plans[key]

    def move(self, label: str, traj: tr.JointTrajectory, task: str, law: str | None = None, allowed=(),
             torque_joints: int | None = None) -> Move:
        """The segment, checked for collisions along its whole path: only the `allowed`
        contacts (pairs of names) may happen (PlanError names the pair and the time)."""
        free = self.free_parts()
        key = (label, id(traj), self.holding, b"".join(T.tobytes() for T in free), tuple(allowed))
        if key not in self._checks:
            scene = self.planner.scene
            scene.set_parts(free)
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
        """The gripper action; what the plan assumes from here on: a close holds the part
        whose top the tool is at, a release leaves it where the tool is (settled onto the
        desk, as the plant's gripper does) and the model carrying nothing."""
        T = self.planner.robot.kin.fkine(self.q_ref)
        if close and not self.holding:
            gaps = [math.inf if P is None else float(np.linalg.norm(P[:3, 3] - T[:3, 3])) for P in self.parts]
            if gaps and min(gaps) <= self.grip_position:
                self.held = int(np.argmin(gaps))
                self.parts[self.held] = None
        elif not close and self.held is not None:
            self.parts[self.held] = settled_grip_pose(self.planner.robot.params, T)
            self.held = None
            self.payload = None  # the controller's model carries nothing from here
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


def pick(ctx: Context, obs: Observation, target: np.ndarray | None = None, lift: float | None = None) -> Task:
    """To the part's top (the gripper may touch it), close, lift it off the desk. `target`:
    where tool0 grips a part in a tray, reached from straight above (unless given: the
    config's pick pose, the one-part mission's, or where the first part stands if none is
    there, e.g. where the last place left it); `lift`: how high (the pick's lift height
    unless given)."""
    configured = ctx.planner.poses["pick"]
    p = ctx.planner.robot.params
    first_slot = ctx.planner.scene.slot_grip_pose(p, p.cell.trays.input[0])
    if target is None and not any(np.linalg.norm(T[:3, 3] - P[:3, 3]) <= ctx.grip_position
                                  for T in ctx.free_parts() for P in (configured, first_slot)):
        # the workpiece moved (by a place): the first part where it stands
        target = next(iter(ctx.free_parts()), None)
    target_pose = configured if target is None else target
    obs = yield ctx.grip(False)
    if target is not None:  # a part in a tray: come down to it from straight above
        obs = yield ctx.move("pick/approach", ctx.plan("above", target, ctx.free), "pick")
    traj = ctx.plan("pick", ctx.free, target)
    obs = yield ctx.move("pick", traj, "pick", allowed=[("gripper", "workpiece")])
    ctx.check_pose(obs.q, target_pose, "pick", "gripper left open")
    obs = yield ctx.grip(True)
    if not obs.holding:
        raise TaskFailed("gripper closed but holds no workpiece")
    obs = yield ctx.move("pick/lift", ctx.plan("lift", lift, ctx.free), "pick")
    return obs


def estimate_payload(ctx: Context, obs: Observation, label: str = "estimate_payload/excitation",
                     clear: bool = False) -> Task:
    """Identification motion under computed torque (the controller's model as it stands),
    then the estimator's mass (on the grip's COM and shape); later segments carry it. `clear`:
    then to where the load identification ends, clear of the cell (where a cycle's first part
    leaves for the laser: every part goes on from the same configuration)."""
    excitation = ctx.plan("excitation")
    # the wrist position-driven: computed torque on its light bodies would let the load the
    # model lacks throw it about
    obs = yield ctx.move(label, excitation, "estimate_payload", law="torque", torque_joints=3)
    obs = yield AwaitEstimate(obs.tick - 1)
    ctx.carry(ctx.payload_params.load(obs.payload[0]))
    if clear:
        moved = yield ctx.move("estimate_payload/approach", ctx.plan("identification_pose", ctx.free, True),
                               "estimate_payload")
        obs = replace(moved, payload=obs.payload, load=obs.load, load_status=obs.load_status)  # the estimate's
    return obs


def identify_load(ctx: Context, obs: Observation) -> Task:
    """The whole load, as ABB's LoadIdentify: the mass first (the wrist position-driven, so
    that the unknown load cannot throw it about), then, carrying that mass on the grip's shape,
    the identification motion (Planner.identification) with all six joints under computed
    torque, and the estimator's ten parameters; later segments carry the identified load."""
    obs = yield from estimate_payload(ctx, obs, "identify_load/mass")
    mass_only = ctx.payload_params.load(obs.payload[0])
    obs = yield ctx.move("identify_load/approach", ctx.plan("identification_pose", ctx.free), "identify_load")
    traj, condition = ctx.plan("identification")
    ctx.identification_condition = condition
    move = ctx.move("identify_load/excitation", traj, "identify_load", law="torque", torque_joints=6)
    obs = yield replace(move, payload=mass_only)
    obs = yield AwaitEstimate(obs.tick - 1)
    ctx.carry(obs.load)
    return obs


def laser(ctx: Context, obs: Observation) -> Task:
    obs = yield ctx.move("laser/approach", ctx.plan("laser_approach", ctx.free), "laser")
    out, back = ctx.plan("laser_strokes", ctx.duration)
    obs = yield ctx.move("laser/stroke", out, "laser")
    obs = yield ctx.move("laser/return", back, "laser")
    return obs


def polish(ctx: Context, obs: Observation) -> Task:
    """To a standoff short of the pulley, then the hybrid law approaches, presses with the
    polishing force and slides the workpiece over the arc; then retract."""
    obs = yield ctx.move("polish/approach", ctx.plan("polish_approach", ctx.free), "polish")
    sweep = ctx.plan("polish_sweep")
    obs = yield ctx.move("polish/sweep", sweep, "polish", law="hybrid", allowed=[("workpiece", "pulley")])
    obs = yield ctx.move("polish/retract", ctx.plan("polish_retract", ctx.free), "polish")
    return obs


def place(ctx: Context, obs: Observation, target: np.ndarray | None = None) -> Task:
    """Set the held part down on `target` (a slot's grip pose; the output tray's first free
    slot unless given): above it, straight down to `place_drop` above the desk, checked like
    the pick, let go (it settles onto the desk), straight up."""
    if not ctx.holding:
        raise PlanError("place: the gripper holds no part")
    p = ctx.planner.robot.params
    drop = np.array(ctx.free_slot("output") if target is None else target)
    drop[2, 3] += p.tasks.cycle.place_drop
    obs = yield ctx.move("place/approach", ctx.plan("above", drop, ctx.free), "place")
    obs = yield ctx.move("place", ctx.plan("put_down", drop, ctx.free), "place")
    ctx.check_pose(obs.q, drop, "place", "part kept")
    obs = yield ctx.grip(False)
    up = p.tasks.cycle.clear_height - p.tasks.cycle.place_drop
    obs = yield ctx.move("place/lift", ctx.plan("lift", up, ctx.free), "place")
    return obs


def home(ctx: Context, obs: Observation) -> Task:
    obs = yield ctx.move("home", ctx.plan("home", ctx.free), "home")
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
    "place": place,
    "home": home,
    "move": move,
}


def task_extra(ctx: Context, name: str, obs: Observation) -> dict:
    """What a task's final status carries: the estimate of a payload task."""
    extra = {}
    if name in ESTIMATING_TASKS:
        extra = {"mass": round(obs.payload[0], 6), "mass_std": round(obs.payload[1], 6)}
    if name == "identify_load":
        extra["load"] = obs.load_status or {}
        extra["condition"] = round(ctx.identification_condition, 4)
    return extra


def subtask(ctx: Context, name: str, obs: Observation, *args, times: dict | None = None) -> Task:
    """A task of a whole run, with its own running / succeeded (or failed) status; its sim
    seconds added to `times`."""
    yield Report(name, "running")
    start = obs.tick
    try:
        obs = yield from TASK_FUNCTIONS[name](ctx, obs, *args)
    except (TaskFailed, PlanError) as err:
        yield Report(name, "failed", str(err))
        raise
    if times is not None:
        times[name] = times.get(name, 0.0) + (obs.tick - start) / ctx.planner.rate
    yield Report(name, "succeeded", extra=task_extra(ctx, name, obs))
    return obs


def cycle(ctx: Context, obs: Observation) -> Generator[Move | Grip | AwaitEstimate | Report, Observation, dict]:
    """`parts` parts from the input tray, in its slots' order: each picked, lasered, polished
    and placed on the output tray's first free slot. The first part's whole load is
    identified and carried for the rest; each later part's mass is checked (estimate_payload)
    and one whose mass differs from the first's by more than `mass_tolerance` is set on the
    reject slot instead, the reason in its status. Then home. Returns what the cycle's final
    status carries: the parts placed and set aside, its time, the parts per hour."""
    p = ctx.planner.robot.params
    count = ctx.goal.options.get("parts", 1)
    waiting = ctx.waiting_parts()
    if len(waiting) < count:
        raise PlanError(f"the input tray holds {len(waiting)} parts, the goal asks for {count}")
    start, first, placed, rejected = obs.tick, None, 0, 0
    for n, k in enumerate(waiting[:count], start=1):
        yield Report("part", "running", extra={"part": n})
        part_start, times = obs.tick, {}
        target = ctx.parts[k]
        obs = yield from subtask(ctx, "pick", obs, target, p.tasks.cycle.clear_height, times=times)
        reason = ""
        if first is None:
            obs = yield from subtask(ctx, "identify_load", obs, times=times)
            first = (obs.payload[0], ctx.payload)
        else:
            obs = yield from subtask(ctx, "estimate_payload", obs, "estimate_payload/excitation", True, times=times)
            if abs(obs.payload[0] - first[0]) > p.tasks.cycle.mass_tolerance:
                reason = (f"part {n}: mass {obs.payload[0]:.3f} kg, the first part's {first[0]:.3f} kg "
                          f"(tolerance {p.tasks.cycle.mass_tolerance} kg): set aside")
            # the batch's load; a rejected part is carried as the mass found
            ctx.payload = ctx.payload_params.load(obs.payload[0]) if reason else first[1]
        if not reason:
            obs = yield from subtask(ctx, "laser", obs, times=times)
            obs = yield from subtask(ctx, "polish", obs, times=times)
        obs = yield from subtask(ctx, "place", obs, ctx.free_slot("reject") if reason else None, times=times)
        placed, rejected = placed + (not reason), rejected + bool(reason)
        seconds = (obs.tick - part_start) / ctx.planner.rate
        yield Report("part", "rejected" if reason else "succeeded", reason,
                     extra={"part": n, "cycle_time": round(seconds, 3),
                            "tasks": {name: round(t, 3) for name, t in times.items()}})
    obs = yield from subtask(ctx, "home", obs)
    seconds = (obs.tick - start) / ctx.planner.rate
    return {"parts": placed, "rejected": rejected, "cycle_time": round(seconds, 3),
            "parts_per_hour": round(3600.0 * placed / seconds, 2)}


def run_task(ctx: Context, obs: Observation) -> Task:
    """The goal's task, with a Report for it (and for each sub-task of a whole run)."""
    task = ctx.goal.task
    yield Report(task, "running")
    extra = {}
    if task == "mission":
        for name in MISSION:
            obs = yield from subtask(ctx, name, obs)
    elif task == "cycle":
        extra = yield from cycle(ctx, obs)
    else:
        obs = yield from TASK_FUNCTIONS[task](ctx, obs)
        extra = task_extra(ctx, task, obs)
    yield Report(task, "succeeded", extra=extra)


def dry_run(ctx: Context, obs: Observation) -> list[Move | Grip]:
    """Play the task against its own plans (each Move ends exactly on its last sample, every
    grip holds); raises PlanError or TaskFailed if the real run could not go through, else
    returns its moves and grips in order. Plays on a copy of ctx that shares its plan cache:
    ctx is left as it was, its plans made."""
    ctx = copy.copy(ctx)
    ctx.parts = list(ctx.parts)  # the plan moves them: its own list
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

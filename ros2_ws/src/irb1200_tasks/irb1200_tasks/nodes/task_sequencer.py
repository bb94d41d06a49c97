"""task_sequencer: turns goals on /task_goal into controller references, one segment at a time.

Each Move names its gains to the controller (its law, and what the goal or task names: the
controller's `segment_gains`) and its payload model (its parameter service), then publishes the
segment stamped with the tick the plant is paused at; the segment is done when a state
past its last point arrives (the plant pauses again there). Grips wait for the plant's
status to confirm. /task_status gets one JSON object per change of a goal's life.
One goal at a time: a goal that arrives while another runs is rejected; `abort` stops the
running goal with an empty trajectory stamped with the current tick: the controller brings
its reference to rest `abort_stop_time` after that stamp under the law already running
(nothing to wait for) and holds. A plant that brakes (its controller or
encoder went silent, or a command was refused) fails the running task and stops the
controller's segment the same way, so a restarted node resumes by holding, never mid-segment.
A callback that raises fails the running task; the node stays up.
Off the lockstep chain, it takes /joint_states in batches (`batch_period`; from the bus
when it shares a graph's process) and whenever a goal or the plant's status comes, and
reads the latest state of each batch only (an abort is stamped with its tick).
"""

from __future__ import annotations

import functools
import json
import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus
from irb1200_control.laws import LAWS, SEGMENT_GAINS
from irb1200_description import params as params_mod
from irb1200_description.load import LOAD_KEYS, Load
from irb1200_description.model import Robot
from irb1200_description.scene import pair_name, parse_parts_text
from irb1200_plumbing.cdr import joint_state_head, read_joint_state, write_joint_trajectory
from irb1200_plumbing.common import (
    EVENT_QOS,
    GRIPPER_COMMAND,
    JOINT_STATES,
    LATCHED_QOS,
    PAYLOAD_STATUS,
    PLANT_STATUS,
    TASK_GOAL,
    TASK_STATUS,
    TRAJECTORY,
    cdr_tick,
    declare,
    default_to_sim_time,
    run_node,
    stream_inputs,
    tick_stamp,
    wall_timer,
)
from irb1200_plumbing.intra import IntraProcess
from irb1200_plumbing.watchdog import Watchdog
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool, String
from trajectory_msgs.msg import JointTrajectory

from irb1200_tasks.goals import DEFAULT_CONTROLLER, GoalError, goal_label, parse_goal
from irb1200_tasks.planning import PlanError, Planner
from irb1200_tasks.tasks import AwaitEstimate, Context, Grip, Move, Observation, Report, TaskFailed, dry_run, run_task

# the estimate's values the task reports: load data and their standard errors
LOAD_VALUE_KEYS = LOAD_KEYS + tuple(f"{k}_std" for k in LOAD_KEYS)


def guarded(callback):
    """A callback that raises fails the running goal (with the error as its reason) instead
    of taking the node, and the arm's supervision, down."""

    @functools.wraps(callback)
    def wrapper(self, *args):
        try:
            return callback(self, *args)
        except Exception as err:  # noqa: BLE001 - any bug must end in a status, not a dead node
            self.get_logger().error(f"{callback.__name__}: {type(err).__name__}: {err}")
            if self.goal is not None:
                self.finish(f"internal error in {callback.__name__}: {type(err).__name__}: {err}")
            return None

    return wrapper


WATCHDOG_PERIOD = 0.2  # wall seconds between the stall and gains checks
GAINS_RETRY_S = 1.0  # wall seconds before an unanswered parameter request is sent again


class TaskSequencer(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("task_sequencer", **node_options)
        default_to_sim_time(self)
        p = params_mod.load()
        self.controller_name = declare(
            self, "controller_node", "joint_controller", "node whose gains and payload model each segment names"
        )
        self.stall_timeout = declare(self, "stall_timeout", 5.0, "wall seconds without progress before a task fails")
        declare(self, "default_controller", DEFAULT_CONTROLLER,
                f"control law of a goal that names none ({', '.join(LAWS)})", dynamic=True)
        checked = self.check_parameters([self.get_parameter("default_controller")])  # as a run-time set is
        if not checked.successful:
            raise ValueError(checked.reason)
        self.add_on_set_parameters_callback(self.check_parameters)
        # off the lockstep chain: /joint_states taken in batches, and whenever a goal or the
        # plant's status comes (an abort is stamped with the latest tick taken)
        self.batch_period = declare(
            self, "batch_period", 0.01, "s between takes of /joint_states (0: each message as it comes)"
        )
        self.robot = Robot(p)
        self.planner = Planner(self.robot)
        self.joint_names = list(p.robot.joint_names)
        self.state_head = joint_state_head(self.joint_names)  # the states' frame_id and names, as the plant writes them
        self.dt_ns = round(1e9 / p.tasks.rate)

        self.traj_pub = self.create_publisher(JointTrajectory, TRAJECTORY, EVENT_QOS)
        self.grip_pub = self.create_publisher(Bool, GRIPPER_COMMAND, EVENT_QOS)
        self.status_pub = self.create_publisher(String, TASK_STATUS, EVENT_QOS)
        self.create_subscription(String, TASK_GOAL, self.on_goal, EVENT_QOS)
        self.inboxes = stream_inputs(self, intra_process, self.batch_period, self.poll,
                                     [(JointState, JOINT_STATES, self.on_state)])
        self.create_subscription(DiagnosticStatus, PLANT_STATUS, self.on_plant_status, LATCHED_QOS)
        self.create_subscription(DiagnosticStatus, PAYLOAD_STATUS, self.on_payload_status, LATCHED_QOS)
        self.params = AsyncParameterClient(self, self.controller_name)
        wall_timer(self, WATCHDOG_PERIOD, self.watchdog)

        self.state: bytes | None = None  # the latest joint state, as it came
        self.tick = -1
        self.holding = False
        self.gripper_closed = False
        self.payload: tuple[float, float] | None = None
        self.load: Load | None = None  # the estimate's load data
        self.load_status: dict | None = None  # its values and standard errors
        self.payload_tick = -1  # last tick of the batch behind self.payload
        # per part, where tool0 would grip it (None: held), as the plant's status says; until
        # it has: the parts the config puts in the input tray
        self.parts = self.planner.scene.start_grip_poses(p)
        self.goal = None  # the running goal's name
        self.task = None  # its generator
        self.waiting = None  # what the running action waits for: ("move", end_tick) | ("grip", bool) | ("params",)
        self.pending_goals: list[str] = []
        self.unsent_gains: Move | None = None  # a move whose gains the controller has not confirmed yet
        self.gains_request = None  # (future, wall time sent) of the request in flight
        # a late check means this process did not run its timers: the graph may be fine
        self.stall = Watchdog(self.stall_timeout, WATCHDOG_PERIOD, time.monotonic(), "stall_timeout")

    def destroy_node(self) -> None:
        for inbox in self.inboxes or ():
            inbox.destroy()
        super().destroy_node()

    # -- inputs --------------------------------------------------------------------
    def poll(self) -> None:
        """A batch of /joint_states: what the sequencer does with a state depends on the latest one only."""
        if self.inboxes and (taken := self.inboxes[0].take()):
            self.on_state(taken[-1])

    @property
    def position(self) -> np.ndarray | None:
        """The latest state's angles: decoded when a task needs them, not for every state."""
        return None if self.state is None else np.array(read_joint_state(self.state, self.state_head)[2])

    @guarded
    def on_state(self, data: bytes) -> None:
        """A state's CDR bytes: its tick (the angles only when asked for)."""
        self.state = data
        self.tick = cdr_tick(data, self.dt_ns)
        if self.waiting and self.waiting[0] == "move":
            self.stall.progress(time.monotonic())  # ticks towards the segment's end
        if self.pending_goals:
            goals, self.pending_goals = self.pending_goals, []
            for text in goals:
                self.start_goal(text)
        if self.waiting and self.waiting[0] == "move" and self.tick > self.waiting[1]:
            self.advance()

    @guarded
    def on_plant_status(self, msg: DiagnosticStatus) -> None:
        self.poll()  # the states the plant published before it: a stop is stamped with the latest
        values = {kv.key: kv.value for kv in msg.values}
        self.gripper_closed = values.get("gripper") == "closed"
        self.holding = values.get("holding") == "true"
        if "parts" in values:
            self.parts = parse_parts_text(self.robot.params, values["parts"])
        if msg.level != DiagnosticStatus.OK and msg.message.startswith("braking"):
            if self.goal is not None:
                self.finish(f"plant {msg.message}")
            self.publish_stop()  # the running segment is void: a controller that answers again holds
            return
        if self.waiting and self.waiting[0] == "grip" and self.gripper_closed == self.waiting[1]:
            self.advance()

    @guarded
    def on_payload_status(self, msg: DiagnosticStatus) -> None:
        values = {kv.key: kv.value for kv in msg.values}
        if msg.level != DiagnosticStatus.OK or "mass" not in values:
            if self.waiting and self.waiting[0] == "estimate":
                self.finish(f"payload estimator: {msg.message}")
            return
        self.payload = (float(values["mass"]), float(values["mass_std"]))
        try:
            self.load = Load.from_named(values)
        except (KeyError, ValueError):
            self.load = None  # an estimator that gives the mass only
        self.load_status = {k: float(v) for k, v in values.items() if k in LOAD_VALUE_KEYS}
        self.payload_tick = int(values["tick"])
        if self.waiting and self.waiting[0] == "estimate" and self.payload_tick == self.waiting[1]:
            self.advance()

    def check_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """A default_controller set at run time (for the goals after it) must be a law."""
        for param in params:
            if param.name == "default_controller" and param.value not in LAWS:
                reason = f"default_controller {param.value!r} is no law (one of {', '.join(LAWS)})"
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    def parse(self, text: str):
        """The goal `text` asks for, under the default law if it names none (GoalError if none)."""
        return parse_goal(text, self.get_parameter("default_controller").value)

    @guarded
    def on_goal(self, msg: String) -> None:
        self.poll()  # the latest state first: an abort is stamped with its tick
        text = msg.data
        try:
            goal = self.parse(text)
        except GoalError as err:
            self.publish_status(goal_label(text), "rejected", str(err))
            return
        if goal.task == "abort":
            self.abort()
            return
        if self.goal is not None:
            self.publish_status(goal.task, "rejected", f"busy with {self.goal}")
            return
        if self.position is None:
            # no state yet: start (and say so) when the plant's first tick arrives, so that a
            # goal sent during start-up gets the statuses one sent later gets
            self.pending_goals.append(text)
            self.get_logger().info(f"{goal.task}: waiting for the first joint state")
            self.goal = goal.task
            return
        self.start_goal(text)

    # -- goal life -----------------------------------------------------------------
    def start_goal(self, text: str) -> None:
        goal = self.parse(text)
        obs = self.observation()
        ctx = Context(self.planner, goal, obs.q, self.holding, self.parts)
        try:
            dry_run(ctx, obs)
        except (PlanError, TaskFailed, ValueError) as err:
            self.goal = None
            self.publish_status(goal.task, "rejected", str(err))
            return
        self.goal = goal.task
        self.publish_status(goal.task, "accepted")
        self.task = run_task(ctx, obs)
        self.waiting = None
        self.stall.progress(time.monotonic())
        self.step(None)

    def observation(self) -> Observation:
        return Observation(self.tick, self.position, self.holding, self.payload, self.load, self.load_status)

    def advance(self) -> None:
        self.waiting = None
        self.stall.progress(time.monotonic())
        self.step(self.observation())

    def step(self, obs: Observation | None) -> None:
        """Run the task to its next action that has to wait."""
        while self.task is not None:
            try:
                action = next(self.task) if obs is None else self.task.send(obs)
            except StopIteration:
                self.finish(reported=True)  # the task's last Report was its final status
                return
            except (TaskFailed, PlanError, ValueError) as err:
                self.finish(str(err))
                return
            obs = None
            if isinstance(action, Report):
                self.publish_status(action.task, action.state, action.reason, **action.extra)
                obs = self.observation()
                continue
            if isinstance(action, Grip):
                self.grip_pub.publish(Bool(data=action.close))
                if self.gripper_closed == action.close:
                    obs = self.observation()
                    continue
                self.waiting = ("grip", action.close)
                return
            if isinstance(action, AwaitEstimate):
                if self.payload_tick == action.tick:
                    obs = self.observation()
                    continue
                self.waiting = ("estimate", action.tick)
                return
            if isinstance(action, Move):
                self.start_move(action)
                return

    def start_move(self, move: Move) -> None:
        self.waiting = ("params",)
        self.stall.progress(time.monotonic())
        self.unsent_gains = move
        self.send_gains()

    def send_gains(self) -> None:
        """Name the move's gains and payload model to the controller. A request sent before the service is matched
        (a restarted controller) is lost, and a killed controller's service stays in the
        graph until its lease ends, so an unanswered request is sent again (setting the same
        gains twice is harmless)."""
        move = self.unsent_gains
        if move is None:
            return
        if self.gains_request is not None:
            future, sent = self.gains_request
            if time.monotonic() - sent < GAINS_RETRY_S:
                return
            self.gains_request = None  # first: cancelling runs its done callback
            future.cancel()
        if not self.params.services_are_ready():
            return  # the watchdog tries again
        values = [Parameter(SEGMENT_GAINS, value=json.dumps(move.gains))]
        load = move.payload
        values.append(Parameter("payload_mass", value=0.0 if load is None else float(load.mass)))
        if load is not None:
            values.append(Parameter("payload_com", value=[float(c) for c in load.com]))
            values.append(Parameter("payload_inertia", value=load.inertia_values()))
        # atomically: one request, validated as a whole by the controller (set_parameters
        # would call its callback once per parameter, and could leave half a change)
        future = self.params.set_parameters_atomically(values)
        self.gains_request = (future, time.monotonic())
        future.add_done_callback(lambda f: self.on_gains_set(f, move))

    @guarded
    def on_gains_set(self, future, move: Move) -> None:
        if self.task is None or self.gains_request is None or future is not self.gains_request[0]:
            return  # a request given up on, or the goal is over
        self.unsent_gains = self.gains_request = None
        result = future.result().result if future.result() is not None else None
        if result is None or not result.successful:
            self.finish(f"controller refused the gains: {result.reason if result is not None else 'no answer'}")
            return
        start = self.tick
        # announce first: whoever collects the segment (the payload estimator) must know
        # before its ticks come
        clearance = {"allowed": [list(pair) for pair in move.allowed]}
        if move.closest is not None:
            clearance.update(clearance=round(move.clearance, 5), closest=pair_name(move.closest))
        self.publish_status(
            move.label.split("/")[0],
            "running",
            segment=move.label,
            law=move.gains["law"],
            samples=len(move.traj.t),
            **clearance,
        )
        traj = move.traj
        self.traj_pub.publish(write_joint_trajectory(start * self.dt_ns, self.joint_names, self.dt_ns, traj.q, traj.qd,
                                                     traj.qdd))
        self.waiting = ("move", start + len(move.traj.t) - 1)
        self.stall.progress(time.monotonic())

    def finish(self, error: str = "", reported: bool = False) -> None:
        """The goal's end: exactly one final status for it."""
        name, self.goal, self.task, self.waiting = self.goal, None, None, None
        self.unsent_gains = self.gains_request = None
        self.pending_goals = []
        if not reported:
            self.publish_status(name, "failed" if error else "succeeded", error)

    def abort(self) -> None:
        if self.goal is None:
            self.publish_status("abort", "succeeded", "nothing to abort")
            return
        if self.task is not None:
            self.task.close()
        self.publish_stop()
        self.finish("aborted")
        self.publish_status("abort", "succeeded")

    def publish_stop(self) -> None:
        msg = JointTrajectory(joint_names=self.joint_names)
        tick_stamp(max(self.tick, 0), self.dt_ns, msg.header.stamp)
        self.traj_pub.publish(msg)

    def watchdog(self) -> None:
        self.send_gains()
        self.poll()  # progress is judged on the states that came
        stalled = self.stall.check(time.monotonic())
        if self.task is not None and self.waiting and stalled:
            self.get_logger().error(f"stalled waiting for {self.waiting}")
            self.finish(f"no progress for {self.stall_timeout:.1f} s while waiting for {self.waiting[0]}")

    def publish_status(self, task: str, state: str, reason: str = "", **extra) -> None:
        """One JSON status; `running` updates of a motion name its segment and control law."""
        stamp = self.tick * self.dt_ns * 1e-9 if self.tick >= 0 else 0.0
        text = json.dumps({"task": task, "state": state, "reason": reason, "stamp": round(stamp, 6), **extra})
        self.status_pub.publish(String(data=text))
        if state in ("failed", "rejected"):
            self.get_logger().warning(text)
        else:
            self.get_logger().info(text)


def main(args=None) -> int:
    return run_node(TaskSequencer, args)

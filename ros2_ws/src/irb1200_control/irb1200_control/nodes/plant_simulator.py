"""plant_simulator: the arm's dynamics in lockstep with its controller.

Each tick: publish the state of tick k (stamped k*dt), wait for the /joint_commands message
stamped k, integrate to k+1. A command with empty arrays means "no reference: hold" and
pauses the simulation at k (time stands still, nothing moves). No answer within
`command_timeout` (wall seconds) and the plant brakes: the joints stop at tick k+1, time
runs on at wall-clock pace, the state keeps being published. Lockstep resumes with a hold
(an empty command) stamped with any tick since the brake: a controller that was cut off must
drop its stale reference before it moves the arm again, and a restarted one answers the held
states from the first it got, however far behind the plant that is.

/clock follows every `clock_period`-th tick and every tick where the simulation pauses or
brakes: the handshake rides on the stamped states and commands, never on /clock.
"""

from __future__ import annotations

import time

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from irb1200_description import params as params_mod
from irb1200_description.load import Load
from irb1200_description.model import Robot
from irb1200_description.scene import Guard, Scene, pair_name, parts_text
from irb1200_plumbing.cdr import (
    CDRError,
    joint_state_head,
    other_names,
    read_joint_state,
    wrench_stamped_head,
    write_clock,
    write_joint_state,
    write_wrench_stamped,
)
from irb1200_plumbing.common import (
    CLOCK,
    CLOCK_QOS,
    DDS,
    EVENT_QOS,
    FT_WRENCH,
    GRIPPER_COMMAND,
    JOINT_COMMANDS,
    JOINT_STATES,
    LATCHED_QOS,
    PLANT_STATUS,
    STATE_QOS,
    declare,
    run_node,
    stamp_ns_tick,
)
from irb1200_plumbing.intra import IntraProcess
from irb1200_plumbing.watchdog import Watchdog
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Bool

from irb1200_control.plant import Command, CommandError, Gripper, Plant, PulleyContact

STARTING, RUNNING, PAUSED, BRAKING = "starting", "running", "paused", "braking"


def parse_gate(entries: list[str]) -> list[tuple[str, int]]:
    gate = []
    for entry in entries:
        topic, sep, count = entry.rpartition("=")
        if not sep or not topic.startswith("/") or not count.isdigit():
            raise ValueError(f"wait_for_subscribers entry {entry!r} is not TOPIC=N")
        gate.append((topic, int(count)))
    return gate


class PlantSimulator(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        """intra_process: the bus of a graph sharing this process (see irb1200_plumbing/intra.py)."""
        super().__init__("plant_simulator", **node_options)
        self.bus = intra_process or DDS
        p = params_mod.load()
        self.robot = Robot(p)
        n = self.robot.n
        rate = p.tasks.rate
        substeps = declare(self, "substeps", 1, "integration sub-steps per 1 ms tick")
        self.rtf = declare(self, "real_time_factor", 0.0, "sim seconds per wall second; 0 = as fast as possible")
        self.timeout = declare(self, "command_timeout", 0.5, "wall seconds without a command before braking")
        workpiece = p.payload.load()
        payload_mass = declare(self, "payload_mass", workpiece.mass, "true workpiece mass, kg (no other node reads it)")
        payload_com = declare(self, "payload_com", workpiece.com.tolist(), "true workpiece COM in tool0, m")
        payload_inertia = declare(
            self, "payload_inertia", workpiece.inertia_values(),
            "true workpiece inertia about its COM in tool0 axes: ixx iyy izz ixy ixz iyz, kg m^2",
        )
        load = Load.from_values(payload_mass, payload_com, payload_inertia).checked()
        q0 = declare(self, "initial_positions", [0.0] * n, "joint angles at start, rad")
        self.clock_period = declare(
            self, "clock_period", 10, "publish /clock every N ticks (and on every pause and brake tick)"
        )
        if self.clock_period < 1:
            raise ValueError("clock_period must be >= 1")
        gate = declare(
            self,
            "wait_for_subscribers",
            [f"{JOINT_STATES}=1"],
            "TOPIC=N entries: start ticking once each topic has N readers (e.g. a bag recorder among them)",
        )
        self.start_gate = parse_gate(gate)
        self.start_grace = declare(
            self, "start_grace", 0.3, "wall seconds from every reader being there to the first tick"
        )
        self.ready_since: float | None = None
        reach = declare(self, "gripper_reach", 0.002, "grip succeeds within this distance of a part's top, m")
        parts = declare(self, "parts", p.cell.trays.parts, "parts standing in the input tray's first slots at start")
        part_masses = declare(self, "part_masses", [0.0], "true masses of the first parts, kg, each "
                              "the configured cylinder (0: the payload's load, as every other part)")
        collisions = declare(self, "collision_check", True, "brake on any contact the cell does not simulate")
        if self.rtf < 0:
            raise ValueError("real_time_factor must be >= 0")

        self.plant = Plant(self.robot, 1.0 / rate, substeps)
        if collisions:
            self.plant.guard = Guard(Scene(self.robot))
        self.plant.reset(np.asarray(q0, dtype=float))
        self.plant.contact = PulleyContact(self.robot)
        friction = declare(self, "belt_friction", self.plant.contact.mu, "belt friction coefficient mu")
        self.plant.contact.mu = float(friction)
        self.gripper = Gripper(self.robot, load, reach, parts, part_masses)
        self.plant.set_holding(self.gripper.holding, self.gripper.free_grip_poses())  # the parts it has
        self.params = p
        self.dt_ns = round(1e9 / rate)
        self.joint_names = list(p.robot.joint_names)

        self.state_pub = self.bus.create_publisher(self, JointState, JOINT_STATES, STATE_QOS)
        self.clock_pub = self.bus.create_publisher(self, Clock, CLOCK, CLOCK_QOS)
        self.status_pub = self.create_publisher(DiagnosticStatus, PLANT_STATUS, LATCHED_QOS)
        self.wrench_pub = self.bus.create_publisher(self, WrenchStamped, FT_WRENCH, STATE_QOS)
        # the streams go out as CDR bytes (irb1200_plumbing/cdr.py), their heads written once
        self.state_head = joint_state_head(self.joint_names)
        self.wrench_head = wrench_stamped_head("tool0")
        self.bus.create_subscription(self, JointState, JOINT_COMMANDS, self.on_command, STATE_QOS,
                                     on_fields=self.on_command_fields)
        self.create_subscription(Bool, GRIPPER_COMMAND, self.on_gripper, EVENT_QOS)

        self.clock_tick: int | None = None  # the tick /clock last said
        self.phase = STARTING
        self.brake_tick = 0  # where the last brake began
        self.problem = ""
        self.limits = ""
        self.last_publish_wall = time.monotonic()
        self.pace_origin = (time.monotonic(), 0)
        self.publish_status()
        supervise_period = 0.02
        # a late supervision means this process was busy (e.g. a node sharing the executor was
        # planning): the controller may be fine, its answer just not dispatched yet
        self.command_watch = Watchdog(self.timeout, supervise_period, self.last_publish_wall, "command_timeout")
        self.create_timer(supervise_period, self.supervise)

    # -- lockstep ------------------------------------------------------------------
    def publish_state(self) -> None:
        pl = self.plant
        stamp_ns = pl.tick * self.dt_ns
        if pl.tick % self.clock_period == 0:
            self.publish_clock()
        wrench = pl.sense_contact().tolist()
        # the wrench before the state: the controller needs both
        self.wrench_pub.publish(write_wrench_stamped(stamp_ns, self.wrench_head, wrench))
        fields = (stamp_ns, self.state_head, pl.q.tolist(), pl.v.tolist(), pl.tau.tolist())
        self.state_pub.publish(write_joint_state(*fields), fields)
        self.last_publish_wall = time.monotonic()
        self.command_watch.progress(self.last_publish_wall)

    def publish_clock(self) -> None:
        """/clock for the current tick, once: every clock_period ticks and where it pauses or brakes."""
        if self.clock_tick != self.plant.tick:
            self.clock_tick = self.plant.tick
            self.clock_pub.publish(write_clock(self.clock_tick * self.dt_ns))

    def pace(self) -> None:
        if self.rtf <= 0.0:
            return
        wall0, tick0 = self.pace_origin
        due = wall0 + (self.plant.tick - tick0) * self.plant.dt / self.rtf
        delay = due - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    def set_phase(self, phase: str, problem: str = "") -> None:
        if phase == RUNNING and self.phase != RUNNING:
            self.pace_origin = (time.monotonic(), self.plant.tick)
        if phase != self.phase or problem != self.problem:
            if phase == BRAKING:
                self.get_logger().warning(f"{phase}: {problem}")
                if self.phase != BRAKING:
                    self.brake_tick = self.plant.tick
            self.phase, self.problem = phase, problem
            if phase in (PAUSED, BRAKING):
                self.publish_clock()  # sim time as it stands while nothing moves
            self.publish_status()

    def on_command(self, data: bytes) -> None:
        try:
            fields = read_joint_state(data, self.state_head)
        except CDRError as err:
            if self.phase != STARTING:
                self.set_phase(BRAKING, f"rejected command: {err}")
            return
        self.on_command_fields(fields)

    def on_command_fields(self, fields: tuple) -> None:
        """A command (read_joint_state's fields; from the controller on the bus, followed by
        the Command they encode): the answer to the state published last, integrated."""
        stamp_ns, head, position, velocity, effort = fields[:5]
        tick = stamp_ns_tick(stamp_ns, self.dt_ns)
        held = self.phase == BRAKING and self.brake_tick <= tick <= self.plant.tick
        if self.phase == STARTING or (tick != self.plant.tick and not held):
            return  # not an answer to the state we published: never integrate it
        if (names := other_names(head, self.state_head)) is not None:
            self.set_phase(BRAKING, f"command names {names[:8]} are not {self.joint_names}")
            return
        if not (position or velocity or effort):
            self.set_phase(PAUSED, "no reference")
            return
        if self.phase == BRAKING:
            return  # out of a brake only through a hold: the controller must drop its old reference first
        report = None
        if len(fields) > 5:
            try:
                report = self.plant.step(fields[5])
            except CommandError:
                pass  # refused before it touched the state: the arrays that encode it name the problem
        try:
            if report is None:
                report = self.plant.step(Command.from_arrays(self.plant.n, position, velocity, effort))
        except CommandError as err:
            self.set_phase(BRAKING, f"rejected command: {err}")
            return
        if report.collision is not None:
            # the state that touched is published (it happened); nothing integrates past it
            self.set_phase(BRAKING, f"collision: {pair_name(report.collision)}")
            self.publish_state()
            return
        limits = " ".join(report.limited)
        if limits != self.limits:
            self.limits = limits
            if limits:
                self.get_logger().warning(f"limits hit at tick {self.plant.tick}: {limits}")
            self.publish_status()
        self.set_phase(RUNNING)
        self.pace()
        self.publish_state()

    def supervise(self) -> None:
        now = time.monotonic()
        no_command = self.command_watch.check(now)
        if self.phase == STARTING:
            ready = all(self.bus.count_subscribers(self, topic) >= n for topic, n in self.start_gate)
            ready = ready and (self.count_publishers(JOINT_COMMANDS) >= 1 or self.bus.carries(JOINT_COMMANDS))
            # this node sees its own readers matched; the links between the others (encoder ->
            # controller, controller -> this node's reader as the controller sees it) match
            # moments later, and a first state lost on one of them would be answered by no one
            self.ready_since = (self.ready_since or now) if ready else None
            if ready and now - self.ready_since >= self.start_grace:
                self.get_logger().info(f"every reader is there: first tick {self.plant.tick}")
                self.phase = RUNNING
                self.pace_origin = (now, self.plant.tick)
                self.publish_status()
                self.publish_state()
            return
        if self.phase == RUNNING and no_command:
            self.last_publish_wall = now  # the held ticks start now: the arm stops at the next tick
            self.set_phase(BRAKING, f"no command for {self.timeout:.2f} s")
        if self.phase == BRAKING:
            # time runs at wall-clock pace with the joints held, and every held tick has its
            # state, also after this process was held up (a write to a dead reader's port can
            # block for up to a second)
            held_until = self.last_publish_wall
            due = int((now - held_until) / self.plant.dt)
            for _ in range(due):
                self.plant.hold()
                self.publish_state()
            if due:
                self.publish_clock()
                self.last_publish_wall = held_until + due * self.plant.dt

    def on_gripper(self, msg: Bool) -> None:
        self.gripper.command(bool(msg.data), self.robot.kin.fkine(self.plant.q))
        self.plant.set_holding(self.gripper.holding, self.gripper.free_grip_poses())
        self.publish_status()

    def publish_status(self) -> None:
        status = DiagnosticStatus()
        status.name = "plant_simulator"
        status.hardware_id = "irb1200"
        status.level = DiagnosticStatus.WARN if self.phase == BRAKING else DiagnosticStatus.OK
        status.message = self.phase + (f": {self.problem}" if self.problem else "")
        values = {
            "tick": str(self.plant.tick),
            "stamp": f"{self.plant.time:.3f}",
            "gripper": "closed" if self.gripper.closed else "open",
            "holding": str(self.gripper.holding).lower(),
            "limits": self.limits,
        }
        # where each part is (its centre, base_link; "held" in the gripper): a viewer draws it there
        values["held_part"] = "" if self.gripper.held is None else str(self.gripper.held + 1)
        values["parts"] = parts_text(self.params, [None if k == self.gripper.held else T
                                                   for k, T in enumerate(self.gripper.grip_poses)])
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.status_pub.publish(status)


def main(args=None) -> int:
    return run_node(PlantSimulator, args)

"""joint_controller: answers every encoder state with the command for that tick.

Feedback is /encoder/joint_states only. References arrive as JointTrajectory segments
(header.stamp = sim time of the first point, one point per tick). The law and gains are this
node's parameters, and a set one applies at once, to the running segment too. A segment may
name gains of its own (`segment_gains`, set before it is sent: the task sequencer names the
law, and what the goal or task names): they apply to that segment alone and, while it runs,
a set of one of them is refused. With no segment covering a tick it sends an empty command: hold.
An empty JointTrajectory stops the running segment, as joint_trajectory_controller reads
one: the reference decelerates to rest under the same law from the tick being answered,
then holds for `settle_time`. A stamped stop (the sequencer's abort) is at rest
`abort_stop_time` after its stamp: one that arrives late brakes harder (over 2 ticks at least).
The model's payload is `payload_mass`, `payload_com` and `payload_inertia` (set per segment by
the sequencer, and by the estimator's latched /payload/inertia).
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from irb1200_description import params as params_mod
from irb1200_description.load import Load
from irb1200_description.model import Robot
from irb1200_plumbing.cdr import (
    CDRError,
    head_names,
    joint_state_head,
    other_names,
    read_joint_state,
    wrench_stamped_values,
    write_joint_state,
)
from irb1200_plumbing.common import (
    DDS,
    ENCODER_STATES,
    EVENT_QOS,
    FORCE_REFERENCE,
    FT_WRENCH,
    JOINT_COMMANDS,
    LATCHED_QOS,
    PAYLOAD_INERTIA,
    REFERENCE,
    STATE_QOS,
    TRAJECTORY,
    Inbox,
    cdr_tick,
    declare,
    default_to_sim_time,
    run_node,
    stamp_ns_tick,
    trajectory_arrays,
    wall_timer,
)
from irb1200_plumbing.intra import IntraProcess
from rcl_interfaces.msg import SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from irb1200_control.laws import (
    GAIN_NAMES,
    SEGMENT_GAINS,
    Gains,
    JointController,
    Reference,
    default_gains,
    named_gains,
)

WRENCH_TICKS = 128  # F/T readings kept (the answer waits for its tick's reading: one or two ticks)

GAIN_DESCRIPTIONS = {
    "law": "control law: angle | rate | torque | hybrid",
    "rate_gain": "joint rate law gain k, 1/s",
    "rate_feedforward": "add the reference velocity to the rate law",
    "kp": "computed torque stiffness K_p, 1/s^2 (joint space; Cartesian for hybrid)",
    "kd": "computed torque damping K_d, 1/s",
    "torque_joints": "computed torque on joints 1-3 (wrist by position) or 1-6",
    "force_reference": "hybrid: normal force to press with, N",
    "force_ramp": "hybrid: force ramp up after contact and down at the segment end, s",
    "force_kp": "hybrid: proportional gain on the force error",
    "force_ki": "hybrid: integral gain on the force error, 1/s",
    "normal_damping": "hybrid: damping along the contact normal, 1/s",
    "approach_speed": "hybrid: approach speed before contact, m/s",
    "contact_threshold": "hybrid: measured normal force that means contact, N",
}


class JointControllerNode(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("joint_controller", **node_options)
        bus = intra_process or DDS
        default_to_sim_time(self)
        p = params_mod.load()
        rate = p.tasks.rate
        defaults = default_gains(p)
        for name in GAIN_NAMES:
            declare(self, name, getattr(defaults, name), GAIN_DESCRIPTIONS[name], dynamic=True)
        named = declare(self, SEGMENT_GAINS, "{}", "gains the next trajectory segment names over this node's own, "
                        "as a JSON object (the task sequencer sets it before each segment); for that segment alone",
                        dynamic=True)
        self.running_named: dict = {}  # what the current reference named
        workpiece = p.payload.load()
        declare(self, "payload_mass", 0.0, "model payload, kg (0: none; also set by /payload/inertia)", dynamic=True)
        declare(self, "payload_com", workpiece.com.tolist(), "the model's payload COM in tool0, m", dynamic=True)
        declare(self, "payload_inertia", workpiece.inertia_values(),
                "the model's payload inertia about its COM, tool0 axes: ixx iyy izz ixy ixz iyz, kg m^2", dynamic=True)
        estimator = declare(self, "velocity_estimator", "observer", "observer | lowpass (report eq. 27)")
        bandwidth = declare(self, "estimator_bandwidth", 150.0, "observer omega or low-pass 1/tau, rad/s")
        self.gains = self.read_gains()
        self.pending_named = named_gains(named)  # what the next segment names
        self.gains.with_(**self.pending_named)
        self.robot = Robot(p)
        self.add_on_set_parameters_callback(self.on_set_parameters)

        self.core = JointController(self.robot, 1.0 / rate, estimator, bandwidth)
        self.dt_ns = round(1e9 / rate)
        self.joint_names = list(p.robot.joint_names)
        self.stop_time, self.hold_time = p.tasks.abort_stop_time, p.tasks.settle_time

        self.cmd_pub = bus.create_publisher(self, JointState, JOINT_COMMANDS, STATE_QOS)
        # the reference being tracked, for plots against /joint_states: every Nth tick only
        # (a full-rate stream would cost the lockstep chain another delivery every tick)
        self.reference_period = declare(
            self, "reference_period", 20, "publish the tracked reference every N ticks (0: never)"
        )
        if self.reference_period < 0:
            raise ValueError("reference_period must be >= 0")
        self.reference_pub = self.create_publisher(JointState, REFERENCE, STATE_QOS)
        bus.create_subscription(self, JointState, ENCODER_STATES, self.on_state, STATE_QOS,
                                on_fields=self.on_state_fields)
        self.create_subscription(JointTrajectory, TRAJECTORY, self.on_trajectory, EVENT_QOS, raw=True)
        self.create_subscription(InertiaStamped, PAYLOAD_INERTIA, self.on_payload, LATCHED_QOS)
        # the F/T reading matters to the hybrid law only: its bytes are kept, and decoded when
        # the law asks for them. Through DDS they wait in an inbox, taken when the law needs
        # one (the plant sends it before the state, so it is there by then; else a 1 ms wall
        # timer looks again): no executor wake per reading
        self.wrench_inbox = None
        if bus.carries(FT_WRENCH):
            bus.create_subscription(self, WrenchStamped, FT_WRENCH, self.on_wrench, STATE_QOS)
        else:
            self.wrench_inbox = Inbox(self, WrenchStamped, FT_WRENCH, STATE_QOS)
            self.wrench_retry = wall_timer(self, 0.001, self.retry_wrench)
            self.wrench_retry.cancel()
        self.create_subscription(WrenchStamped, FORCE_REFERENCE, self.on_force_reference, EVENT_QOS)
        # F/T readings of the last WRENCH_TICKS ticks, by tick % WRENCH_TICKS: the hybrid law
        # answers a tick only with that tick's reading
        self.wrenches: list[tuple[int, bytes] | None] = [None] * WRENCH_TICKS
        self.head = joint_state_head(self.joint_names)  # the commands' frame_id and names, as CDR
        self.latest_tick: int | None = None
        self.held_latest = False
        self.waiting_for_wrench = False

    # -- parameters ----------------------------------------------------------------
    def read_gains(self, overrides: dict | None = None) -> Gains:
        values = {name: self.get_parameter(name).value for name in GAIN_NAMES}
        values.update(overrides or {})
        return Gains(**values).validated()

    def on_set_parameters(self, parameters) -> SetParametersResult:
        """Validate everything first: a refused change changes nothing."""
        values = {p.name: p.value for p in parameters}
        gains, pending, running = self.gains, self.pending_named, None
        try:
            if SEGMENT_GAINS in values:
                pending = named_gains(values[SEGMENT_GAINS])
            if any(name in GAIN_NAMES for name in values):
                ref = self.core.reference
                if ref is not None and self.latest_tick is not None and ref.covers(self.latest_tick):
                    if named := sorted(set(values) & set(self.running_named)):
                        return SetParametersResult(successful=False, reason=(
                            f"the running segment names {', '.join(named)} itself; set it when no segment runs"))
                gains = self.read_gains({k: v for k, v in values.items() if k in GAIN_NAMES})
            gains.with_(**pending)
            if self.core.reference is not None:
                running = gains.with_(**self.running_named)
        except (TypeError, ValueError) as err:
            return SetParametersResult(successful=False, reason=str(err))
        mass = float(values.get("payload_mass", self.robot.payload_mass))
        if not (np.isfinite(mass) and 0.0 <= mass <= 50.0):
            return SetParametersResult(successful=False, reason=f"payload_mass {mass} is not in [0, 50] kg")
        load = None
        if mass > 0.0:
            com = values.get("payload_com", self.get_parameter("payload_com").value)
            inertia = values.get("payload_inertia", self.get_parameter("payload_inertia").value)
            try:
                load = Load.from_values(mass, com, inertia).checked()
            except (TypeError, ValueError) as err:  # LoadError is a ValueError
                return SetParametersResult(successful=False, reason=f"payload: {err}")
        self.gains, self.pending_named = gains, pending
        if running is not None:
            self.core.reference.gains = running
        if load is not None:
            self.robot.attach_load(load)
        else:
            self.robot.detach_payload()
        return SetParametersResult(successful=True)

    # -- inputs --------------------------------------------------------------------
    def on_state(self, data: bytes) -> None:
        try:
            fields = read_joint_state(data, self.head)
        except CDRError as err:
            self.get_logger().error(f"ignoring encoder state: {err}", throttle_duration_sec=1.0)
            return
        self.on_state_fields(fields)

    def on_state_fields(self, fields: tuple) -> None:
        """An encoder state (read_joint_state's fields): observed, then answered."""
        stamp_ns, head, position, _, _ = fields
        if (names := other_names(head, self.head)) is not None or len(position) != len(self.joint_names):
            self.get_logger().error(f"ignoring encoder state with joints {(names or head_names(head)[1])[:8]}",
                                    throttle_duration_sec=1.0)
            return
        tick = stamp_ns_tick(stamp_ns, self.dt_ns)
        self.core.observe(tick, np.array(position))
        self.latest_tick = tick
        self.answer()

    def destroy_node(self) -> None:
        if self.wrench_inbox is not None:
            self.wrench_inbox.destroy()
        super().destroy_node()

    def keep_wrench(self, data: bytes) -> int:
        """Keep an F/T reading's bytes by its tick; the tick."""
        tick = cdr_tick(data, self.dt_ns)
        self.wrenches[tick % WRENCH_TICKS] = (tick, data)
        return tick

    def on_wrench(self, data: bytes) -> None:
        """A reading from the bus: the tick awaited is answered as it comes."""
        if self.keep_wrench(data) == self.latest_tick and self.waiting_for_wrench:
            self.answer()

    def retry_wrench(self) -> None:
        """The wall timer while a reading is awaited from the inbox: answer() looks again."""
        self.wrench_retry.cancel()
        if self.waiting_for_wrench:
            self.answer()

    def wrench_of(self, tick: int) -> list[float] | None:
        entry = self.wrenches[tick % WRENCH_TICKS]
        if entry is None or entry[0] != tick:
            return None
        return wrench_stamped_values(entry[1])

    def on_force_reference(self, msg: WrenchStamped) -> None:
        """A user's force reference: its normal force (force.z, frame "contact") for later segments."""
        value = float(msg.wrench.force.z)
        result = self.set_parameters([Parameter("force_reference", Parameter.Type.DOUBLE, value)])[0]
        if not result.successful:
            self.get_logger().error(f"ignoring force reference: {result.reason}")

    def on_trajectory(self, data: bytes) -> None:
        try:
            start, arrays = trajectory_arrays(data, self.joint_names, self.core.dt)
        except ValueError as err:
            self.get_logger().error(f"rejected trajectory: {err}")
            return
        if arrays is None:
            # a stop: from its stamp's tick (0: unstamped, stop from now)
            self.core.stop(self.stop_time, self.hold_time, start if start > 0 else None)
            return
        # the segment takes what was named for it; the parameter says so once it is taken
        named, self.pending_named = self.pending_named, {}
        if named:
            self.set_parameters([Parameter(SEGMENT_GAINS, Parameter.Type.STRING, "{}")])
        ref = Reference(start, *arrays, self.gains.with_(**named))
        self.running_named = named
        self.core.set_reference(ref)
        if self.held_latest and ref.covers(self.latest_tick):
            self.answer()  # the plant is paused at the latest tick, waiting for this

    def on_payload(self, msg: InertiaStamped) -> None:
        i = msg.inertia
        values = [
            Parameter("payload_mass", Parameter.Type.DOUBLE, float(i.m)),
            Parameter("payload_com", Parameter.Type.DOUBLE_ARRAY, [float(i.com.x), float(i.com.y), float(i.com.z)]),
            Parameter("payload_inertia", Parameter.Type.DOUBLE_ARRAY,
                      [float(v) for v in (i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz)]),
        ]
        result = self.set_parameters_atomically(values)
        if result.successful:
            self.get_logger().info(f"controller model now carries the identified {i.m:.4f} kg payload")
        else:
            self.get_logger().error(f"ignoring payload estimate: {result.reason}")

    # -- output --------------------------------------------------------------------
    def answer(self) -> None:
        ref = self.core.reference
        if ref is not None and ref.gains.law == "hybrid" and ref.covers(self.latest_tick):
            if self.wrench_inbox is not None:
                for data in self.wrench_inbox.take():
                    self.keep_wrench(data)
            wrench = self.wrench_of(self.latest_tick)
            self.waiting_for_wrench = wrench is None
            if wrench is None:
                if self.wrench_inbox is not None:
                    self.wrench_retry.reset()
                return  # answered when this tick's reading arrives
            self.core.wrench[:] = wrench
        cmd = self.core.command(self.latest_tick)
        stamp_ns = self.latest_tick * self.dt_ns
        self.held_latest = cmd is None
        if cmd is None:
            self.cmd_pub.publish(write_joint_state(stamp_ns, self.head), (stamp_ns, self.head, (), (), ()))
        else:
            arrays = cmd.to_arrays()
            # on the bus the plant gets the command these arrays encode as well, not to decode them again
            self.cmd_pub.publish(write_joint_state(stamp_ns, self.head, *arrays), (stamp_ns, self.head, *arrays, cmd))
        if cmd is not None and self.reference_period and self.latest_tick % self.reference_period == 0:
            k = self.latest_tick - ref.start
            self.reference_pub.publish(write_joint_state(stamp_ns, self.head, ref.q[k], ref.qd[k]))


def main(args=None) -> int:
    return run_node(JointControllerNode, args)

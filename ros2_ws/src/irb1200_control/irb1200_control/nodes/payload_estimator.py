"""payload_estimator: identifies the gripped payload from encoder angles and applied torques.

It buffers /encoder/joint_states and /joint_commands by tick. When the sequencer announces
an identification segment on /task_status ({"segment": ..., "stamp": start, "samples": N}),
it waits for those N ticks and solves the least squares: the mass (segments
"estimate_payload/excitation" and "identify_load/mass": the grip's COM and shape known), or
all ten inertial parameters ("identify_load/excitation", against the reference the controller
tracked, taken from its /joint_controller/joint_trajectory). It publishes /payload/mass,
/payload/estimate (the payload's gravity wrench at tool0 at the last sample), /payload/inertia
(geometry_msgs/InertiaStamped in tool0: mass, COM, inertia about the COM) and /payload/status
(the values with their standard errors), all latched. It never reads the plant's load.
"""

from __future__ import annotations

import json
from collections import deque

import numpy as np
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue
from geometry_msgs.msg import InertiaStamped, WrenchStamped
from irb1200_description import params as params_mod
from irb1200_description.load import LOAD_KEYS, Load
from irb1200_description.model import Robot
from irb1200_plumbing.cdr import CDRError, read_joint_state
from irb1200_plumbing.common import (
    ENCODER_STATES,
    EVENT_QOS,
    JOINT_COMMANDS,
    LATCHED_QOS,
    PAYLOAD_ESTIMATE,
    PAYLOAD_INERTIA,
    PAYLOAD_MASS,
    PAYLOAD_STATUS,
    TASK_STATUS,
    TRAJECTORY,
    cdr_tick,
    declare,
    default_to_sim_time,
    run_node,
    stream_inputs,
    tick_stamp,
    trajectory_arrays,
)
from irb1200_plumbing.intra import IntraProcess
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, String
from trajectory_msgs.msg import JointTrajectory

from irb1200_control.payload import EstimationError, LoadIdentifier, PayloadEstimator

RECENT_S = 5.0  # s of samples kept before a window's announcement comes
# identification segment -> what it identifies
SEGMENTS = {"estimate_payload/excitation": "mass", "identify_load/mass": "mass", "identify_load/excitation": "load"}


# the field of a sample (its CDR bytes) that each stream gives: a state's angles, a command's
# efforts (empty for a hold or a segment without torque-driven joints)
POSITIONS, EFFORTS = 2, 4


class PayloadEstimatorNode(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("payload_estimator", **node_options)
        default_to_sim_time(self)
        p = params_mod.load()
        rate = p.tasks.rate
        model = declare(self, "model", "mass", "mass (grip COM known) | mass_com (COM free)")
        smoother = declare(self, "smoother", "savgol", "savgol (zero-phase fit) | lowpass (report eq. 27)")
        window = declare(self, "window", 201, "Savitzky-Golay window, samples")
        tau = declare(self, "lowpass_tau", 0.01, "low-pass time constant, s")
        self.samples = declare(self, "samples", 0, "samples used in the regression (0: every tick)")
        self.batch_period = declare(
            self, "batch_period", 0.01,
            "s between takes of the 1 kHz input (0: each message as it comes)",
        )
        load_window = declare(self, "load_window", 101, "load identification: tracking-error smoothing window")
        row_window = declare(self, "load_row_window", 401, "load identification: the rows' low-pass window")
        decimate = declare(self, "load_decimate", 10, "load identification: keep every Nth filtered row")
        self.robot = Robot(p)
        self.estimator = PayloadEstimator(self.robot, 1.0 / rate, model, smoother, window, tau)
        self.identifier = LoadIdentifier(self.robot, 1.0 / rate, load_window, row_window, decimate)
        self.payload_params = p.payload
        self.dt_ns = round(1e9 / rate)
        self.joint_names = list(p.robot.joint_names)
        self.gravity = p.robot.gravity

        self.mass_pub = self.create_publisher(Float64, PAYLOAD_MASS, LATCHED_QOS)
        self.wrench_pub = self.create_publisher(WrenchStamped, PAYLOAD_ESTIMATE, LATCHED_QOS)
        self.status_pub = self.create_publisher(DiagnosticStatus, PAYLOAD_STATUS, LATCHED_QOS)
        self.inertia_pub = self.create_publisher(InertiaStamped, PAYLOAD_INERTIA, LATCHED_QOS)
        self.create_subscription(JointTrajectory, TRAJECTORY, self.on_trajectory, EVENT_QOS, raw=True)
        self.references: deque = deque(maxlen=4)  # (start tick, q, qd, qdd) of the latest segments
        self.kind = "mass"
        self.inboxes = stream_inputs(self, intra_process, self.batch_period, self.poll,
                                     [(JointState, ENCODER_STATES, self.on_state),
                                      (JointState, JOINT_COMMANDS, self.on_command)])
        self.create_subscription(String, TASK_STATUS, self.on_task_status, EVENT_QOS)
        self.window: tuple[int, int] | None = None  # ticks [first, last] to collect
        # the segment's first state arrives before its announcement (the plant paused on
        # it), and the chain runs on as soon as the controller has the segment's trajectory,
        # which may be before this node has handled the announcement (DDS may deliver it
        # seconds behind the states), so the last RECENT_S of samples are kept at all times:
        # (tick, CDR bytes), decoded once they fall in a window
        self.recent_q: deque = deque(maxlen=round(RECENT_S * rate))
        self.recent_cmd: deque = deque(maxlen=round(RECENT_S * rate))
        self.q: dict[int, tuple] = {}
        self.cmd: dict[int, tuple] = {}
        self.latest_tick = 0  # of the latest encoder state: the estimate's stamp
        self.heads: dict[int, bytes] = {}  # each stream's JointState head (cdr.read_joint_state)

    def destroy_node(self) -> None:
        for inbox in self.inboxes or ():
            inbox.destroy()
        super().destroy_node()

    def poll(self) -> None:
        """A batch from the inboxes."""
        if self.inboxes is None:
            return
        states, commands = (inbox.take() for inbox in self.inboxes)
        for data in states:
            self.on_state(data)
        for data in commands:
            self.on_command(data)

    def on_task_status(self, msg: String) -> None:
        try:
            status = json.loads(msg.data)
        except ValueError:
            return
        if status.get("segment") in SEGMENTS and status.get("state") == "running":
            self.kind = SEGMENTS[status["segment"]]
            start = round(float(status["stamp"]) * 1e9 / self.dt_ns)
            self.window = (start, start + int(status["samples"]) - 1)
            self.q = {t: q for t, v in self.recent_q if self.in_window(t) and (q := self.decoded(POSITIONS, v))}
            self.cmd = {t: e for t, v in self.recent_cmd if self.in_window(t) and (e := self.decoded(EFFORTS, v))}
            self.get_logger().info(f"collecting ticks {self.window[0]}..{self.window[1]}")
            self.try_estimate()  # a late announcement may find its window complete already

    def on_trajectory(self, data: bytes) -> None:
        try:
            start, arrays = trajectory_arrays(data, self.joint_names, self.estimator.dt)
        except ValueError:
            return  # the controller says why it refused it
        if arrays is not None:
            self.references.append((start, *arrays))

    def reference(self, first: int, last: int):
        """The tracked reference's (q, qd, qdd) over ticks first..last (EstimationError if none covers them)."""
        for start, q, qd, qdd in reversed(self.references):
            if start <= first and last - start < len(q):
                window = slice(first - start, last - start + 1)
                return q[window], qd[window], qdd[window]
        raise EstimationError(f"no reference trajectory covers ticks {first}..{last}")

    def in_window(self, tick: int) -> bool:
        return self.window is not None and self.window[0] <= tick <= self.window[1]

    def on_state(self, data: bytes) -> None:
        """An encoder state's bytes: its stamp read from them, the rest only inside a window."""
        tick = cdr_tick(data, self.dt_ns)
        self.recent_q.append((tick, data))
        self.latest_tick = tick
        if self.in_window(tick) and (position := self.decoded(POSITIONS, data)):
            self.q[tick] = position
            self.try_estimate()

    def on_command(self, data: bytes) -> None:
        tick = cdr_tick(data, self.dt_ns)
        self.recent_cmd.append((tick, data))
        if self.in_window(tick) and (effort := self.decoded(EFFORTS, data)):  # else a hold, or none torque-driven
            self.cmd[tick] = effort
            self.try_estimate()

    def decoded(self, field: int, data: bytes) -> tuple:
        try:
            decoded = read_joint_state(data, self.heads.get(field))
        except CDRError as err:
            self.get_logger().error(f"ignoring a sample: {err}", throttle_duration_sec=1.0)
            return ()
        self.heads[field] = decoded[1]  # the next sample's head is only compared
        return decoded[field]

    def try_estimate(self) -> None:
        first, last = self.window
        if len(self.q) < last - first + 1 or len(self.cmd) < last - first + 1:
            return
        self.window = None
        ticks = range(first, last + 1)
        q = np.array([self.q[t] for t in ticks], dtype=float)
        effort = np.array([self.cmd[t] for t in ticks], dtype=float)
        driven = np.isfinite(effort).all(axis=0)
        try:
            if self.kind == "load":
                found = self.identifier.identify(q, effort, driven, self.reference(first, last))
                load, std, samples = found.load, dict(zip(LOAD_KEYS, found.load_std, strict=True)), found.samples
                extra = {"projected": str(found.projected).lower(),
                         "residual_rms": ",".join(f"{r:.6f}" for r in found.residual_rms)}
            else:
                est = self.estimator.estimate(q, effort, driven, self.samples or None)
                # the grip's nominal shape, scaled with the mass found
                load = Load(est.mass, est.com_in_tool, est.mass * self.payload_params.inertia_per_kg())
                std, samples = {"mass": est.mass_std}, est.samples
                extra = {"rows": str(est.rows), "residual_rms": f"{est.residual_rms:.6f}"}
        except EstimationError as err:
            self.publish_status(DiagnosticStatus.ERROR, f"no estimate: {err}", {})
            return
        self.publish_load(load, q[-1])
        values = {"model": self.kind}
        for key, value in load.named().items():
            values[key] = f"{value:.9g}"
            if key in std:
                values[f"{key}_std"] = f"{std[key]:.3g}"
        values.update({"samples": str(samples), **extra, "tick": str(last)})
        com_mm = ", ".join(f"{1000 * c:.2f}" for c in load.com)
        message = f"{load.mass:.4f} +- {std['mass']:.4f} kg"
        if self.kind == "load":
            message += f", COM ({com_mm}) mm, principal moments {np.round(load.principal_moments(), 6).tolist()} kg m^2"
        self.publish_status(DiagnosticStatus.OK, message, values)
        self.get_logger().info(f"payload {message} from {samples} samples")

    def publish_load(self, load: Load, q_last: np.ndarray) -> None:
        self.mass_pub.publish(Float64(data=load.mass))
        wrench = WrenchStamped()
        tick_stamp(self.latest_tick, self.dt_ns, wrench.header.stamp)
        wrench.header.frame_id = "tool0"
        R = self.robot.kin.fkine(q_last)[:3, :3]
        force = R.T @ (load.mass * self.gravity)  # the payload's weight, in tool axes
        torque = np.cross(load.com, force)
        wrench.wrench.force.x, wrench.wrench.force.y, wrench.wrench.force.z = force.tolist()
        wrench.wrench.torque.x, wrench.wrench.torque.y, wrench.wrench.torque.z = torque.tolist()
        self.wrench_pub.publish(wrench)
        inertia = InertiaStamped()
        inertia.header.stamp = wrench.header.stamp
        inertia.header.frame_id = "tool0"
        inertia.inertia.m = load.mass
        inertia.inertia.com.x, inertia.inertia.com.y, inertia.inertia.com.z = load.com.tolist()
        i = inertia.inertia
        i.ixx, i.iyy, i.izz, i.ixy, i.ixz, i.iyz = load.inertia_values()
        self.inertia_pub.publish(inertia)

    def publish_status(self, level, message: str, values: dict) -> None:
        status = DiagnosticStatus(level=level, name="payload_estimator", message=message)
        status.values = [KeyValue(key=k, value=v) for k, v in values.items()]
        self.status_pub.publish(status)


def main(args=None) -> int:
    return run_node(PayloadEstimatorNode, args)

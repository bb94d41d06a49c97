"""state_publisher: robot_state_publisher's job with the project's own model (frames.py).

Publishes the URDF on /robot_description (latched), its fixed joints once on /tf_static
(latched) and its moving joints on /tf from /joint_states: parent and child frames from
the URDF, header.stamp the state's own. Off the lockstep chain: it takes /joint_states in
batches (`batch_period`), decodes only the states it sends, and publishes the states on a
grid of `publish_frequency` Hz of sim time, plus the state of every tick where the plant
pauses or brakes (from /plant/status), so a viewer shows where the arm stopped. Until a first reader of /tf is
matched, the last UNSENT_TF messages are kept and sent to it in order. Which states go out
depends only on their stamps: a mission's /tf is the same every run.
"""

from __future__ import annotations

from collections import deque

from diagnostic_msgs.msg import DiagnosticStatus
from geometry_msgs.msg import TransformStamped
from irb1200_description import params as params_mod
from irb1200_description.frames import FrameTree
from irb1200_description.urdf import urdf_path
from irb1200_plumbing.cdr import head_names, read_joint_state, write_tf_message
from irb1200_plumbing.common import (
    JOINT_STATES,
    LATCHED_QOS,
    PLANT_STATUS,
    ROBOT_DESCRIPTION,
    TF,
    TF_QOS,
    TF_STATIC,
    cdr_tick,
    declare,
    default_to_sim_time,
    run_node,
    stream_inputs,
)
from irb1200_plumbing.intra import IntraProcess
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from tf2_msgs.msg import TFMessage

UNSENT_TF = 50  # /tf messages kept while no reader is matched (1 s of the 50 Hz grid)


def transform_msgs(transforms) -> list[TransformStamped]:
    out = []
    for parent, child, _, _ in transforms:
        msg = TransformStamped()
        msg.header.frame_id, msg.child_frame_id = parent, child
        out.append(msg)
    return out


def fill(msgs: list[TransformStamped], transforms, stamp) -> None:
    for msg, (_, _, xyz, quat) in zip(msgs, transforms, strict=True):
        msg.header.stamp = stamp
        t, r = msg.transform.translation, msg.transform.rotation
        t.x, t.y, t.z = xyz
        r.x, r.y, r.z, r.w = quat


class StatePublisher(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("state_publisher", **node_options)
        default_to_sim_time(self)
        p = params_mod.load()
        rate = p.tasks.rate
        description = declare(self, "robot_description", "", "URDF to publish and follow (empty: irb1200.urdf)")
        frequency = declare(self, "publish_frequency", 50.0, "Hz of sim time of the /tf grid")
        self.batch_period = declare(
            self, "batch_period", 0.02, "s between takes of /joint_states (0: each message as it comes)"
        )
        if not 0.0 < frequency <= rate:
            raise ValueError(f"publish_frequency must be in (0, {rate:g}] Hz, got {frequency}")
        self.period = round(rate / frequency)  # ticks between states on the grid
        self.dt_ns = round(1e9 / rate)
        self.urdf = description or urdf_path().read_text(encoding="utf-8")
        self.tree = FrameTree(self.urdf)  # a malformed URDF: ValueError, the node does not start

        self.tf_pub = self.create_publisher(TFMessage, TF, TF_QOS)
        self.create_publisher(String, ROBOT_DESCRIPTION, LATCHED_QOS).publish(String(data=self.urdf))
        static = self.tree.static_transforms()
        static_msgs = transform_msgs(static)
        fill(static_msgs, static, self.get_clock().now().to_msg())
        self.create_publisher(TFMessage, TF_STATIC, LATCHED_QOS).publish(TFMessage(transforms=static_msgs))
        self.unsent: deque[bytes] = deque(maxlen=UNSENT_TF)
        self.inboxes = stream_inputs(self, intra_process, self.batch_period, self.poll,
                                     [(JointState, JOINT_STATES, self.on_state)])
        self.create_subscription(DiagnosticStatus, PLANT_STATUS, self.on_plant_status, LATCHED_QOS)
        self.latest: bytes | None = None  # the latest state off the grid, should the plant stop there
        self.names: tuple[bytes | None, list[str]] = (None, [])  # a state head and its names, decoded once
        self.published = -1  # tick of the last state sent
        self.stopped = -1  # the last tick where the plant paused or braked

    def destroy_node(self) -> None:
        for inbox in self.inboxes or ():
            inbox.destroy()
        super().destroy_node()

    def poll(self) -> None:
        """A batch from the inbox."""
        for data in self.inboxes[0].take() if self.inboxes else ():
            self.on_state(data)

    def on_state(self, data: bytes) -> None:
        """A state's bytes: its stamp read from them, the rest only for the states that go out
        (one in `period`, and the latest, should the plant stop there)."""
        tick = cdr_tick(data, self.dt_ns)
        if tick % self.period == 0 or tick == self.stopped:
            self.publish(data)
        else:
            self.latest = data

    def on_plant_status(self, msg: DiagnosticStatus) -> None:
        if not msg.message.startswith(("paused", "braking")):
            return
        self.poll()  # the states the plant published before it, up to the one it stopped at
        self.stopped = int(next((kv.value for kv in msg.values if kv.key == "tick"), -1))
        if self.latest is not None and cdr_tick(self.latest, self.dt_ns) == self.stopped:
            self.publish(self.latest)

    def publish(self, data: bytes) -> None:
        tick = cdr_tick(data, self.dt_ns)
        if tick == self.published:
            return
        try:
            _, head, positions, _, _ = read_joint_state(data, self.names[0])
            if head != self.names[0]:
                self.names = (head, head_names(head)[1])
            names = self.names[1]
            transforms = self.tree.moving_transforms(dict(zip(names, positions, strict=True)))
        except (KeyError, ValueError) as err:  # CDRError is a ValueError
            self.get_logger().error(f"joint state at tick {tick} does not fit the URDF: {err}", once=True)
            return
        tf = write_tf_message(tick * self.dt_ns, transforms)  # CDR bytes: a message object costs rclpy more to publish
        if self.tf_pub.get_subscription_count() == 0:
            # no reader matched yet (a recorder's subscription can match moments after the first
            # tick): keep the frames for the first one, so a bag has /tf from its first state
            self.unsent.append(tf)
        else:
            while self.unsent:
                self.tf_pub.publish(self.unsent.popleft())
            self.tf_pub.publish(tf)
        self.published = tick


def main(args=None) -> int:
    return run_node(StatePublisher, args)

"""encoder_quantizer: /joint_states -> /encoder/joint_states (angles only, quantized)."""

from __future__ import annotations

import math

from irb1200_plumbing.cdr import CDRError, read_joint_state, write_joint_state
from irb1200_plumbing.common import DDS, ENCODER_STATES, JOINT_STATES, STATE_QOS, declare, run_node
from irb1200_plumbing.intra import IntraProcess
from rclpy.node import Node
from sensor_msgs.msg import JointState

from irb1200_control.encoder import Quantizer


class EncoderQuantizer(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("encoder_quantizer", **node_options)
        bus = intra_process or DDS
        step = declare(self, "resolution_deg", 0.1, "encoder step in degrees (error within +-step/2)")
        self.quantize = Quantizer(math.radians(step))
        self.head: bytes | None = None  # frame_id and names of the latest state: passed on as they came
        self.pub = bus.create_publisher(self, JointState, ENCODER_STATES, STATE_QOS)
        bus.create_subscription(self, JointState, JOINT_STATES, self.on_state, STATE_QOS,
                                on_fields=self.on_state_fields)

    def on_state(self, data: bytes) -> None:
        try:
            fields = read_joint_state(data, self.head)
        except CDRError as err:
            self.get_logger().error(f"ignoring {JOINT_STATES} message: {err}", throttle_duration_sec=1.0)
            return
        self.on_state_fields(fields)

    def on_state_fields(self, fields: tuple) -> None:
        """A state in (read_joint_state's fields), the encoder's out: same stamp (the lockstep
        key), frame_id and names, the angles quantized, no velocity or effort."""
        stamp_ns, self.head, position, _, _ = fields
        angles = self.quantize.values(position)
        self.pub.publish(write_joint_state(stamp_ns, self.head, angles), (stamp_ns, self.head, angles, (), ()))

def main(args=None) -> int:
    return run_node(EncoderQuantizer, args)

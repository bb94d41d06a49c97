"""encoder_quantizer: /joint_states -> /encoder/joint_states (angles only, quantized)."""

from __future__ import annotations

import array
import math

from rclpy.node import Node
from sensor_msgs.msg import JointState

from irb1200_control.encoder import Quantizer
from irb1200_control.nodes.common import ENCODER_STATES, JOINT_STATES, STATE_QOS, declare, run_node
from irb1200_control.nodes.intra import DDS, IntraProcess


class EncoderQuantizer(Node):
    def __init__(self, intra_process: IntraProcess | None = None, **node_options):
        super().__init__("encoder_quantizer", **node_options)
        bus = intra_process or DDS
        step = declare(self, "resolution_deg", 0.1, "encoder step in degrees (error within +-step/2)")
        self.quantize = Quantizer(math.radians(step))
        self.out = JointState()
        self.pub = bus.create_publisher(self, JointState, ENCODER_STATES, STATE_QOS)
        bus.create_subscription(self, JointState, JOINT_STATES, self.on_state, STATE_QOS)

    def on_state(self, msg: JointState) -> None:
        # the stamp is the lockstep key; copied, as a message is not ours to keep
        self.out.header.stamp.sec, self.out.header.stamp.nanosec = msg.header.stamp.sec, msg.header.stamp.nanosec
        self.out.header.frame_id = msg.header.frame_id
        if self.out.name != msg.name:
            self.out.name = list(msg.name)
        self.out.position = array.array("d", self.quantize.values(msg.position))
        self.pub.publish(self.out)


def main(args=None) -> int:
    return run_node(EncoderQuantizer, args)

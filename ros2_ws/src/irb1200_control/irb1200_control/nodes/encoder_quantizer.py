"""encoder_quantizer: /joint_states -> /encoder/joint_states (angles only, quantized)."""

from __future__ import annotations

import math

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from irb1200_control.encoder import Quantizer
from irb1200_control.nodes.common import ENCODER_STATES, JOINT_STATES, STATE_QOS, declare, run_node


class EncoderQuantizer(Node):
    def __init__(self, **node_options):
        super().__init__("encoder_quantizer", **node_options)
        step = declare(self, "resolution_deg", 0.1, "encoder step in degrees (error within +-step/2)")
        self.quantize = Quantizer(math.radians(step))
        self.out = JointState()
        self.pub = self.create_publisher(JointState, ENCODER_STATES, STATE_QOS)
        self.create_subscription(JointState, JOINT_STATES, self.on_state, STATE_QOS)

    def on_state(self, msg: JointState) -> None:
        self.out.header = msg.header  # the stamp is the lockstep key
        self.out.name = msg.name
        self.out.position = self.quantize(np.asarray(msg.position)).tolist()
        self.pub.publish(self.out)


def main(args=None) -> int:
    return run_node(EncoderQuantizer, args)

"""rosbag2-compatible MCAP bags, written, read and recovered without rosbag2 (docs/design.md §7).

A bag is a directory holding `metadata.yaml` and `<name>_0.mcap`, laid out the way rosbag2
(Jazzy, storage plugin `mcap`) writes them, so `ros2 bag info/play`, Foxglove, `rosbags` and
the `mcap` readers all open it. The modules follow rosbag2's own parts: `message_definitions`
(schemas and type hashes), `qos` (offered QoS profiles), `metadata` (metadata.yaml), `writer`,
`reader`, `recovery` (a bag cut short) and `clocks` (log times, replay pacing); none of them
imports rclpy (the nodes do). BagError, which they all raise, is the package's own.
"""


class BagError(Exception):
    """A bag that cannot be written, read or recovered. The message names the file."""

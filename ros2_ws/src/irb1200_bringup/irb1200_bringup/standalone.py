"""A node of the registry made as `ros2 run` makes it, alone: its own parameters' defaults, no
graph around it, nothing spun. What it declares is read back from it (`irb1200 interfaces`,
the launch files' parameter files, `--set`'s checks), so no list of parameters exists
beside the nodes'.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager

from .registry import PLAYER, GraphNode


@contextmanager
def ros_context():
    """An rclpy context of its own to make nodes alone in, on the project's discovery profile;
    shut down on leaving."""
    import rclpy
    from irb1200_plumbing.common import use_discovery_profile

    use_discovery_profile()
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.shutdown(context=context)


@contextmanager
def standalone(spec: GraphNode, context):
    """The node made as `ros2 run` makes it, in a scratch directory (a recorder creates its bag
    where it starts, a player is given an empty bag there), not spun; destroyed on leaving.
    Yields the node and the parameters it had to be given to be made at all."""
    from irb1200_bag.writer import BagWriter
    from rclpy.parameter import Parameter

    cwd = os.getcwd()
    with tempfile.TemporaryDirectory() as scratch:
        os.chdir(scratch)
        node = None
        try:
            given = {}
            if spec is PLAYER:
                BagWriter("empty").close()
                given = {"bag": "empty"}
            overrides = [Parameter(name, value=value) for name, value in given.items()]
            node = spec.load()(context=context, parameter_overrides=overrides)
            yield node, tuple(given)
        finally:
            if hasattr(node, "close"):
                node.close()
            if node is not None:
                node.destroy_node()
            os.chdir(cwd)

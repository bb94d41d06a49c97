"""`irb1200 goal NAME|JSON`: send one goal on /task_goal and follow /task_status to its end.

The goal goes out once the graph's nodes that take goals (the registry's readers of
/task_goal: the task sequencer) listen, so it may start with the graph (mission.launch.py).
The exit code is the outcome: 0 succeeded, 1 failed, 2 rejected, 3 no answer in time.
The same as `ros2 topic pub --once /task_goal std_msgs/msg/String "{data: pick}"` plus
`ros2 topic echo /task_status`, for machines without the ros2 CLI.
"""

from __future__ import annotations

import json
import sys
import threading
import time

EXIT = {"succeeded": 0, "failed": 1, "rejected": 2}
EXIT_TIMEOUT = 3


def run(args) -> int:
    import rclpy
    from irb1200_plumbing.common import EVENT_QOS, TASK_GOAL, TASK_STATUS, spin_nodes, use_discovery_profile
    from irb1200_tasks.goals import goal_label
    from rclpy.node import Node
    from std_msgs.msg import String

    from .registry import NODES

    label = goal_label(args.goal)
    takers = {node.name for node in NODES if TASK_GOAL in node.reads}
    done = threading.Event()
    outcome = {"code": EXIT_TIMEOUT}

    class GoalClient(Node):
        def __init__(self):
            super().__init__("irb1200_goal")
            self.pub = self.create_publisher(String, TASK_GOAL, EVENT_QOS)
            self.create_subscription(String, TASK_STATUS, self.on_status, EVENT_QOS)
            self.sent = False
            self.start = time.monotonic()
            self.create_timer(0.05, self.tick)

        def tick(self) -> None:
            listening = {info.node_name for info in self.get_subscriptions_info_by_topic(TASK_GOAL)}
            if not self.sent and takers <= listening and self.pub.get_subscription_count() >= len(takers):
                self.pub.publish(String(data=args.goal))
                self.sent = True
            if time.monotonic() - self.start > args.timeout:
                print(f"irb1200 goal: no final status for {label!r} within {args.timeout:.0f} s", file=sys.stderr)
                done.set()

        def on_status(self, msg: String) -> None:
            if not self.sent:
                return
            try:
                status = json.loads(msg.data)
            except ValueError:
                return
            print(msg.data, flush=True)
            if status.get("task") == label and status.get("state") in EXIT:
                outcome["code"] = EXIT[status["state"]]
                done.set()

    use_discovery_profile()
    rclpy.init()
    node = GoalClient()
    try:
        spin_nodes([node], done)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return outcome["code"]


def add_commands(commands) -> None:
    parser = commands.add_parser("goal", help="send a goal on /task_goal and follow /task_status to its end")
    parser.add_argument("goal", help="a task name (pick, estimate_payload, identify_load, laser, polish, home, "
                        "mission, abort) or a JSON object")
    parser.add_argument("--timeout", type=float, default=300.0, help="give up after this many wall seconds")
    parser.set_defaults(func=run)

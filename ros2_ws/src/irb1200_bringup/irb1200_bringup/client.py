"""The mission CLI's own node, in the graph beside the others: it sends a goal once the graph
listens and follows /task_status, printing each status as it comes (`irb1200 mission`, `up`).
"""

from __future__ import annotations

import json
import sys
import threading
import time
from dataclasses import dataclass, field

from .registry import MISSION_CLIENT

FINAL_STATES = ("succeeded", "failed", "rejected")


@dataclass
class MissionResult:
    state: str = "unknown"
    reason: str = ""
    statuses: list[dict] = field(default_factory=list)
    wall_time: float = 0.0
    sim_time: float = 0.0


class Progress:
    """Status lines on the terminal and the final result; with `task`, the end of that task's
    goal ends the run."""

    def __init__(self, done: threading.Event, stream=sys.stdout, task: str | None = "mission"):
        self.stream = stream
        self.result = MissionResult()
        self.done = done
        self.task = task
        self.start = time.monotonic()

    def on_status(self, status: dict) -> None:
        self.result.statuses.append(status)
        elapsed = time.monotonic() - self.start
        stamp = float(status.get("stamp", 0.0))
        reason = f" ({status['reason']})" if status.get("reason") else ""
        rtf = stamp / elapsed if elapsed > 0 else 0.0
        print(
            f"[{elapsed:6.1f} s wall | sim {stamp:7.3f} s | x{rtf:4.2f}] "
            f"{status.get('task')}: {status.get('state')}{reason}",
            file=self.stream,
            flush=True,
        )
        if self.task is not None and status.get("task") == self.task and status.get("state") in FINAL_STATES:
            self.result.state = status["state"]
            self.result.reason = status.get("reason", "")
            self.result.sim_time = stamp
            self.result.wall_time = elapsed
            self.done.set()

    def node_exited(self, name: str, code: int) -> None:
        """A node process that dies ends the run, failed."""
        self.result.state = "failed"
        self.result.reason = f"{name} exited with code {code}"


def make_client_node(progress: Progress, goal: str | None, goal_readers: int, **node_options):
    """A node that sends the goal (if any) once its `goal_readers` listen (the sequencer, the
    recorder), and follows /task_status."""
    from irb1200_plumbing.common import EVENT_QOS, TASK_GOAL, TASK_STATUS
    from rclpy.node import Node
    from std_msgs.msg import String

    class MissionClient(Node):
        def __init__(self):
            super().__init__(MISSION_CLIENT.name, **node_options)
            self.goal_pub = self.create_publisher(String, TASK_GOAL, EVENT_QOS)
            self.create_subscription(String, TASK_STATUS, self.on_status, EVENT_QOS)
            self.sent = goal is None
            self.create_timer(0.05, self.send_when_ready)

        def send_when_ready(self) -> None:
            if not self.sent and self.goal_pub.get_subscription_count() >= goal_readers:
                self.goal_pub.publish(String(data=goal))
                self.sent = True

        def on_status(self, msg: String) -> None:
            try:
                progress.on_status(json.loads(msg.data))
            except (ValueError, TypeError):
                self.get_logger().warning(f"unreadable status {msg.data[:80]!r}")

    return MissionClient()

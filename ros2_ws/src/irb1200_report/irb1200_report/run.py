"""A mission read back from its bag: the joint states, segments, statuses and the 3-D
view's topics as arrays indexed by tick (`load_run`)."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from irb1200_bag import bag as bag_mod
from irb1200_control.nodes.common import (
    CELL_MARKERS,
    FT_WRENCH,
    JOINT_STATES,
    PLANT_STATUS,
    ROBOT_DESCRIPTION,
    TASK_STATUS,
    TF,
    TF_STATIC,
    TRAJECTORY,
    stamp_tick,
)
from irb1200_description import params as params_mod


@dataclass
class Segment:
    label: str
    law: str
    start: int  # tick of the first point
    q: np.ndarray  # (N, 6) reference
    allowed: tuple = ()  # the contacts it planned (pairs of body names), from its running status

    @property
    def end(self) -> int:
        return self.start + len(self.q) - 1


@dataclass
class Run:
    """What a mission bag holds, as arrays indexed by tick."""

    dt: float
    ticks: np.ndarray  # (T,) tick of each /joint_states message
    q: np.ndarray  # (T, 6) true joints
    segments: list[Segment] = field(default_factory=list)
    statuses: list[dict] = field(default_factory=list)
    grip_tick: int | None = None  # tick at which the gripper first held the workpiece
    holding: list[tuple[int, bool]] = field(default_factory=list)  # (tick, holding) per plant status
    # the 3-D view's topics, where the bag has them
    robot_description: str = ""
    tf_static: list = field(default_factory=list)  # transforms (frames.Transform)
    tf: dict = field(default_factory=dict)  # tick -> that stamp's transforms
    markers: list = field(default_factory=list)  # (log tick, visualization_msgs/MarkerArray)
    wrench: dict = field(default_factory=dict)  # tick -> F/T reading (6,), tool axes

    def states_between(self, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        sel = (self.ticks >= start) & (self.ticks <= end)
        return self.ticks[sel], self.q[sel]


def load_run(path: str | Path) -> Run:
    from rclpy.serialization import deserialize_message

    p = params_mod.load()
    dt_ns = round(1e9 / float(p.tasks["rate"]))
    bag = bag_mod.Bag(path)
    types = {t.name: bag_mod.message_class(t.type) for t in bag.info.topics}
    ticks, qs, trajectories, statuses, segment_info = [], [], [], [], []
    grip_tick = None
    holding = []
    wrench = {}
    view = (ROBOT_DESCRIPTION, TF_STATIC, TF, CELL_MARKERS)
    wanted = [t for t in (JOINT_STATES, TRAJECTORY, TASK_STATUS, PLANT_STATUS, FT_WRENCH, *view) if t in types]
    description, tf_static, tf, markers = "", [], {}, []
    for topic, log_time, data in bag.messages(wanted):
        msg = deserialize_message(data, types[topic])
        if topic in view:
            if topic == ROBOT_DESCRIPTION:
                description = msg.data
            elif topic == TF_STATIC:
                tf_static += transforms_of(msg)
            elif topic == TF and msg.transforms:
                tf[stamp_tick(msg.transforms[0].header.stamp, dt_ns)] = transforms_of(msg)
            else:
                markers.append((round(log_time / dt_ns), msg))
            continue
        if topic == JOINT_STATES:
            ticks.append(stamp_tick(msg.header.stamp, dt_ns))
            qs.append(msg.position)
        elif topic == TRAJECTORY and msg.points:
            start = stamp_tick(msg.header.stamp, dt_ns)
            trajectories.append((start, np.array([pt.positions for pt in msg.points])))
        elif topic == FT_WRENCH:
            w = msg.wrench
            tick = stamp_tick(msg.header.stamp, dt_ns)
            wrench[tick] = np.array([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
        elif topic == TASK_STATUS:
            status = json.loads(msg.data)
            statuses.append(status)
            if status.get("segment"):
                segment_info.append(status)
        elif topic == PLANT_STATUS:
            values = {kv.key: kv.value for kv in msg.values}
            holding.append((int(values["tick"]), values.get("holding") == "true"))
            if grip_tick is None and holding[-1][1]:
                grip_tick = holding[-1][0]
    segments = []
    for start, q in trajectories:
        info = next((s for s in segment_info if round(s["stamp"] / (dt_ns * 1e-9)) == start), {})
        allowed = tuple(tuple(pair) for pair in info.get("allowed", ()))
        segments.append(Segment(info.get("segment", "hold"), info.get("law", ""), start, q, allowed))
    order = np.argsort(ticks, kind="stable")
    return Run(
        dt=dt_ns * 1e-9,
        ticks=np.asarray(ticks, dtype=int)[order],
        q=np.asarray(qs, dtype=float).reshape(-1, 6)[order],
        segments=segments,
        statuses=statuses,
        grip_tick=grip_tick,
        holding=holding,
        wrench=wrench,
        robot_description=description,
        tf_static=tf_static,
        tf=tf,
        markers=markers,
    )


def transforms_of(msg) -> list:
    """A TFMessage's transforms as (parent, child, xyz, quaternion xyzw) tuples."""
    out = []
    for t in msg.transforms:
        tr, r = t.transform.translation, t.transform.rotation
        out.append((t.header.frame_id, t.child_frame_id, (tr.x, tr.y, tr.z), (r.x, r.y, r.z, r.w)))
    return out

"""A mission read back from its bag: the joint states, segments, statuses and the 3-D
view's topics as arrays indexed by tick (`load_run`)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from irb1200_bag import BagError
from irb1200_bag.message_definitions import message_class
from irb1200_bag.reader import Bag
from irb1200_description import params as params_mod
from irb1200_plumbing import cdr
from irb1200_plumbing.common import (
    CELL_MARKERS,
    FT_WRENCH,
    JOINT_STATES,
    PLANT_STATUS,
    ROBOT_DESCRIPTION,
    TASK_STATUS,
    TF,
    TF_STATIC,
    TRAJECTORY,
    stamp_ns_tick,
    stamp_tick,
)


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
    effort: np.ndarray  # (T, 6) the joints' applied torques, N m
    segments: list[Segment] = field(default_factory=list)
    statuses: list[dict] = field(default_factory=list)
    grip_tick: int | None = None  # tick at which the gripper first held the workpiece
    holding: list[tuple[int, bool]] = field(default_factory=list)  # (tick, holding) per plant status
    parts: list[tuple[int, str]] = field(default_factory=list)  # (tick, its parts: scene.parts_text) per plant status
    limits: list[tuple[int, str]] = field(default_factory=list)  # (tick, the limits the plant hit) per plant status
    # the 3-D view's topics, where the bag has them
    robot_description: str = ""
    tf_static: list = field(default_factory=list)  # transforms (frames.Transform)
    tf: dict = field(default_factory=dict)  # tick -> that stamp's transforms
    markers: list = field(default_factory=list)  # (log tick, visualization_msgs/MarkerArray)
    # the F/T readings in tool axes: the ticks (ascending, one reading each) and the (W, 6) readings;
    # arrays, not a dict of small ones, so that the run pickles in a blink (for the figures' pool)
    wrench_ticks: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    wrench: np.ndarray = field(default_factory=lambda: np.zeros((0, 6)))

    def states_between(self, start: int, end: int) -> tuple[np.ndarray, np.ndarray]:
        sel = (self.ticks >= start) & (self.ticks <= end)
        return self.ticks[sel], self.q[sel]

    def wrench_at(self, ticks: np.ndarray) -> np.ndarray:
        """(len(ticks), 6) the F/T reading of each tick, zero where there is none."""
        ticks = np.asarray(ticks, dtype=int)
        out = np.zeros((len(ticks), 6))
        if len(self.wrench_ticks):
            at = np.minimum(np.searchsorted(self.wrench_ticks, ticks), len(self.wrench_ticks) - 1)
            there = self.wrench_ticks[at] == ticks
            out[there] = self.wrench[at[there]]
        return out


def load_run(path: str | Path) -> Run:
    """The run a bag holds. Each topic is read on its own, in log-time order: the 1 kHz streams
    (joint states, F/T readings) decoded in bulk, trajectories and transforms by cdr too, the
    topics of few messages by rclpy."""
    from rclpy.serialization import deserialize_message

    p = params_mod.load()
    dt_ns = round(1e9 / p.tasks.rate)
    bag = Bag(path)
    types = {t.name: t.type for t in bag.info.topics}
    view = (ROBOT_DESCRIPTION, TF_STATIC, TF, CELL_MARKERS)
    messages = bag.topic_messages((JOINT_STATES, TRAJECTORY, TASK_STATUS, PLANT_STATUS, FT_WRENCH, *view))

    def decoded(topic: str) -> Iterator[tuple[int, object]]:
        """(log time, message object) of each message of a topic."""
        cls = message_class(types[topic]) if messages[topic].data else None
        for log_time, data in zip(messages[topic].log_times, messages[topic].data, strict=True):
            yield log_time, deserialize_message(data, cls)

    try:
        stamps, q, _, effort = cdr.joint_state_arrays(messages[JOINT_STATES].data)
        wrench_stamps, wrench_values = cdr.wrench_stamped_arrays(messages[FT_WRENCH].data)
        tf_messages = {topic: [cdr.read_tf_message(data) for data in messages[topic].data] for topic in (TF_STATIC, TF)}
    except cdr.CDRError as err:
        raise BagError(f"{bag.path}: {err}") from None
    ticks = [stamp_ns_tick(stamp, dt_ns) for stamp in stamps.tolist()]
    wrench_ticks = np.array([stamp_ns_tick(stamp, dt_ns) for stamp in wrench_stamps.tolist()], dtype=int)
    by_tick = np.argsort(wrench_ticks, kind="stable")
    wrench_ticks, wrench_values = wrench_ticks[by_tick], np.asarray(wrench_values).reshape(-1, 6)[by_tick]
    last = np.r_[wrench_ticks[1:] != wrench_ticks[:-1], True]  # of a tick's readings, the last one logged
    trajectories = [trajectory(data, types[TRAJECTORY], dt_ns) for data in messages[TRAJECTORY].data]
    statuses, segment_info = [], []
    for _, msg in decoded(TASK_STATUS):
        status = json.loads(msg.data)
        statuses.append(status)
        if status.get("segment"):
            segment_info.append(status)
    grip_tick = None
    holding, parts, limits = [], [], []
    for _, msg in decoded(PLANT_STATUS):
        values = {kv.key: kv.value for kv in msg.values}
        holding.append((int(values["tick"]), values.get("holding") == "true"))
        parts.append((holding[-1][0], values.get("parts", "")))
        limits.append((holding[-1][0], values.get("limits", "")))
        if grip_tick is None and holding[-1][1]:
            grip_tick = holding[-1][0]
    description, tf_static, tf, markers = "", [], {}, []
    for _, msg in decoded(ROBOT_DESCRIPTION):
        description = msg.data
    for transforms in tf_messages[TF_STATIC]:
        tf_static += [transform[1:] for transform in transforms]
    for transforms in tf_messages[TF]:
        if transforms:
            tf[stamp_ns_tick(transforms[0][0], dt_ns)] = [transform[1:] for transform in transforms]
    for log_time, msg in decoded(CELL_MARKERS):
        markers.append((round(log_time / dt_ns), msg))
    segments = []
    for start, q_ref in trajectories:
        if not len(q_ref):
            continue
        info = next((s for s in segment_info if round(s["stamp"] / (dt_ns * 1e-9)) == start), {})
        allowed = tuple(tuple(pair) for pair in info.get("allowed", ()))
        segments.append(Segment(info.get("segment", "hold"), info.get("law", ""), start, q_ref, allowed))
    order = np.argsort(ticks, kind="stable")
    return Run(
        dt=dt_ns * 1e-9,
        ticks=np.asarray(ticks, dtype=int)[order],
        q=q.reshape(-1, 6)[order],
        effort=effort.reshape(-1, 6)[order],
        segments=segments,
        statuses=statuses,
        grip_tick=grip_tick,
        holding=holding,
        parts=parts,
        limits=limits,
        wrench_ticks=wrench_ticks[last],
        wrench=wrench_values[last],
        robot_description=description,
        tf_static=tf_static,
        tf=tf,
        markers=markers,
    )


def trajectory(data: bytes, type_name: str, dt_ns: int) -> tuple[int, np.ndarray]:
    """(start tick, positions: points x joints) of a serialized JointTrajectory: read by cdr
    in the layout this project's nodes write, by rclpy in any other."""
    try:
        stamp_ns, _, _, positions, _, _ = cdr.read_joint_trajectory(data)
    except cdr.CDRError:
        from rclpy.serialization import deserialize_message

        msg = deserialize_message(data, message_class(type_name))
        return stamp_tick(msg.header.stamp, dt_ns), np.array([pt.positions for pt in msg.points])
    return stamp_ns_tick(stamp_ns, dt_ns), np.array(positions)


def transforms_of(msg) -> list:
    """A TFMessage's transforms as (parent, child, xyz, quaternion xyzw) tuples."""
    out = []
    for t in msg.transforms:
        tr, r = t.transform.translation, t.transform.rotation
        out.append((t.header.frame_id, t.child_frame_id, (tr.x, tr.y, tr.z), (r.x, r.y, r.z, r.w)))
    return out

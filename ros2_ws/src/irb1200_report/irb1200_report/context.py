"""What a figure needs from a run: its tasks (the stretches of one task's segments), their
colours, the arm's frames at every joint state, and the mission's key poses. No ROS, no
matplotlib here."""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from irb1200_description import params as params_mod
from irb1200_description.kinematics import Kinematics

if TYPE_CHECKING:  # run imports ROS message code; the figures only need its data classes' shape
    from .run import Run, Segment

TASK_TITLES = {
    "pick": "Pick",
    "estimate_payload": "Payload identification",
    "identify_load": "Load identification",
    "laser": "Laser rust removal",
    "home": "Home",
    "polish": "Polishing",
}
# task colours stay clear of the cell's (green workpiece, red laser, yellow desk, brown pulley)
TASK_COLOURS = {
    "pick": "tab:blue",
    "estimate_payload": "tab:purple",
    "identify_load": "tab:purple",
    "laser": "tab:orange",
    "home": "tab:cyan",
    "polish": "tab:pink",
}
SPARE_COLOURS = ("tab:olive", "navy", "darkmagenta", "tab:gray", "black")
IDLE_COLOUR = "0.6"


@dataclass
class TaskRun:
    """The consecutive reference segments of one task ("laser/approach", "laser/stroke", ...)."""

    name: str
    segments: list[Segment]

    @property
    def start(self) -> int:
        return self.segments[0].start

    @property
    def end(self) -> int:
        return self.segments[-1].end

    @property
    def title(self) -> str:
        return task_title(self.name)

    @property
    def laws(self) -> list[str]:
        return list(dict.fromkeys(s.law for s in self.segments if s.law))


def task_title(name: str) -> str:
    return TASK_TITLES.get(name, name.replace("_", " ").capitalize())


def task_of(label: str) -> str:
    return label.split("/", 1)[0]


def group_tasks(segments: list[Segment]) -> list[TaskRun]:
    """Segments grouped into runs of the same task, in mission order."""
    out: list[TaskRun] = []
    for seg in segments:
        name = task_of(seg.label)
        if out and out[-1].name == name:
            out[-1].segments.append(seg)
        else:
            out.append(TaskRun(name, [seg]))
    return out


@dataclass
class PlotContext:
    run: Run
    metrics: dict
    true_mass: float | None = None
    animate: bool = True
    params: params_mod.Params = field(default_factory=params_mod.load)

    @cached_property
    def kin(self) -> Kinematics:
        return Kinematics(self.params.robot)

    @cached_property
    def tasks(self) -> list[TaskRun]:
        return group_tasks(self.run.segments)

    @cached_property
    def colours(self) -> dict[str, str]:
        out, spare = {}, iter(SPARE_COLOURS * 4)
        for task in self.tasks:
            if task.name not in out:
                out[task.name] = TASK_COLOURS.get(task.name) or next(spare)
        return out

    @cached_property
    def frames(self) -> np.ndarray:
        """(T, 6, 4, 4) world poses of DH frames 1..6 at every joint state."""
        return fkine_all_batch(self.kin, self.run.q)

    @cached_property
    def tool(self) -> np.ndarray:
        """(T, 3) tool position of every joint state."""
        return self.frames[:, -1, :3, 3]

    def arm(self, i: int) -> np.ndarray:
        """(7, 3) stick figure at joint state i: the base and the DH frame origins 1..6."""
        return np.vstack([np.zeros(3), self.frames[i, :, :3, 3]])

    @cached_property
    def task_index(self) -> np.ndarray:
        """Index into `tasks` of the task each joint state belongs to: the last one started
        by then (a hold after a task's last segment is still that task); -1 before the first."""
        starts = np.array([task.start for task in self.tasks], dtype=int)
        return np.searchsorted(starts, self.run.ticks, side="right") - 1

    def index_at(self, tick: int) -> int:
        """Index of the joint state at (or just after) a tick."""
        return int(np.clip(np.searchsorted(self.run.ticks, tick), 0, len(self.run.ticks) - 1))

    def holding(self, tick: int) -> bool:
        return self.run.grip_tick is not None and tick >= self.run.grip_tick

    def segment(self, label: str) -> Segment | None:
        return next((s for s in self.run.segments if s.label == label), None)


def fkine_all_batch(kin: Kinematics, q: np.ndarray) -> np.ndarray:
    """Kinematics.fkine_all for many joint vectors at once: (N, 6) -> (N, 6, 4, 4)."""
    q = np.asarray(q, dtype=float).reshape(-1, 6)
    T = np.broadcast_to(np.eye(4), (len(q), 4, 4))
    out = np.empty((len(q), 6, 4, 4))
    for i, X in enumerate(kin.fixed):
        c, s = np.cos(q[:, i])[:, None], np.sin(q[:, i])[:, None]
        G = np.broadcast_to(X, (len(q), 4, 4)).copy()  # Rot_z(theta) X, by rows
        G[:, 0] = c * X[0] - s * X[1]
        G[:, 1] = s * X[0] + c * X[1]
        T = T @ G
        out[:, i] = T
    return out


def task_pieces(ctx: PlotContext) -> list[tuple[str, np.ndarray]]:
    """Contiguous runs of joint states of one task: (task name, or '' before the first; indices)."""
    idx = ctx.task_index
    if len(idx) == 0:
        return []
    cuts = np.flatnonzero(np.diff(idx)) + 1
    out = []
    for a, b in zip(np.r_[0, cuts], np.r_[cuts, len(idx)], strict=True):
        name = ctx.tasks[idx[a]].name if idx[a] >= 0 else ""
        out.append((name, np.arange(max(a - 1, 0), b)))  # overlap one sample: the path stays joined
    return out


def task_label(name: str) -> str:
    return TASK_TITLES.get(name, name) if name else "before the first task"


def key_poses(ctx: PlotContext) -> list[tuple[str, int]]:
    """(name, tick) of the mission's key poses that this run reached."""
    run = ctx.run
    if len(run.ticks) == 0:
        return []
    poses = [("start", int(run.ticks[0]))]
    if run.grip_tick is not None:
        poses.append(("grip", run.grip_tick))
    stroke = ctx.segment("laser/stroke")
    if stroke is not None:
        poses.append(("laser stroke start", stroke.start))
        if stroke.end <= run.ticks[-1]:
            poses.append(("laser stroke end", stroke.end))
    sweep = ctx.segment("polish/sweep")
    if sweep is not None:
        poses.append(("polishing sweep start", sweep.start))
    final = [s.get("state") for s in run.statuses if s.get("task") == "mission" and s.get("state") != "running"]
    poses.append(("end of mission" if final and final[-1] == "succeeded" else "end of the recording",
                  int(run.ticks[-1])))
    return sorted(poses, key=lambda pose: pose[1])

"""Mission report from a recorded bag: metrics.json (and the figures of `plots`).

`irb1200 report BAG --out DIR` regenerates it from any mission bag; `irb1200 mission
--report DIR` calls the same code.
"""

from __future__ import annotations

import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from irb1200_control.laws import Gains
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
from irb1200_description.kinematics import Kinematics, rotation_error
from irb1200_description.load import Load

from . import bag as bag_mod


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


def tracking(run: Run, seg: Segment, skip: float = 0.0) -> dict:
    """Joint tracking error of one segment (deg), optionally after its first `skip` seconds."""
    ticks, q = run.states_between(seg.start + int(round(skip / run.dt)), seg.end)
    if len(ticks) == 0:
        return {"samples": 0}
    err = np.degrees(q - seg.q[ticks - seg.start])
    return {
        "samples": int(len(ticks)),
        "rms_deg": [round(float(x), 5) for x in np.sqrt((err**2).mean(axis=0))],
        "max_deg": [round(float(x), 5) for x in np.abs(err).max(axis=0)],
    }


def polish_series(run: Run) -> dict | None:
    """Along the polishing sweep: time, normal contact force, arc angle and the workpiece
    centre's distance from the pulley axis (from the recorded joints and F/T readings)."""
    from .planning import Planner

    seg = next((s for s in run.segments if s.label == "polish/sweep"), None)
    if seg is None:
        return None
    from irb1200_description.model import Robot

    planner = Planner(Robot())
    _, normal, u0, w0, along = planner.polish_geometry()
    p = params_mod.load()
    kin = Kinematics(p.robot)
    axis = p.cell_vector("pulley", "axis")
    axis = axis / np.linalg.norm(axis)
    ticks, q = run.states_between(seg.start, seg.end)
    force, angle, radius = [], [], []
    for tick, qk in zip(ticks, q, strict=True):
        T = kin.fkine(qk)
        rel = T[:3, 3] + T[:3, :3] @ p.payload.com_in_tool - along
        radial = rel - (rel @ axis) * axis
        n = radial / np.linalg.norm(radial)
        f_world = T[:3, :3] @ run.wrench.get(int(tick), np.zeros(6))[:3]
        force.append(float(f_world @ n))
        angle.append(float(np.degrees(np.arctan2(radial @ w0, radial @ u0))))
        radius.append(float(np.linalg.norm(radial)))
    return {
        "t": (ticks - seg.start) * run.dt,
        "force": np.array(force),
        "angle_deg": np.array(angle),
        "radius": np.array(radius),
        "target_force": float(p.tasks["polish"]["force"]),
        "target_radius": planner.polish_radius(),
        "ramp": Gains().force_ramp,
    }


def polish_metrics(run: Run) -> dict | None:
    """The polishing figures: from 0.3 s after first contact until the ramp-down."""
    s = polish_series(run)
    if s is None:
        return None
    touching = np.flatnonzero(s["force"] > 0.0)
    if len(touching) == 0:
        return {"contact": False}
    first = touching[0]
    t_contact = s["t"][first]
    window = (s["t"] >= t_contact + 0.3) & (s["t"] <= s["t"][-1] - s["ramp"])
    f = s["force"][window]
    err = f - s["target_force"]
    return {
        "contact": True,
        "first_contact_s": round(float(t_contact), 3),
        "force_rms_error_n": round(float(np.sqrt(np.mean(err**2))), 4),
        "force_min_n": round(float(f.min()), 4),
        "force_max_n": round(float(f.max()), 4),
        "force_peak_n": round(float(s["force"].max()), 4),
        "arc_min_deg": round(float(s["angle_deg"][window].min()), 3),
        "arc_max_deg": round(float(s["angle_deg"][window].max()), 3),
        "radius_error_max_mm": round(1000 * float(np.abs(s["radius"][window] - s["target_radius"]).max()), 4),
    }


def clearance_metrics(run: Run) -> dict:
    """Per task, from the recorded joint states (every tick): the smallest distance between
    any two bodies of the cell outside the contacts the task plans, and that pair."""
    from irb1200_description.model import Robot
    from irb1200_description.scene import Scene, pair_name

    robot = Robot()
    scene = Scene(robot)
    workpiece = scene.desk_grip_pose(robot.params)
    out: dict = {}
    held = False
    for seg in run.segments:
        was_held = held
        held = next((h for tick, h in reversed(run.holding) if tick <= seg.start), False)
        ticks, q = run.states_between(seg.start, seg.end)
        if len(ticks) == 0:
            continue
        if was_held and not held:
            workpiece = robot.kin.fkine(q[0])  # let go where it was
        scene.set_workpiece(workpiece)
        check = scene.trace(q, held, seg.allowed)  # the contacts its running status says it planned
        task = seg.label.split("/")[0]
        if check.closest is not None and check.clearance < out.get(task, {}).get("clearance_mm", math.inf) / 1000:
            out[task] = {"clearance_mm": round(1000 * check.clearance, 3), "closest": pair_name(check.closest)}
    return out


def metrics(run: Run) -> dict:
    p = params_mod.load()
    kin = Kinematics(p.robot)
    out: dict = {"segments": []}
    for seg in run.segments:
        out["segments"].append(
            {
                "label": seg.label,
                "law": seg.law,
                "start_s": round(seg.start * run.dt, 3),
                "duration_s": round((seg.end - seg.start) * run.dt, 3),
                "tracking": tracking(run, seg),
                "tracking_after_50ms": tracking(run, seg, 0.05),
            }
        )
    if run.grip_tick is not None:
        ticks, q = run.states_between(run.grip_tick, run.grip_tick)
        if len(ticks):
            T = kin.fkine(q[0])
            goal = p.pose("pick_pose")
            out["grip"] = {
                "tick": run.grip_tick,
                "position_error_mm": round(1000 * float(np.linalg.norm(T[:3, 3] - goal[:3, 3])), 4),
                "angle_error_deg": round(math.degrees(rotation_error(T[:3, :3], goal[:3, :3])), 4),
            }
    estimates = [s for s in run.statuses if s.get("task") in ("estimate_payload", "identify_load") and "mass" in s]
    if estimates:
        out["payload"] = {"mass": estimates[-1]["mass"], "mass_std": estimates[-1]["mass_std"]}
        if estimates[-1].get("load"):
            out["load"] = {"identified": estimates[-1]["load"], "condition": estimates[-1].get("condition")}
    polish = polish_metrics(run)
    if polish is not None:
        out["polish"] = polish
    if run.segments:
        out["clearance"] = clearance_metrics(run)
    final = [s for s in run.statuses if s.get("task") == "mission" and s.get("state") in ("succeeded", "failed")]
    if final:
        out["mission"] = {"state": final[-1]["state"], "sim_time_s": final[-1]["stamp"]}
    return out


def load_comparison(identified: dict, truth: Load) -> dict:
    """The identified load data against the truth: the truth's values and the errors in mass
    (%), each COM coordinate (mm) and each principal moment (%, ascending)."""
    found = Load.from_named(identified)
    moments, true_moments = found.principal_moments(), truth.principal_moments()
    return {
        "truth": truth.named(),
        "mass_error_pct": round(100 * (found.mass - truth.mass) / truth.mass, 4),
        "com_error_mm": [round(1000 * float(e), 4) for e in found.com - truth.com],
        "principal_moments": [round(float(m), 8) for m in moments],
        "true_principal_moments": [round(float(m), 8) for m in true_moments],
        "moment_error_pct": [round(100 * float(e), 3) for e in (moments - true_moments) / true_moments],
    }


def write_report(bag: Path, out_dir: Path, result=None, truth: Load | None = None) -> dict:
    """metrics.json, the figures and the page; `truth` (the plant's load, which the bag does not
    hold) is set beside the identified load when given."""
    from . import plots, report_page

    out_dir.mkdir(parents=True, exist_ok=True)
    run_data = load_run(bag)
    data = metrics(run_data)
    if truth is not None and "load" in data:
        data["load"].update(load_comparison(data["load"]["identified"], truth))
    if result is not None:
        data.setdefault("mission", {})
        data["mission"].update(
            {"state": result.state, "wall_time_s": round(result.wall_time, 3), "sim_time_s": result.sim_time}
        )
        if result.wall_time > 0:
            data["mission"]["real_time_factor"] = round(result.sim_time / result.wall_time, 3)
    (out_dir / "metrics.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    figures = plots.write_plots(run_data, data, out_dir, true_mass=None if truth is None else truth.mass)
    report_page.write_page(run_data, data, figures, out_dir, source=bag)
    return data


def run(args) -> int:
    try:
        write_report(Path(args.bag), Path(args.out))
    except bag_mod.BagError as err:
        print(f"irb1200 report: {err}", file=sys.stderr)
        return 2
    print(f"report written to {args.out}")
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("report", help="metrics (and plots) from a mission bag")
    parser.add_argument("bag", help="bag directory")
    parser.add_argument("--out", required=True, help="output directory")
    parser.set_defaults(func=run)

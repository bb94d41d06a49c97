"""The mission's figures from a run read back from its bag: tracking per segment, the grip,
the payload estimate, the load against the truth, polishing force, clearances. No ROS here."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from irb1200_control.laws import Gains
from irb1200_control.plant import TORQUE_LIMIT
from irb1200_description import params as params_mod
from irb1200_description.kinematics import Kinematics, rotation_error
from irb1200_description.load import Load
from irb1200_tasks.tasks import ESTIMATING_TASKS, WHOLE_RUNS

from .context import fkine_all_batch

if TYPE_CHECKING:  # run imports ROS message code; the figures only need its data classes' shape
    from .run import Run, Segment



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


def peak_torque_ratio(run: Run, seg: Segment, tau_max: np.ndarray) -> float | None:
    """The largest |tau| / tau_max of any joint over a segment's ticks (1: at the drive's limit)."""
    sel = (run.ticks >= seg.start) & (run.ticks <= seg.end)
    if not sel.any():
        return None
    return round(float((np.abs(run.effort[sel]) / tau_max).max()), 4)


def saturated(run: Run, seg: Segment) -> bool:
    """Whether the plant said a joint was at its torque limit during the segment (its statuses
    say when the limits hit change)."""
    before = [text for tick, text in run.limits if tick <= seg.start]
    during = [text for tick, text in run.limits if seg.start < tick <= seg.end]
    # a status's limits: "KIND:JOINTS" entries (plant._limit), space-separated
    return any(entry.split(":")[0] == TORQUE_LIMIT for text in before[-1:] + during for entry in text.split())


def cycle_metrics(run: Run, polished: list[dict | None]) -> dict | None:
    """A cycle's figures: per part its result, cycle time and share per task, its polishing
    force (`polished`: each sweep's polish_metrics, in order), where it came to rest (its
    distance from the nearest output or reject slot, how high above the desk, its tilt), and
    the parts per hour."""
    from irb1200_description.scene import parse_parts_text, part_height, part_tilt

    final = next((s for s in reversed(run.statuses) if s.get("task") == "cycle" and s.get("state") == "succeeded"),
                 None)
    parts = [s for s in run.statuses if s.get("task") == "part" and s.get("state") in ("succeeded", "rejected")]
    if final is None and not parts:
        return None
    p = params_mod.load()
    slots = np.vstack([p.cell.trays.output, [p.cell.trays.reject]])
    resting = parse_parts_text(p, run.parts[-1][1]) if run.parts else []
    sweeps = iter(polished)  # one per part polished
    rows = []
    for status in parts:
        tasks = status.get("tasks", {})
        total = float(status.get("cycle_time", 0.0))
        row = {"part": status.get("part"), "state": status["state"], "reason": status.get("reason", ""),
               "cycle_time_s": total, "tasks_s": tasks,
               "share_pct": {k: round(100 * v / total, 2) for k, v in tasks.items()} if total else {}}
        if "polish" in tasks:
            polish = next(sweeps, None) or {}
            row["polish"] = {key: polish[key] for key in ("force_rms_error_n", "force_peak_n") if key in polish}
        k = int(status.get("part", 0)) - 1
        T = resting[k] if 0 <= k < len(resting) else None
        if T is not None:
            row["place_error_mm"] = round(1000 * float(np.min(np.linalg.norm(slots - T[:2, 3], axis=1))), 4)
            row["height_above_desk_mm"] = round(1000 * part_height(p, T), 4)
            row["tilt_deg"] = round(math.degrees(part_tilt(T)), 4)
        rows.append(row)
    out = {"parts": rows}
    if final is not None:
        out.update(placed=final.get("parts"), rejected=final.get("rejected"), cycle_time_s=final.get("cycle_time"),
                   parts_per_hour=final.get("parts_per_hour"))
    done = [r["cycle_time_s"] for r in rows if r["state"] == "succeeded"]
    if done:
        out["mean_part_time_s"] = round(float(np.mean(done)), 3)
    placed = [r["place_error_mm"] for r in rows if "place_error_mm" in r]
    if placed:
        out["place_error_max_mm"] = max(placed)
    return out


def part_text(part: dict) -> str:
    """A cycle's part (one of cycle_metrics' rows) in words, as the mission's summary and a
    study's row give it: its number, result, cycle time and share per task."""
    shares = ", ".join(f"{task} {share:.0f} %" for task, share in part["share_pct"].items())
    return f"part {part['part']}: {part['state']} in {part['cycle_time_s']:.3f} s ({shares})"


def tracking_max(segments: list[dict]) -> float | None:
    """The largest tracking error of joints 1-3 after each segment's first 50 ms, deg."""
    worst = [max(s["tracking_after_50ms"]["max_deg"][:3]) for s in segments if s["tracking_after_50ms"].get("samples")]
    return max(worst) if worst else None


def polish_series(run: Run, seg: Segment | None = None) -> dict | None:
    """Along a polishing sweep (the run's first unless given): time, normal contact force, arc
    angle and the workpiece centre's distance from the pulley axis (from the recorded joints
    and F/T readings)."""
    from irb1200_tasks.planning import Planner

    seg = seg or next((s for s in run.segments if s.label == "polish/sweep"), None)
    if seg is None:
        return None
    from irb1200_description.model import Robot

    planner = Planner(Robot())
    _, _, u0, w0, along = planner.polish_geometry()
    p = params_mod.load()
    axis = p.cell.pulley.axis
    axis = axis / np.linalg.norm(axis)
    ticks, q = run.states_between(seg.start, seg.end)
    T = fkine_all_batch(Kinematics(p.robot), q)[:, -1]  # every tick's tool pose at once
    rotation, origin = T[:, :3, :3], T[:, :3, 3]
    rel = origin + rotation @ p.payload.com_in_tool - along
    radial = rel - np.outer(rel @ axis, axis)
    radius = np.linalg.norm(radial, axis=1)
    f_world = np.einsum("nij,nj->ni", rotation, run.wrench_at(ticks)[:, :3])
    force = np.einsum("ni,ni->n", f_world, radial / radius[:, None])
    angle = np.degrees(np.arctan2(radial @ w0, radial @ u0))
    return {
        "t": (ticks - seg.start) * run.dt,
        "force": force,
        "angle_deg": angle,
        "radius": radius,
        "target_force": p.tasks.polish.force,
        "target_radius": planner.polish_radius(),
        "ramp": Gains().force_ramp,
    }


def polish_metrics(run: Run, seg: Segment | None = None) -> dict | None:
    """The polishing figures of a sweep (the run's first unless given): from 0.3 s after first
    contact until the ramp-down."""
    s = polish_series(run, seg)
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
    from irb1200_description.scene import Scene, pair_name, parse_parts_text

    robot = Robot()
    scene = Scene(robot)
    out: dict = {}
    for seg in run.segments:
        held = next((h for tick, h in reversed(run.holding) if tick <= seg.start), False)
        ticks, q = run.states_between(seg.start, seg.end)
        if len(ticks) == 0:
            continue
        parts = next((text for tick, text in reversed(run.parts) if tick <= seg.start), None)
        if parts is not None:  # where the plant said the parts were
            scene.set_parts([T for T in parse_parts_text(robot.params, parts) if T is not None])
        task = seg.label.split("/")[0]
        below = out.get(task, {}).get("clearance_mm", math.inf) / 1000  # what the task's earlier segments came to
        check = scene.trace(q, held, seg.allowed, below)  # the contacts its running status says it planned
        if check.closest is not None and check.clearance < below:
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
                "peak_torque_ratio": peak_torque_ratio(run, seg, p.robot.tau_max),
                "torque_saturated": saturated(run, seg),
            }
        )
    ratios = [(s["peak_torque_ratio"], s["label"]) for s in out["segments"] if s["peak_torque_ratio"] is not None]
    if ratios:
        peak, label = max(ratios)
        out["torque"] = {"peak_ratio": peak, "peak_segment": label,
                         "saturated_segments": sum(s["torque_saturated"] for s in out["segments"])}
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
    estimates = [s for s in run.statuses if s.get("task") in ESTIMATING_TASKS and "mass" in s]
    if estimates:
        out["payload"] = {"mass": estimates[-1]["mass"], "mass_std": estimates[-1]["mass_std"]}
        # the whole load: the last identification's (a cycle identifies its first part's, then checks masses)
        identified = [s for s in estimates if s.get("load")]
        if identified:
            out["load"] = {"identified": identified[-1]["load"], "condition": identified[-1].get("condition")}
    polished = [polish_metrics(run, seg) for seg in run.segments if seg.label == "polish/sweep"]
    if polished:
        out["polish"] = polished[0]
    if run.segments:
        out["clearance"] = clearance_metrics(run)
    cycle = cycle_metrics(run, polished)
    if cycle is not None:
        out["cycle"] = cycle | {"tracking_max_deg": tracking_max(out["segments"])}
    final = [s for s in run.statuses if s.get("task") in WHOLE_RUNS and s.get("state") in ("succeeded", "failed")]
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


def last_estimate(statuses: list[dict]) -> dict | None:
    """The last successful estimate_payload or identify_load status (its task, mass, standard error)."""
    found = None
    for s in statuses:
        if s.get("task") in ESTIMATING_TASKS and s.get("state") == "succeeded" and "mass" in s:
            found = s
    return found


def payload_estimate(statuses: list[dict]) -> tuple[float, float] | None:
    """(mass, standard error) in kg from the last successful estimate."""
    found = last_estimate(statuses)
    return None if found is None else (float(found["mass"]), float(found.get("mass_std", float("nan"))))

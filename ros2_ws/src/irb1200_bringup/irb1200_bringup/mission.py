"""`irb1200 mission`: start the whole graph, record it, run the mission, shut down.

Every node runs as its own process (the executables `ros2 run` starts), or with
--inprocess all in this process on one executor (launcher.py); the nodes are the
registry's and their parameters the mission's options' (cell.py). The plant does not tick
until every topic the graph writes has all its readers, the bag recorder among them, so a
recording starts at tick 0 every time; the exit code is 0 only when the mission succeeded.
The chain is pinned to one CPU and the rest to the others unless --no-pin.
"""

from __future__ import annotations

import json
import math
import signal
import sys
import threading
import time
from pathlib import Path

from irb1200_description import params as params_mod
from irb1200_description.load import LoadError
from irb1200_tasks.goals import TIMINGS, GoalError, parse_goal

from . import cell, overrides
from .client import Progress

EXIT_INTERRUPTED = 130


def options_record(args) -> dict:
    """Every option the mission ran with, and its --set values as NODE.PARAM: value."""
    record = {key: getattr(args, key) for key in (
        "controller", "load", "payload_mass", "payload_com", "payload_inertia", "payload_model", "belt_friction",
        "real_time_factor", "inprocess", "view", "pin", "foxglove")}
    record["set"] = {f"{node}.{name}": value for node, values in args.overrides.items()
                     for name, value in values.items()}
    return record


def goal_text(args) -> str:
    goal = {"task": "mission", "controller": args.controller}
    if args.parts is not None:
        goal.update(task="cycle", parts=args.parts, timing=args.timing)
        if args.speed_scale is not None:
            goal["speed_scale"] = args.speed_scale
    model = args.payload_model
    if model is not None:
        goal["payload"] = model if model in ("estimate", "none") else float(model)
    return json.dumps(goal)


def summary_table(data: dict) -> str:
    """The closing summary: per segment tracking, then the task figures."""
    lines = [f"{'segment':30s} {'law':7s} {'RMS err j1-3 (deg)':>24s} {'max err j1-3 (deg)':>24s} {'|tau|/max':>9s}"]
    for seg in data.get("segments", []):
        t = seg["tracking_after_50ms"]
        if not t.get("samples"):
            continue
        rms = " ".join(f"{x:7.3f}" for x in t["rms_deg"][:3])
        worst = " ".join(f"{x:7.3f}" for x in t["max_deg"][:3])
        lines.append(f"{seg['label']:30s} {seg['law']:7s} {rms:>24s} {worst:>24s} {seg['peak_torque_ratio']:9.3f}")
    if "grip" in data:
        g = data["grip"]
        lines.append(f"grip pose error: {g['position_error_mm']:.3f} mm, {g['angle_error_deg']:.3f} deg")
    if "payload" in data:
        p = data["payload"]
        lines.append(f"payload estimate: {p['mass']:.4f} +- {p['mass_std']:.4f} kg")
    if "truth" in data.get("load", {}):
        d = data["load"]
        com = ", ".join(f"{e:+.3f}" for e in d["com_error_mm"])
        moments = ", ".join(f"{e:+.1f}" for e in d["moment_error_pct"])
        lines.append(f"load identified against the truth: mass {d['mass_error_pct']:+.3f} %, COM ({com}) mm, "
                     f"principal moments ({moments}) %, condition number {d['condition']}")
    if data.get("polish", {}).get("contact"):
        p = data["polish"]
        lines.append(
            f"polishing: force RMS error {p['force_rms_error_n']:.3f} N (min {p['force_min_n']:.2f}, "
            f"peak {p['force_peak_n']:.2f} N), arc {p['arc_min_deg']:.1f}..{p['arc_max_deg']:.1f} deg"
        )
    if data.get("clearance"):
        cells = ", ".join(f"{task} {c['clearance_mm']:.1f} mm ({c['closest']})" for task, c in
                          data["clearance"].items())
        lines.append(f"clearance outside the planned contacts: {cells}")
    from irb1200_report.metrics import part_text

    for part in data.get("cycle", {}).get("parts", []):
        lines.append(f"{part_text(part)}, {part.get('place_error_mm', math.nan):.2f} mm from its slot"
                     + (f", polish force RMS error {part['polish']['force_rms_error_n']:.3f} N, peak "
                        f"{part['polish']['force_peak_n']:.2f} N" if part.get("polish") else "")
                     + (f": {part['reason']}" if part["reason"] else ""))
    if "parts_per_hour" in data.get("cycle", {}):
        c = data["cycle"]
        lines.append(f"cycle: {c['placed']} placed, {c['rejected']} set aside in {c['cycle_time_s']:.3f} s: "
                     f"{c['parts_per_hour']:.1f} parts per hour")
    if "torque" in data:
        t = data["torque"]
        lines.append(f"largest |tau|/tau_max {t['peak_ratio']:.3f} ({t['peak_segment']}); "
                     f"segments at a torque limit: {t['saturated_segments']}")
    m = data.get("mission", {})
    if "wall_time_s" in m:
        lines.append(
            f"mission {m['state']}: {m['sim_time_s']:.3f} s simulated in {m['wall_time_s']:.1f} s "
            f"(real-time factor {m.get('real_time_factor', 0):.2f})"
        )
    return "\n".join(lines)


def run(args) -> int:
    if args.bag is None:
        # the demo's layout: runs/<timestamp>/{bag,report,logs}
        run_dir = Path("runs") / time.strftime("%Y%m%d-%H%M%S")
        args.bag = str(run_dir / "bag")
        args.report = args.report or str(run_dir / "report")
        args.log_dir = args.log_dir or str(run_dir / "logs")
    try:
        cell.true_load(args)
    except LoadError as err:
        print(f"irb1200 mission: the payload given is refused: {err}", file=sys.stderr)
        return 2
    slots = len(params_mod.load().cell.trays.input)
    if args.parts is not None and not 1 <= args.parts <= slots:
        print(f"irb1200 mission: --parts {args.parts}: the input tray has {slots} slots", file=sys.stderr)
        return 2
    if args.parts is None and (args.speed_scale is not None or args.timing != TIMINGS[0]):
        print("irb1200 mission: --timing and --speed-scale time a cycle: give --parts N", file=sys.stderr)
        return 2
    goal = goal_text(args)
    try:
        parse_goal(goal)
    except GoalError as err:
        print(f"irb1200 mission: {err}", file=sys.stderr)
        return 2
    try:
        args.overrides = overrides.check(args.set, [node.name for node in cell.graph_nodes(args)], cell.RESERVED)
    except overrides.OverrideError as err:
        print(f"irb1200 mission: {err}", file=sys.stderr)
        return 2
    if not cell.output_directories(args, "irb1200 mission"):
        return 2
    bag = Path(args.bag)
    stop = threading.Event()  # set by the final status, a dying node, or a signal
    progress = Progress(stop, task=json.loads(goal)["task"])
    interrupted = threading.Event()

    def on_signal(*_):
        interrupted.set()
        stop.set()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, on_signal)
    mode = "one process" if args.inprocess else "separate processes"
    print(f"irb1200 mission: {args.controller} control, {mode}, recording to {bag}", flush=True)
    if args.foxglove is not None:
        print(cell.foxglove_hint(args.foxglove), flush=True)
    cell.run(args, bag, progress, stop, goal)
    result = progress.result
    if args.report and (bag / "metadata.yaml").is_file():
        from irb1200_report.report import write_report

        truth = cell.true_load(args)
        if args.part_masses and args.part_masses[0]:  # the load identified is the first part's
            truth = params_mod.load().payload.load(args.part_masses[0])
        data = write_report(bag, Path(args.report), result, truth, options=options_record(args),
                            with_plots=args.plots)
        print(summary_table(data))
        print(f"bag: {bag}\nreport: {Path(args.report) / ('report.md' if args.plots else 'metrics.json')}")
    if interrupted.is_set():
        print("irb1200 mission: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"irb1200 mission: {result.state}" + (f" ({result.reason})" if result.reason else ""))
    return 0 if result.state == "succeeded" else 1


def add_commands(commands) -> None:
    parser = commands.add_parser(
        "mission", help="pick -> identify_load -> laser -> polish -> home on the whole graph, recorded in a bag"
    )
    parser.add_argument("--bag", help="bag directory to write (must not exist; default runs/<timestamp>/bag)")
    parser.add_argument("--report", help="directory for the report (metrics.json, plots)")
    parser.add_argument(
        "--payload-model", help="what the controller's model carries: estimate (default), none, or a mass in kg"
    )
    cell.add_graph_options(parser, real_time_factor=0.0)
    parser.add_argument("--timing", choices=TIMINGS, default=TIMINGS[0],
                        help="with --parts: the free-space segments time-optimal (default) or at the config's "
                             "fixed durations")
    parser.add_argument("--speed-scale", type=float, metavar="S",
                        help="with --parts: the speed override of the time-optimal segments, 0 < S <= 1 (default: "
                             "tasks.time_optimal.speed_scale)")
    parser.add_argument("--no-plots", dest="plots", action="store_false",
                        help="write only metrics.json to the report directory (no plots, no page)")
    parser.set_defaults(func=run)

"""The production cycle's speed and quality, hand-timed against time-optimal, from real missions.

Runs `irb1200 mission --inprocess --no-plots --parts N` once with the config's fixed durations
(`--timing fixed`, today's hand-timed segments) and once per speed scale with the free-space
segments time-optimal, and reads each run's metrics.json. Per run: the whole cycle's sim time,
the first part's time (it has its load identified) and the later parts' mean (a mass check
instead), parts per hour, the free-space segments' time per later part against the process
segments' (laser strokes, polish sweep, the mass check's excitation: their speeds are the
process's own), and the quality figures: grip and place error, tracking, polishing force per
part, the identified mass, the smallest clearance, the largest |tau|/tau_max and the segments
at a torque limit. Prints a table, then one JSON line.

    .venv/bin/python bench/cycle_bench.py [--parts 5] [--speed-scales 1.0,0.5]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

# the segments that keep their process speed whatever the timing (tasks.py plans them with the
# goal's duration or their own config): everything else in a cycle is free-space motion
PROCESS = ("identify_load/mass", "identify_load/excitation", "estimate_payload/excitation", "laser/stroke",
           "laser/return", "polish/sweep")


def run_cycle(parts: int, timing: str, speed_scale: float | None, out: Path, domain: int) -> dict:
    cmd = [str(Path(sys.executable).parent / "irb1200"), "mission", "--inprocess", "--no-plots", "--parts",
           str(parts), "--timing", timing, "--bag", str(out / "bag"), "--report", str(out / "report")]
    if speed_scale is not None:
        cmd += ["--speed-scale", str(speed_scale)]
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    start = time.monotonic()
    done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=1800)
    wall = time.monotonic() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} exited {done.returncode}:\n{done.stdout[-3000:]}{done.stderr[-2000:]}")
    m = json.loads((out / "report" / "metrics.json").read_text())
    c = m["cycle"]
    later = c["parts"][1:]
    # the later parts' segments: from the first part's end (the cycle starts at 0), home left out
    first_end = c["parts"][0]["cycle_time_s"]
    segs = [s for s in m["segments"] if s["start_s"] >= first_end - 1e-9 and s["label"] != "home"]
    process = sum(s["duration_s"] for s in segs if s["label"] in PROCESS)
    free = sum(s["duration_s"] for s in segs if s["label"] not in PROCESS)
    n_later = max(len(later), 1)
    polish = [p.get("polish", {}) for p in c["parts"]]
    return {
        "timing": timing,
        "speed_scale": speed_scale,
        "cycle_s": c["cycle_time_s"],
        "first_part_s": c["parts"][0]["cycle_time_s"],
        "later_part_s": round(sum(p["cycle_time_s"] for p in later) / n_later, 3) if later else None,
        "parts_per_hour": c["parts_per_hour"],
        "free_per_later_part_s": round(free / n_later, 3) if later else None,
        "process_per_later_part_s": round(process / n_later, 3) if later else None,
        "grip_error_mm": m.get("grip", {}).get("position_error_mm"),
        "place_error_max_mm": c.get("place_error_max_mm"),
        "tracking_max_deg": c.get("tracking_max_deg"),
        "force_rms_max_n": max((f.get("force_rms_error_n", 0.0) for f in polish), default=None),
        "force_peak_max_n": max((f.get("force_peak_n", 0.0) for f in polish), default=None),
        "mass_kg": m.get("payload", {}).get("mass"),
        "clearance_min_mm": min(v["clearance_mm"] for v in m["clearance"].values()),
        "peak_torque_ratio": m["torque"]["peak_ratio"],
        "saturated_segments": m["torque"]["saturated_segments"],
        "placed": c["placed"],
        "wall_s": round(wall, 1),
    }


COLUMNS = ("timing", "speed_scale", "cycle_s", "first_part_s", "later_part_s", "parts_per_hour",
           "free_per_later_part_s", "process_per_later_part_s", "grip_error_mm", "place_error_max_mm",
           "tracking_max_deg", "force_rms_max_n", "force_peak_max_n", "clearance_min_mm", "peak_torque_ratio",
           "saturated_segments", "placed", "wall_s")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--parts", type=int, default=5)
    parser.add_argument("--speed-scales", default="1.0", help="comma-separated speed overrides of the optimal runs")
    parser.add_argument("--domain", type=int, default=int(os.environ.get("ROS_DOMAIN_ID", "77")))
    args = parser.parse_args()
    runs = [("fixed", None)] + [("optimal", float(s)) for s in args.speed_scales.split(",")]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for k, (timing, scale) in enumerate(runs):
            rows.append(run_cycle(args.parts, timing, scale, Path(tmp) / f"run{k}", args.domain))
            print(f"  {timing} {scale}: {rows[-1]['cycle_s']} s of sim in {rows[-1]['wall_s']} s", flush=True)
    print(" ".join(f"{c:>12s}" for c in COLUMNS))
    for row in rows:
        print(" ".join(f"{'' if row[c] is None else row[c]!s:>12s}" for c in COLUMNS))
    fixed, fastest = rows[0], rows[1]
    gain = {"parts_per_hour": round(fastest["parts_per_hour"] / fixed["parts_per_hour"], 3)}
    if fixed["later_part_s"]:
        gain["later_part"] = round(fixed["later_part_s"] / fastest["later_part_s"], 3)
        gain["free_space"] = round(fixed["free_per_later_part_s"] / fastest["free_per_later_part_s"], 3)
    print("time-optimal against fixed: " + ", ".join(f"{k} {v}x" for k, v in gain.items()))
    print(json.dumps({"parts": args.parts, "runs": rows, "gain": gain}))
    return 0


if __name__ == "__main__":
    sys.exit(main())

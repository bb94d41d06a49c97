"""What a sweep costs and how many runs it makes a minute: the mission alone, then sweeps of
the same mission on a local cluster of 1 and of 2 workers. Prints a table, then one JSON line.

    .venv/bin/python bench/sweep_bench.py [--runs 6] [--alone 2]

The mission is the default one in one process with its plots off (`irb1200 mission
--inprocess --no-plots`), timed from its process's start to its exit. A sweep's runs are that
mission with the belt's friction drawn within 1 % of its configured value (so that they are
distinct runs); a sweep is timed from `irb1200 sweep`'s start to its exit (its cluster's start
and close included), and each run's wall time is its task's, from the domain's lease to its
result. The cost a sweep adds to a run: its run's wall time against the mission alone.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml
from irb1200_bringup.sweep import DomainLease
from irb1200_description import params as params_mod

IRB1200 = str(Path(sys.executable).parent / "irb1200")


def mission_alone(scratch: Path, k: int) -> float:
    with DomainLease() as lease:  # a domain no sweep's run on this host holds
        env = dict(os.environ, ROS_DOMAIN_ID=str(lease.domain), ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        out = scratch / f"alone{k}"
        start = time.monotonic()
        subprocess.run([IRB1200, "mission", "--inprocess", "--no-plots", "--bag", str(out / "bag"),
                        "--report", str(out / "report")], env=env, check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        return time.monotonic() - start


def sweep(scratch: Path, workers: int, runs: int) -> dict:
    mu = params_mod.load().cell.pulley.friction
    spec = scratch / f"spec{workers}.yaml"
    spec.write_text(yaml.safe_dump({"base": {"controller": "torque"},
                                    "random": {"runs": runs, "seed": workers,
                                               "axes": {"belt_friction": {"uniform": [0.99 * mu, 1.01 * mu]}}}}))
    out = scratch / f"sweep{workers}"
    start = time.monotonic()
    subprocess.run([IRB1200, "sweep", str(spec), "--out", str(out), "--workers", str(workers)], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    total = time.monotonic() - start
    with open(out / "results.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == runs and all(r["state"] == "succeeded" for r in rows), rows
    walls = [float(r["wall_time_s"]) for r in rows]
    return {"workers": workers, "runs": runs, "total_s": round(total, 1),
            "runs_per_min": round(60.0 * runs / total, 2), "run_wall_median_s": round(statistics.median(walls), 1),
            "mission_rtf_median": round(statistics.median(float(r["real_time_factor"]) for r in rows), 3)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=6, help="runs per sweep")
    parser.add_argument("--alone", type=int, default=2, help="missions run alone")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        scratch = Path(tmp)
        alone = [mission_alone(scratch, k) for k in range(args.alone)]
        sweeps = [sweep(scratch, workers, args.runs) for workers in (1, 2)]
    alone_s = statistics.median(alone)
    print(f"{'':28s} {'runs':>5s} {'total s':>8s} {'runs/min':>9s} {'run wall s':>11s} {'vs alone':>9s}")
    print(f"{'mission alone':28s} {args.alone:5d} {sum(alone):8.1f} {60.0 * args.alone / sum(alone):9.2f} "
          f"{alone_s:11.1f} {'1.00x':>9s}")
    for s in sweeps:
        print(f"{'sweep, ' + str(s['workers']) + ' local worker(s)':28s} {s['runs']:5d} {s['total_s']:8.1f} "
              f"{s['runs_per_min']:9.2f} {s['run_wall_median_s']:11.1f} {s['run_wall_median_s'] / alone_s:8.2f}x")
    print(json.dumps({"mission_alone_s": round(alone_s, 1), "sweeps": sweeps}))


if __name__ == "__main__":
    main()

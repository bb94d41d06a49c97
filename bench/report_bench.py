"""Report benchmark: `irb1200 report` of one bag by an older source tree and by this one.

For each tree, in processes of their own (PYTHONPATH: the tree's packages first): the whole
report (`irb1200 report BAG --out DIR`, wall time of the command) and metrics.json alone
(`write_report(..., with_plots=False)`, the call's time in its process), --runs of each, the
two trees' runs taking turns (so that a change in the machine's load falls on both), each run
and the median; then whether the two trees' metrics.json are identical, value by value (else
each difference and the largest). With --figures, also the CPU time of saving each figure, one
after the other in one process of each tree (the least of --runs such processes): what the
pool of the whole report shares out.

Prints a table and one JSON line. Usage:
  .venv/bin/python bench/report_bench.py --old-src OLD_TREE/ros2_ws/src --bag BAG [--runs 3] [--figures]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from source_tree import tree_environment  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
NEW_SRC = ROOT / "ros2_ws" / "src"
ENV = {**os.environ, "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", str(150 + os.getpid() % 50)),
       "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
CLI = "import sys; from irb1200_bringup.cli import main; sys.exit(main())"
METRICS_ONLY = (
    "import sys, time\n"
    "from pathlib import Path\n"
    "from irb1200_report.report import write_report\n"
    "start = time.perf_counter()\n"
    "write_report(Path(sys.argv[1]), Path(sys.argv[2]), with_plots=False)\n"
    "print(time.perf_counter() - start)\n"
)
FIGURE_TIMES = (
    "import json, sys, time\n"
    "from pathlib import Path\n"
    "from irb1200_report import figures\n"
    "from irb1200_report.context import PlotContext\n"
    "from irb1200_report.metrics import metrics\n"
    "from irb1200_report.run import load_run\n"
    "run = load_run(Path(sys.argv[1]))\n"
    "ctx = PlotContext(run, metrics(run))\n"
    "ctx.frames\n"
    "times = {}\n"
    "for plot in [plot for make in figures.FIGURES for plot in make(ctx)]:\n"
    "    start = time.process_time()\n"
    "    figures.save(plot, Path(sys.argv[2]))\n"
    "    times[plot.name] = time.process_time() - start\n"
    "print(json.dumps(times))\n"
)


def tree_env(src: Path) -> dict:
    """The environment that runs a source tree's packages and its own parameter file."""
    return tree_environment(src, ENV)


def run(command: list[str], env: dict) -> tuple[float, str]:
    start = time.perf_counter()
    proc = subprocess.run(command, env=env, capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - start
    if proc.returncode != 0:
        raise RuntimeError(f"{command[2:]} failed:\n{proc.stderr[-2000:]}")
    return elapsed, proc.stdout


def full_report(src: Path, bag: Path, out: Path) -> float:
    return run([sys.executable, "-c", CLI, "report", str(bag), "--out", str(out)], tree_env(src))[0]


def metrics_only(src: Path, bag: Path, out: Path) -> float:
    return float(run([sys.executable, "-c", METRICS_ONLY, str(bag), str(out)], tree_env(src))[1].split()[-1])


def figure_times(src: Path, bag: Path, out: Path) -> dict[str, float]:
    out.mkdir(parents=True, exist_ok=True)
    return json.loads(run([sys.executable, "-c", FIGURE_TIMES, str(bag), str(out)], tree_env(src))[1].splitlines()[-1])


def differences(old, new, path: str = "") -> list[tuple[str, object, object]]:
    """(where, old, new) of every value that differs between two JSON documents."""
    if isinstance(old, dict) and isinstance(new, dict):
        out = [(f"{path}/{k}", old.get(k), new.get(k)) for k in old.keys() ^ new.keys()]
        for key in old.keys() & new.keys():
            out += differences(old[key], new[key], f"{path}/{key}")
        return out
    if isinstance(old, list) and isinstance(new, list) and len(old) == len(new):
        return [d for k, (a, b) in enumerate(zip(old, new, strict=True)) for d in differences(a, b, f"{path}[{k}]")]
    return [] if old == new and type(old) is type(new) else [(path, old, new)]


def gap(old, new) -> float | None:
    numbers = (int, float)
    if isinstance(old, numbers) and isinstance(new, numbers) and not isinstance(old, bool):
        return abs(float(new) - float(old))
    return None


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--old-src", type=Path, required=True, help="the older tree's ros2_ws/src")
    parser.add_argument("--bag", type=Path, required=True, help="a mission bag")
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--figures", action="store_true", help="also each figure's CPU time, in one process")
    args = parser.parse_args()
    trees = {"old": args.old_src.resolve(), "new": NEW_SRC}
    runs: dict[str, dict[str, list[float]]] = {name: {"full_s": [], "metrics_only_s": []} for name in trees}
    with tempfile.TemporaryDirectory(prefix="report_bench_") as tmp:
        tmp = Path(tmp)
        for k in range(args.runs):
            for name, src in trees.items():
                runs[name]["full_s"].append(full_report(src, args.bag, tmp / f"{name}_full_{k}"))
                runs[name]["metrics_only_s"].append(metrics_only(src, args.bag, tmp / f"{name}_metrics_{k}"))
        found = {name: json.loads((tmp / f"{name}_full_0" / "metrics.json").read_text()) for name in trees}
        per_figure: dict[str, dict[str, float]] = {name: {} for name in trees}
        for k in range(args.runs if args.figures else 0):
            for name, src in trees.items():
                for figure, cpu in figure_times(src, args.bag, tmp / f"{name}_figures_{k}").items():
                    per_figure[name][figure] = min(cpu, per_figure[name].get(figure, cpu))
    times = {name: {key: statistics.median(values) for key, values in by_key.items()} for name, by_key in runs.items()}
    diffs = differences(found["old"], found["new"])
    gaps = [g for _, a, b in diffs if (g := gap(a, b)) is not None]
    print(f"irb1200 report of {args.bag} on {os.cpu_count()} cores, median of {args.runs}")
    print(f"{'':>22} {'old':>8} {'new':>8} {'speed-up':>9}   each run: old | new")
    for key, label in (("full_s", "full report (s)"), ("metrics_only_s", "metrics.json only (s)")):
        old, new = times["old"][key], times["new"][key]
        each = " ".join(f"{v:.2f}" for v in runs["old"][key]) + " | " + " ".join(f"{v:.2f}" for v in runs["new"][key])
        print(f"{label:>22} {old:>8.2f} {new:>8.2f} {old / new:>8.1f}x   {each}")
    if args.figures:
        print(f"{'CPU per figure (s)':>32} {'old':>6} {'new':>6}")
        for figure in sorted(per_figure["old"].keys() | per_figure["new"].keys()):
            print(f"{figure:>32} {per_figure['old'].get(figure, 0.0):>6.3f} {per_figure['new'].get(figure, 0.0):>6.3f}")
        print(f"{'all':>32} {sum(per_figure['old'].values()):>6.3f} {sum(per_figure['new'].values()):>6.3f}")
    print("metrics.json: " + ("identical" if not diffs else f"{len(diffs)} values differ"))
    for where, a, b in diffs:
        print(f"  {where}: old {a!r}, new {b!r}")
    print(json.dumps({
        "bag": str(args.bag),
        "runs": args.runs,
        "old": {k: round(v, 3) for k, v in times["old"].items()},
        "new": {k: round(v, 3) for k, v in times["new"].items()},
        "each_run": {name: {k: [round(v, 3) for v in values] for k, values in by_key.items()}
                     for name, by_key in runs.items()},
        "figures_cpu_s": {name: {k: round(v, 3) for k, v in cpu.items()} for name, cpu in per_figure.items()},
        "metrics_identical": not diffs,
        "differences": [{"where": w, "old": a, "new": b} for w, a, b in diffs],
        "largest_difference": max(gaps, default=None),
    }))


if __name__ == "__main__":
    main()

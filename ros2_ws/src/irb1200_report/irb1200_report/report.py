"""Mission report from a recorded bag: metrics.json, the figures of `figures` and the page.

`irb1200 report BAG --out DIR` regenerates it from any mission bag; `irb1200 mission
--report DIR` calls the same code.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from irb1200_bag import BagError
from irb1200_description.load import Load


def write_report(bag: Path, out_dir: Path, result=None, truth: Load | None = None, options: dict | None = None,
                 with_plots: bool = True) -> dict:
    """metrics.json, and with `with_plots` the figures and the page; `truth` (the plant's load, which
    the bag does not hold) is set beside the identified load when given, the run's `options`
    under mission.options."""
    # the run's ROS messages and the metrics' models only when a report is written: every
    # `irb1200` command loads this module for its sub-command
    from .run import load_run

    out_dir.mkdir(parents=True, exist_ok=True)
    if not with_plots:
        return _write_metrics(load_run(bag), out_dir, result, truth, options)
    # matplotlib only when there is something to draw (a mission's start and a study's runs,
    # metrics.json alone, do without its import), and then in the pool's workers: they import
    # it while the bag is read, and draw the figures of the run alone while the metrics are
    # computed here
    from .drawing import Drawing

    with Drawing(out_dir, true_mass=None if truth is None else truth.mass) as drawing:
        run_data = load_run(bag)
        drawing.start(run_data)
        data = _write_metrics(run_data, out_dir, result, truth, options)
        figure_files = drawing.finish(data)
    from . import page

    page.write_page(run_data, data, figure_files, out_dir, source=bag)
    return data


def _write_metrics(run_data, out_dir: Path, result, truth: Load | None, options: dict | None) -> dict:
    from .metrics import load_comparison, metrics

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
    if options is not None:
        data.setdefault("mission", {})["options"] = options
    (out_dir / "metrics.json").write_text(json.dumps(data, indent=2) + "\n", encoding="utf-8")
    return data


def run(args) -> int:
    try:
        write_report(Path(args.bag), Path(args.out))
    except BagError as err:
        print(f"irb1200 report: {err}", file=sys.stderr)
        return 2
    print(f"report written to {args.out}")
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("report", help="metrics (and plots) from a mission bag")
    parser.add_argument("bag", help="bag directory")
    parser.add_argument("--out", required=True, help="output directory")
    parser.set_defaults(func=run)

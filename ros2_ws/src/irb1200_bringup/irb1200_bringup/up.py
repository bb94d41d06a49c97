"""`irb1200 up`: the whole graph, kept running for goals until SIGINT or SIGTERM.

The mission's nodes (and the 3-D view's), the bag recorder with --bag, the Foxglove server
with --foxglove; then it waits: goals come on /task_goal (`irb1200 goal`, `ros2 topic pub`,
Foxglove's Publish panel), their statuses are printed as they come. SIGINT or SIGTERM stops
every node, the recorder last (the bag finalized). Between goals the plant pauses: sim time
stands still and nothing is spent.
"""

from __future__ import annotations

import signal
import sys
import threading
from pathlib import Path

from irb1200_description.load import LoadError

from . import cell, overrides
from .client import Progress


def run(args) -> int:
    try:
        cell.true_load(args)
        args.overrides = overrides.check(args.set, [node.name for node in cell.graph_nodes(args)],
                                         cell.RESERVED)
    except (LoadError, overrides.OverrideError) as err:
        print(f"irb1200 up: {err}", file=sys.stderr)
        return 2
    if not cell.output_directories(args, "irb1200 up"):
        return 2
    bag = Path(args.bag) if args.bag else None
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    mode = "one process" if args.inprocess else "separate processes"
    recording = f", recording to {bag}" if bag else ""
    print(f"irb1200 up: the cell in {mode}{recording}; goals on /task_goal (irb1200 goal mission), "
          "Ctrl-C stops it", flush=True)
    if args.foxglove is not None:
        print(cell.foxglove_hint(args.foxglove), flush=True)
    progress = Progress(stop, task=None)  # statuses printed, none ends it
    cell.run(args, bag, progress, stop, None)
    print("irb1200 up: stopped" + (f"; bag: {bag}" if bag else ""), flush=True)
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("up", help="start the whole graph and keep it running for goals (until Ctrl-C)")
    parser.add_argument("--bag", help="record everything to this bag directory (must not exist)")
    cell.add_graph_options(parser, real_time_factor=1.0)
    parser.set_defaults(func=run)

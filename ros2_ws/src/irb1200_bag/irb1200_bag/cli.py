"""`irb1200 bag info|recover`: a bag's summary as `ros2 bag info` prints it, and its repair
after a hard kill, for machines without the ros2 CLI."""

from __future__ import annotations

import datetime
import math
import sys

from . import BagError
from .metadata import METADATA_FILE, STORAGE_ID, BagInfo


def _size(n: int) -> str:
    if n < 1024:
        return f"{n} B"
    exponent = min(int(math.log(n, 1024)), 3)
    return f"{n / 1024**exponent:.1f} {('KiB', 'MiB', 'GiB')[exponent - 1]}"


def _stamp(ns: int) -> str:
    moment = datetime.datetime.fromtimestamp(ns / 1e9, datetime.UTC)
    return f"{moment:%b %d %Y %H:%M:%S}.{ns % 1_000_000_000:09d} ({ns // 1_000_000_000}.{ns % 1_000_000_000:09d})"


def format_info(info: BagInfo) -> str:
    """What `ros2 bag info` prints: files, size, duration, start/end, counts and types per topic."""
    size = sum((info.path / f.path).stat().st_size for f in info.files if (info.path / f.path).exists())
    lines = [
        f"Files:             {', '.join(f.path for f in info.files)}",
        f"Bag size:          {_size(size)}",
        f"Storage id:        {STORAGE_ID}",
        f"ROS Distro:        {info.ros_distro}",
        f"Duration:          {info.duration_ns / 1e9:.9f}s",
    ]
    if info.message_count:
        lines += [f"Start:             {_stamp(info.start_ns)}", f"End:               {_stamp(info.end_ns)}"]
    lines.append(f"Messages:          {info.message_count}")
    width = max((len(t.name) for t in info.topics), default=0)
    type_width = max((len(t.type) for t in info.topics), default=0)
    for i, t in enumerate(sorted(info.topics, key=lambda t: t.name)):
        label = "Topic information: " if i == 0 else " " * 19
        lines.append(f"{label}Topic: {t.name:<{width}} | Type: {t.type:<{type_width}} | Count: {t.message_count} | "
                     "Serialization Format: cdr")
    if not info.topics:
        lines.append("Topic information:")
    return "\n".join(lines)


def run_info(args) -> int:
    from .reader import Bag  # the MCAP reader only for this sub-command: `irb1200` loads this module for every one

    try:
        print(format_info(Bag(args.bag).info))
    except BagError as err:
        print(f"irb1200 bag info: error: {err}", file=sys.stderr)
        return 1
    return 0


def run_recover(args) -> int:
    from .recovery import recover  # as run_info's reader

    try:
        info = recover(args.bag)
    except BagError as err:
        print(f"irb1200 bag recover: error: {err}", file=sys.stderr)
        return 1
    print(f"{info.path / METADATA_FILE}: rebuilt, {info.message_count} messages on {len(info.topics)} topics")
    return 0


def add_commands(commands) -> None:
    parser = commands.add_parser("bag", help="inspect and repair MCAP bags (rosbag2 layout)")
    actions = parser.add_subparsers(dest="bag_command", required=True, metavar="ACTION")
    info = actions.add_parser("info", help="duration, message counts and types per topic")
    info.add_argument("bag", help="bag directory")
    info.set_defaults(func=run_info)
    fix = actions.add_parser("recover", help="rebuild metadata.yaml and the MCAP summary after a crash")
    fix.add_argument("bag", help="bag directory")
    fix.set_defaults(func=run_recover)

"""`irb1200`: the project's command line (for machines without the ros2 CLI).

Each sub-command lives with its core; this module only collects them.
"""

from __future__ import annotations

import argparse
import sys


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="irb1200", description="IRB 1200 work cell on ROS 2")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    from irb1200_bag import cli as bag
    from irb1200_report import report
    from irb1200_tasks import poses

    from . import goal, interfaces, launch_files, mission, sweep, up

    for module in (mission, up, sweep, goal, report, bag, poses, interfaces, launch_files):
        module.add_commands(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())

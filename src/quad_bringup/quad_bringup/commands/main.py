"""The ``quad`` command: one entry point, one subcommand per job.

Exit codes (every subcommand): 0 ok, 2 bad input, 3 no solution or mission failed, 1 anything
else. Commands that measure something take ``--json`` and print one JSON document.
"""
from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence

from quad_bringup.arguments import EXIT_BAD_INPUT, EXIT_OK, UsageError
from quad_bringup.commands import (
    bag,
    bench,
    compare,
    fly,
    launch,
    plan,
    report,
    scenario,
    world,
)

# A value such as "-420,590,5" or "-3.5": argparse alone takes it for an option.
_NEGATIVE_VALUE = re.compile(r'^-\d[\d.,eE+-]*$')


def join_negative_values(argv: Sequence[str]) -> list[str]:
    """Turn ``--start -420,590,5`` into ``--start=-420,590,5`` so argparse accepts it."""
    out: list[str] = []
    for token in argv:
        if (out and _NEGATIVE_VALUE.match(token) and out[-1].startswith('--')
                and '=' not in out[-1]):
            out[-1] = f'{out[-1]}={token}'
        else:
            out.append(token)
    return out


def _split_ros_args(argv: list[str]) -> tuple[list[str], list[str]]:
    if '--ros-args' in argv:
        i = argv.index('--ros-args')
        return argv[:i], argv[i:]
    return argv, []


# -- parser ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The full ``quad`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='quad', description='Autonomous quadcopter flight stack (ROS 2 Jazzy).',
        epilog='Exit codes: 0 ok, 2 bad input, 3 no solution or mission failed, 1 other errors.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)

    for command in (launch, bag, plan, bench, scenario, fly, report, compare, world):
        command.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``quad``."""
    argv = list(sys.argv[1:] if argv is None else argv)
    own, ros_args = _split_ros_args(join_negative_values(argv))
    parser = build_parser()
    args = parser.parse_args(own)
    try:
        if hasattr(args, 'ros_handler'):
            return args.ros_handler(args, ros_args)
        if ros_args:
            raise UsageError(f'quad {args.command} takes no --ros-args')
        return args.handler(args)
    except UsageError as exc:
        print(f'quad: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        return EXIT_OK


"""``quad launch GRAPH``: start the nodes of a graph file, optionally recorded and composed."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from quad_bag.writer import check_new_bag_dir
from quad_bringup.arguments import EXIT_OK, UsageError
from quad_bringup.graph import GraphError, load_graph
from quad_bringup.launcher import Launcher
from quad_common.paths import ConfigNotFoundError, resolve_config_file


def register(sub: Any) -> None:
    """Add ``quad launch`` to the ``quad`` parser."""
    launch = sub.add_parser('launch', help='start the nodes of a graph file',
                            description='Start every node of a graph file in its own process '
                                        '(or all in one with --composed) and stop them all on '
                                        'Ctrl-C or SIGTERM.')
    launch.add_argument('graph', help='graph file, or the name of one in config/graphs/')
    launch.add_argument('--record', metavar='DIR', help='record every topic to this bag')
    launch.add_argument('--composed', action='store_true',
                        help='run every node in one process with one executor')
    launch.add_argument('--duration', type=float, metavar='S',
                        help='stop the graph after S seconds (wall time)')
    launch.add_argument('--stop-timeout', type=float, default=10.0, metavar='S',
                        help='grace after SIGINT (and again after SIGTERM) before escalating '
                             '(default 10)')
    launch.set_defaults(handler=cmd_launch)


def cmd_launch(args: argparse.Namespace) -> int:
    """Load the graph, launch it, wait for the end."""
    try:
        path = resolve_config_file(args.graph, 'graphs')
        graph = load_graph(path)
    except (GraphError, ConfigNotFoundError) as exc:
        raise UsageError(str(exc)) from exc
    if args.duration is not None and args.duration <= 0:
        raise UsageError(f'--duration must be > 0, got {args.duration}')
    if args.record:
        check_bag_dir(args.record)
    result = Launcher(graph, record_dir=args.record, composed=args.composed,
                      duration_s=args.duration, stop_timeout_s=args.stop_timeout).run()
    if result.exit_code != EXIT_OK:
        print(f'quad launch: {result.reason}', file=sys.stderr)
    return result.exit_code


def check_bag_dir(path: str) -> None:
    """UsageError when ``path`` cannot be a new bag directory."""
    try:
        check_new_bag_dir(path)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from exc



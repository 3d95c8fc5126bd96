"""The ``quad`` command: one entry point, one subcommand per job.

Exit codes (every subcommand): 0 ok, 2 bad input, 3 no solution or mission failed, 1 anything
else. Commands that measure something take ``--json`` and print one JSON document.
"""
from __future__ import annotations

import argparse
import json
import re
import sys
from collections.abc import Sequence
from typing import Any

from quad_bringup.errors import EXIT_BAD_INPUT, EXIT_OK, UsageError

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


# -- launch ---------------------------------------------------------------------------------
def _cmd_launch(args: argparse.Namespace) -> int:
    from quad_bringup.graph import GraphError, load_graph
    from quad_bringup.launcher import Launcher
    from quad_common.paths import ConfigNotFoundError, resolve_config_file

    try:
        path = resolve_config_file(args.graph, 'graphs')
        graph = load_graph(path)
    except (GraphError, ConfigNotFoundError) as exc:
        raise UsageError(str(exc)) from exc
    if args.duration is not None and args.duration <= 0:
        raise UsageError(f'--duration must be > 0, got {args.duration}')
    if args.record:
        _check_new_bag_dir(args.record)
    result = Launcher(graph, record_dir=args.record, composed=args.composed,
                      duration_s=args.duration, stop_timeout_s=args.stop_timeout).run()
    if result.exit_code != EXIT_OK:
        print(f'quad launch: {result.reason}', file=sys.stderr)
    return result.exit_code


def _check_new_bag_dir(path: str) -> None:
    from quad_bringup.bag.writer import check_new_bag_dir

    try:
        check_new_bag_dir(path)
    except FileExistsError as exc:
        raise UsageError(str(exc)) from exc


# -- bag ------------------------------------------------------------------------------------
def _format_size(size: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.1f} {unit}' if unit != 'B' else f'{size} B'
        size /= 1024  # type: ignore[assignment]
    return f'{size} B'


def _cmd_bag_info(args: argparse.Namespace) -> int:
    from quad_bringup.bag.reader import BagError, bag_info

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise UsageError(str(exc)) from exc
    if args.json:
        print(json.dumps(info.to_dict(), indent=2))
        return EXIT_OK
    lines = [
        f'Files:             {info.mcap_file.name}',
        f'Bag size:          {_format_size(info.size_bytes)}',
        'Storage id:        mcap',
        f'Duration:          {info.duration_s:.3f} s',
        f'Start:             {info.start_ns / 1e9:.9f} s',
        f'End:               {info.end_ns / 1e9:.9f} s',
        f'Messages:          {info.message_count}',
        'Status:            ' + (f'TRUNCATED: {info.truncation_detail}' if info.truncated
                                 else 'complete'),
        'Topic information:',
    ]
    width = max((len(t.name) for t in info.topics), default=0)
    for topic in info.topics:
        lines.append(f'  {topic.name:<{width}} | {topic.type} | {topic.message_count} msgs | cdr')
    print('\n'.join(lines))
    if info.truncated:
        print(f'quad bag info: warning: {info.mcap_file} is truncated (the recorder did not '
              'finish it); the figures above cover what could be read', file=sys.stderr)
    return EXIT_OK


def _node_cli(node_class: Any, overrides: dict[str, Any], ros_args: list[str], prog: str,
              drain_s: float = 0.0) -> int:
    from rclpy.parameter import Parameter

    from quad_common.ros.node_main import run_node

    params = [Parameter(name, value=value) for name, value in overrides.items()]
    return run_node(lambda: node_class(parameter_overrides=params),
                    node_class.__doc__ or prog, [prog, *ros_args], prog=prog, drain_s=drain_s)


def _cmd_bag_record(args: argparse.Namespace, ros_args: list[str]) -> int:
    from quad_bringup.recorder_node import DRAIN_S, RecorderNode, default_bag_name

    if not args.all and not args.topics:
        raise UsageError('give topics to record, or -a for all of them')
    output = args.output or default_bag_name()
    _check_new_bag_dir(output)
    overrides: dict[str, Any] = {'output': output, 'all_topics': bool(args.all),
                                 'compression': args.compression}
    if args.topics:
        overrides['topics'] = list(args.topics)
    if args.use_sim_time:
        overrides['use_sim_time'] = True
    return _node_cli(RecorderNode, overrides, ros_args, 'quad bag record', drain_s=DRAIN_S)


def _cmd_bag_play(args: argparse.Namespace, ros_args: list[str]) -> int:
    from quad_bringup.bag.reader import BagError, find_mcap_file
    from quad_bringup.player_node import PlayerNode

    try:
        find_mcap_file(args.bag)
    except BagError as exc:
        raise UsageError(str(exc)) from exc
    rate = float('inf') if args.rate in ('max', 'inf') else _positive_float(args.rate)
    overrides: dict[str, Any] = {'bag': args.bag, 'rate': 0.0 if rate == float('inf') else rate,
                                 'clock': bool(args.clock),
                                 'wait_for_subscribers': args.wait_for_subscribers}
    if args.topics:
        overrides['topics'] = list(args.topics)
    return _node_cli(PlayerNode, overrides, ros_args, 'quad bag play')


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise UsageError(f'--rate must be a number or "max", got {text!r}') from None
    if not value > 0 or value == float('inf'):
        raise UsageError(f'--rate must be > 0 (or "max"), got {text!r}')
    return value


# -- parser ---------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The full ``quad`` argument parser."""
    parser = argparse.ArgumentParser(
        prog='quad', description='Autonomous quadcopter flight stack (ROS 2 Jazzy).',
        epilog='Exit codes: 0 ok, 2 bad input, 3 no solution or mission failed, 1 other errors.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)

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
    launch.set_defaults(handler=_cmd_launch)

    bag = sub.add_parser('bag', help='record, inspect and play rosbag2-compatible MCAP bags',
                         description='rosbag2-compatible MCAP bags (metadata.yaml v9 + .mcap).')
    bag_sub = bag.add_subparsers(dest='bag_command', metavar='VERB', required=True)

    record = bag_sub.add_parser('record', help='record topics to a bag',
                                description='Record topics until Ctrl-C or SIGTERM. Data is '
                                            'flushed to disk every 0.5 s.')
    record.add_argument('topics', nargs='*', help='topics to record')
    record.add_argument('-a', '--all', action='store_true', help='record every topic')
    record.add_argument('-o', '--output', metavar='DIR',
                        help='bag directory to create (default rosbag2_<date>-<time>)')
    record.add_argument('--compression', choices=['none', 'zstd', 'lz4'], default='none',
                        help='MCAP chunk compression (default none, as rosbag2)')
    record.add_argument('--use-sim-time', action='store_true',
                        help='stamp messages with /clock time instead of the system clock')
    record.set_defaults(ros_handler=_cmd_bag_record)

    info = bag_sub.add_parser('info', help='summarize a bag',
                              description='Topics, types, message counts, start, end and '
                                          'duration; says when a bag is truncated.')
    info.add_argument('bag', help='bag directory or .mcap file')
    info.add_argument('--json', action='store_true', help='print one JSON document')
    info.set_defaults(handler=_cmd_bag_info)

    play = bag_sub.add_parser('play', help='republish the messages of a bag',
                              description='Republish a bag with its recorded timing.')
    play.add_argument('bag', help='bag directory or .mcap file')
    play.add_argument('--rate', default='1.0', metavar='R',
                      help='speed factor (default 1); "max" plays as fast as possible')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', help='play only these topics')
    play.add_argument('--clock', action='store_true', help='publish /clock from bag time')
    play.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                      help='start once every topic has N subscribers (at most 10 s)')
    play.set_defaults(ros_handler=_cmd_bag_play)

    from quad_bringup import (
        bench_command,
        compare_command,
        fly_command,
        plan_command,
        report_command,
        scenario_command,
        world_command,
    )
    plan_command.register(sub)
    bench_command.register(sub)
    scenario_command.register(sub)
    fly_command.register(sub)
    report_command.register(sub)
    compare_command.register(sub)
    world_command.register(sub)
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


if __name__ == '__main__':
    raise SystemExit(main())

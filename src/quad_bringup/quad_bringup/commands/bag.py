"""``quad bag record|info|play``: rosbag2-compatible MCAP bags from the command line."""
from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from quad_bag.reader import BagError, bag_info, find_mcap_file
from quad_bringup.arguments import EXIT_OK, UsageError
from quad_bringup.commands.launch import check_bag_dir


def register(sub: Any) -> None:
    """Add ``quad bag`` and its verbs to the ``quad`` parser."""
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


def _format_size(size: int) -> str:
    for unit in ('B', 'KiB', 'MiB', 'GiB'):
        if size < 1024 or unit == 'GiB':
            return f'{size:.1f} {unit}' if unit != 'B' else f'{size} B'
        size /= 1024  # type: ignore[assignment]
    return f'{size} B'


def _cmd_bag_info(args: argparse.Namespace) -> int:

    try:
        info = bag_info(args.bag)
    except BagError as exc:
        raise UsageError(str(exc)) from exc
    if args.json:
        print(json.dumps(info.to_dict(), indent=2))
        return EXIT_OK
    names = [f.path.name for f in info.files] or [info.mcap_file.name]
    lines = [
        f'Files:             {names[0]}',
        *(f'                   {name}' for name in names[1:]),  # as ros2 bag info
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
        cut = [str(f.path) for f in info.files if f.truncated]
        if len(cut) == 1:
            what = f'{cut[0]} is truncated (the recorder did not finish it)'
        elif cut:
            what = f'{", ".join(cut)} are truncated (the recorders did not finish them)'
        else:  # a file metadata.yaml lists is missing
            what = f'{info.path} is truncated ({info.truncation_detail})'
        print(f'quad bag info: warning: {what}; the figures above cover what could be read',
              file=sys.stderr)
    return EXIT_OK


def _node_cli(node_class: Any, overrides: dict[str, Any], ros_args: list[str], prog: str,
              drain_s: float = 0.0) -> int:
    from rclpy.parameter import Parameter

    from quad_common.ros.node_main import run_node

    params = [Parameter(name, value=value) for name, value in overrides.items()]
    return run_node(lambda: node_class(parameter_overrides=params),
                    node_class.__doc__ or prog, [prog, *ros_args], prog=prog, drain_s=drain_s)


def _cmd_bag_record(args: argparse.Namespace, ros_args: list[str]) -> int:
    from quad_bag.recorder_node import DRAIN_S, RecorderNode, default_bag_name

    if not args.all and not args.topics:
        raise UsageError('give topics to record, or -a for all of them')
    output = args.output or default_bag_name()
    check_bag_dir(output)
    overrides: dict[str, Any] = {'output': output, 'all_topics': bool(args.all),
                                 'compression': args.compression}
    if args.topics:
        overrides['topics'] = list(args.topics)
    if args.use_sim_time:
        overrides['use_sim_time'] = True
    return _node_cli(RecorderNode, overrides, ros_args, 'quad bag record', drain_s=DRAIN_S)


def _cmd_bag_play(args: argparse.Namespace, ros_args: list[str]) -> int:
    from quad_bag.player_node import PlayerNode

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



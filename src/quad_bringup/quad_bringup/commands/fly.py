"""``quad fly``: one full-stack mission through the city, recorded, summarized (the main job).

It builds the graph (sim, scan, EKF, controller, mission, planner), launches it through the
launcher with the recorder (one process per node, or ``--composed``), and runs until the mission
ends (the vehicle disarmed at the goal, or the mission failed), the vehicle hits a true building
(the sim stops: the mission fails and says which building), a node fails, or ``--timeout``
seconds of wall time pass. Then it reads the bag and prints the summary (``--json``: the same as
one JSON document), and leaves in the bag's directory ``fly.json`` (the mission's settings and
the summary), ``graph.yaml`` (the graph it launched) and ``launch.log`` (every node's output).

The runner is :mod:`quad_bringup.flight`; this module is its command line.

Exit codes: 0 landed at the goal, 3 the mission failed (collision, no path, timeout, landing
elsewhere), 2 bad input (found before anything is launched), 1 a node failed.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from quad_bag.writer import check_new_bag_dir
from quad_bringup.arguments import load_map, parse_ids, parse_point, split_world, usage_error
from quad_bringup.commands.progress import Progress
from quad_bringup.flight import (
    DEFAULT_MISSION,
    FLY_JSON,
    LAUNCH_LOG,
    FlyConfig,
    check_config,
    check_domain,
    default_record_dir,
    fly,
    load_mission,
)
from quad_common.json_text import dumps_json


def config_from_args(args: argparse.Namespace) -> FlyConfig:
    """The mission of the command line over config/missions/default.yaml; UsageError."""
    settings = load_mission(DEFAULT_MISSION)
    if args.world is not None:  # another city: the default mission's points and ids are not its
        for key in ('start', 'goal', 'hidden_ids'):
            settings.pop(key, None)
        settings['world'] = args.world
    for key, option in (('start', '--start'), ('goal', '--goal')):
        value = getattr(args, key)
        if value is not None:
            settings[key] = parse_point(option, value).tolist()
    if args.hide_ids is not None or args.hide_fraction is not None:
        if args.hide_ids is not None and args.hide_fraction is not None:
            raise usage_error('give --hide-ids or --hide-fraction, not both')
        ids = parse_ids('--hide-ids', args.hide_ids) if args.hide_ids is not None else []
        if args.hide_fraction is not None:
            _, world = load_map(settings['world'])
            _, hidden = split_world(world, [], args.hide_fraction, args.seed or 0)
            ids = [int(i) for i in hidden]
        settings['hidden_ids'] = ids
    for key in ('planner', 'mode', 'seed', 'timeout'):
        value = getattr(args, key)
        if value is not None:
            settings['timeout_s' if key == 'timeout' else key] = value
    for key in ('start', 'goal'):
        if key not in settings:
            raise usage_error(f'--{key} is needed with --world (the default mission\'s points '
                              'are on the default city)')
    settings.update(composed=bool(args.composed), realtime=bool(args.realtime))
    if getattr(args, 'fault', None):
        settings['faults'] = list(args.fault)
    return FlyConfig(**settings)


def register(sub: Any) -> None:
    """Add ``quad fly`` to the ``quad`` parser."""
    parser = sub.add_parser(
        'fly', help='fly a full-stack mission through the city and summarize it',
        description=__doc__.split('\n\n')[1].replace('\n', ' '),
        epilog='Defaults: config/missions/default.yaml. Exit codes: 0 landed at the goal, 3 '
               'mission failed, 2 bad input, 1 a node failed.')
    parser.add_argument('--world', metavar='CSV',
                        help='the true city: colliders.csv or a name in config/worlds/ '
                             '(default: the default mission\'s, default_city)')
    parser.add_argument('--start', metavar='E,N,U', help='start [m; map] (on the ground)')
    parser.add_argument('--goal', metavar='E,N,U', help='landing point [m; map]')
    parser.add_argument('--hide-ids', metavar='1,2,...',
                        help='buildings missing from the planner\'s map (default: the '
                             'mission\'s; an empty value hides none)')
    parser.add_argument('--hide-fraction', type=float, metavar='F',
                        help='hide this fraction of the buildings, chosen with --seed')
    parser.add_argument('--planner', help='dstar_lite (default) or astar')
    parser.add_argument('--mode', help='grid2d (default), grid3d or prm')
    parser.add_argument('--seed', type=int, help='sensor noise, wind and sampling seed')
    parser.add_argument('--record', metavar='DIR',
                        help='bag directory (must not exist; default runs/fly-<date>-<time>)')
    parser.add_argument('--composed', action='store_true',
                        help='every node in one process with one executor')
    parser.add_argument('--realtime', action='store_true',
                        help='the clock at wall speed (no lockstep): planning latency is felt')
    parser.add_argument('--timeout', type=float, metavar='S',
                        help='stop after this much wall time [s] (the mission fails)')
    parser.add_argument('--fault', action='append', metavar='KIND@T[:DURATION]',
                        help='inject a fault at simulated time T [s] for DURATION [s] '
                             '(repeatable): gps-loss, gps-glitch, imu-spike, mag-disturbance, '
                             'lidar-blackout, wind-gust, node-crash:NAME, motor-degraded:I, '
                             'cpu-hog; see docs/faults.md')
    parser.add_argument('--json', action='store_true', help='print one JSON document')
    parser.set_defaults(handler=cmd_fly)


def cmd_fly(args: argparse.Namespace) -> int:
    """``quad fly``: check, launch, summarize, print."""
    config = config_from_args(args)
    world = check_config(config)
    record = Path(args.record) if args.record else default_record_dir()
    try:
        check_new_bag_dir(record)
    except (OSError, ValueError) as exc:
        raise usage_error(f'--record: {exc}') from exc
    check_domain()
    record.parent.mkdir(parents=True, exist_ok=True)
    progress = Progress(quiet=args.json)
    document = fly(config, record, progress if progress.enabled else None, world)
    if args.json:
        print(dumps_json(document))
    else:
        print(format_summary(document))
    return int(document['exit_code'])


def _fmt(value: Any, unit: str = '', digits: int = 2) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, float):
        return f'{value:.{digits}f}{unit}'
    return f'{value}{unit}'


def _crash_text(doc: dict[str, Any]) -> str:
    crashes = doc.get('crashes') or []
    return '; '.join(f'{c["kind"]}: {c["detail"]}' for c in crashes) or 'none'


def format_summary(doc: dict[str, Any]) -> str:
    """The summary a person reads after a flight."""
    config = doc['config']
    lines = [
        f'quad fly: {"SUCCESS" if doc["success"] else "FAILED"}: {doc["reason"]}',
        f'  mission          {config["planner"]} in {config["mode"]} on {config["world"]}, '
        f'{len(config["hidden_ids"])} buildings hidden, seed {config["seed"]}'
        f'{", composed" if config["composed"] else ""}'
        f'{", real time" if config["realtime"] else ", lockstep"}',
        f'  flight           {_fmt(doc.get("flight_time_s"), " s", 1)} in the air, '
        f'{_fmt(doc.get("sim_time_s"), " s", 1)} simulated, {_fmt(doc["wall_time_s"], " s", 1)} '
        f'wall ({_fmt(doc.get("realtime_factor"), "x real time")})',
        f'  path             {_fmt(doc.get("path_length_m"), " m", 1)} flown, min clearance to '
        f'true buildings {_fmt(doc.get("min_clearance_m"), " m")}',
        f'  landing          {_fmt(doc.get("final_error_m"), " m", 3)} from the goal',
        f'  planner          {doc.get("replans")} replans, repair latency p50 '
        f'{_fmt(doc.get("repair_latency_p50_ms"), " ms", 1)}, '
        f'p95 {_fmt(doc.get("repair_latency_p95_ms"), " ms", 1)}, '
        f'max {_fmt(doc.get("repair_latency_max_ms"), " ms", 1)}; hover waiting for plans '
        f'{_fmt(doc.get("hover_time_s"), " s")}',
        f'  estimator        EKF position RMSE {_fmt(doc.get("ekf_position_rmse_m"), " m", 3)}',
        f'  crash            {_crash_text(doc)}',
        f'  timing           clock {_fmt(doc.get("clock_rate"), "x wall", 3)}, '
        f'{_fmt(doc.get("late_control_periods"))} late and '
        f'{_fmt(doc.get("missed_control_periods"))} missed of '
        f'{_fmt(doc.get("control_periods"))} control periods (worst '
        f'{_fmt(doc.get("worst_lateness_ms"), " ms")}), estimate age at most '
        f'{_fmt(doc.get("worst_estimate_age_ms"), " ms", 1)}, '
        f'{_fmt(doc.get("stale_commands"))} stale commands',
        *_fault_lines(doc),
        f'  results          {doc["bag"]} (bag, {FLY_JSON}, {LAUNCH_LOG}); plots: quad report '
        f'{doc["bag"]}',
    ]
    return '\n'.join(lines)


def _fault_lines(doc: dict[str, Any]) -> list[str]:
    """The faults injected, the failsafe actions and how the last landing ended (none of these
    lines without faults or failsafes)."""
    lines = []
    for f in doc.get('faults') or []:
        end = f'{f["end_s"]:.1f} s' if f.get('end_s') is not None else 'the end'
        lines.append(f'  fault            {f["spec"]} from {f["start_s"]:.1f} s to {end}; the '
                     f'flight ended {_fmt(f.get("final_from_start_m"), " m")} from where it '
                     'began')
    lines += [f'  failsafe         {e["t_s"]:.2f} s {e["text"].removeprefix("failsafe: ")}'
              for e in doc.get('failsafes') or []]
    if lines and doc.get('touchdown'):
        how = 'by the clock' if doc['touchdown'] == 'clock' else f'on the {doc["touchdown"]}'
        lines.append(f'  touchdown        found {how}')
    return lines

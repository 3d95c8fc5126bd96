"""``quad bench``: the planning benchmarks (``replan``: the thesis' Fig. VIII.12 and IV.4;
``planners``: the speed and memory targets), the simulator's (``sim``) and the EKF's step times
(``ekf``), as JSON and PNG plots."""
from __future__ import annotations

import argparse
import resource
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from quad_bringup.arguments import (
    EXIT_FAILED,
    EXIT_OK,
    load_map,
    parse_ids,
    parse_numbers,
    parse_point,
    split_world,
    usage_error,
)
from quad_bringup.commands.plan import add_planner_options, planner_config
from quad_bringup.commands.progress import Progress
from quad_common.json_text import dumps_json

#: The default route across the built-in city: street crossings about 1.3 km of path apart.
DEFAULT_START = '-400,-240,5'
DEFAULT_GOAL = '400,560,5'


def _crop(world: Any, lo: np.ndarray, hi: np.ndarray) -> Any:
    """The boxes entirely inside the horizontal square [lo, hi] (ids kept)."""
    inside = ((world.lower[:, :2] >= lo) & (world.upper[:, :2] <= hi)).all(axis=1)
    return world.select(inside)


def cmd_replan(args: argparse.Namespace) -> int:
    """``quad bench replan``: A* against D* Lite when hidden buildings appear in flight."""
    from quad_evaluation.plots import plot_grid_sizes, plot_replan_events
    from quad_planning.experiments import buildings_near_route, event_table, replan_walk
    from quad_planning.planner import CityPlanner, PlanningError

    progress = Progress(args.json)
    if args.mode not in ('grid2d', 'grid3d'):
        raise usage_error('quad bench replan compares grid searches: --mode grid2d or grid3d')
    if not args.scan_radius > 0:
        raise usage_error(f'--scan-radius must be > 0, got {args.scan_radius}')
    start, goal = parse_point('--start', args.start), parse_point('--goal', args.goal)
    path, world = load_map(args.map)
    ids = parse_ids('--hide-ids', args.hide_ids)
    _, hidden = split_world(world, ids, args.hide_fraction, args.seed)
    config = planner_config(args, 'dstar_lite')
    if args.hide_near_route:
        try:
            route = CityPlanner(world, config).plan(start, goal)
        except PlanningError as exc:
            raise usage_error(str(exc)) from exc
        if route.found:  # the buildings the true optimal route passes closest to
            lowest = (config.grid.altitude_m - config.grid.margin_m
                      if config.mode == 'grid2d' else 0.0)  # 2D: only those that block
            near = buildings_near_route(world, route.path, args.hide_near_route, lowest)
            hidden = np.union1d(hidden, near)
    progress(f'{path}: {len(world)} boxes, {len(hidden)} hidden, {config.mode}')
    try:
        walk = replan_walk(world, hidden, start, goal, config, args.scan_radius,
                           progress=progress)
    except ValueError as exc:  # PlanningError included: a bad point or scan radius
        raise usage_error(str(exc)) from exc
    report: dict[str, Any] = {'map': str(path), 'walk': walk}
    table = event_table(walk)
    report['summary'] = _replan_summary(walk, table)
    sizes = parse_numbers('--grid-sizes', args.grid_sizes,
                          len(args.grid_sizes.split(','))) if args.grid_sizes else ()
    sweep = []
    for size in sizes or ():
        lo = start[:2] - args.scan_radius
        hi = lo + size
        cropped = _crop(world, lo, hi)
        keep = np.isin(hidden, cropped.ids)
        progress(f'grid size {size:g} m: {len(cropped)} boxes')
        try:
            # the free cell nearest to the crop's far corner (inside it by the scan radius)
            corner_goal = CityPlanner(cropped, config).nearest_free(
                np.array([hi[0] - args.scan_radius, hi[1] - args.scan_radius, goal[2]]))
            sub = replan_walk(cropped, hidden[keep], start, corner_goal, config,
                              args.scan_radius)
        except ValueError as exc:
            sweep.append({'size_m': size, 'error': str(exc)})
            continue
        sub_table = event_table(sub)
        sweep.append({
            'size_m': size, 'cells': int(np.prod(sub['grid_shape'])), 'events': len(sub['events']),
            'mean': {a: {k: float(np.mean(v[k])) if v[k] else 0.0
                         for k in ('expansions', 'allocations', 'time_s')}
                     for a, v in sub_table.items()}})
    if sweep:
        report['grid_sizes'] = sweep
    if args.plots:
        out = Path(args.plots)
        out.mkdir(parents=True, exist_ok=True)
        files = [plot_replan_events(table, out / 'replan_events.png',
                                    f'Replanning on {path.name}: {len(walk["events"])} events')]
        valid = [s for s in sweep if 'mean' in s]
        if valid:
            files.append(plot_grid_sizes(valid, out / 'replan_grid_sizes.png',
                                         'Replanning against grid size'))
        report['plots'] = [str(f) for f in files]
    if args.json:
        print(dumps_json(report))
    else:
        _print_replan(report)
    return EXIT_OK if walk['reached_goal'] else EXIT_FAILED


def _replan_summary(walk: dict[str, Any], table: dict[str, Any]) -> dict[str, Any]:
    summary: dict[str, Any] = {'events': len(walk['events']),
                               'reached_goal': walk['reached_goal'],
                               'costs_equal_every_event': all(e['costs_equal']
                                                              for e in walk['events'])}
    for algorithm, rows in table.items():
        times = rows['time_s']
        summary[algorithm] = {
            'median_time_ms': round(statistics.median(times) * 1e3, 3) if times else None,
            'p95_time_ms': round(float(np.percentile(times, 95)) * 1e3, 3) if times else None,
            'max_time_ms': round(max(times) * 1e3, 3) if times else None,
            'median_expansions': statistics.median(rows['expansions']) if times else None,
            'total_expansions': int(sum(rows['expansions'])),
            'total_allocations': int(sum(rows['allocations'])),
        }
    if len(table) == 2 and walk['events']:
        a, b = walk['algorithms']
        ratios = [ea / max(eb, 1) for ea, eb in zip(table[a]['expansions'],
                                                     table[b]['expansions'], strict=True)]
        summary[f'median_expansion_ratio_{a}_to_{b}'] = round(statistics.median(ratios), 4)
    return summary


def _print_replan(report: dict[str, Any]) -> None:
    summary = report['summary']
    print(f'{summary["events"]} replanning events; reached goal: {summary["reached_goal"]}; '
          f'equal costs at every event: {summary["costs_equal_every_event"]}')
    for algorithm in report['walk']['algorithms']:
        s = summary[algorithm]
        print(f'  {algorithm:<10} median {s["median_time_ms"]} ms, p95 {s["p95_time_ms"]} ms, '
              f'median expansions {s["median_expansions"]}, total allocations '
              f'{s["total_allocations"]}')
    for key, value in summary.items():
        if key.startswith('median_expansion_ratio'):
            print(f'  {key}: {value}')
    for plot in report.get('plots', []):
        print(f'  plot: {plot}')


def cmd_planners(args: argparse.Namespace) -> int:
    """``quad bench planners``: the planning core's speed and memory targets, one JSON."""
    from quad_planning.benchmarks import planner_benchmarks

    progress = Progress(args.json)
    path, world = load_map(args.map)
    start, goal = parse_point('--start', args.start), parse_point('--goal', args.goal)
    report = planner_benchmarks(world, start, goal, progress=progress)
    report['map'] = str(path)
    report['peak_rss_mb'] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    if args.json:
        print(dumps_json(report))
    else:
        print(dumps_json(report, indent=2))
    return EXIT_OK


def cmd_sim(args: argparse.Namespace) -> int:
    """``quad bench sim``: the dynamics core's real-time factor and the lidar's scan time."""
    from quad_sim.benchmarks import dynamics_benchmark
    from quad_sim.lidar_benchmark import lidar_benchmark

    progress = Progress(args.json)
    if not args.seconds > 0:
        raise usage_error(f'--seconds must be > 0, got {args.seconds}')
    path, world = load_map(args.map)
    progress(f'dynamics: {args.seconds:g} s at 1 kHz')
    report = {'dynamics': dynamics_benchmark(args.seconds)}
    progress(f'lidar: 1,000-ray scans on {path.name}')
    report['lidar'] = lidar_benchmark(world)
    report['map'] = str(path)
    print(dumps_json(report, indent=None if args.json else 2))
    return EXIT_OK


def cmd_ekf(args: argparse.Namespace) -> int:
    """``quad bench ekf``: the EKF's prediction and update times (issue 6: <= 100 us per IMU
    prediction step)."""
    from quad_estimation.benchmarks import ekf_benchmarks

    progress = Progress(args.json)
    if not args.seconds > 0:
        raise usage_error(f'--seconds must be > 0, got {args.seconds}')
    progress(f'EKF: {args.seconds:g} s of hover, IMU 250 Hz, magnetometer 100 Hz, GPS 10 Hz')
    report = ekf_benchmarks(args.seconds)
    print(dumps_json(report, indent=None if args.json else 2))
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``quad bench`` to the parser."""
    bench = subparsers.add_parser('bench', help='benchmarks of the planners, the simulator '
                                  'and the EKF (JSON and plots)',
                                  description='Benchmarks that print JSON with --json.')
    verbs = bench.add_subparsers(dest='bench_command', metavar='VERB', required=True)

    replan = verbs.add_parser(
        'replan', help='A* against D* Lite as hidden buildings are discovered',
        description='The vehicle walks its path; hidden buildings within the scan radius are '
                    'revealed; D* Lite repairs and A* plans from scratch at every event. '
                    'Exit 3 if the walk does not reach the goal.')
    replan.add_argument('--start', default=DEFAULT_START, metavar='E,N,U')
    replan.add_argument('--goal', default=DEFAULT_GOAL, metavar='E,N,U')
    add_planner_options(replan)
    replan.add_argument('--hide-fraction', type=float, metavar='F',
                        help='hide this fraction of the buildings, chosen with --seed')
    replan.add_argument('--hide-near-route', type=int, default=20, metavar='N',
                        help='also hide the N buildings nearest the optimal route on the full '
                             'map, so discoveries happen on the way (default 20; 0: none)')
    replan.add_argument('--scan-radius', type=float, default=30.0, metavar='M',
                        help='buildings this close are revealed [m] (default 30)')
    replan.add_argument('--grid-sizes', metavar='M,M,...',
                        help='also sweep square crops of these sides [m] (Fig. IV.4)')
    replan.add_argument('--plots', metavar='DIR', help='write PNG plots into DIR')
    replan.add_argument('--json', action='store_true', help='print one JSON document')
    replan.set_defaults(handler=cmd_replan)

    planners = verbs.add_parser(
        'planners', help='speed and memory of the planners on a city (the targets)',
        description='Initial plans (D* Lite, A*, scipy Dijkstra), repairs, 3D, roadmap.')
    planners.add_argument('--map', metavar='CSV', default=None)
    planners.add_argument('--start', default=DEFAULT_START, metavar='E,N,U')
    planners.add_argument('--goal', default=DEFAULT_GOAL, metavar='E,N,U')
    planners.add_argument('--json', action='store_true', help='print one JSON document')
    planners.set_defaults(handler=cmd_planners)

    sim = verbs.add_parser('sim', help='speed of the simulator: dynamics and lidar',
                           description='Real-time factor of one vehicle at 1 kHz (hovering in '
                                       'gusty wind) and the time of 1,000-ray lidar scans.')
    sim.add_argument('--map', metavar='CSV', default=None)
    sim.add_argument('--seconds', type=float, default=20.0, metavar='S',
                     help='simulated seconds of the dynamics run (default 20)')
    sim.add_argument('--json', action='store_true', help='print one JSON document')
    sim.set_defaults(handler=cmd_sim)

    ekf = verbs.add_parser('ekf', help='speed of the EKF: IMU prediction, GPS and magnetometer '
                                       'updates',
                           description='Times every call of the EKF on a simulated hover with '
                                       'FCND sensor noise at the simulator\'s rates (IMU 250 Hz, '
                                       'magnetometer 100 Hz, GPS 10 Hz): median, p95 and mean '
                                       'per step [us] against the 100 us target per IMU '
                                       'prediction.')
    ekf.add_argument('--seconds', type=float, default=10.0, metavar='S',
                     help='simulated seconds (default 10: 5,000 IMU steps)')
    ekf.add_argument('--json', action='store_true', help='print one JSON document')
    ekf.set_defaults(handler=cmd_ekf)

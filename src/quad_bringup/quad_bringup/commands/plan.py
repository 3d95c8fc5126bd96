"""``quad plan``: one plan on a city map, printed as a summary or as JSON."""
from __future__ import annotations

import argparse
import sys
from typing import Any

from quad_bringup.arguments import (
    EXIT_FAILED,
    EXIT_OK,
    load_map,
    parse_ids,
    parse_point,
    split_world,
    usage_error,
)
from quad_common.json_text import dumps_json
from quad_planning.grid import GridConfig
from quad_planning.search import ALGORITHMS


def add_planner_options(parser: argparse.ArgumentParser) -> None:
    """The options that shape a planner, shared by ``plan`` and ``bench``."""
    from quad_planning.planner import MODES

    defaults = GridConfig()
    parser.add_argument('--map', metavar='CSV', default=None,
                        help='colliders.csv map, or a name in config/worlds/ (default: the '
                             'built-in default_city)')
    parser.add_argument('--mode', choices=MODES, default='grid2d',
                        help='grid2d at --altitude, grid3d voxels, prm roadmap, medial axis')
    parser.add_argument('--resolution', type=float, default=defaults.resolution_m, metavar='M',
                        help=f'grid cell size [m] (default {defaults.resolution_m:g})')
    parser.add_argument('--margin', type=float, default=defaults.margin_m, metavar='M',
                        help=f'safety distance around buildings [m] (default '
                             f'{defaults.margin_m:g})')
    parser.add_argument('--altitude', type=float, default=defaults.altitude_m, metavar='M',
                        help=f'flight altitude of the planar modes [m] (default '
                             f'{defaults.altitude_m:g}); grid3d uses the points\' U')
    parser.add_argument('--ceiling', type=float, default=defaults.ceiling_m, metavar='M',
                        help=f'top of the 3D grid [m] (default {defaults.ceiling_m:g})')
    parser.add_argument('--hide-ids', metavar='1,2,...',
                        help='buildings missing from the planner\'s map')
    parser.add_argument('--seed', type=int, default=0, help='roadmap sampling seed')


def planner_config(args: argparse.Namespace, algorithm: str) -> Any:
    """A PlannerConfig from the options; UsageError for a bad value."""
    from quad_planning.planner import PlannerConfig

    try:
        grid = GridConfig(resolution_m=args.resolution, margin_m=args.margin,
                          altitude_m=args.altitude, ceiling_m=args.ceiling)
        return PlannerConfig(algorithm=algorithm, mode=args.mode, grid=grid, seed=args.seed)
    except ValueError as exc:
        raise usage_error(str(exc)) from exc


def cmd_plan(args: argparse.Namespace) -> int:
    """``quad plan``: plan once; exit 2 for a bad start or goal, 3 when there is no path."""
    from quad_planning.planner import CityPlanner, PlanningError

    start, goal = parse_point('--start', args.start), parse_point('--goal', args.goal)
    path, world = load_map(args.map)
    planner_map, hidden = split_world(world, parse_ids('--hide-ids', args.hide_ids), None, 0)
    planner = CityPlanner(planner_map, planner_config(args, args.algorithm))
    try:
        result = planner.plan(start, goal)
    except PlanningError as exc:
        raise usage_error(str(exc)) from exc
    report = {'map': str(path), 'hidden_ids': hidden.tolist(),
              'grid_build_s': round(planner.build_time_s, 6), **result.to_dict()}
    if args.json:
        print(dumps_json(report))
    elif result.found:
        print(f'{result.mode} {result.algorithm}: {len(result.waypoints)} waypoints '
              f'(from {len(result.path)} path points), {result.length_m:.1f} m '
              f'(optimal cost {result.cost_m:.1f} m), {result.expansions} expansions, '
              f'{result.allocations} allocations, search {result.time_s * 1e3:.1f} ms')
        for point in result.waypoints:
            print(f'  {point[0]:9.2f} {point[1]:9.2f} {point[2]:7.2f}')
    if not result.found:
        print(f'quad plan: no path from start to goal: {result.reason}', file=sys.stderr)
        return EXIT_FAILED
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add ``quad plan`` to the parser."""

    plan = subparsers.add_parser(
        'plan', help='plan a path on a city map',
        description='Plan from --start to --goal (E,N,U metres in the map frame). Exit codes: '
                    '0 planned, 2 bad input (a point outside the map or inside a building), '
                    '3 no path.')
    plan.add_argument('--start', required=True, metavar='E,N,U', help='start [m; map ENU]')
    plan.add_argument('--goal', required=True, metavar='E,N,U', help='goal [m; map ENU]')
    plan.add_argument('--algorithm', choices=ALGORITHMS, default='dstar_lite',
                      help='grid search (default dstar_lite)')
    add_planner_options(plan)
    plan.add_argument('--json', action='store_true', help='print one JSON document')
    plan.set_defaults(handler=cmd_plan)

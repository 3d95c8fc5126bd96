"""``quad world``: generate a procedural city as an FCND colliders.csv map, or summarize a map.

``quad world generate [-o FILE] [--seed S] [--size-m E,N] ...`` writes the city of
:func:`quad_common.citygen.generate_city` (stdout without ``-o``); ``quad world info FILE
[--json]`` prints the box count, the extent along east and north and the roof heights. FILE is a
path, or the name of a map in ``config/worlds/`` (``quad world info default_city``).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from quad_bringup.arguments import EXIT_OK, load_map, parse_numbers, usage_error
from quad_common.citygen import CityConfig, generate_city
from quad_common.world_io import format_colliders, save_colliders

#: Roof heights [m] that ``info`` counts below and above: low enough to fly over at 10-15 m,
#: and towers.
LOW_ROOF_M = 10.0
TALL_ROOF_M = 100.0


def _pair(option: str, text: str | None) -> tuple[float, float] | None:
    """``"E,N"`` -> (E, N) [m], None when the option was not given; UsageError naming it."""
    return parse_numbers(option, text, 2, 'E,N')  # type: ignore[return-value]


def world_summary(world: Any) -> dict[str, Any]:
    """Box count, extent [m; map ENU, east and north] and roof heights [m] of a World."""
    lower, upper = world.bounds()
    roofs = world.upper[:, 2] if len(world) else np.zeros(1)
    return {
        'boxes': len(world),
        'lat0_deg': world.lat0_deg,
        'lon0_deg': world.lon0_deg,
        'east_m': [float(lower[0]), float(upper[0])],
        'north_m': [float(lower[1]), float(upper[1])],
        'size_m': [float(upper[0] - lower[0]), float(upper[1] - lower[1])],
        'height_m': {'min': float(roofs.min()), 'median': float(np.median(roofs)),
                     'max': float(roofs.max())},
        f'under_{LOW_ROOF_M:g}_m': int((world.upper[:, 2] < LOW_ROOF_M).sum()),
        f'over_{TALL_ROOF_M:g}_m': int((world.upper[:, 2] > TALL_ROOF_M).sum()),
    }


def cmd_generate(args: argparse.Namespace) -> int:
    """``quad world generate``: write a procedural city as a colliders.csv map."""

    overrides: dict[str, Any] = {
        field: getattr(args, field)
        for field in ('seed', 'block_m', 'street_width_m', 'open_block_fraction',
                      'low_fraction', 'tower_fraction')
        if getattr(args, field) is not None}
    for option, field in (('--size-m', 'size_m'), ('--sw-corner-m', 'sw_corner_m')):
        value = _pair(option, getattr(args, field))
        if value is not None:
            overrides[field] = value
    try:
        config = CityConfig(**overrides)
    except ValueError as exc:
        raise usage_error(str(exc)) from exc
    world = generate_city(config)
    if args.output in (None, '-'):
        sys.stdout.write(format_colliders(world))
        return EXIT_OK
    output = Path(args.output)
    if not output.parent.is_dir():
        raise usage_error(f'-o {output}: folder {output.parent} does not exist')
    try:
        save_colliders(world, output)
    except OSError as exc:
        raise usage_error(f'-o {output}: {exc.strerror or exc}') from exc
    summary = world_summary(world)
    print(f'{output}: {summary["boxes"]} boxes, seed {config.seed}, east '
          f'{summary["east_m"][0]:g}..{summary["east_m"][1]:g} m, north '
          f'{summary["north_m"][0]:g}..{summary["north_m"][1]:g} m')
    return EXIT_OK


def cmd_info(args: argparse.Namespace) -> int:
    """``quad world info``: box count, extent and heights of a colliders.csv map."""

    path, world = load_map(args.file)
    summary = {'file': str(path), **world_summary(world)}
    if args.json:
        print(json.dumps(summary, indent=2))
        return EXIT_OK
    heights = summary['height_m']
    rows = [
        ('File', summary['file']),
        ('Origin', f'lat0 {world.lat0_deg:.6f}, lon0 {world.lon0_deg:.6f}'),
        ('Boxes', summary['boxes']),
        ('East', f'{summary["east_m"][0]:g} .. {summary["east_m"][1]:g} m '
                 f'({summary["size_m"][0]:g} m)'),
        ('North', f'{summary["north_m"][0]:g} .. {summary["north_m"][1]:g} m '
                  f'({summary["size_m"][1]:g} m)'),
        ('Roof height', f'min {heights["min"]:g} m, median {heights["median"]:g} m, '
                        f'max {heights["max"]:g} m'),
        (f'Under {LOW_ROOF_M:g} m', f'{summary[f"under_{LOW_ROOF_M:g}_m"]} boxes'),
        (f'Over {TALL_ROOF_M:g} m', f'{summary[f"over_{TALL_ROOF_M:g}_m"]} boxes'),
    ]
    print('\n'.join(f'{label + ":":<19}{value}' for label, value in rows))
    return EXIT_OK


def register(subparsers: Any) -> None:
    """Add the ``world`` subcommand (verbs ``generate`` and ``info``) to ``quad``'s parser."""
    world = subparsers.add_parser(
        'world', help='generate or inspect FCND colliders.csv maps',
        description='Procedural cities and FCND colliders.csv maps (posX north, posY east, '
                    'posZ up; the map frame is ENU).')
    verbs = world.add_subparsers(dest='world_command', metavar='VERB', required=True)

    generate = verbs.add_parser(
        'generate', help='write a seeded procedural city as a colliders.csv map',
        description='Write the city of quad_common.citygen.generate_city as a colliders.csv '
                    'map. The same options give the same file, byte for byte.')
    generate.add_argument('-o', '--output', metavar='FILE',
                          help='map file to write (replaced if it exists; default stdout)')
    generate.add_argument('--seed', type=int, metavar='S', help='random seed (default 0)')
    generate.add_argument('--size-m', metavar='E,N',
                          help='extent along east and north [m, whole] (default 921,921)')
    generate.add_argument('--sw-corner-m', metavar='E,N',
                          help='south-west corner [m, whole] (default: where FCND\'s map has '
                               'it, -444,-315 for the default size)')
    generate.add_argument('--block-m', type=int, metavar='M',
                          help='side of a block between streets [m] (default 60)')
    generate.add_argument('--street-width-m', type=int, metavar='M',
                          help='street width [m] (default 20)')
    generate.add_argument('--open-block-fraction', type=float, metavar='F',
                          help='share of blocks left open (default 0.08)')
    generate.add_argument('--low-fraction', type=float, metavar='F',
                          help='share of buildings 3-8 m tall (default 0.15)')
    generate.add_argument('--tower-fraction', type=float, metavar='F',
                          help='share of buildings 100-200 m tall (default 0.02)')
    generate.set_defaults(handler=cmd_generate)

    info = verbs.add_parser(
        'info', help='summarize a colliders.csv map',
        description='Box count, extent along east and north [m; map ENU], roof heights, and '
                    f'how many boxes are under {LOW_ROOF_M:g} m or over {TALL_ROOF_M:g} m.')
    info.add_argument('file', help='colliders.csv file, or the name of one in config/worlds/')
    info.add_argument('--json', action='store_true', help='print one JSON document')
    info.set_defaults(handler=cmd_info)

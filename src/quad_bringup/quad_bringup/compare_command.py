"""``quad compare``: the same missions flown with A* and D* Lite, in grid2d and grid3d.

Each (mode, planner) flies ``--runs`` missions (seeds SEED .. SEED+N-1) through ``quad fly``,
each recorded to its own bag under ``--out``. The table (``compare.md`` and ``compare.json``
there, and on stdout) gives per configuration: success, repair latency (p50, p95, max over all
repairs), expansions and allocations per repair, hover time waiting for plans, mission time
and path length, as means over the runs. ``fig_viii_12_<mode>.png`` plots, from the flight
data, the thesis' Fig. VIII.12: cumulative expansions and allocations of the repairs against
the hidden buildings discovered so far, one curve per planner.

Exit codes: 0 every mission landed, 3 one failed, 2 bad input.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np

from quad_bringup.arguments import Progress, dumps_json, usage_error
from quad_bringup.errors import EXIT_FAILED, EXIT_OK
from quad_bringup.fly_command import FLY_MODES, PLANNERS

#: The table's columns: (key in a row, header, format).
COLUMNS = (('mode', 'mode', '{}'), ('planner', 'planner', '{}'), ('runs', 'runs', '{}'),
           ('success', 'landed', '{}'),
           ('repairs', 'repairs', '{:.1f}'),
           ('repair_p50_ms', 'repair p50 [ms]', '{:.1f}'),
           ('repair_p95_ms', 'repair p95 [ms]', '{:.1f}'),
           ('repair_max_ms', 'repair max [ms]', '{:.1f}'),
           ('expansions_per_repair', 'expansions / repair', '{:.0f}'),
           ('allocations_per_repair', 'allocations / repair', '{:.0f}'),
           ('hover_time_s', 'hover [s]', '{:.2f}'),
           ('flight_time_s', 'mission time [s]', '{:.1f}'),
           ('path_length_m', 'path [m]', '{:.1f}'),
           ('wall_time_s', 'wall [s]', '{:.0f}'))


def _repairs(run: dict[str, Any]) -> list[int]:
    """Indices of a run's repair or replan events."""
    return [i for i, e in enumerate(run.get('events') or []) if e in ('repair', 'replan')]


def aggregate(mode: str, planner: str, runs: list[dict[str, Any]]) -> dict[str, Any]:
    """One table row: a configuration's runs (``quad fly`` documents) summarized."""
    latencies = [run['time_ms'][i] for run in runs for i in _repairs(run)]
    expansions = [run['expansions'][i] for run in runs for i in _repairs(run)]
    allocations = [run['allocations'][i] for run in runs for i in _repairs(run)]

    def mean(key: str) -> float | None:
        values = [run[key] for run in runs if run.get(key) is not None]
        return float(np.mean(values)) if values else None

    def pct(q: float) -> float | None:
        return float(np.percentile(latencies, q)) if latencies else None

    return {'mode': mode, 'planner': planner, 'runs': len(runs),
            'success': f'{sum(bool(r["success"]) for r in runs)}/{len(runs)}',
            'repairs': float(np.mean([len(_repairs(r)) for r in runs])) if runs else 0.0,
            'repair_p50_ms': pct(50), 'repair_p95_ms': pct(95),
            'repair_max_ms': float(max(latencies)) if latencies else None,
            'expansions_per_repair': float(np.mean(expansions)) if expansions else None,
            'allocations_per_repair': float(np.mean(allocations)) if allocations else None,
            'hover_time_s': mean('hover_time_s'), 'flight_time_s': mean('flight_time_s'),
            'path_length_m': mean('path_length_m'), 'wall_time_s': mean('wall_time_s'),
            'bags': [r['bag'] for r in runs]}


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The comparison as a markdown table."""
    lines = ['| ' + ' | '.join(h for _, h, _ in COLUMNS) + ' |',
             '|' + '---|' * len(COLUMNS)]
    for row in rows:
        cells = ['n/a' if row.get(k) is None else fmt.format(row[k]) for k, _, fmt in COLUMNS]
        lines.append('| ' + ' | '.join(cells) + ' |')
    return '\n'.join(lines)


def discovery_series(run: dict[str, Any]) -> dict[str, list[float]]:
    """Per repair of a run: hidden buildings discovered by then, its expansions and
    allocations (the data of Fig. VIII.12)."""
    from quad_bringup.flight_summary import load_flight

    flight = load_flight(run['bag'])
    hidden = set(int(i) for i in run['config']['hidden_ids'])
    first_seen = _first_detections(flight, run, hidden)
    out: dict[str, list[float]] = {'discovered': [], 'expansions': [], 'allocations': []}
    for i in _repairs(run):
        stamp = flight.stats[i]['stamp_s'] if i < len(flight.stats) else np.inf
        out['discovered'].append(float(sum(t <= stamp + 1e-9 for t in first_seen)))
        out['expansions'].append(float(run['expansions'][i]))
        out['allocations'].append(float(run['allocations'][i]))
    return out


def _first_detections(flight: Any, run: dict[str, Any], hidden: set[int]) -> list[float]:
    """When each hidden building was first seen by the lidar [s of simulated time]."""
    from quad_common.world_io import load_world

    world = load_world(run['config']['world'])
    boxes = world.select(np.isin(world.ids, sorted(hidden)))
    points, times = flight.detections_W, flight.detection_t_s
    seen = []
    for lower, upper in zip(boxes.lower, boxes.upper, strict=True):
        inside = ((points >= lower - 0.75) & (points <= upper + 0.75)).all(axis=1)
        if inside.any():
            seen.append(float(times[inside].min()))
    return seen


def plot_discoveries(series: dict[str, dict[str, list[float]]], mode: str, path: Path) -> Path:
    """Fig. VIII.12 for one mode (quad_bringup.plots.plot_replan_events)."""
    from quad_bringup.plots import plot_replan_events

    return plot_replan_events(series, path, f'{mode}: repairs in flight against hidden '
                                            'buildings discovered (thesis Fig. VIII.12)')


def register(sub: Any) -> None:
    """Add ``quad compare`` to the ``quad`` parser."""
    parser = sub.add_parser('compare', help='the same missions with A* and D* Lite, grid2d and '
                                            'grid3d: a table and Fig. VIII.12',
                            description=__doc__.split('\n\n')[1].replace('\n', ' '))
    parser.add_argument('--runs', type=int, default=1, metavar='N',
                        help='missions per configuration (seeds SEED..SEED+N-1; default 1)')
    parser.add_argument('--seed', type=int, default=None,
                        help='first seed (default: the mission file\'s)')
    parser.add_argument('--planners', default=','.join(PLANNERS),
                        help='comma-separated (default dstar_lite,astar)')
    parser.add_argument('--modes', default='grid2d,grid3d',
                        help='comma-separated (default grid2d,grid3d)')
    parser.add_argument('--out', metavar='DIR',
                        help='where the bags and tables go (must not exist; default '
                             'runs/compare-<date>-<time>)')
    parser.add_argument('--composed', action='store_true', help='fly each graph composed')
    parser.add_argument('--json', action='store_true', help='print one JSON document')
    parser.set_defaults(handler=cmd_compare)


def _names(option: str, text: str, allowed: tuple[str, ...]) -> list[str]:
    names = [n.strip() for n in text.split(',') if n.strip()]
    bad = [n for n in names if n not in allowed]
    if not names or bad:
        raise usage_error(f'{option}: expected some of {", ".join(allowed)}, got {text!r}')
    return names


def cmd_compare(args: argparse.Namespace) -> int:
    """Fly every configuration, tabulate, plot."""
    from quad_bringup.fly_command import FlyConfig, check_config, check_domain, fly, load_mission

    if args.runs < 1:
        raise usage_error(f'--runs must be >= 1, got {args.runs}')
    planners = _names('--planners', args.planners, PLANNERS)
    modes = _names('--modes', args.modes, FLY_MODES)
    out = Path(args.out) if args.out else Path('runs') / time.strftime('compare-%Y%m%d-%H%M%S')
    if out.exists():
        raise usage_error(f'--out: {out} already exists')
    settings = load_mission()
    first_seed = settings.get('seed', 0) if args.seed is None else args.seed
    world = check_config(FlyConfig(**settings))
    check_domain()
    progress = Progress(quiet=args.json)
    out.mkdir(parents=True)
    rows, runs_by = [], {}
    total, done = len(modes) * len(planners) * args.runs, 0
    for mode in modes:
        for planner in planners:
            runs = []
            for k in range(args.runs):
                config = FlyConfig(**{**settings, 'mode': mode, 'planner': planner,
                                      'seed': first_seed + k, 'composed': args.composed})
                done += 1
                progress(f'[{done}/{total}] {mode} {planner} seed {config.seed}')
                runs.append(fly(config, out / f'{mode}-{planner}-{k}', world=world))
                progress(f'  {runs[-1]["reason"]}, {runs[-1]["wall_time_s"]:.0f} s wall')
            runs_by[mode, planner] = runs
            rows.append(aggregate(mode, planner, runs))
    figures = {}
    for mode in modes:
        series = {planner: _merged([discovery_series(r) for r in runs_by[mode, planner]
                                    if r.get('events')])  # a run that left no bag: none
                  for planner in planners}
        figures[mode] = str(plot_discoveries(series, mode, out / f'fig_viii_12_{mode}.png'))
    table = markdown_table(rows)
    (out / 'compare.md').write_text(f'# quad compare\n\n{table}\n', encoding='utf-8')
    document = {'rows': rows, 'figures': figures, 'out': str(out)}
    (out / 'compare.json').write_text(dumps_json(document, indent=2) + '\n', encoding='utf-8')
    if args.json:
        print(dumps_json(document))
    else:
        print(table)
        print(f'\nbags, compare.md, compare.json and the Fig. VIII.12 plots in {out}')
    ok = all(r['success'] for runs in runs_by.values() for r in runs)
    return EXIT_OK if ok else EXIT_FAILED


def _merged(parts: list[dict[str, list[float]]]) -> dict[str, list[float]]:
    """Several runs' series as one, in order of buildings discovered."""
    keys = ('discovered', 'expansions', 'allocations')
    rows = sorted(zip(*[sum((p[k] for p in parts), []) for k in keys], strict=True))
    return {k: [r[i] for r in rows] for i, k in enumerate(keys)}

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

from quad_bringup.arguments import EXIT_FAILED, EXIT_OK, usage_error
from quad_bringup.commands.progress import Progress
from quad_bringup.flight import (
    FLY_MODES,
    PLANNERS,
    FlyConfig,
    check_config,
    check_domain,
    fly,
    load_mission,
)
from quad_common.json_text import dumps_json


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
    # here, not at the top: matplotlib takes 0.3 s to import, `quad --help` should not wait
    from quad_evaluation.compare import (
        aggregate,
        discovery_series,
        markdown_table,
        merged_series,
        plot_discoveries,
    )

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
        series = {planner: merged_series([discovery_series(r) for r in runs_by[mode, planner]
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

"""Seeded missions with random faults: zero collisions, zero unhandled exceptions, every bag
readable (issue 9). Prints one JSON document; progress on stderr (quiet with --json).

Each run flies ``quad fly`` on a small city (the flight test's: 240 m, seed 4; a 60 m route)
with one or two faults drawn from the seed: a kind, a start in the flight, a duration; a
node crash of a restartable node or the recorder. Runs with a node crash use one process per
node, the others ``--composed``. Per run it records the verdict, the faults, the failsafe
actions, whether the bag reads (``quad bag info`` and the summary), and every Python
traceback in the launch log (an unhandled exception in a node).

    .venv/bin/python scripts/fault_campaign.py --runs 20 --out runs/campaign [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

KINDS = ('gps-loss', 'gps-glitch', 'imu-spike', 'mag-disturbance', 'lidar-blackout',
         'wind-gust', 'node-crash', 'motor-degraded')
CRASH_TARGETS = ('scan', 'planner', 'controller', 'recorder')
START, GOAL = (-86.5, -49.5), (-86.5, 10.5)


def draw_faults(seed: int) -> list[str]:
    """One or two faults of ``seed``: starts in the first 14 s of the flight."""
    rng = np.random.default_rng(seed)
    faults = []
    for kind in rng.choice(KINDS, size=int(rng.integers(1, 3)), replace=False):
        start = round(float(rng.uniform(3.0, 14.0)), 1)
        if kind == 'node-crash':
            faults.append(f'node-crash:{rng.choice(CRASH_TARGETS)}@{start}')
        elif kind == 'motor-degraded':
            faults.append(f'motor-degraded:{int(rng.integers(0, 4))}@{start}')
        elif kind == 'imu-spike':
            faults.append(f'imu-spike@{start}')
        else:
            faults.append(f'{kind}@{start}:{round(float(rng.uniform(1.0, 8.0)), 1)}')
    return faults


def make_city(path: Path) -> None:
    """The flight test's city (240 m, seed 4) into ``path``."""
    from quad_common.citygen import CityConfig, generate_city
    from quad_common.world_io import save_colliders

    save_colliders(generate_city(CityConfig(size_m=(240, 240), seed=4)), path)


def run(seed: int, city: Path, out: Path, quad: str) -> dict:
    """One seeded mission with its faults: verdict, failsafes, bag readable, tracebacks."""
    faults = draw_faults(seed)
    bag = out / f'run{seed:02d}'
    crash = any(f.startswith('node-crash') for f in faults)
    command = [quad, 'fly', '--world', str(city), f'--start={START[0]},{START[1]},0',
               f'--goal={GOAL[0]},{GOAL[1]},0', '--hide-ids', '', '--seed', str(seed),
               '--record', str(bag), '--json', '--timeout', '400',
               *(['--composed'] if not crash else []),
               *[f'--fault={f}' for f in faults]]
    env = dict(os.environ, ROS_DOMAIN_ID=str(os.environ.get('ROS_DOMAIN_ID', '42')))
    t0 = time.monotonic()
    done = subprocess.run(command, capture_output=True, text=True, env=env, timeout=600)
    result = {'seed': seed, 'faults': faults, 'exit_code': done.returncode,
              'wall_s': round(time.monotonic() - t0, 1)}
    try:
        doc = json.loads(done.stdout)
    except json.JSONDecodeError:
        doc = {}
    result.update(success=doc.get('success'), reason=doc.get('reason'),
                  collided=bool(doc.get('collided') or doc.get('collision')),
                  min_clearance_m=doc.get('min_clearance_m'),
                  final_error_m=doc.get('final_error_m'),
                  failsafes=[f['text'] for f in doc.get('failsafes') or []])
    info = subprocess.run([quad, 'bag', 'info', str(bag), '--json'], capture_output=True,
                          text=True, timeout=120)
    result['bag_readable'] = info.returncode == 0 and bool(doc.get('sim_time_s'))
    log = (bag / 'launch.log').read_text(encoding='utf-8', errors='replace') \
        if (bag / 'launch.log').is_file() else ''
    result['tracebacks'] = log.count('Traceback (most recent call last)')
    return result


def main() -> int:
    """Fly the runs and print the JSON (exit 3 when a run collided, raised or lost its bag)."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=20)
    parser.add_argument('--first-seed', type=int, default=1)
    parser.add_argument('--out', default='runs/fault-campaign')
    parser.add_argument('--json', action='store_true', help='no progress on stderr')
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=False)
    city = out / 'city.csv'
    make_city(city)
    quad = str(Path(sys.executable).with_name('quad'))
    runs = []
    for seed in range(args.first_seed, args.first_seed + args.runs):
        runs.append(run(seed, city, out, quad))
        if not args.json:
            r = runs[-1]
            print(f'[{len(runs)}/{args.runs}] seed {seed} {", ".join(r["faults"])}: '
                  f'{r["reason"]} ({r["wall_s"]} s), bag readable {r["bag_readable"]}, '
                  f'tracebacks {r["tracebacks"]}', file=sys.stderr, flush=True)
    document = {
        'runs': len(runs), 'landed_at_goal': sum(bool(r['success']) for r in runs),
        'collisions': sum(r['collided'] for r in runs),
        'unhandled_exceptions': sum(r['tracebacks'] for r in runs),
        'bags_readable': sum(r['bag_readable'] for r in runs),
        'min_clearance_m': min((r['min_clearance_m'] for r in runs
                                if r['min_clearance_m'] is not None), default=None),
        'results': runs}
    print(json.dumps(document, indent=1))
    ok = document['collisions'] == 0 and document['unhandled_exceptions'] == 0 and \
        document['bags_readable'] == len(runs)
    return 0 if ok else 3


if __name__ == '__main__':
    raise SystemExit(main())

"""The aggregation of ``quad compare``: runs of a configuration as a table row, Fig. VIII.12.

A run is the document ``quad fly`` returns (``quad_bringup.flight.fly``). Per configuration
(mode, planner): success, repair latency (p50, p95, max over all repairs), expansions and
allocations per repair, hover time waiting for plans, mission time and path length, as means
over the runs. The thesis' Fig. VIII.12 from the flight data: cumulative expansions and
allocations of the repairs against the hidden buildings discovered so far, one curve per
planner.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from quad_common.world_io import load_world
from quad_evaluation.flight_summary import load_flight
from quad_evaluation.plots import plot_replan_events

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
    """Fig. VIII.12 for one mode (``plots.plot_replan_events``)."""
    return plot_replan_events(series, path, f'{mode}: repairs in flight against hidden '
                                            'buildings discovered (thesis Fig. VIII.12)')



def merged_series(parts: list[dict[str, list[float]]]) -> dict[str, list[float]]:
    """Several runs' series as one, in order of buildings discovered."""
    keys = ('discovered', 'expansions', 'allocations')
    rows = sorted(zip(*[sum((p[k] for p in parts), []) for k in keys], strict=True))
    return {k: [r[i] for r in rows] for i, k in enumerate(keys)}

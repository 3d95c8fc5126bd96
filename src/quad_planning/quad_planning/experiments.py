"""The thesis' replanning experiments, ROS-free: Fig. VIII.12 and Fig. IV.4.

A vehicle walks its current path through the true city while a scan of radius R reveals the
buildings missing from the planner's map; whenever the planner's grid changes, D* Lite repairs
and A* plans from scratch from the same cell, and both are measured on the same event.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from quad_common.world import World
from quad_planning.planner import CityPlanner, PlannerConfig, PlanResult


def boxes_within(world: World, point: np.ndarray, radius_m: float) -> np.ndarray:
    """Rows of the boxes whose nearest point is within ``radius_m`` of ``point`` [m; map ENU]."""
    if not len(world):
        return np.zeros(0, dtype=np.int64)
    gap = np.maximum(world.lower - point, 0.0) + np.maximum(point - world.upper, 0.0)
    return np.flatnonzero((gap ** 2).sum(axis=1) <= radius_m ** 2)


def buildings_near_route(world: World, route: np.ndarray, count: int,
                         min_height_m: float = 0.0) -> np.ndarray:
    """Ids of the ``count`` buildings (roof above ``min_height_m``) nearest to a route
    [m; map ENU, shape (K, 3)], nearest first: hiding them puts discoveries on the way."""
    route = np.asarray(route, dtype=float).reshape(-1, 3)
    rows = np.flatnonzero(world.upper[:, 2] > min_height_m)
    if not len(rows) or not len(route) or count <= 0:
        return np.zeros(0, dtype=np.int64)
    # dense enough: a point every metre along the route
    steps = [np.linspace(a, b, max(int(np.linalg.norm(b - a)), 1) + 1)
             for a, b in zip(route[:-1], route[1:], strict=True)]
    points = np.vstack(steps)[:, :2] if steps else route[:, :2]
    lo, hi = world.lower[rows, :2], world.upper[rows, :2]
    best = np.full(len(rows), np.inf)
    for start in range(0, len(points), 256):
        p = points[start:start + 256, None, :]
        gap = np.maximum(lo - p, 0.0) + np.maximum(p - hi, 0.0)
        best = np.minimum(best, np.sqrt((gap ** 2).sum(axis=2)).min(axis=0))
    return world.ids[rows[np.argsort(best, kind='stable')[:count]]]


def _summary(result: PlanResult) -> dict[str, Any]:
    return {'found': result.found, 'reason': result.reason,
            'expansions': result.expansions, 'allocations': result.allocations,
            'pushes': result.pushes, 'time_s': round(result.time_s, 6),
            'cost_m': round(result.cost_m, 3) if math.isfinite(result.cost_m) else None,
            'waypoints': np.round(result.waypoints, 3).tolist()}


def replan_walk(true_world: World, hidden_ids: np.ndarray, start: np.ndarray, goal: np.ndarray,
                config: PlannerConfig, scan_radius_m: float,
                algorithms: tuple[str, ...] = ('dstar_lite', 'astar'),
                progress: Callable[[str], None] | None = None,
                max_steps: int = 100_000) -> dict[str, Any]:
    """Walk from ``start`` to ``goal`` on the first algorithm's path, revealing hidden buildings
    within ``scan_radius_m``; every algorithm replans at every event. Returns a JSON-friendly
    dict with the initial plans and one entry per event."""
    reach = config.grid.margin_m + config.grid.resolution_m * math.sqrt(3.0)
    if not scan_radius_m > reach:
        raise ValueError(f'scan radius {scan_radius_m:g} m must exceed the margin plus a cell '
                         f'diagonal ({reach:.2f} m): the vehicle would walk into the margin of '
                         'a building before seeing it')
    hidden = true_world.only(hidden_ids) if len(hidden_ids) else true_world.select(
        np.zeros(len(true_world), dtype=bool))
    planner_map = true_world.without(hidden_ids) if len(hidden_ids) else true_world
    planners = {a: CityPlanner(planner_map, replace(config, algorithm=a)) for a in algorithms}
    lead = algorithms[0]
    initial = {a: p.plan(start, goal) for a, p in planners.items()}
    out: dict[str, Any] = {
        'algorithms': list(algorithms), 'mode': config.mode, 'scan_radius_m': scan_radius_m,
        'hidden_ids': [int(i) for i in hidden_ids], 'start': list(map(float, start)),
        'goal': list(map(float, goal)),
        'grid_shape': list(planners[lead].grid.shape) if planners[lead].grid else [],
        'resolution_m': config.grid.resolution_m,
        'initial': {a: _summary(r) for a, r in initial.items()}, 'events': [],
        'reached_goal': False,
    }
    if not initial[lead].found:
        out['reason'] = f'no initial path: {initial[lead].reason}'
        return out
    revealed = np.zeros(len(hidden), dtype=bool)
    path = initial[lead].path
    index, steps = 0, 0
    while steps < max_steps:
        steps += 1
        if index >= len(path) - 1:
            out['reached_goal'] = True
            break
        index += 1
        position = path[index]
        near = boxes_within(hidden, position, scan_radius_m)
        new = near[~revealed[near]]
        if not len(new):
            continue
        revealed[new] = True
        changed = {a: p.add_boxes(hidden.lower[new], hidden.upper[new])
                   for a, p in planners.items()}
        if not len(changed[lead]):
            continue  # revealed, but nothing the planner's model holds changed (e.g. too low)
        results = {a: p.replan(position) for a, p in planners.items()}
        event = {
            'event': len(out['events']), 'step': steps,
            'robot_position': np.round(position, 3).tolist(),
            'robot_cell': list(planners[lead].grid.world_to_cell(position))
            if planners[lead].grid else [],
            'revealed_ids': [int(i) for i in hidden.ids[new]],
            'buildings_discovered': int(revealed.sum()),
            'changed_cells': int(len(changed[lead])),
            'results': {a: _summary(r) for a, r in results.items()},
        }
        costs = {r.cost_m for r in results.values() if r.found}
        event['costs_equal'] = len(costs) <= 1 and len({r.found for r in results.values()}) == 1
        out['events'].append(event)
        if progress:
            parts = ', '.join(f'{a} {r.expansions} exp {r.time_s * 1e3:.1f} ms'
                              for a, r in results.items())
            progress(f'event {event["event"]}: {event["changed_cells"]} cells changed; {parts}')
        if not results[lead].found:
            out['reason'] = f'no path after event {event["event"]}: {results[lead].reason}'
            return out
        path, index = results[lead].path, 0
    else:
        out['reason'] = f'gave up after {max_steps} steps'
    return out


def event_table(walk: dict[str, Any]) -> dict[str, dict[str, list[float]]]:
    """Per algorithm: lists of buildings discovered, expansions, allocations, time per event."""
    table: dict[str, dict[str, list[float]]] = {}
    for algorithm in walk['algorithms']:
        rows = [(e['buildings_discovered'], e['results'][algorithm]) for e in walk['events']]
        table[algorithm] = {
            'discovered': [d for d, _ in rows],
            'expansions': [r['expansions'] for _, r in rows],
            'allocations': [r['allocations'] for _, r in rows],
            'time_s': [r['time_s'] for _, r in rows],
        }
    return table

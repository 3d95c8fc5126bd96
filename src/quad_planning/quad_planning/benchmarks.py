"""The planning core's speed and memory targets, measured in one run (ROS-free).

Everything on one city, one route: the 1 m 2D grid (initial plans of D* Lite and A*, scipy's
C Dijkstra over the very same graph as a yardstick, repairs along a walk with the buildings
nearest the route hidden), the 2 m 3D voxel grid, and the roadmap against the grid optimum.
"""
from __future__ import annotations

import resource
import statistics
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any

import numpy as np

from quad_common.world import World
from quad_planning.experiments import buildings_near_route, event_table, replan_walk
from quad_planning.grid import GridConfig
from quad_planning.planner import CityPlanner, PlannerConfig


def _rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def planner_benchmarks(world: World, start: np.ndarray, goal: np.ndarray,
                       progress: Callable[[str], None] | None = None,
                       hide_near_route: int = 20, scan_radius_m: float = 30.0,
                       repeats: int = 3) -> dict[str, Any]:
    """Measure the targets of the planning core; see the module docstring."""
    from scipy.sparse.csgraph import dijkstra

    say = progress or (lambda text: None)
    out: dict[str, Any] = {'boxes': len(world), 'start': start.tolist(), 'goal': goal.tolist()}
    base = PlannerConfig(grid=GridConfig(resolution_m=1.0, margin_m=5.0, altitude_m=5.0))

    # -- 2D initial plans (best of `repeats`, each on a fresh planner) -------------------------
    grid2d: dict[str, Any] = {}
    for algorithm in ('dstar_lite', 'astar'):
        runs = []
        for _ in range(repeats):
            planner = CityPlanner(world, replace(base, algorithm=algorithm))
            result = planner.plan(start, goal)
            runs.append((result.time_s, result, planner))
        time_s, result, planner = min(runs, key=lambda r: r[0])
        grid2d[algorithm] = {'time_s': round(time_s, 4),
                             'median_time_s': round(statistics.median(r[0] for r in runs), 4),
                             'expansions': result.expansions, 'allocations': result.allocations,
                             'cost_m': round(result.cost_m, 3)}
        grid2d['grid_shape'] = list(planner.grid.shape)
        grid2d['grid_build_s'] = round(planner.build_time_s, 4)
        say(f'grid2d {algorithm}: {time_s:.3f} s, {result.expansions} expansions')
    graph = planner.search.graph
    matrix = graph.to_csgraph()
    t0 = time.perf_counter()
    dist = dijkstra(matrix, indices=planner.grid.flat(planner.grid.world_to_cell(start)))
    dijkstra_s = time.perf_counter() - t0
    goal_cost = float(dist[planner.grid.flat(planner.grid.world_to_cell(goal))]) / 1000.0
    grid2d['scipy_dijkstra'] = {'time_s': round(dijkstra_s, 4), 'cost_m': round(goal_cost, 3)}
    grid2d['costs_equal'] = (grid2d['dstar_lite']['cost_m'] == grid2d['astar']['cost_m']
                             == round(goal_cost, 3))
    for algorithm in ('dstar_lite', 'astar'):
        grid2d[algorithm]['ratio_to_scipy_dijkstra'] = round(
            grid2d[algorithm]['time_s'] / dijkstra_s, 3)
    out['grid2d'] = grid2d
    out['peak_rss_mb_after_grid2d'] = round(_rss_mb(), 1)
    say(f'scipy dijkstra {dijkstra_s:.3f} s')

    # -- repairs along a walk: the buildings nearest the optimal route are missing -------------
    route = CityPlanner(world, base).plan(start, goal).path
    hidden = buildings_near_route(world, route, hide_near_route,
                                  base.grid.altitude_m - base.grid.margin_m)
    walk = replan_walk(world, hidden, start, goal, base, scan_radius_m, progress=say)
    table = event_table(walk)
    ratios = [d / max(a, 1) for d, a in zip(table['dstar_lite']['expansions'],
                                            table['astar']['expansions'], strict=True)]
    out['repairs'] = {
        'hidden': len(hidden), 'events': len(walk['events']),
        'reached_goal': walk['reached_goal'],
        'costs_equal_every_event': all(e['costs_equal'] for e in walk['events']),
        'dstar_lite_median_ms': round(statistics.median(table['dstar_lite']['time_s']) * 1e3, 3),
        'dstar_lite_p95_ms': round(float(np.percentile(table['dstar_lite']['time_s'], 95))
                                   * 1e3, 3),
        'astar_median_ms': round(statistics.median(table['astar']['time_s']) * 1e3, 3),
        'median_expansion_ratio_dstar_to_astar': round(statistics.median(ratios), 4),
    } if walk['events'] else {'events': 0}
    say(f'repairs: {out["repairs"]}')

    # -- 3D voxels at 2 m ---------------------------------------------------------------------
    grid3d: dict[str, Any] = {}
    config3d = replace(base, mode='grid3d', grid=GridConfig(resolution_m=2.0, margin_m=5.0,
                                                            ceiling_m=40.0))
    for algorithm in ('dstar_lite', 'astar'):
        planner3 = CityPlanner(world, replace(config3d, algorithm=algorithm))
        result = planner3.plan(start, goal)
        grid3d[algorithm] = {'time_s': round(result.time_s, 4), 'expansions': result.expansions,
                             'cost_m': round(result.cost_m, 3),
                             'max_altitude_m': round(float(result.path[:, 2].max()), 2)}
        grid3d['grid_shape'] = list(planner3.grid.shape)
        grid3d['grid_build_s'] = round(planner3.build_time_s, 4)
        say(f'grid3d {algorithm}: {result.time_s:.3f} s')
        del planner3
    out['grid3d'] = grid3d

    # -- roadmap --------------------------------------------------------------------------------
    prm = CityPlanner(world, replace(base, mode='prm')).plan(start, goal)
    optimum = grid2d['dstar_lite']['cost_m']
    out['prm'] = {'found': prm.found, 'time_s': round(prm.time_s, 4),
                  'length_m': round(prm.length_m, 3),
                  'ratio_to_grid_optimum': round(prm.length_m / optimum, 4) if prm.found else None}
    say(f'prm: {out["prm"]}')
    return out

"""One planner over the city for every mode: grids with A* or D* Lite, or roadmaps (ROS-free).

``CityPlanner`` takes the planner's map (the world minus hidden buildings), plans between two
points [m; map ENU], takes obstacles found in flight and replans from the vehicle's position:
D* Lite repairs its search, A* starts over; the roadmap modes plan again from scratch on the
updated map. Results carry the pruned waypoints, the unpruned path and the search counters.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quad_common.config_field import config_field, validate
from quad_common.world import World
from quad_planning.grid import GridConfig, OccupancyGrid
from quad_planning.pruning import path_length, prune_path, segment_free
from quad_planning.roadmap import MedialConfig, PrmConfig, plan_medial, plan_prm
from quad_planning.search import ALGORITHMS, make_planner

MODES = ('grid2d', 'grid3d', 'prm', 'medial')


class PlanningError(ValueError):
    """A request that cannot be planned as given: a start or goal outside the map or inside an
    obstacle. The message says which point and why."""


@dataclass(frozen=True)
class PlannerConfig:
    """Algorithm, mode and the geometry of the planner's model of the city."""

    algorithm: str = config_field('dstar_lite', doc='search of the grid modes',
                                  choices=ALGORITHMS)
    mode: str = config_field('grid2d', doc="the planner's model of the city", choices=MODES)
    grid: GridConfig = config_field(doc='how the world becomes a grid (grid modes)',
                                    config=GridConfig, default_factory=GridConfig)
    connectivity: int | None = config_field(
        None, doc='neighbours of a cell: 4 or 8 in 2D, 6 or 26 in 3D; None: the largest',
        choices=(4, 8, 6, 26), optional=True)
    prm_samples: int | None = config_field(
        None, '1', "roadmap samples (prm); None: the roadmap's default", integer=True, ge=1,
        optional=True)
    seed: int = config_field(0, '1', "seed of the roadmap's sampling", integer=True, ge=0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass
class PlanResult:
    """A plan, or why there is none."""

    found: bool
    reason: str
    waypoints: np.ndarray
    """Pruned waypoints to fly [m; map ENU], start first, shape (M, 3)."""
    path: np.ndarray
    """The unpruned path (cell centres, or roadmap nodes) [m; map ENU], shape (K, 3)."""
    cost_m: float
    """The search's optimal cost [m] (grid modes), or the path length (roadmaps)."""
    length_m: float
    """Length of the pruned waypoints [m]."""
    expansions: int = 0
    allocations: int = 0
    pushes: int = 0
    changed_cells: int = 0
    time_s: float = 0.0
    """Search or repair time [s]."""
    total_time_s: float = 0.0
    """Everything this call took: search, pruning, conversions [s]."""
    algorithm: str = ''
    mode: str = ''
    grid_shape: tuple[int, ...] = ()
    resolution_m: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (numbers rounded to 1 mm and 1 us)."""
        return {
            'found': self.found, 'reason': self.reason,
            'algorithm': self.algorithm, 'mode': self.mode,
            'waypoints': np.round(self.waypoints, 3).tolist(),
            'path': np.round(self.path, 3).tolist(),
            'cost_m': round(self.cost_m, 3) if math.isfinite(self.cost_m) else None,
            'length_m': round(self.length_m, 3),
            'expansions': self.expansions, 'allocations': self.allocations,
            'pushes': self.pushes, 'changed_cells': self.changed_cells,
            'time_s': round(self.time_s, 6), 'total_time_s': round(self.total_time_s, 6),
            'grid_shape': list(self.grid_shape), 'resolution_m': self.resolution_m,
            **self.extra,
        }


def _empty() -> np.ndarray:
    return np.zeros((0, 3))


class CityPlanner:
    """Plans on the planner's map of the city; see the module docstring."""

    def __init__(self, world: World, config: PlannerConfig | None = None) -> None:
        self.world = world
        self.config = config or PlannerConfig()
        self.grid: OccupancyGrid | None = None
        self.search = None
        self.goal: np.ndarray | None = None
        self.build_time_s = 0.0
        self._pending: np.ndarray | None = None  # cells changed since the last search
        if self.config.mode in ('grid2d', 'grid3d'):
            t0 = time.perf_counter()
            self.grid = OccupancyGrid.for_world(world, self.config.grid,
                                                three_d=self.config.mode == 'grid3d')
            self.search = make_planner(self.config.algorithm, self.grid,
                                       self.config.connectivity)
            self.build_time_s = time.perf_counter() - t0
            self._pending = np.zeros((0, self.grid.ndim), dtype=np.int64)

    # -- requests -----------------------------------------------------------------------------
    def _flight_point(self, point: np.ndarray) -> np.ndarray:
        point = np.asarray(point, dtype=float).reshape(3)
        if self.config.mode != 'grid3d':  # planar modes fly at the configured altitude
            point = np.array([point[0], point[1], self.config.grid.altitude_m])
        return point

    def check_point(self, point: np.ndarray, what: str) -> np.ndarray:
        """The point as planned [m; map ENU]; PlanningError if it is outside the map or inside
        a building or its margin (naming the building)."""
        raw = np.asarray(point, dtype=float).reshape(-1)
        if raw.shape != (3,) or not np.isfinite(raw).all():
            raise PlanningError(f'{what} must be three finite numbers E,N,U, got {raw.tolist()}')
        p = self._flight_point(raw)
        lo, hi = self.world.bounds()
        inside = lo[0] <= p[0] < hi[0] and lo[1] <= p[1] < hi[1]
        if self.grid is not None:
            lo = self.grid.origin[:2]
            hi = lo + np.array(self.grid.shape[:2]) * self.grid.cell_size[:2]
            cell = self.grid.world_to_cell(p)  # decides, so rounding never disagrees
            inside = self.grid.in_bounds(cell[:2] + (0,) * (self.grid.ndim - 2))
        where = f'{what} ({p[0]:g}, {p[1]:g}, {p[2]:g})'
        if not inside:
            raise PlanningError(f'{where} is outside the map: east {lo[0]:g}..{hi[0]:g} m, '
                                f'north {lo[1]:g}..{hi[1]:g} m')
        grid = self.config.grid
        if self.config.mode == 'grid3d' and not grid.floor_m < p[2] < grid.ceiling_m:
            raise PlanningError(f'{where} is outside the flight levels of the 3D grid: above '
                                f'{grid.floor_m:g} m and below {grid.ceiling_m:g} m')
        margin = grid.margin_m
        obstacles = self.world
        if self.config.mode != 'grid3d':
            obstacles = self.world.select(self.world.upper[:, 2] + margin > grid.altitude_m)
        for m, phrase in ((0.0, 'inside building'), (margin, 'within the safety margin of '
                                                            f'{margin:g} m of building')):
            hit = obstacles.boxes_containing(p, m)
            if len(hit):
                raise PlanningError(f'{where} is {phrase} {int(obstacles.ids[hit[0]])}')
        if self.grid is not None and self.grid.is_occupied(self.grid.world_to_cell(p)):
            raise PlanningError(f'{where} is in an occupied cell of the planner\'s grid')
        return p

    def nearest_free(self, point: np.ndarray) -> np.ndarray:
        """The centre of the free grid cell nearest to ``point`` [m; map ENU] (grid modes), at
        the point's height in 3D and the altitude in 2D."""
        if self.grid is None:
            raise PlanningError('nearest_free needs a grid mode')
        p = self._flight_point(point)
        free = np.argwhere(self.grid.cells == 0)
        if not len(free):
            raise PlanningError('the grid has no free cell')
        centres = self.grid.cell_to_world(free)
        best = centres[np.argmin(((centres - p[:self.grid.ndim]) ** 2).sum(axis=1))]
        return np.array([*best[:2], best[2] if self.grid.ndim == 3 else p[2]])

    def plan(self, start: np.ndarray, goal: np.ndarray) -> PlanResult:
        """Plan from ``start`` to ``goal`` [m; map ENU]; PlanningError for a bad point."""
        t0 = time.perf_counter()
        s, g = self.check_point(start, 'start'), self.check_point(goal, 'goal')
        self.goal = g
        if self.search is None:
            return self._roadmap(s, g, t0)
        changed, self._pending = self._pending, self._pending[:0]  # obstacles added before
        result = self.search.plan(self.grid.world_to_cell(s), self.grid.world_to_cell(g),
                                  changed)
        return self._grid_result(result, s, g, t0)

    def add_points(self, points: np.ndarray) -> np.ndarray:
        """Obstacle points found in flight [m; map ENU] (grown by the margin); returns the grid
        cells that became occupied (for the roadmaps: one zero-size box per point)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        return self.add_boxes(points, points)

    def add_boxes(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Obstacle boxes found in flight (corners [m; map ENU]); returns the changed cells."""
        lower = np.asarray(lower, dtype=float).reshape(-1, 3)
        upper = np.asarray(upper, dtype=float).reshape(-1, 3)
        if self.grid is not None:
            changed = self.grid.add_boxes(lower, upper)
            self._pending = np.concatenate([self._pending, changed])
            return changed
        # roadmaps: the new boxes join the planner's world under fresh ids
        first = int(self.world.ids.max()) + 1 if len(self.world) else 0
        self.world = World(np.vstack([self.world.centers, (lower + upper) / 2]),
                           np.vstack([self.world.half_sizes,
                                      np.maximum((upper - lower) / 2, 1e-3)]),
                           self.world.lat0_deg, self.world.lon0_deg,
                           np.concatenate([self.world.ids, first + np.arange(len(lower))]))
        return np.zeros((0, 3), dtype=np.int64)

    def replan(self, position: np.ndarray) -> PlanResult:
        """Plan again from the vehicle's ``position`` [m; map ENU] after obstacles were added:
        D* Lite repairs, A* starts over, the roadmaps plan anew on the updated map."""
        if self.goal is None:
            raise PlanningError('replan before any plan: no goal')
        t0 = time.perf_counter()
        raw = np.asarray(position, dtype=float).reshape(-1)
        if raw.shape != (3,) or not np.isfinite(raw).all():
            raise PlanningError(f'position must be three finite numbers E,N,U, got '
                                f'{raw.tolist()}')
        p = self._flight_point(raw)
        if self.search is None:
            return self._roadmap(p, self.goal, t0)
        changed, self._pending = self._pending, self._pending[:0]
        cell = self.grid.world_to_cell(p)
        result = self.search.replan(cell, changed)
        return self._grid_result(result, p, self.goal, t0)

    # -- results ------------------------------------------------------------------------------
    def _to_world(self, cells: np.ndarray) -> np.ndarray:
        xyz = self.grid.cell_to_world(cells)
        if self.grid.ndim == 2:
            xyz = np.column_stack([xyz, np.full(len(xyz), self.config.grid.altitude_m)])
        return xyz

    def _grid_result(self, result: Any, start: np.ndarray, goal: np.ndarray,
                     t0: float) -> PlanResult:
        common = {'algorithm': self.config.algorithm, 'mode': self.config.mode,
                  'grid_shape': self.grid.shape,
                  'resolution_m': float(self.config.grid.resolution_m),
                  'expansions': result.stats.expansions, 'allocations': result.stats.allocations,
                  'pushes': result.stats.pushes, 'changed_cells': result.stats.changed_cells,
                  'time_s': result.stats.time_s}
        if not result.found:
            return PlanResult(False, result.reason, _empty(), _empty(), math.inf, 0.0,
                              total_time_s=time.perf_counter() - t0, **common)
        pruned = prune_path(self.grid, result.cells)
        # fly from the true start to the true goal, not from cell centres: each end joins the
        # next waypoint directly only if that leg is clear too, else through its cell centre
        # (a point inside its own free cell always reaches that centre)
        inner = self._to_world(pruned)
        points = [start, *inner[1:-1], goal]
        if len(inner) >= 2:
            if not self._clear(points[0], points[1]):
                points.insert(1, inner[0])
            if not self._clear(points[-2], points[-1]):
                points.insert(len(points) - 1, inner[-1])
        waypoints = np.vstack(points)
        path = np.vstack([start, self._to_world(result.cells), goal])
        return PlanResult(True, '', waypoints, path, result.cost_m, path_length(waypoints),
                          total_time_s=time.perf_counter() - t0, **common)

    def _clear(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Line of sight on the grid between two points [m; map ENU]."""
        grid = self.grid
        return segment_free(grid, (a[:grid.ndim] - grid.origin) / grid.cell_size,
                            (b[:grid.ndim] - grid.origin) / grid.cell_size)

    def _roadmap(self, start: np.ndarray, goal: np.ndarray, t0: float) -> PlanResult:
        grid = self.config.grid
        if self.config.mode == 'prm':
            config = PrmConfig(altitude_m=grid.altitude_m, margin_m=grid.margin_m,
                               seed=self.config.seed)
            if self.config.prm_samples is not None:
                config = replace(config, samples=self.config.prm_samples)
            result = plan_prm(self.world, start, goal, config)
        else:
            result = plan_medial(self.world, start, goal,
                                 MedialConfig(altitude_m=grid.altitude_m,
                                              margin_m=grid.margin_m))
        extra = {'nodes': result.nodes, 'edges': result.edges,
                 'min_clearance_m': round(float(result.min_clearance_m), 3)
                 if math.isfinite(result.min_clearance_m) else None}
        common = {'algorithm': self.config.mode, 'mode': self.config.mode,
                  'time_s': result.time_s, 'extra': extra}
        if not result.found:
            return PlanResult(False, 'no path', _empty(), _empty(), math.inf, 0.0,
                              total_time_s=time.perf_counter() - t0, **common)
        return PlanResult(True, '', result.waypoints, result.raw_waypoints,
                          path_length(result.raw_waypoints), result.length_m,
                          total_time_s=time.perf_counter() - t0, **common)

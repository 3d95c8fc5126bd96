"""Roadmap planners at a fixed altitude over the 2.5D city: PRM and the medial axis, ROS-free.

Both plan in the horizontal plane at ``altitude_m`` among the buildings that reach it, with
FCND ``create_grid`` semantics: a box is an obstacle when ``top + margin > altitude``, and its
footprint grown by the margin on every side (an axis-aligned rectangle, not a rounded buffer)
is forbidden, boundaries included. The map bounds are the world's horizontal bounds (all boxes,
low ones too) grown by ``bounds_padding_m``. Coordinates are [m; map ENU].

- :func:`plan_prm`: a probabilistic roadmap (uniform samples, k nearest neighbours within a
  radius, Dijkstra), then greedy line-of-sight shortcutting: short paths.
- :func:`plan_medial`: the thesis' safest path along the free-space skeleton (the Voronoi graph
  of points sampled on the obstacles' boundaries and the map border), Dijkstra: paths along
  the middle of the streets; optionally the widest such path first (no narrow gaps).

Collision checks are vectorized shapely 2 queries against one ``STRtree`` of the rectangles.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import shapely
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra
from scipy.spatial import QhullError, Voronoi, cKDTree

from quad_common.config_field import config_field, require, validate
from quad_common.world import World

#: Floor on graph edge weights [m]: a zero-length edge (coincident points) would vanish from
#: scipy's sparse graph, whose stored zeros are not edges.
_MIN_EDGE_M = 1e-9


# -- configuration ------------------------------------------------------------------------------
@dataclass(frozen=True)
class PrmConfig:
    """Probabilistic roadmap settings.

    The defaults find a path within a few per cent of the 1 m grid optimum in well under 2 s on
    a 921 x 921 m city of ~3,800 boxes (FCND's size), 5 m margin, 5 m altitude.
    """

    altitude_m: float = config_field(5.0, 'm above ground', 'flight altitude', ge=0.0)
    margin_m: float = config_field(
        5.0, 'm', 'safety distance added around every box on every side', ge=0.0)
    bounds_padding_m: float = config_field(
        0.0, 'm', "the map bounds are the world's horizontal bounds grown by this (0: FCND's "
        'grid)', ge=0.0)
    seed: int = config_field(0, '1', 'seed of np.random.default_rng for the samples',
                             integer=True, ge=0)
    samples: int = config_field(
        20000, '1', 'points drawn uniformly in the map bounds (those in obstacles are dropped)',
        integer=True, ge=1)
    k_neighbors: int = config_field(
        16, '1', 'each node is joined to at most this many nearest nodes ...', integer=True,
        ge=1)
    connection_radius_m: float = config_field(
        50.0, 'm', '... that lie within this distance', gt=0.0)
    shortcut: bool = config_field(
        True, doc='shorten the roadmap path by greedy line-of-sight shortcutting')

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class MedialConfig:
    """Medial-axis (Voronoi graph) planner settings."""

    altitude_m: float = config_field(5.0, 'm above ground', 'flight altitude', ge=0.0)
    margin_m: float = config_field(
        5.0, 'm', 'safety distance added around every box on every side', ge=0.0)
    bounds_padding_m: float = config_field(
        0.0, 'm', "the map bounds are the world's horizontal bounds grown by this (0: FCND's "
        'grid)', ge=0.0)
    boundary_step_m: float = config_field(
        2.0, 'm', 'spacing of the Voronoi sites along the grown footprints and the map border',
        gt=0.0)
    terminal_neighbors: int = config_field(
        4, '1', 'start and goal are each joined to this many nearest visible graph vertices ...',
        integer=True, ge=1)
    terminal_candidates: int = config_field(
        64, '1', '... chosen among this many nearest graph vertices (at least '
        'terminal_neighbors)', integer=True, ge=1)
    bottleneck_tolerance_m: float | None = config_field(
        None, 'm', 'None: the shortest path along the skeleton (the thesis). A number: widest '
        'first, then shortest: skeleton edges closer to the grown obstacles than the widest '
        'achievable narrowest passage minus this are left out before the shortest-path search '
        '(longer paths that avoid narrow gaps)', ge=0.0, optional=True)
    simplify_m: float = config_field(
        1.0, 'm', 'the skeleton path (hundreds of Voronoi vertices) is simplified '
        '(Douglas-Peucker) to waypoints within this distance of it, kept only if every segment '
        'is still free; 0: the raw path', ge=0.0)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'terminal_candidates', self.terminal_candidates >= self.terminal_neighbors,
                f'>= terminal_neighbors ({self.terminal_neighbors})')


@dataclass(frozen=True)
class RoadmapResult:
    """A roadmap plan; arrays are read-only."""

    waypoints: np.ndarray
    """Path [m; map ENU] at the altitude, shape (M, 3), start first, goal last; (0, 3) if
    none was found."""
    raw_waypoints: np.ndarray
    """The graph path before shortcutting [m; map ENU], shape (K, 3) (the same as
    ``waypoints`` for the medial planner)."""
    length_m: float
    """Horizontal length of ``waypoints`` [m]; ``inf`` if no path was found."""
    found: bool
    """Whether a path was found."""
    time_s: float
    """Wall time of the call [s] (``time.perf_counter``)."""
    nodes: int
    """Vertices of the roadmap, start and goal included."""
    edges: int
    """Collision-free edges of the roadmap, those of start and goal included."""
    min_clearance_m: float
    """Smallest horizontal distance from the path to an obstacle's footprint (not grown by the
    margin) [m]; ``inf`` without obstacles, ``nan`` if no path was found."""
    mode: str
    """'prm' or 'medial'."""

    def __post_init__(self) -> None:
        for name in ('waypoints', 'raw_waypoints'):
            value = np.array(getattr(self, name), dtype=float).reshape(-1, 3)
            value.setflags(write=False)
            object.__setattr__(self, name, value)


# -- obstacles ----------------------------------------------------------------------------------
@dataclass(frozen=True)
class _Obstacles:
    """The boxes that reach the altitude, as rectangles in the horizontal plane."""

    ids: np.ndarray
    """Building ids of the obstacles, shape (N,)."""
    grown: np.ndarray
    """Footprints grown by the margin (shapely Polygons), shape (N,)."""
    tree: shapely.STRtree
    """Index of ``grown``."""
    footprint_tree: shapely.STRtree
    """Index of the footprints not grown by the margin."""
    bounds: np.ndarray
    """Map bounds (xmin, ymin, xmax, ymax) [m; map ENU]."""
    margin_m: float
    """The margin [m]."""


def _obstacles(world: World, altitude_m: float, margin_m: float,
               padding_m: float) -> _Obstacles:
    tall = world.upper[:, 2] + margin_m > altitude_m
    lo, hi = world.lower[tall, :2], world.upper[tall, :2]
    grown = shapely.box(lo[:, 0] - margin_m, lo[:, 1] - margin_m,
                        hi[:, 0] + margin_m, hi[:, 1] + margin_m)
    footprints = shapely.box(lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1])
    world_lo, world_hi = world.bounds()
    bounds = np.concatenate([world_lo[:2] - padding_m, world_hi[:2] + padding_m])
    return _Obstacles(world.ids[tall], grown, shapely.STRtree(grown),
                      shapely.STRtree(footprints), bounds, margin_m)


def _hits(tree: shapely.STRtree, geometries: np.ndarray) -> np.ndarray:
    """Whether each geometry intersects (touching included) any indexed rectangle."""
    hit = np.zeros(len(geometries), dtype=bool)
    if len(geometries):
        hit[tree.query(geometries, predicate='intersects')[0]] = True
    return hit


def _segments_free(obstacles: _Obstacles, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Whether each segment a[i]-b[i] [m; map ENU, shape (E, 2)] misses every obstacle."""
    a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
    if not len(a):
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    return ~_hits(obstacles.tree, lines)


def _in_bounds(bounds: np.ndarray, xy: np.ndarray) -> np.ndarray:
    return ((xy >= bounds[:2]) & (xy <= bounds[2:])).all(axis=-1)


def _endpoint(name: str, point: np.ndarray | list[float], obstacles: _Obstacles) -> np.ndarray:
    """The x, y of a start or goal [m; map ENU]; ValueError if it is unusable."""
    p = np.asarray(point, dtype=float).reshape(-1)
    if p.shape not in ((2,), (3,)) or not np.isfinite(p).all():
        raise ValueError(f'{name} must be 2 or 3 finite coordinates [m; map ENU], got '
                         f'{np.asarray(point).tolist()}')
    xy = p[:2]
    where = f'({xy[0]:.2f}, {xy[1]:.2f})'
    b = obstacles.bounds
    if not _in_bounds(b, xy):
        raise ValueError(f'{name} {where} is outside the map bounds x {b[0]:.2f}..{b[2]:.2f}, '
                         f'y {b[1]:.2f}..{b[3]:.2f} m')
    inside = obstacles.tree.query(shapely.points(xy), predicate='intersects')
    if len(inside):
        building = int(obstacles.ids[int(inside[0])])
        raise ValueError(f'{name} {where} is inside building {building} grown by the '
                         f'{obstacles.margin_m:g} m margin')
    return xy


# -- graphs and paths ---------------------------------------------------------------------------
def _shortest_path(count: int, pairs: np.ndarray, weights: np.ndarray, source: int,
                   target: int) -> list[int]:
    """Dijkstra over an undirected graph of ``count`` vertices; [] if target is unreachable."""
    graph = coo_matrix((np.maximum(weights, _MIN_EDGE_M), (pairs[:, 0], pairs[:, 1])),
                       shape=(count, count)).tocsr()
    dist, predecessors = dijkstra(graph, directed=False, indices=source,
                                  return_predecessors=True)
    if not np.isfinite(dist[target]):
        return []
    path = [target]
    while path[-1] != source:
        path.append(int(predecessors[path[-1]]))
    return path[::-1]


def _widest_level(count: int, pairs: np.ndarray, width: np.ndarray, source: int,
                  target: int) -> float:
    """The largest w such that the edges of width >= w join source and target (a bottleneck
    path's width); -inf if they are not joined at all."""
    levels = np.unique(width)

    def joined(level: float) -> bool:
        keep = width >= level
        graph = coo_matrix((np.ones(keep.sum()), (pairs[keep, 0], pairs[keep, 1])),
                           shape=(count, count)).tocsr()
        labels = connected_components(graph, directed=False)[1]
        return bool(labels[source] == labels[target])

    if not len(levels) or not joined(levels[0]):
        return -math.inf
    low, high = 0, len(levels) - 1  # joined(levels[low]) holds; find the largest such index
    while low < high:
        middle = (low + high + 1) // 2
        if joined(levels[middle]):
            low = middle
        else:
            high = middle - 1
    return float(levels[low])


def _unique_pairs(pairs: np.ndarray, count: int) -> np.ndarray:
    """Undirected pairs (i < j) of ``count`` vertices, each once, self-loops dropped."""
    pairs = np.sort(pairs, axis=1)
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    keys = np.unique(pairs[:, 0] * np.int64(count) + pairs[:, 1])
    return np.column_stack([keys // count, keys % count])


def _shortcut(obstacles: _Obstacles, xy: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcutting: from each waypoint jump to the farthest later one
    that is visible. The input's own segments must be free (so a jump always exists)."""
    keep = [0]
    while keep[-1] < len(xy) - 1:
        i = keep[-1]
        later = np.arange(i + 1, len(xy))
        free = _segments_free(obstacles, xy[i], xy[later])
        free[0] = True  # the roadmap edge itself, checked when the roadmap was built
        keep.append(int(later[free].max()))
    return xy[keep]


def _length(xy: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def _clearance(obstacles: _Obstacles, xy: np.ndarray) -> float:
    """Smallest distance from the polyline to a footprint not grown by the margin [m]."""
    if not len(obstacles.ids):
        return math.inf
    segments = shapely.linestrings(np.stack([xy[:-1], xy[1:]], axis=1))  # short: fast queries
    _, distance = obstacles.footprint_tree.query_nearest(segments, return_distance=True)
    return float(np.min(distance))


def _result(mode: str, obstacles: _Obstacles, raw_xy: np.ndarray | None,
            xy: np.ndarray | None, altitude_m: float, t0: float, nodes: int,
            edges: int) -> RoadmapResult:
    def lift(points: np.ndarray | None) -> np.ndarray:
        if points is None:
            return np.zeros((0, 3))
        return np.column_stack([points, np.full(len(points), altitude_m)])

    found = xy is not None
    return RoadmapResult(
        waypoints=lift(xy), raw_waypoints=lift(raw_xy),
        length_m=_length(xy) if found else math.inf, found=found,
        time_s=time.perf_counter() - t0, nodes=nodes, edges=edges,
        min_clearance_m=_clearance(obstacles, xy) if found else math.nan, mode=mode)


# -- PRM ----------------------------------------------------------------------------------------
def plan_prm(world: World, start: np.ndarray | list[float], goal: np.ndarray | list[float],
             config: PrmConfig | None = None) -> RoadmapResult:
    """Plan with a probabilistic roadmap at ``config.altitude_m``.

    ``start`` and ``goal`` are [m; map ENU] (x, y, and an optional z that is ignored: the path
    is at the altitude). Samples are drawn uniformly in the map bounds; each node (start and
    goal included) is joined to its ``k_neighbors`` nearest nodes within
    ``connection_radius_m`` by collision-free segments, plus the straight start-goal segment if
    free; Dijkstra on edge lengths; then greedy shortcutting.

    Raises ValueError naming 'start' or 'goal' if one is outside the bounds or inside an
    obstacle grown by the margin. No path: ``found=False``, empty waypoints.
    """
    t0 = time.perf_counter()
    config = config or PrmConfig()
    obstacles = _obstacles(world, config.altitude_m, config.margin_m, config.bounds_padding_m)
    start_xy = _endpoint('start', start, obstacles)
    goal_xy = _endpoint('goal', goal, obstacles)

    rng = np.random.default_rng(config.seed)
    b = obstacles.bounds
    samples = rng.uniform(b[:2], b[2:], size=(config.samples, 2))
    samples = samples[~_hits(obstacles.tree, shapely.points(samples))]
    xy = np.vstack([start_xy, goal_xy, samples])  # start is node 0, goal node 1
    count = len(xy)

    k = min(config.k_neighbors + 1, count)  # +1: each node finds itself first
    dist, index = cKDTree(xy).query(xy, k=k, distance_upper_bound=config.connection_radius_m)
    dist, index = dist.reshape(count, k), index.reshape(count, k)
    near = np.isfinite(dist)
    rows = np.broadcast_to(np.arange(count)[:, None], index.shape)
    pairs = np.column_stack([rows[near], index[near]])
    pairs = _unique_pairs(np.vstack([pairs, [[0, 1]]]), count)
    pairs = pairs[_segments_free(obstacles, xy[pairs[:, 0]], xy[pairs[:, 1]])]
    weights = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)

    path = _shortest_path(count, pairs, weights, 0, 1)
    if not path:
        return _result('prm', obstacles, None, None, config.altitude_m, t0, count, len(pairs))
    raw = xy[path]
    short = _shortcut(obstacles, raw) if config.shortcut else raw
    return _result('prm', obstacles, raw, short, config.altitude_m, t0, count, len(pairs))


# -- medial axis --------------------------------------------------------------------------------
def _sites(obstacles: _Obstacles, step_m: float) -> np.ndarray:
    """Voronoi sites [m; map ENU], shape (S, 2): points every ``step_m`` along the outline of
    the union of the grown footprints and along the map border outside the obstacles."""
    border = shapely.get_coordinates(
        shapely.segmentize(shapely.boundary(shapely.box(*obstacles.bounds)), step_m))
    border = border[~_hits(obstacles.tree, shapely.points(border))]
    outline = shapely.boundary(shapely.union_all(obstacles.grown))
    points = np.vstack([border, shapely.get_coordinates(shapely.segmentize(outline, step_m))])
    return np.unique(points, axis=0)


def plan_medial(world: World, start: np.ndarray | list[float], goal: np.ndarray | list[float],
                config: MedialConfig | None = None) -> RoadmapResult:
    """Plan the safest path along the free-space skeleton at ``config.altitude_m``.

    The skeleton is the Voronoi diagram of points sampled every ``boundary_step_m`` on the
    obstacles' grown footprints and on the map border: its finite ridges that lie inside the
    bounds and miss every obstacle approximate the medial axis of the free space. ``start``
    and ``goal`` [m; map ENU] (x, y, optional z ignored) are each joined to their
    ``terminal_neighbors`` nearest visible skeleton vertices; Dijkstra on edge lengths.

    Raises ValueError naming 'start' or 'goal' if one is outside the bounds or inside an
    obstacle grown by the margin. No path: ``found=False``, empty waypoints.
    """
    t0 = time.perf_counter()
    config = config or MedialConfig()
    obstacles = _obstacles(world, config.altitude_m, config.margin_m, config.bounds_padding_m)
    start_xy = _endpoint('start', start, obstacles)
    goal_xy = _endpoint('goal', goal, obstacles)

    sites = _sites(obstacles, config.boundary_step_m)
    try:
        voronoi = Voronoi(sites)
        ridges = np.asarray(voronoi.ridge_vertices, dtype=np.int64).reshape(-1, 2)
        vertices = voronoi.vertices
    except (QhullError, ValueError):  # too few sites, or all on a line (a degenerate map)
        ridges, vertices = np.zeros((0, 2), dtype=np.int64), np.zeros((0, 2))
    ridges = ridges[(ridges >= 0).all(axis=1)]
    ridges = ridges[_in_bounds(obstacles.bounds, vertices[ridges]).all(axis=1)]
    ridges = _unique_pairs(ridges, len(vertices))
    ridges = ridges[_segments_free(obstacles, vertices[ridges[:, 0]], vertices[ridges[:, 1]])]

    used, ridges = np.unique(ridges, return_inverse=True)  # renumber the skeleton's vertices
    ridges = ridges.reshape(-1, 2) + 2  # start is vertex 0, goal vertex 1
    xy = np.vstack([start_xy, goal_xy, vertices[used]])
    links = [ridges]
    if len(used):
        tree = cKDTree(xy[2:])
        for terminal in (0, 1):
            k = min(config.terminal_candidates, len(used))
            _, near = tree.query(xy[terminal], k=k)
            near = np.atleast_1d(near) + 2  # sorted by distance
            near = near[_segments_free(obstacles, xy[terminal], xy[near])]
            near = near[:config.terminal_neighbors]
            links.append(np.column_stack([np.full(len(near), terminal), near]))
    pairs = np.vstack(links)
    weights = np.linalg.norm(xy[pairs[:, 0]] - xy[pairs[:, 1]], axis=1)
    edges = len(pairs)

    if config.bottleneck_tolerance_m is not None and len(obstacles.ids):
        # each skeleton edge's distance to the grown obstacles; start's and goal's edges do not
        # limit the width (they are where they are)
        width = np.full(len(pairs), np.inf)
        segments = shapely.linestrings(np.stack([xy[ridges[:, 0]], xy[ridges[:, 1]]], axis=1))
        if len(segments):
            index, distance = obstacles.tree.query_nearest(segments, return_distance=True)
            width[index[0]] = distance
        level = _widest_level(len(xy), pairs, width, 0, 1)
        keep = width >= level - config.bottleneck_tolerance_m
        pairs, weights = pairs[keep], weights[keep]

    path = _shortest_path(len(xy), pairs, weights, 0, 1)
    if not path:
        return _result('medial', obstacles, None, None, config.altitude_m, t0, len(xy), edges)
    route = xy[path]
    return _result('medial', obstacles, route, _simplified(obstacles, route, config.simplify_m),
                   config.altitude_m, t0, len(xy), edges)


def _simplified(obstacles: _Obstacles, route: np.ndarray, tolerance_m: float) -> np.ndarray:
    """Douglas-Peucker within ``tolerance_m`` of the route, if that stays collision-free."""
    if tolerance_m <= 0 or len(route) < 3:
        return route
    simple = np.asarray(shapely.simplify(shapely.LineString(route), tolerance_m).coords)
    if len(simple) >= 2 and _segments_free(obstacles, simple[:-1], simple[1:]).all():
        return simple
    return route

"""The roadmap planners (PRM and medial axis) on hand-made worlds and a random city."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from quad_common.world import World
from quad_planning.roadmap import (
    MedialConfig,
    PrmConfig,
    RoadmapResult,
    plan_medial,
    plan_prm,
)

PLANNERS = {'prm': (plan_prm, PrmConfig), 'medial': (plan_medial, MedialConfig)}


def plan(mode: str, world: World, start, goal, **config) -> RoadmapResult:
    planner, config_class = PLANNERS[mode]
    return planner(world, start, goal, config_class(**config))


def boxes(*rows: tuple[float, float, float, float, float]) -> World:
    """A world of ground-standing boxes, each (x_min, y_min, x_max, y_max, top) [m]."""
    r = np.array(rows, dtype=float)
    centers = np.column_stack([(r[:, 0] + r[:, 2]) / 2, (r[:, 1] + r[:, 3]) / 2, r[:, 4] / 2])
    half = np.column_stack([(r[:, 2] - r[:, 0]) / 2, (r[:, 3] - r[:, 1]) / 2, r[:, 4] / 2])
    return World(centers, half)


def densify(waypoints: np.ndarray, step_m: float = 0.05) -> np.ndarray:
    """Points every ``step_m`` (or closer) along a polyline, its vertices included."""
    out = [waypoints[:1]]
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        n = max(int(math.ceil(np.linalg.norm(b - a) / step_m)), 1)
        out.append(a + np.linspace(0.0, 1.0, n + 1)[1:, None] * (b - a))
    return np.vstack(out)


def assert_collision_free(world: World, result: RoadmapResult, altitude_m: float = 5.0,
                          margin_m: float = 5.0) -> None:
    """Independent check with World.contains on points sampled densely along the path."""
    assert result.found
    np.testing.assert_allclose(result.waypoints[:, 2], altitude_m)
    tall = world.select(world.upper[:, 2] + margin_m > altitude_m)
    dense = densify(result.waypoints)
    hit = tall.contains(dense, margin_m - 1e-6)
    assert not hit.any(), f'{hit.sum()} path points inside obstacles, first {dense[hit][0]}'


def polyline_length(points: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(points[:, :2], axis=0), axis=1).sum())


# -- a wall between start and goal --------------------------------------------------------------
WALL = boxes((-2, -40, 2, 40, 30))  # grown by 5 m: x -7..7, y -45..45
WALL_START, WALL_GOAL = (-25.0, 0.0, 5.0), (25.0, 0.0, 5.0)
#: Shortest path around the grown wall, through two of its corners (touching them) [m].
WALL_OPTIMUM_M = 2 * math.hypot(25 - 7, 45) + 14


@pytest.mark.parametrize('mode', ['prm', 'medial'])
def test_path_goes_around_a_wall_without_touching_it(mode):
    result = plan(mode, WALL, WALL_START, WALL_GOAL, bounds_padding_m=30.0)
    assert result.found and result.mode == mode
    assert_collision_free(WALL, result)
    np.testing.assert_allclose(result.waypoints[0, :2], WALL_START[:2])
    np.testing.assert_allclose(result.waypoints[-1, :2], WALL_GOAL[:2])
    assert result.length_m == pytest.approx(polyline_length(result.waypoints))
    assert result.length_m >= WALL_OPTIMUM_M
    assert abs(result.waypoints[:, 1]).max() > 45.0  # it went round an end of the wall
    assert result.nodes > 2 and result.edges > 2 and result.time_s > 0.0
    if mode == 'prm':  # shortcut: close to the taut string around the corners
        assert result.length_m <= 1.02 * WALL_OPTIMUM_M
        assert len(result.waypoints) <= 6
        assert result.length_m <= polyline_length(result.raw_waypoints)


def test_touching_a_grown_footprint_counts_as_a_collision():
    # the straight line runs exactly along the grown wall's north edge (y = 45): not allowed,
    # as World.contains includes the boundary
    start, goal = (-25.0, 45.0), (25.0, 45.0)
    result = plan_prm(WALL, start, goal, PrmConfig(bounds_padding_m=30.0))
    assert result.found and len(result.waypoints) > 2 and result.length_m > 50.0
    assert not WALL.contains(densify(result.waypoints), 5.0).any()


def test_prm_shortcut_path_is_a_subsequence_of_the_raw_path():
    result = plan_prm(WALL, WALL_START, WALL_GOAL, PrmConfig(bounds_padding_m=30.0, seed=3))
    raw = [tuple(p) for p in result.raw_waypoints]
    positions = [raw.index(tuple(p)) for p in result.waypoints]
    assert positions == sorted(positions) and positions[0] == 0 and positions[-1] == len(raw) - 1
    unshortened = plan_prm(WALL, WALL_START, WALL_GOAL,
                           PrmConfig(bounds_padding_m=30.0, seed=3, shortcut=False))
    np.testing.assert_array_equal(unshortened.waypoints, result.raw_waypoints)
    assert unshortened.length_m > result.length_m


# -- which boxes are obstacles ------------------------------------------------------------------
@pytest.mark.parametrize(('top_m', 'blocks'), [(10.0, False), (15.0, False), (15.5, True)])
def test_a_box_blocks_only_when_its_top_plus_margin_exceeds_the_altitude(top_m, blocks):
    # altitude 20, margin 5: FCND's `top + margin > altitude`, so a 15 m roof is just clear
    world = boxes((-2, -40, 2, 40, top_m), (-60, 60, -50, 70, 100.0))
    start, goal = np.array([-25.0, 0.0]), np.array([25.0, 0.0])
    result = plan_prm(world, start, goal,
                      PrmConfig(altitude_m=20.0, margin_m=5.0, bounds_padding_m=30.0))
    assert_collision_free(world, result, altitude_m=20.0, margin_m=5.0)
    if blocks:
        assert result.length_m >= WALL_OPTIMUM_M
    else:
        np.testing.assert_allclose(result.waypoints[:, :2], [start, goal])
        assert result.length_m == pytest.approx(50.0, rel=1e-12)
        # clearance to the one obstacle (the tall box's footprint), corner (-50, 60)
        assert result.min_clearance_m == pytest.approx(math.hypot(25.0, 60.0))


# -- no path, bad endpoints ---------------------------------------------------------------------
RING = boxes((-22, 19, 22, 21, 40), (-22, -21, 22, -19, 40),
             (19, -22, 21, 22, 40), (-21, -22, -19, 22, 40))


@pytest.mark.parametrize('mode', ['prm', 'medial'])
def test_an_enclosed_goal_gives_no_path(mode):
    result = plan(mode, RING, (-45.0, 0.0), (0.0, 0.0), bounds_padding_m=30.0)
    assert not result.found
    assert result.waypoints.shape == (0, 3) and result.raw_waypoints.shape == (0, 3)
    assert result.length_m == math.inf and math.isnan(result.min_clearance_m)
    assert result.nodes > 2  # the roadmap was built, the goal is just cut off
    # the same world with the goal outside the ring: found
    assert plan(mode, RING, (-45.0, 0.0), (45.0, 10.0), bounds_padding_m=30.0).found


@pytest.mark.parametrize('mode', ['prm', 'medial'])
@pytest.mark.parametrize(('which', 'point', 'words'), [
    ('start', (-5.5, 10.0), 'inside building 0 grown by the 5 m margin'),  # in the margin only
    ('goal', (0.0, 0.0), 'inside building 0'),
    ('start', (-40.0, 0.0), 'outside the map bounds'),
    ('goal', (0.0, 100.0), 'outside the map bounds'),
])
def test_a_bad_start_or_goal_raises_naming_it(mode, which, point, words):
    ends = {'start': WALL_START, 'goal': WALL_GOAL, which: point}
    with pytest.raises(ValueError, match=rf'^{which} \({point[0]:.2f}, {point[1]:.2f}\) '
                                         rf'is {words}'):
        plan(mode, WALL, ends['start'], ends['goal'], bounds_padding_m=30.0)


@pytest.mark.parametrize(('config_class', 'field', 'value'), [
    (PrmConfig, 'samples', 0),
    (PrmConfig, 'k_neighbors', 0),
    (PrmConfig, 'connection_radius_m', 0.0),
    (PrmConfig, 'seed', -1),
    (PrmConfig, 'margin_m', -1.0),
    (PrmConfig, 'altitude_m', math.nan),
    (PrmConfig, 'bounds_padding_m', -0.1),
    (MedialConfig, 'boundary_step_m', 0.0),
    (MedialConfig, 'terminal_neighbors', 0),
    (MedialConfig, 'terminal_candidates', 2),  # fewer than terminal_neighbors (4)
    (MedialConfig, 'margin_m', math.inf),
    (MedialConfig, 'bottleneck_tolerance_m', -1.0),
])
def test_a_bad_config_value_is_rejected_by_name(config_class, field, value):
    with pytest.raises(ValueError, match=field):
        config_class(**{field: value})


# -- determinism --------------------------------------------------------------------------------
def test_prm_is_deterministic_for_a_seed():
    config = PrmConfig(bounds_padding_m=30.0, seed=7, samples=3000)
    first = plan_prm(WALL, WALL_START, WALL_GOAL, config)
    again = plan_prm(WALL, WALL_START, WALL_GOAL, config)
    np.testing.assert_array_equal(first.raw_waypoints, again.raw_waypoints)
    np.testing.assert_array_equal(first.waypoints, again.waypoints)
    assert (first.nodes, first.edges) == (again.nodes, again.edges)
    other = plan_prm(WALL, WALL_START, WALL_GOAL, PrmConfig(bounds_padding_m=30.0, seed=8,
                                                             samples=3000))
    assert other.nodes != first.nodes or not np.array_equal(other.raw_waypoints,
                                                            first.raw_waypoints)


# -- the medial axis keeps away from buildings --------------------------------------------------
#: Two long buildings with a 40 m street between them (y -20..20), open squares at both ends.
CORRIDOR = boxes((-100, 20, 100, 100, 50), (-100, -100, 100, -20, 50),
                 (-150, -100, -149, -99, 1), (149, 99, 150, 100, 1))  # corner posts: the bounds


def test_the_medial_path_keeps_to_the_middle_of_a_street():
    start, goal = (-130.0, 80.0), (130.0, -80.0)
    prm = plan_prm(CORRIDOR, start, goal, PrmConfig())
    medial = plan_medial(CORRIDOR, start, goal, MedialConfig())
    for result in (prm, medial):
        assert_collision_free(CORRIDOR, result)
        # the reported clearance agrees with World.clearance on the dense path (tall boxes)
        dense = densify(result.waypoints)
        assert result.min_clearance_m == pytest.approx(CORRIDOR.clearance(dense).min(),
                                                       abs=0.05)
    # the PRM hugs the street corners; the medial path keeps ~20 m (the half width) away
    assert prm.min_clearance_m < 10.0
    assert 18.0 <= medial.min_clearance_m <= 20.0 + 1e-9
    # every point flown along the street, not only the (simplified) waypoints
    dense = densify(medial.waypoints)
    in_street = abs(dense[:, 0]) < 90.0
    assert in_street.any() and abs(dense[in_street, 1]).max() < 1.0
    assert len(medial.waypoints) < len(medial.raw_waypoints)
    assert medial.length_m > prm.length_m


# -- a random city against the 1 m grid optimum -------------------------------------------------
ALTITUDE_M, MARGIN_M = 10.0, 5.0
CITY_START, CITY_GOAL = np.array([-190.0, -190.0]), np.array([190.0, 185.0])


@pytest.fixture(scope='module')
def city() -> World:
    """~300 boxes of 1-5 m half size on 400 x 400 m, some too low to matter at 10 m."""
    rng = np.random.default_rng(2024)
    n = 330
    xy = rng.uniform(-195.0, 195.0, size=(n, 2))
    half_xy = rng.uniform(1.0, 5.0, size=(n, 2))
    top = rng.uniform(2.0, 60.0, size=n)
    reach = half_xy + MARGIN_M + 3.0  # keep start and goal clear
    near = [(abs(xy - p) < reach).all(axis=1) for p in (CITY_START, CITY_GOAL)]
    keep = ~(near[0] | near[1])
    centers = np.column_stack([xy, top / 2])[keep]
    half = np.column_stack([half_xy, top / 2])[keep]
    posts = np.array([[-199.0, -199.0, 0.5], [199.0, 199.0, 0.5]])  # low: they fix the bounds
    return World(np.vstack([centers, posts]), np.vstack([half, np.full((2, 3), [1, 1, 0.5])]))


def grid_optimum_m(world: World, start: np.ndarray, goal: np.ndarray) -> float:
    """Shortest 8-connected path between the cells of start and goal on a 1 m grid [m].

    FCND create_grid semantics: a box at or above the altitude (``top + margin > altitude``)
    occupies every cell its footprint grown by the margin touches, boundaries included.
    """
    lo, hi = world.bounds()
    origin = np.floor(lo[:2])
    nx, ny = np.ceil(hi[:2] - origin).astype(int)
    occupied = np.zeros((nx, ny), dtype=bool)
    tall = world.upper[:, 2] + MARGIN_M > ALTITUDE_M
    first = np.floor(world.lower[tall, :2] - MARGIN_M - origin).astype(int).clip(0)
    last = np.floor(world.upper[tall, :2] + MARGIN_M - origin).astype(int)
    for (i0, j0), (i1, j1) in zip(first, last, strict=True):
        occupied[i0:i1 + 1, j0:j1 + 1] = True
    index = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, weights = [], [], []
    for di, dj in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = (slice(0, nx - di), slice(max(-dj, 0), ny - max(dj, 0)))
        b = (slice(di, nx), slice(max(dj, 0), ny - max(-dj, 0)))
        free = ~occupied[a] & ~occupied[b]
        rows.append(index[a][free])
        cols.append(index[b][free])
        weights.append(np.full(free.sum(), math.hypot(di, dj)))
    graph = coo_matrix((np.concatenate(weights), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(nx * ny, nx * ny)).tocsr()
    s, g = (tuple(np.floor(p - origin).astype(int)) for p in (start, goal))
    assert not occupied[s] and not occupied[g]
    return float(dijkstra(graph, directed=False, indices=index[s])[index[g]])


def test_prm_in_a_city_is_within_ten_percent_of_the_grid_optimum(city):
    optimum = grid_optimum_m(city, CITY_START, CITY_GOAL)
    straight = float(np.linalg.norm(CITY_GOAL - CITY_START))
    assert straight * 1.01 < optimum < straight * 1.3  # the city is in the way, yet passable
    config = PrmConfig(altitude_m=ALTITUDE_M, margin_m=MARGIN_M)
    result = plan_prm(city, CITY_START, CITY_GOAL, config)
    assert_collision_free(city, result, ALTITUDE_M, MARGIN_M)
    assert result.length_m <= 1.10 * optimum
    assert result.length_m >= straight
    assert result.length_m <= polyline_length(result.raw_waypoints)
    assert result.min_clearance_m >= MARGIN_M - 1e-9  # box-grown margin: >= margin everywhere


def test_medial_in_a_city_is_collision_free_and_its_widest_variant_avoids_narrow_gaps(city):
    config = MedialConfig(altitude_m=ALTITUDE_M, margin_m=MARGIN_M)
    shortest = plan_medial(city, CITY_START, CITY_GOAL, config)
    widest = plan_medial(city, CITY_START, CITY_GOAL,
                         dataclasses.replace(config, bottleneck_tolerance_m=0.0))
    prm = plan_prm(city, CITY_START, CITY_GOAL,
                   PrmConfig(altitude_m=ALTITUDE_M, margin_m=MARGIN_M))
    for result in (shortest, widest):
        assert_collision_free(city, result, ALTITUDE_M, MARGIN_M)
        assert result.min_clearance_m >= MARGIN_M - 1e-9
        assert result.length_m >= prm.length_m
    assert widest.min_clearance_m > shortest.min_clearance_m
    assert widest.min_clearance_m > prm.min_clearance_m + 1.0
    assert widest.length_m >= shortest.length_m


#: A wall with a 12 m gap (2 m once both sides are grown by the 5 m margin) at y -6..6.
GAP = boxes((-2, 6, 2, 60, 30), (-2, -60, 2, -6, 30))


def test_widest_medial_path_goes_round_a_narrow_gap_the_shortest_one_takes():
    shortest = plan_medial(GAP, WALL_START, WALL_GOAL, MedialConfig(bounds_padding_m=30.0))
    widest = plan_medial(GAP, WALL_START, WALL_GOAL,
                         MedialConfig(bounds_padding_m=30.0, bottleneck_tolerance_m=0.5))
    for result in (shortest, widest):
        assert_collision_free(GAP, result)
    assert abs(shortest.waypoints[:, 1]).max() < 20.0  # through the gap
    assert shortest.min_clearance_m == pytest.approx(6.0, abs=0.3)  # its middle
    assert abs(widest.waypoints[:, 1]).max() > 65.0  # round an end of the wall
    assert widest.min_clearance_m > 15.0
    assert widest.length_m > shortest.length_m

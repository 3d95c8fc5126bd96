"""CityPlanner: every mode on small hand-made cities, bad points named, replans, 3D fly-over."""
from __future__ import annotations

import numpy as np
import pytest

from quad_common.world import World
from quad_planning.experiments import boxes_within, event_table, replan_walk
from quad_planning.grid import GridConfig, OccupancyGrid
from quad_planning.planner import CityPlanner, PlannerConfig, PlanningError


def corner_posts(half: float = 60.0) -> tuple[list, list]:
    """Four thin, low posts that fix the map's extent to +-half (they block nothing)."""
    centres = [[x, y, 0.05] for x in (-half, half) for y in (-half, half)]
    return centres, [[0.05, 0.05, 0.05]] * 4


def wall_world(height: float = 30.0) -> World:
    """A wall across x = 0 from y = -40 to y = 40, in a 120 x 120 m map."""
    centres, halves = corner_posts()
    return World(centres + [[0.0, 0.0, height / 2]], halves + [[1.0, 40.0, height / 2]])


CONFIG = GridConfig(resolution_m=1.0, margin_m=2.0, altitude_m=5.0, ceiling_m=40.0)


def dense_free(world: World, waypoints: np.ndarray, margin: float, altitude: float | None):
    """Independent check: points every 5 cm along the waypoints stay out of every box (that
    reaches the altitude, in 2D) grown by slightly less than the margin."""
    obstacles = world if altitude is None else world.select(
        world.upper[:, 2] + margin > altitude)
    for a, b in zip(waypoints[:-1], waypoints[1:], strict=True):
        t = np.linspace(0, 1, int(np.linalg.norm(b - a) / 0.05) + 2)[:, None]
        points = a + t * (b - a)
        if altitude is not None:
            points[:, 2] = altitude
        assert not obstacles.contains(points, margin - 1e-3).any(), (a, b)


@pytest.mark.parametrize('mode', ['grid2d', 'grid3d', 'prm', 'medial'])
@pytest.mark.parametrize('algorithm', ['dstar_lite', 'astar'])
def test_every_mode_goes_around_the_wall(mode, algorithm):
    if mode in ('prm', 'medial') and algorithm == 'astar':
        return  # the roadmaps have one search; covered with dstar_lite's parameters
    world = wall_world(height=45.0)  # above the 40 m ceiling: no way over it
    planner = CityPlanner(world, PlannerConfig(algorithm=algorithm, mode=mode, grid=CONFIG))
    result = planner.plan([-30, 0, 5], [30, 0, 5])
    assert result.found
    assert np.allclose(result.waypoints[0], [-30, 0, 5])
    assert np.allclose(result.waypoints[-1], [30, 0, 5])
    # around the end of the wall: at least the straight-line detour through (0, 43)
    detour = 2 * np.hypot(30, 43)
    assert result.length_m >= detour - 1.0
    # the medial axis keeps away from the wall, so it is longer; the others are near optimal
    assert result.length_m <= (1.5 if mode == 'medial' else 1.1) * detour
    dense_free(world, result.waypoints, CONFIG.margin_m, None if mode == 'grid3d' else 5.0)
    if mode.startswith('grid'):
        assert len(result.waypoints) < len(result.path)
        assert result.expansions > 0 and result.allocations > 0
        assert result.algorithm == algorithm and result.grid_shape[0] == 122  # +-60.05 m


def test_grid3d_flies_over_a_low_wall_when_that_is_cheaper():
    world = wall_world(height=8.0)  # 8 m + 2 m margin: the 2D plane at 5 m must go around
    flat = CityPlanner(world, PlannerConfig(mode='grid2d', grid=CONFIG)).plan(
        [-30, 0, 5], [30, 0, 5])
    up = CityPlanner(world, PlannerConfig(mode='grid3d', grid=CONFIG)).plan(
        [-30, 0, 5], [30, 0, 5])
    assert flat.found and up.found
    assert up.cost_m < 0.8 * flat.cost_m
    over = up.path[np.abs(up.path[:, 0]) < 1.5]
    assert (over[:, 2] > 10.0).all()  # above the roof plus the margin
    assert (np.abs(up.path[:, 1]) < 40).all()  # straight over, not around
    dense_free(world, up.waypoints, CONFIG.margin_m, None)


@pytest.mark.parametrize('mode', ['grid2d', 'grid3d', 'prm', 'medial'])
def test_bad_points_are_named(mode):
    planner = CityPlanner(wall_world(), PlannerConfig(mode=mode, grid=CONFIG))
    with pytest.raises(PlanningError, match=r'start \(-300, 0, 5\) is outside the map'):
        planner.plan([-300, 0, 5], [30, 0, 5])
    with pytest.raises(PlanningError, match=r'goal \(0, 0, 5\) is inside building 4'):
        planner.plan([-30, 0, 5], [0, 0, 5])
    with pytest.raises(PlanningError, match='within the safety margin of 2 m of building 4'):
        planner.plan([-2.5, 0, 5], [30, 0, 5])
    with pytest.raises(PlanningError, match='three finite numbers'):
        planner.plan([np.nan, 0, 5], [30, 0, 5])


def test_grid3d_rejects_points_outside_its_flight_levels():
    planner = CityPlanner(wall_world(), PlannerConfig(mode='grid3d', grid=CONFIG))
    with pytest.raises(PlanningError, match='outside the flight levels'):
        planner.plan([-30, 0, 0.5], [30, 0, 5])
    with pytest.raises(PlanningError, match='outside the flight levels'):
        planner.plan([-30, 0, 5], [30, 0, 45])


def test_no_path_is_reported_not_raised():
    centres, halves = corner_posts()
    # a closed box of walls around the goal
    walls = [[20, 0, 15], [40, 0, 15], [30, -10, 15], [30, 10, 15]]
    sizes = [[1, 11, 15], [1, 11, 15], [11, 1, 15], [11, 1, 15]]
    world = World(centres + walls, halves + sizes)
    for mode in ('grid2d', 'prm'):
        result = CityPlanner(world, PlannerConfig(mode=mode, grid=CONFIG)).plan(
            [-30, 0, 5], [30, 0, 5])
        assert not result.found and result.reason == 'no path'
        assert result.waypoints.shape == (0, 3)


@pytest.mark.parametrize('algorithm', ['dstar_lite', 'astar'])
def test_replan_after_a_discovered_building_avoids_it(algorithm):
    centres, halves = corner_posts()
    world = World(centres, halves)
    planner = CityPlanner(world, PlannerConfig(algorithm=algorithm, grid=CONFIG))
    first = planner.plan([-40, 0, 5], [40, 0, 5])
    assert first.found and np.isclose(first.length_m, 80.0)
    changed = planner.add_boxes([[-2, -15, 0]], [[2, 15, 20]])  # found in flight, on the path
    assert len(changed) == (4 + 2 * 2 + 1) * (30 + 2 * 2 + 1)
    again = planner.replan([-20, 0, 5])
    assert again.found and again.changed_cells == len(changed)
    truth = World(centres + [[0, 0, 10]], halves + [[2, 15, 10]])
    dense_free(truth, again.waypoints, CONFIG.margin_m, 5.0)
    assert np.allclose(again.waypoints[0], [-20, 0, 5])
    # the same cost as a fresh plan on the updated map
    fresh = CityPlanner(truth, PlannerConfig(algorithm='astar', grid=CONFIG)).plan(
        [-20, 0, 5], [40, 0, 5])
    assert again.cost_m == fresh.cost_m


def test_grid_rasterization_follows_fcnd_create_grid():
    # one box, 2 m half sizes at (10.5, 20.5), grown by a 3 m margin: cells touched, inclusive
    centres, halves = corner_posts(50)
    world = World(centres + [[10.5, 20.5, 5]], halves + [[2, 2, 5]])
    config = GridConfig(resolution_m=1.0, margin_m=3.0, altitude_m=5.0)
    grid = OccupancyGrid.for_world(world, config, three_d=False)
    lo = grid.world_to_cell([10.5 - 5, 20.5 - 5, 0])
    hi = grid.world_to_cell([10.5 + 5, 20.5 + 5, 0])
    region = grid.cells[lo[0]:hi[0] + 1, lo[1]:hi[1] + 1]
    assert region.all() and region.shape == (11, 11)
    assert grid.cells.sum() == 121  # the posts' tops (0.1 m) + 3 m do not reach 5 m
    low = World(centres + [[10.5, 20.5, 0.9]], halves + [[2, 2, 0.9]])  # 1.8 + 3 < 5
    assert OccupancyGrid.for_world(low, config, three_d=False).cells.sum() == 0


def test_grid_updates_return_only_the_cells_that_changed():
    centres, halves = corner_posts(50)
    grid = OccupancyGrid.for_world(World(centres, halves), CONFIG, three_d=False)
    changed = grid.add_cells(np.array([[3, 4], [3, 4], [5, 5], [-1, 2], [999, 0]]))
    assert sorted(map(tuple, changed)) == [(3, 4), (5, 5)]
    assert grid.add_cells(np.array([[3, 4]])).shape == (0, 2)
    # a point grown by the 2 m margin: the 5 x 5 cells around it, less (3, 4) and (5, 5)
    p = grid.cell_to_world(np.array([[5, 5]]))[0]
    changed = grid.add_points(np.array([[p[0], p[1], 6.0]]))
    assert len(changed) == 23 and {(3, 4), (5, 5)}.isdisjoint(map(tuple, changed))
    assert len(grid.add_points(np.array([[0.0, 0.0, 2.0]]))) == 0  # 2 + 2 m does not reach 5 m
    voxels = OccupancyGrid.for_world(World(centres, halves), CONFIG, three_d=True)
    # the ground (below floor_m = 1 m) is occupied; above it, away from the posts, free
    assert voxels.cells[:, :, 0].all() and not voxels.cells[40:60, 40:60, 1:].any()


def test_replan_walk_reveals_buildings_and_both_algorithms_agree():
    centres, halves = corner_posts(100)
    rng = np.random.default_rng(3)
    blocks = [[x, y, 10] for x in range(-80, 81, 20) for y in range(-80, 81, 20)
              if rng.random() < 0.5 and (x, y) != (-80, -80) and (x, y) != (80, 80)]
    world = World(centres + blocks, halves + [[4, 4, 10]] * len(blocks))
    hidden = world.ids[4::3]
    walk = replan_walk(world, hidden, np.array([-90, -90, 5.0]), np.array([90, 90, 5.0]),
                       PlannerConfig(grid=CONFIG), scan_radius_m=15.0)
    assert walk['reached_goal']
    assert walk['events'], 'the walk should discover hidden buildings'
    known = set(world.ids) - set(hidden)
    for event in walk['events']:
        assert event['costs_equal']
        assert event['changed_cells'] > 0
        known |= set(event['revealed_ids'])
        for algorithm in ('dstar_lite', 'astar'):
            # free of every building known by then (the others are still to be discovered)
            waypoints = np.array(event['results'][algorithm]['waypoints'])
            dense_free(world.only(sorted(known)), waypoints, CONFIG.margin_m, 5.0)
    table = event_table(walk)
    assert sum(table['dstar_lite']['allocations']) < sum(table['astar']['allocations'])
    discovered = [e['buildings_discovered'] for e in walk['events']]
    assert discovered == sorted(discovered) and discovered[-1] <= len(hidden)


def test_boxes_within_uses_the_distance_to_the_box():
    world = World([[10, 0, 5]], [[2, 2, 5]])
    assert boxes_within(world, np.array([0.0, 0.0, 5.0]), 8.0).tolist() == [0]
    assert boxes_within(world, np.array([0.0, 0.0, 5.0]), 7.9).tolist() == []


@pytest.mark.parametrize('algorithm', ['dstar_lite', 'astar'])
def test_the_first_and_last_legs_from_the_true_points_are_clear(algorithm):
    # margin 0; a post just beside the straight line from a start near its cell's corner
    centres, halves = corner_posts(30)
    centres.append([4.45, 0.45, 10])
    halves.append([0.45, 0.45, 10])
    world = World(centres, halves)
    config = GridConfig(resolution_m=1.0, margin_m=0.0, altitude_m=5.0)
    for start, goal in (([0.99, 0.01, 5], [10.5, 2.5, 5]), ([10.5, 2.5, 5], [0.99, 0.01, 5])):
        planner = CityPlanner(world, PlannerConfig(algorithm=algorithm, grid=config))
        result = planner.plan(start, goal)
        assert np.allclose(result.waypoints[0], start) and np.allclose(result.waypoints[-1], goal)
        for a, b in zip(result.waypoints[:-1], result.waypoints[1:], strict=True):
            t = np.linspace(0, 1, 2000)[:, None]
            assert not world.contains(a + t * (b - a), 0.0).any(), (a, b)


def test_a_second_plan_and_boxes_added_before_planning():
    centres, halves = corner_posts()
    planner = CityPlanner(World(centres, halves), PlannerConfig(grid=CONFIG))
    assert np.isclose(planner.plan([-40, 0, 5], [-20, 0, 5]).length_m, 20)
    assert np.isclose(planner.plan([-40, 0, 5], [40, 0, 5]).length_m, 80)  # a new goal
    planner.add_boxes([[-2, -58, 0]], [[2, 50, 20]])  # found before the next plan
    result = planner.plan([-40, 0, 5], [40, 0, 5])
    assert result.found and result.length_m > 100
    truth = World(centres + [[0, -4, 10]], halves + [[2, 54, 10]])
    dense_free(truth, result.waypoints, CONFIG.margin_m, 5.0)


def test_the_3d_grid_never_plans_above_its_ceiling():
    config = GridConfig(resolution_m=3.0, margin_m=2.0, ceiling_m=40.2)
    result = CityPlanner(wall_world(height=35.0), PlannerConfig(mode='grid3d', grid=config)) \
        .plan([-30, 0, 5], [30, 0, 5])
    assert result.found and result.path[:, 2].max() <= 40.2


def test_a_scan_radius_inside_the_margin_is_refused():
    with pytest.raises(ValueError, match='must exceed the margin plus a cell diagonal'):
        replan_walk(wall_world(), np.array([4]), np.array([-30.0, 0, 5]),
                    np.array([30.0, 0, 5]), PlannerConfig(grid=CONFIG), scan_radius_m=3.0)

"""A* and D* Lite: known optima, an independent Dijkstra oracle, and D* Lite's repairs equal a
fresh optimal search after every one of hundreds of random changes, in 2D and 3D."""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from quad_planning.grid import GridConfig, OccupancyGrid
from quad_planning.search import COST_SCALE, INF, AStar, DStarLite, GridGraph, make_planner

C1, C2, C3 = 1000, 1415, 1733  # ceil(1000 * sqrt(k)) per move of k axes at 1 m


def empty_grid(shape, cell=1.0, vertical=None):
    ndim = len(shape)
    size = [cell] * ndim
    if vertical is not None:
        size[-1] = vertical
    return OccupancyGrid(shape, np.zeros(ndim), np.array(size), GridConfig())


def oracle_costs(grid: OccupancyGrid, goal: tuple[int, ...], connectivity: int) -> np.ndarray:
    """Dijkstra (scipy, C) from ``goal`` over the same moves, written independently: a move is
    allowed when the target and every cell its segment touches are free."""
    free = grid.cells == 0
    shape = free.shape
    ids = np.arange(free.size).reshape(shape)
    padded = np.pad(free, 1, constant_values=False)

    def shifted(e):
        return padded[tuple(slice(1 + x, 1 + x + n) for x, n in zip(e, shape, strict=True))]

    rows, cols, costs = [], [], []
    for d in itertools.product((-1, 0, 1), repeat=free.ndim):
        k = sum(map(abs, d))
        if k == 0 or (connectivity in (4, 6) and k > 1):
            continue
        ok = free.copy()
        for e in itertools.product(*[(0, x) for x in d]):
            ok &= shifted(e)  # every cell between, the target included
        src = ids[ok]
        dst = src + sum(x * s for x, s in zip(d, ids.strides, strict=True)) // ids.itemsize
        length = math.sqrt(sum((x * c) ** 2 for x, c in zip(d, grid.cell_size, strict=True)))
        rows.append(src)
        cols.append(dst)
        costs.append(np.full(len(src), math.ceil(COST_SCALE * length - 1e-9)))
    graph = coo_matrix((np.concatenate(costs), (np.concatenate(rows), np.concatenate(cols))),
                       shape=(free.size, free.size)).tocsr()
    return dijkstra(graph.T, indices=ids[goal]).reshape(shape)  # costs *to* the goal


def path_cost(grid: OccupancyGrid, cells: np.ndarray) -> int:
    total = 0
    for a, b in zip(cells[:-1], cells[1:], strict=True):
        step = b - a
        assert np.abs(step).max() == 1, f'not a grid move: {a} -> {b}'
        length = math.sqrt(float(((step * grid.cell_size) ** 2).sum()))
        total += math.ceil(COST_SCALE * length - 1e-9)
    return total


def assert_valid_path(grid, cells, start, goal):
    assert tuple(cells[0]) == start and tuple(cells[-1]) == goal
    for a, b in zip(cells[:-1], cells[1:], strict=True):
        for e in itertools.product(*[(0, x) for x in (b - a)]):
            assert not grid.cells[tuple(a + np.array(e))], f'move {a} -> {b} touches an obstacle'


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_known_optima_on_an_empty_grid(algorithm):
    grid = empty_grid((10, 10))
    planner = make_planner(algorithm, grid)
    assert planner.plan((0, 0), (9, 9)).cost == 9 * C2
    planner = make_planner(algorithm, grid)
    result = planner.plan((0, 0), (9, 3))
    assert result.cost == 3 * C2 + 6 * C1
    assert len(result.cells) == 10
    planner = make_planner(algorithm, grid, connectivity=4)
    assert planner.plan((0, 0), (9, 3)).cost == 12 * C1
    grid3 = empty_grid((6, 6, 6))
    assert make_planner(algorithm, grid3).plan((0, 0, 0), (5, 3, 1)).cost == C3 + 2 * C2 + 2 * C1
    assert make_planner(algorithm, grid3, 6).plan((0, 0, 0), (5, 3, 1)).cost == 9 * C1


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_a_wall_forces_the_known_detour(algorithm):
    # a wall on x = 5 from y = 0 to y = 7 on a 10 x 10 grid: go around its top end at y = 8
    grid = empty_grid((10, 10))
    grid.cells[5, 0:8] = 1
    result = make_planner(algorithm, grid).plan((0, 0), (9, 0))
    # the cheapest: diagonal up to (4, 4)... the exact optimum from the oracle
    assert result.cost == oracle_costs(grid, (9, 0), 8)[0, 0]
    assert_valid_path(grid, result.cells, (0, 0), (9, 0))
    assert path_cost(grid, result.cells) == result.cost
    assert all(c[1] >= 8 for c in result.cells if c[0] == 5)


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_diagonal_moves_never_cut_an_occupied_corner(algorithm):
    grid = empty_grid((3, 3))
    grid.cells[1, 0] = 1  # (0,0) -> (1,1) would touch its corner
    result = make_planner(algorithm, grid).plan((0, 0), (2, 2))
    assert tuple(result.cells[1]) == (0, 1)
    assert result.cost == 2 * C1 + C2
    grid.cells[0, 1] = 1  # now (0, 0) is closed in by two corners
    assert not make_planner(algorithm, grid).plan((0, 0), (2, 2)).found


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_start_goal_and_no_path_are_reported(algorithm):
    grid = empty_grid((5, 5))
    grid.cells[2, :] = 1
    assert make_planner(algorithm, grid).plan((0, 0), (4, 4)).reason == 'no path'
    assert 'start cell (2, 1) is occupied' in make_planner(algorithm, grid).plan(
        (2, 1), (4, 4)).reason
    assert 'goal cell (2, 3) is occupied' in make_planner(algorithm, grid).plan(
        (0, 0), (2, 3)).reason
    assert 'outside the grid' in make_planner(algorithm, grid).plan((0, 0), (5, 0)).reason


@pytest.mark.parametrize('shape, connectivity, vertical', [
    ((9, 9), 8, None), ((9, 9), 4, None), ((5, 5, 5), 26, None), ((5, 5, 5), 6, None),
    ((5, 5, 5), 26, 2.5), ((5, 5, 5), 6, 0.5),
])
def test_heuristics_are_consistent_and_tables_match(shape, connectivity, vertical):
    grid = empty_grid(shape, vertical=vertical)
    graph = GridGraph(grid, connectivity)
    cells = list(itertools.product(*map(range, shape)))
    target = grid.flat(cells[len(cells) // 3])
    h = graph.heuristic(target)
    table = graph.heuristic_table(target)
    exact = oracle_costs(grid, grid.unflat(target), connectivity)
    for cell in cells:
        s = grid.flat(cell)
        assert table[s] == h(s)
        assert h(s) <= exact[cell]  # admissible
        for bit, d, c in graph.moves:
            if graph.mask[s] & bit:
                assert h(s) <= c + h(s + d)  # consistent
    if vertical is None and connectivity in (8, 26):  # exact on an empty isotropic grid
        assert all(h(grid.flat(cell)) == exact[cell] for cell in cells)


def _random_grid(rng, shape, density):
    grid = empty_grid(shape)
    grid.cells[...] = rng.random(shape) < density
    return grid


def _free_cell(rng, grid):
    free = np.argwhere(grid.cells == 0)
    return tuple(int(v) for v in free[rng.integers(len(free))])


@pytest.mark.parametrize('seed', range(3))
def test_astar_and_dstar_lite_equal_the_oracle_on_random_grids(seed):
    rng = np.random.default_rng(seed)
    for shape in ((24, 24), (8, 8, 6)):
        grid = _random_grid(rng, shape, 0.25)
        start, goal = _free_cell(rng, grid), _free_cell(rng, grid)
        exact = oracle_costs(grid, goal, 8 if len(shape) == 2 else 26)[start]
        for algorithm in ('astar', 'dstar_lite'):
            result = make_planner(algorithm, grid).plan(start, goal)
            if np.isinf(exact):
                assert not result.found
            else:
                assert result.cost == exact
                assert path_cost(grid, result.cells) == result.cost
                assert_valid_path(grid, result.cells, start, goal)


def _run_events(seed: int, shape: tuple[int, ...], events: int) -> int:
    """Walk a vehicle along its D* Lite path while obstacles appear (on the path, next to the
    vehicle, anywhere); after every event D* Lite's cost must equal a fresh A* search's and the
    oracle's. A new episode (grid, start, goal) begins when one ends. Returns events checked."""
    rng = np.random.default_rng(seed)
    connectivity = 8 if len(shape) == 2 else 26
    checked = 0
    while checked < events:
        grid = _random_grid(rng, shape, 0.12)
        start, goal = _free_cell(rng, grid), _free_cell(rng, grid)
        dstar = DStarLite(grid)
        result = dstar.plan(start, goal)
        while result.found and checked < events:
            # move one to three steps along the current path
            steps = min(int(rng.integers(1, 4)), len(result.cells) - 1)
            position = tuple(int(v) for v in result.cells[steps])
            if position == goal:
                break
            # new obstacles: on the remaining path, right next to the vehicle, and at random
            candidates = [tuple(int(v) for v in c) for c in result.cells[steps + 1: steps + 6]]
            candidates += [tuple(int(v) for v in np.clip(np.array(position) + d, 0,
                                                         np.array(shape) - 1))
                           for d in itertools.product((-1, 0, 1), repeat=len(shape)) if any(d)]
            candidates += [tuple(int(v) for v in rng.integers(0, shape)) for _ in range(3)]
            picks = rng.choice(len(candidates), size=int(rng.integers(1, 5)), replace=False)
            chosen = {candidates[i] for i in picks}
            if rng.random() < 0.3:  # a whole blob, like an inflated building, across the path
                centre = np.array(candidates[0])
                chosen |= {tuple(int(v) for v in np.clip(centre + d, 0, np.array(shape) - 1))
                           for d in itertools.product((-1, 0, 1), repeat=len(shape))}
            chosen = sorted(chosen - {position, goal})
            chosen = [c for c in chosen if not grid.cells[c]]
            for c in chosen:
                grid.cells[c] = 1
            changed = np.array(chosen, dtype=np.int64).reshape(-1, len(shape))
            result = dstar.replan(position, changed)
            fresh = AStar(grid).plan(position, goal)
            exact = oracle_costs(grid, goal, connectivity)[position]
            assert result.found == fresh.found == (not np.isinf(exact)), f'seed {seed}'
            if result.found:
                assert result.cost == fresh.cost == exact, f'seed {seed}, event {checked}'
                assert path_cost(grid, result.cells) == result.cost
                assert_valid_path(grid, result.cells, position, goal)
            checked += 1
    return checked


def test_dstar_lite_repairs_stay_optimal_after_hundreds_of_random_events_2d():
    assert sum(_run_events(seed, (30, 30), 80) for seed in range(6)) == 480


def test_dstar_lite_repairs_stay_optimal_after_hundreds_of_random_events_3d():
    assert sum(_run_events(seed, (10, 10, 6), 80) for seed in range(100, 106)) == 480


def test_repairs_near_the_vehicle_touch_far_fewer_states_than_a_fresh_search():
    # a cluttered 150 x 150 grid; obstacles appear on the path a few cells ahead of the vehicle
    rng = np.random.default_rng(7)
    grid = _random_grid(rng, (150, 150), 0.2)
    start, goal = (5, 5), (144, 144)
    grid.cells[start] = grid.cells[goal] = 0
    dstar, astar = DStarLite(grid), AStar(grid)
    result = dstar.plan(start, goal)
    assert result.cost == astar.plan(start, goal).cost
    ratios_expanded, ratios_allocated = [], []
    for _ in range(10):
        position = tuple(int(v) for v in result.cells[3])
        ahead = [tuple(int(v) for v in c) for c in result.cells[6:8]]
        for c in ahead:
            grid.cells[c] = 1
        result = dstar.replan(position, np.array(ahead))
        fresh = astar.replan(position, np.array(ahead))
        assert result.cost == fresh.cost < INF
        assert result.stats.changed_cells == 2
        ratios_expanded.append(result.stats.expansions / fresh.stats.expansions)
        ratios_allocated.append(result.stats.allocations / fresh.stats.allocations)
    assert np.median(ratios_expanded) < 0.25
    assert np.median(ratios_allocated) < 0.1


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_a_second_plan_forgets_the_first_goal(algorithm):
    grid = empty_grid((10, 10))
    planner = make_planner(algorithm, grid)
    assert planner.plan((0, 0), (9, 0)).cost == 9 * C1
    assert planner.plan((0, 0), (9, 9)).cost == 9 * C2
    assert planner.plan((0, 0), (2, 0)).cost == 2 * C1


@pytest.mark.parametrize('algorithm', ['astar', 'dstar_lite'])
def test_cells_changed_before_a_plan_are_respected(algorithm):
    grid = empty_grid((12, 12))
    planner = make_planner(algorithm, grid)
    wall = np.array([(6, y) for y in range(0, 11)])
    for c in wall:
        grid.cells[tuple(c)] = 1
    result = planner.plan((0, 0), (11, 0), wall)
    assert result.cost == oracle_costs(grid, (11, 0), 8)[0, 0]
    assert_valid_path(grid, result.cells, (0, 0), (11, 0))


def test_changes_reported_while_the_start_is_off_the_grid_are_not_lost():
    grid = empty_grid((12, 12))
    dstar = DStarLite(grid)
    assert dstar.plan((0, 5), (11, 5)).found
    wall = np.array([(6, y) for y in range(0, 11)])
    for c in wall:
        grid.cells[tuple(c)] = 1
    assert not dstar.replan((-1, 5), wall).found  # the vehicle is off the grid for a moment
    back = dstar.replan((1, 5), np.zeros((0, 2), dtype=np.int64))
    assert back.cost == AStar(grid).plan((1, 5), (11, 5)).cost
    assert_valid_path(grid, back.cells, (1, 5), (11, 5))

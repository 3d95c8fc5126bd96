"""Path pruning: collinear points dropped, shortcuts that never touch an occupied cell."""
from __future__ import annotations

import numpy as np
import pytest

from quad_planning.grid import GridConfig, OccupancyGrid
from quad_planning.pruning import (
    collinear_prune,
    path_length,
    prune_path,
    segment_free,
    shortcut,
    supercover,
)
from quad_planning.search import AStar


def grid_of(occupied: np.ndarray) -> OccupancyGrid:
    grid = OccupancyGrid(occupied.shape, np.zeros(occupied.ndim), np.ones(occupied.ndim),
                         GridConfig())
    grid.cells[...] = occupied
    return grid


def independent_segment_free(grid: OccupancyGrid, a, b) -> bool:
    """Dense sampling along the segment, each sample nudged by +-1e-7 on every axis, so a
    sample on a cell corner or edge lands in every cell around it."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.linspace(0.0, 1.0, int(np.abs(b - a).max() * 200) + 2)
    points = a + t[:, None] * (b - a)
    ndim = len(a)
    nudges = np.array(np.meshgrid(*[[-1e-7, 1e-7]] * ndim)).reshape(ndim, -1).T
    cells = np.floor((points[:, None, :] + nudges[None]).reshape(-1, ndim)).astype(int)
    inside = ((cells >= 0) & (cells < np.array(grid.shape))).all(axis=1)
    if not inside.all():
        return False
    return not grid.cells[tuple(cells.T)].any()


def test_collinear_points_are_dropped():
    cells = np.array([[0, 0], [1, 0], [2, 0], [3, 1], [4, 2], [4, 3], [4, 4]])
    assert collinear_prune(cells).tolist() == [[0, 0], [2, 0], [4, 2], [4, 4]]
    cells3 = np.array([[0, 0, 0], [1, 1, 1], [2, 2, 2], [2, 2, 3]])
    assert collinear_prune(cells3).tolist() == [[0, 0, 0], [2, 2, 2], [2, 2, 3]]
    assert collinear_prune(np.array([[0, 0], [1, 0], [0, 0]])).tolist() == \
        [[0, 0], [1, 0], [0, 0]]  # a reversal is kept


@pytest.mark.parametrize('a, b, expected', [
    ((0.5, 0.5), (1.5, 1.5), {(0, 0), (0, 1), (1, 0), (1, 1)}),  # through a corner
    ((0.5, 0.5), (3.5, 0.5), {(0, 0), (1, 0), (2, 0), (3, 0)}),
    ((0.5, 0.5), (2.5, 1.5), {(0, 0), (1, 0), (1, 1), (2, 1)}),  # along an edge at (1.5, 1)
    ((0.2, 0.1), (2.9, 1.3), {(0, 0), (1, 0), (2, 0), (2, 1)}),
])
def test_supercover_cells(a, b, expected):
    assert {tuple(c) for c in supercover(np.array(a), np.array(b))} == expected


def test_supercover_in_3d_includes_every_cell_around_a_vertex():
    cells = {tuple(c) for c in supercover(np.array([0.5] * 3), np.array([1.5] * 3))}
    assert len(cells) == 8


def test_no_shortcut_through_a_diagonal_corner():
    occupied = np.zeros((3, 3), dtype=bool)
    occupied[1, 0] = True
    grid = grid_of(occupied)
    assert not segment_free(grid, np.array([0.5, 0.5]), np.array([1.5, 1.5]))
    assert not segment_free(grid, np.array([0.5, 0.5]), np.array([2.5, 0.5]))
    assert segment_free(grid, np.array([0.5, 1.5]), np.array([2.5, 2.5]))
    path = np.array([[0, 0], [0, 1], [1, 1], [2, 1]])
    assert shortcut(grid, path).tolist() == [[0, 0], [0, 1], [2, 1]]


@pytest.mark.parametrize('seed', range(6))
@pytest.mark.parametrize('shape', [(60, 60), (16, 16, 8)])
def test_pruned_paths_stay_free_and_short(seed, shape):
    rng = np.random.default_rng(seed)
    occupied = rng.random(shape) < 0.2
    start, goal = (0,) * len(shape), tuple(s - 1 for s in shape)
    occupied[(slice(0, 3),) * len(shape)] = False  # room around the start and the goal
    occupied[(slice(-3, None),) * len(shape)] = False
    grid = grid_of(occupied)
    result = AStar(grid).plan(start, goal)
    assert result.found, f'seed {seed}: the test grid has no path'
    pruned = prune_path(grid, result.cells)
    assert tuple(pruned[0]) == start and tuple(pruned[-1]) == goal
    assert len(pruned) < len(result.cells)
    for a, b in zip(pruned[:-1], pruned[1:], strict=True):
        assert independent_segment_free(grid, a + 0.5, b + 0.5), (a, b)
    assert path_length(pruned) <= path_length(result.cells) + 1e-9

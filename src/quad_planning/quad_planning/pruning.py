"""Fewer waypoints: collinearity pruning and line-of-sight shortcutting (ROS-free).

Line of sight is checked on the grid with a supercover traversal (a conservative Bresenham, in
2D and 3D): every cell the segment touches, and where it passes exactly through a cell corner or
edge, every cell around that corner or edge. So a shortcut never passes through an occupied cell,
diagonal corners included; this is the same rule the search applies to its diagonal moves.
"""
from __future__ import annotations

import itertools

import numpy as np

from quad_planning.grid import OccupancyGrid

#: Tolerance for "exactly on a grid line" in cell units.
_EPS = 1e-9


def collinear_prune(cells: np.ndarray) -> np.ndarray:
    """Drop every point that lies on the straight line between its neighbours (same direction).

    ``cells`` (K, ndim) integer cells (or points); returns the kept rows, ends always kept.
    """
    cells = np.asarray(cells)
    if len(cells) < 3:
        return cells.copy()
    a, b = cells[1:-1] - cells[:-2], cells[2:] - cells[1:-1]
    if cells.shape[1] == 2:
        cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        collinear = cross == 0
    else:
        collinear = (np.cross(a, b) == 0).all(axis=1)
    collinear &= (a * b).sum(axis=1) > 0  # same direction, not a reversal
    keep = np.concatenate([[True], ~collinear, [True]])
    return cells[keep]


def supercover(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cells touched by the segment from ``a`` to ``b`` (continuous cell coordinates: cell i
    spans [i, i + 1)); shape (K, ndim), unique, unordered."""
    return np.unique(_touched(a, b), axis=0)


def _touched(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The supercover's cells, some more than once (an occupancy check needs no unique)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    delta = b - a
    ts = [np.array([0.0, 1.0])]
    for k in range(len(a)):
        if abs(delta[k]) > _EPS:
            lo, hi = sorted((a[k], b[k]))
            planes = np.arange(np.ceil(lo - _EPS), np.floor(hi + _EPS) + 1)
            ts.append((planes - a[k]) / delta[k])
    t = np.unique(np.clip(np.concatenate(ts), 0.0, 1.0))
    # inside each piece between crossings the segment stays in one cell
    mids = (t[:-1] + t[1:]) / 2.0 if len(t) > 1 else t
    cells = [np.floor(a + mids[:, None] * delta).astype(np.int64)]
    # at each crossing point, every cell around it (both sides of each grid line it is on)
    points = a + t[:, None] * delta
    on_line = np.abs(points - np.round(points)) < _EPS
    base = np.floor(points + _EPS).astype(np.int64)
    for combo in itertools.product((0, 1), repeat=len(a)):
        step = np.array(combo)
        cells.append(base - (on_line & (step == 1)))
    return np.concatenate(cells)


def segment_free(grid: OccupancyGrid, a: np.ndarray, b: np.ndarray) -> bool:
    """Whether the segment between two points in cell coordinates touches no occupied cell
    (cells outside the grid count as occupied)."""
    cells = _touched(a, b)
    shape = np.array(grid.shape)
    if (cells < 0).any() or (cells >= shape).any():
        return False
    return not grid.cells[tuple(cells.T)].any()


def shortcut(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    """Greedy line-of-sight shortcutting of a free path of cells: from each kept point, go to
    the farthest later point still in sight (checked point by point forward). Returns the kept
    cells, ends included; every segment between them is free."""
    cells = np.asarray(cells)
    if len(cells) < 3:
        return cells.copy()
    centres = cells + 0.5
    kept = [0]
    i = 0
    while i < len(cells) - 1:
        j = i + 1
        while j + 1 < len(cells) and segment_free(grid, centres[i], centres[j + 1]):
            j += 1
        kept.append(j)
        i = j
    return cells[kept]


def prune_path(grid: OccupancyGrid, cells: np.ndarray) -> np.ndarray:
    """Collinear points removed, then line-of-sight shortcuts: the waypoints to fly."""
    return shortcut(grid, collinear_prune(cells))


def path_length(points: np.ndarray) -> float:
    """Length of a polyline [same units as the points]."""
    points = np.asarray(points, dtype=float)
    return float(np.linalg.norm(np.diff(points, axis=0), axis=1).sum()) if len(points) else 0.0

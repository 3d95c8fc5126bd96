"""Occupancy grids of the city at a flight altitude (2D) and as voxels (3D), ROS-free.

One storage per grid: a padded ``bytearray`` (1 = occupied) with a border of occupied cells,
so searches need no bounds checks, and numpy views of it for vectorized work. Cells are indexed
``[ix, iy]`` or ``[ix, iy, iz]`` with x east, y north, z up; cell ``i`` along an axis covers
``[origin + i * res, origin + (i + 1) * res)``.

FCND ``create_grid`` semantics in 2D: a box is an obstacle when ``top + margin > altitude``, and
it marks every cell that its footprint grown by the margin touches (boundaries included).
In 3D a voxel is occupied when the box grown by the margin on every side (up included)
touches it, voxels centred at or below ``floor_m`` are occupied too (the ground), and the grid
holds only whole voxels below ``ceiling_m``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quad_common.config_field import config_field, require, validate
from quad_common.world import World, grid_origin


@dataclass(frozen=True)
class GridConfig:
    """How a world becomes a grid."""

    resolution_m: float = config_field(1.0, 'm', 'horizontal cell size', gt=0.0)
    margin_m: float = config_field(
        5.0, 'm', 'safety distance added around every box on every side', ge=0.0)
    altitude_m: float = config_field(5.0, 'm above ground', 'flight altitude of the 2D grid',
                                     ge=0.0)
    vertical_resolution_m: float | None = config_field(
        None, 'm', 'vertical voxel size of the 3D grid; None: the horizontal resolution', gt=0.0,
        optional=True)
    ceiling_m: float = config_field(
        40.0, 'm above ground', 'top of the 3D grid: the vehicle never plans above it', gt=0.0)
    floor_m: float = config_field(
        1.0, 'm above ground', 'voxels whose centre is at or below this height are occupied in '
        '3D (the ground); below ceiling_m', ge=0.0)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'floor_m', self.floor_m < self.ceiling_m,
                f'below ceiling_m ({self.ceiling_m}) [m]')

    @property
    def vertical_m(self) -> float:
        """Vertical voxel size [m]."""
        return self.vertical_resolution_m or self.resolution_m


class OccupancyGrid:
    """A 2D or 3D occupancy grid; see the module docstring."""

    def __init__(self, shape: tuple[int, ...], origin: np.ndarray, cell_size: np.ndarray,
                 config: GridConfig) -> None:
        if len(shape) not in (2, 3) or min(shape) < 1:
            raise ValueError(f'grid: bad shape {shape}')
        self.shape = tuple(int(s) for s in shape)
        self.ndim = len(self.shape)
        self.origin = np.asarray(origin, dtype=float)
        """World coordinates of cell (0, ...)'s lower corner [m; map ENU]."""
        self.cell_size = np.asarray(cell_size, dtype=float)
        """Cell size along each axis [m]."""
        self.config = config
        self.padded_shape = tuple(s + 2 for s in self.shape)
        self.buffer = bytearray(int(np.prod(self.padded_shape)))
        """Padded storage, 1 = occupied; the border is occupied."""
        padded = np.frombuffer(self.buffer, dtype=np.uint8).reshape(self.padded_shape)
        padded[...] = 1
        inner = tuple(slice(1, -1) for _ in self.shape)
        self.cells = padded[inner]
        """View of the cells without the border, 1 = occupied, shape ``shape``."""
        self.cells[...] = 0
        self._padded = padded
        self.strides = tuple(int(np.prod(self.padded_shape[i + 1:])) for i in range(self.ndim))
        """Flat-index step per axis in the padded storage."""

    # -- construction -------------------------------------------------------------------------
    @classmethod
    def for_world(cls, world: World, config: GridConfig, three_d: bool) -> OccupancyGrid:
        """The 2D grid at ``config.altitude_m`` or the 3D voxel grid of ``world``."""
        _, hi = world.bounds()
        res = config.resolution_m
        origin_xy = grid_origin(world, res)
        size_xy = np.maximum(np.ceil((hi[:2] - origin_xy) / res).astype(int), 1)
        if three_d:
            # whole voxels below the ceiling only: nothing is planned above it
            nz = max(int(math.floor(config.ceiling_m / config.vertical_m + 1e-9)), 1)
            grid = cls((*size_xy, nz), np.array([*origin_xy, 0.0]),
                       np.array([res, res, config.vertical_m]), config)
            # the ground: voxels whose centre is at or below floor_m
            floor_cells = int(math.floor(config.floor_m / config.vertical_m + 0.5 + 1e-9))
            grid.cells[:, :, :floor_cells] = 1
        else:
            grid = cls(tuple(size_xy), origin_xy, np.array([res, res]), config)
        grid.add_boxes(world.lower, world.upper)
        return grid

    # -- coordinates --------------------------------------------------------------------------
    def world_to_cell(self, point: np.ndarray) -> tuple[int, ...]:
        """The cell holding ``point`` [m; map ENU] (only its first ``ndim`` coordinates)."""
        p = np.asarray(point, dtype=float)[:self.ndim]
        return tuple(int(i) for i in np.floor((p - self.origin) / self.cell_size))

    def cell_to_world(self, cells: np.ndarray) -> np.ndarray:
        """Centres of cells [m; map ENU]: shape (K, ndim) for (K, ndim) cells."""
        return self.origin + (np.asarray(cells, dtype=float) + 0.5) * self.cell_size

    def in_bounds(self, cell: tuple[int, ...]) -> bool:
        """Whether the cell is inside the grid."""
        return all(0 <= c < s for c, s in zip(cell, self.shape, strict=True))

    def is_occupied(self, cell: tuple[int, ...]) -> bool:
        """Whether an in-bounds cell is occupied (out of bounds counts as occupied)."""
        return not self.in_bounds(cell) or bool(self.cells[cell])

    def flat(self, cell: tuple[int, ...]) -> int:
        """Flat index in the padded storage of an in-bounds cell."""
        return sum((c + 1) * s for c, s in zip(cell, self.strides, strict=True))

    def unflat(self, index: int) -> tuple[int, ...]:
        """The cell of a flat padded index."""
        out = []
        for stride in self.strides:
            q, index = divmod(index, stride)
            out.append(q - 1)
        return tuple(out)

    # -- updates ------------------------------------------------------------------------------
    def _box_ranges(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inclusive cell index ranges touched by boxes grown by the margin, per axis."""
        m = self.config.margin_m
        lo = np.floor((lower[:, :self.ndim] - m - self.origin) / self.cell_size).astype(int)
        hi = np.floor((upper[:, :self.ndim] + m - self.origin) / self.cell_size).astype(int)
        return np.maximum(lo, 0), np.minimum(hi, np.array(self.shape) - 1)

    def add_boxes(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Mark the cells of boxes (corners [m; map ENU], shape (N, 3)); return the cells that
        were free and are now occupied, shape (K, ndim)."""
        lower = np.asarray(lower, dtype=float).reshape(-1, 3)
        upper = np.asarray(upper, dtype=float).reshape(-1, 3)
        if self.ndim == 2:  # FCND: an obstacle only if it reaches the altitude (with margin)
            keep = upper[:, 2] + self.config.margin_m > self.config.altitude_m
            lower, upper = lower[keep], upper[keep]
        lo, hi = self._box_ranges(lower, upper)
        valid = (lo <= hi).all(axis=1)
        changed = [np.zeros((0, self.ndim), dtype=np.int64)]
        for a, b in zip(lo[valid], hi[valid], strict=True):
            region = self.cells[tuple(slice(i, j + 1) for i, j in zip(a, b, strict=True))]
            free = np.argwhere(region == 0)
            if len(free):
                changed.append(free + a)
                region[...] = 1
        return np.concatenate(changed)

    def add_cells(self, cells: np.ndarray) -> np.ndarray:
        """Mark cells occupied as given (no margin); out-of-grid cells are ignored. Returns
        the cells that were free, shape (K, ndim), each once."""
        cells = np.asarray(cells, dtype=np.int64).reshape(-1, self.ndim)
        inside = ((cells >= 0) & (cells < np.array(self.shape))).all(axis=1)
        cells = np.unique(cells[inside], axis=0)
        free = cells[self.cells[tuple(cells.T)] == 0] if len(cells) else cells
        self.cells[tuple(free.T)] = 1
        return free

    def add_points(self, points: np.ndarray) -> np.ndarray:
        """Mark what a sensor found occupied: each point [m; map ENU] as a zero-size box (grown
        by the margin, and in 2D only if it reaches the altitude); return the newly occupied
        cells, shape (K, ndim)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        return self.add_boxes(points, points)

    def occupied_flat(self) -> int:
        """Number of occupied cells (without the border)."""
        return int(self.cells.sum())

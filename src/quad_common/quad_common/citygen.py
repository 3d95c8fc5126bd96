"""A seeded procedural city of boxes like FCND's San Francisco map, ROS-free.

Layout, in the ``map`` frame (ENU) [m]: streets run east-west and north-south, centred on the
lines ``x = k * pitch`` and ``y = k * pitch`` (``pitch = block_m + street_width_m``), so the
origin is a crossing and every street is a straight corridor from one edge of the city to the
other. Between the streets lie square blocks; some are left open (squares, parks). A block is cut
into rectangular lots, sometimes with an alley between them; a lot holds one building or stays
empty. A building is a footprint (its lot less a setback) tiled by boxes of
``2 * box_half_size_m[1]`` metres (narrower ones at its north and east ends), like the 10 x 10 m
boxes of FCND's file, all of the building's height.

Heights: low buildings of 3-8 m (a drone flies over them at 10-15 m), towers of 100-200 m (more
likely near the downtown centre), and in between a truncated lognormal. Every length is whole
metres, so the boxes sit on the 1 m planning grid and the map file holds short exact numbers.

Every random draw comes from ``np.random.default_rng(config.seed)`` in a fixed order: the same
config gives the same city, box for box.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from quad_common.config_field import config_field, require, validate
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG, World

#: FCND's colliders.csv spans east -444..476 m and north -315..605 m, a 921 x 921 m grid
#: (docs/references.md, "FCND map and grid"): the default city covers east -444..477 and north
#: -315..606, and other sizes keep the origin at the same fractions of the extent.
FCND_SW_CORNER_M = (-444, -315)
FCND_SIZE_M = (921, 921)

@dataclass(frozen=True)
class CityConfig:
    """Parameters of :func:`generate_city`; lengths [m] in the ``map`` frame (ENU)."""

    seed: int = config_field(0, '1', 'seed of np.random.default_rng', integer=True, ge=0)
    size_m: tuple[int, int] = config_field(
        FCND_SIZE_M, 'm', 'extent of the city along east and north', integer=True, gt=0)
    sw_corner_m: tuple[int, int] | None = config_field(
        None, 'm', "south-west corner (east, north); None: where FCND's map has it, "
        'scaled to size_m (east -444, north -315 for the default size). The origin must lie '
        'inside', length=2, integer=True, optional=True)
    block_m: int = config_field(
        60, 'm', 'side of a full block between two streets (at least the smallest lot)',
        integer=True)
    street_width_m: int = config_field(
        20, 'm', 'width of every street; > 2 * 5 m margin + 1 m leaves a flyable corridor',
        integer=True, gt=0)
    lot_size_m: tuple[int, int] = config_field(
        (12, 36), 'm', 'smallest and largest side of a lot; blocks are cut until lots fit',
        integer=True)
    alley_probability: float = config_field(
        0.3, '1', 'chance that a cut through a block leaves an alley', ge=0.0, le=1.0)
    alley_width_m: tuple[int, int] = config_field(
        (2, 4), 'm', 'smallest and largest alley width', integer=True, gt=0)
    setback_max_m: int = config_field(
        4, 'm', "largest setback of a building from its lot's edges (drawn 0..max per "
        'lot)', integer=True, ge=0)
    box_half_size_m: tuple[float, float] = config_field(
        (1.0, 5.0), 'm', 'smallest and largest half size of a box along east and north', gt=0.0)
    height_median_m: float = config_field(
        18.0, 'm', "median of the lognormal of the ordinary buildings' heights", gt=0.0)
    height_sigma: float = config_field(
        0.55, '1', 'standard deviation of the log of those heights', gt=0.0)
    low_fraction: float = config_field(
        0.15, '1', 'share of buildings that are low (low_height_m)', ge=0.0, le=1.0)
    low_height_m: tuple[int, int] = config_field(
        (3, 8), 'm', 'height range of low buildings; ordinary ones are taller',
        integer=True, gt=0)
    tower_fraction: float = config_field(
        0.02, '1', 'share of buildings that are towers (tower_height_m), on average over the '
        'city', ge=0.0, le=1.0)
    tower_height_m: tuple[int, int] = config_field(
        (100, 200), 'm', 'height range of towers; ordinary buildings are lower',
        integer=True)
    downtown_center_m: tuple[float, float] = config_field(
        (100.0, 150.0), 'm; map', 'where towers cluster (east, north)')
    downtown_radius_m: float = config_field(
        250.0, 'm', "scale of the tower cluster: a tower's odds fall as exp(-(d / radius)^2)",
        gt=0.0)
    open_block_fraction: float = config_field(
        0.08, '1', 'share of blocks left open (squares, parks)', ge=0.0, le=1.0)
    empty_lot_fraction: float = config_field(
        0.12, '1', 'share of lots left without a building (yards, parking)', ge=0.0, le=1.0)
    origin_free_m: float = config_field(
        30.0, 'm', 'side of the square centred on the origin that no building touches (below '
        'the smaller side of the city)', ge=0.0)
    lat0_deg: float = config_field(DEFAULT_LAT0_DEG, 'deg',
                                   'geodetic latitude of the map origin', ge=-90.0, le=90.0)
    lon0_deg: float = config_field(DEFAULT_LON0_DEG, 'deg',
                                   'geodetic longitude of the map origin', ge=-180.0, le=180.0)

    def __post_init__(self) -> None:
        validate(self)
        self._check_geometry()
        self._check_heights()

    def _check_geometry(self) -> None:
        corner = self.sw_corner()
        require(self, 'sw_corner_m',
                all(c <= 0 <= c + s for c, s in zip(corner, self.size_m, strict=True)),
                f'a corner that keeps the origin inside the city of size_m {self.size_m} [m]')
        lo_half, hi_half = self.box_half_size_m
        require(self, 'box_half_size_m', lo_half <= hi_half, 'min <= max [m]')
        tile_min, tile_max = self.tile_range_m()
        require(self, 'box_half_size_m', tile_max >= 2 * tile_min,
                f'a largest half size at least twice the smallest: whole-metre tiles of '
                f'{tile_min}-{tile_max} m cannot cover every length [m]')
        lot_min, lot_max = self.lot_size_m
        require(self, 'lot_size_m', tile_min <= lot_min <= lot_max,
                f'{tile_min} (2 x the smallest box half size) <= min <= max [m]')
        alley_min, alley_max = self.alley_width_m
        require(self, 'alley_width_m', alley_min <= alley_max, 'min <= max [m]')
        require(self, 'lot_size_m', lot_max >= 2 * lot_min + alley_max,
                'a largest lot at least two of the smallest plus the widest alley, so that a '
                'long lot can be cut [m]')
        require(self, 'block_m', self.block_m >= lot_min, f'>= the smallest lot {lot_min} [m]')
        require(self, 'setback_max_m', lot_min - 2 * self.setback_max_m >= tile_min,
                f'in [0, {(lot_min - tile_min) // 2}] so that the smallest lot keeps a '
                'building [m]')
        require(self, 'origin_free_m', self.origin_free_m < min(self.size_m),
                f'in [0, {min(self.size_m)}) [m]')

    def _check_heights(self) -> None:
        low_max = self.low_height_m[1]
        tower_min, tower_max = self.tower_height_m
        require(self, 'low_height_m', self.low_height_m[0] <= low_max, 'min <= max [m]')
        require(self, 'tower_height_m', low_max + 1 < tower_min <= tower_max,
                f'min <= max with min > {low_max + 1} (room for ordinary heights above the low '
                'ones) [m]')
        require(self, 'tower_fraction', self.low_fraction + self.tower_fraction <= 1.0,
                f'at most 1 - low_fraction ({self.low_fraction}): the two shares add up to at '
                'most 1 [1]')

    def sw_corner(self) -> tuple[int, int]:
        """The south-west corner (east, north) actually used [m; map]."""
        if self.sw_corner_m is not None:
            return self.sw_corner_m  # type: ignore[return-value]
        return tuple(round(c * s / f) for c, s, f in  # type: ignore[return-value]
                     zip(FCND_SW_CORNER_M, self.size_m, FCND_SIZE_M, strict=True))

    def pitch_m(self) -> int:
        """Distance between the centre lines of neighbouring parallel streets [m]."""
        return self.block_m + self.street_width_m

    def tile_range_m(self) -> tuple[int, int]:
        """Smallest and largest whole-metre box side along east and north [m]."""
        lo_half, hi_half = self.box_half_size_m
        return math.ceil(2 * lo_half), math.floor(2 * hi_half)

    def street_spans(self, axis: int) -> list[tuple[int, int]]:
        """(start, end) of the streets crossing ``axis`` (0 east, 1 north) [m], each of the full
        width and inside the city (a street cut by the city's edge is left out; the strip is
        treated as a block).

        Streets crossing the east axis run north-south; their spans are east coordinates.
        """
        lo = self.sw_corner()[axis]
        hi = lo + self.size_m[axis]
        pitch, width = self.pitch_m(), self.street_width_m
        starts = (k * pitch - width // 2 for k in range(math.floor(lo / pitch) - 1,
                                                         math.ceil(hi / pitch) + 2))
        return [(start, start + width) for start in starts if lo <= start and start + width <= hi]

    def block_spans(self, axis: int) -> list[tuple[int, int]]:
        """(start, end) of the gaps between streets along ``axis`` (0 east, 1 north) [m]."""
        edge = self.sw_corner()[axis]
        spans = []
        for start, end in self.street_spans(axis) + [(edge + self.size_m[axis],) * 2]:
            if start > edge:
                spans.append((edge, start))
            edge = max(edge, end)
        return spans


def _cut_block(rng: np.random.Generator, block: tuple[int, int, int, int],
               config: CityConfig) -> list[tuple[int, int, int, int]]:
    """Cut a block (east, north, width, depth) [m] into lots of at most ``lot_size_m[1]``."""
    lot_min, lot_max = config.lot_size_m
    alley_min, alley_max = config.alley_width_m
    lots, todo = [], [block]
    while todo:
        x, y, w, h = todo.pop()
        axis = 0 if w >= h else 1
        length = (w, h)[axis]
        if length <= lot_max:
            lots.append((x, y, w, h))
            continue
        alley = (int(rng.integers(alley_min, alley_max + 1))
                 if rng.random() < config.alley_probability else 0)
        cut = int(rng.integers(lot_min, length - lot_min - alley + 1))
        rest = length - cut - alley
        if axis == 0:
            todo += [(x + cut + alley, y, rest, h), (x, y, cut, h)]
        else:
            todo += [(x, y + cut + alley, w, rest), (x, y, w, cut)]
    return lots


def _lots(rng: np.random.Generator, config: CityConfig) -> np.ndarray:
    """Every lot of the city as rows (east, north, width, depth) [m], block by block."""
    lot_min = config.lot_size_m[0]
    lots: list[tuple[int, int, int, int]] = []
    for north0, north1 in config.block_spans(1):
        for east0, east1 in config.block_spans(0):
            is_open = rng.random() < config.open_block_fraction  # drawn for every block
            if is_open or min(east1 - east0, north1 - north0) < lot_min:
                continue
            lots += _cut_block(rng, (east0, north0, east1 - east0, north1 - north0), config)
    return np.array(lots, dtype=np.int64).reshape(-1, 4)


def _heights(rng: np.random.Generator, lots: np.ndarray, config: CityConfig) -> np.ndarray:
    """A whole-metre height per lot [m]: low, tower (near downtown) or truncated lognormal."""
    count = len(lots)
    centre = lots[:, :2] + lots[:, 2:] / 2.0
    d = np.hypot(*(centre - np.asarray(config.downtown_center_m)).T)
    weight = np.exp(-(d / config.downtown_radius_m) ** 2)
    p_tower = np.minimum(config.tower_fraction * weight / max(weight.mean(), 1e-12),
                         1.0 - config.low_fraction)
    kind, u = rng.random(count), rng.random(count)
    low_min, low_max = config.low_height_m
    tower_min, tower_max = config.tower_height_m
    # Ordinary heights: a lognormal truncated to (low_max, tower_min), by its inverse CDF.
    mu, sigma = math.log(config.height_median_m), config.height_sigma
    c_lo, c_hi = ndtr((math.log(low_max + 0.5) - mu) / sigma), ndtr((math.log(tower_min - 0.5)
                                                                   - mu) / sigma)
    ordinary = np.exp(mu + sigma * ndtri(c_lo + u * (c_hi - c_lo)))
    low = low_min + np.floor(u * (low_max - low_min + 1))
    tower = tower_min + np.floor(u * (tower_max - tower_min + 1))
    is_low = kind < config.low_fraction
    is_tower = ~is_low & (kind < config.low_fraction + p_tower)
    ordinary = np.clip(np.rint(ordinary), low_max + 1, tower_min - 1)
    return np.where(is_low, low, np.where(is_tower, tower, ordinary))


def _tile(start: int, length: int, tile_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Split [start, start + length] into whole-metre tiles: as many of ``tile_max`` as fit, and
    the rest; a rest under ``tile_max / 2`` is shared with the tile before it (so 21 m gives 10,
    6 and 5 m). Returns (lower edges, widths) [m]."""
    count = -(-length // tile_max)
    widths = np.full(count, tile_max, dtype=np.int64)
    widths[-1] = length - tile_max * (count - 1)
    if count >= 2 and 2 * widths[-1] < tile_max:
        pair = tile_max + widths[-1]
        widths[-2:] = pair - pair // 2, pair // 2
    return start + np.concatenate([[0], np.cumsum(widths)[:-1]]), widths


def generate_city(config: CityConfig | None = None) -> World:
    """A procedural city [m; map ENU]: boxes standing on the ground, ids 0..N-1 in build order.

    Deterministic for a given config. No box touches the streets or the ``origin_free_m``
    square around the origin.
    """
    config = CityConfig() if config is None else config
    rng = np.random.default_rng(config.seed)
    lots = _lots(rng, config)
    has_building = rng.random(len(lots)) >= config.empty_lot_fraction
    setback = rng.integers(0, config.setback_max_m + 1, size=len(lots))
    heights = _heights(rng, lots, config)
    # Drawn for every lot first, so the free square does not change the rest of the city.
    half_free = config.origin_free_m / 2.0
    lower, upper = lots[:, :2] + setback[:, None], lots[:, :2] + lots[:, 2:] - setback[:, None]
    near_origin = ((lower <= half_free) & (upper >= -half_free)).all(axis=1)
    keep = has_building & ~near_origin
    tile_max = config.tile_range_m()[1]
    centers, half_sizes = [], []
    for (e0, n0), (e1, n1), height in zip(lower[keep], upper[keep], heights[keep],
                                          strict=True):
        east, width = _tile(int(e0), int(e1 - e0), tile_max)
        north, depth = _tile(int(n0), int(n1 - n0), tile_max)
        grid_e, grid_n = np.meshgrid(east + width / 2.0, north + depth / 2.0)
        half_e, half_n = np.meshgrid(width / 2.0, depth / 2.0)
        ones = np.ones(grid_e.size)
        centers.append(np.column_stack([grid_e.ravel(), grid_n.ravel(), ones * height / 2.0]))
        half_sizes.append(np.column_stack([half_e.ravel(), half_n.ravel(), ones * height / 2.0]))
    return World(np.concatenate(centers) if centers else np.zeros((0, 3)),
                 np.concatenate(half_sizes) if half_sizes else np.zeros((0, 3)),
                 config.lat0_deg, config.lon0_deg)

"""The 2.5D city: axis-aligned boxes in the ``map`` frame (ENU), ROS-free.

A box spans ``center +- half_size`` along east, north and up [m]. Building ids are the 0-based
data rows of the map file the world came from, and survive selecting or hiding buildings, so an
id always names the same building in the true world and in the planner's map.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

#: FCND's map origin (colliders.csv line 1) [deg]: used when a world is made without one.
DEFAULT_LAT0_DEG = 37.792480
DEFAULT_LON0_DEG = -122.397450


@dataclass(frozen=True)
class World:
    """Boxes of a city; arrays are read-only copies."""

    centers: np.ndarray
    """Box centres [m; map ENU], shape (N, 3)."""
    half_sizes: np.ndarray
    """Half extents along east, north, up [m], shape (N, 3), all > 0."""
    lat0_deg: float = DEFAULT_LAT0_DEG
    """Geodetic latitude of the map origin [deg]."""
    lon0_deg: float = DEFAULT_LON0_DEG
    """Geodetic longitude of the map origin [deg]."""
    ids: np.ndarray = field(default=None)  # type: ignore[assignment]
    """Building ids (0-based data rows of the source file), shape (N,)."""

    def __post_init__(self) -> None:
        centers = np.array(self.centers, dtype=float).reshape(-1, 3)
        half = np.array(self.half_sizes, dtype=float).reshape(-1, 3)
        if centers.shape != half.shape:
            raise ValueError(f'world: {len(centers)} centres but {len(half)} half sizes')
        if not (np.isfinite(centers).all() and np.isfinite(half).all()):
            raise ValueError('world: box coordinates must be finite')
        if (half <= 0).any():
            bad = int(np.argwhere((half <= 0).any(axis=1))[0, 0])
            raise ValueError(f'world: box {bad} has a half size <= 0: {half[bad].tolist()}')
        ids = (np.arange(len(centers)) if self.ids is None
               else np.array(self.ids, dtype=np.int64).reshape(-1))
        if ids.shape != (len(centers),):
            raise ValueError(f'world: {len(ids)} ids for {len(centers)} boxes')
        if len(np.unique(ids)) != len(ids):
            raise ValueError('world: building ids must be unique')
        if not (-90.0 <= self.lat0_deg <= 90.0 and -180.0 <= self.lon0_deg <= 180.0):
            raise ValueError(f'world: origin {self.lat0_deg}, {self.lon0_deg} is not a '
                             'latitude and longitude')
        for name, value in (('centers', centers), ('half_sizes', half), ('ids', ids)):
            value.setflags(write=False)
            object.__setattr__(self, name, value)

    def __len__(self) -> int:
        return len(self.centers)

    @functools.cached_property
    def lower(self) -> np.ndarray:
        """Lower corners [m; map ENU], shape (N, 3), read-only (computed once: the
        simulator's collision check asks every control period)."""
        return _frozen(self.centers - self.half_sizes)

    @functools.cached_property
    def upper(self) -> np.ndarray:
        """Upper corners [m; map ENU], shape (N, 3), read-only; ``upper[:, 2]`` are the roof
        heights."""
        return _frozen(self.centers + self.half_sizes)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """(min, max) corners of all boxes [m; map ENU]; zeros for an empty world."""
        if not len(self):
            return np.zeros(3), np.zeros(3)
        return self.lower.min(axis=0), self.upper.max(axis=0)

    def index_of(self, ids: np.ndarray | list[int]) -> np.ndarray:
        """Row indices of the given building ids; ValueError naming any id not in this world."""
        wanted = np.asarray(ids, dtype=np.int64).reshape(-1)
        row_of = {int(i): row for row, i in enumerate(self.ids)}
        missing = [int(i) for i in wanted if int(i) not in row_of]
        if missing:
            raise ValueError(f'world: no building with id {", ".join(map(str, missing[:10]))}'
                             + (' ...' if len(missing) > 10 else ''))
        return np.array([row_of[int(i)] for i in wanted], dtype=np.int64)

    def select(self, rows: np.ndarray) -> World:
        """The world made of the given rows (indices or a boolean mask), ids kept."""
        return World(self.centers[rows], self.half_sizes[rows], self.lat0_deg, self.lon0_deg,
                     self.ids[rows])

    def without(self, ids: np.ndarray | list[int]) -> World:
        """This world minus the buildings with these ids."""
        keep = np.ones(len(self), dtype=bool)
        keep[self.index_of(ids)] = False
        return self.select(keep)

    def only(self, ids: np.ndarray | list[int]) -> World:
        """Just the buildings with these ids."""
        return self.select(self.index_of(ids))

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """For each point [m; map ENU] (shape (M, 3)), whether it lies in a box grown by
        ``margin`` on every side (boundaries included)."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = self.lower - margin, self.upper + margin
        inside = np.zeros(len(points), dtype=bool)
        for start in range(0, len(points), 256):  # bounded memory: 256 x N at a time
            p = points[start:start + 256, None, :]
            inside[start:start + 256] = ((p >= lo) & (p <= hi)).all(axis=2).any(axis=1)
        return inside

    def boxes_containing(self, point: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Rows of the boxes that, grown by ``margin``, contain ``point`` [m; map ENU]."""
        p = np.asarray(point, dtype=float).reshape(3)
        lo, hi = (self.lower, self.upper) if margin == 0 else (self.lower - margin,
                                                               self.upper + margin)
        return np.flatnonzero(((p >= lo) & (p <= hi)).all(axis=1))

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """Distance from each point [m; map ENU] to the nearest box (0 inside one) [m]."""
        return np.maximum(self.nearest(points)[0], 0.0)

    def nearest(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(signed distance [m], row) of the box nearest to each point [m; map ENU]
        (:func:`nearest_box`)."""
        return nearest_box(points, self)


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


def grid_origin(world: World, resolution_m: float) -> np.ndarray:
    """(E, N) of the lower corner of cell (0, 0) of any grid of this world at this resolution
    [m; map ENU]: the boxes' lower bound rounded down to a multiple of the resolution. The
    planner's grids and the scanner's cells agree because both use this."""
    lo, _ = world.bounds()
    return np.floor(lo[:2] / resolution_m) * resolution_m


def hide_buildings(world: World, ids: list[int] | np.ndarray | None = None,
                   fraction: float | None = None, seed: int = 0) -> tuple[World, np.ndarray]:
    """Split off buildings the planner's map will not have; the true world keeps them.

    Give ``ids`` or a ``fraction`` (0-1) chosen with ``seed``. Returns (the planner's map, the
    hidden ids, sorted).
    """
    if (ids is None) == (fraction is None):
        raise ValueError('hide_buildings: give either ids or a fraction')
    if fraction is not None:
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f'hide_buildings: fraction must be in [0, 1], got {fraction}')
        rng = np.random.default_rng(seed)
        count = int(round(fraction * len(world)))
        hidden = np.sort(rng.choice(world.ids, size=count, replace=False))
    else:
        hidden = np.unique(np.asarray(ids, dtype=np.int64))
    return world.without(hidden), hidden


def box_signed_distance(points_W: np.ndarray, lower: np.ndarray,
                        upper: np.ndarray) -> np.ndarray:
    """Signed distance (P, B) [m] of each point (P, 3) to each box (lower, upper corners (B, 3)):
    the Euclidean distance to the box outside it, minus the depth to its nearest face inside."""
    p = np.asarray(points_W, dtype=float).reshape(-1, 3)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    center, half = 0.5 * (lower + upper), 0.5 * (upper - lower)
    outside2 = np.zeros((len(p), len(center)))
    deepest = np.full((len(p), len(center)), -np.inf)
    for k in range(3):  # one axis at a time: (P, B) arrays, no strided reductions
        q = np.abs(p[:, k, None] - center[None, :, k]) - half[None, :, k]
        outside2 += np.maximum(q, 0.0) ** 2
        np.maximum(deepest, q, out=deepest)
    return np.sqrt(outside2) + np.minimum(deepest, 0.0)


#: nearest_box's slack between its lower bound and the distances it measures [m].
BOUND_SLACK_M = 1e-9


def nearest_box(points_W: np.ndarray, world: World,
                chunk: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(signed distance (P,) [m], row of the nearest box (P,)) of each point to a world.

    Exact for every point: per chunk of points, a box can be the nearest only if its distance
    to the chunk's bounding box is at most the largest distance from the chunk's points to the
    box nearest that bounding box, so only those boxes are measured. Distance inf and row -1
    for an empty world.
    """
    points_W = np.asarray(points_W, dtype=float).reshape(-1, 3)
    dist = np.full(len(points_W), np.inf)
    rows = np.full(len(points_W), -1, dtype=np.int64)
    if not len(world) or not len(points_W):
        return dist, rows
    lower, upper = world.lower, world.upper
    for start in range(0, len(points_W), chunk):
        p = points_W[start:start + chunk]
        lo, hi = p.min(axis=0), p.max(axis=0)
        gap = np.maximum(lower - hi, 0.0) + np.maximum(lo - upper, 0.0)
        bound = np.sqrt((gap ** 2).sum(axis=1))  # <= the distance of any point of the chunk
        probe = int(np.argmin(bound))
        reach = max(float(box_signed_distance(p, lower[probe:probe + 1],
                                              upper[probe:probe + 1]).max()), 0.0)
        # the bound and the distance round differently (corners against centre and half
        # size): a slack of a nanometre keeps every box within reach, the probe included
        candidates = np.flatnonzero(bound <= reach + BOUND_SLACK_M)
        d = box_signed_distance(p, lower[candidates], upper[candidates])
        best = np.argmin(d, axis=1)
        dist[start:start + chunk] = d[np.arange(len(p)), best]
        rows[start:start + chunk] = candidates[best]
    return dist, rows

"""Lidar ray casting against the true city's boxes, and the map cells the hits occupy (ROS-free).

The thesis' scan window (a square zone around the vehicle in which obstacles are detected,
"simulating the lidar range") realised as a lidar: rays from the vehicle's centre, each stopped
by the nearest box face or the ground, so buildings behind buildings stay unseen.

Frames and conventions:

- Positions and directions in ``map`` (ENU) [m]; beam directions are defined in ``base_link``
  (FLU: x forward, y left, z up); quaternions ``q_WB`` are (x, y, z, w), body to world.
- Beam ``(e, h)`` (elevation ring ``e``, azimuth ``h``) is ray ``e * horizontal_beams + h``.
  Azimuth is measured from forward (+x) towards left (+y), elevation from the xy plane upwards.
- Boxes are closed (faces included), as in :meth:`quad_common.world.World.contains`: a ray that
  only touches a face, an edge or a corner (a grazing ray) hits it, so a ray along the shared
  face of two adjacent buildings never slips between them.
- Ranges are the distance from the sensor to the return along the unit ray [m]; ``inf`` where a
  ray returns nothing (no surface within ``max_range_m``, or a return nearer than
  ``min_range_m``). A sensor inside a box (or on its surface) sees range 0 on every ray, a hit
  at its own position attributed to that box: the vehicle should never be there, so this is
  reported, never dropped, for the caller to notice.
- The ground is the plane z = 0, hit only by downward rays (a landed vehicle at z = 0 sees it at
  range 0 below and still sees the buildings around). Ground returns are flagged separately so
  that a scan node can ignore them as obstacles. At equal range a box wins over the ground.
- Hit points lie exactly on the box surface (the entry face's coordinate is set exactly). To
  attribute one to the cell inside its box rather than the free cell outside, it is nudged
  by :data:`NUDGE_M` into the box before flooring: along the ray, or for a grazing ray (which
  never enters the box) from the face into the box; :attr:`LidarScan.nudge_W` holds that
  direction per hit (see :func:`occupied_cells`).
"""
from __future__ import annotations

import math
import numbers
from dataclasses import dataclass

import numpy as np

from quad_common.config_field import config_field, require, validate
from quad_common.rotations import rotation_matrix
from quad_common.world import World

#: How far a hit point is moved into its box before flooring it to a cell [m]: far above the
#: rounding of coordinates up to a few km (~1e-12 m) and far below any cell size.
NUDGE_M = 1e-6
#: Elements of one rays x boxes block of the slab test (bounds memory: ~1 MB per float array).
_BLOCK_ELEMENTS = 1 << 17


def _is_number(value: object) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))


@dataclass(frozen=True)
class LidarConfig:
    """Beams, range and mounting of the lidar; validated on construction."""

    horizontal_beams: int = config_field(360, '1', 'beams per elevation ring (azimuths)',
                                         integer=True, ge=1)
    horizontal_fov_deg: float = config_field(
        360.0, 'deg', 'horizontal field of view, centred on forward: 360 spaces the beams evenly '
        'around (from -180 deg, no duplicate at +180); less spans [-fov/2, +fov/2] with both '
        'ends', gt=0.0, le=360.0)
    elevations_deg: tuple[float, ...] = config_field(
        (-15.0, 0.0, 15.0), 'deg', 'elevation of each ring above the body xy plane',
        length=None, ge=-90.0, le=90.0)
    max_range_m: float = config_field(
        30.0, 'm', 'farthest return; surfaces beyond it are not seen (inclusive)', gt=0.0)
    min_range_m: float = config_field(
        0.1, 'm', 'returns nearer than this are dropped (the ray is still blocked); range 0 '
        '(sensor inside a box) is always reported; below max_range_m', ge=0.0)
    rate_hz: float = config_field(10.0, 'Hz', 'scan rate; only carried for the scan node',
                                  gt=0.0)
    ground: bool = config_field(
        True, doc='whether the ground plane z = 0 stops rays (its returns are flagged as ground)')
    stabilized: bool = config_field(
        False, doc='false: the sensor is strapped to the body and follows the full attitude '
        "q_WB; true: a gimballed sensor that follows only the vehicle's yaw (roll and pitch "
        'removed)')

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'min_range_m', self.min_range_m < self.max_range_m,
                f'below max_range_m ({self.max_range_m}) [m]')

    @property
    def rays(self) -> int:
        """Rays per scan."""
        return self.horizontal_beams * len(self.elevations_deg)

    def azimuths_deg(self) -> np.ndarray:
        """Azimuth of each beam of a ring [deg; base_link, from forward towards left]."""
        n, fov = self.horizontal_beams, self.horizontal_fov_deg
        if fov == 360.0:
            return -180.0 + 360.0 * np.arange(n) / n
        if n == 1:
            return np.zeros(1)
        return np.linspace(-fov / 2.0, fov / 2.0, n)

    def directions_B(self) -> np.ndarray:
        """Unit beam directions [base_link FLU], shape (rays, 3), ring-major."""
        az = np.radians(self.azimuths_deg())[None, :]
        el = np.radians(np.array(self.elevations_deg))[:, None]
        d = np.stack(np.broadcast_arrays(np.cos(el) * np.cos(az), np.cos(el) * np.sin(az),
                                         np.sin(el)), axis=-1).reshape(-1, 3)
        return d / np.linalg.norm(d, axis=1, keepdims=True)


def _yaw_only(R_WB: np.ndarray) -> np.ndarray:
    """The rotation about world up with the same yaw as ``R_WB`` (roll and pitch removed): the
    heading of the body x axis; at pitch +-90 deg, where it has none, yaw 0."""
    yaw = math.atan2(R_WB[1, 0], R_WB[0, 0])
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class LidarScan:
    """One scan: per ray (R of them, ring-major), then per box hit (K) and ground hit (G)."""

    origin_W: np.ndarray
    """Sensor position [m; map ENU], shape (3,)."""
    directions_W: np.ndarray
    """Unit ray directions [map ENU], shape (R, 3)."""
    ranges: np.ndarray
    """Range of each ray's return [m], shape (R,); ``inf`` where there is none."""
    hit: np.ndarray
    """Whether each ray returned (a box or the ground), shape (R,) bool."""
    ground: np.ndarray
    """Whether each ray's return is the ground, shape (R,) bool (implies ``hit``)."""
    points_W: np.ndarray
    """Box hit points [m; map ENU], on the box surfaces, shape (K, 3), in ray order
    (the rays ``np.flatnonzero(obstacle)``)."""
    box_rows: np.ndarray
    """Row in the world's arrays of the box each hit belongs to, shape (K,)."""
    box_ids: np.ndarray
    """Building id of the box each hit belongs to, shape (K,)."""
    nudge_W: np.ndarray
    """Unit direction from each hit point into its box [map ENU], shape (K, 3): the ray
    direction, except for grazing rays (see the module docstring)."""
    ground_points_W: np.ndarray
    """Ground hit points [m; map ENU] (z = 0), shape (G, 3), in ray order."""
    considered: int
    """Boxes left after culling by range (those within ``max_range_m`` of the sensor)."""

    @property
    def obstacle(self) -> np.ndarray:
        """Whether each ray hit a box, shape (R,) bool."""
        return self.hit & ~self.ground


class Lidar:
    """Casts a :class:`LidarConfig`'s rays against a world's boxes and the ground.

    Per scan: the boxes whose nearest point lies within ``max_range_m`` of the sensor are kept
    (one vectorized distance test over all boxes), then a vectorized slab test over rays x kept
    boxes, in blocks of bounded size, keeps the nearest hit of each ray.
    """

    def __init__(self, world: World, config: LidarConfig | None = None) -> None:
        self.world = world
        self.config = config or LidarConfig()
        self.directions_B = self.config.directions_B()
        """Unit beam directions [base_link FLU], shape (R, 3), ring-major."""
        self._lower = np.ascontiguousarray(world.lower, dtype=float)
        self._upper = np.ascontiguousarray(world.upper, dtype=float)
        self._ids = np.asarray(world.ids, dtype=np.int64)

    # -- culling --------------------------------------------------------------------------------
    def boxes_in_range(self, p_W: np.ndarray) -> np.ndarray:
        """Rows of the boxes whose nearest point is within ``max_range_m`` of ``p_W``
        [m; map ENU] (boundary included)."""
        p = np.asarray(p_W, dtype=float).reshape(3)
        gap = np.maximum(self._lower - p, 0.0)
        gap += np.maximum(p - self._upper, 0.0)
        gap *= gap
        return np.flatnonzero(gap.sum(axis=1) <= self.config.max_range_m ** 2)

    # -- the scan -------------------------------------------------------------------------------
    def scan(self, p_W: np.ndarray, q_WB: np.ndarray) -> LidarScan:
        """Scan from the sensor at ``p_W`` [m; map ENU] with attitude ``q_WB`` (x, y, z, w; body
        to world; only its yaw if the config is stabilized)."""
        cfg = self.config
        p = np.asarray(p_W, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise ValueError(f'p_W must be three finite numbers [m], got '
                             f'{np.asarray(p_W).tolist()}')
        R_WB = rotation_matrix(q_WB)
        if cfg.stabilized:
            R_WB = _yaw_only(R_WB)
        d = self.directions_B @ R_WB.T
        n_rays = len(d)
        with np.errstate(divide='ignore'):
            inv = 1.0 / d  # +-inf along axes the ray is parallel to

        rows = self.boxes_in_range(p)
        best_t = np.full(n_rays, np.inf)
        best_row = np.full(n_rays, -1, dtype=np.int64)
        block = max(1, _BLOCK_ELEMENTS // max(n_rays, 1))
        for start in range(0, len(rows), block):
            chunk = rows[start:start + block]
            t, k = self._nearest(inv, self._lower[chunk] - p, self._upper[chunk] - p)
            better = t < best_t
            best_t[better] = t[better]
            best_row[better] = chunk[k[better]]

        ranges = best_t  # inf: no box within max_range
        is_ground = np.zeros(n_rays, dtype=bool)
        if cfg.ground:
            down = d[:, 2] < 0.0
            t_ground = np.full(n_rays, np.inf)
            t_ground[down] = np.maximum(-p[2] / d[down, 2], 0.0)
            t_ground[t_ground > cfg.max_range_m] = np.inf
            is_ground = t_ground < ranges  # a box wins a tie
            ranges = np.where(is_ground, t_ground, ranges)
        dropped = (ranges > 0.0) & (ranges < cfg.min_range_m)
        ranges[dropped] = np.inf
        hit = np.isfinite(ranges)
        is_ground &= hit

        obstacle = np.flatnonzero(hit & ~is_ground)
        box_rows = best_row[obstacle]
        points, nudge = self._surface_points(p, d[obstacle], inv[obstacle], ranges[obstacle],
                                             box_rows)
        ground_rays = np.flatnonzero(is_ground)
        ground_points = p + ranges[ground_rays, None] * d[ground_rays]
        ground_points[:, 2] = 0.0
        return LidarScan(origin_W=p, directions_W=d, ranges=ranges, hit=hit, ground=is_ground,
                         points_W=points, box_rows=box_rows, box_ids=self._ids[box_rows],
                         nudge_W=nudge, ground_points_W=ground_points, considered=len(rows))

    def _nearest(self, inv: np.ndarray, lo_rel: np.ndarray,
                 hi_rel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Slab test of every ray against boxes given relative to the sensor (shape (B, 3)):
        per ray the range of the nearest box within max_range (inf if none) and its index."""
        near = far = None
        with np.errstate(invalid='ignore'):
            for axis in range(3):
                a = inv[:, axis, None] * lo_rel[None, :, axis]
                b = inv[:, axis, None] * hi_rel[None, :, axis]
                # 0 * inf = NaN: the ray runs in the plane of a face; fmax/fmin skip it (the
                # slab does not limit the ray), which makes faces part of the box
                lo_t, hi_t = np.minimum(a, b), np.maximum(a, b)
                if near is None:
                    near, far = lo_t, hi_t
                else:
                    np.fmax(near, lo_t, out=near)
                    np.fmin(far, hi_t, out=far)
        np.maximum(near, 0.0, out=near)  # a sensor inside a box: range 0
        near[(far < near) | (near > self.config.max_range_m)] = np.inf
        k = np.argmin(near, axis=1)
        return near[np.arange(len(near)), k], k

    def _surface_points(self, p: np.ndarray, d: np.ndarray, inv: np.ndarray, t: np.ndarray,
                        rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Hit points exactly on their boxes' surfaces and the unit nudge into each box."""
        lo, hi = self._lower[rows], self._upper[rows]
        points = p + t[:, None] * d
        entering = t > 0.0
        if entering.any():
            with np.errstate(invalid='ignore'):
                a, b = (lo - p) * inv, (hi - p) * inv
                near = np.where(np.isnan(a) | np.isnan(b), -np.inf, np.minimum(a, b))
            axis = np.argmax(near, axis=1)
            i = np.flatnonzero(entering)
            ax = axis[i]
            face = np.where(d[i, ax] > 0.0, lo[i, ax], hi[i, ax])
            points[i, ax] = face
        points = np.clip(points, lo, hi)  # rounding off the face's other axes
        nudge = d.copy()
        probe = points + NUDGE_M * d
        outside = (probe <= lo) | (probe >= hi)  # grazing: the ray does not enter the box
        inward = np.sign((lo + hi) / 2.0 - points)
        nudge[outside] = inward[outside]
        nudge /= np.linalg.norm(nudge, axis=1, keepdims=True)
        return points, nudge


# -- cells ----------------------------------------------------------------------------------------
def _grid_spec(origin: np.ndarray, resolution_m: float,
               vertical_resolution_m: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(origin, cell size per axis) of a 2D (E, N) or 3D (E, N, U) grid; ValueError if bad."""
    o = np.asarray(origin, dtype=float).reshape(-1)
    if o.shape not in ((2,), (3,)) or not np.isfinite(o).all():
        raise ValueError(f'origin must be 2 (E, N) or 3 (E, N, U) finite numbers [m], got '
                         f'{np.asarray(origin).tolist()}')
    _cell_size('resolution_m', resolution_m)
    size = [float(resolution_m)] * 2
    if len(o) == 3:
        vertical = resolution_m if vertical_resolution_m is None else vertical_resolution_m
        _cell_size('vertical_resolution_m', vertical)
        size.append(float(vertical))
    return o, np.array(size)


def _cell_size(name: str, value: float) -> None:
    if not (_is_number(value) and math.isfinite(value) and value > 0):
        raise ValueError(f'{name} must be a finite number > 0 [m], got {value!r}')


def occupied_cells(points_W: np.ndarray, origin: np.ndarray, resolution_m: float, *,
                   vertical_resolution_m: float | None = None,
                   directions_W: np.ndarray | None = None,
                   nudge_m: float = NUDGE_M) -> np.ndarray:
    """The grid cells holding the points [m; map ENU], shape (M, 2 or 3) int64, each once,
    sorted.

    The grid: cell ``i`` along an axis covers ``[origin + i * res, origin + (i + 1) * res)``
    (as :class:`quad_planning.grid.OccupancyGrid`); a 2-element ``origin`` (E, N) gives 2D
    cells of the points' east and north, a 3-element one (E, N, U) voxels of
    ``vertical_resolution_m`` (default ``resolution_m``) high. With ``directions_W`` (shape
    (K, 3), e.g. :attr:`LidarScan.nudge_W`) each point is first moved ``nudge_m`` along its
    direction, so a hit exactly on a box face lands in the cell inside the box, not the free
    one outside.
    """
    o, size = _grid_spec(origin, resolution_m, vertical_resolution_m)
    points = np.asarray(points_W, dtype=float).reshape(-1, 3)
    if directions_W is not None:
        directions = np.asarray(directions_W, dtype=float).reshape(-1, 3)
        if len(directions) != len(points):
            raise ValueError(f'directions_W: {len(directions)} directions for {len(points)} '
                             'points')
        points = points + nudge_m * directions
    cells = np.floor((points[:, :len(o)] - o) / size).astype(np.int64)
    return np.unique(cells, axis=0) if len(cells) else cells


class CellMemory:
    """Remembers the cells already reported and returns only new ones, each once over its life.

    The grid is that of :func:`occupied_cells` (2D for a 2-element origin, 3D for 3).
    """

    def __init__(self, origin: np.ndarray, resolution_m: float,
                 vertical_resolution_m: float | None = None, nudge_m: float = NUDGE_M) -> None:
        self.origin, self.cell_size = _grid_spec(origin, resolution_m, vertical_resolution_m)
        """Grid origin [m; map ENU] and cell size per axis [m]."""
        self._resolution_m = float(resolution_m)
        self._vertical_resolution_m = vertical_resolution_m
        self._nudge_m = float(nudge_m)
        self._seen: set[tuple[int, ...]] = set()

    def __len__(self) -> int:
        return len(self._seen)

    def __contains__(self, cell: object) -> bool:
        return tuple(int(c) for c in cell) in self._seen  # type: ignore[union-attr]

    def cell_centers(self, cells: np.ndarray) -> np.ndarray:
        """Centres of cells [m; map ENU], shape (M, 2 or 3)."""
        return self.origin + (np.asarray(cells, dtype=float) + 0.5) * self.cell_size

    def new_cells(self, points_W: np.ndarray, directions_W: np.ndarray | None = None
                  ) -> np.ndarray:
        """Remember the cells of the points (nudged as in :func:`occupied_cells`) and return
        the centres of those not reported before [m; map ENU], shape (M, 2 or 3), sorted by
        cell."""
        cells = occupied_cells(points_W, self.origin, self._resolution_m,
                               vertical_resolution_m=self._vertical_resolution_m,
                               directions_W=directions_W, nudge_m=self._nudge_m)
        new = [c for c in map(tuple, cells.tolist()) if c not in self._seen]
        self._seen.update(new)
        fresh = np.array(new, dtype=np.int64).reshape(-1, len(self.origin))
        return self.cell_centers(fresh)

    def new_cells_of_scan(self, scan: LidarScan) -> np.ndarray:
        """:meth:`new_cells` of a scan's box hits, nudged into their boxes (ground returns are
        not obstacles)."""
        return self.new_cells(scan.points_W, scan.nudge_W)

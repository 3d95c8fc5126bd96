"""Lidar ray casting (quad_sim.lidar): exact ranges, occlusion, ground, attitude, cells, speed."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quad_common.world import World
from quad_common.world_io import load_colliders
from quad_sim.lidar import CellMemory, Lidar, LidarConfig, occupied_cells
from quad_sim.lidar_benchmark import lidar_benchmark

DEFAULT_CITY = Path(__file__).resolve().parents[2] / 'config' / 'worlds' / 'default_city.csv'
LEVEL = np.array([0.0, 0.0, 0.0, 1.0])


def boxes(*corners: tuple[tuple[float, float, float], tuple[float, float, float]]) -> World:
    """A world of boxes given as (lower, upper) corners [m; ENU]."""
    lo = np.array([c[0] for c in corners], dtype=float).reshape(-1, 3)
    hi = np.array([c[1] for c in corners], dtype=float).reshape(-1, 3)
    return World((lo + hi) / 2.0, (hi - lo) / 2.0)


def empty_world() -> World:
    return World(np.zeros((0, 3)), np.zeros((0, 3)))


def q_axis(axis: tuple[float, float, float], angle_rad: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation about a unit axis."""
    s = math.sin(angle_rad / 2.0)
    return np.array([axis[0] * s, axis[1] * s, axis[2] * s, math.cos(angle_rad / 2.0)])


def ray_index(config: LidarConfig, azimuth_deg: float, elevation_deg: float) -> int:
    h = int(np.flatnonzero(np.isclose(config.azimuths_deg(), azimuth_deg))[0])
    e = config.elevations_deg.index(elevation_deg)
    return e * config.horizontal_beams + h


def obstacle_rows(scan) -> np.ndarray:
    return np.flatnonzero(scan.obstacle)


# -- configuration ---------------------------------------------------------------------------
@pytest.mark.parametrize('field, value', [
    ('horizontal_beams', 0), ('horizontal_beams', 2.5), ('horizontal_fov_deg', 0.0),
    ('horizontal_fov_deg', 400.0), ('elevations_deg', ()), ('elevations_deg', (0.0, 95.0)),
    ('max_range_m', -1.0), ('max_range_m', math.inf), ('min_range_m', -0.1),
    ('min_range_m', 30.0), ('rate_hz', 0.0), ('ground', 'yes'), ('stabilized', 1),
])
def test_config_rejects_bad_values_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        LidarConfig(**{field: value})


def test_default_beams_cover_the_circle_on_three_rings():
    config = LidarConfig()
    d = Lidar(empty_world(), config).directions_B
    assert config.rays == 1080 and d.shape == (1080, 3)
    np.testing.assert_allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-15)
    np.testing.assert_allclose(np.degrees(np.arcsin(d[:, 2])).reshape(3, 360).mean(axis=1),
                               [-15.0, 0.0, 15.0], atol=1e-9)
    azimuths = np.degrees(np.arctan2(d[360:720, 1], d[360:720, 0]))
    np.testing.assert_allclose(np.diff(np.sort(azimuths)), 1.0, atol=1e-9)


@pytest.mark.parametrize('q', [[0, 0, 0, 0], [np.nan, 0, 0, 1], [0, 0, 1]])
def test_scan_rejects_a_bad_quaternion(q):
    with pytest.raises(ValueError, match='q_WB'):
        Lidar(empty_world()).scan([0.0, 0.0, 5.0], q)


# -- exact ranges ----------------------------------------------------------------------------
def test_face_ten_metres_ahead_gives_the_exact_range():
    world = boxes(((10, -3, 0), (12, 3, 20)))
    config = LidarConfig()
    scan = Lidar(world, config).scan([0.3, 0.0, 5.0], LEVEL)
    i = ray_index(config, 0.0, 0.0)
    assert scan.hit[i] and not scan.ground[i]
    assert abs(scan.ranges[i] - 9.7) < 1e-9
    k = int(np.searchsorted(obstacle_rows(scan), i))
    assert scan.points_W[k].tolist() == [10.0, 0.0, 5.0]
    up = ray_index(config, 0.0, 15.0)
    assert abs(scan.ranges[up] - 9.7 / math.cos(math.radians(15.0))) < 1e-9


def test_rays_at_45_degrees_hit_the_wall_at_the_diagonal():
    world = boxes(((10, -50, 0), (11, 50, 20)))
    config = LidarConfig(horizontal_beams=8, elevations_deg=(0.0,))
    scan = Lidar(world, config).scan([0.0, 0.0, 5.0], LEVEL)
    rows = obstacle_rows(scan)
    for azimuth, y in ((45.0, 10.0), (-45.0, -10.0), (0.0, 0.0)):
        i = ray_index(config, azimuth, 0.0)
        assert abs(scan.ranges[i] - 10.0 / math.cos(math.radians(azimuth))) < 1e-9
        point = scan.points_W[int(np.searchsorted(rows, i))]
        assert point[0] == 10.0
        assert abs(point[1] - y) < 1e-9
    # the other rays point away from the wall (or along it, beyond max_range)
    assert len(rows) == 3


@pytest.mark.parametrize('lower, upper, sensor, cell', [
    ((10, 0, 0), (20, 5, 20), (0, 0, 5), (10, 0, 5)),     # along the face y = 0, box north
    ((10, -5, 0), (20, 0, 20), (0, 0, 5), (10, -1, 5)),   # along the face y = 0, box south
    ((10, -5, 0), (20, 5, 10), (0, 0, 10), (10, 0, 9)),   # along the roof z = 10
    ((10, 0, 0), (20, 5, 10), (0, 0, 10), (10, 0, 9)),    # along the roof's edge
])
def test_rays_along_a_face_or_edge_hit_it_and_mark_the_cell_inside(lower, upper, sensor, cell):
    config = LidarConfig(horizontal_beams=4, elevations_deg=(0.0,))
    scan = Lidar(boxes((lower, upper)), config).scan(sensor, LEVEL)
    i = ray_index(config, 0.0, 0.0)
    assert obstacle_rows(scan).tolist() == [i]
    assert abs(scan.ranges[i] - 10.0) < 1e-9
    cells = occupied_cells(scan.points_W, np.zeros(3), 1.0, directions_W=scan.nudge_W)
    assert cells.tolist() == [list(cell)]
    assert boxes((lower, upper)).contains(cells + 0.5).all()


def test_a_ray_a_hair_beside_a_face_misses_it():
    config = LidarConfig(horizontal_beams=4, elevations_deg=(0.0,))
    scan = Lidar(boxes(((10, 1e-9, 0), (20, 5, 20))), config).scan([0, 0, 5], LEVEL)
    assert not scan.hit.any()


def test_no_crack_between_adjacent_buildings():
    world = boxes(((10, -5, 0), (20, 0, 20)), ((10, 0, 0), (20, 5, 20)))
    config = LidarConfig(horizontal_beams=4, elevations_deg=(0.0,))
    scan = Lidar(world, config).scan([0.0, 0.0, 5.0], LEVEL)
    i = ray_index(config, 0.0, 0.0)
    assert scan.hit[i] and abs(scan.ranges[i] - 10.0) < 1e-9


# -- occlusion and surfaces ------------------------------------------------------------------
def test_a_small_box_behind_a_big_one_is_never_hit():
    wall = ((10, -20, 0), (12, 20, 50))
    small = ((15, -1, 0), (16, 1, 3))
    config = LidarConfig(horizontal_beams=720, elevations_deg=(-15.0, -5.0, 0.0, 5.0, 15.0))
    hidden = Lidar(boxes(wall, small), config).scan([0.0, 0.0, 2.0], LEVEL)
    assert hidden.obstacle.sum() > 100
    assert set(hidden.box_rows.tolist()) == {0}
    seen = Lidar(boxes(small), config).scan([0.0, 0.0, 2.0], LEVEL)
    assert seen.obstacle.sum() > 5 and set(seen.box_rows.tolist()) == {0}


def random_city(rng: np.random.Generator, count: int, extent_m: float) -> World:
    centres = rng.uniform(-extent_m, extent_m, (count, 3))
    half = rng.uniform(0.5, 5.0, (count, 3))
    centres[:, 2] = half[:, 2] + rng.choice([0.0, 2.0], count)  # some float above the ground
    return World(centres, half)


def free_position(rng: np.random.Generator, world: World, extent_m: float) -> np.ndarray:
    while True:
        p = np.array([*rng.uniform(-extent_m, extent_m, 2), rng.uniform(0.5, 12.0)])
        if world.clearance(p[None])[0] > 0.2:
            return p


def random_quaternion(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def test_hits_lie_on_their_box_and_the_segments_to_them_are_free():
    rng = np.random.default_rng(4)
    world = random_city(rng, 40, 25.0)
    config = LidarConfig(horizontal_beams=90, elevations_deg=(-30.0, -10.0, 0.0, 10.0, 30.0))
    lidar = Lidar(world, config)
    for _ in range(3):
        p = free_position(rng, world, 20.0)
        scan = lidar.scan(p, random_quaternion(rng))
        assert scan.obstacle.sum() > 50
        lo, hi = world.lower[scan.box_rows], world.upper[scan.box_rows]
        pts = scan.points_W
        assert ((pts >= lo) & (pts <= hi)).all()  # in the closed box ...
        on_face = np.minimum(np.abs(pts - lo), np.abs(pts - hi)).min(axis=1)
        assert (on_face == 0.0).all()  # ... and exactly on one of its faces
        np.testing.assert_allclose(np.linalg.norm(pts - p, axis=1),
                                   scan.ranges[scan.obstacle], rtol=0, atol=1e-9)
        # sample every ray up to its return (or max_range): no box and no ground before it
        reach = np.where(scan.hit, scan.ranges, config.max_range_m)
        s = np.linspace(0.0, 1.0, 301)[:-1]
        samples = p + (reach[:, None, None] - 1e-6) * s[None, :, None] \
            * scan.directions_W[:, None, :]
        samples = samples.reshape(-1, 3)
        assert not world.contains(samples).any()
        assert (samples[:, 2] > 0.0).all()
        # the cell of each hit, nudged along its ray, lies inside the box it belongs to
        cells = occupied_cells(pts, np.zeros(3), 0.25, directions_W=scan.nudge_W)
        assert world.contains(cells * 0.25 + 0.125, margin=0.125 + 1e-12).all()


# -- range limits ----------------------------------------------------------------------------
@pytest.mark.parametrize('face_m, seen', [(29.9, True), (30.0, True), (30.1, False)])
def test_returns_stop_at_max_range(face_m, seen):
    world = boxes(((face_m, -1, 0), (face_m + 5, 1, 20)))
    config = LidarConfig(elevations_deg=(0.0,))
    scan = Lidar(world, config).scan([0.0, 0.0, 5.0], LEVEL)
    i = ray_index(config, 0.0, 0.0)
    assert scan.hit[i] == seen
    assert scan.considered == (1 if seen else 0)
    if seen:
        assert abs(scan.ranges[i] - face_m) < 1e-9
    else:
        assert scan.ranges[i] == np.inf and not scan.hit.any()


def test_returns_nearer_than_min_range_are_dropped_but_still_block():
    world = boxes(((0.05, -1, 0), (0.5, 1, 20)), ((5, -1, 0), (6, 1, 20)))
    config = LidarConfig(elevations_deg=(0.0,), min_range_m=0.1)
    scan = Lidar(world, config).scan([0.0, 0.0, 5.0], LEVEL)
    i = ray_index(config, 0.0, 0.0)
    assert not scan.hit[i] and scan.ranges[i] == np.inf
    assert 1 not in scan.box_rows


@pytest.mark.parametrize('height_m', [5.0, 0.0])  # 0: on its floor, a tie with the ground
def test_a_sensor_inside_a_box_reports_range_zero_on_every_ray(height_m):
    world = boxes(((-1, -1, 0), (1, 1, 10)), ((5, -1, 0), (6, 1, 20)))
    scan = Lidar(world).scan([0.0, 0.0, height_m], LEVEL)
    assert scan.hit.all() and not scan.ground.any()  # the box wins a tie with the ground
    assert (scan.ranges == 0.0).all() and (scan.box_rows == 0).all()
    np.testing.assert_array_equal(scan.points_W, np.tile([0.0, 0.0, height_m], (1080, 1)))


# -- ground and attitude ---------------------------------------------------------------------
def test_ground_returns_are_flagged_and_kept_apart():
    config = LidarConfig()
    scan = Lidar(empty_world(), config).scan([3.0, 4.0, 5.0], LEVEL)
    down = np.arange(360)
    assert scan.ground[down].all() and scan.hit[down].all()
    assert not scan.hit[360:].any()
    np.testing.assert_allclose(scan.ranges[down], 5.0 / math.sin(math.radians(15.0)),
                               rtol=0, atol=1e-9)
    assert len(scan.points_W) == 0 and len(scan.ground_points_W) == 360
    assert (scan.ground_points_W[:, 2] == 0.0).all()
    np.testing.assert_allclose(np.hypot(scan.ground_points_W[:, 0] - 3.0,
                                        scan.ground_points_W[:, 1] - 4.0),
                               5.0 / math.tan(math.radians(15.0)), atol=1e-9)
    blind = Lidar(empty_world(), LidarConfig(ground=False)).scan([3.0, 4.0, 5.0], LEVEL)
    assert not blind.hit.any()


def test_a_building_in_front_of_the_ground_return_wins():
    config = LidarConfig()
    scan = Lidar(boxes(((10, -1, 0), (11, 1, 30))), config).scan([0.0, 0.0, 5.0], LEVEL)
    i = ray_index(config, 0.0, -15.0)
    assert scan.hit[i] and not scan.ground[i]
    assert abs(scan.ranges[i] - 10.0 / math.cos(math.radians(15.0))) < 1e-9
    assert scan.ground[ray_index(config, 90.0, -15.0)]


def test_a_pitched_sensor_sees_the_ground_closer_unless_stabilized():
    nose_down = q_axis((0.0, 1.0, 0.0), math.radians(10.0))  # +pitch about FLU y: nose down
    forward = ray_index(LidarConfig(), 0.0, -15.0)
    level = Lidar(empty_world()).scan([0.0, 0.0, 5.0], LEVEL)
    pitched = Lidar(empty_world()).scan([0.0, 0.0, 5.0], nose_down)
    stabilized = Lidar(empty_world(), LidarConfig(stabilized=True)).scan([0.0, 0.0, 5.0],
                                                                           nose_down)
    assert abs(level.ranges[forward] - 5.0 / math.sin(math.radians(15.0))) < 1e-9
    assert abs(pitched.ranges[forward] - 5.0 / math.sin(math.radians(25.0))) < 1e-9
    assert abs(stabilized.ranges[forward] - level.ranges[forward]) < 1e-9
    # the forward beam of the level ring now points 10 degrees down, into the ground
    ahead = ray_index(LidarConfig(), 0.0, 0.0)
    assert not level.hit[ahead] and pitched.ground[ahead]
    assert abs(pitched.ranges[ahead] - 5.0 / math.sin(math.radians(10.0))) < 1e-9
    # and the backward beam of the lower ring 10 degrees up: ground beyond max_range
    assert level.ground[ray_index(LidarConfig(), -180.0, -15.0)]
    assert not pitched.hit[ray_index(LidarConfig(), -180.0, -15.0)]


def test_yaw_turns_the_beams_and_stabilization_keeps_it():
    world = boxes(((-1, 10, 0), (1, 11, 20)))  # north of the sensor
    config = LidarConfig(elevations_deg=(0.0,))
    forward = ray_index(config, 0.0, 0.0)
    heading_north = q_axis((0.0, 0.0, 1.0), math.pi / 2.0)
    rolled = q_axis((1.0, 0.0, 0.0), math.radians(30.0))
    north_rolled = np.array([  # heading north, then rolled 30 degrees (q_yaw * q_roll)
        heading_north[3] * rolled[0], heading_north[2] * rolled[0],
        heading_north[2] * rolled[3], heading_north[3] * rolled[3]])
    for q, stabilized in ((heading_north, False), (north_rolled, True)):
        scan = Lidar(world, LidarConfig(elevations_deg=(0.0,), stabilized=stabilized)).scan(
            [0.0, 0.0, 5.0], q)
        assert abs(scan.ranges[forward] - 10.0) < 1e-9
        np.testing.assert_allclose(scan.directions_W[forward], [0.0, 1.0, 0.0], atol=1e-12)
    facing_east = Lidar(world, config).scan([0.0, 0.0, 5.0], LEVEL)
    assert not facing_east.hit[forward]


# -- cells -----------------------------------------------------------------------------------
def test_face_points_are_attributed_to_the_occupied_cell():
    world = boxes(((10, -5, 0), (20, 5, 10)))
    config = LidarConfig(horizontal_beams=4, elevations_deg=(0.0,))
    behind = q_axis((0.0, 0.0, 1.0), math.pi)  # heading west, towards the face x = 20
    scan = Lidar(world, config).scan([30.0, 0.5, 5.5], behind)
    assert scan.points_W[0, 0] == 20.0
    np.testing.assert_allclose(scan.points_W, [[20.0, 0.5, 5.5]], rtol=0, atol=1e-12)
    assert occupied_cells(scan.points_W, np.zeros(2), 1.0,
                          directions_W=scan.nudge_W).tolist() == [[19, 0]]
    assert occupied_cells(scan.points_W, np.zeros(2), 1.0).tolist() == [[20, 0]]  # no nudge
    # a roof seen from straight above, in voxels 2 m high
    down = LidarConfig(horizontal_beams=1, horizontal_fov_deg=1.0, elevations_deg=(-90.0,))
    roof = Lidar(world, down).scan([15.5, 0.5, 18.0], LEVEL)
    assert roof.points_W[0, 2] == 10.0
    assert occupied_cells(roof.points_W, np.zeros(3), 1.0, vertical_resolution_m=2.0,
                          directions_W=roof.nudge_W).tolist() == [[15, 0, 4]]


def test_occupied_cells_respect_the_origin_and_resolution():
    points = np.array([[0.1, 0.1, 0.1], [0.4, 0.2, 3.0], [-0.1, 2.0, 1.0], [0.49, 0.1, 0.1]])
    np.testing.assert_array_equal(occupied_cells(points, [0.0, 0.0], 0.5),
                                  [[-1, 4], [0, 0]])
    np.testing.assert_array_equal(occupied_cells(points, [0.25, -1.0, 0.0], 0.5,
                                                 vertical_resolution_m=2.0),
                                  [[-1, 2, 0], [-1, 6, 0], [0, 2, 0], [0, 2, 1]])
    with pytest.raises(ValueError, match='origin'):
        occupied_cells(points, [0.0], 1.0)
    with pytest.raises(ValueError, match='resolution_m'):
        occupied_cells(points, [0.0, 0.0], 0.0)


def test_cells_are_reported_once():
    rng = np.random.default_rng(7)
    world = random_city(rng, 60, 40.0)
    lidar = Lidar(world)
    memory = CellMemory(np.zeros(2), 1.0)
    p1 = free_position(rng, world, 10.0)
    scan1 = lidar.scan(p1, LEVEL)
    first = memory.new_cells_of_scan(scan1)
    cells1 = occupied_cells(scan1.points_W, np.zeros(2), 1.0, directions_W=scan1.nudge_W)
    assert len(first) == len(cells1) > 10
    np.testing.assert_allclose(first, cells1 + 0.5)
    assert len(memory.new_cells_of_scan(lidar.scan(p1, LEVEL))) == 0  # the same scan again

    p2 = free_position(rng, world, 30.0)
    scan2 = lidar.scan(p2, LEVEL)
    cells2 = occupied_cells(scan2.points_W, np.zeros(2), 1.0, directions_W=scan2.nudge_W)
    expected = {tuple(c) for c in cells2.tolist()} - {tuple(c) for c in cells1.tolist()}
    second = memory.new_cells_of_scan(scan2)
    assert len(expected) > 0
    assert {tuple(c) for c in np.floor(second).astype(int).tolist()} == expected
    assert len(memory) == len(cells1) + len(expected)
    assert len(memory.new_cells_of_scan(scan2)) == 0 and len(memory.new_cells_of_scan(
        lidar.scan(p1, LEVEL))) == 0


def test_cell_memory_in_3d_returns_voxel_centres():
    world = boxes(((10, -5, 0), (20, 5, 10)))
    config = LidarConfig(horizontal_beams=1, horizontal_fov_deg=1.0, elevations_deg=(0.0,))
    memory = CellMemory(np.array([0.0, 0.0, 0.0]), 1.0, vertical_resolution_m=2.0)
    centres = memory.new_cells_of_scan(Lidar(world, config).scan([0.0, 0.5, 5.5], LEVEL))
    np.testing.assert_allclose(centres, [[10.5, 0.5, 5.0]])
    assert (10, 0, 2) in memory and len(memory) == 1


def test_many_rays_in_bounded_blocks_match_the_rings_cast_alone():
    rng = np.random.default_rng(5)
    world = random_city(rng, 60, 20.0)
    rings = (-20.0, -5.0, 0.0, 5.0, 20.0)
    dense = LidarConfig(horizontal_beams=3000, elevations_deg=rings)  # blocks of 8 boxes
    p, q = free_position(rng, world, 10.0), random_quaternion(rng)
    scan = Lidar(world, dense).scan(p, q)
    assert scan.considered > 20
    rows = np.full(dense.rays, -1)
    rows[scan.obstacle] = scan.box_rows
    for e, elevation in enumerate(rings):
        alone = Lidar(world, LidarConfig(horizontal_beams=3000, elevations_deg=(elevation,)))
        ring = alone.scan(p, q)
        part = slice(e * 3000, (e + 1) * 3000)
        np.testing.assert_array_equal(ring.ranges, scan.ranges[part])
        np.testing.assert_array_equal(ring.box_rows, rows[part][ring.obstacle])


# -- against a brute-force reference ---------------------------------------------------------
def reference_scan(world: World, p: np.ndarray, directions: np.ndarray, max_range: float
                   ) -> list[tuple[float, int, bool]]:
    """Per ray, per box, pure Python slab test (closed boxes) and the ground: (range, box row
    or -1, ground) of the nearest return."""
    out = []
    lower, upper = world.lower.tolist(), world.upper.tolist()
    o = [float(v) for v in p]
    for d in directions.tolist():
        best, row = math.inf, -1
        for j, (lo, hi) in enumerate(zip(lower, upper, strict=True)):
            t_in, t_out = -math.inf, math.inf
            for axis in range(3):
                if d[axis] == 0.0:
                    if not lo[axis] <= o[axis] <= hi[axis]:
                        t_in, t_out = math.inf, -math.inf
                        break
                    continue
                t1 = (lo[axis] - o[axis]) / d[axis]
                t2 = (hi[axis] - o[axis]) / d[axis]
                t_in, t_out = max(t_in, min(t1, t2)), min(t_out, max(t1, t2))
            t = max(t_in, 0.0)
            if t <= t_out and t <= max_range and t < best:
                best, row = t, j
        ground = False
        if d[2] < 0.0:
            t = max(-o[2] / d[2], 0.0)
            if t <= max_range and t < best:
                best, row, ground = t, -1, True
        out.append((best, row, ground))
    return out


def reference_range(world: World, p: np.ndarray, d: np.ndarray, row: int) -> float:
    lo, hi = world.lower[row], world.upper[row]
    with np.errstate(divide='ignore', invalid='ignore'):
        t1, t2 = (lo - p) / d, (hi - p) / d
    near = np.where(np.isnan(t1) | np.isnan(t2), -np.inf, np.minimum(t1, t2))
    return max(float(near.max()), 0.0)


@pytest.mark.parametrize('aligned', [False, True])
def test_matches_a_brute_force_reference_on_random_scenes(aligned):
    rng = np.random.default_rng(11 + aligned)
    config = LidarConfig(horizontal_beams=16, elevations_deg=(-40.0, -10.0, 0.0, 20.0, 90.0),
                         max_range_m=25.0, min_range_m=0.0)
    for _ in range(25):
        if aligned:  # whole-metre boxes, sensor and yaw: rays along faces, adjacent boxes
            lo = rng.integers(-15, 15, (12, 3)).astype(float)
            lo[:, 2] = rng.choice([0.0, 2.0], 12)
            size = rng.integers(1, 8, (12, 3)).astype(float)
            world = World(lo + size / 2.0, size / 2.0)
            p = np.array([*rng.integers(-12, 12, 2), rng.integers(1, 12)], dtype=float)
            q = q_axis((0.0, 0.0, 1.0), math.pi / 2.0 * int(rng.integers(4)))
        else:
            world = random_city(rng, 12, 15.0)
            p = np.array([*rng.uniform(-12, 12, 2), rng.uniform(0.2, 12.0)])
            q = random_quaternion(rng)
        scan = Lidar(world, config).scan(p, q)
        expected = reference_scan(world, p, scan.directions_W, config.max_range_m)
        rows = np.full(len(expected), -1)
        rows[scan.obstacle] = scan.box_rows
        for i, (t, row, ground) in enumerate(expected):
            if math.isinf(t):
                assert not scan.hit[i] and scan.ranges[i] == np.inf
                continue
            assert scan.hit[i] and abs(scan.ranges[i] - t) < 1e-9
            if (scan.ground[i], rows[i]) != (ground, row):  # only a tie may differ
                assert not scan.ground[i] and abs(reference_range(
                    world, p, scan.directions_W[i], rows[i]) - t) < 1e-9


# -- speed -----------------------------------------------------------------------------------
def test_the_benchmark_scans_a_street_of_the_default_city():
    """The benchmark behind the 5 ms per 1000-ray scan bar; the bar itself is checked by
    running it (``quad bench sim --json``, recorded in docs/benchmarks.md), not by a timed
    test, whose times on a loaded CI machine say more about the load than the code."""
    world = load_colliders(DEFAULT_CITY)
    result = lidar_benchmark(world, rays=1000, scans=30)
    assert result['rays'] == 1000 and result['scans'] == 30
    assert result['boxes'] == len(world) > 3800
    assert 0 < result['boxes_considered_median'] < 100  # culling keeps a few dozen at most
    assert result['box_hits_median'] > 100  # the street is lined with buildings
    assert 0 < result['median_ms'] <= result['p95_ms'] <= result['max_ms']

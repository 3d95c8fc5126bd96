"""The procedural city: deterministic, FCND-like statistics, free streets and a free origin."""
from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from quad_bringup.arguments import UsageError
from quad_bringup.commands import world as world_command
from quad_common.citygen import CityConfig, generate_city
from quad_common.world import World
from quad_common.world_io import format_colliders, load_colliders

SHIPPED = Path(__file__).resolve().parents[2] / 'config' / 'worlds' / 'default_city.csv'
ALTITUDE_M = 5.0  # the thesis' flight altitude
MARGIN_M = 5.0    # the thesis' safety distance


@pytest.fixture(scope='module')
def city() -> World:
    return generate_city(CityConfig())


def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog='quad')
    world_command.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.handler(args)


def _street_centre_points(config: CityConfig, step_m: float = 1.0) -> np.ndarray:
    """Points [m; map ENU] every ``step_m`` along the centre line of every street, at 5 m."""
    corner, size = config.sw_corner(), config.size_m
    east = np.arange(corner[0], corner[0] + size[0] + step_m / 2, step_m)
    north = np.arange(corner[1], corner[1] + size[1] + step_m / 2, step_m)
    points = []
    for start, end in config.street_spans(1):   # east-west streets: fixed north
        points.append(np.column_stack([east, np.full(len(east), (start + end) / 2)]))
    for start, end in config.street_spans(0):   # north-south streets: fixed east
        points.append(np.column_stack([np.full(len(north), (start + end) / 2), north]))
    xy = np.concatenate(points)
    return np.column_stack([xy, np.full(len(xy), ALTITUDE_M)])


def _fcnd_grid(world: World, config: CityConfig) -> np.ndarray:
    """FCND's create_grid on 1 m cells: occupied where a box grown by the margin covers the
    cell and reaches above altitude - margin. Indexed [north, east] from the SW corner."""
    corner, size = config.sw_corner(), config.size_m
    grid = np.zeros((size[1], size[0]), dtype=bool)
    tall = world.upper[:, 2] + MARGIN_M > ALTITUDE_M
    lower = np.floor(world.lower[tall, :2] - MARGIN_M - corner).astype(int)
    upper = np.ceil(world.upper[tall, :2] + MARGIN_M - corner).astype(int)
    lower, upper = np.clip(lower, 0, None), np.minimum(upper, [size[0], size[1]])
    for (e0, n0), (e1, n1) in zip(lower, upper, strict=True):
        grid[n0:n1, e0:e1] = True
    return grid


# -- determinism ----------------------------------------------------------------------------
def test_same_seed_same_city_other_seed_other_city(city):
    again = generate_city(CityConfig(seed=0))
    np.testing.assert_array_equal(again.centers, city.centers)
    np.testing.assert_array_equal(again.half_sizes, city.half_sizes)
    np.testing.assert_array_equal(again.ids, np.arange(len(city)))
    other = generate_city(CityConfig(seed=1))
    assert len(other) != len(city) or not np.array_equal(other.centers, city.centers)
    assert abs(len(other) - len(city)) < 0.1 * len(city)   # another city of the same kind


def test_shipped_default_city_is_regenerated_byte_for_byte(tmp_path, capsys):
    out = tmp_path / 'default_city.csv'
    assert _run(['world', 'generate', '-o', str(out)]) == 0
    assert str(out) in capsys.readouterr().out
    assert out.read_bytes() == SHIPPED.read_bytes()
    shipped = load_colliders(SHIPPED)
    np.testing.assert_array_equal(shipped.centers, generate_city().centers)
    np.testing.assert_array_equal(shipped.half_sizes, generate_city().half_sizes)


def test_generate_to_stdout_with_options(capsys):
    assert _run(['world', 'generate', '--seed', '3', '--size-m', '400,300',
                 '--sw-corner-m=-100,-50', '--street-width-m', '16']) == 0
    text = capsys.readouterr().out
    config = CityConfig(seed=3, size_m=(400, 300), sw_corner_m=(-100, -50), street_width_m=16)
    assert text == format_colliders(generate_city(config))


@pytest.mark.parametrize('argv, fragment', [
    (['--size-m', '400'], '--size-m must be 2 numbers "E,N"'),
    (['--size-m', '400,x'], '--size-m must be 2 numbers "E,N"'),
    (['--size-m', '400.5,300'], 'CityConfig.size_m must be 2 whole numbers, each > 0 [m], got '
                                '(400.5, 300.0)'),
    (['--sw-corner-m=10,10'], 'CityConfig.sw_corner_m must be a corner that keeps the origin '
                              'inside the city of size_m (921, 921) [m], got (10, 10)'),
    (['--street-width-m', '0'], 'CityConfig.street_width_m must be a whole number > 0 [m], got 0'),
    (['--open-block-fraction', '1.5'], 'CityConfig.open_block_fraction must be a finite number '
                                       'in [0, 1] [1], got 1.5'),
    (['-o', '/nonexistent-folder/x.csv'], 'does not exist'),
])
def test_generate_bad_input_is_a_usage_error(argv, fragment):
    with pytest.raises(UsageError) as caught:
        _run(['world', 'generate', *argv])
    assert fragment in str(caught.value)


# -- statistics -----------------------------------------------------------------------------
def test_default_city_statistics(city):
    config = CityConfig()
    assert 3500 <= len(city) <= 4200
    half_en = city.half_sizes[:, :2]
    assert half_en.min() >= 1.0 and half_en.max() <= 5.0
    assert (half_en == 5.0).mean() > 0.3           # many ~10 x 10 m boxes, as in FCND's file
    np.testing.assert_array_equal(city.lower[:, 2], 0.0)  # every box stands on the ground
    roofs = city.upper[:, 2]
    assert roofs.min() >= 3.0 and roofs.max() <= 200.0
    assert 12.0 <= np.median(roofs) <= 35.0
    low, over_100 = (roofs < 10.0).mean(), (roofs > 100.0).mean()
    assert 0.05 <= low <= 0.35 and (roofs <= 8.0).sum() > 100   # fly-over buildings
    assert 0.005 <= over_100 <= 0.06 and roofs.max() >= 150.0   # towers
    lo, hi = city.bounds()
    corner = np.array(config.sw_corner())
    assert (lo[:2] >= corner).all() and (hi[:2] <= corner + config.size_m).all()
    assert (hi[:2] - lo[:2] > 900).all()                        # comparable to FCND's 921 m
    assert config.sw_corner() == (-444, -315)                   # FCND's extent, not centred


def test_boxes_do_not_overlap(city):
    lo, hi = city.lower[:, :2], city.upper[:, :2]
    for start in range(0, len(city), 500):
        a_lo, a_hi = lo[start:start + 500, None], hi[start:start + 500, None]
        overlap = ((np.minimum(a_hi, hi) - np.maximum(a_lo, lo)) > 0).all(axis=2)
        overlap[np.arange(len(a_lo)), np.arange(start, start + len(a_lo))] = False
        assert not overlap.any()


def test_towers_cluster_downtown(city):
    config = CityConfig()
    distance = np.hypot(*(city.centers[:, :2] - config.downtown_center_m).T)
    towers = city.upper[:, 2] >= 100.0
    assert np.median(distance[towers]) < 0.7 * np.median(distance[~towers])


def test_some_blocks_are_open_squares(city):
    config = CityConfig()
    empty = 0
    for n0, n1 in config.block_spans(1):
        for e0, e1 in config.block_spans(0):
            if e1 - e0 == config.block_m and n1 - n0 == config.block_m:
                centre = [[(e0 + e1) / 2, (n0 + n1) / 2, 1.0]]
                empty += int(city.clearance(centre)[0] >= config.block_m / 2 - 1)
    assert empty >= 3


# -- free space -----------------------------------------------------------------------------
def test_free_square_around_the_origin(city):
    config = CityConfig()
    half = config.origin_free_m / 2
    assert half >= 15.0
    footprint_hits = ((city.lower[:, :2] <= half) & (city.upper[:, :2] >= -half)).all(axis=1)
    assert not footprint_hits.any()
    e, n, u = np.meshgrid(np.linspace(-half, half, 31), np.linspace(-half, half, 31),
                          [0.0, 5.0, 50.0, 199.0])
    assert not city.contains(np.column_stack([e.ravel(), n.ravel(), u.ravel()])).any()


def test_streets_are_free_with_the_safety_margin(city):
    config = CityConfig()
    assert config.street_width_m > 2 * MARGIN_M + 1
    streets_e, streets_n = config.street_spans(0), config.street_spans(1)
    assert len(streets_e) >= 10 and len(streets_n) >= 10
    points = _street_centre_points(config)
    assert not city.contains(points, margin=MARGIN_M).any()


def test_street_network_is_one_connected_free_region(city):
    config = CityConfig()
    free = ~_fcnd_grid(city, config)
    labels, _ = ndimage.label(free)  # 4-connected, like FCND's a_star moves
    corner = np.array(config.sw_corner())
    cells = np.floor(_street_centre_points(config, step_m=3.0)[:, :2] - corner).astype(int)
    cells = np.minimum(cells, np.array(config.size_m) - 1)
    street_labels = labels[cells[:, 1], cells[:, 0]]
    assert (street_labels > 0).all()
    assert len(np.unique(street_labels)) == 1
    origin = -corner
    assert labels[origin[1], origin[0]] == street_labels[0]


# -- config ---------------------------------------------------------------------------------
@pytest.mark.parametrize('overrides, field', [
    ({'seed': -1}, 'seed'),
    ({'seed': 1.5}, 'seed'),
    ({'size_m': (921,)}, 'size_m'),
    ({'size_m': (0, 921)}, 'size_m'),
    ({'size_m': (920.5, 921)}, 'size_m'),
    ({'sw_corner_m': (5, -315)}, 'sw_corner_m'),
    ({'block_m': 5}, 'block_m'),
    ({'street_width_m': float('nan')}, 'street_width_m'),
    ({'lot_size_m': (20, 30)}, 'lot_size_m'),
    ({'box_half_size_m': (0.0, 5.0)}, 'box_half_size_m'),
    ({'box_half_size_m': (3.0, 5.0)}, 'box_half_size_m'),
    ({'alley_probability': -0.1}, 'alley_probability'),
    ({'setback_max_m': 6}, 'setback_max_m'),
    ({'height_sigma': 0.0}, 'height_sigma'),
    ({'tower_height_m': (8, 200)}, 'tower_height_m'),
    ({'low_fraction': 0.9, 'tower_fraction': 0.2}, 'tower_fraction'),
    ({'origin_free_m': 'wide'}, 'origin_free_m'),
    ({'lat0_deg': 91.0}, 'lat0_deg'),
])
def test_bad_config_names_the_field(overrides, field):
    with pytest.raises(ValueError, match=rf'CityConfig\.{field}\b'):
        CityConfig(**overrides)


def test_smaller_city_keeps_the_fcnd_proportions_and_its_invariants():
    config = CityConfig(seed=5, size_m=(300, 200))
    assert config.sw_corner() == (-145, -68)
    world = generate_city(config)
    assert len(world) > 50
    lo, hi = world.bounds()
    assert (lo[:2] >= (-145, -68)).all() and (hi[:2] <= (155, 132)).all()
    assert not world.contains(_street_centre_points(config), margin=MARGIN_M).any()
    assert not world.contains([[0.0, 0.0, 1.0]], margin=14.0).any()

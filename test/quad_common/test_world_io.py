"""FCND colliders.csv I/O: axes (posX north, posY east), exact round trips, clear errors."""
from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from quad_bringup.arguments import UsageError
from quad_bringup.commands import world as world_command
from quad_common.world import World
from quad_common.world_io import (
    WorldFileNotFoundError,
    WorldFormatError,
    enu_to_fcnd,
    fcnd_to_enu,
    format_colliders,
    load_colliders,
    parse_colliders,
    save_colliders,
)

ORIGIN = 'lat0 37.792480, lon0 -122.397450'
HEADER = 'posX,posY,posZ,halfSizeX,halfSizeY,halfSizeZ'


def _write(tmp_path: Path, text: str, name: str = 'colliders.csv') -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode('utf-8'))
    return path


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.int64)


# -- axes -----------------------------------------------------------------------------------
def test_posx_is_north_and_posy_is_east(tmp_path):
    # Box 0: 100 m north of the origin, on the north-south axis, 4 m deep (north) and 14 m wide
    # (east). Box 1: 35.5 m east and 20 m south, 3 m wide and 8 m deep.
    path = _write(tmp_path, f'{ORIGIN}\n{HEADER}\n'
                            '100,0,10,2,7,10\n'
                            '-20,35.5,4,4,1.5,4\n')
    world = load_colliders(path)
    np.testing.assert_array_equal(world.centers, [[0.0, 100.0, 10.0], [35.5, -20.0, 4.0]])
    np.testing.assert_array_equal(world.half_sizes, [[7.0, 2.0, 10.0], [1.5, 4.0, 4.0]])
    np.testing.assert_array_equal(world.ids, [0, 1])
    assert world.lat0_deg == 37.79248 and world.lon0_deg == -122.39745
    # Geometry in ENU: a point 100 m north is inside box 0, one 100 m east is not.
    assert world.contains([[0.0, 100.0, 5.0]]).tolist() == [True]
    assert world.contains([[100.0, 0.0, 5.0]]).tolist() == [False]
    assert world.contains([[6.5, 100.0, 5.0]]).tolist() == [True]   # 7 m half width east
    assert world.contains([[0.0, 102.5, 5.0]]).tolist() == [False]  # 2 m half depth north


def test_save_writes_north_first(tmp_path):
    world = World(centers=[[1.0, 2.0, 3.0]], half_sizes=[[4.0, 5.0, 6.0]])  # ENU
    path = tmp_path / 'one.csv'
    save_colliders(world, path)
    assert path.read_text().splitlines() == [ORIGIN, HEADER, '2,1,3,5,4,6']


def test_axis_functions_are_inverse_swaps():
    xyz = np.random.default_rng(3).normal(size=(50, 3))
    np.testing.assert_array_equal(fcnd_to_enu(xyz)[:, 0], xyz[:, 1])
    np.testing.assert_array_equal(fcnd_to_enu(xyz)[:, 1], xyz[:, 0])
    np.testing.assert_array_equal(fcnd_to_enu(xyz)[:, 2], xyz[:, 2])
    np.testing.assert_array_equal(enu_to_fcnd(fcnd_to_enu(xyz)), xyz)


# -- round trip -----------------------------------------------------------------------------
def test_round_trip_is_bit_identical(tmp_path):
    rng = np.random.default_rng(7)
    centers = rng.normal(scale=300.0, size=(500, 3))
    centers[0] = [0.1 + 0.2, 1.0 / 3.0, -0.0]
    centers[1] = [1e-300, -5e-324, 123456789.123456789]
    half = rng.uniform(0.1, 50.0, size=(500, 3))
    half[0] = [5e-324, 1e300, 2.0 / 3.0]
    world = World(centers, half, lat0_deg=12.3456789012345, lon0_deg=-0.1)
    path = tmp_path / 'round.csv'
    save_colliders(world, path)
    back = load_colliders(path)
    np.testing.assert_array_equal(_bits(back.centers), _bits(world.centers))
    np.testing.assert_array_equal(_bits(back.half_sizes), _bits(world.half_sizes))
    assert back.lat0_deg == world.lat0_deg and back.lon0_deg == world.lon0_deg
    np.testing.assert_array_equal(back.ids, np.arange(500))
    again = tmp_path / 'again.csv'
    save_colliders(back, again)
    assert again.read_bytes() == path.read_bytes()


def test_saved_subset_gets_row_ids_and_keeps_row_order(tmp_path):
    world = World(centers=[[0, 0, 1], [10, 0, 2], [20, 0, 3]], half_sizes=np.ones((3, 3)))
    subset = world.without([0])
    save_colliders(subset, tmp_path / 'subset.csv')
    back = load_colliders(tmp_path / 'subset.csv')
    np.testing.assert_array_equal(back.ids, [0, 1])
    np.testing.assert_array_equal(back.centers, subset.centers)


def test_save_replaces_an_existing_file_and_leaves_no_temporary(tmp_path):
    path = _write(tmp_path, 'old contents that are much longer than the new map ' * 50)
    save_colliders(World(centers=[[1, 2, 3]], half_sizes=[[1, 1, 3]]), path)
    assert load_colliders(path).centers.tolist() == [[1.0, 2.0, 3.0]]
    assert [p.name for p in tmp_path.iterdir()] == ['colliders.csv']


def test_header_only_is_an_empty_world(tmp_path):
    world = load_colliders(_write(tmp_path, f'{ORIGIN}\n{HEADER}\n'))
    assert len(world) == 0
    assert format_colliders(world) == f'{ORIGIN}\n{HEADER}\n'


# -- the real file's quirks -----------------------------------------------------------------
@pytest.mark.parametrize('text', [
    f'{ORIGIN}\n{HEADER}\n-310.2389,-439.2315,85.5,5,5,85.5\n100,0,10,2,7,10\n',
    f'{ORIGIN}\r\n{HEADER}\r\n-310.2389, -439.2315, 85.5, 5, 5, 85.5\r\n100, 0, 10, 2, 7, 10\r\n',
    f'{ORIGIN}\n{HEADER}\n-310.2389,-439.2315,85.5,5,5,85.5\n100,0,10,2,7,10',
    f'{ORIGIN}\n{HEADER}\n -310.2389 ,-439.2315,85.5,5,5,85.5 \n100,0,10,2,7,10\n\n\n  \n',
    f'\ufeff{ORIGIN}\n{HEADER}\n-310.2389,-439.2315,85.5,5,5,85.5\n100,0,10,2,7,10\n',
    'lat0 37.792480,lon0 -122.397450\n posX, posY, posZ, halfSizeX, halfSizeY, halfSizeZ\n'
    '-310.2389,-439.2315,85.5,5.0,5.0,85.5\n1e2,0,10,2,7,10\n',
], ids=['plain', 'crlf-and-spaces', 'no-final-newline', 'padding-and-blank-tail', 'bom',
        'spaced-header'])
def test_real_format_quirks(tmp_path, text):
    world = load_colliders(_write(tmp_path, text))
    np.testing.assert_array_equal(world.centers, [[-439.2315, -310.2389, 85.5], [0, 100, 10]])
    np.testing.assert_array_equal(world.half_sizes, [[5, 5, 85.5], [7, 2, 10]])
    assert (world.lat0_deg, world.lon0_deg) == (37.79248, -122.39745)


# -- errors ---------------------------------------------------------------------------------
BOX = '1,2,3,4,5,6'


@pytest.mark.parametrize('text, line, problem', [
    ('', None, 'empty'),
    ('\n\n  \n', None, 'empty'),
    (f'{HEADER}\n{BOX}\n', 1, 'missing the origin line'),
    (f'{BOX}\n', 1, 'expected the origin line'),
    ('lat0 north, lon0 -122.4\n', 1, "lat0 'north' is not a number"),
    ('lat0 95.0, lon0 -122.4\n', 1, 'lat0 95.0 is not in [-90, 90]'),
    ('lat0 37.79, lon0 nan\n', 1, 'lon0 nan is not in [-180, 180]'),
    (f'{ORIGIN}\n', 2, 'missing the header'),
    (f'{ORIGIN}\nposY,posX,posZ,halfSizeX,halfSizeY,halfSizeZ\n{BOX}\n', 2, 'bad header'),
    (f'{ORIGIN}\n{BOX}\n{BOX}\n', 2, 'bad header'),
    (f'{ORIGIN}\n{HEADER}\n{BOX}\n1,2,3,4,5\n', 4, 'expected 6 comma-separated values, got 5'),
    (f'{ORIGIN}\n{HEADER}\n{BOX},7\n', 3, 'expected 6 comma-separated values, got 7'),
    (f'{ORIGIN}\n{HEADER}\n{BOX}\n{BOX}\n1;2;3;4;5;6\n', 5, 'got 1'),
    (f'{ORIGIN}\n{HEADER}\n1,2,x3,4,5,6\n', 3, "posZ 'x3' is not a number"),
    (f'{ORIGIN}\n{HEADER}\n1,,3,4,5,6\n', 3, 'posY is empty'),
    (f'{ORIGIN}\n{HEADER}\n{BOX}\nnan,2,3,4,5,6\n', 4, "posX is 'nan'; values must be finite"),
    (f'{ORIGIN}\n{HEADER}\n1,2,3,inf,5,6\n', 3, "halfSizeX is 'inf'; values must be finite"),
    (f'{ORIGIN}\n{HEADER}\n1,2,3,4,0,6\n', 3, 'halfSizeY must be > 0, got 0'),
    (f'{ORIGIN}\n{HEADER}\n{BOX}\n1,2,3,4,5,-6\n', 4, 'halfSizeZ must be > 0, got -6'),
    (f'{ORIGIN}\n{HEADER}\n{BOX}\n\n{BOX}\n', 4, 'blank line between boxes'),
])
def test_malformed_files_name_the_line_and_the_problem(tmp_path, text, line, problem):
    path = _write(tmp_path, text)
    with pytest.raises(WorldFormatError) as caught:
        load_colliders(path)
    message = str(caught.value)
    assert message.startswith(f'{path}: ')
    if line is not None:
        assert f': line {line}: ' in message
    else:
        assert ': line ' not in message
    assert problem in message
    assert isinstance(caught.value, ValueError)


def test_missing_file_is_a_file_not_found_error_naming_the_path(tmp_path):
    path = tmp_path / 'nowhere' / 'colliders.csv'
    with pytest.raises(FileNotFoundError) as caught:
        load_colliders(path)
    assert isinstance(caught.value, WorldFormatError)
    assert isinstance(caught.value, WorldFileNotFoundError)
    assert str(path) in str(caught.value)


def test_a_directory_or_a_binary_file_is_a_format_error(tmp_path):
    with pytest.raises(WorldFormatError, match='is a directory'):
        load_colliders(tmp_path)
    binary = tmp_path / 'image.png'
    binary.write_bytes(f'{ORIGIN}\n{HEADER}\n'.encode() + b'\x89PNG\xff\xfe\n')
    with pytest.raises(WorldFormatError, match=r': line 3: not UTF-8 text'):
        load_colliders(binary)


def test_parse_names_the_given_source():
    with pytest.raises(WorldFormatError, match=r'^inline map: line 3: posZ'):
        parse_colliders(f'{ORIGIN}\n{HEADER}\n1,2,?,4,5,6\n', 'inline map')


# -- quad world info ------------------------------------------------------------------------
def _run(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog='quad')
    world_command.register(parser.add_subparsers(dest='command', required=True))
    args = parser.parse_args(argv)
    return args.handler(args)


def test_world_info_json(tmp_path, capsys):
    path = _write(tmp_path, f'{ORIGIN}\n{HEADER}\n'
                            '100,0,2.5,2,7,2.5\n'     # roof 5 m, east -7..7, north 98..102
                            '-20,35.5,60,4,1.5,60\n'  # roof 120 m, east 34..37, north -24..-16
                            '0,-50,10,5,5,10\n')      # roof 20 m, east -55..-45
    assert _run(['world', 'info', str(path), '--json']) == 0
    info = json.loads(capsys.readouterr().out)
    assert info['boxes'] == 3
    assert info['east_m'] == [-55.0, 37.0] and info['north_m'] == [-24.0, 102.0]
    assert info['height_m'] == {'min': 5.0, 'median': 20.0, 'max': 120.0}
    assert info['under_10_m'] == 1 and info['over_100_m'] == 1
    assert info['file'] == str(path)


def test_world_info_text(tmp_path, capsys):
    path = _write(tmp_path, f'{ORIGIN}\n{HEADER}\n100,0,2.5,2,7,2.5\n')
    assert _run(['world', 'info', str(path)]) == 0
    out = capsys.readouterr().out
    assert 'Boxes:             1\n' in out
    assert 'East:              -7 .. 7 m (14 m)' in out
    assert 'North:             98 .. 102 m (4 m)' in out
    assert 'Under 10 m:        1 boxes' in out


@pytest.mark.parametrize('text, fragment', [
    (None, 'no such map file'),
    (f'{ORIGIN}\n{HEADER}\n1,2,3\n', 'line 3: expected 6 comma-separated values, got 3'),
])
def test_world_info_bad_input_is_a_usage_error(tmp_path, text, fragment):
    path = tmp_path / 'map.csv' if text is None else _write(tmp_path, text, 'map.csv')
    with pytest.raises(UsageError) as caught:
        _run(['world', 'info', str(path)])
    assert str(path) in str(caught.value) and fragment in str(caught.value)

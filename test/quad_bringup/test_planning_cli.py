"""quad plan and quad bench replan: JSON, exit codes, messages, plots."""
from __future__ import annotations

import json

import numpy as np

from harness import run_quad
from quad_common.paths import config_dir
from quad_common.world import World
from quad_common.world_io import load_colliders, save_colliders


def small_city(path):
    """A 200 x 200 m city: posts at the corners and a grid of 8 m blocks, 20 m tall."""
    centres = [[x, y, 0.05] for x in (-100, 100) for y in (-100, 100)]
    halves = [[0.05, 0.05, 0.05]] * 4
    for x in range(-80, 81, 20):
        for y in range(-80, 81, 20):
            centres.append([x, y, 10.0])
            halves.append([4.0, 4.0, 10.0])
    save_colliders(World(centres, halves), path)
    return path


def test_plan_json_on_the_default_city_with_negative_coordinates():
    result = run_quad('plan', '--start', '-400,-240,5', '--goal', '400,560,5', '--json')
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    for key in ('waypoints', 'path', 'cost_m', 'expansions', 'allocations', 'time_s',
                'algorithm', 'mode', 'grid_shape', 'resolution_m'):
        assert key in report, key
    assert report['algorithm'] == 'dstar_lite' and report['mode'] == 'grid2d'
    assert report['grid_shape'] == [921, 921] and report['resolution_m'] == 1.0
    assert report['waypoints'][0] == [-400.0, -240.0, 5.0]
    assert report['waypoints'][-1] == [400.0, 560.0, 5.0]
    assert len(report['waypoints']) < len(report['path'])
    # the optimal 8-connected cost lies between the straight line and the Manhattan distance
    assert np.hypot(800, 800) < report['cost_m'] < 1600
    assert report['length_m'] <= report['cost_m']
    astar = json.loads(run_quad('plan', '--start', '-400,-240,5', '--goal', '400,560,5',
                                '--algorithm', 'astar', '--json').stdout)
    assert astar['cost_m'] == report['cost_m']


def test_plan_reports_bad_points_with_exit_2():
    world = load_colliders(config_dir() / 'worlds' / 'default_city.csv')
    tall = int(np.flatnonzero(world.upper[:, 2] > 20)[0])
    east, north, _ = world.centers[tall]
    inside = run_quad('plan', '--start', '-400,-240,5', '--goal', f'{east},{north},5')
    assert inside.returncode == 2
    assert f'goal ({east:g}, {north:g}, 5) is inside building {tall}' in inside.stderr
    outside = run_quad('plan', '--start', '-4000,-240,5', '--goal', '400,560,5')
    assert outside.returncode == 2 and 'start (-4000, -240, 5) is outside the map' in \
        outside.stderr
    malformed = run_quad('plan', '--start', '1,2', '--goal', '400,560,5')
    assert malformed.returncode == 2 and '--start must be 3 numbers "E,N,U"' in malformed.stderr
    missing = run_quad('plan', '--map', 'nowhere.csv', '--start', '1,2,3', '--goal', '1,2,3')
    assert missing.returncode == 2 and 'nowhere.csv' in missing.stderr


def test_plan_without_a_path_exits_3(tmp_path):
    centres = [[x, y, 0.05] for x in (-60, 60) for y in (-60, 60)]
    halves = [[0.05, 0.05, 0.05]] * 4
    centres += [[20, 0, 15], [40, 0, 15], [30, -10, 15], [30, 10, 15]]
    halves += [[1, 11, 15], [1, 11, 15], [11, 1, 15], [11, 1, 15]]
    save_colliders(World(centres, halves), tmp_path / 'closed.csv')
    result = run_quad('plan', '--map', str(tmp_path / 'closed.csv'), '--start', '-30,0,5',
                      '--goal', '30,0,5', '--margin', '2')
    assert result.returncode == 3
    assert 'no path' in result.stderr


def test_hidden_buildings_are_not_in_the_plan(tmp_path):
    city = small_city(tmp_path / 'city.csv')
    # the straight street y = -10 between two rows of blocks; hide a block to open a diagonal
    args = ['plan', '--map', str(city), '--start', '-90,-90,5', '--goal', '90,90,5',
            '--margin', '2', '--json']
    full = json.loads(run_quad(*args).stdout)
    world = load_colliders(city)
    diagonal = [int(i) for i in world.ids if abs(world.centers[i, 0] - world.centers[i, 1]) < 1
                and len(world) > i >= 4]
    hidden = json.loads(run_quad(*args, '--hide-ids', ','.join(map(str, diagonal))).stdout)
    assert hidden['hidden_ids'] == sorted(diagonal)
    assert hidden['cost_m'] < full['cost_m']
    assert np.isclose(hidden['length_m'], np.hypot(180, 180))


def test_bench_replan_json_and_plots(tmp_path):
    city = small_city(tmp_path / 'city.csv')
    result = run_quad('bench', 'replan', '--map', str(city), '--start', '-90,-90,5',
                      '--goal', '90,90,5', '--margin', '2', '--hide-ids', '8,12,20,28,33,41',
                      '--scan-radius', '15', '--grid-sizes', '100,150',
                      '--plots', str(tmp_path / 'plots'), '--json', timeout_s=300)
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    walk = report['walk']
    assert walk['reached_goal'] and walk['events']
    for event in walk['events']:
        assert event['costs_equal']
        for algorithm in ('dstar_lite', 'astar'):
            r = event['results'][algorithm]
            assert r['found'] and r['waypoints'] and r['expansions'] >= 0
            assert set(r) >= {'allocations', 'time_s', 'cost_m'}
        assert event['robot_cell'] and event['changed_cells'] > 0
    assert report['summary']['costs_equal_every_event']
    assert [s['size_m'] for s in report['grid_sizes']] == [100.0, 150.0]
    for plot in report['plots']:
        data = open(plot, 'rb').read()
        assert data.startswith(b'\x89PNG') and len(data) > 10_000
    assert result.stderr == ''  # quiet with --json

"""``quad compare``'s table and Fig. VIII.12 data from flight documents and bags (the flights
themselves are ``quad fly``'s, tested in test_flight_graph.py)."""
from __future__ import annotations

import numpy as np
import pytest
from test_bringup_report import CITY, flight_bag

from harness import run_quad
from quad_common.world_io import save_colliders
from quad_evaluation.compare import (
    aggregate,
    discovery_series,
    markdown_table,
    merged_series,
)


def _run(events, time_ms, expansions, allocations, success=True, hover=0.0, bag='b'):
    return {'events': events, 'time_ms': time_ms, 'expansions': expansions,
            'allocations': allocations, 'success': success, 'hover_time_s': hover,
            'flight_time_s': 100.0 if success else None, 'path_length_m': 500.0,
            'wall_time_s': 300.0, 'bag': bag}


def test_a_row_summarizes_the_repairs_of_every_run_and_skips_the_first_plans():
    runs = [_run(['plan', 'repair', 'repair'], [90.0, 10.0, 20.0], [900, 100, 300],
                 [800, 10, 30], hover=0.0),
            _run(['plan', 'repair', 'repair', 'repair'], [80.0, 30.0, 40.0, 50.0],
                 [700, 200, 400, 600], [600, 20, 40, 60], success=False, hover=1.0)]
    row = aggregate('grid2d', 'dstar_lite', runs)
    latencies = [10.0, 20.0, 30.0, 40.0, 50.0]  # the first plans (90, 80 ms) are not repairs
    assert row['success'] == '1/2' and row['runs'] == 2 and row['repairs'] == 2.5
    assert row['repair_p50_ms'] == pytest.approx(np.percentile(latencies, 50)) == 30.0
    assert row['repair_p95_ms'] == pytest.approx(48.0)
    assert row['repair_max_ms'] == 50.0
    assert row['expansions_per_repair'] == pytest.approx(320.0)
    assert row['allocations_per_repair'] == pytest.approx(32.0)
    assert row['hover_time_s'] == pytest.approx(0.5)
    assert row['flight_time_s'] == 100.0  # the failed run has none
    table = markdown_table([row, aggregate('grid3d', 'astar', [_run(['plan'], [5.0], [1],
                                                                    [1])])])
    lines = table.splitlines()
    assert lines[0].startswith('| mode | planner | runs | landed | repairs | repair p50 [ms]')
    assert lines[2].startswith('| grid2d | dstar_lite | 2 | 1/2 | 2.5 | 30.0 | 48.0 | 50.0 |')
    assert '| grid3d | astar | 1 | 1/1 | 0.0 | n/a | n/a | n/a | n/a | n/a |' in lines[3]


def test_runs_merge_in_order_of_buildings_discovered():
    merged = merged_series([{'discovered': [1.0, 3.0], 'expansions': [10.0, 30.0],
                       'allocations': [1.0, 3.0]},
                      {'discovered': [2.0], 'expansions': [20.0], 'allocations': [2.0]}])
    assert merged == {'discovered': [1.0, 2.0, 3.0], 'expansions': [10.0, 20.0, 30.0],
                      'allocations': [1.0, 2.0, 3.0]}


def test_each_repair_is_paired_with_the_hidden_buildings_seen_before_it(tmp_path):
    near, far = CITY.centers[0], CITY.centers[1]  # rows 0 and 1 of the map file, both hidden
    face_near = near - [CITY.half_sizes[0][0], 0.0, 0.0]  # a voxel on each west face
    face_far = far - [CITY.half_sizes[1][0], 0.0, 0.0]
    stats = [(1.0, 1.0, {'event': 'plan', 'status': 'ok', 'time_ms': 5, 'expansions': 50,
                         'allocations': 40}),
             (3.0, 3.0, {'event': 'repair', 'status': 'ok', 'time_ms': 2, 'expansions': 7,
                         'allocations': 3}),
             (6.0, 6.0, {'event': 'repair', 'status': 'ok', 'time_ms': 3, 'expansions': 9,
                         'allocations': 4})]
    bag = flight_bag(tmp_path / 'bag', stats=stats,
                     clouds=[(2.0, [face_near]), (5.5, [face_far]), (7.0, [face_near])])
    world_file = tmp_path / 'city.csv'
    save_colliders(CITY, world_file)
    run = {'bag': str(bag), 'events': ['plan', 'repair', 'repair'],
           'expansions': [50, 7, 9], 'allocations': [40, 3, 4],
           'config': {'world': str(world_file), 'hidden_ids': [0, 1]}}  # ids = file rows
    series = discovery_series(run)
    assert series == {'discovered': [1.0, 2.0], 'expansions': [7.0, 9.0],
                      'allocations': [3.0, 4.0]}


@pytest.mark.parametrize('args, message', [
    (['--runs', '0'], '--runs must be >= 1'),
    (['--planners', 'dijkstra'], "--planners: expected some of dstar_lite, astar"),
    (['--modes', 'grid2d,hex'], '--modes: expected some of'),
])
def test_bad_options_are_refused_before_flying(tmp_path, args, message):
    out = tmp_path / 'compare'
    done = run_quad('compare', *args, '--out', str(out), timeout_s=60.0)
    assert done.returncode == 2 and message in done.stderr
    assert not out.exists()

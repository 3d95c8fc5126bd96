"""``quad fly`` before anything is launched: bad input gets a clear message and exit code 2,
and no bag is started; the default mission file is valid and its route crosses hidden
buildings; the graph it builds wires the nodes as docs/topics.md draws them."""
from __future__ import annotations

import argparse
import json

import numpy as np
import pytest

from harness import run_quad
from quad_bringup.commands.fly import config_from_args
from quad_bringup.flight import (
    FlyConfig,
    build_graph,
    check_config,
    load_mission,
)
from quad_common.world_io import load_world

DEFAULT = load_mission()


def _args(**values) -> argparse.Namespace:
    base = dict(world=None, start=None, goal=None, hide_ids=None, hide_fraction=None,
                planner=None, mode=None, seed=None, timeout=None, composed=False,
                realtime=False)
    return argparse.Namespace(**{**base, **values})


@pytest.mark.parametrize('args, message', [
    (['--start', '40.0,14.0,0'], None),  # filled in below: inside a building
    (['--goal', '5000,0,0'], 'is outside the map'),
    (['--world', 'no_such_city.csv', '--start', '0,0,0', '--goal', '1,1,0'],
     'no_such_city.csv'),
    (['--planner', 'rrt'], "unknown planner 'rrt'"),
    (['--mode', 'voronoi'], "unknown mode 'voronoi'"),
    (['--hide-ids', '99999'], 'no building with id 99999'),
    (['--start', '1,2'], '--start must be 3 numbers'),
    (['--timeout', '0'], '--timeout must be > 0'),
    (['--hide-ids', '1', '--hide-fraction', '0.1'], 'not both'),
])
def test_bad_input_is_refused_before_anything_is_launched(tmp_path, args, message):
    if message is None:  # the centre of a real building of the default city
        world = load_world('default_city')
        centre = world.centers[10]
        args = ['--start', f'{centre[0]},{centre[1]},0']
        message = f'is inside building {int(world.ids[10])}'
    bag = tmp_path / 'bag'
    done = run_quad('fly', *args, '--record', str(bag), timeout_s=60.0)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert message in done.stderr
    assert not bag.exists()  # nothing launched, nothing recorded


def test_an_existing_record_directory_is_refused(tmp_path):
    (tmp_path / 'earlier.mcap').write_bytes(b'recorded before')
    done = run_quad('fly', '--record', str(tmp_path), timeout_s=60.0)
    assert done.returncode == 2 and '--record' in done.stderr
    assert (tmp_path / 'earlier.mcap').read_bytes() == b'recorded before'  # nothing lost


def test_a_flight_is_refused_while_another_simulation_runs_on_the_domain(tmp_path, ros):
    """Two graphs on one ROS domain take each other's clocks and sensors: a second flight is
    refused (exit 2, nothing recorded) while a /clock publisher is up, and starts once it is
    gone."""
    from rosgraph_msgs.msg import Clock

    from quad_bringup.flight import busy_topics
    from quad_common.ros.qos import SENSOR_QOS

    probe = ros.node('other_simulation')
    probe.create_publisher(Clock, '/clock', SENSOR_QOS)
    bag = tmp_path / 'bag'
    done = run_quad('fly', '--record', str(bag), timeout_s=60.0)
    assert done.returncode == 2, (done.stdout, done.stderr)
    assert 'another simulation is running on ROS domain' in done.stderr
    assert '/clock' in done.stderr and 'ROS_DOMAIN_ID' in done.stderr
    assert not bag.exists()
    ros.executor.remove_node(probe)
    ros.nodes.remove(probe)
    probe.destroy_node()
    assert busy_topics(wait_s=0.5) == []  # the domain is free again


def test_the_default_mission_is_on_the_default_city_and_crosses_hidden_buildings():
    config = config_from_args(_args())
    world = check_config(config)
    assert config.world == 'default_city' and config.planner == 'dstar_lite'
    assert len(config.hidden_ids) >= 2
    # the route the planner would fly on its map passes near hidden buildings
    from quad_planning.planner import CityPlanner, PlannerConfig

    known = world.without(config.hidden_ids)
    planner = CityPlanner(known, PlannerConfig())
    start, goal = np.array(config.start), np.array(config.goal)
    start[2] = goal[2] = 5.0
    route = planner.plan(start, goal)
    assert route.found
    hidden = world.select(np.isin(world.ids, config.hidden_ids))
    legs = np.vstack([a + s * (b - a) for a, b in zip(route.waypoints[:-1],
                                                       route.waypoints[1:], strict=True)
                      for s in np.linspace(0, 1, 50)])
    assert (hidden.clearance(legs) < 5.0).sum() > 0  # some hidden building blocks the way


def test_options_override_the_mission_file_and_a_new_world_needs_its_own_points():
    config = config_from_args(_args(planner='astar', mode='grid3d', seed=7, goal='-1.5,2,0'))
    assert (config.planner, config.mode, config.seed) == ('astar', 'grid3d', 7)
    assert config.goal == [-1.5, 2.0, 0.0] and config.start == DEFAULT['start']
    assert config.resolution == DEFAULT['resolution_3d_m']
    assert config_from_args(_args(hide_ids='')).hidden_ids == []
    fraction = config_from_args(_args(hide_fraction=0.1, seed=3))
    assert len(fraction.hidden_ids) == round(0.1 * len(load_world('default_city')))
    with pytest.raises(Exception, match='--start is needed with --world'):
        config_from_args(_args(world='default_city'))


@pytest.mark.parametrize('realtime', [False, True])
def test_the_graph_wires_every_node_in_lockstep_or_real_time(realtime):
    config = FlyConfig(**{**DEFAULT, 'realtime': realtime})
    graph = build_graph(config, load_world(config.world))
    nodes = {n['name']: n for n in graph['nodes']}
    assert set(nodes) == {'sim', 'scan', 'ekf', 'planner', 'controller', 'mission'}

    def inline(name):
        return {k: v for p in nodes[name]['parameters'] if isinstance(p, dict)
                for k, v in p.items()}

    assert inline('sim')['lockstep'] is (not realtime)
    assert inline('sim')['stop_on_collision'] is True
    assert inline('planner')['hidden_ids'] == config.hidden_ids
    assert inline('planner')['lockstep'] is (not realtime)
    assert inline('mission')['lockstep'] is (not realtime)
    assert inline('mission')['goal'] == config.goal
    if realtime:
        assert 'lockstep_participants' not in inline('sim')
    else:
        assert inline('sim')['lockstep_participants'] == ['scan']
        assert inline('scan')['lockstep_wait_for'] == ['planner']
    # everything downstream of the EKF uses its odom (no remapping to the ground truth)
    assert all('remappings' not in n for n in graph['nodes'])
    json.dumps(graph)  # plain data: written as the graph file


def test_the_text_summary_says_each_fault_where_it_ended_and_the_failsafes():
    from quad_bringup.commands.fly import format_summary
    doc = {'success': False, 'reason': 'mission failed', 'wall_time_s': 20.0, 'bag': 'runs/x',
           'config': {'planner': 'dstar_lite', 'mode': 'grid2d', 'world': 'default_city',
                      'hidden_ids': [1], 'seed': 1, 'composed': True, 'realtime': False},
           'faults': [{'spec': 'gps-loss@30:20', 'start_s': 30.0, 'end_s': 50.0,
                       'final_from_start_m': 1.84}],
           'failsafes': [{'t_s': 30.52, 'text': 'failsafe: GPS lost (no fix fused for 0.52 s '
                          '> 0.5 s): holding'}], 'touchdown': 'fused height'}
    lines = format_summary(doc).splitlines()
    assert '  fault            gps-loss@30:20 from 30.0 s to 50.0 s; the flight ended 1.84 m ' \
        'from where it began' in lines
    assert '  failsafe         30.52 s GPS lost (no fix fused for 0.52 s > 0.5 s): holding' \
        in lines
    assert '  touchdown        found on the fused height' in lines
    # a flight without faults or failsafes has none of these lines
    quiet = format_summary({**doc, 'faults': [], 'failsafes': []})
    assert 'fault ' not in quiet and 'touchdown' not in quiet
    assert 'found by the clock' in format_summary({**doc, 'touchdown': 'clock'})

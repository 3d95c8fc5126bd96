"""A whole mission in one process: sim, scan, planner, mission, controller and the recorder on a
small city whose buildings next to the route are missing from the planner's map. The flight
lands at the goal after replanning around what the lidar found; its bag, replayed into the
planner with each algorithm, gives collision-free plans and stats for every event."""
from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String

from quad_bringup.bag.reader import read_messages
from quad_bringup.recorder_node import RecorderNode
from quad_common.citygen import CityConfig, generate_city
from quad_common.ros.conversions import (
    cloud_points,
    odometry_arrays,
    path_points,
    pose_stamped_msg,
)
from quad_common.ros.qos import LATCHED_QOS, SENSOR_QOS
from quad_common.world_io import save_colliders
from quad_control.controller_node import ControllerNode
from quad_control.mission_node import MissionNode
from quad_planning.experiments import buildings_near_route
from quad_planning.grid import GridConfig
from quad_planning.planner import CityPlanner, PlannerConfig
from quad_planning.planner_node import PlannerNode
from quad_sim.scan_node import ScanNode
from quad_sim.sim_node import SimNode

pytestmark = pytest.mark.slow

MARGIN_M = 5.0
ALTITUDE_M = 5.0
TO_TRUTH = ['--ros-args', '-r', 'odom:=ground_truth/odom']


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


@pytest.fixture(scope='module')
def city(tmp_path_factory):
    """A 240 m city, a start and goal on its streets, and the buildings hidden from the
    planner: the three nearest to the route it would fly on the full map."""
    world = generate_city(CityConfig(size_m=(240, 240), seed=4))
    path = tmp_path_factory.mktemp('city') / 'city.csv'
    save_colliders(world, path)
    grid = GridConfig(margin_m=MARGIN_M, altitude_m=ALTITUDE_M)
    full = CityPlanner(world, PlannerConfig(algorithm='astar', grid=grid))
    lo, hi = world.bounds()
    start = full.nearest_free([lo[0] + 30.0, lo[1] + 30.0, ALTITUDE_M])
    goal = full.nearest_free([hi[0] - 30.0, hi[1] - 30.0, ALTITUDE_M])
    route = full.plan(start, goal)
    assert route.found
    hidden = [int(i) for i in buildings_near_route(world, route.waypoints, 3,
                                                   min_height_m=ALTITUDE_M + 1.0)]
    return {'world': world, 'file': str(path), 'start': start, 'goal': goal,
            'hidden': hidden}


def _fly(ros, city, bag_dir) -> dict:
    start = [float(city['start'][0]), float(city['start'][1]), 0.0]
    goal = [float(city['goal'][0]), float(city['goal'][1]), 0.0]
    got = {'plan': [], 'planner/stats': [], 'mission/state': [], 'ground_truth/odom': []}
    probe = ros.node('probe')
    for topic, cls, qos in (('plan', Path, LATCHED_QOS),
                            ('planner/stats', DiagnosticArray, SENSOR_QOS),
                            ('mission/state', String, LATCHED_QOS),
                            ('ground_truth/odom', Odometry, SENSOR_QOS)):
        probe.create_subscription(cls, topic, lambda m, t=topic: got[t].append(m), qos)
    recorder = ros.node('recorder', RecorderNode, parameter_overrides=params(
        output=str(bag_dir), all_topics=True, discovery_period_s=0.05))
    world = city['file']
    ros.node('sim', SimNode, parameter_overrides=params(
        world_file=world, start_position_m=start, lockstep_participants=['scan']))
    ros.node('scan', ScanNode, parameter_overrides=params(world_file=world,
                                                         lockstep_report=True))
    planner = ros.node('planner', PlannerNode, cli_args=TO_TRUTH, parameter_overrides=params(
        world_file=world, hidden_ids=city['hidden'], margin_m=MARGIN_M,
        altitude_m=ALTITUDE_M))
    ros.node('controller', ControllerNode, cli_args=TO_TRUTH)
    mission = ros.node('mission', MissionNode, cli_args=TO_TRUTH, parameter_overrides=params(
        goal=goal, exit_on_complete=True))
    ros.spin_until(lambda: mission.finished.done(), 900.0, 'the end of the mission')
    ros.spin_for(0.5)
    return {'got': got, 'mission': mission, 'planner': planner, 'recorder': recorder}


def test_a_mission_through_a_city_with_hidden_buildings_and_its_bag_replayed(ros, city,
                                                                            tmp_path):
    bag = tmp_path / 'flight'
    run = _fly(ros, city, bag)
    got = run['got']
    assert run['mission'].finished.result() == 0
    states = [m.data for m in got['mission/state']]
    assert states[:4] == ['MANUAL', 'ARMING', 'PLANNING', 'TAKEOFF'] and states[-1] == 'MANUAL'
    truth = [odometry_arrays(m)['p_W'] for m in got['ground_truth/odom']]
    final = truth[-1]
    assert math.hypot(*(final[:2] - city['goal'][:2])) < 0.3 and final[2] < 0.05
    # it never touched a true building (hidden ones included)
    world = city['world']
    clearance = float(np.min(world.clearance(np.array(truth[::5]))))
    assert clearance > 0.0
    stats = [{kv.key: kv.value for kv in m.status[0].values} for m in got['planner/stats']]
    events = [s['event'] for s in stats]
    assert events[0] == 'plan' and events.count('repair') >= 1, events
    assert len(got['plan']) == len(stats)  # a plan for every search or repair
    latencies = [float(s['time_ms']) for s in stats if s['event'] == 'repair']
    assert max(latencies) < 200.0
    # the recorder stops here; the bag keeps the flight for the replay below
    ros.nodes.remove(run['recorder'])
    ros.executor.remove_node(run['recorder'])
    run['recorder'].destroy_node()
    topics = {t for t, _, _ in read_messages(bag, ['/ground_truth/odom',
                                                    '/obstacles/detected'])}
    assert topics == {'/ground_truth/odom', '/obstacles/detected'}
    for node in list(reversed(ros.nodes)):  # the replays below take the names again
        ros.executor.remove_node(node)
        node.destroy_node()
    ros.nodes.clear()
    for algorithm in ('dstar_lite', 'astar'):
        _replay(ros, city, bag, algorithm)
        for node in list(reversed(ros.nodes)):
            ros.executor.remove_node(node)
            node.destroy_node()
        ros.nodes.clear()


def _replay(ros, city, bag, algorithm: str) -> None:
    """The flight's odometry and detections into a planner: safe plans, stats for each."""
    planner = ros.node('planner', PlannerNode, parameter_overrides=params(
        world_file=city['file'], hidden_ids=city['hidden'], algorithm=algorithm,
        margin_m=MARGIN_M, altitude_m=ALTITUDE_M))
    probe = ros.node('probe')
    plans, stats = [], []
    probe.create_subscription(Path, 'plan', plans.append, LATCHED_QOS)
    probe.create_subscription(DiagnosticArray, 'planner/stats', stats.append, SENSOR_QOS)
    odom = probe.create_publisher(Odometry, 'odom', SENSOR_QOS)
    detected = probe.create_publisher(PointCloud2, 'obstacles/detected', SENSOR_QOS)
    goal = probe.create_publisher(type(pose_stamped_msg(0, [0, 0, 0])), 'goal_pose',
                                  LATCHED_QOS)
    ros.spin_until(lambda: odom.get_subscription_count() and detected.get_subscription_count(),
                   10.0, 'the planner')
    messages = list(read_messages(bag, ['/ground_truth/odom', '/obstacles/detected']))
    first = next(m for t, _, m in messages if t == '/ground_truth/odom')
    odom.publish(first)
    ros.spin_until(lambda: planner.position is not None, 5.0, 'the first odometry')
    goal.publish(pose_stamped_msg(0, city['goal']))
    ros.spin_until(lambda: len(stats) >= 1, 30.0, 'the first plan')
    found: list[np.ndarray] = []  # detections sent so far
    known_at: list[int] = [0]  # per plan: how many detection points the planner had
    for topic, _, msg in messages:
        if topic == '/ground_truth/odom':
            odom.publish(msg)
            continue
        found.append(cloud_points(msg))
        before = len(plans)
        detected.publish(msg)
        ros.spin_for(0.02)  # the planner takes it at the vehicle's position then
        known_at += [sum(len(f) for f in found)] * (len(plans) - before)
    ros.spin_for(1.0)
    assert found
    values = [{kv.key: kv.value for kv in m.status[0].values} for m in stats]
    events = [v['event'] for v in values]
    assert events[0] == 'plan' and len(events) >= 2, events
    assert all(v['status'] == 'ok' for v in values)
    assert len(plans) == len(stats) == len(known_at)
    # every plan keeps the margin from what the planner knew when it made it: its map (the
    # true world minus the hidden buildings) and the cells found so far (legs sampled every
    # 0.25 m; 0.5 m for the grid's discretization)
    known = city['world'].without(city['hidden'])
    points_found = np.vstack(found)
    for msg, count in zip(plans, known_at, strict=True):
        points = path_points(msg)
        assert len(points) >= 2
        samples = np.vstack([a + s * (b - a) for a, b in zip(points[:-1], points[1:],
                                                              strict=True)
                             for s in np.linspace(0, 1, max(2, int(np.linalg.norm(b - a)
                                                                   / 0.25)))])
        clear = float(np.min(known.clearance(samples)))
        assert clear > MARGIN_M - 0.5, (clear, count)
        if count:
            near = np.linalg.norm(samples[:, None, :2] - points_found[None, :count, :2],
                                  axis=2).min()
            assert near > MARGIN_M - 0.5, (near, count)

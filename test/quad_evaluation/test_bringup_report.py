"""Flight summaries and reports from mission bags (quad_evaluation.flight_summary, .report).

The bags are synthetic, built from real messages with known trajectories, so that every metric
has an exact expected value: a straight 100 m flight east at 10 m/s and 10 m altitude, past a
box whose nearest face is 7 m from the path.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from bag_helpers import (
    T0_NS,
    building_markers_msg,
    diagnostics_msg,
    keyframe_truth_messages,
    planner_stats_msg,
    write_messages_bag,
    write_small_bag,
)
from quad_bag.reader import BagError
from quad_common.ros.conversions import (
    cloud_msg,
    odometry_msg,
    path_msg,
    pose_stamped_msg,
    time_msg,
)
from quad_common.world import World, box_signed_distance, nearest_box
from quad_common.world_io import save_colliders
from quad_control.cascade import Setpoint
from quad_control.conversions import setpoint_msg
from quad_evaluation.flight_summary import (
    GROUND_TOLERANCE_M,
    IMPACT_SPEED_MPS,
    NOT_UPRIGHT_TILT_DEG,
    REST_SPEED_MPS,
    REST_TIME_S,
    current_targets,
    interpolate_truth,
    load_flight,
    summarize,
    summarize_flight,
    tilt_deg,
)
from quad_evaluation.report import read_fly_json, write_report

STEP_NS = 20_000_000  # 50 Hz ground truth here (a real bag has 100 Hz: same code path)
PNG_MAGIC = b'\x89PNG\r\n\x1a\n'
#: The box beside the route (nearest face y = 7, top at the flight altitude) and one far away.
NEAR = ([50.0, 12.0, 5.0], [5.0, 5.0, 5.0])
FAR = ([50.0, -100.0, 5.0], [5.0, 5.0, 5.0])
CITY = World([NEAR[0], FAR[0]], [NEAR[1], FAR[1]], ids=[42, 7])
ROUTE = [[0.0, 0.0, 10.0], [100.0, 0.0, 10.0]]
#: Search times of the five repairs [ms]: numpy's default (linear) percentiles give p50 = 30
#: and p95 = 40 + 0.8 x (50 - 40) = 48 (rank 0.95 x 4 = 3.8).
REPAIR_MS = [10.0, 20.0, 30.0, 40.0, 50.0]


def straight(t_s: float) -> np.ndarray:
    """East at 10 m/s, 10 m up [m; map ENU]."""
    return np.array([10.0 * t_s, 0.0, 10.0])


def hop(t_s: float) -> np.ndarray:
    """East at 10 m/s, up at 10 m from 1 s to 9 s, on the ground otherwise."""
    return np.array([10.0 * t_s, 0.0, 10.0 if 1.0 <= t_s <= 9.0 else 0.0])


def ns(t_s: float) -> int:
    return int(round(t_s * 1e9))


def flight_bag(path, position=straight, duration_s=10.0, *, odom_offset=None, states=(),
               goal=None, plans=(), stats=(), clouds=(), world=None, setpoints=True,
               extra=()):
    """A mission bag: /clock, /ground_truth/odom (and /odom = truth + odom_offset, variance
    0.01 m^2) and /setpoint (the truth position, moving east) every STEP_NS from t = 0, log
    time = T0_NS + simulated time; then states (t, name), goal (t, point), plans (stamp,
    recorded, waypoints), stats (stamp, recorded, values), clouds (t, points) and world markers,
    each recorded just after the clock tick of its time."""
    messages = []
    velocity = np.array([10.0, 0.0, 0.0])
    cov = np.diag([0.01, 0.01, 0.01, 0.0, 0.0, 0.0])
    for k in range(int(round(duration_s * 1e9 / STEP_NS)) + 1):
        t_ns = k * STEP_NS
        log = T0_NS + t_ns
        p = position(t_ns / 1e9)
        messages.append(('/clock', log, Clock(clock=time_msg(t_ns))))
        messages.append(('/ground_truth/odom', log + 1,
                         odometry_msg(t_ns, p, [0, 0, 0, 1], velocity, np.zeros(3))))
        if odom_offset is not None:
            messages.append(('/odom', log + 2, odometry_msg(
                t_ns, p + np.asarray(odom_offset), [0, 0, 0, 1], velocity, np.zeros(3),
                pose_cov=cov)))
        if setpoints:
            messages.append(('/setpoint', log + 3, setpoint_msg(t_ns, Setpoint(p, velocity))))
    for t_s, name in states:
        messages.append(('/mission/state', T0_NS + ns(t_s) + 5, String(data=name)))
    if goal is not None:
        messages.append(('/goal_pose', T0_NS + ns(goal[0]) + 5,
                         pose_stamped_msg(ns(goal[0]), goal[1])))
    for stamp, recorded, waypoints in plans:
        messages.append(('/plan', T0_NS + ns(recorded) + 10, path_msg(ns(stamp), waypoints)))
    for stamp, recorded, values in stats:
        messages.append(('/planner/stats', T0_NS + ns(recorded) + 11,
                         planner_stats_msg(ns(stamp), **values)))
    for t_s, points in clouds:
        messages.append(('/obstacles/detected', T0_NS + ns(t_s) + 6, cloud_msg(ns(t_s), points)))
    if world is not None:
        messages.append(('/world/markers', T0_NS + 4,
                         building_markers_msg(world.centers, world.half_sizes, world.ids)))
    messages.extend(extra)  # (topic, log time, message)
    return write_messages_bag(path, messages)


def mission(path, odom_offset=None, world=CITY, extra=()):
    """The straight flight with a whole mission around it (see the expected values below)."""
    plans = [(0.0, 0.0, ROUTE)]
    stats = [(0.0, 0.0, dict(algorithm='dstar_lite', mode='grid2d', event='plan', status='ok',
                             expansions=1000, allocations=2000, time_ms=100.0))]
    for k, (stamp, ms) in enumerate(zip([2.0, 3.0, 4.0, 5.0, 6.0], REPAIR_MS, strict=True)):
        recorded = 2.5 if stamp == 2.0 else stamp  # the first repair answered 0.5 s later
        plans.append((stamp, recorded, [straight(stamp).tolist(), ROUTE[1]]))
        stats.append((stamp, recorded, dict(algorithm='dstar_lite', mode='grid2d',
                                            event='repair', status='ok', expansions=11 + k,
                                            allocations=1, time_ms=ms)))
    plans.append((7.0, 7.0, np.zeros((0, 3))))  # a rejected repair: an empty plan, no time
    stats.append((7.0, 7.0, dict(algorithm='dstar_lite', mode='grid2d', event='repair',
                                 status='rejected')))
    states = [(0.0, 'MANUAL'), (0.0, 'PLANNING'), (0.5, 'TAKEOFF'), (1.0, 'WAYPOINT'),
              (9.0, 'LANDING'), (9.5, 'DISARMING'), (9.6, 'MANUAL')]
    clouds = [(4.0, [[50.0, 7.5, 5.5], [50.0, 7.5, 6.5]]), (5.0, [[0.0, 50.0, 5.0]])]
    return flight_bag(path, odom_offset=odom_offset, states=states,
                      goal=(0.0, [100.0, 4.0, 7.0]), plans=plans, stats=stats, clouds=clouds,
                      world=world, extra=extra)


@pytest.fixture(scope='module')
def mission_bag(tmp_path_factory):
    return mission(tmp_path_factory.mktemp('bags') / 'mission', odom_offset=(0.3, -0.4, 0.0))


# -- geometry -------------------------------------------------------------------------------
@pytest.mark.parametrize('point, expected', [
    ([0.0, 0.0, 0.0], -1.0),          # the centre: 1 m from every face, inside
    ([0.5, 0.0, 0.0], -0.5),          # inside, nearest face x = 1
    ([1.0, 0.2, 0.0], 0.0),           # on a face
    ([3.0, 0.0, 0.0], 2.0),           # outside a face
    ([2.0, 2.0, 0.0], np.sqrt(2.0)),  # outside an edge
    ([2.0, 3.0, -3.0], 3.0),          # outside a corner: sqrt(1 + 4 + 4)
])
def test_box_signed_distance_is_negative_inside_and_euclidean_outside(point, expected):
    d = box_signed_distance(np.array([point]), np.array([[-1.0, -1.0, -1.0]]),
                            np.array([[1.0, 1.0, 1.0]]))
    np.testing.assert_allclose(d, [[expected]], atol=1e-12)


def test_nearest_box_prunes_without_changing_any_distance():
    rng = np.random.default_rng(3)
    centers = rng.uniform([-300, -300, 10], [300, 300, 40], size=(400, 3))
    world = World(centers, rng.uniform(2, 15, size=(400, 3)), ids=np.arange(400) + 1000)
    walk = np.cumsum(rng.normal(0.0, 0.4, size=(3000, 3)), axis=0) + [0, 0, 20]
    brute = box_signed_distance(walk, world.lower, world.upper)
    for chunk in (256, 1):  # a chunk of one point: its bound is its distance, to rounding
        dist, rows = nearest_box(walk, world, chunk=chunk)
        np.testing.assert_array_equal(dist, brute.min(axis=1))
        np.testing.assert_array_equal(rows, brute.argmin(axis=1))
    # the unsigned clearance outside, by the plain formula (the gap per axis)
    gap = np.maximum(world.lower - walk[:, None], 0) + np.maximum(walk[:, None] - world.upper, 0)
    plain = np.sqrt((gap ** 2).sum(axis=2)).min(axis=1)
    np.testing.assert_allclose(world.clearance(walk), plain, atol=1e-12)


def test_nearest_box_of_a_point_whose_bound_rounds_above_its_distance():
    """A point of the default mission's flight where the bound of its nearest box (from the
    corners) rounded above the box's distance (from its centre and half size): the box was
    pruned, and with no candidate left nearest_box raised ValueError."""
    from quad_common.world_io import load_world
    world = load_world('default_city')
    point = np.array([[-5.481041743921149, -155.38374352159676, 5.167685545655475]])
    dist, rows = nearest_box(point, world)
    brute = box_signed_distance(point, world.lower, world.upper)[0]
    assert dist[0] == brute.min() and rows[0] == brute.argmin()


# -- the summary ----------------------------------------------------------------------------
def test_a_straight_flight_past_a_box_has_its_exact_metrics(mission_bag):
    s = summarize(mission_bag, world=CITY, hidden_ids=[42])
    assert s.sim_time_s == pytest.approx(10.0, abs=1e-12)
    assert s.path_length_m == pytest.approx(100.0, abs=1e-9)
    assert s.min_clearance_m == pytest.approx(7.0, abs=1e-6)
    assert s.nearest_building_id == 42
    assert s.min_clearance_t_s == pytest.approx(4.5, abs=1e-9)  # first sample at x = 45
    assert not s.collided and s.collision is None
    np.testing.assert_allclose(s.final_position_m, [100.0, 0.0, 10.0], atol=1e-9)
    assert s.goal_m == [100.0, 4.0, 7.0]  # the last /goal_pose
    assert s.final_error_m == pytest.approx(5.0, abs=1e-9)
    assert s.flight_time_s == pytest.approx(9.0, abs=1e-9)  # TAKEOFF 0.5 s to DISARMING 9.5 s
    assert s.landed_state == 'MANUAL'
    assert [m['state'] for m in s.mission_states][2:5] == ['TAKEOFF', 'WAYPOINT', 'LANDING']
    assert s.plans == 6 and s.replans == 5  # the empty plan and the rejected repair not counted
    assert s.first_plan_time_ms == 100.0
    assert s.repair_latency_p50_ms == pytest.approx(30.0)
    assert s.repair_latency_p95_ms == pytest.approx(48.0)
    assert s.repair_latency_max_ms == 50.0
    assert s.events == ['plan'] + ['repair'] * 6
    assert s.expansions == [1000, 11, 12, 13, 14, 15, 0]
    assert s.expansions_total == 1065 and s.allocations_total == 2005
    assert s.hover_time_s == pytest.approx(0.5, abs=1e-9)
    assert [w['wait_s'] for w in s.plan_waits] == pytest.approx([0, 0.5, 0, 0, 0, 0, 0],
                                                                abs=1e-9)
    assert s.ekf_position_rmse_m == pytest.approx(0.5, abs=1e-9)
    assert s.ekf_position_max_error_m == pytest.approx(0.5, abs=1e-9)
    assert s.hidden_detected == 1 and s.detected_voxels == 3
    json.dumps(s.to_dict())  # plain JSON
    assert s.to_dict()['collision'] is None


def test_an_explicit_goal_wins_and_the_world_comes_from_the_markers(mission_bag):
    s = summarize(mission_bag, goal=(100.0, 3.0, 6.0))
    assert s.final_error_m == pytest.approx(5.0, abs=1e-9)
    assert s.goal_m == [100.0, 3.0, 6.0]
    assert s.min_clearance_m == pytest.approx(7.0, abs=1e-6)  # /world/markers: the same city
    assert s.nearest_building_id == 42


def test_a_flight_through_a_box_is_a_collision_with_its_id(tmp_path):
    world = World([[50.0, 0.0, 5.0], FAR[0]], [[5.0, 5.0, 8.0], FAR[1]], ids=[3, 9])
    s = summarize(flight_bag(tmp_path / 'crash'), world=world)
    assert s.collided
    assert s.collision == {'t_s': pytest.approx(4.5, abs=1e-9), 'building_id': 3}
    assert s.min_clearance_m == pytest.approx(-3.0, abs=1e-9)  # 3 m below the roof at 13 m
    assert s.nearest_building_id == 3


def test_with_the_planner_in_lockstep_a_late_recorded_answer_is_no_hover(tmp_path):
    # the same mission, its bag with /lockstep/planner reports: the clock could not pass 2 s
    # before the planner answered, so the plan logged at 2.5 s was no wait
    acks = [('/lockstep/planner', T0_NS + ns(t) + 12, Clock(clock=time_msg(ns(t))))
            for t in (2.0, 3.0)]
    s = summarize(mission(tmp_path / 'bag', extra=acks), world=CITY, hidden_ids=[42])
    assert s.hover_time_s == 0.0
    assert [w['wait_s'] for w in s.plan_waits] == [0.0] * 7


def test_without_states_the_flight_and_the_hover_count_only_airborne_time(tmp_path):
    # on the ground until 1 s: the wait for the first plan (0 s to 2 s) is airborne from 1 s
    bag = flight_bag(tmp_path / 'hop', position=hop, goal=(0.0, [100.0, 0.0, 0.0]),
                     plans=[(0.0, 2.0, ROUTE)])
    s = summarize(bag, world=CITY)
    assert s.flight_time_s == pytest.approx(8.0, abs=1e-9)  # airborne samples 1 s .. 9 s
    assert s.plan_waits[0]['wait_s'] == pytest.approx(2.0, abs=1e-9)
    assert s.hover_time_s == pytest.approx(1.0, abs=1e-9)
    assert s.landed_state is None and s.ekf_position_rmse_m is None
    assert any('/mission/state' in n for n in s.notes) and any('/odom' in n for n in s.notes)


def test_the_current_target_is_the_waypoint_flown_to(mission_bag):
    flight = load_flight(mission_bag)
    t, target = current_targets(flight)
    distance = np.linalg.norm(interpolate_truth(flight, t) - target, axis=1)
    waypoint = (t >= 1.0) & (t < 9.0)  # WAYPOINT: to the route's end, 100 m - 10 m/s x t
    np.testing.assert_allclose(distance[waypoint], 100.0 - 10.0 * t[waypoint], atol=1e-9)
    np.testing.assert_allclose(distance[~waypoint], 0.0, atol=1e-9)  # the setpoint itself


def test_bad_input_names_the_path_and_what_is_missing(tmp_path):
    with pytest.raises(BagError, match='nope'):
        summarize(tmp_path / 'nope')
    bag = write_small_bag(tmp_path / 'demo')
    with pytest.raises(ValueError, match=r'demo.*/ground_truth/odom'):
        summarize(bag)


# -- the report -----------------------------------------------------------------------------
def test_the_report_writes_its_plots_and_a_summary_with_the_metrics(tmp_path):
    bag = mission(tmp_path / 'run', odom_offset=(0.3, -0.4, 0.0), world=None)
    # fly.json as quad fly writes it; the map file's ids are its rows: FAR 0, NEAR 1
    save_colliders(World([FAR[0], NEAR[0]], [FAR[1], NEAR[1]]), tmp_path / 'run' / 'city.csv')
    (tmp_path / 'run' / 'fly.json').write_text(json.dumps(
        {'world': 'city.csv', 'hidden_ids': [1], 'goal': [100.0, 6.0, 2.0],
         'start': [0.0, 0.0, 0.0], 'planner': 'dstar_lite', 'mode': 'grid2d'}))
    paths = write_report(bag)
    names = sorted(p.name for p in paths)
    assert names == ['altitude.png', 'ekf_error.png', 'planner_stats.png', 'summary.json',
                     'summary.md', 'target_distance.png', 'top_view.png']
    for path in paths:
        assert path.parent == bag / 'report' and path.stat().st_size > 1000
        if path.suffix == '.png':
            assert path.read_bytes()[:8] == PNG_MAGIC
    text = (bag / 'report' / 'summary.md').read_text()
    for value in ('| path length flown | 100.000 m |', '7.000 m (building 1 at 4.500 s)',
                  '| final error to the goal | 10.000 m |',  # fly.json's goal
                  '| repair latency p95 | 48.000 ms |', '| hover time waiting for plans | '
                  '0.500 s |', '| EKF position RMSE | 0.500 m |', '| flight time (takeoff to '
                  'landing) | 9.000 s |', '| hidden buildings detected | 1 of 1 |',
                  '| collision | no |\n| crash | none |', 'dstar_lite in grid2d',
                  '## Timing\n\nNot recorded: the bag has no /sim/diagnostics'):
        assert value in text, value
    for name in names:
        if name.endswith('.png'):
            assert f'- `{name}`: ' in text
    document = json.loads((bag / 'report' / 'summary.json').read_text())
    assert document['min_clearance_m'] == pytest.approx(7.0, abs=1e-6)


def test_without_odom_the_ekf_plot_is_skipped_with_a_note(tmp_path):
    bag = mission(tmp_path / 'run')
    paths = write_report(bag, out_dir=tmp_path / 'out', world=CITY, hidden_ids=[42])
    assert 'ekf_error.png' not in {p.name for p in paths}
    assert all(p.parent == tmp_path / 'out' for p in paths)
    text = (tmp_path / 'out' / 'summary.md').read_text()
    assert '`ekf_error.png` not written' in text
    assert '| EKF position RMSE | n/a |' in text


def test_a_bag_with_only_the_ground_truth_still_gets_a_report(tmp_path):
    bag = flight_bag(tmp_path / 'bare', position=hop, setpoints=False)
    assert sorted(p.name for p in write_report(bag)) == ['altitude.png', 'summary.json',
                                                         'summary.md', 'top_view.png']
    text = (bag / 'report' / 'summary.md').read_text()
    assert '| flight time (takeoff to landing) | 8.000 s |' in text
    for missing in ('/setpoint', '/planner/stats', '/world/markers'):
        assert missing in text.split('## Notes')[1]


def test_a_bad_fly_json_is_refused_naming_the_file(tmp_path):
    (tmp_path / 'fly.json').write_text(json.dumps({'goal': 'the tower'}))
    with pytest.raises(ValueError, match=r'fly\.json.*goal'):
        read_fly_json(tmp_path)
    (tmp_path / 'fly.json').write_text('[1, 2]')
    with pytest.raises(ValueError, match='JSON object'):
        read_fly_json(tmp_path)
    assert read_fly_json(tmp_path / 'a' / 'b' / 'bag') == ({}, None)  # looks in b and a


def test_fly_json_settings_may_be_nested_under_config(tmp_path):
    # quad fly writes {..., "config": {mission settings}, **summary}
    (tmp_path / 'fly.json').write_text(json.dumps(
        {'success': True, 'config': {'world': 'default_city', 'goal': [1, 2, 0],
                                     'hidden_ids': [5], 'planner': 'astar', 'mode': 'grid3d'},
         'hidden_ids': [5, 6], 'goal_m': [1.0, 2.0, 0.0]}))
    options, file = read_fly_json(tmp_path)
    assert file == tmp_path / 'fly.json'
    assert options == {'world': 'default_city', 'goal': [1, 2, 0], 'hidden_ids': [5, 6],
                       'planner': 'astar', 'mode': 'grid3d'}


def test_summarize_flight_reuses_loaded_data(mission_bag):
    flight = load_flight(mission_bag)
    a = summarize_flight(flight, CITY).to_dict()
    b = summarize(mission_bag, CITY).to_dict()
    assert a == b


# -- faults and failsafes -------------------------------------------------------------------
def fault_msg(t_s, spec, source, active, kind, start_s, duration_s, target=''):
    """/faults as the sim and the fault injector report a change: one status, WARN 'active'
    or OK 'ended', key-values kind, start_s, duration_s ('inf' when open-ended), target."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    msg.header.stamp = time_msg(ns(t_s))
    msg.status.append(DiagnosticStatus(
        level=DiagnosticStatus.WARN if active else DiagnosticStatus.OK, name=spec,
        hardware_id=source, message='active' if active else 'ended',
        values=[KeyValue(key='kind', value=kind), KeyValue(key='start_s', value=f'{start_s:g}'),
                KeyValue(key='duration_s', value=duration_s), KeyValue(key='target',
                                                                        value=target)]))
    return msg


FAILSAFE = 'failsafe: position estimate lost (eph 5.2 m > 5.0 m): holding'
#: (log time [s], topic, message) of the faults of ``faulty_mission``: a GPS loss 3 s to 5 s,
#: a planner crash whose start the recorder missed, a motor degraded from 6 s to the end;
#: the GPS loss's start reported twice (a resent history).
FAULT_EXTRA = [
    (3.0, '/faults', fault_msg(3.0, 'gps-loss@3:2', 'sim', True, 'gps-loss', 3, '2')),
    (3.0, '/faults', fault_msg(3.0, 'gps-loss@3:2', 'sim', True, 'gps-loss', 3, '2')),
    (3.5, '/mission/events', String(data='replanning')),
    (3.5, '/mission/events', String(data=FAILSAFE)),
    (4.5, '/faults', fault_msg(4.5, 'node-crash@4:0.5:planner', 'fault_injector', False,
                               'node-crash', 4, '0.5', 'planner')),
    (5.0, '/faults', fault_msg(5.0, 'gps-loss@3:2', 'sim', False, 'gps-loss', 3, '2')),
    (6.0, '/faults', fault_msg(6.0, 'motor-degraded@6:2', 'sim', True, 'motor-degraded', 6,
                               'inf', '2')),
    (8.0, '/mission/events', String(data='failsafe: landing')),
]


def faulty_mission(path, **kwargs):
    return mission(path, extra=[(topic, T0_NS + ns(t) + 7, msg)
                                for t, topic, msg in FAULT_EXTRA], **kwargs)


def test_faults_and_failsafes_are_summarized_from_their_topics(tmp_path):
    s = summarize(faulty_mission(tmp_path / 'bag'), world=CITY)
    # the vehicle flies east at 10 m/s from (0, 0, 10) to (100, 0, 10): where each fault began
    # and how far from there the flight ended
    assert s.faults == [
        {'spec': 'gps-loss@3:2', 'kind': 'gps-loss', 'source': 'sim', 'target': '',
         'start_s': 3.0, 'end_s': 5.0, 'duration_s': 2.0, 'position_m': [30.0, 0.0, 10.0],
         'final_from_start_m': 70.0},
        {'spec': 'node-crash@4:0.5:planner', 'kind': 'node-crash', 'source': 'fault_injector',
         'target': 'planner', 'start_s': 4.0, 'end_s': 4.5, 'duration_s': 0.5,
         'position_m': [40.0, 0.0, 10.0], 'final_from_start_m': 60.0},
        {'spec': 'motor-degraded@6:2', 'kind': 'motor-degraded', 'source': 'sim',
         'target': '2', 'start_s': 6.0, 'end_s': None, 'duration_s': None,
         'position_m': [60.0, 0.0, 10.0], 'final_from_start_m': 40.0}]
    assert s.failsafes == [{'t_s': pytest.approx(3.5, abs=1e-9), 'text': FAILSAFE},
                           {'t_s': pytest.approx(8.0, abs=1e-9), 'text': 'failsafe: landing'}]
    document = json.loads(json.dumps(s.to_dict()))
    assert [f['end_s'] for f in document['faults']] == [5.0, 4.5, None]
    assert document['failsafes'][0]['text'] == FAILSAFE


def test_an_old_bag_without_fault_topics_has_none(mission_bag):
    s = summarize(mission_bag, world=CITY)
    assert s.faults == [] and s.failsafes == [] and not s.bag_truncated
    assert s.to_dict()['faults'] == [] and s.touchdown is None  # no mission events either


@pytest.mark.parametrize('events, touchdown', [
    (['LANDING -> DISARMING: touched down (height 0.03 m above home)'], 'fused height'),
    (['failsafe: position estimate lost (eph 0.62 m > 0.6 m): holding',
      'failsafe: LANDING -> DISARMING: no touchdown seen within 9.5 s of landing: down by the '
      'clock (the estimate may be off)'], 'clock'),
    # an abort while landing begins it again: the last end counts
    (['failsafe: LANDING -> DISARMING: no touchdown seen within 9.5 s of landing: down by the '
      'clock (the estimate may be off)', 'DISARMING -> MANUAL: disarmed, mission failed',
      'LANDING -> DISARMING: touched down (height 0.00 m above home)'], 'fused height'),
    (['WAYPOINT -> LANDING: at the final waypoint'], None),
])
def test_the_summary_says_how_the_landing_found_its_touchdown(tmp_path, events, touchdown):
    extra = [('/mission/events', T0_NS + ns(8.0 + 0.1 * k), String(data=text))
             for k, text in enumerate(events)]
    s = summarize(mission(tmp_path / 'bag', extra=extra), world=CITY)
    assert s.touchdown == touchdown
    assert json.loads(json.dumps(s.to_dict()))['touchdown'] == touchdown


def test_the_report_shades_faults_and_lists_them_with_the_failsafes(tmp_path):
    from quad_evaluation import report

    bag = faulty_mission(tmp_path / 'run', odom_offset=(0.3, -0.4, 0.0))
    paths = write_report(bag, world=CITY)
    assert {'altitude.png', 'target_distance.png', 'ekf_error.png'} <= {p.name for p in paths}
    text = (bag / 'report' / 'summary.md').read_text()
    assert '| faults injected | 3 |' in text and '| failsafe actions | 2 |' in text
    faults = text.split('## Faults')[1].split('##')[0]
    assert '| `gps-loss@3:2` | gps-loss | sim | - | 3.000 s | 5.000 s | 2.000 s |' in faults
    assert ('| `motor-degraded@6:2` | motor-degraded | sim | 2 | 6.000 s | not ended (active at '
            'the end of the bag) | open-ended |') in faults
    assert f'- 3.500 s: {FAILSAFE}' in text.split('## Failsafe actions')[1]
    # on a time plot: one hatched band per fault over its interval (the open one to the
    # plot's end), one red line per failsafe
    flight = load_flight(bag)
    fig, ax = report.plt.subplots()
    ax.set_xlim(0.0, 10.0)
    report._shade_faults(ax, flight)
    bands = [p for p in ax.patches if p.get_hatch() == '//']  # Rectangles (matplotlib 3.9)
    spans = sorted((round(p.get_x(), 9), round(p.get_x() + p.get_width(), 9)) for p in bands)
    assert spans == [(3.0, 5.0), (4.0, 4.5), (6.0, 10.0)]
    assert sorted(round(line.get_xdata()[0], 9) for line in ax.lines) == [3.5, 8.0]
    assert ax.get_xlim() == (0.0, 10.0)
    report.plt.close(fig)


# -- bags cut short or split ----------------------------------------------------------------
def rewrite(src, dst, chunk_size=16384, split=None, cut=None):
    """Copy bag ``src`` into ``dst`` in chunks of ``chunk_size`` bytes; with ``split`` (a
    fraction of the messages) the rest goes to a second file written by an appending writer,
    as a restarted recorder writes it; with ``cut`` (a fraction of its size) the first file is
    then cut there, as a SIGKILL mid-chunk leaves it."""
    from quad_bag.reader import bag_info, read_raw
    from quad_bag.writer import BagWriter

    topics = {t.name: t for t in bag_info(src).topics}
    messages = list(read_raw(src))
    first = round(len(messages) * split) if split is not None else len(messages)

    def write(writer, part):
        for m in part:
            topic = topics[m.topic]
            writer.add_topic(m.topic, topic.type, topic.offered_qos_profiles)
            writer.write(m.topic, m.data, m.log_time_ns, m.publish_time_ns)
        writer.close()

    write(BagWriter(dst, chunk_size=chunk_size), messages[:first])
    if cut is not None:
        file = dst / f'{dst.name}_0.mcap'
        file.write_bytes(file.read_bytes()[:round(file.stat().st_size * cut)])
    if split is not None:
        write(BagWriter(dst, chunk_size=chunk_size, append=True), messages[first:])
    return dst


def _without_bag(summary):
    return {k: v for k, v in summary.to_dict().items() if k != 'bag'}


def test_a_split_bag_summarizes_as_the_whole(tmp_path):
    whole = faulty_mission(tmp_path / 'whole', odom_offset=(0.3, -0.4, 0.0))
    split = rewrite(whole, tmp_path / 'split', split=0.5)
    assert sorted(p.name for p in split.glob('*.mcap')) == ['split_0.mcap', 'split_1.mcap']
    assert _without_bag(summarize(split, CITY)) == _without_bag(summarize(whole, CITY))


def test_a_truncated_flight_bag_gets_a_report_of_what_it_holds(tmp_path):
    from harness import run_quad
    from quad_bag.reader import bag_info

    whole = faulty_mission(tmp_path / 'whole', odom_offset=(0.3, -0.4, 0.0))
    cut = rewrite(whole, tmp_path / 'cut', cut=0.6)
    (cut / 'metadata.yaml').unlink()  # a recorder killed before it wrote it, at worst
    info = bag_info(cut)
    assert info.truncated and 0 < info.message_count < bag_info(whole).message_count
    s = summarize(cut, CITY)
    assert s.bag_truncated and any('cut short' in n and 'cut_0.mcap' in n for n in s.notes)
    assert 3.0 < s.sim_time_s < 10.0  # what the complete chunks hold
    assert s.landed_state != 'MANUAL'  # the landing is in the lost part

    result = run_quad('report', str(cut), '--json')
    assert result.returncode == 0, result.stderr
    document = json.loads(result.stdout)
    assert document['summary']['bag_truncated'] is True
    assert {p.split('/')[-1] for p in document['files']} >= {'altitude.png', 'summary.md'}
    text = (cut / 'report' / 'summary.md').read_text()
    assert 'bag status: TRUNCATED' in text and '| bag complete | no: cut short' in text

    # a restarted recorder's second file after the cut one: the report covers both
    both = rewrite(whole, tmp_path / 'restarted', split=0.5, cut=0.5)
    s = summarize(both, CITY)
    assert s.bag_truncated and s.landed_state == 'MANUAL'
    assert s.final_position_m == pytest.approx([100.0, 0.0, 10.0])
    assert 'motor-degraded@6:2' in [f['spec'] for f in s.faults]  # in the second file
    assert any(p.name == 'summary.md' for p in write_report(both, world=CITY))


# -- crashes (ground truth at 100 Hz unless said; keyframes (t [s], east [m], up [m], tilt
# [deg]), linear between them, see bag_helpers.keyframe_states) ---------------------------
#: Takeoff at 1 s, 5 m up at 3.5 s, a landing at 0.5 m/s from 5 s to 15 s, at rest 2 degrees
#: off level (a landing's few degrees) until 17 s.
LANDING = [(0, 0, 0, 0), (1, 0, 0, 0), (3.5, 0, 5, 0), (5, 0, 5, 0), (15, 0, 0, 2),
           (17, 0, 0, 2)]
#: Issue 17's flip: 1.1 m up at 2.5 s tilted 3 degrees, 172 degrees at 3.0 s, down to the
#: ground at 3.67 m/s by 3.3 s, then lying at 86 degrees until 6 s. The tilt passes 90 degrees
#: at 2.5 + 87 / 338 = 2.757 s (2.76 s at 100 Hz, 91 degrees); the vehicle is within 0.1 m of
#: the ground from 3.2727 s (3.28 s) and at rest from 3.3 s.
FLIP = [(0, 0, 0, 0), (1, 0, 0, 0), (2.5, 0, 1.1, 3), (3.0, 0, 1.1, 172), (3.3, 0, 0, 86),
        (6.0, 0, 0, 86)]


def truth_bag(path, keyframes, rate_hz=100.0, extra=()):
    """A bag of /clock and /ground_truth/odom along keyframes, plus ``extra``."""
    return write_messages_bag(path, keyframe_truth_messages(keyframes, rate_hz) + list(extra))


def crashes_of(tmp_path, keyframes, rate_hz=100.0):
    s = summarize(truth_bag(tmp_path / 'bag', keyframes, rate_hz))
    assert s.crash == (s.crashes[0] if s.crashes else None)
    return s.crashes


def test_the_thresholds_are_the_documented_ones():
    # a landing sinks at most max_descent_mps 2 m/s; the mission's touchdown rules
    assert (IMPACT_SPEED_MPS, REST_SPEED_MPS, REST_TIME_S) == (3.0, 0.2, 0.5)
    assert (NOT_UPRIGHT_TILT_DEG, GROUND_TOLERANCE_M) == (30.0, 0.1)


def test_tilt_is_the_angle_between_body_z_and_world_up():
    half = np.radians([0.0, 30.0, 90.0, 172.0, 180.0]) / 2
    rolls = np.column_stack([np.sin(half), 0 * half, 0 * half, np.cos(half)])
    np.testing.assert_allclose(tilt_deg(rolls), [0, 30, 90, 172, 180], atol=1e-9)
    pitch_yaw = [[0, np.sin(0.25), 0, np.cos(0.25)], [0, 0, np.sin(1.0), np.cos(1.0)]]
    np.testing.assert_allclose(tilt_deg(pitch_yaw), [np.degrees(0.5), 0.0], atol=1e-9)
    assert tilt_deg([[0, 0, 0, 2.0]])[0] == 0.0  # any norm
    assert np.isnan(tilt_deg([[0, 0, 0, 0]])[0])


def test_a_landing_at_half_a_metre_per_second_is_no_crash(tmp_path):
    s = summarize(truth_bag(tmp_path / 'bag', LANDING))
    assert s.crash is None and s.crashes == []
    assert s.to_dict()['crash'] is None and s.to_dict()['crashes'] == []


@pytest.mark.parametrize('rate_hz', [100.0, 500.0])
def test_issue_17s_flip_is_a_flip_then_an_impact_then_not_upright(tmp_path, rate_hz):
    crashes = crashes_of(tmp_path, FLIP, rate_hz)
    assert [c['kind'] for c in crashes] == ['flip', 'impact', 'not_upright']
    period = 1.0 / rate_hz  # the first sample past each threshold, whatever the rate
    assert crashes[0]['t_s'] == pytest.approx(2.5 + 87 / 338, abs=period)
    assert crashes[1]['t_s'] == pytest.approx(3.0 + 1.0 / (1.1 / 0.3), abs=period)
    assert crashes[2]['t_s'] == pytest.approx(3.3, abs=1e-9)
    if rate_hz == 100.0:
        assert [c['detail'] for c in crashes] == [
            'tilt 91 deg at 2.76 s, 1.1 m up (172 deg at most)',
            '3.7 m/s down onto the ground at 3.28 s',
            'lying at 86 deg on the ground from 3.30 s (at rest 2.70 s in that run)']


@pytest.mark.parametrize('tilt, expected', [(89.5, None), (90.5, 1.5), (172.0, 1.5)])
def test_a_flip_is_a_tilt_past_90_degrees(tmp_path, tilt, expected):
    # hovering 1.1 m up, the tilt steps at 1.5 s and holds
    crashes = crashes_of(tmp_path, [(0, 0, 0, 0), (1, 0, 1.1, 0), (1.49, 0, 1.1, 0),
                                    (1.5, 0, 1.1, tilt), (3, 0, 1.1, tilt)])
    assert [(c['kind'], c['t_s']) for c in crashes] == ([] if expected is None
                                                        else [('flip', expected)])


@pytest.mark.parametrize('speed, expected', [
    (2.0, None),    # the fastest commanded sink
    (2.9, None),
    (3.1, 8.38),    # within 0.1 m of the ground from 5.5 + 8.9 / 3.1 = 8.371 s
    (6.0, 6.99),    # from 6.983 s
    (20.0, 5.95),   # 0.2 m per sample: the band is skipped, the sample before holds the speed
])
def test_an_impact_is_reaching_the_ground_faster_than_3_mps(tmp_path, speed, expected):
    # climb to 9 m at 2 m/s by 5.5 s, fall straight down at `speed`, rest level
    ground = 5.5 + 9.0 / speed
    crashes = crashes_of(tmp_path, [(0, 0, 0, 0), (1, 0, 0, 0), (5.5, 0, 9, 0),
                                    (ground, 0, 0, 0), (ground + 2, 0, 0, 0)])
    if expected is None:
        assert crashes == []
    else:
        assert [(c['kind'], c['t_s']) for c in crashes] == [('impact', expected)]
        assert crashes[0]['detail'].startswith(f'{speed:.1f} m/s down onto the ground at ')


@pytest.mark.parametrize('tilt, rest_s, creep_mps, lying', [
    (86.0, 2.0, 0.0, True),    # issue 17's vehicle on its side
    (31.0, 2.0, 0.0, True),
    (29.0, 2.0, 0.0, False),   # a hard landing's lean, not a crash
    (86.0, 0.55, 0.0, True),   # at rest 0.54 s (first to last sample)
    (86.0, 0.45, 0.0, False),  # 0.44 s: still moving after a tumble
    (86.0, 2.0, 0.15, True),   # creeping slower than 0.2 m/s is at rest
    (86.0, 2.0, 0.25, False),  # sliding
])
def test_not_upright_is_lying_tilted_at_rest_for_half_a_second(tmp_path, tilt, rest_s,
                                                              creep_mps, lying):
    # a hop landed at 0.5 m/s by 4 s; at 10 s the tilt steps to `tilt` for `rest_s` while
    # creeping east at `creep_mps`, then the vehicle slides off east at 1 m/s
    crashes = crashes_of(tmp_path, [
        (0, 0, 0, 0), (1, 0, 0, 0), (2, 0, 1, 0), (4, 0, 0, 0), (9.99, 0, 0, 0),
        (10, 0, 0, tilt), (10 + rest_s, creep_mps * rest_s, 0, tilt),
        (11 + rest_s, creep_mps * rest_s + 1, 0, tilt)])
    assert [(c['kind'], c['t_s']) for c in crashes] == ([('not_upright', 10.0)] if lying
                                                        else [])
    if lying:
        assert crashes[0]['detail'].startswith(f'lying at {tilt:.0f} deg on the ground from '
                                               '10.00 s')


def test_the_report_has_a_crash_line_and_marks_the_crashes_on_the_altitude_plot(tmp_path):
    from quad_evaluation import report

    bag = truth_bag(tmp_path / 'flip', FLIP)
    paths = write_report(bag)
    assert 'altitude.png' in {p.name for p in paths}
    text = (bag / 'report' / 'summary.md').read_text()
    assert '| collision | no |\n| crash | flip: ' in text  # next to each other
    crash = text.split('| crash | ')[1].split(' |\n')[0]
    assert crash == ('flip: tilt 91 deg at 2.76 s, 1.1 m up (172 deg at most); then impact: '
                     '3.7 m/s down onto the ground at 3.28 s; then not upright: lying at 86 '
                     'deg on the ground from 3.30 s (at rest 2.70 s in that run)')
    document = json.loads((bag / 'report' / 'summary.json').read_text())
    assert document['crash']['kind'] == 'flip'
    assert [c['kind'] for c in document['crashes']] == ['flip', 'impact', 'not_upright']
    summary = summarize(bag)
    fig, ax = report.plt.subplots()
    ax.set_xlim(0.0, 6.0)
    report._mark_crashes(ax, summary.crashes)
    assert [round(line.get_xdata()[0], 9) for line in ax.lines] == [2.76, 3.28, 3.3]
    assert [line.get_label() for line in ax.lines][0] == 'crash: flip at 2.76 s'
    assert [t.get_text() for t in ax.texts] == ['flip ', 'impact ', 'not upright ']
    report.plt.close(fig)


# -- timing health --------------------------------------------------------------------------
def sim_status(t_s, periods, late, missed, worst_ms, wall_s):
    return diagnostics_msg(ns(t_s), 'sim', lockstep='False', periods=periods,
                           late_commands=late, missed_commands=missed,
                           worst_lateness_ms=worst_ms, sim_time_s=t_s, wall_time_s=wall_s,
                           clock_rate=round(t_s / wall_s, 4) if wall_s else 0.0)


def controller_status(t_s, age_ms, worst_ms, stale, level=0):
    return diagnostics_msg(ns(t_s), 'controller', level,
                           'ok' if level == 0 else f'estimate stale: {age_ms:.0f} ms old',
                           estimate_age_ms=age_ms, worst_estimate_age_ms=worst_ms,
                           stale_commands=stale, max_estimate_age_ms=20.0)


def timing_messages():
    """A realtime landing's diagnostics: the sim's totals every second and at its end (17 s:
    8500 periods, 12 late, 3 missed, 4.5 ms worst, 17 s in 17.2 s of wall time), the
    controller's every 0.1 s, stale 3.0-3.5 s and 7.2-7.3 s (42 ms worst, 5 stale commands
    per stale report: 40), its change to WARN at 3.0 s published after the periodic OK of the
    same stamp; each controller array also carries another node's status."""
    out = []
    for t in range(18):
        periods = 500 * t
        late, missed = (0, 0) if t < 3 else (12, 3) if t > 7 else (8, 1)
        out.append(('/sim/diagnostics', T0_NS + ns(t) + 7,
                    sim_status(float(t), periods, late, missed, 0.0 if t < 3 else 4.5,
                               t * 17.2 / 17.0)))
    stale = 0
    for k in range(171):
        t = round(k * 0.1, 1)
        warn = 3.0 <= t <= 3.5 or 7.2 <= t <= 7.3
        stale += 5 if warn else 0
        worst = 6.0 if t < 3.0 else 42.0
        log = T0_NS + ns(t) + 8
        if t == 3.0:
            out.append(('/controller/diagnostics', log, controller_status(t, 6.0, 6.0, 0)))
        msg = controller_status(t, 42.0 if warn else 6.0, worst, stale, 1 if warn else 0)
        msg.status.insert(0, diagnostics_msg(0, 'other', 2).status[0])  # not the controller's
        out.append(('/controller/diagnostics', log + 1, msg))
    return out


def test_timing_health_comes_from_the_last_diagnostics(tmp_path):
    bag = truth_bag(tmp_path / 'bag', LANDING, extra=timing_messages())
    s = summarize(bag)
    assert (s.clock_rate, s.control_periods, s.late_control_periods,
            s.missed_control_periods, s.worst_lateness_ms) == (
        pytest.approx(17.0 / 17.2, abs=1e-4), 8500, 12, 3, 4.5)
    assert (s.worst_estimate_age_ms, s.stale_commands) == (42.0, 40)
    assert s.overload_warnings == [3.0, 7.2]
    assert s.crash is None and s.notes == ['no /mission/state: flight time from the '
                                           'ground-truth altitude',
                                           'no world given and no /world/markers in the bag: '
                                           'clearance not measured',
                                           'no /odom in the bag: EKF error not measured']
    document = json.loads(json.dumps(s.to_dict()))
    assert document['late_control_periods'] == 12 and document['overload_warnings'] == [3.0,
                                                                                        7.2]
    write_report(bag)
    timing = (bag / 'report' / 'summary.md').read_text().split('## Timing')[1].split('##')[0]
    for row in ('| clock rate (simulated / wall time) | 0.988 |',
                '| control periods stepped | 8500 |',
                '| late control periods (command after the step) | 12 |',
                '| missed control periods (no command, the last held) | 3 |',
                '| worst command lateness | 4.500 ms |',
                '| worst estimate age (command time - odometry stamp) | 42.000 ms |',
                '| commands on a stale estimate | 40 |',
                '| overload warnings (controller OK to WARN) | 2: at 3.000 s, 7.200 s |'):
        assert row in timing, row


def test_a_controller_that_starts_stale_warns_and_one_without_sim_diagnostics_is_none(tmp_path):
    extra = [('/controller/diagnostics', T0_NS + ns(t) + 8,
              controller_status(t, 30.0, 30.0, 1, level=1 if t < 0.5 else 0))
             for t in (0.1, 0.2, 1.0)]
    s = summarize(truth_bag(tmp_path / 'bag', LANDING, extra=extra))
    assert s.overload_warnings == [0.1]
    assert (s.worst_estimate_age_ms, s.stale_commands) == (30.0, 1)
    assert s.clock_rate is None and s.control_periods is None and s.worst_lateness_ms is None


def test_an_old_bag_has_no_timing_health_and_no_note_about_it(mission_bag):
    s = summarize(mission_bag, world=CITY)
    document = s.to_dict()
    for key in ('clock_rate', 'control_periods', 'late_control_periods',
                'missed_control_periods', 'worst_lateness_ms', 'worst_estimate_age_ms',
                'stale_commands', 'overload_warnings'):
        assert key in document and document[key] is None, key
    assert s.notes == []

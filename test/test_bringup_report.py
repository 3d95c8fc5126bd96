"""Flight summaries and reports from mission bags (quad_bringup.flight_summary, .report).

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
    planner_stats_msg,
    write_messages_bag,
    write_small_bag,
)
from quad_bringup.bag.reader import BagError
from quad_bringup.flight_summary import (
    current_targets,
    interpolate_truth,
    load_flight,
    summarize,
    summarize_flight,
)
from quad_bringup.report import read_fly_json, write_report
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

STEP_NS = 20_000_000  # 50 Hz ground truth here (a real bag has 500 Hz: same code path)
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
    dist, rows = nearest_box(walk, world, chunk=256)
    brute = box_signed_distance(walk, world.lower, world.upper)
    np.testing.assert_array_equal(dist, brute.min(axis=1))
    np.testing.assert_array_equal(rows, brute.argmin(axis=1))
    # the unsigned clearance outside, by the plain formula (the gap per axis)
    gap = np.maximum(world.lower - walk[:, None], 0) + np.maximum(walk[:, None] - world.upper, 0)
    plain = np.sqrt((gap ** 2).sum(axis=2)).min(axis=1)
    np.testing.assert_allclose(world.clearance(walk), plain, atol=1e-12)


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
                  '| collision | no |', 'dstar_lite in grid2d'):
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

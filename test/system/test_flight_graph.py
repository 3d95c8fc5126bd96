"""Issue 8's acceptance: ``quad fly`` flies the full graph (sim, scan, EKF, planner, controller,
mission, recorder; one process each, in lockstep) on a small generated city whose buildings
next to the route are missing from the planner's map, and everything is judged from its bag.

(a) the bag alone: the mission ended (DISARMING, then MANUAL) with the vehicle on the ground
    at the goal, it never touched a true building, the planner repaired its path and published
    a plan for each of its reports, the EKF's /odom and every topic of docs/topics.md's table are
    in it, and the ``--json`` document says what the bag says;
(b) the bag's /odom and detections replayed into a fresh planner with each algorithm: D* Lite
    makes the flight's plans again, every plan keeps the margin from what the planner knew,
    A* and D* Lite agree on the first plan's cost;
(c) the bag's sensors and /clock replayed into a fresh EKF node give the bag's /odom exactly
    (the sim starts the clock once every node listens, so the flight's EKF took every input
    from time 0 on, in stamp order);
(d) a second flight with the same options and seed, but every node composed in one process
    (``--composed``: the control loop's streams over the intra-process bus instead of DDS),
    gives the same ground truth, stamp for stamp: lockstep makes the flight independent of
    the process layout and of the order messages arrive in; where it does not, the failure
    says at which stamp and on which topics the two runs part.

The route is short (122 m on the full map, 35-45 s simulated; a flight takes about 1 minute
of wall time on an idle 2-core machine, 2 on a busy one), so the module takes 4-8 minutes.
"""
from __future__ import annotations

import json
import re
import time
from pathlib import Path as FilePath

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from harness import replay_ekf_inputs, run_quad
from quad_bag import bag_info, read_messages
from quad_common.citygen import CityConfig, generate_city
from quad_common.paths import config_dir
from quad_common.ros.conversions import (
    cloud_points,
    has_estimate,
    odometry_arrays,
    odometry_msg,
    path_points,
    time_ns,
)
from quad_common.ros.qos import HISTORY_QOS, LATCHED_QOS, SENSOR_QOS
from quad_common.world_io import save_colliders
from quad_estimation.ekf_node import EkfNode
from quad_evaluation.flight_summary import load_flight
from quad_evaluation.same_flight import compare_ground_truth
from quad_planning.experiments import buildings_near_route
from quad_planning.grid import GridConfig
from quad_planning.planner import CityPlanner, PlannerConfig
from quad_planning.planner_node import PlannerNode

#: Each test may take a whole flight (the first one's setup flies the module's flight).
pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

#: The planner's grid in ``quad fly`` (its defaults: config/missions/default.yaml, GridConfig).
GRID = GridConfig()
MARGIN_M, ALTITUDE_M = GRID.margin_m, GRID.altitude_m
SEED = 3
#: On the ground [m; map ENU]: the start 30 m in from the city's south-west corner (the free
#: cell nearest there), the goal about 110 m north-north-east of it; the route between them
#: bends around three buildings that are hidden from the planner.
START_EN = (-86.5, -49.5)
GOAL_EN = (-47.5, 56.5)
#: Wall time a flight may take before ``quad fly`` gives up [s] (it takes 1 minute on an
#: idle 2-core machine, 2 when it is busy); the summary of the bag follows.
FLY_TIMEOUT_S = 300.0
#: The nodes of ``quad fly``'s graph: docs/topics.md's topics they publish must all be in the bag.
FLIGHT_NODES = ('sim', 'scan', 'ekf', 'controller', 'mission', 'planner')
README_TOPICS = ('/clock', '/imu/data', '/gps/fix', '/gps/vel', '/magnetic_field',
                 '/air_pressure', '/ground_truth/odom', '/world/markers', '/odom', '/scan/points',
                 '/obstacles/detected', '/goal_pose', '/plan', '/planner/stats', '/setpoint',
                 '/mission/state', '/motor_commands', '/ekf/diagnostics')
#: The EKF node's inputs in a bag.
EKF_INPUTS = ('/imu/data', '/gps/fix', '/gps/vel', '/magnetic_field', '/air_pressure',
              '/clock')
#: Odometry messages sent between waits in the planner replay (its queue keeps 100).
ODOM_BATCH = 50


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def _legs(points: np.ndarray, step_m: float) -> np.ndarray:
    """A polyline (K, 3) sampled at least every ``step_m`` along each leg."""
    return np.vstack([a + s * (b - a) for a, b in zip(points[:-1], points[1:], strict=True)
                      for s in np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / step_m)))])


def _status(msg: DiagnosticArray) -> dict[str, str]:
    return {kv.key: kv.value for kv in msg.status[0].values}


@pytest.fixture(scope='module')
def city(tmp_path_factory):
    """A 240 m city, a start and goal on its streets about 120 m apart, and the buildings
    hidden from the planner: the three nearest to the route it would fly on the full map."""
    world = generate_city(CityConfig(size_m=(240, 240), seed=4))
    path = tmp_path_factory.mktemp('city') / 'city.csv'
    save_colliders(world, path)
    full = CityPlanner(world, PlannerConfig(algorithm='astar', grid=GRID))
    start = np.array([*START_EN, ALTITUDE_M])
    goal = np.array([*GOAL_EN, ALTITUDE_M])
    for point in (start, goal):  # free cell centres, outside every margin
        np.testing.assert_array_equal(full.nearest_free(point), point)
    route = full.plan(start, goal)
    assert route.found and 120.0 <= route.length_m <= 160.0, route.length_m
    hidden = [int(i) for i in buildings_near_route(world, route.waypoints, 3,
                                                   min_height_m=ALTITUDE_M + 1.0)]
    # without them the first plan cuts into the margin of one taller than the flight
    # altitude: the lidar finds it and the planner has to repair
    first = CityPlanner(world.without(hidden), PlannerConfig(grid=GRID)).plan(start, goal)
    tall = world.only(hidden).select(world.only(hidden).upper[:, 2] > ALTITUDE_M)
    assert first.found and float(tall.clearance(_legs(first.waypoints, 0.25)).min()) \
        < MARGIN_M
    return {'world': world, 'file': str(path), 'start': start, 'goal': goal,
            'hidden': hidden}


def _fly(city, bag: FilePath, *options: str) -> dict:
    """``quad fly`` on the city, recorded to ``bag`` (and ``options``): its exit, JSON
    document, wall time."""
    (e0, n0), (e1, n1) = city['start'][:2], city['goal'][:2]
    t0 = time.monotonic()
    done = run_quad('fly', '--world', city['file'], f'--start={e0:g},{n0:g},0',
                    f'--goal={e1:g},{n1:g},0', '--hide-ids', ','.join(map(str, city['hidden'])),
                    '--seed', str(SEED), '--record', str(bag), '--json',
                    '--timeout', f'{FLY_TIMEOUT_S:g}', *options,
                    timeout_s=FLY_TIMEOUT_S + 120.0)
    wall_s = time.monotonic() - t0
    assert (bag / 'fly.json').is_file(), (done.returncode, done.stderr[-3000:])
    return {'bag': bag, 'returncode': done.returncode, 'stderr': done.stderr,
            'doc': json.loads(done.stdout), 'wall_s': wall_s}


@pytest.fixture(scope='module')
def flight(city, tmp_path_factory):
    return _fly(city, tmp_path_factory.mktemp('flight') / 'first')


@pytest.fixture(scope='module')
def data(flight):
    return load_flight(flight['bag'])


def _readme_topics() -> set[str]:
    """The topics of docs/topics.md's table that the flight's nodes publish, with a leading /."""
    text = (FilePath(__file__).resolve().parents[2] / 'docs' / 'topics.md').read_text(
        encoding='utf-8')
    section = text.split('\n## Topics', 1)[1].split('\n#', 1)[0]
    topics = set()
    for row in section.splitlines():
        cells = [c.strip() for c in row.split('|')]
        if len(cells) < 4 or not cells[1].startswith('`'):
            continue
        if cells[3].split()[0] in FLIGHT_NODES:
            topics.update('/' + t.lstrip('/') for t in re.findall(r'`([^`<]+)`', cells[1]))
    return topics


def _outcome(flight: dict) -> str:
    """One line on how a flight went, from its ``--json`` document."""
    doc = flight['doc']

    def num(key: str, digits: int) -> str:
        value = doc.get(key)
        return 'n/a' if value is None else f'{value:.{digits}f}'
    return (f'exit {flight["returncode"]}: {doc.get("reason")}; {num("sim_time_s", 3)} s '
            f'simulated, {num("wall_time_s", 1)} s launch wall ({flight["wall_s"]:.1f} s with '
            f'the summary), last state {doc.get("landed_state")}, {doc.get("plans")} plans, '
            f'{doc.get("replans")} replans, {num("path_length_m", 1)} m flown, landed '
            f'{num("final_error_m", 3)} m from the goal')


def test_a_the_bag_shows_a_safe_mission_that_landed_at_the_goal(city, flight, data):
    doc, goal = flight['doc'], city['goal']
    print(f'\n[fly] {_outcome(flight)}')
    assert flight['returncode'] == 0 and doc['success'] is True and doc['exit_code'] == 0, \
        _outcome(flight)
    states = [state for _, state in data.states]
    assert states[-2:] == ['DISARMING', 'MANUAL'], states
    final = data.truth_p_W[-1]
    assert np.hypot(*(final[:2] - goal[:2])) < 0.3 and final[2] < 0.05, final
    # signed distance of every ground-truth sample to the nearest TRUE building (hidden ones
    # included): never inside one
    clearance = float(np.min(city['world'].nearest(data.truth_p_W)[0]))
    assert clearance > 0.0
    events = [(s['event'], s['status']) for s in data.stats]
    assert events[0] == ('plan', 'ok') and ('repair', 'ok') in events, events
    # a plan for every search or repair, stamped as its report
    assert [p.stamp_s for p in data.plans] == [s['stamp_s'] for s in data.stats]
    assert all(len(p.waypoints_W) >= 2 for p in data.plans)
    assert len(data.odom_t_s) > 0.9 * len(data.truth_t_s)  # the EKF's, at 500 Hz
    info = bag_info(flight['bag'])
    counts = {t.name: t.message_count for t in info.topics}
    expected = _readme_topics()
    assert expected >= set(README_TOPICS), sorted(set(README_TOPICS) - expected)
    assert not info.truncated
    assert all(counts.get(t, 0) > 0 for t in expected), {t: counts.get(t) for t in expected}
    # the --json document agrees with the bag
    assert doc['config']['hidden_ids'] == city['hidden'] and doc['config']['seed'] == SEED
    ground_goal = np.array([*goal[:2], 0.0])
    assert doc['final_error_m'] == pytest.approx(float(np.linalg.norm(final - ground_goal)),
                                                 abs=1e-9)
    assert doc['replans'] == sum(1 for s in data.stats if s['event'] in ('repair', 'replan')
                                 and s['status'] == 'ok')
    assert doc['min_clearance_m'] == pytest.approx(clearance, abs=1e-6)
    assert doc['sim_time_s'] == pytest.approx(data.truth_t_s[-1] - data.truth_t_s[0])


@pytest.fixture(scope='module')
def planner_inputs(flight):
    """The bag's /odom, /goal_pose and /obstacles/detected (a repeated cloud once), by stamp,
    and its /plan and /planner/stats."""
    inputs, plans, stats, seen = [], [], [], set()
    for topic, _, msg in read_messages(flight['bag'], ['/odom', '/goal_pose',
                                                       '/obstacles/detected', '/plan',
                                                       '/planner/stats']):
        if topic == '/plan':
            plans.append(msg)
        elif topic == '/planner/stats':
            stats.append(msg)
        elif topic == '/odom' and not has_estimate(msg):
            continue  # the EKF still initializing: the planner ignores these
        else:
            stamp = time_ns(msg.header.stamp)
            if topic == '/obstacles/detected':
                if stamp in seen:  # the scan repeats a cloud while the planner works
                    continue
                seen.add(stamp)
            # at one stamp: the odometry first, then what the planner handles with it
            inputs.append((stamp, topic != '/odom', topic, msg))
    # the flight's planner took the goal with the odometry it had by then: the stamp of its
    # first plan (later than the goal's when the clock moved on meanwhile; see the note)
    first = time_ns(plans[0].header.stamp) if plans else 0
    inputs = [(max(t, first) if topic == '/goal_pose' else t, order, topic, msg)
              for t, order, topic, msg in inputs]
    inputs.sort(key=lambda item: item[:2])
    return {'inputs': [(t, topic, msg) for t, _, topic, msg in inputs], 'plans': plans,
            'stats': stats}


def _replay_planner(ros, city, recorded: dict, algorithm: str) -> tuple[list, list]:
    """The flight's odometry, goal and detections into a fresh planner node in lockstep mode
    (as in the flight: each goal or detection stamped t handled with the odometry of t, each
    detection answered on lockstep/planner); its plans and reports.

    The recorder subscribes to /odom when it discovers it, and the simulator does not wait
    for it: a bag may begin after the goal was sent. The odometry the flight's planner planned
    its first path from is then rebuilt from that path's first waypoint (the vehicle's
    position, levelled to the flight altitude, as the planner plans from it).
    """
    planner = ros.node('planner', PlannerNode, parameter_overrides=params(
        world_file=city['file'], hidden_ids=city['hidden'], algorithm=algorithm,
        mode='grid2d', resolution_m=GRID.resolution_m, seed=SEED, lockstep=True))
    probe = ros.node('probe')
    plans, stats, answered = [], [], [-1]
    probe.create_subscription(Path, 'plan', plans.append, HISTORY_QOS)
    probe.create_subscription(DiagnosticArray, 'planner/stats', stats.append, HISTORY_QOS)
    probe.create_subscription(Clock, 'lockstep/planner',
                              lambda m: answered.append(time_ns(m.clock)), SENSOR_QOS)
    odom = probe.create_publisher(Odometry, 'odom', SENSOR_QOS)
    detected = probe.create_publisher(PointCloud2, 'obstacles/detected', SENSOR_QOS)
    goal = probe.create_publisher(PoseStamped, 'goal_pose', LATCHED_QOS)
    ros.spin_until(lambda: odom.get_subscription_count() and detected.get_subscription_count()
                   and goal.get_subscription_count() and probe.count_publishers('plan'),
                   10.0, 'the planner')
    sent, unsent = -1, 0  # stamp of the last odometry sent; sent since the last wait
    waiting: list[int] = []  # detections sent whose odometry has not been sent yet
    for stamp, topic, msg in recorded['inputs']:
        if topic == '/odom':
            odom.publish(msg)
            sent, unsent = stamp, unsent + 1
            if unsent < ODOM_BATCH:
                continue
        if unsent:
            ros.spin_until(lambda s=sent: planner.t_ns >= s, 30.0, f'the odometry of {sent} ns')
            unsent = 0
        due = max((s for s in waiting if s <= sent), default=None)
        if due is not None:
            ros.spin_until(lambda s=due: max(answered) >= s, 30.0,
                           f'the answers to the detections up to {due / 1e9:.3f} s')
            waiting = [s for s in waiting if s > sent]
        if topic == '/goal_pose':
            if sent != stamp:  # not in the bag: rebuilt (see the docstring)
                first = path_points(recorded['plans'][0])[0]
                print(f'\n[replay] the bag begins /odom after the goal ({stamp / 1e9:.3f} s): '
                      f'the odometry of the first plan rebuilt from its start {first}')
                odom.publish(odometry_msg(stamp, first, np.array([0.0, 0.0, 0.0, 1.0]),
                                          np.zeros(3), np.zeros(3)))
                sent = stamp
                ros.spin_until(lambda s=stamp: planner.t_ns >= s, 30.0, 'the rebuilt odometry')
            before = len(stats)
            goal.publish(msg)
            ros.spin_until(lambda b=before: len(stats) > b, 60.0, 'the first plan')
        elif topic == '/obstacles/detected':
            detected.publish(msg)
            if sent >= stamp or not stats:  # before a goal, a detection is answered at once
                ros.spin_until(lambda s=stamp: max(answered) >= s, 30.0,
                               f'the answer to the detection at {stamp / 1e9:.3f} s')
            else:
                waiting.append(stamp)
    ros.spin_until(lambda: len(stats) == 1 + planner.replans and len(plans) == len(stats),
                   10.0, 'the last plans and reports')
    return plans, stats


@pytest.mark.parametrize('algorithm', ['dstar_lite', 'astar'])
def test_b_the_planner_replayed_from_the_bag_plans_safely(ros, city, planner_inputs,
                                                          algorithm):
    inputs = planner_inputs['inputs']
    plans, stats = _replay_planner(ros, city, planner_inputs, algorithm)
    values = [_status(m) for m in stats]
    events = [v['event'] for v in values]
    assert events[0] == 'plan' and len(events) >= 2, events
    assert all(v['status'] == 'ok' for v in values), values
    assert [time_ns(p.header.stamp) for p in plans] == [time_ns(m.header.stamp) for m in stats]
    # A* and D* Lite find the same optimal cost; the flight's planner was D* Lite
    flown = [_status(m) for m in planner_inputs['stats']]
    assert float(values[0]['cost']) == float(flown[0]['cost'])
    if algorithm == 'dstar_lite':  # the flight's planner again, decision for decision
        assert events == [v['event'] for v in flown]
        assert len(plans) == len(planner_inputs['plans'])
        for replayed, recorded in zip(plans, planner_inputs['plans'], strict=True):
            assert time_ns(replayed.header.stamp) == time_ns(recorded.header.stamp)
            np.testing.assert_allclose(path_points(replayed), path_points(recorded),
                                       rtol=0, atol=1e-9)
    # every plan keeps the margin from what the planner knew when it made it: its map (the
    # true world minus the hidden buildings) and the cells found up to its stamp (legs sampled
    # every 0.25 m; 0.5 m for the grid's discretization)
    known = city['world'].without(city['hidden'])
    clouds = [(stamp, cloud_points(m)) for stamp, t, m in inputs if t == '/obstacles/detected']
    assert clouds
    for msg in plans:
        samples = _legs(path_points(msg), 0.25)
        clear = float(np.min(known.clearance(samples)))
        assert clear > MARGIN_M - 0.5, clear
        found = [c for s, c in clouds if s <= time_ns(msg.header.stamp) and len(c)]
        if found:
            points = np.vstack(found)
            near = min(float(np.linalg.norm(samples[:, None, :2] - points[None, i:i + 512, :2],
                                            axis=2).min())
                       for i in range(0, len(points), 512))
            assert near > MARGIN_M - 0.5, near


def _odom_vector(msg: Odometry) -> np.ndarray:
    a = odometry_arrays(msg)
    return np.concatenate([a[k].ravel() for k in ('p_W', 'q_WB', 'v_B', 'omega_B', 'pose_cov',
                                                   'twist_cov')])


def test_c_the_ekf_replayed_from_the_bag_gives_the_recorded_odometry(ros, city, flight):
    inputs, recorded, diagnostics = [], {}, {}
    for topic, _, msg in read_messages(flight['bag'], [*EKF_INPUTS, '/odom',
                                                       '/ekf/diagnostics']):
        if topic == '/odom':
            recorded[time_ns(msg.header.stamp)] = msg
        elif topic == '/ekf/diagnostics':
            diagnostics[time_ns(msg.header.stamp)] = _status(msg)
        else:
            inputs.append((topic, msg))
    base = config_dir()
    # the replay starts from the simulator's first sample, as the flight's EKF did
    first = {}
    for topic, msg in inputs:
        if topic != '/clock':
            first.setdefault(topic, time_ns(msg.header.stamp))
    for topic in ('/imu/data', '/gps/fix', '/gps/vel', '/magnetic_field', '/air_pressure'):
        if first.get(topic, -1) != 0:  # the sim publishes time 0's sensors once all listen
            pytest.fail(f'the bag begins {topic} at {first.get(topic, -1) / 1e9:.3f} s, not at '
                        '0: the recorder subscribed after the simulator had started, so a '
                        'replay cannot start where the flight\'s EKF started')
    ekf = ros.node('ekf', EkfNode, cli_args=[
        '--ros-args', '--params-file', str(base / 'vehicle.yaml'),
        '--params-file', str(base / 'ekf.yaml')], parameter_overrides=params(
        world_file=city['file']))
    replayed_diagnostics = {}
    ros.node('diagnostics_probe').create_subscription(
        DiagnosticArray, 'ekf/diagnostics',
        lambda m: replayed_diagnostics.__setitem__(time_ns(m.header.stamp), _status(m)),
        SENSOR_QOS)
    estimates = replay_ekf_inputs(ros, ekf, inputs)
    ros.spin_for(0.2)
    # the recorder subscribes to /odom a little after the EKF starts publishing: the bag may
    # lack the first estimates, never later ones
    assert recorded and set(recorded) <= set(estimates)
    assert all(t < min(recorded) for t in set(estimates) - set(recorded))
    stamps = sorted(recorded)
    gaps = np.array([np.abs(_odom_vector(estimates[t]) - _odom_vector(recorded[t])).max()
                     for t in stamps])
    bad = np.flatnonzero(gaps > 1e-9)
    if len(bad):
        first = stamps[bad[0]]
        # where the flight's own diagnostics first disagree with the replay's: what the
        # flight's EKF accepted and rejected (an EKF that subscribed late never had the first
        # inputs; one that lags applies an input that arrives after /clock passed its stamp
        # at once, out of stamp order, and loses what overflows its keep-last queues)
        parted = next((t for t in sorted(diagnostics) if t in replayed_diagnostics
                       and diagnostics[t] != replayed_diagnostics[t]), None)
        detail = ''
        if parted is not None:
            flown, again = diagnostics[parted], replayed_diagnostics[parted]
            keys = [k for k in flown if flown[k] != again.get(k) and 'nis' not in k][:8]
            detail = (f'; the /ekf/diagnostics first differ at {parted / 1e9:.3f} s: ' +
                      ', '.join(f'{k} {flown[k]} (flight) vs {again.get(k)} (replay)'
                                for k in keys))
        pytest.fail(f'{len(bad)} of {len(stamps)} recorded /odom messages differ from the '
                    f'replay by more than 1e-9, the first at {first / 1e9:.3f} s (the first '
                    f'recorded is at {stamps[0] / 1e9:.3f} s), max {gaps.max():.3g}{detail}')



#: Topics compared message by message when two runs differ (/planner/stats separately: its
#: time_ms is wall time).
DIVERGENCE_TOPICS = ('/clock', '/imu/data', '/gps/fix', '/gps/vel', '/magnetic_field',
                     '/air_pressure', '/ground_truth/odom', '/odom', '/ekf/diagnostics',
                     '/setpoint', '/motor_commands', '/scan/points', '/obstacles/detected',
                     '/goal_pose', '/plan', '/lockstep/scan', '/lockstep/planner')


def _stamped(bag: FilePath) -> dict[str, dict[int, set[str]]]:
    """Every stamped message of a bag as text, by topic and stamp [ns] (the header stamp, or
    a Clock's time). Decoded, not raw: CDR's alignment padding holds whatever the serializer's
    buffer held, so equal messages need not be equal bytes."""
    out: dict[str, dict[int, set[str]]] = {}
    for topic, _, msg in read_messages(bag, DIVERGENCE_TOPICS):
        stamp = time_ns(msg.clock if topic.startswith(('/clock', '/lockstep'))
                        else msg.header.stamp)
        out.setdefault(topic, {}).setdefault(stamp, set()).add(repr(msg))
    return out


def _seconds(stamps: list[int]) -> str:
    return f'{stamps[0] / 1e9:.3f} s' if stamps else '-'


def _divergence(bag_a: FilePath, bag_b: FilePath, a, b) -> str:
    """Where two flights' bags part: per topic, the first stamp whose messages differ and the
    first stamp only one bag has (inside both bags' time span), earliest first."""
    raw_a, raw_b = _stamped(bag_a), _stamped(bag_b)
    rows = []
    for topic in DIVERGENCE_TOPICS:
        x, y = raw_a.get(topic, {}), raw_b.get(topic, {})
        if not x or not y:
            rows.append((-1, f'{topic}: in one bag only ({len(x)} vs {len(y)} stamps)'))
            continue
        span = (max(min(x), min(y)), min(max(x), max(y)))
        differ = sorted(t for t in set(x) & set(y) if x[t] != y[t])
        lonely = sorted(t for t in set(x) ^ set(y) if span[0] <= t <= span[1])
        repeats = sum(len(v) > 1 for d in (x, y) for v in d.values())
        if differ or lonely or repeats:
            rows.append((min(differ[:1] + lonely[:1] + [span[1]]),
                         f'{topic}: {len(x)} vs {len(y)} stamps; content differs at '
                         f'{len(differ)} stamps, first at {_seconds(differ)}; only in one bag '
                         f'first at {_seconds(lonely)} (the bags start at {min(x) / 1e9:g} '
                         f'and {min(y) / 1e9:g} s)'
                         + (f'; {repeats} stamps repeated with other content'
                            if repeats else '')))
    decisions = [[(s['stamp_s'], s['event'], s['status'], s.get('cost')) for s in f.stats]
                 for f in (a, b)]
    lines = [f'the runs differ: {len(a.truth_t_s)} vs {len(b.truth_t_s)} ground-truth '
             f'stamps, {a.truth_t_s[-1]:.3f} vs {b.truth_t_s[-1]:.3f} s simulated',
             *[f'  {text}' for _, text in sorted(rows)],
             f'  mission states: {[(round(t, 3), s) for t, s in a.states]}',
             f'              vs  {[(round(t, 3), s) for t, s in b.states]}',
             f'  planner decisions: {decisions[0]}', f'                 vs  {decisions[1]}']
    return '\n'.join(lines)


def test_d_a_composed_flight_with_the_same_seed_has_the_same_ground_truth(city, flight, data,
                                                                           tmp_path_factory):
    second = _fly(city, tmp_path_factory.mktemp('flight') / 'second', '--composed')
    again = load_flight(second['bag'])
    print(f'\n[fly again, composed] {_outcome(second)}')
    # the mission: the same states, to its end (MANUAL after DISARMING)
    names = [state for _, state in data.states]
    assert names == [state for _, state in again.states] and names[-2:] == ['DISARMING',
                                                                           'MANUAL']
    # bit for bit up to the mission's end (quad_evaluation.same_flight says why there)
    same = compare_ground_truth(data, again)['identical']
    assert same, (f'first flight: {_outcome(flight)}\nsecond flight: {_outcome(second)}\n'
                  + _divergence(flight['bag'], second['bag'], data, again))

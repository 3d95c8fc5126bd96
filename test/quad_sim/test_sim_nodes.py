"""Sim and scan nodes, for real: rates in simulated time, lockstep, determinism, bad input."""
from __future__ import annotations

import subprocess

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, MagneticField, NavSatFix, PointCloud2

from harness import PYTHON
from quad_common import atmosphere
from quad_common.ros.conversions import cloud_points, motor_command_msg, odometry_arrays, time_ns
from quad_common.ros.qos import SENSOR_QOS
from quad_common.vehicle import VehicleParams
from quad_common.world_io import load_world
from quad_sim.scan_node import ScanNode
from quad_sim.sim_node import MISSED_AFTER_S, SimNode, StepTiming

HOVER_N = VehicleParams().mass_kg * VehicleParams().gravity_mps2 / 4


class Pilot:
    """Answers every /clock with a motor command stamped with that time (a stand-in
    controller: constant thrusts)."""

    def __init__(self, ros, thrusts, stop_ns: int) -> None:
        self.node = ros.node('pilot')
        self.thrusts = np.asarray(thrusts, dtype=float)
        self.stop_ns = stop_ns
        self.clock_ns = -1
        self.pub = self.node.create_publisher(JointState, 'motor_commands', SENSOR_QOS)
        self.node.create_subscription(Clock, '/clock', self._on_clock, SENSOR_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self.clock_ns = time_ns(msg.clock)
        if self.clock_ns < self.stop_ns:
            self.pub.publish(motor_command_msg(self.clock_ns, self.thrusts))


def listen(ros, topics: dict[str, type]) -> dict[str, list]:
    node = ros.node('listener')
    got: dict[str, list] = {t: [] for t in topics}
    for topic, cls in topics.items():
        node.create_subscription(cls, topic, lambda m, t=topic: got[t].append(m), SENSOR_QOS)
    return got


def sim_node(ros, **params):
    overrides = [Parameter(k, value=v) for k, v in {'armed_at_start': True, **params}.items()]
    return ros.node('sim', SimNode, parameter_overrides=overrides)


def test_rates_in_simulated_time(ros):
    got = listen(ros, {'imu/data': Imu, 'gps/fix': NavSatFix, 'magnetic_field': MagneticField,
                       'air_pressure': FluidPressure, 'ground_truth/odom': Odometry})
    sim_node(ros, start_position_m=[0.0, 0.0, 10.0])
    pilot = Pilot(ros, [HOVER_N] * 4, stop_ns=1_000_000_000)
    ros.spin_until(lambda: pilot.clock_ns >= 1_000_000_000 and
                   len(got['ground_truth/odom']) >= 100, 60.0, '1 s of simulated time')
    ros.spin_for(0.3)

    def after_start(topic):  # t = 0 may come before the subscriptions match: count from there
        return [time_ns(m.header.stamp) for m in got[topic] if time_ns(m.header.stamp) > 0]

    # while waiting (for the pilot's first command at 0, after it stopped at 1 s) the sim
    # repeats the last ground truth and, as nobody answered it, the last IMU sample (a
    # heartbeat): only those, and each time once
    for topic in ('ground_truth/odom', 'imu/data'):
        stamps = [time_ns(m.header.stamp) for m in got[topic]]
        assert {t for t in stamps if stamps.count(t) > 1} <= {0, 1_000_000_000}, topic
        got[topic] = list({time_ns(m.header.stamp): m for m in got[topic]}.values())

    assert after_start('imu/data') == [4_000_000 * k for k in range(1, 251)]  # 250 Hz
    assert after_start('magnetic_field') == [10_000_000 * k for k in range(1, 101)]  # 100 Hz
    assert after_start('air_pressure') == [10_000_000 * k for k in range(1, 101)]  # 100 Hz
    assert after_start('gps/fix') == [100_000_000 * k for k in range(1, 11)]  # 10 Hz
    assert after_start('ground_truth/odom') == [8_000_000 * k for k in range(1, 126)]  # 125 Hz
    truth = got['ground_truth/odom'][-1]
    assert truth.header.frame_id == 'map' and truth.child_frame_id == 'base_link'
    imu = got['imu/data'][-1]
    assert imu.header.frame_id == 'base_link'
    assert abs(imu.linear_acceleration.z - 9.80665) < 5 * np.sqrt(
        imu.linear_acceleration_covariance[8])  # hovering: +g on z, within noise
    # the barometer in pascals with its variance (0.1 m: 1.44 Pa^2), at 10 m above the
    # origin (0 m: the ISA's sea level), from base_link
    baro = got['air_pressure'][-1]
    assert baro.header.frame_id == 'base_link'
    assert baro.variance == pytest.approx(1.44, abs=0.01)
    height = [atmosphere.altitude_m(m.fluid_pressure) for m in got['air_pressure']]
    assert abs(np.mean(height) - 10.0) < 0.1 and 0.07 < np.std(height) < 0.13


def test_lockstep_waits_for_commands(ros):
    got = listen(ros, {'/clock': Clock})
    sim_node(ros)
    ros.spin_until(lambda: got['/clock'], 10.0, 'the first clock')
    # with no controller, a bounded look (0.5 s): the clock stays at zero (heartbeats repeat it)
    ros.spin_for(0.5)
    assert all(time_ns(m.clock) == 0 for m in got['/clock'])
    # one command for t = 0 advances exactly one period, then time waits again
    pub = ros.node('one_shot').create_publisher(JointState, 'motor_commands', SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the sim to subscribe')
    pub.publish(motor_command_msg(0, [HOVER_N] * 4))
    ros.spin_until(lambda: time_ns(got['/clock'][-1].clock) == 4_000_000, 10.0, 'one step')
    ros.spin_for(0.5)
    assert max(time_ns(m.clock) for m in got['/clock']) == 4_000_000  # one 4 ms period


def _run(ros, seed: int, steps: int) -> np.ndarray:
    got = listen(ros, {'ground_truth/odom': Odometry})
    sim_node(ros, seed=seed, start_position_m=[0.0, 0.0, 5.0])
    stop = steps * 4_000_000  # 4 ms periods
    pilot = Pilot(ros, [HOVER_N * 1.02, HOVER_N, HOVER_N, HOVER_N * 1.02], stop_ns=stop)
    ros.spin_until(lambda: pilot.clock_ns >= stop and any(
        time_ns(m.header.stamp) == stop for m in got['ground_truth/odom']), 60.0, 'the run')
    rows = [np.concatenate([odometry_arrays(m)['p_W'], odometry_arrays(m)['q_WB']])
            for m in got['ground_truth/odom'] if 0 < time_ns(m.header.stamp) <= stop]
    return np.array(rows)


def test_two_lockstep_runs_with_the_same_seed_are_identical():
    from harness import RosHarness
    runs = []
    for _ in range(2):
        ros = RosHarness()
        try:
            runs.append(_run(ros, seed=7, steps=150))
        finally:
            ros.close()
    assert runs[0].shape[1] == 7 and len(runs[0]) >= 75  # 0.6 s of ground truth at 125 Hz
    assert np.array_equal(runs[0], runs[1])
    assert np.abs(runs[0][-1, :3] - runs[0][0, :3]).max() > 1e-3  # it did move


def test_bad_commands_are_rejected_and_the_last_valid_one_held(ros):
    # an integer for a float parameter is fine
    node = sim_node(ros, start_position_m=[0.0, 0.0, 10.0], physics_rate_hz=1000)
    pub = ros.node('bad_pilot').create_publisher(JointState, 'motor_commands', SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the sim to subscribe')
    pub.publish(motor_command_msg(0, [HOVER_N] * 4))
    ros.spin_until(lambda: node.sim.t_ns == 4_000_000, 10.0, 'one step')
    # each bad command answers its period: rejected, the last valid one held, time goes on
    for k, bad in enumerate(([np.nan, 1, 1, 1], [1, 1, 1, 99.0], [-1, 1, 1, 1])):
        pub.publish(motor_command_msg(node.sim.t_ns, bad))
        ros.spin_until(lambda k=k: node.sim.t_ns == 4_000_000 * (k + 2), 10.0, 'a step')
    assert node.sim.rejected_commands == 3
    assert np.allclose(node.sim.command, HOVER_N)
    # a command for a time already past changes nothing
    pub.publish(motor_command_msg(0, [0.2] * 4))
    ros.spin_for(0.3)
    assert node.sim.t_ns == 16_000_000 and np.allclose(node.sim.command, HOVER_N)


def test_an_unknown_world_file_fails_at_start_up():
    result = subprocess.run([PYTHON, '-m', 'quad_sim.sim_node', '--ros-args', '-p',
                             'world_file:=no_such_city.csv'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 2
    assert "world_file 'no_such_city.csv'" in result.stderr


def test_the_scanner_reports_each_new_cell_once(ros):
    got = listen(ros, {'obstacles/detected': PointCloud2, 'scan/points': PointCloud2,
                       'lockstep/scan': Clock})
    # resting in a street of the default city (thrust below weight): the same view every scan
    sim_node(ros, start_position_m=[-400.0, -240.0, 0.0], lockstep_participants=['scan'])
    ros.node('scan', ScanNode, parameter_overrides=[Parameter('lockstep_report', value=True)])
    pilot = Pilot(ros, [HOVER_N / 2] * 4, stop_ns=500_000_000)
    ros.spin_until(lambda: pilot.clock_ns >= 500_000_000, 60.0, '0.5 s with scans')
    ros.spin_for(0.3)
    stamps = [time_ns(m.header.stamp) for m in got['scan/points']]
    # 10 Hz, each scan from the ground truth (125 Hz, every 8 ms) at or just before its time
    assert [t for t in stamps if t > 0] == [96_000_000, 200_000_000, 296_000_000, 400_000_000,
                                            496_000_000]
    cells = np.vstack([cloud_points(m) for m in got['obstacles/detected']])
    assert len(cells) == len(np.unique(np.round(cells, 6), axis=0))  # each cell once
    # standing still: only the first scan finds new cells
    assert len({time_ns(m.header.stamp) for m in got['obstacles/detected']}) == 1
    hits = cloud_points(got['scan/points'][0])
    assert len(hits) > 10 and np.linalg.norm(hits[:, :2] - [-400, -240], axis=1).max() <= 30.01
    assert got['lockstep/scan'] and time_ns(got['lockstep/scan'][-1].clock) >= 496_000_000


def test_a_lidar_blackout_delivers_no_scans_and_time_goes_on(ros):
    # blacked out from 0.2 s for 0.2 s: no scan/points at 0.2 and 0.296 s (an empty cloud would be
    # open sky to the mission, no cloud is a silent lidar), while the lockstep reports go on
    got = listen(ros, {'scan/points': PointCloud2, 'lockstep/scan': Clock,
                       'faults': DiagnosticArray})
    sim_node(ros, start_position_m=[-400.0, -240.0, 0.0], lockstep_participants=['scan'])
    ros.node('scan', ScanNode, parameter_overrides=[
        Parameter('lockstep_report', value=True),
        Parameter('faults', value=['lidar-blackout@0.2:0.2'])])
    pilot = Pilot(ros, [HOVER_N / 2] * 4, stop_ns=600_000_000)
    ros.spin_until(lambda: pilot.clock_ns >= 600_000_000, 60.0, '0.6 s with a blackout')
    ros.spin_for(0.3)
    stamps = sorted({time_ns(m.header.stamp) for m in got['scan/points']} - {0})
    # the scans due at 0.1, 0.4, 0.5 and 0.6 s, from the ground truth (every 8 ms) at or just
    # before each
    assert stamps == [96_000_000, 400_000_000, 496_000_000, 600_000_000]
    assert all(len(cloud_points(m)) > 10 for m in got['scan/points'])  # no empty clouds
    reports = {time_ns(m.clock) for m in got['lockstep/scan']}
    # done up to the instant before the next scan: after the scans at 96, 200 and 296 ms
    assert {199_999_999, 295_999_999, 399_999_999} <= reports  # the blackout's scans too
    assert [s.message for m in got['faults'] for s in m.status] == ['active', 'ended']


def test_a_scan_with_detections_holds_time_until_the_listed_nodes_answer(ros):
    got = listen(ros, {'obstacles/detected': PointCloud2, 'lockstep/scan': Clock})
    sim_node(ros, start_position_m=[-400.0, -240.0, 0.0], lockstep_participants=['scan'])
    ros.node('scan', ScanNode, parameter_overrides=[
        Parameter('lockstep_report', value=True),
        Parameter('lockstep_wait_for', value=['planner'])])
    planner = ros.node('fake_planner').create_publisher(Clock, 'lockstep/planner', SENSOR_QOS)
    pilot = Pilot(ros, [HOVER_N / 2] * 4, stop_ns=300_000_000)
    ros.spin_until(lambda: got['obstacles/detected'], 30.0, 'the first detections')
    ros.spin_for(1.0)  # the planner has not answered: time stands at the scan
    detected_ns = time_ns(got['obstacles/detected'][0].header.stamp)
    assert pilot.clock_ns == detected_ns
    assert all(time_ns(m.clock) < detected_ns for m in got['lockstep/scan'])
    planner.publish(Clock(clock=got['obstacles/detected'][0].header.stamp))
    ros.spin_until(lambda: pilot.clock_ns >= 300_000_000, 60.0, 'time moving on')
    assert time_ns(got['lockstep/scan'][-1].clock) >= 296_000_000


def test_time_starts_only_once_the_listed_topics_are_subscribed(ros):
    node = sim_node(ros, start_position_m=[0.0, 0.0, 10.0],
                    start_when_subscribed=['imu/data:1'], start_settle_s=0.3)
    pilot = Pilot(ros, [HOVER_N] * 4, stop_ns=100_000_000)
    ros.spin_for(1.0)  # commands come, nobody takes imu/data: time stands at 0
    assert node.sim.t_ns == 0 and not node.started
    got = listen(ros, {'imu/data': Imu})
    ros.spin_until(lambda: pilot.clock_ns >= 100_000_000, 30.0, 'time to start')
    stamps = [time_ns(m.header.stamp) for m in got['imu/data']]
    assert stamps[0] == 0  # the sensors of time 0 reach the late subscriber
    assert stamps[:5] == [0, 4_000_000, 8_000_000, 12_000_000, 16_000_000]  # 250 Hz
    with pytest.raises(ValueError, match='expected topic:count'):
        sim_node(ros, start_when_subscribed=['imu/data'])


def test_a_collision_ends_the_sim_node_with_the_building_named(ros):
    world = load_world('default_city')
    row = 100
    centre = world.centers[row].copy()
    centre[2] = 0.5  # inside the building, half a metre above the ground
    node = sim_node(ros, start_position_m=centre.tolist(), stop_on_collision=True)
    Pilot(ros, [HOVER_N / 2] * 4, stop_ns=100_000_000)
    ros.spin_until(lambda: node.finished.done(), 30.0, 'the collision')
    assert node.exit_code == 3 and node.finished.result() == 3
    assert node.collided == int(world.ids[row])
    t_stop = node.sim.t_ns
    ros.spin_for(0.3)
    assert node.sim.t_ns == t_stop  # time stops at the collision


@pytest.mark.parametrize('module', ['quad_sim.sim_node', 'quad_sim.scan_node'])
def test_nodes_answer_help(module):
    result = subprocess.run([PYTHON, '-m', module, '--help'], capture_output=True, text=True,
                            timeout=60)
    assert result.returncode == 0 and 'usage:' in result.stdout


def test_real_time_mode_runs_without_commands(ros):
    # the simulated clock follows the wall clock times realtime_factor, commands or not: every
    # period is stepped (late: no command came), and sim/diagnostics says so
    got = listen(ros, {'sim/diagnostics': DiagnosticArray})
    node = sim_node(ros, lockstep=False, realtime_factor=4.0)
    ros.spin_until(lambda: node.sim.t_ns >= 4_000_000_000, 20.0, '4 s of simulated time')
    timing = node.timing
    assert timing.periods == node.sim.t_ns // 4_000_000  # 4 ms periods
    assert timing.late_periods == timing.periods and timing.late_commands == 0
    ros.spin_until(lambda: got['sim/diagnostics'], 10.0, 'the timing report')
    values = {v.key: v.value for v in got['sim/diagnostics'][-1].status[0].values}
    assert values['lockstep'] == 'False'
    assert float(values['clock_rate']) == pytest.approx(4.0, rel=0.05)
    # every period but those of the last MISSED_AFTER_S, whose command could still come
    periods, missed = int(values['periods']), int(values['missed_commands'])
    assert periods - round(MISSED_AFTER_S / 0.004) - 1 <= missed <= periods and missed > 400


def test_a_late_command_is_late_and_a_skipped_or_lost_one_missed():
    ms = 1_000_000
    timing = StepTiming(lockstep=False)
    timing.start(0.0, 0)
    timing.command_came(0, 0.0)
    timing.stepped(0, 0.0)  # its command was in: on time
    timing.stepped(4 * ms, 0.004)
    timing.command_came(4 * ms, 0.0055)  # 1.5 ms after its period was stepped: late
    for k in range(2, 6):  # 8-20 ms stepped, none of their commands in yet
        timing.stepped(4 * ms * k, 0.004 * k)
    assert timing.missed_commands(20 * ms) == 0  # still on their way
    timing.command_came(16 * ms, 0.0170)  # 8 and 12 ms were skipped: missed
    assert (timing.late_periods, timing.late_commands) == (5, 2)
    assert timing.missed_commands(20 * ms) == 2
    assert timing.worst_lateness_s == pytest.approx(0.0015)
    # 20 ms's command never comes: missed once MISSED_AFTER_S has passed
    assert timing.missed_commands(20 * ms + round(MISSED_AFTER_S * 1e9) - 1) == 2
    assert timing.missed_commands(20 * ms + round(MISSED_AFTER_S * 1e9)) == 3


def test_the_arm_service_switches_the_rotors(ros):
    from std_srvs.srv import SetBool
    node = sim_node(ros, start_position_m=[0.0, 0.0, 0.0], armed_at_start=False)
    client = ros.node('armer').create_client(SetBool, 'arm')
    ros.spin_until(lambda: client.service_is_ready(), 10.0, 'the arm service')
    pilot = Pilot(ros, [VehicleParams().thrust_max_n] * 4, stop_ns=200_000_000)
    ros.spin_until(lambda: pilot.clock_ns >= 200_000_000, 30.0, '0.2 s disarmed')
    assert node.sim.quad.p_W[2] == 0.0 and node.sim.quad.landed  # full throttle, disarmed
    future = client.call_async(SetBool.Request(data=True))
    ros.spin_until(lambda: future.done(), 10.0, 'arming')
    assert future.result().success and future.result().message == 'armed'
    pilot.stop_ns = 400_000_000
    pilot.pub.publish(motor_command_msg(node.sim.t_ns, pilot.thrusts))
    ros.spin_until(lambda: pilot.clock_ns >= 400_000_000, 30.0, '0.2 s armed')
    assert node.sim.quad.p_W[2] > 0.05 and not node.sim.quad.landed


@pytest.mark.parametrize('period, rate, message', [
    (0.001, 3000.0, 'whole nanoseconds'),
    (0.002, 1250.0, 'whole number of steps'),
    (0.0, 1000.0, r'SimConfig\.control_period_s must be a finite number > 0 \[s\], got 0\.0'),
])
def test_bad_timing_is_refused(period, rate, message):
    from quad_sim.simulator import SimConfig
    with pytest.raises(ValueError, match=message):
        SimConfig(control_period_s=period, physics_rate_hz=rate)

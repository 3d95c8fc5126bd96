"""Controller and mission nodes, for real: with the sim node in lockstep, a stand-in planner,
bad input (NaN setpoints and odometry, an empty plan, a goal outside the map)."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.ros.conversions import (
    imu_msg,
    motor_command_arrays,
    no_estimate_msg,
    odometry_arrays,
    odometry_msg,
    path_msg,
    pose_point,
    pose_stamped_msg,
    time_ns,
)
from quad_common.ros.qos import HISTORY_QOS, LATCHED_QOS, SENSOR_QOS
from quad_control.cascade import Setpoint
from quad_control.controller_node import ControllerNode
from quad_control.conversions import setpoint_from_msg, setpoint_hold_ns, setpoint_msg
from quad_control.mission_node import EXIT_MISSION_FAILED, MissionNode
from quad_sim.scan_node import ScanNode
from quad_sim.sim_node import SimNode

TO_TRUTH = ['--ros-args', '-r', 'odom:=ground_truth/odom']


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


class Recorder:
    """Keeps every message of some topics."""

    def __init__(self, ros, topics: dict[str, tuple[type, object]]) -> None:
        self.node = ros.node('recorder')
        self.got: dict[str, list] = {t: [] for t in topics}
        for topic, (cls, qos) in topics.items():
            self.node.create_subscription(cls, topic, lambda m, t=topic: self.got[t].append(m),
                                          qos)

    def truth(self) -> list[dict]:
        return [odometry_arrays(m) | {'t': time_ns(m.header.stamp) / 1e9}
                for m in self.got['ground_truth/odom']]


class StandInPlanner:
    """Answers every goal with a straight path at ``altitude`` from the vehicle's start."""

    def __init__(self, ros, start, altitude: float, empty: bool = False,
                 delay_s: float = 0.0) -> None:
        self.node = ros.node('planner')
        self.delay_s = delay_s
        self.answered_wall_s = math.inf
        self.start = np.asarray(start, dtype=float)
        self.altitude = altitude
        self.empty = empty
        self.goals: list[np.ndarray] = []
        self.pub = self.node.create_publisher(Path, 'plan', LATCHED_QOS)
        self.node.create_subscription(PoseStamped, 'goal_pose', self._on_goal, LATCHED_QOS)

    def _on_goal(self, msg: PoseStamped) -> None:
        goal = pose_point(msg)
        self.goals.append(goal)
        a, b = self.start.copy(), goal.copy()
        a[2] = b[2] = self.altitude
        points = np.zeros((0, 3)) if self.empty else np.array([a, (a + b) / 2, b])
        self.answer = path_msg(time_ns(msg.header.stamp), points)
        if self.delay_s:  # a slow planner: answers once, later in wall time
            self.timer = self.node.create_timer(self.delay_s, self._answer)
        else:
            self._answer()

    def _answer(self) -> None:
        if self.delay_s:
            self.timer.cancel()
        self.answered_wall_s = time.monotonic()
        self.pub.publish(self.answer)


def test_setpoint_messages_round_trip_and_bad_ones_are_refused():
    sp = Setpoint(np.array([1.0, -2.0, 3.0]), np.array([0.5, 0.0, -0.1]),
                  np.array([0.0, 0.2, 0.0]), yaw_rad=2.5)
    stamp, back = setpoint_from_msg(setpoint_msg(1_234_000_000, sp))
    assert stamp == 1_234_000_000
    np.testing.assert_allclose(back.p_W, sp.p_W)
    np.testing.assert_allclose(back.v_W, sp.v_W)
    np.testing.assert_allclose(back.a_W, sp.a_W)
    assert back.yaw_rad == sp.yaw_rad or abs(back.yaw_rad - 2.5) < 1e-12
    assert setpoint_from_msg(setpoint_msg(5, None)) == (5, None)
    bad = setpoint_msg(0, sp)
    bad.points[0].transforms[0].translation.x = math.nan
    try:
        setpoint_from_msg(bad)
    except ValueError as exc:
        assert 'non-finite' in str(exc)
    else:
        raise AssertionError('a NaN setpoint was accepted')
    bad = setpoint_msg(0, sp)
    bad.header.frame_id = 'base_link'
    try:
        setpoint_from_msg(bad)
    except ValueError as exc:
        assert 'frame' in str(exc)
    else:
        raise AssertionError('a setpoint in base_link was accepted')


def test_a_held_setpoint_moves_on_with_its_velocity_and_acceleration_until_the_next():
    sp = Setpoint(np.array([1.0, -2.0, 3.0]), np.array([0.5, 0.0, -0.1]),
                  np.array([0.0, 0.2, 0.0]), yaw_rad=2.5)
    later = sp.at(0.02)
    np.testing.assert_allclose(later.p_W, [1.01, -2.0 + 0.5 * 0.2 * 0.02 ** 2, 2.998])
    np.testing.assert_allclose(later.v_W, [0.5, 0.004, -0.1])
    assert later.yaw_rad == 2.5 and sp.at(0.0) is sp and sp.at(-1.0) is sp
    msg = setpoint_msg(1_000_000_000, sp, hold_ns=20_000_000)
    # an ordinary two-point trajectory: now, and where it is 20 ms on
    assert len(msg.points) == 2 and setpoint_hold_ns(msg) == 20_000_000
    end = msg.points[1].transforms[0].translation
    np.testing.assert_allclose([end.x, end.y, end.z], later.p_W)
    stamp, back = setpoint_from_msg(msg)
    assert stamp == 1_000_000_000 and np.allclose(back.p_W, sp.p_W)
    # idle, holding: a point without a transform
    idle = setpoint_msg(7, None, hold_ns=5)
    assert setpoint_from_msg(idle) == (7, None) and setpoint_hold_ns(idle) == 5
    assert setpoint_hold_ns(setpoint_msg(7, sp)) == 0 == setpoint_hold_ns(setpoint_msg(7, None))


def controller_probe(ros):
    """The motor commands a controller node sends (a list that fills) and publishers of its
    IMU samples, odometry and setpoints, once the controller is subscribed to all."""
    got = []
    probe = ros.node('probe')
    probe.create_subscription(JointState, 'motor_commands', got.append, SENSOR_QOS)
    imu = probe.create_publisher(Imu, 'imu/data', SENSOR_QOS)
    odom = probe.create_publisher(Odometry, 'odom', SENSOR_QOS)
    commander = probe.create_publisher(MultiDOFJointTrajectory, 'setpoint', SENSOR_QOS)
    ros.spin_until(lambda: odom.get_subscription_count() > 0 and imu.get_subscription_count()
                   > 0 and commander.get_subscription_count() > 0, 10.0, 'the controller')
    return got, Inputs(imu, odom), commander


class Inputs:
    """The IMU and odometry publishers of a controller probe."""

    def __init__(self, imu, odom) -> None:
        self.imu_pub, self.odom_pub = imu, odom

    def imu(self, t_ns: int, gyro=(0.0, 0.0, 0.0)) -> None:
        self.imu_pub.publish(imu_msg(t_ns, np.array([0.0, 0.0, 9.80665]), np.array(gyro)))

    def odom(self, msg) -> None:
        self.odom_pub.publish(msg)


def wait_for_odometry(ros, controller, t_ns: int) -> None:
    ros.spin_until(lambda: controller.states.arrived_ns >= t_ns, 10.0, f'odometry of {t_ns}')


def test_the_controller_follows_a_held_setpoint_and_waits_for_the_next(ros):
    """With sync_setpoint, IMU samples inside a setpoint's hold are answered at once (the
    setpoint moved on to their time) on the odometry before them; at the hold's end the
    controller waits for the next."""
    controller = ros.node('controller', ControllerNode)
    got, inputs, commander = controller_probe(ros)
    # the mission's grid: a setpoint every 16 ms, the odometry every 8 ms, the IMU every 4 ms
    commander.publish(setpoint_msg(0, Setpoint(np.array([0.0, 0.0, 1.0]),
                                               np.array([1.0, 0.0, 0.0])),
                                   hold_ns=16_000_000))
    ros.spin_until(lambda: controller.covered_ns == 15_999_999, 10.0, 'the setpoint')
    for t in (0, 8_000_000):  # 0 .. 8 ms pair with the odometry of 0, 12 and 16 ms with 8's
        inputs.odom(odometry_msg(t, [0, 0, 1], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
    wait_for_odometry(ros, controller, 8_000_000)
    for k in range(5):  # 0 .. 16 ms: the last is the next setpoint's time
        inputs.imu(k * 4_000_000)
    ros.spin_until(lambda: len(got) >= 4, 10.0, 'four commands')
    ros.spin_for(0.3)
    assert [time_ns(m.header.stamp) for m in got] == [0, 4_000_000, 8_000_000, 12_000_000]
    commander.publish(setpoint_msg(16_000_000, Setpoint(np.array([0.0, 0.0, 1.0])),
                                   hold_ns=16_000_000))
    ros.spin_until(lambda: len(got) >= 5, 10.0, 'the command of 16 ms')
    assert time_ns(got[4].header.stamp) == 16_000_000
    assert controller.covered_ns == 31_999_999 and controller.setpoint.v_W[0] == 0.0


def test_the_controller_holds_a_setpoint_with_the_sim_in_lockstep_and_holds_on_nan(ros):
    rec = Recorder(ros, {'ground_truth/odom': (Odometry, SENSOR_QOS),
                         'motor_commands': (JointState, SENSOR_QOS)})
    ros.node('sim', SimNode, parameter_overrides=params(
        armed_at_start=True, start_position_m=[0.0, 0.0, 2.0]))
    controller = ros.node('controller', ControllerNode, cli_args=TO_TRUTH,
                          parameter_overrides=params(sync_setpoint=False))
    commander = ros.node('commander')
    pub = commander.create_publisher(MultiDOFJointTrajectory, 'setpoint', SENSOR_QOS)
    target = np.array([1.0, 0.5, 3.0])
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the controller')
    pub.publish(setpoint_msg(0, Setpoint(target)))
    ros.spin_until(lambda: len(rec.got['ground_truth/odom']) > 375, 120.0,
                   '3 s of flight')  # the ground truth at 125 Hz
    truth = rec.truth()
    final = truth[-1]
    assert np.linalg.norm(final['p_W'] - target) < 0.05, final['p_W']
    # one command per control period, every one for a time the sim asked for
    stamps = [time_ns(m.header.stamp) for m in rec.got['motor_commands']]
    assert np.all(np.diff(stamps) == 4_000_000)
    # a NaN setpoint is refused and the last one held: the vehicle stays put
    nan_sp = setpoint_msg(0, Setpoint(target))
    nan_sp.points[0].transforms[0].translation.z = math.nan
    pub.publish(nan_sp)
    count = len(truth)
    ros.spin_until(lambda: len(rec.got['ground_truth/odom']) > count + 125, 60.0, '1 s more')

    late = rec.truth()[count:]
    assert max(np.linalg.norm(s['p_W'] - target) for s in late) < 0.05
    assert np.isfinite(motor_command_arrays(rec.got['motor_commands'][-1])).all()
    assert controller.setpoint is not None and np.allclose(controller.setpoint.p_W, target)


def test_the_controller_does_not_use_nan_odometry_and_says_when_it_gets_stale(ros):
    """NaN odometry is not used: the estimate before it goes on, getting older, and once it
    is older than max_estimate_age_s the controller says so on its diagnostics (WARN)."""
    controller = ros.node('controller', ControllerNode, parameter_overrides=params(
        sync_setpoint=False, max_estimate_age_s=0.03))
    got, inputs, commander = controller_probe(ros)
    status = []
    ros.node('watch').create_subscription(DiagnosticArray, 'controller/diagnostics',
                                          lambda m: status.extend(m.status), SENSOR_QOS)
    commander.publish(setpoint_msg(0, Setpoint(np.array([0.0, 0.0, 1.0])), hold_ns=10**9))
    ros.spin_until(lambda: controller.setpoint is not None, 10.0, 'the setpoint')
    inputs.odom(odometry_msg(0, [0, 0, 1], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
    inputs.odom(odometry_msg(8_000_000, [math.nan, 0, 0], [0, 0, 0, 1], [0, 0, 0],
                             [0, 0, 0]))
    wait_for_odometry(ros, controller, 8_000_000)
    for k in range(1, 11):  # 4 .. 40 ms on the odometry of 0
        inputs.imu(k * 4_000_000)
        ros.spin_until(lambda k=k: len(got) >= k, 10.0, f'command {k}')
    assert [time_ns(m.header.stamp) for m in got] == [k * 4_000_000 for k in range(1, 11)]
    assert all(np.isfinite(motor_command_arrays(m)).all() for m in got)
    assert controller.stale_commands == 3  # 32 .. 40 ms: older than 30 ms
    assert controller.worst_age_ms == pytest.approx(40.0)
    ros.spin_until(lambda: any(s.level == DiagnosticStatus.WARN for s in status), 10.0,
                   'the stale warning')
    warn = next(s for s in status if s.level == DiagnosticStatus.WARN)
    assert warn.message == 'estimate stale: 32 ms old'
    values = {v.key: v.value for v in warn.values}
    assert values['stale_commands'] == '1' and values['max_estimate_age_ms'] == '30'


def test_the_controller_answers_no_estimate_at_once_with_idle_rotors(ros):
    """An estimator still initializing says "no estimate": the controller answers the IMU
    samples after it at once with idle thrusts, without waiting for a setpoint; the sample
    after the odometry period waits for that period's odometry (sync_setpoint)."""
    controller = ros.node('controller', ControllerNode)  # sync_setpoint: true
    got, inputs, commander = controller_probe(ros)
    inputs.odom(no_estimate_msg(0))
    wait_for_odometry(ros, controller, 0)
    for k in range(1, 3):  # 4 and 8 ms pair with the odometry of 0
        inputs.imu(k * 4_000_000)
    ros.spin_until(lambda: len(got) >= 2, 10.0, 'two commands')
    assert [time_ns(m.header.stamp) for m in got] == [4_000_000, 8_000_000]
    idle = controller.vehicle.thrust_min_n
    for msg in got:
        np.testing.assert_allclose(motor_command_arrays(msg), [idle] * 4)
    inputs.imu(12_000_000)  # pairs with the odometry of 8 ms: not there yet
    ros.spin_for(0.3)
    assert len(got) == 2
    # the first estimate waits for its setpoint (sync_setpoint), then flies
    inputs.odom(odometry_msg(8_000_000, [0, 0, 1], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
    ros.spin_for(0.3)
    assert len(got) == 2
    commander.publish(setpoint_msg(0, Setpoint(np.array([0.0, 0.0, 2.0])),
                                   hold_ns=16_000_000))  # the mission's: 0 .. 16 ms
    ros.spin_until(lambda: len(got) >= 3, 10.0, 'the first real command')
    assert time_ns(got[2].header.stamp) == 12_000_000
    assert motor_command_arrays(got[2]).min() > idle + 0.1  # climbing toward 2 m


def mission_graph(ros, start, goal, altitude=3.0, empty_plan=False, delay_s=0.0,
                  sim_params=None, **mission_params):
    rec = Recorder(ros, {'ground_truth/odom': (Odometry, SENSOR_QOS),
                         'mission/state': (String, LATCHED_QOS),
                         'mission/events': (String, HISTORY_QOS),
                         'setpoint': (MultiDOFJointTrajectory, SENSOR_QOS),
                         'goal_pose': (PoseStamped, LATCHED_QOS)})
    # the controller's rate loop takes the gyro: without its noise (FCND's 0.5 rad/s per
    # sample) the mission flies on perfect sensing, as on ground truth before (with it the
    # 3 m climb overshoots by 0.7 m; the flights with the EKF see it as they always did)
    ros.node('sim', SimNode, parameter_overrides=params(start_position_m=list(start),
                                                        **{'imu.gyro_sigma': [0.0] * 3},
                                                        **(sim_params or {})))
    ros.node('controller', ControllerNode, cli_args=TO_TRUTH)
    mission = ros.node('mission', MissionNode, cli_args=TO_TRUTH, parameter_overrides=params(
        goal=list(goal), exit_on_complete=True, goal_bounds=[-100.0, 100.0, -100.0, 100.0],
        **mission_params))
    planner = StandInPlanner(ros, start, altitude, empty=empty_plan, delay_s=delay_s)
    return rec, mission, planner


def test_a_mission_arms_plans_flies_lands_and_disarms_in_the_graph(ros):
    start, goal = (0.0, 0.0, 0.0), (12.0, 5.0, 0.0)
    rec, mission, planner = mission_graph(ros, start, goal)
    ros.spin_until(lambda: mission.finished.done(), 240.0, 'the end of the mission')
    ros.spin_for(0.2)  # the last state message to the recorder
    assert mission.finished.result() == 0
    states = [m.data for m in rec.got['mission/state']]
    assert states == ['MANUAL', 'ARMING', 'PLANNING', 'TAKEOFF', 'WAYPOINT', 'LANDING',
                      'DISARMING', 'MANUAL']
    np.testing.assert_allclose(planner.goals[0], goal)
    truth = rec.truth()
    final = truth[-1]['p_W']
    assert math.hypot(final[0] - goal[0], final[1] - goal[1]) < 0.2
    assert final[2] < 0.05
    assert max(s['p_W'][2] for s in truth) < 3.0 + 0.5  # no big overshoot of the flight height


def test_in_lockstep_a_slow_planner_costs_wall_time_not_simulated_time(ros):
    start, goal = (0.0, 0.0, 0.0), (6.0, 0.0, 0.0)
    rec, mission, planner = mission_graph(ros, start, goal, delay_s=1.5, lockstep=True)
    truth_at_answer: list[int] = []
    probe = ros.node('probe')
    probe.create_subscription(Path, 'plan', lambda m: truth_at_answer.append(
        time_ns(rec.got['ground_truth/odom'][-1].header.stamp)), LATCHED_QOS)
    ros.spin_until(lambda: mission.finished.done(), 240.0, 'the end of the mission')
    ros.spin_for(0.2)
    assert mission.finished.result() == 0
    goal_ns = time_ns(rec.got['goal_pose'][0].header.stamp)
    # 1.5 s of wall time waiting for the plan, and simulated time stood at the goal's time
    assert truth_at_answer == [goal_ns]
    stamps = [time_ns(m.header.stamp) for m in rec.got['setpoint']]
    assert stamps == sorted(set(stamps))  # one setpoint per step, the withheld one once
    assert np.all(np.diff(stamps) == 16_000_000)  # the mission steps every 16 ms
    holds = [setpoint_hold_ns(m) for m in rec.got['setpoint']]
    assert [s + h for s, h in zip(stamps, holds, strict=True)][:-1] == stamps[1:]  # to the next
    _, first = setpoint_from_msg(rec.got['setpoint'][stamps.index(goal_ns)])
    assert first is not None and first.p_W[2] == pytest.approx(3.0)  # climbing at once


def test_an_empty_plan_holds_then_lands_and_the_mission_fails(ros):
    start, goal = (0.0, 0.0, 0.0), (10.0, 0.0, 0.0)
    rec, mission, planner = mission_graph(ros, start, goal, empty_plan=True,
                                          **{'mission.plan_timeout_s': 2.0})
    ros.spin_until(lambda: mission.finished.done(), 120.0, 'the end of the mission')
    ros.spin_for(0.2)
    assert mission.finished.result() == EXIT_MISSION_FAILED
    states = [m.data for m in rec.got['mission/state']]
    assert states == ['MANUAL', 'ARMING', 'PLANNING', 'DISARMING', 'MANUAL']
    truth = rec.truth()
    assert max(s['p_W'][2] for s in truth) < 0.01  # it never took off


def test_a_goal_outside_the_map_is_rejected_and_nothing_starts(ros):
    mission = ros.node('mission', MissionNode, parameter_overrides=params(
        goal_bounds=[-10.0, 10.0, -10.0, 10.0]))
    probe = ros.node('probe')
    pub = probe.create_publisher(PoseStamped, 'mission/goal', SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the mission')
    pub.publish(pose_stamped_msg(0, [50.0, 0.0, 0.0]))
    ros.spin_for(0.3)
    assert mission.goal is None and mission.mission.state.value == 'MANUAL'
    try:
        ros.node('mission2', MissionNode, parameter_overrides=params(
            goal=[math.nan, 0.0, 0.0]))
    except ValueError as exc:
        assert 'goal' in str(exc)
    else:
        raise AssertionError('a NaN goal was accepted')


def test_an_empty_plan_in_flight_holds_then_lands_where_it_held(ros):
    start, goal = (0.0, 0.0, 0.0), (30.0, 0.0, 0.0)
    rec, mission, planner = mission_graph(ros, start, goal, **{'mission.plan_timeout_s': 3.0})
    def under_way():
        odom = rec.got['ground_truth/odom']
        return mission.mission.state.value == 'WAYPOINT' and odom and \
            odom[-1].pose.pose.position.x > 8.0

    ros.spin_until(under_way, 120.0, 'the vehicle under way')
    planner.pub.publish(path_msg(0, np.zeros((0, 3))))  # the planner lost its path
    ros.spin_until(lambda: mission.finished.done(), 120.0, 'the end of the mission')
    ros.spin_for(0.2)
    assert mission.finished.result() == EXIT_MISSION_FAILED
    states = [m.data for m in rec.got['mission/state']]
    assert states[-4:] == ['WAYPOINT', 'LANDING', 'DISARMING', 'MANUAL']
    truth = rec.truth()
    landing_start = next(i for i, s in enumerate(truth) if s['p_W'][0] > 8.0)
    held = np.array([s['p_W'] for s in truth[landing_start:]])
    assert held[:, 0].max() < 8.0 + 6.0  # it stopped instead of flying on to x = 30
    final = truth[-1]['p_W']
    assert final[2] < 0.05 and abs(final[0] - held[:, 0].max()) < 3.0


def test_a_lidar_blackout_holds_the_mission_until_the_scans_are_back(ros):
    # the scan node in lockstep, blacked out from 4 s for 2 s: its last scan is of 3.896 s (the
    # scan due at 3.9 s, cast from the ground truth at or before it, every 8 ms), the mission
    # holds on its first step (every 16 ms) more than 0.5 s later: 4.400 s, 0.504 s after it
    # (4.384 s is 0.488 s after), and resumes on the scan of 6 s; simulated time, so the same
    # on every run
    start, goal = (0.0, 0.0, 0.0), (40.0, 0.0, 0.0)
    rec, mission, _ = mission_graph(ros, start, goal, sim_params={
        'lockstep_participants': ['scan']})
    ros.node('scan', ScanNode, parameter_overrides=params(
        lockstep_report=True, faults=['lidar-blackout@4:2']))
    ros.spin_until(lambda: mission.finished.done(), 240.0, 'the end of the mission')
    ros.spin_for(0.2)
    assert mission.finished.result() == 0
    events = [m.data for m in rec.got['mission/events']]
    lidar = [e for e in events if 'lidar' in e]
    assert lidar == ['failsafe: lidar lost (no scan for 0.50 s > 0.5 s): holding for up to 10 s '
                     'for it to come back, then landing', 'failsafe: lidar back: resuming']
    truth = {round(s['t'] * 1000): s['p_W'] for s in rec.truth()}  # [ms]: every 8 ms
    # at 5 m/s when the scans stop; stopped, back at the hover point before they come back,
    # and never further from the last scan's position than docs/mission.md's 2.6 m + 4.2 m
    assert truth[4400][0] - truth[4200][0] == pytest.approx(1.0, abs=0.1)
    assert abs(truth[6000][0] - truth[4400][0]) < 0.2
    farthest = max(truth[t][0] for t in range(4400, 6001, 8))
    assert 0.5 < farthest - truth[4400][0] < 3.0 and farthest - truth[3896][0] < 2.6 + 4.2

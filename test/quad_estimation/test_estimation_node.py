"""The EKF node, for real: with the sim node in lockstep it follows the ground truth; the
controller can fly on its estimate; bad messages never crash it or make its estimate NaN."""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.ros.conversions import (
    has_estimate,
    imu_msg,
    odometry_arrays,
    time_msg,
    time_ns,
)
from quad_common.ros.qos import SENSOR_QOS
from quad_common.rotations import quat_conjugate, quat_multiply
from quad_control.cascade import Setpoint
from quad_control.controller_node import ControllerNode
from quad_control.conversions import setpoint_msg
from quad_estimation.ekf_node import EkfNode
from quad_sim.sim_node import SimNode


def params(**values):
    return [Parameter(k, value=v) for k, v in values.items()]


def _by_stamp(messages) -> dict[int, dict]:
    return {time_ns(m.header.stamp): odometry_arrays(m) for m in messages}


def _angle(q_a, q_b) -> float:
    d = quat_multiply(quat_conjugate(q_a), q_b)
    return 2 * math.atan2(np.linalg.norm(d[:3]), abs(d[3]))


def test_the_ekf_follows_the_truth_and_the_controller_flies_on_it(ros):
    got = {'ground_truth/odom': [], 'odom': [], 'ekf/diagnostics': []}
    probe = ros.node('probe')
    for topic, cls in (('ground_truth/odom', Odometry), ('odom', Odometry),
                       ('ekf/diagnostics', DiagnosticArray)):
        probe.create_subscription(cls, topic, lambda m, t=topic: got[t].append(m), SENSOR_QOS)
    ros.node('sim', SimNode, parameter_overrides=params(
        armed_at_start=True, start_position_m=[0.0, 0.0, 5.0], seed=3))
    ekf = ros.node('ekf', EkfNode)
    ros.node('controller', ControllerNode, parameter_overrides=params(sync_setpoint=False))
    commander = probe.create_publisher(MultiDOFJointTrajectory, 'setpoint', SENSOR_QOS)
    ros.spin_until(lambda: commander.get_subscription_count() > 0, 10.0, 'the controller')
    target = np.array([2.0, -1.0, 5.0])
    commander.publish(setpoint_msg(0, Setpoint(target)))
    ros.spin_until(lambda: len(got['ground_truth/odom']) > 5000, 240.0, '10 s of flight')
    truth, est = _by_stamp(got['ground_truth/odom']), _by_stamp(got['odom'])
    common = sorted(set(truth) & set(est))
    assert len(common) > 4500  # an estimate for (nearly) every control period
    late = [t for t in common if t > 3_000_000_000]  # after the filter settled
    pos = [np.linalg.norm(est[t]['p_W'] - truth[t]['p_W']) for t in late]
    att = [_angle(est[t]['q_WB'], truth[t]['q_WB']) for t in late]
    assert max(pos) < 1.0 and max(att) < 0.1
    # the flight on the estimate holds the target (within the estimate's own error)
    final = truth[common[-1]]['p_W']
    assert np.linalg.norm(final - target) < 1.0
    # the covariance is the filter's: position sigma between GPS-aided levels
    sigma = math.sqrt(np.asarray(got['odom'][-1].pose.covariance).reshape(6, 6)[0, 0])
    assert 0.01 < sigma < 1.0
    assert got['ekf/diagnostics'] and ekf.ekf.initialized
    status = got['ekf/diagnostics'][-1].status[0]
    values = {kv.key: kv.value for kv in status.values}
    assert values['degraded'] == 'False' and int(values['gps_position.accepted']) > 50
    # the barometer (sim's air_pressure, 100 Hz) is fused, its offset known to decimetres;
    # the diagnostics come every 0.1 s of the filter's time, stamped with its multiples
    assert int(values['barometer.accepted']) > 900 and values['barometer.ground_effect'] == 'False'
    assert abs(float(values['barometer.bias_m'])) < 1.0
    assert 0.0 < float(values['barometer.bias_sigma_m']) < 0.5
    stamps = [time_ns(m.header.stamp) for m in got['ekf/diagnostics']]
    assert all(t % 100_000_000 == 0 for t in stamps) and len(set(stamps)) == len(stamps)
    assert len(stamps) >= 95  # 10 s at 10 Hz


def test_bad_messages_are_rejected_and_the_estimate_stays_finite(ros):
    ekf = ros.node('ekf', EkfNode)
    probe = ros.node('probe')
    out = []
    probe.create_subscription(Odometry, 'odom', out.append, SENSOR_QOS)
    imu = probe.create_publisher(Imu, 'imu/data', SENSOR_QOS)
    fix = probe.create_publisher(NavSatFix, 'gps/fix', SENSOR_QOS)
    mag = probe.create_publisher(MagneticField, 'magnetic_field', SENSOR_QOS)
    baro = probe.create_publisher(FluidPressure, 'air_pressure', SENSOR_QOS)
    clock = probe.create_publisher(Clock, '/clock', SENSOR_QOS)
    ros.spin_until(lambda: imu.get_subscription_count() > 0, 10.0, 'the ekf')
    g = 9.80665
    field_B = [2.23769e-05, -5.1626e-06, -4.16127e-05]  # the ENU field at yaw 90 degrees
    for k in range(1, 100):  # level and still at the map origin, the IMU at 250 Hz
        t = k * 4_000_000
        imu.publish(imu_msg(t, [0.0, 0.0, g], [0.0, 0.0, 0.0]))
        if t // 10_000_000 > (t - 4_000_000) // 10_000_000:  # 100 Hz, as the sim stamps it
            m = MagneticField()
            m.header.stamp = time_msg(t - t % 10_000_000)
            m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = field_B
            m.magnetic_field_covariance[0] = -1.0  # unknown
            mag.publish(m)
        if k % 25 == 0:  # 10 Hz
            f = NavSatFix()
            f.header.stamp = time_msg(t)
            f.latitude, f.longitude = ekf.ekf.frame.lat0_deg, ekf.ekf.frame.lon0_deg
            f.altitude = 0.0
            f.status.status = NavSatStatus.STATUS_FIX  # the message's default is UNKNOWN
            f.position_covariance_type = NavSatFix.COVARIANCE_TYPE_UNKNOWN
            fix.publish(f)
        clock.publish(Clock(clock=time_msg(t)))
        ros.spin_for(0.002)
    ros.spin_until(lambda: ekf.ekf.initialized and len(out) >= 49, 20.0, 'initialization')
    # the samples on the 8 ms grid (odom_period_s) are answered, in order: "no estimate"
    # until the filter initializes (before 0.3 s)
    assert [time_ns(m.header.stamp) for m in out] == [k * 8_000_000 for k in range(1, 50)]
    known = [has_estimate(m) for m in out]
    first = known.index(True)
    assert 0 < first and all(known[first:]), first
    assert time_ns(out[first].header.stamp) < 300_000_000
    assert all(m.pose.covariance[0] == -1.0 for m in out[:first])
    assert all(m.pose.covariance[0] > 0.0 for m in out[first:])
    before = len(out)
    # NaN IMU, a sample from the past, a NO_FIX fix, a NaN fix, a NaN magnetometer reading
    t_bad = 504_000_000  # on the 8 ms grid, like the sample from the past at 104 ms
    imu.publish(imu_msg(t_bad, [math.nan, 0.0, g], [0.0, 0.0, 0.0]))
    imu.publish(imu_msg(104_000_000, [0.0, 0.0, g], [0.0, 0.0, 0.0]))
    bad_fix = NavSatFix()
    bad_fix.header.stamp = time_msg(t_bad)
    bad_fix.status.status = -1
    bad_fix.latitude = 10.0
    fix.publish(bad_fix)
    nan_fix = NavSatFix()
    nan_fix.header.stamp = time_msg(t_bad)
    nan_fix.latitude = math.nan
    fix.publish(nan_fix)
    m = MagneticField()
    m.header.stamp = time_msg(t_bad)
    m.magnetic_field.x = math.nan
    mag.publish(m)
    for pressure in (math.nan, -3.0, 10.0):  # NaN, negative, 36 km up
        p = FluidPressure(fluid_pressure=pressure, variance=0.0)
        p.header.stamp = time_msg(t_bad)
        baro.publish(p)
    clock.publish(Clock(clock=time_msg(t_bad)))
    for k in range(1, 8):  # to 532 ms
        t = t_bad + k * 4_000_000
        imu.publish(imu_msg(t, [0.0, 0.0, g], [0.0, 0.0, 0.0]))
        clock.publish(Clock(clock=time_msg(t)))
    ros.spin_until(lambda: len(out) >= before + 5, 10.0, 'estimates after the bad input')
    # the rejected samples on the grid are answered too (with the latest estimate), so a
    # lockstep controller is never left without odometry for a period
    assert [time_ns(m.header.stamp) for m in out[before:]] == [
        504_000_000, 104_000_000, 512_000_000, 520_000_000, 528_000_000]
    assert all(has_estimate(m) for m in out[before:])
    for msg in out:
        state = odometry_arrays(msg)
        assert np.isfinite(state['p_W']).all() and np.isfinite(state['q_WB']).all()
        assert np.isfinite(np.asarray(msg.pose.covariance)).all()
    stats = ekf.ekf.diagnostics
    assert stats['imu']['rejected'] >= 2
    assert stats['gps_position']['rejected'] >= 2
    assert stats['magnetometer']['rejected'] >= 1
    assert stats['barometer']['rejected'] == 3 and 'pressure' in stats['barometer']['last_reason']
    assert np.linalg.norm(odometry_arrays(out[-1])['p_W']) < 1.0  # not pulled to latitude 10


def test_a_disabled_barometer_is_taken_and_left_alone(ros):
    """With ekf.baro_enabled false the node still subscribes (quad fly's sim waits for its
    subscribers) and takes the readings, cheaply: no decoding, no rejection to warn about."""
    ekf = ros.node('ekf', EkfNode, parameter_overrides=params(**{'ekf.baro_enabled': False}))
    assert ekf.ekf.dim == 17 and ekf.ekf.idx_baro < 0
    pub = ros.node('probe').create_publisher(FluidPressure, 'air_pressure', SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() > 0, 10.0, 'the ekf')
    for k in range(1, 6):
        p = FluidPressure(fluid_pressure=101_325.0, variance=1.44)
        p.header.stamp = time_msg(k * 10_000_000)
        pub.publish(p)
    ros.spin_until(lambda: ekf.received >= 5, 10.0, 'the readings')
    stats = ekf.ekf.stats['barometer']
    assert (stats.accepted, stats.rejected) == (0, 0) and not ekf.queue

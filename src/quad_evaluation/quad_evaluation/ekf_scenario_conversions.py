"""EKF scenario runs as messages: the bag ``quad scenario ekf-* --record`` writes, and the
position errors read back from it.

The sensor samples the EKF was fed, as the sim node publishes them (same types, frames,
covariances and stamps: the sample times): ``/imu/data``, ``/gps/fix`` and ``/gps/vel`` (a
glitched fix as reported; none in an outage), ``/magnetic_field``, ``/air_pressure``; the truth
``/ground_truth/odom`` and ``/clock`` at every 250 Hz tick; the EKF's estimate ``/odom`` at every
tick once initialized (as the ekf node publishes it: the filter's pose and twist covariances);
the graded result ``/scenario/result`` (std_msgs/String, the run's JSON) at the end. Messages
are written tick by tick in stamp order, log time = stamp, so a replay in file order is a
replay in time order. :func:`bag_position_errors` reads ``/odom`` against
``/ground_truth/odom`` back, and :func:`regrade_outage_bag` grades a ``gps-outage`` bag from
it alone (``quad_evaluation.ekf_scenarios.outage_figures``, the run's own figures).
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from quad_bag.reader import read_raw
from quad_bag.ros_qos import qos_to_dict
from quad_bag.writer import BagWriter
from quad_common.json_text import dumps_json
from quad_common.ros.cdr import decode_odometry
from quad_common.ros.conversions import imu_msg, odometry_msg, time_msg
from quad_common.ros.qos import LATCHED_QOS, SENSOR_QOS
from quad_evaluation.ekf_scenarios import TICK_NS, outage_figures
from quad_sim.conversions import (
    fluid_pressure_bytes,
    gps_velocity_msg,
    magnetic_field_msg,
    navsatfix_msg,
)

#: The topics of an EKF scenario bag and their types.
EKF_BAG_TOPICS = {
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/gps/fix': 'sensor_msgs/msg/NavSatFix',
    '/gps/vel': 'geometry_msgs/msg/TwistWithCovarianceStamped',
    '/magnetic_field': 'sensor_msgs/msg/MagneticField',
    '/air_pressure': 'sensor_msgs/msg/FluidPressure',
    '/ground_truth/odom': 'nav_msgs/msg/Odometry',
    '/odom': 'nav_msgs/msg/Odometry',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
#: The graded result, one std_msgs/String holding the JSON, at the end of the bag.
RESULT_TOPIC = '/scenario/result'
#: The sim node's /clock publisher: reliable, keep last 10 (rclpy's default profile).
CLOCK_QOS = QoSProfile(depth=10)


def write_ekf_scenario_bag(bag_dir: Path, result: Any) -> None:
    """Write ``result`` (a ``quad_evaluation.ekf_scenarios.EkfScenarioResult`` run with
    ``keep_trace``) to a new bag at ``bag_dir``."""
    run, fl = result.run, result.flight
    samples, trace = run.samples, run.trace
    if samples is None or trace is None:
        raise ValueError('write_ekf_scenario_bag: the run has no trace (run it with '
                         'keep_trace=True)')
    writer = BagWriter(bag_dir)
    try:
        for topic, type_name in EKF_BAG_TOPICS.items():
            qos = CLOCK_QOS if topic == '/clock' else SENSOR_QOS
            writer.add_topic(topic, type_name, [qos_to_dict(qos)])
        writer.add_topic(RESULT_TOPIC, 'std_msgs/msg/String', [qos_to_dict(LATCHED_QOS)])

        def put(topic: str, msg: Any, t_ns: int) -> None:
            writer.write(topic, serialize_message(msg), t_ns, t_ns)

        steps = round(result.duration_s * 1e9 / TICK_NS)
        i_imu = i_gps = i_mag = i_baro = i_est = 0
        for k in range(steps + 1):
            t_ns = int(fl.t_ns[k])
            while i_imu < len(samples.imu_t_ns) and samples.imu_t_ns[i_imu] <= t_ns:
                put('/imu/data', imu_msg(samples.imu_t_ns[i_imu], samples.accel_B[i_imu],
                                         samples.gyro_B[i_imu], samples.accel_variance,
                                         samples.gyro_variance), samples.imu_t_ns[i_imu])
                i_imu += 1
            while i_gps < len(samples.gps_t_ns) and samples.gps_t_ns[i_gps] <= t_ns:
                stamp = samples.gps_t_ns[i_gps]
                put('/gps/fix', navsatfix_msg(stamp, *samples.gps_lla[i_gps],
                                              samples.gps_position_variance[i_gps]), stamp)
                put('/gps/vel', gps_velocity_msg(stamp, samples.gps_v_enu[i_gps],
                                                 samples.gps_velocity_variance[i_gps]), stamp)
                i_gps += 1
            while i_mag < len(samples.mag_t_ns) and samples.mag_t_ns[i_mag] <= t_ns:
                stamp = samples.mag_t_ns[i_mag]
                put('/magnetic_field', magnetic_field_msg(stamp, samples.mag_field_B[i_mag],
                                                          samples.mag_variance[i_mag]), stamp)
                i_mag += 1
            while i_baro < len(samples.baro_t_ns) and samples.baro_t_ns[i_baro] <= t_ns:
                stamp = samples.baro_t_ns[i_baro]
                writer.write('/air_pressure', fluid_pressure_bytes(
                    stamp, samples.baro_pressure_pa[i_baro], samples.baro_variance_pa2[i_baro]),
                    stamp, stamp)
                i_baro += 1
            put('/ground_truth/odom', odometry_msg(t_ns, fl.p_W[k], fl.q_WB[k], fl.v_W[k],
                                                   fl.omega_B[k]), t_ns)
            put('/clock', Clock(clock=time_msg(t_ns)), t_ns)
            if i_est < len(trace.t_ns) and trace.t_ns[i_est] == t_ns:
                put('/odom', odometry_msg(t_ns, trace.p_W[i_est], trace.q_WB[i_est],
                                          trace.v_W[i_est], trace.omega_B[i_est],
                                          trace.pose_cov[i_est], trace.twist_cov[i_est]), t_ns)
                i_est += 1
        end_ns = int(fl.t_ns[steps])
        put(RESULT_TOPIC, String(data=dumps_json(result.to_dict())), end_ns)
    finally:
        writer.close()


def bag_position_errors(bag_dir: str | os.PathLike[str]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A bag's ``/odom`` against its ``/ground_truth/odom``: (t [s] (K,), position error
    truth - estimate [m] (K, 3), the estimate's position sigmas from its covariance [m] (K,
    3)) at the stamps both have, in order. ValueError for a bag without such stamps."""
    truth: dict[int, tuple[float, ...]] = {}
    estimate: dict[int, tuple[tuple[float, ...], tuple[float, ...]]] = {}
    for raw in read_raw(bag_dir, ['/odom', '/ground_truth/odom']):
        odom = decode_odometry(raw.data)
        if raw.topic == '/ground_truth/odom':
            truth[odom.stamp_ns] = odom.position
        elif odom.pose_covariance[0] >= 0.0:  # -1: no estimate yet
            estimate[odom.stamp_ns] = odom.position, odom.pose_covariance
    stamps = sorted(set(truth) & set(estimate))
    if not stamps:
        raise ValueError(f'{bag_dir}: no /odom stamp with a /ground_truth/odom')
    error = np.array([np.subtract(truth[t], estimate[t][0]) for t in stamps])
    cov = np.array([estimate[t][1] for t in stamps])
    sigma = np.sqrt(cov[:, [0, 7, 14]])  # the diagonal's position entries of the 6 x 6
    return np.array(stamps) / 1e9, error, sigma


def regrade_outage_bag(bag_dir: str | os.PathLike[str]) -> dict[str, float]:
    """A ``gps-outage`` bag graded from its messages alone: the outage's figures
    (``quad_evaluation.ekf_scenarios.outage_figures``) of every ``/odom`` in it."""
    return outage_figures(*bag_position_errors(bag_dir))

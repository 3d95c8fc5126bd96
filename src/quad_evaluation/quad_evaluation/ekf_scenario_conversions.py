"""EKF scenario runs as messages: the bag ``quad scenario ekf-* --record`` writes.

The sensor samples the EKF was fed, as the sim node publishes them (same types, frames,
covariances and stamps: the sample times): ``/imu/data``, ``/gps/fix`` and ``/gps/vel`` (a
glitched fix as reported; none in an outage), ``/magnetic_field``; the truth
``/ground_truth/odom`` and ``/clock`` at every 500 Hz tick; the EKF's estimate ``/odom`` at every
tick once initialized (as the ekf node publishes it: the filter's pose and twist covariances);
the graded result ``/scenario/result`` (std_msgs/String, the run's JSON) at the end. Messages
are written tick by tick in stamp order, log time = stamp, so a replay in file order is a
replay in time order.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from rclpy.qos import QoSProfile
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from quad_bag.ros_qos import qos_to_dict
from quad_bag.writer import BagWriter
from quad_common.json_text import dumps_json
from quad_common.ros.conversions import imu_msg, odometry_msg, time_msg
from quad_common.ros.qos import LATCHED_QOS, SENSOR_QOS
from quad_evaluation.ekf_scenarios import TICK_NS
from quad_sim.conversions import gps_velocity_msg, magnetic_field_msg, navsatfix_msg

#: The topics of an EKF scenario bag and their types.
EKF_BAG_TOPICS = {
    '/imu/data': 'sensor_msgs/msg/Imu',
    '/gps/fix': 'sensor_msgs/msg/NavSatFix',
    '/gps/vel': 'geometry_msgs/msg/TwistWithCovarianceStamped',
    '/magnetic_field': 'sensor_msgs/msg/MagneticField',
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
        i_imu = i_gps = i_mag = i_est = 0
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

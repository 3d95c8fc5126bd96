"""Scenario runs as messages: the bag ``quad scenario --record`` writes."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rclpy.serialization import serialize_message
from std_msgs.msg import String

from quad_bag.ros_qos import qos_to_dict
from quad_bag.writer import BagWriter
from quad_common.ros.conversions import motor_command_msg, odometry_msg
from quad_common.ros.qos import LATCHED_QOS, SENSOR_QOS
from quad_control.cascade import Setpoint
from quad_control.conversions import setpoint_msg

#: Topics of one vehicle in a scenario bag (under /<vehicle>/ when there are several).
VEHICLE_TOPICS = {
    'ground_truth/odom': 'nav_msgs/msg/Odometry',
    'setpoint': 'trajectory_msgs/msg/MultiDOFJointTrajectory',
    'motor_commands': 'sensor_msgs/msg/JointState',
}
#: The graded result, one std_msgs/String holding the JSON, at the end of the bag.
RESULT_TOPIC = '/scenario/result'


def write_scenario_bag(bag_dir: Path, result: Any) -> None:
    """The run's traces as messages (stamped with simulated time) and the graded result."""
    writer = BagWriter(bag_dir)
    sensor, latched = [qos_to_dict(SENSOR_QOS)], [qos_to_dict(LATCHED_QOS)]
    several = len(result.traces) > 1
    try:
        for name, trace in result.traces.items():
            prefix = f'/{name}/' if several else '/'
            for topic, type_name in VEHICLE_TOPICS.items():
                writer.add_topic(prefix + topic, type_name, sensor)
            for i, t in enumerate(trace.t):
                t_ns = round(t * 1e9)
                messages = {
                    'ground_truth/odom': odometry_msg(t_ns, trace.p_W[i], trace.q_WB[i],
                                                      trace.v_W[i], trace.omega_B[i]),
                    'setpoint': setpoint_msg(t_ns, Setpoint(
                        trace.setpoint_p_W[i], trace.setpoint_v_W[i], trace.setpoint_a_W[i],
                        float(trace.setpoint_yaw[i]))),
                    'motor_commands': motor_command_msg(t_ns, trace.thrusts_n[i]),
                }
                for topic, msg in messages.items():
                    writer.write(prefix + topic, serialize_message(msg), t_ns, t_ns)
        writer.add_topic(RESULT_TOPIC, 'std_msgs/msg/String', latched)
        end_ns = round(result.duration_s * 1e9)
        writer.write(RESULT_TOPIC, serialize_message(String(data=json.dumps(result.to_dict()))),
                     end_ns, end_ns)
    finally:
        writer.close()

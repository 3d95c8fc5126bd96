"""The QoS profiles of the graph's topics (one definition, every node uses these).

``SENSOR_QOS``: reliable, keep last 100: every stream in lockstep (sensors, odometry,
setpoints, motor commands) must lose nothing, and 100 messages cover a short stall.
``LATCHED_QOS``: reliable, transient local, depth 1: state that a late joiner must still get
(the plan, the mission state, the goal, the world markers).
``HISTORY_QOS``: reliable, transient local, depth 1000: events whose whole history a late
joiner (the recorder discovering topics) must still get: every plan and every planner report.
A LATCHED_QOS subscriber of such a topic gets the latest message only.
``SETPOINT_QOS``: SENSOR_QOS, transient local: a controller restarted after a crash gets the
setpoints that cover the time the simulator stands at (its writer keeps the last 100).
"""
from __future__ import annotations

from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

SENSOR_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
HISTORY_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
SETPOINT_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.TRANSIENT_LOCAL)

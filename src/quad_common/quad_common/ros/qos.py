"""The QoS profiles of the graph's topics (one definition, every node uses these).

``SENSOR_QOS``: reliable, keep last 100: every stream in lockstep (sensors, odometry,
setpoints, motor commands) must lose nothing, and 100 messages cover a short stall.
``LATCHED_QOS``: reliable, transient local, depth 1: state that a late joiner must still get
(the plan, the mission state, the goal, the world markers).
``HISTORY_QOS``: reliable, transient local, depth 1000: events whose whole history a late
joiner (the recorder discovering topics) must still get: every plan and every planner report.
A LATCHED_QOS subscriber of such a topic gets the latest message only.
``PLAN_QOS``: HISTORY_QOS with automatic liveliness and a lease of ``PLAN_LEASE_S``: a
subscriber learns within about that long that the planner's process died (a SIGKILL says
nothing; discovery would take Fast DDS's 20 s participant lease). A subscriber asking for a
lease matches only publishers that offer one: ``PLAN_WATCH_QOS`` (depth 1) is for a second
subscription that watches the planner's liveliness, beside one with LATCHED_QOS that hears
any publisher of the topic.
"""
from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy

SENSOR_QOS = QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE)
LATCHED_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
HISTORY_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: The planner's liveliness lease [s]: a dead planner is noticed after about this long.
PLAN_LEASE_S = 2.0
PLAN_QOS = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL,
                      liveliness=LivelinessPolicy.AUTOMATIC,
                      liveliness_lease_duration=Duration(seconds=PLAN_LEASE_S))
PLAN_WATCH_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.TRANSIENT_LOCAL,
                            liveliness=LivelinessPolicy.AUTOMATIC,
                            liveliness_lease_duration=Duration(seconds=PLAN_LEASE_S))

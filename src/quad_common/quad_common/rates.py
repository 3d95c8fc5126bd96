"""The rates of the graph's streams that several nodes must agree on (ROS-free).

The 500 Hz control loop (IMU -> controller -> motor commands -> simulator) stays at the
simulator's control period. What navigates (the estimate on ``odom``, the ground truth on
``ground_truth/odom``) goes out at ``NAV_PERIOD_S``, PX4's convention for the vehicle odometry it
sends to ROS 2 (``dds_topics.yaml``: ``vehicle_odometry`` rate-limited to 100 Hz): the mission,
the planner and the scan need no more, and every message less is one rclpy reception less
(120-150 us of CPU each on the project's 2-core machine, ``scripts/dds_cost.py``).
"""
from __future__ import annotations

#: Simulated time between two navigation-rate messages (``odom``, ``ground_truth/odom``) [s]:
#: 100 Hz, every fifth control period; their stamps are multiples of it.
NAV_PERIOD_S = 0.01


def on_period(t_ns: int, period_ns: int) -> bool:
    """Whether a message stamped ``t_ns`` falls on the grid of ``period_ns`` (0: every one)."""
    return period_ns <= 0 or t_ns % period_ns == 0


def period_ns(period_s: float, name: str) -> int:
    """``period_s`` in integer nanoseconds; ValueError naming the parameter for a negative or
    non-finite one (0 means every message)."""
    import math

    if not (math.isfinite(period_s) and period_s >= 0):
        raise ValueError(f'{name} must be a finite number >= 0 s, got {period_s}')
    return round(period_s * 1e9)

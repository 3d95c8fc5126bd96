"""The rates of the graph's streams that several nodes must agree on (ROS-free).

The 250 Hz control loop (IMU -> controller -> motor commands -> simulator, PX4 SITL's lockstep
step) stays at the simulator's control period. What navigates (the estimate on ``odom``, the
ground truth on ``ground_truth/odom``) goes out at ``NAV_PERIOD_S``, at least PX4's convention
for the vehicle odometry it sends to ROS 2 (``dds_topics.yaml``: ``vehicle_odometry``
rate-limited to 100 Hz): the mission, the planner and the scan need no more, and every message
less is one rclpy reception less (120-150 us of CPU each on the project's 2-core machine,
``scripts/dds_cost.py``).
"""
from __future__ import annotations

#: Simulated time between two navigation-rate messages (``odom``, ``ground_truth/odom``) [s]:
#: 125 Hz, every second control period (at least PX4's 100 Hz, on the 4 ms grid); their stamps
#: are multiples of it.
NAV_PERIOD_S = 0.008
#: Simulated time between two mission steps and setpoints [s]: 62.5 Hz, every second
#: navigation period (FCND's trajectory rate is 50 Hz). A multiple of ``NAV_PERIOD_S``: in
#: lockstep the command of a time waits for a setpoint covering it, which the mission sends on
#: the first odometry at or after each multiple, so off the odometry's grid the command of a
#: multiple would wait for a setpoint that waits for it.
SETPOINT_PERIOD_S = 2 * NAV_PERIOD_S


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


def next_on_grid(t_ns: int, period_ns: int, grid_ns: int) -> int:
    """The time [ns] of the first event after ``t_ns`` of a schedule of ``period_ns`` (events
    at its multiples) that can only be seen on the multiples of ``grid_ns`` (0: anywhere): an
    event at d is seen at the last multiple of ``grid_ns`` at or before d. So a 10 Hz lidar that
    takes the 125 Hz ground truth scans at 0, 96, 200, 296, 400 ms: deterministic, and never
    waiting for a pose that is not published."""
    def seen(d: int) -> int:
        return d - d % grid_ns if grid_ns > 0 else d

    d = (t_ns // period_ns + 1) * period_ns
    while seen(d) <= t_ns:
        d += period_ns
    return seen(d)

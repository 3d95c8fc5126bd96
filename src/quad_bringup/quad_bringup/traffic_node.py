"""Traffic node: publishes IMU, odometry, path and point-cloud messages at a fixed rate.

A load and plumbing generator for the demo graph and the bag tests: a vehicle flying a circle of
``radius_m`` at ``speed_mps``, every message stamped ``t0 + k / rate_hz`` for its sequence
number k, so a reader can check order and loss from the stamps alone. With ``duration_s`` > 0
it publishes exactly ``rate_hz * duration_s`` messages per topic and then ends its process;
with ``min_subscribers`` > 0 it waits until every topic has that many subscribers first.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile
from rclpy.task import Future
from sensor_msgs.msg import Imu, PointCloud2

from quad_common.ros.conversions import cloud_msg, imu_msg, odometry_msg, time_msg
from quad_common.ros.node_main import run_node

#: Longest wait for subscribers to acknowledge the last messages [s].
ACK_TIMEOUT_S = 5.0
#: Standard gravity [m/s^2] (the IMU reports specific force, so at rest it reads +g on z).
GRAVITY_MPS2 = 9.80665


#: Altitude of the circle [m].
ALTITUDE_M = 5.0


def circle_state(t_s: float, radius_m: float, speed_mps: float) -> dict[str, Any]:
    """Position, velocity, acceleration [m, m/s, m/s^2; map ENU] and yaw [rad] on the circle.

    Plain floats, not numpy: this runs several thousand times a second.
    """
    omega = speed_mps / radius_m
    angle = omega * t_s
    c, s = math.cos(angle), math.sin(angle)
    return {
        'p_W': (radius_m * c, radius_m * s, ALTITUDE_M),
        'v_W': (-speed_mps * s, speed_mps * c, 0.0),
        'a_W': (-speed_mps * omega * c, -speed_mps * omega * s, 0.0),
        'yaw': angle + math.pi / 2.0,
        'yaw_rate': omega,
    }


class TrafficNode(Node):
    """Publishes ``demo/imu``, ``demo/odom``, ``demo/path`` and ``demo/points``."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'traffic')
        super().__init__(**kwargs)
        self.rate_hz = self.declare_parameter('rate_hz', 100.0, ParameterDescriptor(
            description='messages per second on each topic [Hz]',
            floating_point_range=[FloatingPointRange(from_value=0.001,
                                                     to_value=100000.0)])).value
        self.duration_s = self.declare_parameter('duration_s', 0.0, ParameterDescriptor(
            description='publish for this long, then exit [s]; 0 runs until stopped')).value
        self.min_subscribers = self.declare_parameter('min_subscribers', 0, ParameterDescriptor(
            description='wait until every topic has this many subscribers')).value
        self.radius_m = self.declare_parameter('radius_m', 20.0, ParameterDescriptor(
            description='radius of the circle flown [m]')).value
        self.speed_mps = self.declare_parameter('speed_mps', 5.0, ParameterDescriptor(
            description='speed along the circle [m/s]')).value
        self.points = self.declare_parameter('points', 64, ParameterDescriptor(
            description='points per point cloud')).value
        self.path_poses = self.declare_parameter('path_poses', 10, ParameterDescriptor(
            description='poses per path (one per second of flight ahead)')).value
        if self.duration_s < 0 or self.min_subscribers < 0 or self.points < 0:
            raise ValueError('traffic: duration_s, min_subscribers and points must be >= 0')
        if self.radius_m <= 0 or self.path_poses < 1:
            raise ValueError('traffic: radius_m must be > 0 and path_poses >= 1')

        self.pub_imu = self.create_publisher(Imu, 'demo/imu', 1000)
        self.pub_odom = self.create_publisher(Odometry, 'demo/odom', 1000)
        self.pub_path = self.create_publisher(
            Path, 'demo/path', QoSProfile(depth=1000, durability=DurabilityPolicy.VOLATILE))
        self.pub_points = self.create_publisher(PointCloud2, 'demo/points', 1000)
        self.total = round(self.rate_hz * self.duration_s) if self.duration_s > 0 else None
        self.sent = 0
        self.t0_ns: int | None = None
        self.finished = Future()
        self.create_timer(min(0.001, 1.0 / self.rate_hz), self._tick)

    def _ready(self) -> bool:
        return all(p.get_subscription_count() >= self.min_subscribers
                   for p in (self.pub_imu, self.pub_odom, self.pub_path, self.pub_points))

    def _tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self.t0_ns is None:
            if not self._ready():
                return
            self.t0_ns = now_ns
        due = int((now_ns - self.t0_ns) * self.rate_hz // 1e9) + 1
        if self.total is not None:
            due = min(due, self.total)
        while self.sent < due:
            self._publish(self.sent)
            self.sent += 1
        if self.total is not None and self.sent >= self.total and not self.finished.done():
            # one bounded wait, so that what was sent is delivered before the process ends
            for publisher in (self.pub_imu, self.pub_odom, self.pub_path, self.pub_points):
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            self.get_logger().info(f'published {self.sent} messages per topic')
            self.finished.set_result(self.sent)

    def _publish(self, k: int) -> None:
        assert self.t0_ns is not None
        t_s = k / self.rate_hz
        t_ns = self.t0_ns + round(t_s * 1e9)
        state = circle_state(t_s, self.radius_m, self.speed_mps)
        self.pub_imu.publish(imu_message(t_ns, state))
        self.pub_odom.publish(odometry_message(t_ns, state))
        self.pub_path.publish(path_message(t_ns, [
            circle_state(t_s + i, self.radius_m, self.speed_mps) for i in range(self.path_poses)]))
        self.pub_points.publish(cloud_message(t_ns, state['p_W'], self.points))


def _yaw_quaternion(yaw: float) -> np.ndarray:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    return np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])


def imu_message(t_ns: int, state: dict[str, Any]) -> Imu:
    """Specific force and rate [m/s^2, rad/s; base_link FLU] of level flight on the circle."""
    yaw, a_W = state['yaw'], state['a_W']
    # body x points along the velocity: the world acceleration in FLU, plus +g on z
    accel_B = [math.cos(yaw) * a_W[0] + math.sin(yaw) * a_W[1],
               -math.sin(yaw) * a_W[0] + math.cos(yaw) * a_W[1], GRAVITY_MPS2]
    return imu_msg(t_ns, accel_B, [0.0, 0.0, state['yaw_rate']],
                   q_WB=_yaw_quaternion(yaw))


def odometry_message(t_ns: int, state: dict[str, Any]) -> Odometry:
    """Pose in ``map`` and twist in ``base_link`` on the circle."""
    return odometry_msg(t_ns, state['p_W'], _yaw_quaternion(state['yaw']), state['v_W'],
                        [0.0, 0.0, state['yaw_rate']])


def path_message(t_ns: int, states: list[dict[str, Any]]) -> Path:
    """The next stretch of the circle as a path in ``map``."""
    msg = Path()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), 'map'
    for state in states:
        pose = PoseStamped()
        pose.header = msg.header
        pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (
            float(v) for v in state['p_W'])
        pose.pose.orientation.w = 1.0
        msg.poses.append(pose)
    return msg


def cloud_message(t_ns: int, centre_W: tuple[float, float, float], count: int) -> PointCloud2:
    """``count`` points on a ring of 10 m around ``centre_W`` [m; map]."""
    angles = np.linspace(0.0, 2.0 * np.pi, count, endpoint=False)
    return cloud_msg(t_ns, np.column_stack([centre_W[0] + 10.0 * np.cos(angles),
                                            centre_W[1] + 10.0 * np.sin(angles),
                                            np.full(count, centre_W[2])]))


NODE_CLASS = TrafficNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_traffic``."""
    return run_node(TrafficNode, __doc__.splitlines()[0], argv, prog='quad_traffic')


if __name__ == '__main__':
    raise SystemExit(main())

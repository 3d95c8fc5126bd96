"""Player node: republishes a bag's messages with their recorded timing.

Messages go out in file order, each when ``(log_time - first_log_time) / rate`` has passed since
playback began (``rate`` 0 plays as fast as possible), from a 1 ms timer that publishes every
message due (nothing sleeps in a callback). With ``clock`` it also publishes ``/clock`` from bag
time. With ``wait_for_subscribers`` > 0 it starts only once every topic has that many
subscribers (or ``wait_timeout_s`` has passed), so nothing is sent before anyone listens.
The process ends when the bag has been played.
"""
from __future__ import annotations

import time
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.task import Future
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from quad_bag.reader import bag_info, read_raw
from quad_bag.ros_qos import playback_qos
from quad_common.ros.msg_types import get_message_class
from quad_common.ros.node_main import run_node

TICK_S = 0.001
#: Messages published per tick at most when playing as fast as possible.
BURST = 500
#: Longest wait for reliable subscribers to acknowledge the last messages [s].
ACK_TIMEOUT_S = 5.0


class PlayerNode(Node):
    """Plays one bag; see the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'player')
        super().__init__(**kwargs)
        bag = self.declare_parameter('bag', '', ParameterDescriptor(
            description='bag directory (or .mcap file) to play')).value
        self.rate = self.declare_parameter('rate', 1.0, ParameterDescriptor(
            description='playback speed factor; 0 plays as fast as possible')).value
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description='play only these topics; default all')).value or None
        self.publish_clock = self.declare_parameter('clock', False, ParameterDescriptor(
            description='publish /clock from bag time')).value
        self.wait_for_subscribers = self.declare_parameter(
            'wait_for_subscribers', 0, ParameterDescriptor(
                description='subscribers every topic needs before playback starts')).value
        self.wait_timeout_s = self.declare_parameter('wait_timeout_s', 10.0, ParameterDescriptor(
            description='longest wait for those subscribers [s]')).value
        depth = self.declare_parameter('queue_depth', 1000, ParameterDescriptor(
            description='publisher history depth [messages]')).value
        if not bag:
            raise ValueError("player: parameter 'bag' is required")
        if self.rate < 0:
            raise ValueError(f'player: rate must be >= 0, got {self.rate}')
        info = bag_info(bag)
        if info.truncated:
            self.get_logger().warn(f'{bag} is truncated: {info.truncation_detail}')
        self._playback = {}
        for topic in info.topics:
            if topics is not None and topic.name not in topics:
                continue
            self._playback[topic.name] = self.create_publisher(
                get_message_class(topic.type), topic.name,
                playback_qos(topic.offered_qos_profiles, depth))
        self._clock_pub = (self.create_publisher(Clock, '/clock', QoSProfile(depth=10))
                           if self.publish_clock else None)
        self._messages = read_raw(bag, list(self._playback))
        self._next = next(self._messages, None)
        self._first_ns = self._next.log_time_ns if self._next else 0
        self._start_wall: float | None = None
        self._wait_started = time.monotonic()
        self.published = 0
        self.finished = Future()
        self.create_timer(TICK_S, self._tick)

    def _ready(self) -> bool:
        if self.wait_for_subscribers <= 0:
            return True
        if time.monotonic() - self._wait_started > self.wait_timeout_s:
            self.get_logger().warn('not every topic has its subscribers; playing anyway')
            return True
        return all(p.get_subscription_count() >= self.wait_for_subscribers
                   for p in self._playback.values())

    def _tick(self) -> None:
        if self.finished.done():
            return
        if self._start_wall is None:
            if not self._ready():
                return
            self._start_wall = time.monotonic()
        elapsed_ns = (time.monotonic() - self._start_wall) * 1e9
        burst = 0
        while self._next is not None:
            offset = self._next.log_time_ns - self._first_ns
            if self.rate > 0 and offset / self.rate > elapsed_ns:
                break
            if self.rate == 0 and burst >= BURST:
                return
            if self._clock_pub is not None:
                self._clock_pub.publish(Clock(clock=Time(
                    nanoseconds=self._next.log_time_ns).to_msg()))
            self._playback[self._next.topic].publish(self._next.data)
            self.published += 1
            burst += 1
            self._next = next(self._messages, None)
        if self._next is None:
            # one bounded wait at the end, so a process that exits next loses nothing in flight
            for publisher in self._playback.values():
                publisher.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S))
            self.get_logger().info(f'played {self.published} messages')
            self.finished.set_result(self.published)


NODE_CLASS = PlayerNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_player``."""
    return run_node(PlayerNode, __doc__.splitlines()[0], argv, prog='quad_player')


if __name__ == '__main__':
    raise SystemExit(main())

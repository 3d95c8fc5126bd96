"""Topic monitor node: counts the messages of some topics and logs their rates.

Like ``ros2 topic hz`` for several topics at once: every ``report_period_s`` it logs, per topic,
the message count and the rate over the last period. Subscriptions are raw (nothing decoded).
"""
from __future__ import annotations

from typing import Any

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter

from quad_common.ros.msg_types import get_message_class
from quad_common.ros.node_main import run_node


class MonitorNode(Node):
    """Counts messages on ``topics`` (pairs of name and type, ``name:pkg/msg/Type``)."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'monitor')
        super().__init__(**kwargs)
        topics = self.declare_parameter('topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
            description='topics to count, each "name:pkg/msg/Type"; default none')).value or []
        period = self.declare_parameter('report_period_s', 1.0, ParameterDescriptor(
            description='how often rates are logged [s]')).value
        if period <= 0:
            raise ValueError('monitor: report_period_s must be > 0')
        self.counts: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self._period = period
        for entry in topics:
            name, sep, type_name = entry.partition(':')
            if not sep or not name:
                raise ValueError(f'monitor: topic entry {entry!r} is not "name:pkg/msg/Type"')
            topic = self.resolve_topic_name(name)
            self.counts[topic] = 0
            self.create_subscription(get_message_class(type_name), topic,
                                     lambda _msg, t=topic: self._count(t), 1000, raw=True)
        self.create_timer(period, self._report)

    def _count(self, topic: str) -> None:
        self.counts[topic] += 1

    def _report(self) -> None:
        parts = []
        for topic, count in self.counts.items():
            rate = (count - self._last.get(topic, 0)) / self._period
            self._last[topic] = count
            parts.append(f'{topic} {count} ({rate:.0f} Hz)')
        self.get_logger().info('; '.join(parts) or 'no topics')


NODE_CLASS = MonitorNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_topic_monitor``."""
    return run_node(MonitorNode, __doc__.splitlines()[0], argv, prog='quad_topic_monitor')


if __name__ == '__main__':
    raise SystemExit(main())

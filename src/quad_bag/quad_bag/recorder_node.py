"""Recorder node: writes topics to a rosbag2-compatible MCAP bag.

Topics are discovered from the graph every ``discovery_period_s`` (all of them with
``all_topics``, or the listed ones once they appear), subscribed raw with a QoS adapted to their
publishers, and written as received. Publishers that come and go (a node that dies, or is
restarted) change nothing for the other topics.

Durability: every ``flush_period_s`` (0.5 s) of wall time, on a steady-clock timer and after any
message that arrives once the period has passed, the current chunk is closed, written and
fsynced and metadata.yaml rewritten (``quad_bag.writer``), so a SIGKILL loses at most the
messages of the last ``flush_period_s`` plus one flush; SIGINT/SIGTERM finalize the file.

In a composed process (``quad_bringup.composed --record``) the recorder is one of its nodes:
the topics published on the process's intra-process bus (``quad_common.ros.intra``: the
control loop's streams) are taken from the bus as bytes, in publish order, without a DDS
write; the others through DDS as usual. A killed process leaves its bag readable to the last
flushed chunk, as a killed recorder does.

Restart: with ``append`` (false by default) a recorder whose ``output`` already holds a bag (one
that died) continues it in the next split file ``<bag>_<k>.mcap`` instead of refusing, and drops
the transient-local history its publishers send it again that the earlier files already hold
(``RedeliveryFilter``). Without ``append`` an existing non-empty ``output`` is a start-up error.
"""
from __future__ import annotations

import time
from datetime import datetime
from typing import Any

import rclpy.logging
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from quad_bag.ros_qos import adapted_qos, qos_to_dict
from quad_bag.writer import COMPRESSION, BagWriter
from quad_common.ros.intra import current_bus
from quad_common.ros.msg_types import get_message_class
from quad_common.ros.node_main import run_node

#: On SIGINT/SIGTERM, keep recording what is still arriving for up to this long [s].
DRAIN_S = 3.0


def default_bag_name() -> str:
    """rosbag2's default output name, ``rosbag2_YYYY_MM_DD-HH_MM_SS``."""
    return datetime.now().strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


class RecorderNode(Node):
    """Subscribes to topics and writes what arrives; see the module docstring."""

    #: rclpy's EventsExecutor: the SingleThreadedExecutor rebuilt its wait set for nearly
    #: every message, two thirds of the recorder's time at 2,000 messages per simulated
    #: second. It cannot pass the message info, so a message's log time is its receive time
    #: taken in the callback (rosbag2's too), on the node's clock (simulated time with
    #: use_sim_time).
    executor_kind = 'events'

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'recorder')
        super().__init__(**kwargs)
        self.output = self.declare_parameter(
            'output', '', ParameterDescriptor(
                description='bag directory to create; empty: rosbag2_<date>-<time>')).value
        # A string array cannot default to [] in rclpy (it infers BYTE_ARRAY): declared by
        # type, unset means "no topics listed".
        self.topics = list(self.declare_parameter(
            'topics', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description='topics to record (absolute or relative names); default none'),
        ).value or [])
        self.all_topics = self.declare_parameter(
            'all_topics', False, ParameterDescriptor(
                description='record every topic that appears (hidden topics excluded)')).value
        discovery_period_s = self.declare_parameter(
            'discovery_period_s', 0.1, ParameterDescriptor(
                description='how often the graph is searched for new topics [s]')).value
        flush_period_s = self.declare_parameter(
            'flush_period_s', 0.5, ParameterDescriptor(
                description='how often written data is forced to disk [s]')).value
        self.queue_depth = self.declare_parameter(
            'queue_depth', 1000, ParameterDescriptor(
                description='subscription history depth per topic [messages]')).value
        compression = self.declare_parameter(
            'compression', 'none', ParameterDescriptor(
                description='MCAP chunk compression: ' + ', '.join(COMPRESSION))).value
        append = self.declare_parameter(
            'append', False, ParameterDescriptor(
                description='when output already holds a bag, continue it in the next split '
                            'file <bag>_<k>.mcap (a restarted recorder) instead of '
                            'refusing')).value

        self.topics = [self.resolve_topic_name(t) for t in self.topics if t]
        if not self.topics and not self.all_topics:
            raise ValueError('recorder: give topics to record or set all_topics')
        if discovery_period_s <= 0 or flush_period_s <= 0 or self.queue_depth < 1:
            raise ValueError('recorder: discovery_period_s, flush_period_s and queue_depth '
                             'must be positive')
        self.writer = BagWriter(self.output or default_bag_name(), compression=compression,
                                append=bool(append))
        self._repeats = self.writer.redelivery_filter()
        self.repeats_dropped = 0
        self._recorded: dict[str, Any] = {}
        self.bus_callbacks: list[Any] = []  # what it takes from a composed process's bus
        self._use_sim_time = self.get_parameter('use_sim_time').value
        self._flush_period_ns = int(flush_period_s * 1e9)
        self._next_flush_ns = time.monotonic_ns() + self._flush_period_ns
        self.create_timer(discovery_period_s, self._discover)
        # Wall time, whatever use_sim_time says: a stopped simulation must not stop flushing.
        # Checked four times a period, so an idle recorder flushes within 1.25 periods.
        self.create_timer(flush_period_s / 4, self._flush_if_due,
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._discover()
        earlier = len(self.writer.earlier)
        self.get_logger().info(
            f'Recording to {self.writer.file_path}' + (
                f' (continuing a bag of {earlier} earlier file{"s" * (earlier > 1)}, '
                f'{sum(f.message_count for f in self.writer.earlier)} messages)'
                if earlier else ''))

    def _wanted(self, topic: str) -> bool:
        if self.all_topics:
            return not any(part.startswith('_') for part in topic.split('/'))
        return topic in self.topics

    def _discover(self) -> None:
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or not types or not self._wanted(topic):
                continue
            self._subscribe(topic, types[0])

    def _subscribe(self, topic: str, type_name: str) -> None:
        publishers = [p for p in self.get_publishers_info_by_topic(topic)
                      if p.topic_type == type_name]
        if not publishers:
            return  # only subscribers so far: wait for a publisher to learn its QoS
        offered = [qos_to_dict(p.qos_profile) for p in publishers]
        try:
            msg_class = get_message_class(type_name)
            self.writer.add_topic(topic, type_name, offered)
        except (ValueError, LookupError) as exc:
            self.get_logger().error(f'cannot record {topic} ({type_name}): {exc}')
            self._recorded[topic] = None
            return
        bus = current_bus()
        if bus is not None and topic in bus.published:  # composed: straight from its nodes
            callback = lambda data, t=topic: self._on_message(t, data)  # noqa: E731
            bus.subscribe(topic, callback)
            self.bus_callbacks.append(callback)
            self._recorded[topic] = bus
            self.get_logger().info(f'Recording {topic} ({type_name}) from the process\'s bus')
            return
        self._recorded[topic] = self.create_subscription(
            msg_class, topic, lambda data, t=topic: self._on_message(t, data),
            adapted_qos(offered, self.queue_depth), raw=True)
        self.get_logger().info(f'Subscribed to {topic} ({type_name})')

    @property
    def activity(self) -> int:
        """Messages written so far (run_node drains while this keeps changing)."""
        return self.writer.message_count

    def _flush_if_due(self) -> None:
        now = time.monotonic_ns()
        if now >= self._next_flush_ns:
            self.writer.flush()
            self._next_flush_ns = time.monotonic_ns() + self._flush_period_ns

    def _on_message(self, topic: str, data: bytes) -> None:
        received = self.get_clock().now().nanoseconds if self._use_sim_time else time.time_ns()
        if self._repeats.repeated(topic, data):
            self.repeats_dropped += 1
            return
        self.writer.write(topic, data, received, received)
        self._flush_if_due()

    def destroy_node(self) -> None:
        """Finalize the bag, then destroy the node."""
        self.writer.close()
        # The context may already be shut down by a signal: log without /rosout.
        rclpy.logging.get_logger(self.get_name()).info(
            f'Recorded {self.writer.message_count} messages to {self.writer.bag_dir}')
        super().destroy_node()


NODE_CLASS = RecorderNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_recorder``."""
    return run_node(RecorderNode, __doc__.splitlines()[0], argv, prog='quad_recorder',
                    drain_s=DRAIN_S)


if __name__ == '__main__':
    raise SystemExit(main())

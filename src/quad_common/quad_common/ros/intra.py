"""Intra-process delivery of the control loop's streams between nodes composed in one process.

rclcpp hands a message from a publisher to a subscription in the same process without the
middleware (intra-process communication); rclpy has no such path, so in ``quad launch
--composed`` every message of the 250 Hz loop (IMU -> EKF -> controller -> simulator, and the
odometry, ground truth and lockstep reports beside it) went out through DDS and came back
through the executor into the same process. With a bus installed (``install_bus``, done by
``quad_bringup.composed`` before it creates the nodes):

- ``stream_subscription`` registers its callback on the bus instead of creating a DDS
  subscription, and ``StreamPublisher.publish`` still publishes the bytes on DDS (for the
  recorder and any other process) and also queues them for every callback registered on the
  topic (resolved name: namespaces and remappings apply as for DDS);
- the process's spin loop runs the queue (``IntraProcessBus.drain``) between executor steps,
  in publish order, so a callback that publishes never calls another callback from inside
  itself.

A composed process records from the bus too: its recorder (``quad_bag.recorder_node``,
created with the nodes) takes the topics published on the bus (``IntraProcessBus.published``)
as bytes from it, so with nobody else listening the streams need no DDS write at all: a
``StreamPublisher`` on a bus skips DDS while its topic has no DDS subscriber (the count is
read again every ``MATCH_REFRESH_S`` of wall time, so a subscriber in another process, a
``quad bag record`` or a viewer, gets the stream from then on).

Publishers in other processes on those topics are not heard by the composed nodes (each of
these streams has one publisher in the graph). Without a bus (one process per node, tests)
both helpers are plain rclpy: a raw DDS subscription and a publisher of bytes. Only
serialized messages (bytes) travel the bus, so a subscriber gets the same thing either way.
"""
from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from typing import Any

_BUS: IntraProcessBus | None = None
#: Messages a StreamPublisher's DDS history keeps at least (for the recorder's repairs).
WRITER_DEPTH = 1000
#: How often a StreamPublisher on a bus reads its DDS subscription count again [s, wall].
MATCH_REFRESH_S = 0.5


class IntraProcessBus:
    """Callbacks per topic and the queue of deliveries not yet made."""

    def __init__(self) -> None:
        self.routes: dict[str, list[Callable[[bytes], None]]] = {}
        self.published: set[str] = set()
        """The topics a StreamPublisher of this process publishes (resolved names)."""
        self.queue: deque[tuple[Callable[[bytes], None], bytes]] = deque()
        self.delivered = 0

    def subscribe(self, topic: str, callback: Callable[[bytes], None]) -> None:
        """Deliver what is published on ``topic`` (a resolved name) to ``callback``."""
        self.routes.setdefault(topic, []).append(callback)

    def subscriber_count(self, topic: str) -> int:
        """Callbacks registered on ``topic`` (a resolved name)."""
        return len(self.routes.get(topic, ()))

    def publish(self, topic: str, data: bytes) -> None:
        """Queue ``data`` for every callback on ``topic``."""
        for callback in self.routes.get(topic, ()):
            self.queue.append((callback, data))

    def drain(self, limit: int) -> int:
        """Make up to ``limit`` queued deliveries, oldest first (a callback's own
        publications join the end of the queue); returns how many were made."""
        made = 0
        queue = self.queue
        while queue and made < limit:
            callback, data = queue.popleft()
            callback(data)
            made += 1
        self.delivered += made
        return made


def install_bus() -> IntraProcessBus:
    """Install a bus for the nodes created from now on in this process and return it."""
    global _BUS
    _BUS = IntraProcessBus()
    return _BUS


def uninstall_bus() -> None:
    """Back to plain DDS for nodes created from now on."""
    global _BUS
    _BUS = None


def current_bus() -> IntraProcessBus | None:
    """The bus of this process, None without one."""
    return _BUS


def local_subscriber_count(node: Any, topic: str) -> int:
    """Subscriptions to ``topic`` on this process's bus (0 without one): what
    ``node.count_subscribers`` does not see."""
    bus = _BUS
    return bus.subscriber_count(node.resolve_topic_name(topic)) if bus is not None else 0


def stream_subscription(node: Any, msg_type: Any, topic: str,
                        callback: Callable[[bytes], None], qos: Any) -> Any:
    """Serialized ``msg_type`` messages on ``topic`` to ``callback``: through the process's
    bus when one is installed (returns None), else a raw DDS subscription (returned)."""
    bus = _BUS
    if bus is not None:
        bus.subscribe(node.resolve_topic_name(topic), callback)
        return None
    return node.create_subscription(msg_type, topic, callback, qos, raw=True)


class StreamPublisher:
    """A publisher of serialized messages that also feeds the process's bus, if any.

    Its DDS history keeps at least ``WRITER_DEPTH`` messages (depth is not part of QoS
    matching: subscribers keep theirs). A reliable writer repairs what a reader missed only
    from its history, and a graph on the bus can run ahead of a starved recorder in another
    process; the deeper history gives the recorder more time to catch up before anything is
    lost.
    """

    def __init__(self, node: Any, msg_type: Any, topic: str, qos: Any) -> None:
        from rclpy.qos import DurabilityPolicy, QoSProfile

        profile = qos if isinstance(qos, QoSProfile) else QoSProfile(depth=int(qos))
        deeper = QoSProfile(history=profile.history, depth=max(profile.depth, WRITER_DEPTH),
                            reliability=profile.reliability, durability=profile.durability,
                            liveliness=profile.liveliness,
                            liveliness_lease_duration=profile.liveliness_lease_duration)
        self.publisher = node.create_publisher(msg_type, topic, deeper)
        self.topic = self.publisher.topic_name
        self.bus = _BUS
        self._dds_readers = 1  # without a bus: always publish on DDS
        self._refresh_at = 0.0
        # a latched stream keeps its history on DDS for late joiners: always published there
        self._always_dds = profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
        if self.bus is not None:
            self.bus.published.add(self.topic)

    def publish(self, data: bytes) -> None:
        """Publish serialized ``data`` on DDS (on a bus: only while DDS has a subscriber)
        and on the bus; a transient-local one always on DDS."""
        bus = self.bus
        if bus is None or self._always_dds:
            self.publisher.publish(data)
            if bus is not None:
                bus.publish(self.topic, data)
            return
        now = time.monotonic()
        if now >= self._refresh_at:
            self._dds_readers = self.publisher.get_subscription_count()
            self._refresh_at = now + MATCH_REFRESH_S
        if self._dds_readers:
            self.publisher.publish(data)
        bus.publish(self.topic, data)

    def get_subscription_count(self) -> int:
        """DDS subscriptions plus the bus's callbacks on this topic."""
        local = self.bus.subscriber_count(self.topic) if self.bus is not None else 0
        return self.publisher.get_subscription_count() + local

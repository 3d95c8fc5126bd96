"""quad_common.ros.intra, for real: without a bus the stream helpers are plain rclpy; with one,
the nodes of the process get the streams from the bus in publish order while DDS still
carries every message to the other subscribers."""
from __future__ import annotations

import pytest
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock

from quad_common.ros import intra
from quad_common.ros.cdr import clock_cdr, decode_stamp
from quad_common.ros.qos import SENSOR_QOS


@pytest.fixture
def bus():
    installed = intra.install_bus()
    try:
        yield installed
    finally:
        intra.uninstall_bus()


def test_without_a_bus_the_helpers_are_a_raw_subscription_and_a_publisher_of_bytes(ros):
    assert intra.current_bus() is None
    node = ros.node('plain')
    got = []
    sub = intra.stream_subscription(node, Clock, 'ticks', got.append, SENSOR_QOS)
    assert sub is not None and sub.raw
    pub = intra.StreamPublisher(node, Clock, 'ticks', SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() == 1, timeout_s=10.0)
    for t in (5, 6, 7):
        pub.publish(clock_cdr(t))
    ros.spin_until(lambda: len(got) == 3, timeout_s=10.0)
    assert [decode_stamp(data) for data in got] == [5, 6, 7]
    assert intra.local_subscriber_count(node, 'ticks') == 0


def test_with_a_bus_deliveries_are_in_publish_order_and_dds_still_carries_them(ros, bus):
    node = ros.node('composed', namespace='quad1')
    order: list[tuple[str, int]] = []
    ticks = intra.StreamPublisher(node, Clock, 'ticks', SENSOR_QOS)
    echo = intra.StreamPublisher(node, Clock, 'echo', SENSOR_QOS)

    def on_tick(data: bytes) -> None:  # publishes from inside a delivery
        order.append(('tick', decode_stamp(data)))
        echo.publish(clock_cdr(decode_stamp(data) + 100))

    assert intra.stream_subscription(node, Clock, 'ticks', on_tick, SENSOR_QOS) is None
    intra.stream_subscription(node, Clock, 'echo',
                              lambda data: order.append(('echo', decode_stamp(data))),
                              SENSOR_QOS)
    # the namespace applies as for DDS; a DDS subscriber elsewhere still counts as one
    assert bus.subscriber_count('/quad1/ticks') == 1
    assert intra.local_subscriber_count(node, 'ticks') == 1
    outside = ros.node('outside')
    heard = []
    outside.create_subscription(Clock, '/quad1/echo', lambda m: heard.append(m), SENSOR_QOS)
    ros.spin_until(lambda: echo.get_subscription_count() == 2, timeout_s=10.0)

    ticks.publish(clock_cdr(1))
    ticks.publish(clock_cdr(2))
    assert order == []  # nothing is delivered from inside publish
    assert bus.drain(1) == 1 and order == [('tick', 1)]
    assert bus.drain(100) == 3
    # the echo of 1 was queued behind tick 2: first in, first out, never nested
    assert order == [('tick', 1), ('tick', 2), ('echo', 101), ('echo', 102)]
    assert bus.drain(100) == 0 and bus.delivered == 4
    ros.spin_until(lambda: len(heard) == 2, timeout_s=10.0)
    assert [m.clock.sec * 10**9 + m.clock.nanosec for m in heard] == [101, 102]


def test_an_odometry_publisher_feeds_bus_and_dds_with_the_same_bytes(ros, bus):
    from quad_common.ros.conversions import odometry_bytes, odometry_msg

    node = ros.node('estimator')
    pub = intra.StreamPublisher(node, Odometry, 'odom', SENSOR_QOS)
    local, remote = [], []
    intra.stream_subscription(node, Odometry, 'odom', local.append, SENSOR_QOS)
    ros.node('listener').create_subscription(Odometry, 'odom', remote.append, SENSOR_QOS)
    ros.spin_until(lambda: pub.get_subscription_count() == 2, timeout_s=10.0)
    args = (2_000_000, [1.0, 2.0, 3.0], [0.0, 0.0, 0.0, 1.0], [0.5, 0.0, 0.0], [0.0] * 3)
    pub.publish(odometry_bytes(*args))
    bus.drain(10)
    ros.spin_until(lambda: len(remote) == 1, timeout_s=10.0)
    assert local == [odometry_bytes(*args)]
    assert remote[0] == odometry_msg(*args)

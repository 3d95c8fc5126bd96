"""quad bag play: timing scaled by --rate, topic selection, /clock from bag time."""
from __future__ import annotations

import pytest

from bag_helpers import PERIOD_NS, T0_NS, write_small_bag


@pytest.mark.slow
def test_play_selected_topics_at_half_speed_with_clock(tmp_path, processes, ros):
    from nav_msgs.msg import Path
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Imu

    count = 200  # 199 ms of bag time
    bag = write_small_bag(tmp_path / 'bag', count=count)
    node = ros.node('play_listener')
    imu, paths, clock = [], [], []
    # the publisher's send time, as the middleware stamps it [ns]
    node.create_subscription(Imu, '/imu', lambda m, info: imu.append(
        (info['source_timestamp'], m)), 1000)
    node.create_subscription(Path, '/path', lambda m: paths.append(m), 1000)
    node.create_subscription(Clock, '/clock', lambda m: clock.append(
        m.clock.sec * 1_000_000_000 + m.clock.nanosec), 1000)
    player = processes.quad('bag', 'play', str(bag), '--topics', '/imu', '--clock',
                            '--rate', '0.5', '--wait-for-subscribers', '1')
    ros.spin_until(lambda: len(imu) == count or player.process.poll() not in (None, 0), 30.0,
                   'the played messages')
    assert player.wait(30.0) == 0, player.output
    ros.spin_until(lambda: True, 0.2)

    assert len(imu) == count and not paths
    stamps = [m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in imu]
    assert stamps == [T0_NS + k * PERIOD_NS for k in range(count)]
    # half speed: 199 ms of bag time take about 398 ms (the first message starts the clock)
    sent_span_ns = imu[-1][0] - imu[0][0]
    assert 0.95 * 2 * (count - 1) * PERIOD_NS <= sent_span_ns
    # /clock carries bag time, never going backwards
    assert clock and clock == sorted(clock)
    assert T0_NS <= clock[0] and clock[-1] <= T0_NS + (count - 1) * PERIOD_NS

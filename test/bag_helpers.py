"""Build small bags from real messages for tests."""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message

from quad_bringup.bag.metadata import qos_profile_dict
from quad_bringup.bag.writer import BagWriter
from quad_bringup.traffic_node import circle_state, cloud_message, imu_message, path_message

T0_NS = 1_700_000_000_000_000_000
PERIOD_NS = 1_000_000


def small_messages(count: int):
    """(topic, type, message, time_ns) for ``count`` steps of three topics."""
    out = []
    for k in range(count):
        state = circle_state(k * 1e-3, 20.0, 5.0)
        t = T0_NS + k * PERIOD_NS
        out.append(('/imu', 'sensor_msgs/msg/Imu', imu_message(t, state), t))
        out.append(('/path', 'nav_msgs/msg/Path',
                    path_message(t, [state, circle_state(k * 1e-3 + 1, 20.0, 5.0)]), t))
        out.append(('/points', 'sensor_msgs/msg/PointCloud2',
                    cloud_message(t, state['p_W'], 8), t))
    return out


def write_small_bag(path: Path, count: int = 10, close: bool = True) -> Path:
    """A bag of ``count`` Imu, Path and PointCloud2 messages, 1 ms apart."""
    writer = BagWriter(path)
    latched = qos_profile_dict(durability='transient_local', depth=1)
    for topic, type_name, msg, t in small_messages(count):
        writer.add_topic(topic, type_name, [latched] if topic == '/path' else [qos_profile_dict()])
        writer.write(topic, serialize_message(msg), t, t - 1000)
    if close:
        writer.close()
    else:
        writer.flush()
    return path

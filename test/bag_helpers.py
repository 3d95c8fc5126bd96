"""Build small bags from real messages for tests."""
from __future__ import annotations

from pathlib import Path

from rclpy.serialization import serialize_message

from quad_bag.metadata import qos_profile_dict
from quad_bag.writer import BagWriter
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


#: Topics a mission's nodes publish transient-local (the recorder offers them so).
LATCHED_TOPICS = ('/plan', '/planner/stats', '/goal_pose', '/mission/state', '/world/markers')


def type_name_of(msg) -> str:
    """``pkg/msg/Name`` of a message object."""
    return f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'


def write_messages_bag(path: Path, messages) -> Path:
    """A bag of ``(topic, log_time_ns, message)``, written in log-time order (stable), types
    taken from the messages; the topics in LATCHED_TOPICS offered transient local."""
    writer = BagWriter(path)
    latched = qos_profile_dict(durability='transient_local', depth=1000)
    for topic, log_ns, msg in sorted(messages, key=lambda m: m[1]):
        writer.add_topic(topic, type_name_of(msg),
                         [latched] if topic in LATCHED_TOPICS else [qos_profile_dict()])
        writer.write(topic, serialize_message(msg), int(log_ns), int(log_ns))
    writer.close()
    return path


def planner_stats_msg(t_ns: int, **values):
    """diagnostic_msgs/DiagnosticArray as the planner node reports: one status ``planner``
    whose key-values are ``values`` (as text)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from quad_common.ros.conversions import time_msg

    msg = DiagnosticArray()
    msg.header.stamp = time_msg(t_ns)
    ok = values.get('status', 'ok') == 'ok'
    msg.status.append(DiagnosticStatus(
        level=DiagnosticStatus.OK if ok else DiagnosticStatus.ERROR, name='planner',
        message=f'{values.get("event", "plan")}', hardware_id='',
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
    return msg


def building_markers_msg(centers, half_sizes, ids):
    """visualization_msgs/MarkerArray as the sim node draws the city: one cube per box
    (centre [m; map ENU], full size = 2 x half size), id = building id."""
    from visualization_msgs.msg import Marker, MarkerArray

    msg = MarkerArray()
    for center, half, building in zip(centers, half_sizes, ids, strict=True):
        marker = Marker()
        marker.header.frame_id = 'map'
        marker.ns, marker.id = 'buildings', int(building)
        marker.type, marker.action = Marker.CUBE, Marker.ADD
        p = marker.pose.position
        p.x, p.y, p.z = (float(v) for v in center)
        marker.pose.orientation.w = 1.0
        marker.scale.x, marker.scale.y, marker.scale.z = (2.0 * float(v) for v in half)
        marker.color.a = 1.0
        msg.markers.append(marker)
    return msg


def keyframe_states(keyframes, t_s):
    """Ground truth along ``keyframes`` ``(t [s], east [m], up [m], tilt [deg])`` at times
    ``t_s`` (T,): (p_W (T, 3) [m; map ENU], v_W (T, 3) [m/s], q_WB (T, 4) x, y, z, w).
    Position and tilt are linear between keyframes and held after the last; the velocity is
    the slope of the segment a time starts (zero after the last keyframe); the tilt is a roll
    about the body's x axis."""
    import numpy as np

    k = np.asarray(keyframes, dtype=float).reshape(-1, 4)
    t_s = np.asarray(t_s, dtype=float)
    east, up, tilt = (np.interp(t_s, k[:, 0], k[:, j]) for j in (1, 2, 3))
    p_W = np.column_stack([east, np.zeros_like(t_s), up])
    slopes = np.diff(k[:, 1:3], axis=0) / np.diff(k[:, 0])[:, None]
    slopes = np.vstack([np.zeros((1, 2)), slopes, np.zeros((1, 2))])  # before, ..., after
    segment = np.searchsorted(k[:, 0], t_s, side='right')
    v_W = np.column_stack([slopes[segment, 0], np.zeros_like(t_s), slopes[segment, 1]])
    half = np.radians(tilt) / 2.0
    q_WB = np.column_stack([np.sin(half), np.zeros_like(t_s), np.zeros_like(t_s),
                            np.cos(half)])
    return p_W, v_W, q_WB


def keyframe_truth_messages(keyframes, rate_hz=100.0, duration_s=None):
    """(topic, log time [ns], message) of /clock and /ground_truth/odom every 1 / rate_hz
    from t = 0 to ``duration_s`` (default: the last keyframe) along ``keyframes`` (see
    keyframe_states); log time = T0_NS + simulated time."""
    import numpy as np
    from rosgraph_msgs.msg import Clock

    from quad_common.ros.conversions import odometry_msg, time_msg

    end = keyframes[-1][0] if duration_s is None else duration_s
    t_ns = np.round(np.arange(int(round(end * rate_hz)) + 1) * 1e9 / rate_hz).astype(np.int64)
    p_W, v_W, q_WB = keyframe_states(keyframes, t_ns / 1e9)
    out = []
    for k, t in enumerate(t_ns.tolist()):
        out.append(('/clock', T0_NS + t, Clock(clock=time_msg(t))))
        out.append(('/ground_truth/odom', T0_NS + t + 1,
                    odometry_msg(t, p_W[k], q_WB[k], v_W[k], np.zeros(3))))
    return out


def diagnostics_msg(t_ns: int, name: str, level: int = 0, message: str = 'ok', **values):
    """diagnostic_msgs/DiagnosticArray stamped ``t_ns`` with one status ``name`` at ``level``
    (0 OK, 1 WARN), ``message`` and ``values`` as text key-values (as /sim/diagnostics and
    /controller/diagnostics report)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    from quad_common.ros.conversions import time_msg

    msg = DiagnosticArray()
    msg.header.stamp = time_msg(t_ns)
    msg.status.append(DiagnosticStatus(
        level=bytes([level]), name=name, message=message, hardware_id=name,
        values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
    return msg

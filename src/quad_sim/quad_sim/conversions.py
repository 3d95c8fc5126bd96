"""Messages of the simulator and the scanner, built from the cores' numpy outputs (motor
commands, shared with the controller, are in ``quad_common.ros.conversions``)."""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistWithCovarianceStamped
from sensor_msgs.msg import MagneticField, NavSatFix, NavSatStatus
from visualization_msgs.msg import Marker, MarkerArray

from quad_common.ros.conversions import time_msg
from quad_common.world import World
from quad_sim.faults import FaultChange


def navsatfix_msg(t_ns: int, lat_deg: float, lon_deg: float, alt_m: float,
                  variance_enu: np.ndarray, frame_id: str = 'base_link') -> NavSatFix:
    """sensor_msgs/NavSatFix with a diagonal ENU covariance [m^2]."""
    msg = NavSatFix()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    msg.status.status, msg.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
    msg.latitude, msg.longitude, msg.altitude = float(lat_deg), float(lon_deg), float(alt_m)
    cov = [0.0] * 9
    for i, v in enumerate(np.asarray(variance_enu, dtype=float).reshape(3)):
        cov[4 * i] = float(v)
    msg.position_covariance = cov
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return msg


def gps_velocity_msg(t_ns: int, v_enu: np.ndarray, variance: np.ndarray,
                     frame_id: str = 'map') -> TwistWithCovarianceStamped:
    """geometry_msgs/TwistWithCovarianceStamped: GPS velocity [m/s; ENU axes]."""
    msg = TwistWithCovarianceStamped()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    lin = msg.twist.twist.linear
    lin.x, lin.y, lin.z = (float(v) for v in v_enu)
    cov = [0.0] * 36
    for i, v in enumerate(np.asarray(variance, dtype=float).reshape(3)):
        cov[7 * i] = float(v)
    for i in range(3, 6):
        cov[7 * i] = -1.0  # angular velocity not measured
    msg.twist.covariance = cov
    return msg


def magnetic_field_msg(t_ns: int, field_B: np.ndarray, variance: np.ndarray,
                       frame_id: str = 'base_link') -> MagneticField:
    """sensor_msgs/MagneticField [T; FLU], per-axis noise variances [T^2] on the diagonal."""
    msg = MagneticField()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    f = msg.magnetic_field
    f.x, f.y, f.z = (float(v) for v in field_B)
    cov = [0.0] * 9
    for i, v in enumerate(np.asarray(variance, dtype=float).reshape(3)):
        cov[4 * i] = float(v)
    msg.magnetic_field_covariance = cov
    return msg


def world_markers(world: World, frame_id: str = 'map', t_ns: int = 0,
                  color: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 0.8),
                  namespace: str = 'buildings') -> MarkerArray:
    """One CUBE marker per box (marker id = building id), for Foxglove and RViz."""
    out = MarkerArray()
    for centre, half, building in zip(world.centers, world.half_sizes, world.ids, strict=True):
        m = Marker()
        m.header.stamp, m.header.frame_id = time_msg(t_ns), frame_id
        m.ns, m.id, m.type, m.action = namespace, int(building), Marker.CUBE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in centre)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(2 * v) for v in half)
        m.color.r, m.color.g, m.color.b, m.color.a = color
        out.markers.append(m)
    return out


def fault_status_msgs(changes: list[FaultChange], source: str) -> list[DiagnosticArray]:
    """``faults`` messages (diagnostic_msgs/DiagnosticArray), one per instant of ``changes``:
    one status per fault that started (level WARN, message 'active') or ended (OK, 'ended');
    name = the fault as the user wrote it, hardware_id = ``source`` (the node that applies it),
    values kind, start_s, duration_s ('inf' to the end), target."""
    by_time: dict[int, DiagnosticArray] = {}
    for change in changes:
        fault = change.fault
        msg = by_time.get(change.t_ns)
        if msg is None:
            msg = by_time[change.t_ns] = DiagnosticArray()
            msg.header.stamp = time_msg(change.t_ns)
        duration = 'inf' if math.isinf(fault.duration_s) else f'{fault.duration_s:g}'
        msg.status.append(DiagnosticStatus(
            level=DiagnosticStatus.WARN if change.active else DiagnosticStatus.OK,
            name=fault.spec, hardware_id=source,
            message='active' if change.active else 'ended',
            values=[KeyValue(key='kind', value=fault.kind),
                    KeyValue(key='start_s', value=f'{fault.start_s:g}'),
                    KeyValue(key='duration_s', value=duration),
                    KeyValue(key='target', value=fault.target)]))
    return list(by_time.values())

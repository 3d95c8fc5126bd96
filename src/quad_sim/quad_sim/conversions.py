"""Messages of the simulator and the scanner, built from the cores' numpy outputs (motor
commands, shared with the controller, are in ``quad_common.ros.conversions``). The 100 Hz
barometer's sensor_msgs/FluidPressure and magnetometer's sensor_msgs/MagneticField are built as
serialized bytes (``quad_common.ros.cdr``, like the IMU's); ``fluid_pressure_msg`` and
``magnetic_field_msg`` give the same messages as objects.

As those of ``quad_common.ros.conversions``, every builder carries NaN and the infinities as
they are and raises ValueError naming the argument for anything a message cannot carry: an
array of the wrong size, something that is not a number, a number no double holds (10**400),
a stamp out of builtin_interfaces/Time's range, a frame id with a NUL character."""
from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistWithCovarianceStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, MagneticField, NavSatFix, NavSatStatus
from visualization_msgs.msg import Marker, MarkerArray

from quad_common.ros import cdr
from quad_common.ros.conversions import checked_float, checked_floats, checked_frame, time_msg
from quad_common.world import World
from quad_sim.faults import FaultChange


def navsatfix_msg(t_ns: int, lat_deg: float, lon_deg: float, alt_m: float,
                  variance_enu: np.ndarray, frame_id: str = 'base_link') -> NavSatFix:
    """sensor_msgs/NavSatFix with a diagonal ENU covariance [m^2]."""
    msg = NavSatFix()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    msg.status.status, msg.status.service = NavSatStatus.STATUS_FIX, NavSatStatus.SERVICE_GPS
    msg.latitude, msg.longitude, msg.altitude = (
        checked_float(lat_deg, 'lat_deg'), checked_float(lon_deg, 'lon_deg'),
        checked_float(alt_m, 'alt_m'))
    msg.position_covariance = _diagonal(variance_enu, 3, 'variance_enu')
    msg.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return msg


def gps_velocity_msg(t_ns: int, v_enu: np.ndarray, variance: np.ndarray,
                     frame_id: str = 'map') -> TwistWithCovarianceStamped:
    """geometry_msgs/TwistWithCovarianceStamped: GPS velocity [m/s; ENU axes]."""
    msg = TwistWithCovarianceStamped()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    lin = msg.twist.twist.linear
    lin.x, lin.y, lin.z = checked_floats(v_enu, 3, 'v_enu')
    cov = _diagonal(variance, 6, 'variance')
    for i in range(3, 6):
        cov[7 * i] = -1.0  # angular velocity not measured
    msg.twist.covariance = cov
    return msg


def magnetic_field_bytes(t_ns: int, field_B: np.ndarray, variance: np.ndarray,
                         frame_id: str = 'base_link') -> bytes:
    """sensor_msgs/MagneticField, serialized: the field [T; FLU], per-axis noise variances
    [T^2] on the diagonal."""
    return cdr.magnetic_field_cdr(t_ns, checked_floats(field_B, 3, 'field_B'),
                                  _diagonal(variance, 3, 'variance'), checked_frame(frame_id))


def magnetic_field_msg(t_ns: int, field_B: np.ndarray, variance: np.ndarray,
                       frame_id: str = 'base_link') -> MagneticField:
    """``magnetic_field_bytes`` as a sensor_msgs/MagneticField object."""
    return deserialize_message(magnetic_field_bytes(t_ns, field_B, variance, frame_id),
                               MagneticField)


def fluid_pressure_bytes(t_ns: int, pressure_pa: float, variance_pa2: float,
                         frame_id: str = 'base_link') -> bytes:
    """sensor_msgs/FluidPressure, serialized: the static pressure [Pa] and its variance
    [Pa^2] (0 says unknown), at the sensor's frame."""
    return cdr.fluid_pressure_cdr(t_ns, checked_float(pressure_pa, 'pressure_pa'),
                                  checked_float(variance_pa2, 'variance_pa2'),
                                  checked_frame(frame_id))


def fluid_pressure_msg(t_ns: int, pressure_pa: float, variance_pa2: float,
                       frame_id: str = 'base_link') -> FluidPressure:
    """``fluid_pressure_bytes`` as a sensor_msgs/FluidPressure object."""
    return deserialize_message(fluid_pressure_bytes(t_ns, pressure_pa, variance_pa2, frame_id),
                               FluidPressure)


def _diagonal(variances: np.ndarray, size: int, name: str) -> list[float]:
    """A ``size`` x ``size`` covariance, row-major, with three ``variances`` first on its
    diagonal and zeros elsewhere; ValueError naming ``name`` (see ``checked_floats``)."""
    cov = [0.0] * (size * size)
    for i, v in enumerate(checked_floats(variances, 3, name)):
        cov[(size + 1) * i] = v
    return cov


def world_markers(world: World, frame_id: str = 'map', t_ns: int = 0,
                  color: tuple[float, float, float, float] = (0.6, 0.6, 0.65, 0.8),
                  namespace: str = 'buildings') -> MarkerArray:
    """One CUBE marker per box (marker id = building id), for Foxglove and RViz; ValueError
    for a frame id or ``color`` (four numbers) no message carries, or a stamp out of range."""
    frame_id = checked_frame(frame_id)
    time_msg(t_ns)  # refused before any marker, even with no boxes
    r, g, b, a = checked_floats(color, 4, 'color')
    out = MarkerArray()
    for centre, half, building in zip(world.centers, world.half_sizes, world.ids, strict=True):
        m = Marker()
        m.header.stamp, m.header.frame_id = time_msg(t_ns), frame_id
        m.ns, m.id, m.type, m.action = namespace, int(building), Marker.CUBE, Marker.ADD
        m.pose.position.x, m.pose.position.y, m.pose.position.z = (float(v) for v in centre)
        m.pose.orientation.w = 1.0
        m.scale.x, m.scale.y, m.scale.z = (float(2 * v) for v in half)
        m.color.r, m.color.g, m.color.b, m.color.a = r, g, b, a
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

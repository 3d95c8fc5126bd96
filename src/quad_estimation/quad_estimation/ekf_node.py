"""EKF node: IMU, GPS, magnetometer and barometer in, the estimate as nav_msgs/Odometry out.

Inputs: ``imu/data`` (sensor_msgs/Imu: specific force and rates in ``base_link``), ``gps/fix``
(sensor_msgs/NavSatFix), ``gps/vel`` (geometry_msgs/TwistWithCovarianceStamped, ENU),
``magnetic_field`` (sensor_msgs/MagneticField), ``air_pressure`` (sensor_msgs/FluidPressure
[Pa], its variance [Pa^2], 0 unknown). They drive ``quad_estimation.ekf.Ekf`` with
their own stamps (every IMU sample is applied). Output at the navigation rate: after each IMU
sample whose stamp is a multiple of ``odom_period_s`` (8 ms, ``quad_common.rates``; 0: after
every sample), stamped with it, ``odom`` (nav_msgs/Odometry, ``map`` -> ``base_link``, twist in
``base_link``, the filter's covariance; orientation covariance about map's fixed axes). Until
the filter is initialized the odometry says "no estimate"
(``quad_common.ros.conversions.no_estimate_msg``: first covariance -1), so its consumers (a
lockstep controller answering with idle rotors) hear of every navigation period in one
ordered stream; a sample the filter rejects is answered with the latest estimate, and an IMU
sample repeated with the same stamp (a lockstep simulator's heartbeat for a late joiner) is
answered with the last odometry again, without being applied again.
Every ``DIAGNOSTICS_PERIOD_S`` (0.1 s) of the filter's time, GPS or not, stamped with the
multiple (published when the IMU sample after it comes, so a fix of that time has been
applied): ``ekf/diagnostics``
(diagnostic_msgs/DiagnosticArray, status ``ekf``: innovations' NIS, gating decisions and
reasons per sensor, resets, ``gps_age_s`` (the filter time since the last accepted GPS
fix; the mission's GPS failsafe reads it), the ``degraded`` flag after 5 s without GPS, the
barometer's last innovation, offset and its sigma, whether its last reading came below the
ground-effect height and how many negative innovations went through the dead zone; level WARN
while degraded or not initialized).

Ordering (``imu_ordered``, the default): messages are buffered and applied in stamp order
when the IMU sample of their time or a later one arrives (IMU before the other sensors of
the same stamp), so the result does not depend on which topic's message arrived first: a
lockstep run is repeatable, and it needs no ``/clock`` (the simulator publishes a time's
sensors before it can step to the next IMU sample, which waits for this node's odometry). A
message older than the latest IMU sample applied is applied at once. Without ``imu_ordered``
messages are applied as they arrive. The map origin comes from ``world_file``'s
first line (the sim's world). Bad input (NaN, covariance -1 for unknown, stamps going backwards, a
fix with status NO_FIX) is rejected or handled by the core and logged, throttled; it never
produces a NaN estimate.
"""
from __future__ import annotations

import heapq
import itertools
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import FluidPressure, Imu, MagneticField, NavSatFix, NavSatStatus

from quad_common.geodesy import LocalFrame
from quad_common.rates import NAV_PERIOD_S, on_period, period_ns
from quad_common.ros.cdr import decode_fluid_pressure, decode_imu, decode_magnetic_field
from quad_common.ros.conversions import no_estimate_bytes, odometry_bytes, time_msg, time_ns
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import SENSOR_QOS
from quad_common.vehicle import VehicleParams
from quad_common.world_io import load_world
from quad_estimation.config import EkfConfig

WARN_PERIOD_S = 1.0
NS_PER_S = 1_000_000_000
#: Order of sensors with the same stamp: the IMU first (it moves the filter to that time).
_ORDER = {'imu': 0, 'gps': 1, 'gps_vel': 2, 'mag': 3, 'baro': 4}
#: Filter time between two ekf/diagnostics [s] (10 Hz: the GPS rate).
DIAGNOSTICS_PERIOD_S = 0.1
#: The sensors whose counters ekf/diagnostics carries.
DIAGNOSED = ('gps_position', 'gps_velocity', 'magnetometer', 'barometer', 'drag', 'imu')


def _covariance(values: Any) -> Any:
    """A message's 3x3 covariance, or None when it says unknown (-1 first, or all zero)."""
    cov = np.asarray(values, dtype=float).reshape(3, 3)
    if cov[0, 0] == -1.0 or not cov.any():
        return None
    return cov


class EkfNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'ekf')
        super().__init__(**kwargs)
        from quad_estimation.ekf import Ekf

        world_file = self.declare_parameter('world_file', '', ParameterDescriptor(
            description='the map whose origin (lat0, lon0) is the map frame\'s (default '
                        'default_city)')).value
        self.sync = self.declare_parameter('imu_ordered', True, ParameterDescriptor(
            description='apply messages in stamp order as the IMU samples reach their '
                        'stamps')).value
        self.odom_period_ns = period_ns(float(self.declare_parameter(
            'odom_period_s', NAV_PERIOD_S, ParameterDescriptor(
                description='simulated time between odometry messages [s]: after the IMU '
                            'samples stamped on multiples of it (0: after every '
                            'sample)')).value), 'ekf: odom_period_s')
        world = load_world(world_file or None)
        self.ekf = Ekf(declare_dataclass(self, 'ekf', EkfConfig),
                       LocalFrame(world.lat0_deg, world.lon0_deg),
                       declare_dataclass(self, 'vehicle', VehicleParams))
        self.queue: list[tuple[int, int, int, str, Any]] = []
        self.released_ns = -1  # every message stamped up to this was applied
        self.received = 0  # messages taken (tests replaying a bag wait on it)
        self.count = itertools.count()
        self.pub_odom = StreamPublisher(self, Odometry, 'odom', SENSOR_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'ekf/diagnostics', SENSOR_QOS)
        # the control loop's streams: CDR bytes (quad_common.ros.cdr), in a composed process
        # straight from and to its nodes (quad_common.ros.intra)
        # (the slower sensors too: in a composed process every sensor in publish order)
        stream_subscription(self, Imu, 'imu/data', self._on_imu, SENSOR_QOS)
        stream_subscription(self, FluidPressure, 'air_pressure', self._on_baro, SENSOR_QOS)
        stream_subscription(self, MagneticField, 'magnetic_field', self._on_mag, SENSOR_QOS)
        for topic, cls, kind in (('gps/fix', NavSatFix, 'gps'),
                                 ('gps/vel', TwistWithCovarianceStamped, 'gps_vel')):
            stream_subscription(self, cls, topic,
                                lambda data, k=kind, c=cls: self._on_serialized(k, c, data),
                                SENSOR_QOS)
        self.published = 0
        self.last_imu_ns = -1  # the stamp of the latest IMU sample taken
        self.last_odom: bytes | None = None  # the odometry answering it (repeated as is)
        self.last_gps: Any = None
        self.diag_period_ns = round(DIAGNOSTICS_PERIOD_S * NS_PER_S)
        self.last_diag_slot = -1  # the multiple of the period last reported
        self.get_logger().info(f'{self.ekf.dim} error states, map origin '
                               f'{world.lat0_deg:.6f}, {world.lon0_deg:.6f}, '
                               f'{"IMU-ordered" if self.sync else "as received"}')

    # -- inputs ---------------------------------------------------------------------------------
    def _warn(self, text: str) -> None:
        self.get_logger().warn(text, throttle_duration_sec=WARN_PERIOD_S)

    def _on_imu(self, data: bytes) -> None:
        self._on_bytes('imu', decode_imu, 'IMU sample', data)

    def _on_mag(self, data: bytes) -> None:
        self._on_bytes('mag', decode_magnetic_field, 'magnetometer reading', data)

    def _on_baro(self, data: bytes) -> None:
        if self.ekf.idx_baro < 0:  # baro_enabled false: taken (the sim waits for us), unused
            self.received += 1
            return
        self._on_bytes('baro', decode_fluid_pressure, 'barometer reading', data)

    def _on_bytes(self, kind: str, decode: Any, what: str, data: bytes) -> None:
        """A stream taken raw: decoded without a message object (``quad_common.ros.cdr``),
        or counted and ignored with a warning naming ``what`` when it cannot be."""
        try:
            msg = decode(data)
        except ValueError as exc:
            self.received += 1
            self._warn(f'{what} unreadable, ignored: {exc}')
            return
        self._on_message(kind, msg, msg.stamp_ns)

    def _on_serialized(self, kind: str, cls: Any, data: bytes) -> None:
        try:
            msg = deserialize_message(data, cls)
            if msg.header.stamp.nanosec >= NS_PER_S:  # no time: it could not be answered
                raise ValueError(f'a stamp of {msg.header.stamp.nanosec} nanoseconds')
        except (RuntimeError, ValueError) as exc:  # rclpy: RMWError for malformed CDR
            self.received += 1
            self._warn(f'{kind} message unreadable, ignored: {exc}')
            return
        self._on_message(kind, msg)

    def _on_message(self, kind: str, msg: Any, t_ns: int | None = None) -> None:
        self.received += 1
        if t_ns is None:
            t_ns = time_ns(msg.header.stamp)
        heapq.heappush(self.queue, (t_ns, _ORDER[kind], next(self.count), kind, msg))
        if not self.sync:
            self._release(t_ns)
        elif kind == 'imu':  # the filter moves on to t_ns: everything up to it, in order
            self._release(max(t_ns, self.released_ns))
        elif t_ns < self.released_ns:  # older than the filter's time: no reason to wait
            self._release(self.released_ns)

    def _release(self, now: int) -> None:
        self.released_ns = max(self.released_ns, now)
        while self.queue and self.queue[0][0] <= now:
            t_ns, _, _, kind, message = heapq.heappop(self.queue)
            self._apply(kind, t_ns, message)

    def _apply(self, kind: str, t_ns: int, msg: Any) -> None:
        ekf = self.ekf
        if kind == 'imu':
            if t_ns == self.last_imu_ns:  # repeated (a simulator's heartbeat): answer only,
                # with the last odometry (what came since, a magnetometer reading of the same
                # time, belongs to the next sample's), so the heartbeat changes nothing
                if self.last_odom is not None:
                    self.published += 1
                    self.pub_odom.publish(self.last_odom)
                else:
                    self._publish_odom(t_ns)
                return
            self.last_imu_ns = t_ns
            self._diagnose(t_ns)  # what came up to this sample: a fix of the period's start
            reason = ekf.predict_imu(t_ns, msg.linear_acceleration, msg.angular_velocity)
            if reason:
                self._warn(f'IMU sample at {t_ns / 1e9:.3f} s: {reason}')
            if on_period(t_ns, self.odom_period_ns):
                self._publish_odom(t_ns)
        elif kind == 'gps':
            status = NavSatStatus.STATUS_NO_FIX if msg.status.status < 0 else 0
            cov = (None if msg.position_covariance_type == NavSatFix.COVARIANCE_TYPE_UNKNOWN
                   else _covariance(msg.position_covariance))
            result = ekf.update_gps(t_ns, msg.latitude, msg.longitude, msg.altitude,
                                    position_covariance=cov, status=status)
            if not result.position.accepted:
                self._warn(f'GPS fix at {t_ns / 1e9:.3f} s: {result.reason}')
            self.last_gps = result
        elif kind == 'gps_vel':
            v = msg.twist.twist.linear
            cov = np.asarray(msg.twist.covariance, dtype=float).reshape(6, 6)[:3, :3]
            result = ekf.update_gps_velocity(t_ns, [v.x, v.y, v.z],
                                             None if cov[0, 0] == -1 or not cov.any() else cov)
            if not result.accepted and ekf.initialized:
                self._warn(f'GPS velocity at {t_ns / 1e9:.3f} s: {result.reason}')
        elif kind == 'baro':
            result = ekf.update_baro(t_ns, msg.fluid_pressure, msg.variance or None)
            if not result.accepted and not result.by_design and ekf.initialized:
                self._warn(f'barometer at {t_ns / 1e9:.3f} s: {result.reason}')
        else:
            result = ekf.update_mag(t_ns, msg.magnetic_field,
                                    _covariance(msg.magnetic_field_covariance))
            if not result.accepted and ekf.initialized:
                self._warn(f'magnetometer at {t_ns / 1e9:.3f} s: {result.reason}')

    # -- outputs --------------------------------------------------------------------------------
    def _publish_odom(self, t_ns: int) -> None:
        """The odometry answering the IMU sample of ``t_ns``: the estimate (of that time when
        the sample was applied, else the latest), or "no estimate" before initialization."""
        self.published += 1  # odometry messages of either kind
        if not self.ekf.initialized:
            self.last_odom = no_estimate_bytes(t_ns)
        else:
            state = self.ekf.state
            pose_cov, twist_cov = self.ekf.odometry_covariances()
            self.last_odom = odometry_bytes(t_ns, state.p_W, state.q_WB, state.v_W,
                                            state.omega_B, pose_cov, twist_cov)
        self.pub_odom.publish(self.last_odom)

    def _diagnose(self, t_ns: int) -> None:
        """Before the IMU sample of ``t_ns`` [ns]: ekf/diagnostics once per multiple of the
        period, at the first sample past it, stamped with the filter's time (the sample
        before: the multiple itself at a steady rate)."""
        slot = (t_ns - 1) // self.diag_period_ns
        if slot > self.last_diag_slot:
            self.last_diag_slot = slot
            self._publish_diagnostics(self.ekf.t_ns if self.ekf.t_ns is not None else t_ns)

    def _publish_diagnostics(self, t_ns: int) -> None:
        ekf = self.ekf
        diag = ekf.diagnostics
        values = {'initialized': diag['initialized'], 'degraded': diag['degraded'],
                  'gps_drift_alarm': diag['gps_drift_alarm'],
                  'accel_clipped': diag['accel_clipped'], 'gps_age_s': diag['gps_age_s']}
        for sensor in DIAGNOSED:
            stats = diag[sensor]
            for key in ('accepted', 'rejected', 'last_nis', 'resets'):
                values[f'{sensor}.{key}'] = stats[key]
            values[f'{sensor}.last_reason'] = stats['last_reason']
        for key in ('last_innovation_m', 'bias_m', 'bias_sigma_m', 'ground_effect',
                    'dead_zoned'):
            if key in diag['barometer']:
                values[f'barometer.{key}'] = diag['barometer'][key]
        if self.last_gps is not None:
            values['gps.accepted'] = self.last_gps.position.accepted
            values['gps.nis'] = self.last_gps.position.nis
            values['gps.reason'] = self.last_gps.reason
        level = DiagnosticStatus.WARN if diag['degraded'] or not diag['initialized'] \
            else DiagnosticStatus.OK
        message = ('not initialized' if not diag['initialized'] else
                   'degraded: no GPS' if diag['degraded'] else 'ok')
        array = DiagnosticArray()
        array.header.stamp = time_msg(t_ns)
        array.status.append(DiagnosticStatus(
            level=level, name='ekf', message=message, hardware_id='',
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
        self.pub_diag.publish(array)


NODE_CLASS = EkfNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_ekf``."""
    return run_node(EkfNode, __doc__.splitlines()[0], argv, prog='quad_ekf')


if __name__ == '__main__':
    raise SystemExit(main())

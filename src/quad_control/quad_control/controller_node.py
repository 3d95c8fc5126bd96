"""Controller node: the cascade, from the gyro, the state estimate and the setpoint to four rotor
thrusts.

For every ``imu/data`` sample (sensor_msgs/Imu, 250 Hz) it runs
``quad_control.cascade.Cascade`` once and publishes ``motor_commands`` (sensor_msgs/JointState,
effort = thrust [N] per rotor) stamped with the sample's time, so a lockstep simulator advances
as soon as the command for its current time arrives. As in PX4, the body-rate loop acts on the
gyro and the outer loops on the estimate: ``quad_control.propagation`` gives the cascade the
state at the sample from the newest ``odom`` (nav_msgs/Odometry in ``map``, twist in
``base_link``, every ``odom_period_s``, 8 ms) stamped before it, its attitude turned on by the
gyro since. The estimator therefore works beside the controller, not before it: only the
simulator and the controller are on the 250 Hz loop.

Lockstep pairing: with ``sync_setpoint`` (the default, for lockstep graphs) the command for
time t waits for the odometry stamped on the last multiple of ``odom_period_s`` before t and
for a setpoint that covers t (stamped t, or holding from before t to after it; a setpoint
stamped later also releases it), so the result does not depend on which message arrives first.
Without it (real time) the newest odometry and setpoint are used as they are.

Setpoints (``setpoint``, trajectory_msgs/MultiDOFJointTrajectory, see
``quad_control.conversions``, taken as CDR bytes): a setpoint that holds (the mission sends one
every 16 ms) is followed moving on with its velocity and acceleration until its hold ends. An
idle setpoint (no points) or none yet, no odometry yet, or odometry saying "no estimate" (an
estimator still initializing, ``quad_common.ros.conversions.has_estimate``): every rotor at its
idle thrust and the integrators reset. Bad input is logged (throttled) and held: a setpoint with
NaN keeps the last valid setpoint; odometry with NaN or in another frame than ``map`` is not
used (the one before goes on, getting older); a non-finite gyro sample or a failing cascade
repeats the last command for that time. Time jumps of more than ``MAX_TIME_JUMP_S`` (a restarted
clock, a bogus stamp) restart the timing instead of freezing it.

Overload: the controller knows the age of the estimate each command acts on (command time
minus odometry stamp; in lockstep at most ``odom_period_s`` plus one control period). An age
above ``max_estimate_age_s`` means the graph has fallen behind (the estimator or its transport
cannot keep up): the command is still computed, counted as stale, and ``controller/diagnostics``
(diagnostic_msgs/DiagnosticArray, status ``controller``: ``estimate_age_ms``,
``worst_estimate_age_ms``, ``stale_commands``, ``max_estimate_age_ms``; WARN while stale) says
so at once, and otherwise every ``DIAGNOSTICS_PERIOD_S`` of command time. The mission answers
a WARN with its overload failsafe (hold, then land).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.rates import NAV_PERIOD_S, period_ns
from quad_common.ros.cdr import decode_imu, decode_stamp
from quad_common.ros.conversions import (
    decode_odometry,
    has_estimate,
    motor_command_bytes,
    time_msg,
)
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import SENSOR_QOS
from quad_common.rotations import rotate
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_control.conversions import decode_setpoint
from quad_control.propagation import Estimate, EstimatePropagator, State

WARN_PERIOD_S = 1.0
NS_PER_S = 1_000_000_000
#: Time step assumed for the very first command [s] (the simulator's control period).
FIRST_DT_S = 0.004
#: A time jump longer than this [s] (a restarted clock, a bogus stamp) restarts the timing:
#: a sample that far from the last command's time resets the cascade and is its first step,
#: and a setpoint in use stamped that far ahead of the latest sample gives way to the next
#: setpoint, whatever its stamp. In flight the stamps step 2 ms.
MAX_TIME_JUMP_S = 1.0
#: Command time between two ``controller/diagnostics`` when nothing changes [s].
DIAGNOSTICS_PERIOD_S = 0.1


class ControllerNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'controller')
        super().__init__(**kwargs)
        self.sync = self.declare_parameter('sync_setpoint', True, ParameterDescriptor(
            description='wait for the odometry and the setpoint that pair with each IMU '
                        'sample (lockstep)')).value
        odom_period = period_ns(float(self.declare_parameter(
            'odom_period_s', NAV_PERIOD_S, ParameterDescriptor(
                description='simulated time between odometry messages [s] (the '
                            'estimator\'s odom_period_s)')).value), 'controller: odom_period_s')
        self.max_age_s = float(self.declare_parameter('max_estimate_age_s', 0.03,
                                                      ParameterDescriptor(
            description='an estimate older than this when a command uses it means the graph '
                        'fell behind [s]')).value)
        if not (odom_period > 0 and self.max_age_s > 0):
            raise ValueError('controller: odom_period_s and max_estimate_age_s must be > 0')
        self.vehicle = declare_dataclass(self, 'vehicle', VehicleParams)
        self.cascade = Cascade(self.vehicle, declare_dataclass(self, 'cascade', CascadeConfig))
        self.states = EstimatePropagator(odom_period)
        self.idle = np.full(4, self.vehicle.thrust_min_n)
        self.setpoint: Setpoint | None = None
        self.setpoint_ns = -1  # the stamp of the latest setpoint
        self.covered_ns = -1  # ... and the last time it covers
        self.pending: int | None = None  # the IMU time waiting for its odometry or setpoint
        self.last_ns: int | None = None
        self.imu_ns: int | None = None  # the stamp of the latest IMU sample
        self.last_command = self.idle
        self.age_ms = math.nan  # of the estimate the last command used
        self.worst_age_ms = 0.0
        self.stale_commands = 0
        self.stale = False
        self._diag_ns: int | None = None
        # the control loop's streams: CDR bytes (quad_common.ros.cdr), in a composed process
        # straight from and to its nodes (quad_common.ros.intra)
        self.pub = StreamPublisher(self, JointState, 'motor_commands', SENSOR_QOS)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'controller/diagnostics',
                                              SENSOR_QOS)
        stream_subscription(self, Imu, 'imu/data', self._on_imu, SENSOR_QOS)
        stream_subscription(self, Odometry, 'odom', self._on_odom, SENSOR_QOS)
        stream_subscription(self, MultiDOFJointTrajectory, 'setpoint', self._on_setpoint,
                            SENSOR_QOS)
        self.commands = 0
        self.get_logger().info(f'cascade at every IMU sample on the odometry of every '
                               f'{odom_period / 1e6:g} ms, '
                               f'{"synchronized with" if self.sync else "latest"} setpoint')

    def _warn(self, text: str) -> None:
        self.get_logger().warn(text, throttle_duration_sec=WARN_PERIOD_S)

    # -- inputs ---------------------------------------------------------------------------------
    def _on_setpoint(self, data: bytes) -> None:
        try:
            stamp = decode_stamp(data)
        except ValueError as exc:
            self._warn(f'setpoint unreadable, ignored: {exc}')
            return
        try:
            _, setpoint, hold = decode_setpoint(data)
        except ValueError as exc:  # the last one goes on (and covers this time)
            self._warn(f'setpoint rejected, holding the last one: {exc}')
            self.covered_ns = max(self.covered_ns, stamp)
        else:
            if self.imu_ns is not None and \
                    self.setpoint_ns > self.imu_ns + MAX_TIME_JUMP_S * NS_PER_S:
                self.covered_ns = -1  # the one in use: from before a clock restart, or bogus
            elif stamp < self.setpoint_ns:
                return  # older than the one in use
            self.setpoint, self.setpoint_ns = setpoint, stamp
            self.covered_ns = max(self.covered_ns, stamp + hold - 1 if hold > 0 else stamp)
        self._try_pending()

    def _on_odom(self, data: bytes) -> None:
        try:
            msg = decode_odometry(data)
        except ValueError as exc:
            self._warn(f'odometry unreadable, ignored: {exc}')
            return
        self.states.add_estimate(self._estimate(msg), msg.stamp_ns)
        self._try_pending()

    def _estimate(self, msg: Any) -> Estimate | None:
        """The Estimate of a decoded odometry; None (with a warning) when unusable."""
        t_ns = msg.stamp_ns
        if not has_estimate(msg):
            return Estimate(t_ns, valid=False)
        if msg.frame_id not in ('', 'map'):
            self._warn(f'odometry at {t_ns / NS_PER_S:.3f} s in frame {msg.frame_id!r}, '
                       'expected map: not used')
            return None
        values = (*msg.position, *msg.orientation, *msg.linear, *msg.angular)
        if not all(math.isfinite(v) for v in values):
            self._warn(f'odometry at {t_ns / NS_PER_S:.3f} s has non-finite values: not used')
            return None
        try:
            v_W = rotate(msg.orientation, msg.linear)
        except ValueError as exc:
            self._warn(f'odometry at {t_ns / NS_PER_S:.3f} s: {exc}: not used')
            return None
        return Estimate(t_ns, tuple(msg.position), v_W, tuple(msg.orientation),
                        tuple(msg.angular))

    def _on_imu(self, data: bytes) -> None:
        try:
            imu = decode_imu(data)
        except ValueError as exc:
            self._warn(f'IMU sample unreadable, ignored: {exc}')
            return
        t_ns = imu.stamp_ns
        if self.last_ns is not None and abs(t_ns - self.last_ns) > MAX_TIME_JUMP_S * NS_PER_S:
            self._warn(f'IMU time jumped {(t_ns - self.last_ns) / NS_PER_S:.3f} s: the cascade '
                       'starts over')
            self.cascade.reset()
            self.states.restart(t_ns, round(MAX_TIME_JUMP_S * NS_PER_S))
            self.last_ns = self._diag_ns = None
            self.pending = None
        self.imu_ns = t_ns
        if self.last_ns is not None and t_ns <= self.last_ns:  # a repeat (a heartbeat)
            self._publish(t_ns, self.last_command)
            return
        if not all(math.isfinite(w) for w in imu.angular_velocity):
            self._warn(f'IMU sample at {t_ns / NS_PER_S:.3f} s has a non-finite rate: '
                       'holding the last command')
            self._publish(t_ns, self.last_command)
            return
        self.states.add_gyro(t_ns, imu.angular_velocity)
        self.pending = t_ns
        self._try_pending()

    # -- the command ----------------------------------------------------------------------------
    def _try_pending(self) -> None:
        t_ns = self.pending
        if t_ns is None or (self.sync and not self.states.ready(t_ns)):
            return
        state = self.states.state_at(t_ns)
        if state is not None and self.sync and self.covered_ns < t_ns:
            return  # released by a setpoint covering this time
        self.pending = None
        self._command(t_ns, state)

    def _command(self, t_ns: int, state: State | None) -> None:
        dt = (t_ns - self.last_ns) / NS_PER_S if self.last_ns is not None else FIRST_DT_S
        if state is None or self.setpoint is None:
            thrusts = self.idle
            self.cascade.reset()
        else:
            self._watch_age(t_ns, state)
            setpoint = self.setpoint.at((t_ns - self.setpoint_ns) / NS_PER_S)
            try:
                thrusts = self.cascade.update(dt, setpoint, state.p_W, state.v_W,
                                              state.q_WB, state.omega_B)  # tuples: floats
            except ValueError as exc:
                self._warn(f'cascade failed, holding the last command: {exc}')
                thrusts = self.last_command
        self.last_ns = t_ns
        self.last_command = thrusts
        self._publish(t_ns, thrusts)

    def _publish(self, t_ns: int, thrusts: np.ndarray) -> None:
        self.pub.publish(motor_command_bytes(t_ns, thrusts))
        self.commands += 1

    # -- overload -------------------------------------------------------------------------------
    def _watch_age(self, t_ns: int, state: State) -> None:
        """Count a command on a stale estimate; report on a change or when the period is due."""
        self.age_ms = state.age_s * 1e3
        self.worst_age_ms = max(self.worst_age_ms, self.age_ms)
        stale = state.age_s > self.max_age_s
        self.stale_commands += stale
        changed, self.stale = stale != self.stale, stale
        if changed or self._diag_ns is None or \
                t_ns - self._diag_ns >= DIAGNOSTICS_PERIOD_S * NS_PER_S:
            self._diag_ns = t_ns
            self._publish_diagnostics(t_ns)

    def _publish_diagnostics(self, t_ns: int) -> None:
        values = {'estimate_age_ms': f'{self.age_ms:.3f}',
                  'worst_estimate_age_ms': f'{self.worst_age_ms:.3f}',
                  'stale_commands': str(self.stale_commands),
                  'max_estimate_age_ms': f'{self.max_age_s * 1e3:g}'}
        array = DiagnosticArray()
        array.header.stamp = time_msg(t_ns)
        array.status.append(DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.stale else DiagnosticStatus.OK,
            name='controller', hardware_id=self.get_name(),
            message=f'estimate stale: {self.age_ms:.0f} ms old' if self.stale else 'ok',
            values=[KeyValue(key=k, value=v) for k, v in values.items()]))
        self.pub_diag.publish(array)


NODE_CLASS = ControllerNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_controller``."""
    return run_node(ControllerNode, __doc__.splitlines()[0], argv, prog='quad_controller')


if __name__ == '__main__':
    raise SystemExit(main())

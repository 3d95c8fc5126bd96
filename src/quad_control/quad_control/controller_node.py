"""Controller node: the cascade, from the state estimate and the setpoint to four rotor thrusts.

For every ``odom`` message (nav_msgs/Odometry in ``map``, twist in ``base_link``) it runs
``quad_control.cascade.Cascade`` once and publishes ``motor_commands`` (sensor_msgs/JointState,
effort = thrust [N] per rotor) stamped with the odometry's time, so a lockstep simulator
advances as soon as the command for its current time arrives: 500 Hz in simulated time when
the simulator's ground truth (or the EKF at the IMU rate) drives it.

Setpoints (``setpoint``, trajectory_msgs/MultiDOFJointTrajectory, see
``quad_control.conversions``): a setpoint that holds (the mission sends one every 20 ms) is
followed moving on with its velocity and acceleration until its hold ends. With
``sync_setpoint`` (the default, for the mission node in lockstep) the command for time t
waits for a setpoint that covers t (stamped t, or holding from before t to after it), so the
result does not depend on which message arrives first; a setpoint stamped later also
releases it. Without it the latest setpoint is used. An idle setpoint (no points) or none
yet: every rotor at its idle thrust and the integrators reset. Odometry saying "no estimate"
(an estimator still initializing, ``quad_common.ros.conversions.has_estimate``) is
answered at once with idle thrusts for its time, so a lockstep simulator steps on in one
ordered stream. Bad input is logged (throttled) and held: a setpoint with NaN keeps the last
valid setpoint, odometry with NaN or in another frame than ``map``, or a failing cascade,
repeats the last command for that time. Time jumps of more than ``MAX_TIME_JUMP_S`` (a
restarted clock, a bogus stamp) restart the timing instead of freezing it: odometry that far
from the last command resets the cascade, and a setpoint in use stamped that far ahead of
the odometry gives way to the next one.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.ros.conversions import (
    all_finite,
    decode_odometry,
    has_estimate,
    motor_command_bytes,
    odometry_arrays,
    time_ns,
)
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import SENSOR_QOS
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_control.conversions import setpoint_from_msg, setpoint_hold_ns

WARN_PERIOD_S = 1.0
NS_PER_S = 1_000_000_000
#: Time step assumed for the very first command [s] (the simulator's control period).
FIRST_DT_S = 0.002
#: A time jump longer than this [s] (a restarted clock, a bogus stamp) restarts the timing:
#: odometry that far from the last command's time resets the cascade and is its first step,
#: and a setpoint in use stamped that far ahead of the latest odometry gives way to the next
#: setpoint, whatever its stamp. In flight the stamps step 2 ms.
MAX_TIME_JUMP_S = 1.0


class ControllerNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'controller')
        super().__init__(**kwargs)
        self.sync = self.declare_parameter('sync_setpoint', True, ParameterDescriptor(
            description='wait for the setpoint stamped with the odometry\'s time')).value
        self.vehicle = declare_dataclass(self, 'vehicle', VehicleParams)
        self.cascade = Cascade(self.vehicle, declare_dataclass(self, 'cascade', CascadeConfig))
        self.idle = np.full(4, self.vehicle.thrust_min_n)
        self.setpoint: Setpoint | None = None
        self.setpoint_ns = -1  # the stamp of the latest setpoint
        self.covered_ns = -1  # ... and the last time it covers
        self.pending: tuple[int, dict[str, np.ndarray]] | None = None
        self.last_ns: int | None = None
        self.odom_ns: int | None = None  # the stamp of the latest odometry
        self.last_command = self.idle
        # the control loop's streams: CDR bytes (quad_common.ros.cdr), in a composed process
        # straight from and to its nodes (quad_common.ros.intra)
        self.pub = StreamPublisher(self, JointState, 'motor_commands', SENSOR_QOS)
        stream_subscription(self, Odometry, 'odom', self._on_odom, SENSOR_QOS)
        self.create_subscription(MultiDOFJointTrajectory, 'setpoint', self._on_setpoint,
                                 SENSOR_QOS)
        self.commands = 0
        self.get_logger().info(f'cascade at every odometry message, '
                               f'{"synchronized with" if self.sync else "latest"} setpoint')

    def _warn(self, text: str) -> None:
        self.get_logger().warn(text, throttle_duration_sec=WARN_PERIOD_S)

    def _on_setpoint(self, msg: MultiDOFJointTrajectory) -> None:
        stamp = time_ns(msg.header.stamp)
        try:
            _, setpoint = setpoint_from_msg(msg)
            hold = setpoint_hold_ns(msg)
        except ValueError as exc:  # the last one goes on (and covers this time)
            self._warn(f'setpoint rejected, holding the last one: {exc}')
            self.covered_ns = max(self.covered_ns, stamp)
        else:
            if self.odom_ns is not None and \
                    self.setpoint_ns > self.odom_ns + MAX_TIME_JUMP_S * NS_PER_S:
                self.covered_ns = -1  # the one in use: from before a clock restart, or bogus
            elif stamp < self.setpoint_ns:
                return  # older than the one in use
            self.setpoint, self.setpoint_ns = setpoint, stamp
            self.covered_ns = max(self.covered_ns, stamp + hold - 1 if hold > 0 else stamp)
        if self.pending and self.covered_ns >= self.pending[0]:
            self._command(*self.pending)

    def _on_odom(self, data: bytes) -> None:
        try:
            msg = decode_odometry(data)
        except ValueError as exc:
            self._warn(f'odometry unreadable, ignored: {exc}')
            return
        t_ns = msg.stamp_ns
        self.odom_ns = t_ns
        if not has_estimate(msg):  # no estimate yet: rotors idle for this time
            self.cascade.reset()
            self._publish(t_ns, self.idle)
            return
        if msg.frame_id not in ('', 'map'):
            self._warn(f'odometry at {t_ns / NS_PER_S:.3f} s in frame {msg.frame_id!r}, '
                       'expected map: holding the last command')
            self._publish(t_ns, self.last_command)
            return
        state = odometry_arrays(msg)
        if not all_finite(state['p_W'], state['q_WB'], state['v_W'], state['omega_B']):
            self._warn(f'odometry at {t_ns / NS_PER_S:.3f} s has non-finite values: holding '
                       'the last command')
            self._publish(t_ns, self.last_command)
            return
        if self.sync and self.covered_ns < t_ns:
            self.pending = (t_ns, state)  # released by a setpoint covering this time
            return
        self._command(t_ns, state)

    def _command(self, t_ns: int, state: dict[str, np.ndarray]) -> None:
        self.pending = None
        if self.last_ns is not None and abs(t_ns - self.last_ns) > MAX_TIME_JUMP_S * NS_PER_S:
            self._warn(f'odometry time jumped {(t_ns - self.last_ns) / NS_PER_S:.3f} s: the '
                       'cascade starts over')
            self.cascade.reset()
            self.last_ns = None
        dt = (t_ns - self.last_ns) / NS_PER_S if self.last_ns is not None else FIRST_DT_S
        if self.setpoint is None:
            thrusts = self.idle
            self.cascade.reset()
        elif dt <= 0:  # the same time again (a heartbeat) or an older one: the same answer
            thrusts = self.last_command
        else:
            setpoint = self.setpoint.at((t_ns - self.setpoint_ns) / NS_PER_S)
            try:
                thrusts = self.cascade.update(dt, setpoint, state['p_W'], state['v_W'],
                                              state['q_WB'], state['omega_B'])
            except ValueError as exc:
                self._warn(f'cascade failed, holding the last command: {exc}')
                thrusts = self.last_command
        if self.last_ns is None or t_ns > self.last_ns:
            self.last_ns = t_ns
        self.last_command = thrusts
        self._publish(t_ns, thrusts)

    def _publish(self, t_ns: int, thrusts: np.ndarray) -> None:
        self.pub.publish(motor_command_bytes(t_ns, thrusts))
        self.commands += 1


NODE_CLASS = ControllerNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_controller``."""
    return run_node(ControllerNode, __doc__.splitlines()[0], argv, prog='quad_controller')


if __name__ == '__main__':
    raise SystemExit(main())

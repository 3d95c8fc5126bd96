"""Setpoint messages of the mission and the controller.

``/setpoint`` is a trajectory_msgs/MultiDOFJointTrajectory (the type MAV stacks such as
rotors_simulator use for a multicopter's reference): header stamp = the time the setpoint is
for, ``frame_id`` ``map``, one joint ``base_link`` and one point whose transform holds the
position [m] and the heading (a yaw-only quaternion, x, y, z, w), whose velocity the velocity
feed-forward [m/s] and whose acceleration the acceleration feed-forward [m/s^2], all in
``map`` ENU. A message with no points, or whose points carry no transform, means "no
setpoint": motors idle (on the ground).

Hold: a setpoint may be sent at a lower rate than the controller runs. Its last point's
``time_from_start`` then says how long it holds: until the next one, due at stamp + hold,
the controller follows it moving on with its velocity and acceleration (a second point holds
that extrapolated state, so the message is an ordinary two-point trajectory), and an idle one
stays idle. No hold (one point, or none): the setpoint is for its stamp only.

The mission publishes and the controller takes the setpoints as CDR bytes
(``quad_common.ros.cdr``: a message object cost more to build and read than the cascade's
update); ``setpoint_msg`` and ``setpoint_from_msg`` are the same functions on message objects.
"""
from __future__ import annotations

import math

import numpy as np
from rclpy.serialization import deserialize_message, serialize_message
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.ros import cdr
from quad_common.ros.conversions import NS_PER_S, checked_float, checked_floats, checked_frame
from quad_common.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from quad_control.cascade import Setpoint

#: The one joint of a setpoint message.
JOINT = 'base_link'
#: Three zeros: a Twist's angular part (a setpoint has none), and a velocity or an
#: acceleration a message leaves out.
_ZERO3 = (0.0, 0.0, 0.0)


def setpoint_cdr(t_ns: int, setpoint: Setpoint | None, frame_id: str = 'map',
                 hold_ns: int = 0) -> bytes:
    """The serialized message of a setpoint for time ``t_ns``, holding ``hold_ns`` (see the
    module docstring); ``None`` gives the idle message. ValueError for a stamp or hold out of
    builtin_interfaces' range, a frame no message carries, vectors that are not three numbers
    (a number no double holds, 10**400, included) or a heading that is not a finite number
    (the vectors' values may be NaN or infinite: the controller checks them)."""
    checked_frame(frame_id)
    hold_ns = hold_ns if hold_ns > 0 else 0
    if setpoint is None:
        points = [cdr.TrajectoryPointData((), (), (), hold_ns)] if hold_ns else []
    else:
        points = [_point(setpoint)]
        if hold_ns:
            points.append(_point(setpoint.at(hold_ns / NS_PER_S), hold_ns))
    return cdr.multi_dof_trajectory_cdr(t_ns, (JOINT,), points, frame_id)


def _point(setpoint: Setpoint, t_ns: int = 0) -> cdr.TrajectoryPointData:
    yaw = checked_float(setpoint.yaw_rad, 'yaw_rad')
    if not math.isfinite(yaw):
        raise ValueError(f'setpoint heading must be finite, got {setpoint.yaw_rad!r}')
    transform = (*checked_floats(setpoint.p_W, 3, 'p_W'),
                 *(float(v) for v in quat_from_euler_zyx(0.0, 0.0, yaw)))
    velocity = (*checked_floats(setpoint.v_W, 3, 'v_W'), *_ZERO3)
    acceleration = (*checked_floats(setpoint.a_W, 3, 'a_W'), *_ZERO3)
    return cdr.TrajectoryPointData((transform,), (velocity,), (acceleration,), t_ns)


def decode_setpoint(data: bytes) -> tuple[int, Setpoint | None, int]:
    """(stamp [ns], setpoint or None for idle, hold [ns]) of a serialized setpoint;
    ValueError naming what is wrong (the bytes, the frame, the shape, non-finite values, a
    negative hold)."""
    msg = cdr.decode_multi_dof_trajectory(data)
    if msg.frame_id not in ('', 'map'):
        raise ValueError(f'setpoint in frame {msg.frame_id!r}, expected map')
    hold = msg.points[-1].time_from_start_ns if msg.points else 0
    if hold < 0:
        raise ValueError(f'setpoint hold is negative ({hold} ns)')
    if not msg.points or not msg.points[0].transforms:
        return msg.stamp_ns, None, hold
    point = msg.points[0]
    if len(point.transforms) != 1:
        raise ValueError(f'setpoint needs one transform, got {len(point.transforms)}')
    values = point.transforms[0]
    v = point.velocities[0][:3] if point.velocities else _ZERO3
    a = point.accelerations[0][:3] if point.accelerations else _ZERO3
    if not all(math.isfinite(x) for x in (*values, *v, *a)):
        raise ValueError('setpoint has non-finite values')
    q = np.array(values[3:7])
    with np.errstate(over='ignore'):  # a quaternion of 1e308s: its norm overflows
        if np.linalg.norm(q) < 1e-9:
            raise ValueError('setpoint heading is a zero quaternion')
    unit = q / np.abs(q).max()  # scaled first, so that the norm of a huge one is finite
    yaw = float(euler_zyx_from_quat(unit / np.linalg.norm(unit))[2])
    return msg.stamp_ns, Setpoint(np.array(values[0:3]), np.array(v), np.array(a), yaw), hold


def setpoint_msg(t_ns: int, setpoint: Setpoint | None, frame_id: str = 'map',
                 hold_ns: int = 0) -> MultiDOFJointTrajectory:
    """``setpoint_cdr`` as a message object."""
    return deserialize_message(setpoint_cdr(t_ns, setpoint, frame_id, hold_ns),
                               MultiDOFJointTrajectory)


def setpoint_from_msg(msg: MultiDOFJointTrajectory) -> tuple[int, Setpoint | None]:
    """(stamp [ns], setpoint or None) of a message object, as ``decode_setpoint``."""
    stamp, setpoint, _ = decode_setpoint(serialize_message(msg))
    return stamp, setpoint


def setpoint_hold_ns(msg: MultiDOFJointTrajectory) -> int:
    """How long a setpoint message holds [ns], as ``decode_setpoint``."""
    return decode_setpoint(serialize_message(msg))[2]

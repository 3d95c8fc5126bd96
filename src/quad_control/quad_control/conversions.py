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
"""
from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Transform, Twist
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quad_common.ros.conversions import (
    NS_PER_S,
    checked_float,
    checked_floats,
    checked_frame,
    duration_msg,
    time_msg,
    time_ns,
)
from quad_common.rotations import euler_zyx_from_quat, quat_from_euler_zyx
from quad_control.cascade import Setpoint

#: The one joint of a setpoint message.
JOINT = 'base_link'


def setpoint_msg(t_ns: int, setpoint: Setpoint | None, frame_id: str = 'map',
                 hold_ns: int = 0) -> MultiDOFJointTrajectory:
    """The message of a setpoint for time ``t_ns``, holding ``hold_ns`` (see the module
    docstring); ``None`` gives the idle message. ValueError for a stamp or hold out of
    builtin_interfaces' range, a frame no message carries, vectors that are not three numbers
    (a number no double holds, 10**400, included) or a heading that is not a finite number
    (the vectors' values may be NaN or infinite: the controller checks them)."""
    msg = MultiDOFJointTrajectory()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    msg.joint_names = [JOINT]
    if setpoint is None:
        if hold_ns > 0:
            msg.points.append(MultiDOFJointTrajectoryPoint(time_from_start=duration_msg(hold_ns)))
        return msg
    msg.points.append(_point(setpoint))
    if hold_ns > 0:
        msg.points.append(_point(setpoint.at(hold_ns / NS_PER_S), hold_ns))
    return msg


def _point(setpoint: Setpoint, t_ns: int = 0) -> MultiDOFJointTrajectoryPoint:
    yaw = checked_float(setpoint.yaw_rad, 'yaw_rad')
    if not math.isfinite(yaw):
        raise ValueError(f'setpoint heading must be finite, got {setpoint.yaw_rad!r}')
    transform, velocity, acceleration = Transform(), Twist(), Twist()
    t = transform.translation
    t.x, t.y, t.z = checked_floats(setpoint.p_W, 3, 'p_W')
    r = transform.rotation
    r.x, r.y, r.z, r.w = (float(v) for v in quat_from_euler_zyx(0.0, 0.0, yaw))
    v, a = velocity.linear, acceleration.linear
    v.x, v.y, v.z = checked_floats(setpoint.v_W, 3, 'v_W')
    a.x, a.y, a.z = checked_floats(setpoint.a_W, 3, 'a_W')
    return MultiDOFJointTrajectoryPoint(transforms=[transform], velocities=[velocity],
                                        accelerations=[acceleration],
                                        time_from_start=duration_msg(t_ns))


def setpoint_hold_ns(msg: MultiDOFJointTrajectory) -> int:
    """How long a setpoint message holds [ns]: its last point's time_from_start (0: for its
    stamp only); ValueError when negative."""
    if not msg.points:
        return 0
    hold = time_ns(msg.points[-1].time_from_start)
    if hold < 0:
        raise ValueError(f'setpoint hold is negative ({hold} ns)')
    return hold


def setpoint_from_msg(msg: MultiDOFJointTrajectory) -> tuple[int, Setpoint | None]:
    """(stamp [ns], setpoint or None for idle); ValueError naming what is wrong (frame, shape,
    non-finite values)."""
    if msg.header.frame_id not in ('', 'map'):
        raise ValueError(f'setpoint in frame {msg.header.frame_id!r}, expected map')
    stamp = time_ns(msg.header.stamp)
    if not msg.points or not msg.points[0].transforms:
        return stamp, None
    point = msg.points[0]
    if len(point.transforms) != 1:
        raise ValueError(f'setpoint needs one transform, got {len(point.transforms)}')
    t, r = point.transforms[0].translation, point.transforms[0].rotation
    p = np.array([t.x, t.y, t.z])
    q = np.array([r.x, r.y, r.z, r.w])
    v = np.zeros(3)
    a = np.zeros(3)
    if point.velocities:
        lin = point.velocities[0].linear
        v = np.array([lin.x, lin.y, lin.z])
    if point.accelerations:
        lin = point.accelerations[0].linear
        a = np.array([lin.x, lin.y, lin.z])
    if not (np.isfinite(p).all() and np.isfinite(q).all() and np.isfinite(v).all()
            and np.isfinite(a).all()):
        raise ValueError('setpoint has non-finite values')
    with np.errstate(over='ignore'):  # a quaternion of 1e308s: its norm overflows
        if np.linalg.norm(q) < 1e-9:
            raise ValueError('setpoint heading is a zero quaternion')
    unit = q / np.abs(q).max()  # scaled first, so that the norm of a huge one is finite
    yaw = float(euler_zyx_from_quat(unit / np.linalg.norm(unit))[2])
    return stamp, Setpoint(p, v, a, yaw)

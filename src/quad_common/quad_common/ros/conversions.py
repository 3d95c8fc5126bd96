"""Conversions between numpy arrays and the standard messages every package uses.

One implementation of each: stamps, Odometry (pose in ``map``, twist in ``base_link`` as
nav_msgs specifies; "no estimate yet" marked by -1 as the first pose covariance, the
convention of sensor_msgs for an unknown quantity), PointCloud2 of x, y, z float32 points,
poses and paths (positions, a heading), motor commands (JointState, one entry per rotor,
effort = thrust [N]), and finite-value checks. Quaternions
are (x, y, z, w) everywhere.
"""
from __future__ import annotations

import struct
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField

from quad_common.rotations import quat_from_euler_zyx, rotation_matrix
from quad_common.vehicle import ROTOR_NAMES as VEHICLE_ROTORS

NS_PER_S = 1_000_000_000
#: Rotor names in /motor_commands, in the rotor order of quad_common.vehicle.
ROTOR_NAMES = tuple(f'rotor_{name}' for name in VEHICLE_ROTORS)
_XYZ_FIELDS = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
               for i, n in enumerate('xyz')]


def time_msg(t_ns: int) -> Time:
    """builtin_interfaces/Time of a time in integer nanoseconds."""
    return Time(sec=int(t_ns // NS_PER_S), nanosec=int(t_ns % NS_PER_S))


def duration_msg(t_ns: int) -> Duration:
    """builtin_interfaces/Duration of a span in integer nanoseconds (``time_ns`` reads it)."""
    return Duration(sec=int(t_ns // NS_PER_S), nanosec=int(t_ns % NS_PER_S))


def time_ns(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (or Duration)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def raw_stamp_ns(data: bytes) -> int:
    """The stamp [ns] of a serialized (CDR) message whose first field is a
    builtin_interfaces/Time (a std_msgs/Header's stamp, a rosgraph_msgs/Clock), read without
    deserializing it: a node taking a fast stream raw decodes only the messages it uses.
    ValueError when ``data`` is too short to hold one."""
    if len(data) < 12:
        raise ValueError(f'serialized message of {len(data)} bytes has no stamp')
    order = '>' if data[1] == 0 else '<'  # CDR encapsulation: 0x0000 big, 0x0001 little
    sec, nanosec = struct.unpack_from(order + 'iI', data, 4)
    return sec * NS_PER_S + nanosec


def rotate_W_to_B(q_WB: np.ndarray, v_W: np.ndarray) -> np.ndarray:
    """``R_WB^T v_W``: a world vector in body axes, for a quaternion (x, y, z, w)."""
    return rotation_matrix(q_WB).T @ np.asarray(v_W, dtype=float)


def odometry_msg(t_ns: int, p_W: np.ndarray, q_WB: np.ndarray, v_W: np.ndarray,
                 omega_B: np.ndarray, pose_cov: np.ndarray | None = None,
                 twist_cov: np.ndarray | None = None, frame_id: str = 'map',
                 child_frame_id: str = 'base_link') -> Odometry:
    """nav_msgs/Odometry: pose [m; map ENU], twist in the child frame [m/s, rad/s; FLU].

    ``pose_cov``/``twist_cov`` are 6x6 (x, y, z, rot x, rot y, rot z); zero when not given.
    """
    msg = Odometry()
    msg.header.stamp = time_msg(t_ns)
    msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = (float(v) for v in p_W)
    (pose.orientation.x, pose.orientation.y, pose.orientation.z,
     pose.orientation.w) = (float(v) for v in q_WB)
    v_B = rotate_W_to_B(np.asarray(q_WB, float), np.asarray(v_W, float))
    twist = msg.twist.twist
    twist.linear.x, twist.linear.y, twist.linear.z = (float(v) for v in v_B)
    twist.angular.x, twist.angular.y, twist.angular.z = (float(v) for v in omega_B)
    if pose_cov is not None:
        msg.pose.covariance = [float(v) for v in np.asarray(pose_cov).reshape(36)]
    if twist_cov is not None:
        msg.twist.covariance = [float(v) for v in np.asarray(twist_cov).reshape(36)]
    return msg


def no_estimate_msg(t_ns: int, frame_id: str = 'map',
                    child_frame_id: str = 'base_link') -> Odometry:
    """nav_msgs/Odometry saying "no estimate at this time" (an estimator still initializing):
    identity pose, zero twist, the first pose and twist covariances -1. An estimator that
    answers every input with odometry keeps its consumers in step with its inputs."""
    msg = Odometry()
    msg.header.stamp = time_msg(t_ns)
    msg.header.frame_id, msg.child_frame_id = frame_id, child_frame_id
    msg.pose.pose.orientation.w = 1.0
    msg.pose.covariance[0] = -1.0
    msg.twist.covariance[0] = -1.0
    return msg


def has_estimate(msg: Odometry) -> bool:
    """Whether an Odometry holds an estimate (not ``no_estimate_msg``'s marker)."""
    return msg.pose.covariance[0] != -1.0


def odometry_arrays(msg: Odometry) -> dict[str, np.ndarray]:
    """The arrays of an Odometry: p_W, q_WB (x, y, z, w), v_B, omega_B, v_W, covariances."""
    pose, twist = msg.pose.pose, msg.twist.twist
    q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z,
                  pose.orientation.w])
    v_B = np.array([twist.linear.x, twist.linear.y, twist.linear.z])
    try:
        v_W = rotation_matrix(q) @ v_B
    except ValueError:  # a malformed orientation: callers check all_finite
        v_W = np.full(3, np.nan)
    return {
        'p_W': np.array([pose.position.x, pose.position.y, pose.position.z]),
        'q_WB': q, 'v_B': v_B, 'v_W': v_W,
        'omega_B': np.array([twist.angular.x, twist.angular.y, twist.angular.z]),
        'pose_cov': np.array(msg.pose.covariance).reshape(6, 6),
        'twist_cov': np.array(msg.twist.covariance).reshape(6, 6),
    }


def cloud_msg(t_ns: int, points: np.ndarray, frame_id: str = 'map') -> PointCloud2:
    """sensor_msgs/PointCloud2 of (N, 3) points as float32 x, y, z, unordered (height 1)."""
    points = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    msg = PointCloud2()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    msg.height, msg.width = 1, len(points)
    msg.fields = _XYZ_FIELDS
    msg.is_bigendian, msg.point_step, msg.row_step = False, 12, 12 * len(points)
    msg.is_dense = bool(np.isfinite(points).all())
    msg.data = points.tobytes()
    return msg


def cloud_points(msg: PointCloud2) -> np.ndarray:
    """(N, 3) float64 x, y, z of a PointCloud2 with float32 x, y, z fields (any point step);
    ValueError if the fields are missing or the data is short."""
    offsets = {f.name: f.offset for f in msg.fields if f.datatype == PointField.FLOAT32}
    if not {'x', 'y', 'z'} <= offsets.keys():
        raise ValueError('point cloud has no float32 x, y, z fields')
    count = msg.width * msg.height
    data = bytes(msg.data)
    if msg.point_step < 12 or len(data) < count * msg.point_step:
        raise ValueError(f'point cloud data is {len(data)} bytes, expected '
                         f'{count} x {msg.point_step}')
    raw = np.frombuffer(data, dtype=np.uint8, count=count * msg.point_step).reshape(
        count, msg.point_step)
    dtype = np.dtype('>f4' if msg.is_bigendian else '<f4')
    return np.column_stack([raw[:, offsets[a]:offsets[a] + 4].copy().view(dtype).reshape(-1)
                            for a in 'xyz']).astype(np.float64)


def imu_msg(t_ns: int, accel_B: np.ndarray, gyro_B: np.ndarray,
            accel_var: np.ndarray | None = None, gyro_var: np.ndarray | None = None,
            q_WB: np.ndarray | None = None, frame_id: str = 'base_link') -> Imu:
    """sensor_msgs/Imu: specific force [m/s^2] and rates [rad/s] in FLU, variances on the
    covariance diagonals; without ``q_WB`` the orientation is marked unknown (-1)."""
    msg = Imu()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    a, w = msg.linear_acceleration, msg.angular_velocity
    a.x, a.y, a.z = (float(v) for v in accel_B)
    w.x, w.y, w.z = (float(v) for v in gyro_B)
    if accel_var is not None:
        msg.linear_acceleration_covariance = _diagonal(accel_var)
    if gyro_var is not None:
        msg.angular_velocity_covariance = _diagonal(gyro_var)
    if q_WB is None:
        msg.orientation_covariance[0] = -1.0
    else:
        o = msg.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in q_WB)
    return msg


def _diagonal(values: np.ndarray) -> list[float]:
    out = [0.0] * 9
    for i, v in enumerate(np.asarray(values, dtype=float).reshape(3)):
        out[4 * i] = float(v)
    return out


def all_finite(*values: Any) -> bool:
    """Whether every number in the given arrays or scalars is finite."""
    return all(np.isfinite(np.asarray(v, dtype=float)).all() for v in values)


def motor_command_msg(t_ns: int, thrusts_n: np.ndarray) -> JointState:
    """sensor_msgs/JointState: one entry per rotor, ``effort`` = commanded thrust [N]."""
    msg = JointState()
    msg.header.stamp = time_msg(t_ns)
    msg.name = list(ROTOR_NAMES)
    msg.effort = [float(v) for v in thrusts_n]
    return msg


def motor_command_arrays(msg: JointState) -> np.ndarray:
    """The four thrusts [N] of a motor command, in rotor order; ValueError naming what is wrong
    (missing rotors, wrong lengths). Values are not range-checked here."""
    if len(msg.effort) != len(msg.name) and msg.name:
        raise ValueError(f'{len(msg.name)} names but {len(msg.effort)} efforts')
    if msg.name:
        index = {n: i for i, n in enumerate(msg.name)}
        missing = [n for n in ROTOR_NAMES if n not in index]
        if missing:
            raise ValueError(f'missing rotors {", ".join(missing)}')
        return np.array([msg.effort[index[n]] for n in ROTOR_NAMES], dtype=float)
    if len(msg.effort) != len(ROTOR_NAMES):
        raise ValueError(f'expected {len(ROTOR_NAMES)} efforts, got {len(msg.effort)}')
    return np.array(msg.effort, dtype=float)


def pose_stamped_msg(t_ns: int, p_W: np.ndarray, yaw_rad: float = 0.0,
                     frame_id: str = 'map') -> PoseStamped:
    """geometry_msgs/PoseStamped at ``p_W`` [m] facing ``yaw_rad`` [rad, ENU]."""
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    _set_pose(msg, p_W, yaw_rad)
    return msg


def _set_pose(msg: PoseStamped, p_W: np.ndarray, yaw_rad: float) -> None:
    position, orientation = msg.pose.position, msg.pose.orientation
    position.x, position.y, position.z = (float(v) for v in p_W)
    orientation.x, orientation.y, orientation.z, orientation.w = (
        float(v) for v in quat_from_euler_zyx(0.0, 0.0, yaw_rad))


def pose_point(msg: PoseStamped) -> np.ndarray:
    """The position (3,) [m] of a PoseStamped."""
    p = msg.pose.position
    return np.array([p.x, p.y, p.z], dtype=float)


def path_msg(t_ns: int, points_W: np.ndarray, frame_id: str = 'map') -> Path:
    """nav_msgs/Path through ``points_W`` (N, 3) [m], every pose stamped ``t_ns`` and facing
    along the next segment (the last along the one before)."""
    msg = Path()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), frame_id
    points = np.asarray(points_W, dtype=float).reshape(-1, 3)
    for i, p in enumerate(points):
        j = min(i, len(points) - 2)
        d = points[j + 1] - points[j] if len(points) > 1 else np.zeros(3)
        pose = PoseStamped()
        pose.header = msg.header
        _set_pose(pose, p, float(np.arctan2(d[1], d[0])) if np.any(d[:2]) else 0.0)
        msg.poses.append(pose)
    return msg


def path_points(msg: Path) -> np.ndarray:
    """The positions (N, 3) [m] of a Path's poses (N may be 0)."""
    return np.array([pose_point(pose) for pose in msg.poses], dtype=float).reshape(-1, 3)

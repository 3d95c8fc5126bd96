"""Conversions between numpy arrays and the standard messages every package uses.

One implementation of each: stamps, Odometry (pose in ``map``, twist in ``base_link`` as
nav_msgs specifies; "no estimate yet" marked by -1 as the first pose covariance, the
convention of sensor_msgs for an unknown quantity), PointCloud2 of x, y, z float32 points,
poses and paths (positions, a heading), motor commands (JointState, one entry per rotor,
effort = thrust [N]), and finite-value checks. Quaternions are (x, y, z, w) everywhere.

The streams of every control period (Imu, Odometry, motor commands) are built as serialized
bytes (``*_bytes``, through ``quad_common.ros.cdr``), which a publisher sends as they are and
a raw subscription reads back with ``decode_odometry``, ``odometry_arrays`` and
``motor_command_arrays`` without message objects; the ``*_msg`` functions give the same
message as an object (tests, bag tools) by deserializing those bytes, so both forms come from
one implementation.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from builtin_interfaces.msg import Duration, Time
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState, PointCloud2, PointField

from quad_common.ros import cdr
from quad_common.rotations import quat_from_euler_zyx, rotate, rotate_inverse
from quad_common.vehicle import ROTOR_NAMES as VEHICLE_ROTORS

NS_PER_S = 1_000_000_000
#: Rotor names in /motor_commands, in the rotor order of quad_common.vehicle.
ROTOR_NAMES = tuple(f'rotor_{name}' for name in VEHICLE_ROTORS)
_XYZ_FIELDS = [PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32, count=1)
               for i, n in enumerate('xyz')]


def time_msg(t_ns: int) -> Time:
    """builtin_interfaces/Time of a time in integer nanoseconds; ValueError outside its int32
    seconds (rosidl would wrap the seconds silently on the wire)."""
    sec, nanosec = cdr.stamp_parts(t_ns)
    return Time(sec=sec, nanosec=nanosec)


def duration_msg(t_ns: int) -> Duration:
    """builtin_interfaces/Duration of a span in integer nanoseconds (``time_ns`` reads it);
    ValueError outside its int32 seconds."""
    sec, nanosec = cdr.stamp_parts(t_ns)
    return Duration(sec=sec, nanosec=nanosec)


def time_ns(stamp: Any) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time (or Duration)."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def rotate_W_to_B(q_WB: np.ndarray, v_W: np.ndarray) -> np.ndarray:
    """``R_WB^T v_W``: a world vector in body axes, for a quaternion (x, y, z, w)."""
    return np.array(rotate_inverse(q_WB, v_W))


def odometry_bytes(t_ns: int, p_W: np.ndarray, q_WB: np.ndarray, v_W: np.ndarray,
                   omega_B: np.ndarray, pose_cov: np.ndarray | None = None,
                   twist_cov: np.ndarray | None = None, frame_id: str = 'map',
                   child_frame_id: str = 'base_link') -> bytes:
    """nav_msgs/Odometry, serialized (``quad_common.ros.cdr``): pose [m; map ENU], twist in
    the child frame [m/s, rad/s; FLU]. A publisher publishes the bytes as they are.

    ``pose_cov``/``twist_cov`` are 6x6 (x, y, z, rot x, rot y, rot z); zero when not given.
    """
    q_WB = checked_floats(q_WB, 4, 'q_WB')
    return cdr.odometry_cdr(t_ns, checked_floats(p_W, 3, 'p_W'), q_WB,
                            _covariance36(pose_cov, 'pose_cov'),
                            rotate_inverse(q_WB, checked_floats(v_W, 3, 'v_W')),
                            checked_floats(omega_B, 3, 'omega_B'),
                            _covariance36(twist_cov, 'twist_cov'), frame_id, child_frame_id)


def odometry_msg(t_ns: int, p_W: np.ndarray, q_WB: np.ndarray, v_W: np.ndarray,
                 omega_B: np.ndarray, pose_cov: np.ndarray | None = None,
                 twist_cov: np.ndarray | None = None, frame_id: str = 'map',
                 child_frame_id: str = 'base_link') -> Odometry:
    """``odometry_bytes`` as a nav_msgs/Odometry object."""
    return deserialize_message(odometry_bytes(t_ns, p_W, q_WB, v_W, omega_B, pose_cov,
                                              twist_cov, frame_id, child_frame_id), Odometry)


_NO_COVARIANCE = (0.0,) * 36
_UNKNOWN_COVARIANCE = (-1.0,) + (0.0,) * 35


def checked_floats(values: Any, n: int, name: str) -> list[float]:
    """``n`` floats of an array of any shape (NaN and the infinities pass: the consumers check
    finiteness); ValueError naming ``name`` for anything else: a wrong count, a ragged array,
    values that are not numbers, a number no double holds (10**400: the message would carry
    something else)."""
    try:
        out = np.asarray(values, dtype=float).reshape(-1).tolist()
    except OverflowError as exc:
        raise ValueError(f'{name} must be {n} numbers, got one too large for a double '
                         f'({exc})') from None
    except (TypeError, ValueError) as exc:  # ragged, not numbers
        raise ValueError(f'{name} must be {n} numbers ({exc})') from None
    if len(out) != n:
        raise ValueError(f'{name} must be {n} numbers, got {len(out)}')
    return out


def checked_float(value: Any, name: str) -> float:
    """``value`` as a float (NaN and the infinities pass); ValueError naming ``name`` for
    something that is not a number or a number no double holds (10**400)."""
    try:
        return float(value)
    except OverflowError as exc:
        raise ValueError(f'{name} must be a number, got one too large for a double '
                         f'({exc})') from None
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a number ({exc})') from None


def _covariance36(cov: np.ndarray | None, name: str) -> Any:
    return _NO_COVARIANCE if cov is None else checked_floats(cov, 36, name)


def checked_frame(frame_id: str) -> str:
    """``frame_id``, or ValueError if a message cannot carry it (a NUL inside, where every
    reader's string ends; text UTF-8 cannot encode)."""
    cdr.string_bytes(frame_id, 'frame_id')
    return frame_id


def no_estimate_bytes(t_ns: int, frame_id: str = 'map',
                      child_frame_id: str = 'base_link') -> bytes:
    """nav_msgs/Odometry, serialized, saying "no estimate at this time" (an estimator still
    initializing): identity pose, zero twist, the first pose and twist covariances -1. An
    estimator that answers every input with odometry keeps its consumers in step with its
    inputs."""
    return cdr.odometry_cdr(t_ns, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0), _UNKNOWN_COVARIANCE,
                            (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), _UNKNOWN_COVARIANCE, frame_id,
                            child_frame_id)


def no_estimate_msg(t_ns: int, frame_id: str = 'map',
                    child_frame_id: str = 'base_link') -> Odometry:
    """``no_estimate_bytes`` as a nav_msgs/Odometry object."""
    return deserialize_message(no_estimate_bytes(t_ns, frame_id, child_frame_id), Odometry)


def decode_odometry(msg: Odometry | bytes | cdr.OdometryData) -> cdr.OdometryData:
    """The fields of an Odometry given as a message object, its serialized bytes (a raw
    subscription's) or already decoded; ValueError for malformed bytes."""
    if isinstance(msg, cdr.OdometryData):
        return msg
    if isinstance(msg, bytes | bytearray | memoryview):
        return cdr.decode_odometry(msg)
    pose, twist = msg.pose.pose, msg.twist.twist
    p, o, lin, ang = pose.position, pose.orientation, twist.linear, twist.angular
    return cdr.OdometryData(time_ns(msg.header.stamp), msg.header.frame_id, msg.child_frame_id,
                            (p.x, p.y, p.z), (o.x, o.y, o.z, o.w), tuple(msg.pose.covariance),
                            (lin.x, lin.y, lin.z), (ang.x, ang.y, ang.z),
                            tuple(msg.twist.covariance))


def has_estimate(msg: Odometry | bytes | cdr.OdometryData) -> bool:
    """Whether an Odometry (object, bytes or decoded) holds an estimate (not
    ``no_estimate_bytes``' marker)."""
    if isinstance(msg, Odometry):
        return msg.pose.covariance[0] != -1.0
    return decode_odometry(msg).pose_covariance[0] != -1.0


def odometry_arrays(msg: Odometry | bytes | cdr.OdometryData) -> dict[str, np.ndarray]:
    """The arrays of an Odometry (object, bytes or decoded): p_W, q_WB (x, y, z, w), v_B,
    omega_B, v_W, covariances."""
    data = decode_odometry(msg)
    q = np.array(data.orientation)
    v_B = np.array(data.linear)
    try:
        v_W = np.array(rotate(data.orientation, data.linear))
    except ValueError:  # a malformed orientation: callers check all_finite
        v_W = np.full(3, np.nan)
    return {
        'p_W': np.array(data.position), 'q_WB': q, 'v_B': v_B, 'v_W': v_W,
        'omega_B': np.array(data.angular),
        'pose_cov': np.array(data.pose_covariance).reshape(6, 6),
        'twist_cov': np.array(data.twist_covariance).reshape(6, 6),
    }


def cloud_msg(t_ns: int, points: np.ndarray, frame_id: str = 'map') -> PointCloud2:
    """sensor_msgs/PointCloud2 of (N, 3) points as float32 x, y, z, unordered (height 1);
    values beyond float32's range become +-inf (``is_dense`` false, as for NaN). ValueError for
    points that are not (N, 3) numbers, a stamp out of range or a frame no message carries."""
    try:
        with np.errstate(over='ignore'):  # beyond float32's range: +-inf, and not dense
            points = np.ascontiguousarray(np.asarray(points, dtype=np.float32).reshape(-1, 3))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f'points must be (N, 3) numbers ({exc})') from None
    msg = PointCloud2()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    msg.height, msg.width = 1, len(points)
    msg.fields = _XYZ_FIELDS
    msg.is_bigendian, msg.point_step, msg.row_step = False, 12, 12 * len(points)
    msg.is_dense = bool(np.isfinite(points).all())
    msg.data = points.tobytes()
    return msg


def cloud_points(msg: PointCloud2) -> np.ndarray:
    """(N, 3) float64 x, y, z of a PointCloud2 with float32 x, y, z fields (any point step);
    ValueError if the fields are missing or outside the point, or the data is short."""
    offsets = {f.name: f.offset for f in msg.fields if f.datatype == PointField.FLOAT32}
    if not {'x', 'y', 'z'} <= offsets.keys():
        raise ValueError('point cloud has no float32 x, y, z fields')
    for axis in 'xyz':
        if offsets[axis] + 4 > msg.point_step:
            raise ValueError(f'point cloud field {axis} at offset {offsets[axis]} does not fit '
                             f'a point of {msg.point_step} bytes')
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


def imu_bytes(t_ns: int, accel_B: np.ndarray, gyro_B: np.ndarray,
              accel_var: np.ndarray | None = None, gyro_var: np.ndarray | None = None,
              q_WB: np.ndarray | None = None, frame_id: str = 'base_link') -> bytes:
    """sensor_msgs/Imu, serialized (``quad_common.ros.cdr``): specific force [m/s^2] and
    rates [rad/s] in FLU, variances on the covariance diagonals; without ``q_WB`` the
    orientation is marked unknown (-1)."""
    if q_WB is None:
        orientation, orientation_cov = (0.0, 0.0, 0.0, 0.0), _UNKNOWN_ORIENTATION
    else:
        orientation, orientation_cov = checked_floats(q_WB, 4, 'q_WB'), _NO_COVARIANCE[:9]
    return cdr.imu_cdr(t_ns, orientation, orientation_cov, checked_floats(gyro_B, 3, 'gyro_B'),
                       _diagonal(gyro_var, 'gyro_var'), checked_floats(accel_B, 3, 'accel_B'),
                       _diagonal(accel_var, 'accel_var'), frame_id)


def imu_msg(t_ns: int, accel_B: np.ndarray, gyro_B: np.ndarray,
            accel_var: np.ndarray | None = None, gyro_var: np.ndarray | None = None,
            q_WB: np.ndarray | None = None, frame_id: str = 'base_link') -> Imu:
    """``imu_bytes`` as a sensor_msgs/Imu object."""
    return deserialize_message(imu_bytes(t_ns, accel_B, gyro_B, accel_var, gyro_var, q_WB,
                                         frame_id), Imu)


_UNKNOWN_ORIENTATION = (-1.0,) + (0.0,) * 8


def _diagonal(values: np.ndarray | None, name: str) -> list[float]:
    out = [0.0] * 9
    if values is not None:
        for i, v in enumerate(checked_floats(values, 3, name)):
            out[4 * i] = v
    return out


def all_finite(*values: Any) -> bool:
    """Whether every number in the given arrays or scalars is finite; ValueError naming the
    argument for one that is not numbers or holds a number no double holds (10**400)."""
    for i, value in enumerate(values, 1):
        try:
            array = np.asarray(value, dtype=float)
        except OverflowError as exc:
            raise ValueError(f'all_finite: argument {i} holds a number too large for a double '
                             f'({exc})') from None
        except (TypeError, ValueError) as exc:
            raise ValueError(f'all_finite: argument {i} is not numbers ({exc})') from None
        if not np.isfinite(array).all():
            return False
    return True


def motor_command_bytes(t_ns: int, thrusts_n: np.ndarray) -> bytes:
    """sensor_msgs/JointState, serialized: one entry per rotor, ``effort`` = commanded thrust
    [N]."""
    return cdr.joint_state_cdr(t_ns, ROTOR_NAMES,
                               effort=checked_floats(thrusts_n, len(ROTOR_NAMES), 'thrusts_n'))


def motor_command_msg(t_ns: int, thrusts_n: np.ndarray) -> JointState:
    """``motor_command_bytes`` as a sensor_msgs/JointState object."""
    return deserialize_message(motor_command_bytes(t_ns, thrusts_n), JointState)


def motor_command_arrays(msg: JointState | bytes | cdr.JointStateData) -> np.ndarray:
    """The four thrusts [N] of a motor command (object, serialized or decoded), in rotor
    order; ValueError naming what is wrong (malformed bytes, missing rotors, wrong lengths).
    Values are not range-checked here."""
    if isinstance(msg, bytes | bytearray | memoryview):
        msg = cdr.decode_joint_state(msg)
    names, effort = msg.name, msg.effort
    if len(effort) != len(names) and names:
        raise ValueError(f'{len(names)} names but {len(effort)} efforts')
    if names:
        if tuple(names) == ROTOR_NAMES:
            return np.array(effort, dtype=float)
        index = {n: i for i, n in enumerate(names)}
        missing = [n for n in ROTOR_NAMES if n not in index]
        if missing:
            raise ValueError(f'missing rotors {", ".join(missing)}')
        return np.array([effort[index[n]] for n in ROTOR_NAMES], dtype=float)
    if len(effort) != len(ROTOR_NAMES):
        raise ValueError(f'expected {len(ROTOR_NAMES)} efforts, got {len(effort)}')
    return np.array(effort, dtype=float)


def pose_stamped_msg(t_ns: int, p_W: np.ndarray, yaw_rad: float = 0.0,
                     frame_id: str = 'map') -> PoseStamped:
    """geometry_msgs/PoseStamped at ``p_W`` [m] facing ``yaw_rad`` [rad, ENU]; ValueError for
    a position that is not three numbers (a double holds), a yaw that is not a finite double,
    a stamp out of range or a frame no message carries (the position's values are not
    checked: NaN passes)."""
    msg = PoseStamped()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    _set_pose(msg, p_W, yaw_rad)
    return msg


def _set_pose(msg: PoseStamped, p_W: np.ndarray, yaw_rad: float) -> None:
    yaw_rad = checked_float(yaw_rad, 'yaw_rad')
    if not math.isfinite(yaw_rad):
        raise ValueError(f'yaw_rad must be finite, got {yaw_rad!r}')
    position, orientation = msg.pose.position, msg.pose.orientation
    position.x, position.y, position.z = checked_floats(p_W, 3, 'p_W')
    orientation.x, orientation.y, orientation.z, orientation.w = (
        float(v) for v in quat_from_euler_zyx(0.0, 0.0, yaw_rad))


def pose_point(msg: PoseStamped) -> np.ndarray:
    """The position (3,) [m] of a PoseStamped."""
    p = msg.pose.position
    return np.array([p.x, p.y, p.z], dtype=float)


def path_msg(t_ns: int, points_W: np.ndarray, frame_id: str = 'map') -> Path:
    """nav_msgs/Path through ``points_W`` (N, 3) [m], every pose stamped ``t_ns`` and facing
    along the next segment (the last along the one before; east when that is not finite).
    ValueError for points that are not (N, 3) numbers, a stamp out of range or a frame no
    message carries."""
    msg = Path()
    msg.header.stamp, msg.header.frame_id = time_msg(t_ns), checked_frame(frame_id)
    try:
        points = np.asarray(points_W, dtype=float).reshape(-1, 3)
    except (TypeError, ValueError, OverflowError) as exc:
        raise ValueError(f'points_W must be (N, 3) numbers ({exc})') from None
    for i, p in enumerate(points):
        j = min(i, len(points) - 2)
        with np.errstate(over='ignore', invalid='ignore'):  # inf - inf: no heading
            d = points[j + 1] - points[j] if len(points) > 1 else np.zeros(3)
        pose = PoseStamped()
        pose.header = msg.header
        heading = np.isfinite(d[:2]).all() and np.any(d[:2])
        _set_pose(pose, p, float(np.arctan2(d[1], d[0])) if heading else 0.0)
        msg.poses.append(pose)
    return msg


def path_points(msg: Path) -> np.ndarray:
    """The positions (N, 3) [m] of a Path's poses (N may be 0)."""
    return np.array([pose_point(pose) for pose in msg.poses], dtype=float).reshape(-1, 3)

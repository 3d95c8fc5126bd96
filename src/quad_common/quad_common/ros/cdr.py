"""CDR bytes of the control-rate streams, without message objects (ROS-free: ``struct`` only).

A publisher may publish serialized bytes and a raw subscription hands them over undecoded;
for the streams the lockstep loop exchanges every control period (``/imu/data``, ``/odom``,
``/ground_truth/odom``, ``/motor_commands``, ``/clock``) building and decoding rosidl
message objects cost more than the simulation, the filter and the controller together
(``scripts/period_cost.py``). These functions write and read the same bytes with one
``struct`` call each: ``sensor_msgs/Imu``, ``nav_msgs/Odometry``, ``sensor_msgs/JointState``,
``rosgraph_msgs/Clock`` (``builtin_interfaces/Time`` first), the 100 Hz barometer's
``sensor_msgs/FluidPressure`` and magnetometer's ``sensor_msgs/MagneticField``, and the
mission's setpoints, ``trajectory_msgs/MultiDOFJointTrajectory``.

The format is what rmw_fastrtps sends: a 4-byte encapsulation header (``00 01 00 00``: CDR,
little endian; ``00 00`` big endian is read too), then the fields in order, each aligned to
its size counted from the end of the header, strings as a uint32 length that counts a
terminating NUL, sequences as a uint32 count (a sequence of doubles is aligned to 8 only
when it is not empty). The tests check every function against
``rclpy.serialization`` both ways. Encoders raise ``ValueError`` for a stamp outside
builtin_interfaces/Time's int32 seconds, a string no CDR string holds (a NUL inside) and
sequences of the wrong length; decoders raise ``ValueError`` naming what is wrong with
bytes that are too short or malformed (a stamp's nanoseconds not below a second included, so
a decoded stamp is always one builtin_interfaces/Time holds); values are not checked (NaN
passes: the consumers check finiteness, as they do for message objects).
"""
from __future__ import annotations

import struct
from collections.abc import Sequence
from functools import lru_cache
from typing import NamedTuple

NS_PER_S = 1_000_000_000
#: The times a builtin_interfaces/Time (or Duration) holds [ns]: int32 seconds.
STAMP_MIN_NS, STAMP_MAX_NS = -(2**31) * NS_PER_S, 2**31 * NS_PER_S - 1
#: The encapsulation header of little-endian plain CDR (what rmw_fastrtps writes here).
HEADER_LE = b'\x00\x01\x00\x00'
#: Doubles in an Imu after its header: orientation 4, its covariance 9, angular velocity 3,
#: covariance 9, linear acceleration 3, covariance 9.
IMU_DOUBLES = 37
#: Doubles in an Odometry after its header and child frame: pose (3 + 4), covariance 36,
#: twist (3 + 3), covariance 36.
ODOMETRY_DOUBLES = 85
#: Doubles in a FluidPressure after its header: fluid_pressure, variance.
FLUID_PRESSURE_DOUBLES = 2
#: Doubles in a MagneticField after its header: the field 3, its covariance 9.
MAGNETIC_FIELD_DOUBLES = 12
#: Doubles in a geometry_msgs/Transform (translation 3, rotation x, y, z, w) and a Twist
#: (linear 3, angular 3).
TRANSFORM_DOUBLES, TWIST_DOUBLES = 7, 6


class ImuData(NamedTuple):
    """The fields of a sensor_msgs/Imu as plain tuples (covariances row-major)."""

    stamp_ns: int
    frame_id: str
    orientation: tuple[float, ...]
    orientation_covariance: tuple[float, ...]
    angular_velocity: tuple[float, ...]
    angular_velocity_covariance: tuple[float, ...]
    linear_acceleration: tuple[float, ...]
    linear_acceleration_covariance: tuple[float, ...]


class OdometryData(NamedTuple):
    """The fields of a nav_msgs/Odometry as plain tuples (covariances row-major, 36 each)."""

    stamp_ns: int
    frame_id: str
    child_frame_id: str
    position: tuple[float, ...]
    orientation: tuple[float, ...]
    pose_covariance: tuple[float, ...]
    linear: tuple[float, ...]
    angular: tuple[float, ...]
    twist_covariance: tuple[float, ...]


class FluidPressureData(NamedTuple):
    """The fields of a sensor_msgs/FluidPressure."""

    stamp_ns: int
    frame_id: str
    fluid_pressure: float
    """Absolute pressure [Pa]."""
    variance: float
    """Its variance [Pa^2] (0: unknown)."""


class MagneticFieldData(NamedTuple):
    """The fields of a sensor_msgs/MagneticField (covariance row-major)."""

    stamp_ns: int
    frame_id: str
    magnetic_field: tuple[float, ...]
    """[T]."""
    magnetic_field_covariance: tuple[float, ...]
    """[T^2], 9 numbers (0 first: unknown)."""


class TrajectoryPointData(NamedTuple):
    """A trajectory_msgs/MultiDOFJointTrajectoryPoint: its transforms (7 numbers each), its
    velocities and accelerations (Twists, 6 numbers each) and its time from start [ns]."""

    transforms: tuple[tuple[float, ...], ...]
    velocities: tuple[tuple[float, ...], ...]
    accelerations: tuple[tuple[float, ...], ...]
    time_from_start_ns: int


class MultiDofTrajectoryData(NamedTuple):
    """The fields of a trajectory_msgs/MultiDOFJointTrajectory."""

    stamp_ns: int
    frame_id: str
    joint_names: tuple[str, ...]
    points: tuple[TrajectoryPointData, ...]


class JointStateData(NamedTuple):
    """The fields of a sensor_msgs/JointState."""

    stamp_ns: int
    frame_id: str
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


def _pad(offset: int, size: int) -> int:
    """Padding bytes that align ``offset`` (counted from the end of the header) to ``size``."""
    return -offset % size


def stamp_parts(t_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of a time in integer nanoseconds, as builtin_interfaces/Time holds it;
    ValueError for a time outside its int32 seconds (a message would wrap it silently) or not
    a number."""
    try:
        t_ns = int(t_ns)
    except (OverflowError, ValueError):  # an infinite float, NaN
        raise ValueError(f'stamp {t_ns!r} ns is not a time') from None
    if not STAMP_MIN_NS <= t_ns <= STAMP_MAX_NS:
        raise ValueError(f'stamp {t_ns} ns is outside builtin_interfaces/Time (int32 seconds)')
    return t_ns // NS_PER_S, t_ns % NS_PER_S


_stamp = stamp_parts


def string_bytes(text: str, what: str = 'string') -> bytes:
    """A CDR string's bytes with their terminating NUL; ValueError for text no CDR string
    holds (a NUL inside: every reader would stop there; characters UTF-8 cannot encode)."""
    if '\x00' in text:
        raise ValueError(f'{what} {text!r} holds a NUL character (a CDR string ends at one)')
    try:
        return text.encode() + b'\x00'
    except UnicodeEncodeError as exc:
        raise ValueError(f'{what} {text!r} is not encodable as UTF-8 ({exc.reason})') from None


def _packed(layout: struct.Struct | str, what: str, *values: object) -> bytes:
    """``struct.pack``; ValueError naming the message for values that do not fit its layout
    (a sequence of the wrong length, something that is not a number)."""
    try:
        if isinstance(layout, str):
            return struct.pack(layout, *values)
        return layout.pack(*values)
    except struct.error as exc:
        raise ValueError(f'{what}: the values do not fit the message ({exc})') from None


@lru_cache(maxsize=64)
def _header_format(frame_id: str) -> tuple[str, int, bytes]:
    """The struct format of a std_msgs/Header (after the encapsulation), the offset after it
    and the frame id's bytes with their NUL."""
    text = string_bytes(frame_id, 'frame_id')
    return f'iII{len(text)}s', 12 + len(text), text


@lru_cache(maxsize=64)
def _header_doubles_struct(frame_id: str, doubles: int) -> tuple[struct.Struct, bytes]:
    """A header, then ``doubles`` doubles (Imu, FluidPressure, MagneticField)."""
    fmt, end, text = _header_format(frame_id)
    return struct.Struct(f'<4s{fmt}{_pad(end, 8)}x{doubles}d'), text


@lru_cache(maxsize=64)
def _odometry_struct(frame_id: str, child_frame_id: str) -> tuple[struct.Struct, bytes, bytes]:
    fmt, end, text = _header_format(frame_id)
    child = string_bytes(child_frame_id, 'child_frame_id')
    pad = _pad(end, 4)
    end += pad + 4 + len(child)
    return (struct.Struct(f'<4s{fmt}{pad}xI{len(child)}s{_pad(end, 8)}x{ODOMETRY_DOUBLES}d'),
            text, child)


def clock_cdr(t_ns: int) -> bytes:
    """A rosgraph_msgs/Clock (or a bare builtin_interfaces/Time) of ``t_ns``."""
    return _packed('<4siI', 'Clock', HEADER_LE, *_stamp(t_ns))


def imu_cdr(t_ns: int, orientation: Sequence[float], orientation_covariance: Sequence[float],
            angular_velocity: Sequence[float], angular_velocity_covariance: Sequence[float],
            linear_acceleration: Sequence[float],
            linear_acceleration_covariance: Sequence[float],
            frame_id: str = 'base_link') -> bytes:
    """A sensor_msgs/Imu: quaternion (x, y, z, w) 4, the three vectors 3 each, the three
    covariances 9 each (row-major)."""
    layout, text = _header_doubles_struct(frame_id, IMU_DOUBLES)
    return _packed(layout, 'Imu', HEADER_LE, *_stamp(t_ns), len(text), text, *orientation,
                   *orientation_covariance, *angular_velocity, *angular_velocity_covariance,
                   *linear_acceleration, *linear_acceleration_covariance)


def odometry_cdr(t_ns: int, position: Sequence[float], orientation: Sequence[float],
                 pose_covariance: Sequence[float], linear: Sequence[float],
                 angular: Sequence[float], twist_covariance: Sequence[float],
                 frame_id: str = 'map', child_frame_id: str = 'base_link') -> bytes:
    """A nav_msgs/Odometry: position 3, quaternion (x, y, z, w) 4, twist linear and angular 3
    each (in the child frame), covariances 36 each (row-major)."""
    layout, text, child = _odometry_struct(frame_id, child_frame_id)
    return _packed(layout, 'Odometry', HEADER_LE, *_stamp(t_ns), len(text), text, len(child),
                   child, *position, *orientation, *pose_covariance, *linear, *angular,
                   *twist_covariance)


def fluid_pressure_cdr(t_ns: int, fluid_pressure: float, variance: float,
                       frame_id: str = 'base_link') -> bytes:
    """A sensor_msgs/FluidPressure: the pressure [Pa] and its variance [Pa^2]."""
    layout, text = _header_doubles_struct(frame_id, FLUID_PRESSURE_DOUBLES)
    return _packed(layout, 'FluidPressure', HEADER_LE, *_stamp(t_ns), len(text), text,
                   fluid_pressure, variance)


def magnetic_field_cdr(t_ns: int, magnetic_field: Sequence[float],
                       magnetic_field_covariance: Sequence[float], frame_id: str = '') -> bytes:
    """A sensor_msgs/MagneticField: the field [T] and its covariance [T^2], 9 numbers."""
    layout, text = _header_doubles_struct(frame_id, MAGNETIC_FIELD_DOUBLES)
    return _packed(layout, 'MagneticField', HEADER_LE, *_stamp(t_ns), len(text), text,
                   *magnetic_field, *magnetic_field_covariance)


def joint_state_cdr(t_ns: int, name: Sequence[str], position: Sequence[float] = (),
                    velocity: Sequence[float] = (), effort: Sequence[float] = (),
                    frame_id: str = '') -> bytes:
    """A sensor_msgs/JointState."""
    layout, fixed = _joint_state_struct(frame_id, tuple(name), len(position), len(velocity),
                                        len(effort))
    values: list = [*_stamp(t_ns), *fixed]
    for seq in (position, velocity, effort):
        values.append(len(seq))
        values += [float(v) for v in seq]
    return _packed(layout, 'JointState', HEADER_LE, *values)


@lru_cache(maxsize=64)
def _joint_state_struct(frame_id: str, name: tuple[str, ...], positions: int, velocities: int,
                        efforts: int) -> tuple[struct.Struct, tuple]:
    """A JointState's layout for its frame, names and sequence lengths (the same for every
    motor command: built once), and the values it starts with after the stamp: the frame's
    and the names' lengths and bytes."""
    parts, head, end = _header_and_names(frame_id, name)
    for count in (positions, velocities, efforts):
        pad = _pad(end, 4)
        parts.append(f'{pad}xI')
        end += pad + 4
        if count:
            pad = _pad(end, 8)
            parts.append(f'{pad}x{count}d')
            end += pad + 8 * count
    return struct.Struct('<4s' + ''.join(parts)), tuple(head)


def _header_and_names(frame_id: str,
                      names: tuple[str, ...]) -> tuple[list[str], list, int]:
    """A header followed by a sequence of joint names (JointState, the trajectories): the
    struct formats, the values after the stamp (the frame's and each name's length and bytes)
    and the offset after them."""
    fmt, end, text = _header_format(frame_id)
    parts = [fmt]
    head: list = [len(text), text]
    pad = _pad(end, 4)
    parts.append(f'{pad}xI')
    head.append(len(names))
    end += pad + 4
    for entry in names:
        data = string_bytes(entry, 'joint name')
        pad = _pad(end, 4)
        parts.append(f'{pad}xI{len(data)}s')
        head += [len(data), data]
        end += pad + 4 + len(data)
    return parts, head, end


def multi_dof_trajectory_cdr(t_ns: int, joint_names: Sequence[str],
                             points: Sequence[TrajectoryPointData],
                             frame_id: str = '') -> bytes:
    """A trajectory_msgs/MultiDOFJointTrajectory (a point's time from start: a Duration,
    ValueError outside its int32 seconds as for a stamp)."""
    shapes = tuple((len(p.transforms), len(p.velocities), len(p.accelerations))
                   for p in points)
    layout, fixed = _trajectory_struct(frame_id, tuple(joint_names), shapes)
    values: list = [*_stamp(t_ns), *fixed, len(points)]
    for point in points:
        for elements, size in ((point.transforms, TRANSFORM_DOUBLES),
                               (point.velocities, TWIST_DOUBLES),
                               (point.accelerations, TWIST_DOUBLES)):
            values.append(len(elements))
            for element in elements:
                if len(element) != size:
                    raise ValueError(f'MultiDOFJointTrajectory: {len(element)} numbers where '
                                     f'a {"Transform" if size == TRANSFORM_DOUBLES else "Twist"}'
                                     f' has {size}')
                values += element
        values += _stamp(point.time_from_start_ns)
    return _packed(layout, 'MultiDOFJointTrajectory', HEADER_LE, *values)


@lru_cache(maxsize=64)
def _trajectory_struct(frame_id: str, joint_names: tuple[str, ...],
                       shapes: tuple[tuple[int, int, int], ...]) -> tuple[struct.Struct, tuple]:
    """A MultiDOFJointTrajectory's layout for its frame, joint names and points (each point's
    transforms, velocities and accelerations: the same for every setpoint, built once), and
    the values it starts with after the stamp."""
    parts, head, end = _header_and_names(frame_id, joint_names)
    pad = _pad(end, 4)
    parts.append(f'{pad}xI')
    end += pad + 4
    for shape in shapes:
        for count, size in zip(shape, (TRANSFORM_DOUBLES, TWIST_DOUBLES, TWIST_DOUBLES),
                               strict=True):
            pad = _pad(end, 4)
            parts.append(f'{pad}xI')
            end += pad + 4
            if count:
                pad = _pad(end, 8)
                parts.append(f'{pad}x{count * size}d')
                end += pad + 8 * count * size
        pad = _pad(end, 4)
        parts.append(f'{pad}xiI')
        end += pad + 8
    return struct.Struct('<4s' + ''.join(parts)), tuple(head)


class _Reader:
    """A cursor over CDR bytes (offsets from the end of the encapsulation header)."""

    __slots__ = ('data', 'order', 'offset', 'what')

    def __init__(self, data: bytes, what: str) -> None:
        if len(data) < 4:
            raise ValueError(f'{what}: {len(data)} bytes hold no CDR header')
        if data[0] != 0 or data[1] not in (0, 1):
            raise ValueError(f'{what}: not plain CDR (encapsulation {bytes(data[:2]).hex()})')
        self.data, self.what = data, what
        self.order = '<' if data[1] == 1 else '>'
        self.offset = 0

    def take(self, fmt: str, size: int, align: int) -> tuple:
        self.offset += _pad(self.offset, align)
        start = 4 + self.offset
        if start + size > len(self.data):
            raise ValueError(f'{self.what}: {len(self.data)} bytes end inside a field at byte '
                             f'{start}')
        self.offset += size
        return struct.unpack_from(self.order + fmt, self.data, start)

    def uint32(self) -> int:
        return self.take('I', 4, 4)[0]

    def string(self) -> str:
        length = self.uint32()
        if length == 0:
            return ''  # some writers send no NUL for an empty string
        (raw,) = self.take(f'{length}s', length, 1)
        if raw[-1:] != b'\x00':
            raise ValueError(f'{self.what}: a string of {length} bytes has no NUL')
        try:
            return raw[:-1].decode()
        except UnicodeDecodeError as exc:
            raise ValueError(f'{self.what}: a string is not UTF-8 ({exc})') from None

    def count(self) -> int:
        n = self.uint32()
        if 4 + self.offset + n > len(self.data) + 1:  # every element takes a byte at least
            raise ValueError(f'{self.what}: a sequence of {n} elements in '
                             f'{len(self.data)} bytes')
        return n

    def doubles(self, n: int) -> tuple[float, ...]:
        return self.take(f'{n}d', 8 * n, 8) if n else ()

    def stamp(self) -> int:
        """A builtin_interfaces/Time [ns]; ValueError when its nanosec is not below a second
        (every writer normalizes: 2**32 - 1 ns past the last int32 second is no time)."""
        sec, nanosec = self.take('iI', 8, 4)
        if nanosec >= NS_PER_S:
            raise ValueError(f'{self.what}: a stamp of {nanosec} nanoseconds (must be below '
                             '1e9)')
        return sec * NS_PER_S + nanosec

    def header(self) -> tuple[int, str]:
        return self.stamp(), self.string()

    def elements(self, size: int) -> tuple[tuple[float, ...], ...]:
        """A sequence of messages of ``size`` doubles each (Transforms, Twists)."""
        n = self.count()
        values = self.doubles(n * size)
        return tuple(values[i:i + size] for i in range(0, n * size, size))


def decode_stamp(data: bytes) -> int:
    """The time [ns] of a serialized message whose first field is a builtin_interfaces/Time:
    a rosgraph_msgs/Clock, or any message with a std_msgs/Header (a node taking a fast
    stream raw reads every stamp and decodes only the messages it uses)."""
    return _Reader(data, 'stamp').stamp()


@lru_cache(maxsize=64)
def _tail_struct(order: str, start: int, doubles: int) -> struct.Struct:
    """``doubles`` doubles aligned to 8 after byte ``start`` (counted from the header's end)."""
    return struct.Struct(f'{order}{_pad(start, 8)}x{doubles}d')


def _fixed_tail(data: bytes, what: str, strings: int,
                doubles: int) -> tuple[int, tuple[str, ...], tuple[float, ...]]:
    """The stamp, the header's frame and ``strings`` more strings, then ``doubles`` doubles:
    a message laid out so (Imu, Odometry). The strings are read with the general reader, the
    doubles with one cached struct."""
    reader = _Reader(data, what)
    stamp, frame = reader.header()
    texts = (frame, *(reader.string() for _ in range(strings)))
    tail = _tail_struct(reader.order, reader.offset, doubles)
    if 4 + reader.offset + tail.size > len(data):
        raise ValueError(f'{what}: {len(data)} bytes end inside its {doubles} numbers')
    return stamp, texts, tail.unpack_from(data, 4 + reader.offset)


def decode_imu(data: bytes) -> ImuData:
    """The fields of a serialized sensor_msgs/Imu."""
    stamp, (frame,), v = _fixed_tail(data, 'Imu', 0, IMU_DOUBLES)
    return ImuData(stamp, frame, v[0:4], v[4:13], v[13:16], v[16:25], v[25:28], v[28:37])


def decode_odometry(data: bytes) -> OdometryData:
    """The fields of a serialized nav_msgs/Odometry."""
    stamp, (frame, child), v = _fixed_tail(data, 'Odometry', 1, ODOMETRY_DOUBLES)
    return OdometryData(stamp, frame, child, v[0:3], v[3:7], v[7:43], v[43:46], v[46:49],
                        v[49:85])


def decode_fluid_pressure(data: bytes) -> FluidPressureData:
    """The fields of a serialized sensor_msgs/FluidPressure."""
    stamp, (frame,), v = _fixed_tail(data, 'FluidPressure', 0, FLUID_PRESSURE_DOUBLES)
    return FluidPressureData(stamp, frame, v[0], v[1])


def decode_magnetic_field(data: bytes) -> MagneticFieldData:
    """The fields of a serialized sensor_msgs/MagneticField."""
    stamp, (frame,), v = _fixed_tail(data, 'MagneticField', 0, MAGNETIC_FIELD_DOUBLES)
    return MagneticFieldData(stamp, frame, v[0:3], v[3:12])


#: The frame and names of the last JointState layout read, with the bytes they came from:
#: a stream of motor commands repeats them, and comparing bytes is cheaper than reading them.
_last_names: tuple[str, bytes, str, tuple[str, ...], int] | None = None


def decode_joint_state(data: bytes) -> JointStateData:
    """The fields of a serialized sensor_msgs/JointState."""
    global _last_names
    reader = _Reader(data, 'JointState')
    stamp = reader.stamp()
    last = _last_names
    if last is not None and last[0] == reader.order and \
            data[12:12 + len(last[1])] == last[1]:
        _, _, frame, names, reader.offset = last
    else:
        frame = reader.string()
        names = tuple(reader.string() for _ in range(reader.count()))
        _last_names = (reader.order, bytes(data[12:4 + reader.offset]), frame, names,
                       reader.offset)
    position, velocity, effort = (reader.doubles(reader.count()) for _ in range(3))
    return JointStateData(stamp, frame, names, position, velocity, effort)


def decode_multi_dof_trajectory(data: bytes) -> MultiDofTrajectoryData:
    """The fields of a serialized trajectory_msgs/MultiDOFJointTrajectory."""
    reader = _Reader(data, 'MultiDOFJointTrajectory')
    stamp, frame = reader.header()
    names = tuple(reader.string() for _ in range(reader.count()))
    points = []
    for _ in range(reader.count()):
        transforms = reader.elements(TRANSFORM_DOUBLES)
        velocities = reader.elements(TWIST_DOUBLES)
        accelerations = reader.elements(TWIST_DOUBLES)
        points.append(TrajectoryPointData(transforms, velocities, accelerations,
                                          reader.stamp()))
    return MultiDofTrajectoryData(stamp, frame, names, tuple(points))

"""Input fuzzing of every message conversion (issue 9, point 3): NaN, infinities, huge
numbers, empty and wrongly shaped arrays, wrong frames, stamps out of range, random bytes and
valid bytes with one mutation into every decoder; numbers no double holds (10**400) and frame
ids with a NUL character into every builder (issue 19, point 4).

Builders either return a message that reads back as what went in, or raise ValueError; decoders
return fields (values unchecked: NaN passes, the consumers check finiteness) or raise
ValueError naming the message; the readers of message objects give arrays or ValueError; none
raises anything else (struct.error, AssertionError from a rosidl setter, IndexError, numpy's
reshape errors are ValueErrors). Budget and seed: ``fuzzing.FUZZ``.
"""
from __future__ import annotations

import math
from fractions import Fraction
from typing import Any

import numpy as np
import pytest
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Transform, Twist
from hypothesis import assume, event, given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import FluidPressure, Imu, JointState, PointCloud2, PointField
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint
from visualization_msgs.msg import MarkerArray

from fuzzing import FRAMES, FUZZ, HOSTILE_FLOATS, NASTY_FLOATS, mutated_bytes
from quad_common.ros import cdr
from quad_common.ros.conversions import (
    ROTOR_NAMES,
    all_finite,
    cloud_msg,
    cloud_points,
    decode_odometry,
    duration_msg,
    has_estimate,
    imu_bytes,
    imu_msg,
    motor_command_arrays,
    motor_command_bytes,
    motor_command_msg,
    no_estimate_bytes,
    odometry_arrays,
    odometry_bytes,
    path_msg,
    path_points,
    pose_point,
    pose_stamped_msg,
    time_msg,
    time_ns,
)
from quad_common.world import World
from quad_control.cascade import Setpoint
from quad_control.conversions import setpoint_from_msg, setpoint_hold_ns, setpoint_msg
from quad_sim.conversions import (
    fluid_pressure_bytes,
    fluid_pressure_msg,
    gps_velocity_msg,
    magnetic_field_msg,
    navsatfix_msg,
    world_markers,
)

NS = 10**9
#: builtin_interfaces/Time's range: int32 seconds, nanoseconds below a second.
STAMP_MIN, STAMP_MAX = -(2**31) * NS, 2**31 * NS - 1
GOOD_STAMPS = st.integers(0, STAMP_MAX)
#: Stamps in range, at and past its ends, and numbers that are no stamp at all.
HOSTILE_STAMPS = st.one_of(
    GOOD_STAMPS, st.integers(STAMP_MIN, -1),
    st.sampled_from([STAMP_MAX + 1, STAMP_MIN - 1, 2**63, -(2**63), 2**64, 10**30]),
    st.integers(), st.sampled_from(NASTY_FLOATS))
#: Numbers no double holds: converting one to float overflows (an int of 2**1024 or more, a
#: fraction of such). A message must refuse them, not carry something else (rosidl
#: serializes such an int in a float field as 0).
OVERFLOWING = st.one_of(
    st.sampled_from([10**400, -(10**400), 2**1024, Fraction(10**400, 3)]),
    st.integers(2**1024, 2**1100), st.integers(-(2**1100), -(2**1024)))
#: Numbers a double holds, as a caller may pass them: hostile doubles, integers (rounded).
NUMBERS = st.one_of(HOSTILE_FLOATS, st.integers(-(2**80), 2**80))
#: Numbers a caller may pass: those and the ones no double holds.
CALLER_NUMBERS = st.one_of(NUMBERS, OVERFLOWING)
#: Frame ids with a NUL character inside (no CDR string carries one: it ends there).
NUL_FRAMES = st.builds(lambda a, b: f'{a}\x00{b}', FRAMES, FRAMES)


def vector(n: int) -> st.SearchStrategy:
    """An array of ``n`` hostile doubles, or of a wrong length (empty included)."""
    return st.one_of(st.lists(HOSTILE_FLOATS, min_size=n, max_size=n),
                     st.lists(HOSTILE_FLOATS, max_size=n + 2))


def exactly(n: int) -> st.SearchStrategy:
    """An array of ``n`` hostile doubles."""
    return st.lists(HOSTILE_FLOATS, min_size=n, max_size=n)


def wrong_length(n: int) -> st.SearchStrategy:
    """Arrays that are not ``n`` numbers: too short or long, empty, ragged, not numbers."""
    return st.one_of(st.lists(HOSTILE_FLOATS, max_size=n + 2).filter(lambda v: len(v) != n),
                     st.sampled_from([[], [[1.0, 2.0], [3.0]], ['a'] * n, [10**400] * n]))


def break_one(data, args: dict, lengths: dict[str, int]) -> str | None:
    """Give one of ``args`` (or none) a wrong shape; returns its name."""
    which = None
    if data.draw(st.booleans(), label='a wrong shape'):
        which = data.draw(st.sampled_from(sorted(lengths)), label='which')
        args[which] = data.draw(wrong_length(lengths[which]), label=which)
    return which


def number_vector(n: int) -> st.SearchStrategy:
    """An array of ``n`` numbers a double holds (``NUMBERS``), or of a wrong length."""
    return st.one_of(st.lists(NUMBERS, min_size=n, max_size=n),
                     st.lists(NUMBERS, max_size=n + 2))


def spoiled(data, args: dict[str, Any], frame: str) -> tuple[dict[str, Any], str]:
    """``args`` and ``frame``, or (half the time) with one of them spoiled: a number no double
    holds in one argument (anywhere in an array), or a NUL in the frame id."""
    if not data.draw(st.booleans(), label='spoil one'):
        return args, frame
    which = data.draw(st.sampled_from(['frame_id', *args]), label='spoiled')
    if which == 'frame_id':
        return args, data.draw(NUL_FRAMES, label='frame_id')
    number, value = data.draw(OVERFLOWING, label=which), args[which]
    if np.ndim(value) == 0:
        return {**args, which: number}, frame
    value = list(value) or [0.0]
    value[data.draw(st.integers(0, len(value) - 1), label='index')] = number
    return {**args, which: value}, frame


def overflows(value: Any) -> bool:
    """Whether ``value`` (a number or an array) holds a number no double holds."""
    try:
        np.asarray(value, dtype=float)
    except OverflowError:
        return True
    return False


def same(a, b) -> bool:
    """Equal doubles, NaN equal to NaN."""
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return a.shape == b.shape and bool(np.all((a == b) | (np.isnan(a) & np.isnan(b))))


def valid_stamp(t_ns) -> bool:
    """Whether a builder takes this as a stamp: an integer in builtin_interfaces/Time's range
    (a finite float is taken as its integer part)."""
    return (isinstance(t_ns, int) or math.isfinite(t_ns)) and STAMP_MIN <= int(t_ns) <= STAMP_MAX


def refused_for(what: str, bad: set[str], call, *args, **kwargs):
    """``call(*args)`` when ``bad`` (the names of the arguments a message cannot carry) is
    empty; a ValueError whose message begins with one of their names otherwise. None when it
    raised; anything else fails the property."""
    try:
        result = call(*args, **kwargs)
    except ValueError as exc:
        event(f'{what}: refused')
        assert any(str(exc).startswith(f'{name} ') for name in bad), (bad, str(exc))
        return None
    event(f'{what}: built')
    assert not bad, f'{what} built a message of bad {", ".join(sorted(bad))}'
    return result


def expect(what: str, call, *args, **kwargs):
    """``call(*args)``, or None when it raised ValueError (the documented refusal); any
    other exception fails the property."""
    try:
        result = call(*args, **kwargs)
    except ValueError as exc:
        assert str(exc), f'{what}: a ValueError without a message'
        event(f'{what}: refused')
        return None
    event(f'{what}: built')
    return result


# -- stamps ---------------------------------------------------------------------------------
@FUZZ
@given(HOSTILE_STAMPS)
def test_stamps_round_trip_or_are_refused(t_ns):
    for build in (time_msg, duration_msg):
        msg = expect(build.__name__, build, t_ns)
        if msg is None:
            assert not valid_stamp(t_ns), f'{t_ns!r} is a valid stamp'
            continue
        assert valid_stamp(t_ns) and time_ns(msg) == int(t_ns)
    data = expect('clock_cdr', cdr.clock_cdr, t_ns)
    if data is not None:
        assert valid_stamp(t_ns) and cdr.decode_stamp(data) == int(t_ns)
    else:
        assert not valid_stamp(t_ns)


# -- Odometry -------------------------------------------------------------------------------
COVARIANCES = st.one_of(st.none(), exactly(36),
                        st.lists(st.lists(HOSTILE_FLOATS, min_size=6, max_size=6),
                                 min_size=6, max_size=6))


#: Orientations: mostly ones a rotation takes (a vector is rotated by it), some hostile.
QUATERNIONS = st.one_of(
    st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4).map(lambda q: [*q[:3], q[3] + 2]),
    st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3).map(lambda q: [*q, 1e3]),
    exactly(4))
ODOMETRY_LENGTHS = {'p_W': 3, 'q_WB': 4, 'v_W': 3, 'omega_B': 3, 'pose_cov': 36,
                    'twist_cov': 36}


@FUZZ
@given(HOSTILE_STAMPS, exactly(3), QUATERNIONS, exactly(3), exactly(3), COVARIANCES,
       COVARIANCES, FRAMES, FRAMES, st.data())
def test_odometry_bytes_read_back_or_are_refused(t_ns, p, q, v, w, pose_cov, twist_cov,
                                                 frame, child, data):
    args = dict(p_W=p, q_WB=q, v_W=v, omega_B=w, pose_cov=pose_cov, twist_cov=twist_cov)
    broken = break_one(data, args, ODOMETRY_LENGTHS)
    try:
        raw = odometry_bytes(t_ns, **args, frame_id=frame, child_frame_id=child)
    except ValueError as exc:
        event('refused')
        with np.errstate(over='ignore'):
            rotatable = all_finite(q) and 1e-12 < np.linalg.norm(q) < 1e154  # rotation_rows
        assert (broken or not valid_stamp(t_ns) or '\x00' in frame + child
                or not rotatable), str(exc)
        if broken:
            assert broken in str(exc) or 'q_WB' in str(exc), str(exc)
        return
    event('built')
    assert broken is None and valid_stamp(t_ns) and '\x00' not in frame + child
    p, q, v, w, pose_cov, twist_cov = args.values()
    data = raw
    back = cdr.decode_odometry(data)
    assert (back.stamp_ns, back.frame_id, back.child_frame_id) == (int(t_ns), frame, child)
    assert same(back.position, p) and same(back.orientation, q) and same(back.angular, w)
    assert same(back.pose_covariance, np.zeros(36) if pose_cov is None else pose_cov)
    msg = deserialize_message(data, Odometry)  # what any other ROS node reads
    assert (msg.header.frame_id, msg.child_frame_id) == (frame, child)
    assert same(msg.twist.covariance, back.twist_covariance)
    arrays = odometry_arrays(data)
    assert arrays['pose_cov'].shape == (6, 6) and arrays['v_W'].shape == (3,)
    assert has_estimate(data) == (back.pose_covariance[0] != -1.0)


@FUZZ
@given(HOSTILE_STAMPS, FRAMES, FRAMES)
def test_no_estimate_reads_as_no_estimate_or_is_refused(t_ns, frame, child):
    data = expect('no_estimate_bytes', no_estimate_bytes, t_ns, frame, child)
    if data is not None:
        assert not has_estimate(data) and cdr.decode_odometry(data).stamp_ns == int(t_ns)


def valid_messages() -> dict[str, bytes]:
    return {
        'Odometry': odometry_bytes(5 * NS + 3, [1, 2, 3], [0, 0, 0, 1], [4, 5, 6], [7, 8, 9],
                                   np.eye(6), np.eye(6)),
        'Imu': imu_bytes(7, [0, 0, 9.8], [0.1, 0.2, 0.3], [1, 1, 1], [2, 2, 2]),
        'JointState': motor_command_bytes(9, [1, 2, 3, 4]),
        'JointStateOther': cdr.joint_state_cdr(11, ['a', 'bb'], [1.0], [], [2.0, 3.0], 'f'),
        'Clock': cdr.clock_cdr(13),
        'FluidPressure': fluid_pressure_bytes(15, 101_325.0, 1.44),
    }


DECODERS = {'Odometry': (cdr.decode_odometry, Odometry), 'Imu': (cdr.decode_imu, Imu),
            'JointState': (cdr.decode_joint_state, JointState),
            'JointStateOther': (cdr.decode_joint_state, JointState),
            'Clock': (cdr.decode_stamp, None),
            'FluidPressure': (cdr.decode_fluid_pressure, FluidPressure)}


@FUZZ
@given(st.sampled_from(sorted(DECODERS)), st.data())
def test_mutated_bytes_decode_as_rclpy_reads_them_or_raise_value_error(kind, data):
    raw = data.draw(mutated_bytes(valid_messages()[kind]))
    decode, cls = DECODERS[kind]
    fields = expect(f'decode {kind}', decode, raw)
    if fields is None or cls is None:
        return
    try:
        msg = deserialize_message(raw, cls)
    except RuntimeError:  # rclpy refuses what this decoder reads (trailing bytes, say)
        event(f'decode {kind}: rclpy refused')
        return
    assert fields.stamp_ns == time_ns(msg.header.stamp)
    assert fields.frame_id == msg.header.frame_id or '\x00' in fields.frame_id
    if kind == 'Odometry':
        assert same(fields.pose_covariance, msg.pose.covariance)
        assert same(fields.twist_covariance, msg.twist.covariance)
        odometry_arrays(raw)  # never raises: a bad orientation gives a NaN v_W
        has_estimate(raw)
    elif kind == 'Imu':
        assert same(fields.linear_acceleration_covariance, msg.linear_acceleration_covariance)
    elif kind == 'FluidPressure':
        assert same([fields.fluid_pressure, fields.variance], [msg.fluid_pressure, msg.variance])
    else:
        assert same(fields.effort, msg.effort) and same(fields.position, msg.position)
        assert len(fields.name) == len(msg.name)
        expect('motor_command_arrays', motor_command_arrays, raw)


@FUZZ
@given(st.binary(max_size=200))
def test_random_bytes_into_every_reader_are_fields_or_a_value_error(raw):
    for what, decode in (('decode_odometry', decode_odometry), ('has_estimate', has_estimate),
                         ('odometry_arrays', odometry_arrays), ('decode_imu', cdr.decode_imu),
                         ('motor_command_arrays', motor_command_arrays),
                         ('decode_stamp', cdr.decode_stamp),
                         ('decode_fluid_pressure', cdr.decode_fluid_pressure)):
        expect(what, decode, raw)


@FUZZ
@given(st.builds(cdr.OdometryData, HOSTILE_STAMPS, FRAMES, FRAMES, *[
    st.lists(HOSTILE_FLOATS, max_size=n + 1).map(tuple) for n in (3, 4, 36, 3, 3, 36)]))
def test_decoded_odometry_of_any_shape_gives_arrays_or_a_value_error(data):
    arrays = expect('odometry_arrays', odometry_arrays, data)
    if arrays is not None:
        assert arrays['pose_cov'].shape == arrays['twist_cov'].shape == (6, 6)
        assert arrays['v_W'].shape == (3,)


def odometry_object(p, q, v, w, cov) -> Odometry:
    msg = Odometry()
    pose, twist = msg.pose.pose, msg.twist.twist
    pose.position.x, pose.position.y, pose.position.z = p
    o = pose.orientation
    o.x, o.y, o.z, o.w = q
    twist.linear.x, twist.linear.y, twist.linear.z = v
    twist.angular.x, twist.angular.y, twist.angular.z = w
    msg.pose.covariance = cov
    return msg


@FUZZ
@given(st.builds(odometry_object, *(st.lists(HOSTILE_FLOATS, min_size=n, max_size=n)
                                    for n in (3, 4, 3, 3, 36))))
def test_odometry_objects_with_hostile_values_give_arrays(msg):
    arrays = odometry_arrays(msg)
    assert has_estimate(msg) == (msg.pose.covariance[0] != -1.0)
    assert same(arrays['p_W'], [msg.pose.pose.position.x, msg.pose.pose.position.y,
                                msg.pose.pose.position.z])
    if not all_finite(arrays['q_WB']):
        assert not all_finite(arrays['v_W'])


# -- Imu ------------------------------------------------------------------------------------
IMU_LENGTHS = {'accel_B': 3, 'gyro_B': 3, 'accel_var': 3, 'gyro_var': 3, 'q_WB': 4}


@FUZZ
@given(HOSTILE_STAMPS, exactly(3), exactly(3), st.one_of(st.none(), exactly(3)),
       st.one_of(st.none(), exactly(3)), st.one_of(st.none(), exactly(4)), FRAMES, st.data())
def test_imu_bytes_read_back_or_are_refused(t_ns, accel, gyro, accel_var, gyro_var, q, frame,
                                            draw):
    args = dict(accel_B=accel, gyro_B=gyro, accel_var=accel_var, gyro_var=gyro_var, q_WB=q)
    broken = break_one(draw, args, IMU_LENGTHS)
    try:
        data = imu_bytes(t_ns, **args, frame_id=frame)
    except ValueError as exc:
        event('refused')
        assert broken or not valid_stamp(t_ns) or '\x00' in frame, str(exc)
        if broken:
            assert broken in str(exc), str(exc)
        return
    event('built')
    assert broken is None
    back = cdr.decode_imu(data)
    assert (back.stamp_ns, back.frame_id) == (int(t_ns), frame)
    assert same(back.linear_acceleration, accel) and same(back.angular_velocity, gyro)
    if accel_var is not None:
        assert same(np.diag(np.reshape(back.linear_acceleration_covariance, (3, 3))),
                    accel_var)
    assert back.orientation_covariance[0] == (-1.0 if q is None else 0.0)
    msg = imu_msg(t_ns, accel, gyro, accel_var, gyro_var, q, frame)
    assert same(msg.angular_velocity_covariance, back.angular_velocity_covariance)


# -- motor commands -------------------------------------------------------------------------
@FUZZ
@given(HOSTILE_STAMPS, st.one_of(exactly(4), wrong_length(4)))
def test_motor_commands_read_back_or_are_refused(t_ns, thrusts):
    data = expect('motor_command_bytes', motor_command_bytes, t_ns, thrusts)
    if data is None:
        assert not valid_stamp(t_ns) or len(thrusts) != 4 or not all(
            isinstance(v, float) for v in thrusts)
        return
    assert same(motor_command_arrays(data), thrusts)
    assert same(motor_command_arrays(motor_command_msg(t_ns, thrusts)), thrusts)


ROTOR_LIKE = st.one_of(st.sampled_from(list(ROTOR_NAMES)), FRAMES)


@FUZZ
@given(st.lists(ROTOR_LIKE, max_size=6), st.lists(HOSTILE_FLOATS, max_size=6),
       st.booleans())
def test_any_joint_state_gives_four_thrusts_in_rotor_order_or_a_value_error(names, effort,
                                                                            as_bytes):
    msg = JointState(name=names, effort=effort)
    source = serialize_message(msg) if as_bytes else msg
    thrusts = expect('motor_command_arrays', motor_command_arrays, source)
    if thrusts is None:
        return
    assert thrusts.shape == (4,)
    if names:
        index = {n: i for i, n in enumerate(names)}
        assert same(thrusts, [effort[index[n]] for n in ROTOR_NAMES])
    else:
        assert same(thrusts, effort)


@FUZZ
@given(HOSTILE_STAMPS, st.lists(FRAMES, max_size=4), vector(2), vector(2), vector(4), FRAMES)
def test_joint_state_cdr_reads_back_or_is_refused(t_ns, names, position, velocity, effort,
                                                  frame):
    data = expect('joint_state_cdr', cdr.joint_state_cdr, t_ns, names, position, velocity,
                  effort, frame)
    if data is None:
        return
    back = cdr.decode_joint_state(data)
    assert back.name == tuple(names) and back.frame_id == frame
    assert same(back.position, position) and same(back.effort, effort)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == names and same(msg.velocity, velocity)


# -- point clouds ---------------------------------------------------------------------------
POINTS = st.one_of(
    st.lists(st.lists(HOSTILE_FLOATS, min_size=3, max_size=3), max_size=5),
    st.lists(HOSTILE_FLOATS, max_size=8),  # flat: a multiple of three or not
    st.lists(st.lists(HOSTILE_FLOATS, max_size=4), max_size=3))


@FUZZ
@given(HOSTILE_STAMPS, POINTS, FRAMES)
def test_clouds_read_back_as_float32_or_are_refused(t_ns, points, frame):
    try:
        shaped = np.asarray(points, dtype=float)
    except ValueError:  # ragged: numpy itself refuses
        shaped = None
    msg = expect('cloud_msg', cloud_msg, t_ns, points, frame)
    if msg is None:
        return
    assert shaped is not None and shaped.size % 3 == 0
    with np.errstate(over='ignore'):
        as_float32 = shaped.reshape(-1, 3).astype(np.float32)
    back = cloud_points(msg)
    assert same(back, as_float32.astype(np.float64))
    assert msg.is_dense == bool(np.isfinite(as_float32).all())
    assert msg.header.frame_id == frame and time_ns(msg.header.stamp) == int(t_ns)


FIELDS = st.lists(st.builds(PointField, name=st.sampled_from(['x', 'y', 'z', 'w', '']),
                            offset=st.one_of(st.integers(0, 24), st.just(2**32 - 1)),
                            datatype=st.sampled_from([PointField.FLOAT32, PointField.FLOAT64,
                                                      PointField.UINT8, 0, 9]),
                            count=st.integers(0, 2)), max_size=5)
UINT32 = st.one_of(st.integers(0, 24), st.sampled_from([2**31, 2**32 - 1]))


@FUZZ
@given(FIELDS, UINT32, UINT32, UINT32, st.booleans(), st.binary(max_size=120), st.data())
def test_any_point_cloud_gives_points_or_a_value_error(fields, width, height, point_step,
                                                       bigendian, data, draw):
    if draw.draw(st.booleans(), label='xyz at 0, 4, 8'):
        fields = [*fields, *(PointField(name=n, offset=4 * i, datatype=PointField.FLOAT32,
                                        count=1) for i, n in enumerate('xyz'))]
    msg = PointCloud2(fields=fields, width=width, height=height, point_step=point_step,
                      row_step=width * point_step % 2**32, is_bigendian=bigendian, data=data)
    points = expect('cloud_points', cloud_points, msg)
    if points is not None:
        assert points.shape == (width * height, 3) and points.dtype == np.float64


# -- poses and paths ------------------------------------------------------------------------
@FUZZ
@given(HOSTILE_STAMPS, vector(3), HOSTILE_FLOATS, FRAMES, st.data())
def test_poses_read_back_or_are_refused(t_ns, p, yaw, frame, data):
    values, frame = spoiled(data, {'p_W': p, 'yaw_rad': yaw}, frame)
    p, yaw = values.values()
    msg = expect('pose_stamped_msg', pose_stamped_msg, t_ns, p, yaw, frame)
    if msg is None:
        assert (not valid_stamp(t_ns) or len(p) != 3 or overflows(p) or overflows(yaw)
                or not math.isfinite(yaw) or '\x00' in frame)
        return
    assert same(pose_point(msg), p) and msg.header.frame_id == frame
    o = msg.pose.orientation
    assert math.isfinite(yaw) and all_finite([o.x, o.y, o.z, o.w])


@FUZZ
@given(HOSTILE_STAMPS, POINTS, FRAMES)
def test_paths_read_back_or_are_refused(t_ns, points, frame):
    msg = expect('path_msg', path_msg, t_ns, points, frame)
    if msg is None:
        return
    assert same(path_points(msg), np.asarray(points, dtype=float).reshape(-1, 3))
    assert path_points(Path()).shape == (0, 3)


# -- setpoints ------------------------------------------------------------------------------
FINITE = st.floats(-1e6, 1e6)


@FUZZ
@given(GOOD_STAMPS, st.lists(FINITE, min_size=9, max_size=9), st.floats(-10.0, 10.0),
       st.one_of(st.just(0), st.integers(1, 10**9)))
def test_finite_setpoints_round_trip(t_ns, values, yaw, hold_ns):
    setpoint = Setpoint(np.array(values[0:3]), np.array(values[3:6]), np.array(values[6:9]),
                        yaw)
    msg = setpoint_msg(t_ns, setpoint, hold_ns=hold_ns)
    stamp, back = setpoint_from_msg(msg)
    assert stamp == t_ns and setpoint_hold_ns(msg) == hold_ns
    np.testing.assert_allclose(back.p_W, setpoint.p_W)
    np.testing.assert_allclose(back.v_W, setpoint.v_W)
    np.testing.assert_allclose(back.a_W, setpoint.a_W)
    assert abs(math.remainder(back.yaw_rad - yaw, 2 * math.pi)) < 1e-9


@pytest.mark.filterwarnings('ignore::RuntimeWarning')  # Setpoint.at of 1e308s overflows
@FUZZ
@given(HOSTILE_STAMPS, vector(3), vector(3), vector(3), HOSTILE_FLOATS, FRAMES,
       HOSTILE_STAMPS)
def test_hostile_setpoints_build_or_are_refused(t_ns, p, v, a, yaw, frame, hold_ns):
    setpoint = Setpoint(np.array(p), np.array(v), np.array(a), yaw)
    msg = expect('setpoint_msg', setpoint_msg, t_ns, setpoint, frame, hold_ns)
    if msg is not None:
        assert time_ns(msg.header.stamp) == int(t_ns)


def transform(values) -> Transform:
    out = Transform()
    t, r = out.translation, out.rotation
    t.x, t.y, t.z, r.x, r.y, r.z, r.w = values
    return out


def twist(values) -> Twist:
    out = Twist()
    out.linear.x, out.linear.y, out.linear.z = values
    return out


POINT = st.builds(
    MultiDOFJointTrajectoryPoint,
    transforms=st.lists(st.lists(HOSTILE_FLOATS, min_size=7, max_size=7).map(transform),
                        max_size=2),
    velocities=st.lists(st.lists(HOSTILE_FLOATS, min_size=3, max_size=3).map(twist),
                        max_size=2),
    accelerations=st.lists(st.lists(HOSTILE_FLOATS, min_size=3, max_size=3).map(twist),
                           max_size=2),
    time_from_start=st.builds(Duration, sec=st.integers(-(2**31), 2**31 - 1),
                              nanosec=st.integers(0, 2**32 - 1)))


@FUZZ
@given(st.one_of(st.sampled_from(['map', '']), FRAMES), st.lists(POINT, max_size=3))
def test_any_setpoint_message_is_a_finite_setpoint_idle_or_a_value_error(frame, points):
    msg = MultiDOFJointTrajectory(points=points)
    msg.header.frame_id = frame
    result = expect('setpoint_from_msg', setpoint_from_msg, msg)
    hold = expect('setpoint_hold_ns', setpoint_hold_ns, msg)
    if hold is not None:
        assert hold >= 0
    if result is None:
        return
    assert frame in ('', 'map')
    _, setpoint = result
    if setpoint is None:
        assert not points or not points[0].transforms
        return
    assert all_finite(setpoint.p_W, setpoint.v_W, setpoint.a_W, setpoint.yaw_rad)
    assert -math.pi < setpoint.yaw_rad <= math.pi


@FUZZ
@given(st.lists(st.sampled_from([1e308, -1e308, 1e-300, 1e200, 0.0, 1.0, -1.0, 5e-324]),
                min_size=4, max_size=4))
def test_a_setpoint_heading_of_any_finite_quaternion_is_its_yaw_or_a_value_error(q):
    point = MultiDOFJointTrajectoryPoint(transforms=[transform([0.0, 0.0, 0.0, *q])])
    result = expect('setpoint_from_msg', setpoint_from_msg,
                    MultiDOFJointTrajectory(points=[point]))
    if result is None:
        assert max(abs(v) for v in q) < 1e-9
        return
    unit = np.array(q) / max(abs(v) for v in q)
    unit /= np.linalg.norm(unit)
    x, y, z, w = unit
    assume(abs(1.0 - 2.0 * (y * y + z * z)) + abs(2.0 * (x * y + w * z)) > 1e-9)  # defined
    expected = math.atan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
    assert abs(math.remainder(result[1].yaw_rad - expected, 2 * math.pi)) < 1e-9


# -- the finite-value check -----------------------------------------------------------------
@FUZZ
@given(st.lists(st.one_of(CALLER_NUMBERS, st.lists(CALLER_NUMBERS, max_size=4)), max_size=4))
def test_all_finite_says_whether_every_number_is_finite(values):
    expected = True
    for i, value in enumerate(values, 1):
        if overflows(value):  # not a double: refused, naming the argument
            with pytest.raises(ValueError, match=f'^all_finite: argument {i} holds a number '
                                                 'too large for a double'):
                all_finite(*values)
            return
        if not np.isfinite(np.asarray(value, dtype=float)).all():
            expected = False
            break
    assert all_finite(*values) == expected


# -- the simulator's sensor messages (quad_sim.conversions) -----------------------------------
@FUZZ
@given(GOOD_STAMPS, NUMBERS, NUMBERS, NUMBERS, number_vector(3), number_vector(3), FRAMES,
       st.data())
def test_sensor_messages_carry_hostile_values_or_are_refused_naming_why(t_ns, lat, lon, alt,
                                                                        v, var, frame, data):
    values, frame = spoiled(data, dict(lat=lat, lon=lon, alt=alt, v=v, var=var), frame)
    lat, lon, alt, v, var = values.values()

    def bad(**named) -> set[str]:
        """The arguments a message cannot carry."""
        out = {name for name, value in named.items()
               if overflows(value) or np.ndim(value) and len(value) != 3}
        return out | ({'frame_id'} if '\x00' in frame else set())

    fix = refused_for('navsatfix_msg', bad(lat_deg=lat, lon_deg=lon, alt_m=alt,
                                           variance_enu=var),
                      navsatfix_msg, t_ns, lat, lon, alt, var, frame)
    if fix is not None:
        assert same([fix.latitude, fix.longitude, fix.altitude], [lat, lon, alt])
        assert same(np.diag(np.reshape(fix.position_covariance, (3, 3))), var)
        assert fix.header.frame_id == frame
    velocity = refused_for('gps_velocity_msg', bad(v_enu=v, variance=var),
                           gps_velocity_msg, t_ns, v, var, frame)
    if velocity is not None:
        lin = velocity.twist.twist.linear
        assert same([lin.x, lin.y, lin.z], v)
        assert same(np.diag(np.reshape(velocity.twist.covariance, (6, 6))), [*var, -1, -1, -1])
    field = refused_for('magnetic_field_msg', bad(field_B=v, variance=var),
                        magnetic_field_msg, t_ns, v, var, frame)
    if field is not None:
        f = field.magnetic_field
        assert same([f.x, f.y, f.z], v) and field.header.frame_id == frame
    pressure = refused_for('fluid_pressure_msg', bad(pressure_pa=lat, variance_pa2=alt),
                           fluid_pressure_msg, t_ns, lat, alt, frame)
    if pressure is not None:
        assert same([pressure.fluid_pressure, pressure.variance], [lat, alt])
        assert pressure.header.frame_id == frame


@FUZZ
@given(number_vector(4), FRAMES, st.data())
def test_world_markers_carry_the_colour_or_are_refused_naming_why(color, frame, data):
    world = World([[0.0, 0.0, 5.0], [20.0, 0.0, 10.0]], [[5.0, 5.0, 5.0], [4.0, 4.0, 10.0]])
    values, frame = spoiled(data, {'color': color}, frame)
    color = values['color']
    bad = ({'color'} if overflows(color) or len(color) != 4 else set()) | (
        {'frame_id'} if '\x00' in frame else set())
    markers = refused_for('world_markers', bad, world_markers, world, frame, NS, color)
    if markers is not None:
        markers = deserialize_message(serialize_message(markers), MarkerArray)  # the wire's
        assert [m.header.frame_id for m in markers.markers] == [frame, frame]
        c = markers.markers[0].color
        with np.errstate(over='ignore'):  # float32 fields: beyond their range, +-inf
            assert same([c.r, c.g, c.b, c.a], np.asarray(color, dtype=np.float32))


# -- every builder: a number no double holds, a frame with a NUL ------------------------------
#: Every message builder with valid arguments, by keyword.
BUILDERS = {
    'odometry_bytes': (odometry_bytes, dict(
        t_ns=NS, p_W=[1.0, 2.0, 3.0], q_WB=[0.0, 0.0, 0.0, 1.0], v_W=[4.0, 5.0, 6.0],
        omega_B=[0.1, 0.2, 0.3], pose_cov=np.eye(6), twist_cov=np.eye(6), frame_id='map',
        child_frame_id='base_link')),
    'no_estimate_bytes': (no_estimate_bytes, dict(t_ns=NS, frame_id='map',
                                                  child_frame_id='base_link')),
    'imu_bytes': (imu_bytes, dict(t_ns=NS, accel_B=[0.0, 0.0, 9.8], gyro_B=[0.1, 0.2, 0.3],
                                  accel_var=[1.0, 1.0, 1.0], gyro_var=[2.0, 2.0, 2.0],
                                  q_WB=[0.0, 0.0, 0.0, 1.0], frame_id='base_link')),
    'motor_command_bytes': (motor_command_bytes, dict(t_ns=NS, thrusts_n=[1.0, 2.0, 3.0, 4.0])),
    'cloud_msg': (cloud_msg, dict(t_ns=NS, points=[[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]],
                                  frame_id='map')),
    'pose_stamped_msg': (pose_stamped_msg, dict(t_ns=NS, p_W=[1.0, 2.0, 3.0], yaw_rad=0.5,
                                                frame_id='map')),
    'path_msg': (path_msg, dict(t_ns=NS, points_W=[[0.0, 0.0, 1.0], [3.0, 4.0, 1.0]],
                                frame_id='map')),
    'navsatfix_msg': (navsatfix_msg, dict(t_ns=NS, lat_deg=37.79, lon_deg=-122.4, alt_m=10.0,
                                          variance_enu=[1.0, 1.0, 4.0], frame_id='base_link')),
    'gps_velocity_msg': (gps_velocity_msg, dict(t_ns=NS, v_enu=[1.0, 2.0, 0.5],
                                                variance=[0.01, 0.01, 0.04], frame_id='map')),
    'magnetic_field_msg': (magnetic_field_msg, dict(t_ns=NS, field_B=[2e-5, 0.0, -4e-5],
                                                    variance=[1e-14] * 3,
                                                    frame_id='base_link')),
    'fluid_pressure_bytes': (fluid_pressure_bytes, dict(t_ns=NS, pressure_pa=101_325.0,
                                                        variance_pa2=1.44,
                                                        frame_id='base_link')),
    'world_markers': (world_markers, dict(
        world=World([[0.0, 0.0, 5.0]], [[5.0, 5.0, 5.0]]), frame_id='map', t_ns=NS,
        color=(0.6, 0.6, 0.65, 0.8))),
    'setpoint_msg': (lambda t_ns, p_W, v_W, a_W, yaw_rad, frame_id: setpoint_msg(
        t_ns, Setpoint(p_W, v_W, a_W, yaw_rad), frame_id), dict(
        t_ns=NS, p_W=[1.0, 2.0, 3.0], v_W=[0.5, 0.0, 0.0], a_W=[0.0, 0.0, 0.1], yaw_rad=0.3,
        frame_id='map')),
}


def numeric_arguments(name: str) -> list[str]:
    """The arguments of a builder that are numbers or arrays of numbers (not the stamp)."""
    return [k for k, v in BUILDERS[name][1].items()
            if k != 't_ns' and not isinstance(v, str | World)]


def frame_arguments(name: str) -> list[str]:
    return [k for k in BUILDERS[name][1] if k.endswith('frame_id')]


@pytest.mark.parametrize('name', sorted(BUILDERS))
def test_every_builder_builds_from_its_valid_arguments(name):
    build, args = BUILDERS[name]
    assert build(**args) is not None


@FUZZ
@given(st.sampled_from([n for n in sorted(BUILDERS) if numeric_arguments(n)]), OVERFLOWING,
       st.data())
def test_a_number_no_double_holds_is_refused_naming_its_argument(name, number, data):
    build, args = BUILDERS[name]
    args = dict(args)
    which = data.draw(st.sampled_from(numeric_arguments(name)), label='argument')
    if np.ndim(args[which]) == 0:
        args[which] = number
    else:
        values = np.ravel(args[which]).tolist()  # any shape of the right size is taken
        values[data.draw(st.integers(0, len(values) - 1), label='index')] = number
        args[which] = values
    with pytest.raises(ValueError) as refusal:
        build(**args)
    message = str(refusal.value)
    assert message.startswith(f'{which} ') and 'too large' in message, message


@FUZZ
@given(st.sampled_from([n for n in sorted(BUILDERS) if frame_arguments(n)]), NUL_FRAMES,
       st.data())
def test_a_frame_id_with_a_nul_is_refused_naming_it(name, frame, data):
    build, args = BUILDERS[name]
    which = data.draw(st.sampled_from(frame_arguments(name)), label='argument')
    with pytest.raises(ValueError) as refusal:
        build(**{**args, which: frame})
    message = str(refusal.value)
    assert message.startswith(f'{which} ') and 'holds a NUL character' in message, message

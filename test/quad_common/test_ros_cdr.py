"""quad_common.ros.cdr against rclpy's own serialization, both ways, for any values (property
tests with a fixed seed and budget), and what it says about malformed bytes."""
from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, MagneticField
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.ros import cdr
from quad_common.ros.conversions import (
    decode_odometry,
    has_estimate,
    imu_bytes,
    motor_command_arrays,
    motor_command_bytes,
    no_estimate_bytes,
    odometry_arrays,
    odometry_bytes,
    odometry_msg,
    time_msg,
)

PROPERTY = settings(max_examples=150, derandomize=True, deadline=None)
#: Any double, NaN and infinities included.
DOUBLES = st.floats(allow_nan=True, allow_infinity=True, width=64)
#: Frame ids and names: any text without NUL (a CDR string ends at one).
TEXT = st.text(st.characters(blacklist_characters='\x00', blacklist_categories=('Cs',)),
               max_size=12)
STAMPS = st.integers(min_value=0, max_value=2**31 * 10**9 - 1)


def same(a, b) -> bool:
    """Equal doubles, NaN equal to NaN."""
    a, b = tuple(a), tuple(b)
    return len(a) == len(b) and all(x == y or (math.isnan(x) and math.isnan(y))
                                    for x, y in zip(a, b, strict=True))


def vec(msg, fields: str) -> tuple[float, ...]:
    return tuple(getattr(msg, f) for f in fields)


@PROPERTY
@given(STAMPS, TEXT, TEXT, st.lists(DOUBLES, min_size=85, max_size=85))
def test_odometry_both_ways(stamp, frame, child, v):
    data = cdr.odometry_cdr(stamp, v[0:3], v[3:7], v[7:43], v[43:46], v[46:49], v[49:85],
                            frame, child)
    msg = deserialize_message(data, Odometry)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    assert (msg.header.frame_id, msg.child_frame_id) == (frame, child)
    pose, twist = msg.pose.pose, msg.twist.twist
    assert same(vec(pose.position, 'xyz') + vec(pose.orientation, 'xyzw'), v[0:7])
    assert same(msg.pose.covariance, v[7:43]) and same(msg.twist.covariance, v[49:85])
    assert same(vec(twist.linear, 'xyz') + vec(twist.angular, 'xyz'), v[43:49])
    back = cdr.decode_odometry(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id, back.child_frame_id) == (stamp, frame, child)
    assert same(back.position + back.orientation + back.pose_covariance + back.linear +
                back.angular + back.twist_covariance, v)


@PROPERTY
@given(STAMPS, TEXT, st.lists(DOUBLES, min_size=37, max_size=37))
def test_imu_both_ways(stamp, frame, v):
    data = cdr.imu_cdr(stamp, v[0:4], v[4:13], v[13:16], v[16:25], v[25:28], v[28:37], frame)
    msg = deserialize_message(data, Imu)
    assert msg.header.frame_id == frame
    assert same(vec(msg.orientation, 'xyzw'), v[0:4])
    assert same(msg.orientation_covariance, v[4:13])
    assert same(vec(msg.angular_velocity, 'xyz'), v[13:16])
    assert same(msg.angular_velocity_covariance, v[16:25])
    assert same(vec(msg.linear_acceleration, 'xyz'), v[25:28])
    assert same(msg.linear_acceleration_covariance, v[28:37])
    back = cdr.decode_imu(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id) == (stamp, frame)
    assert same(back.orientation + back.orientation_covariance + back.angular_velocity +
                back.angular_velocity_covariance + back.linear_acceleration +
                back.linear_acceleration_covariance, v)


@PROPERTY
@given(STAMPS, TEXT, st.lists(TEXT, max_size=5), st.lists(DOUBLES, max_size=5),
       st.lists(DOUBLES, max_size=5), st.lists(DOUBLES, max_size=5))
def test_joint_state_both_ways(stamp, frame, names, position, velocity, effort):
    data = cdr.joint_state_cdr(stamp, names, position, velocity, effort, frame)
    msg = deserialize_message(data, JointState)
    assert msg.header.frame_id == frame and list(msg.name) == names
    assert same(msg.position, position) and same(msg.velocity, velocity)
    assert same(msg.effort, effort)
    back = cdr.decode_joint_state(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id, back.name) == (stamp, frame, tuple(names))
    assert same(back.position, position) and same(back.velocity, velocity)
    assert same(back.effort, effort)


@PROPERTY
@given(STAMPS, TEXT, DOUBLES, DOUBLES)
def test_fluid_pressure_both_ways(stamp, frame, pressure, variance):
    data = cdr.fluid_pressure_cdr(stamp, pressure, variance, frame)
    msg = deserialize_message(data, FluidPressure)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    assert msg.header.frame_id == frame
    assert same((msg.fluid_pressure, msg.variance), (pressure, variance))
    back = cdr.decode_fluid_pressure(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id) == (stamp, frame)
    assert same((back.fluid_pressure, back.variance), (pressure, variance))


@PROPERTY
@given(STAMPS, TEXT, st.lists(DOUBLES, min_size=12, max_size=12))
def test_magnetic_field_both_ways(stamp, frame, v):
    data = cdr.magnetic_field_cdr(stamp, v[0:3], v[3:12], frame)
    msg = deserialize_message(data, MagneticField)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    assert msg.header.frame_id == frame
    assert same(vec(msg.magnetic_field, 'xyz'), v[0:3])
    assert same(msg.magnetic_field_covariance, v[3:12])
    back = cdr.decode_magnetic_field(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id) == (stamp, frame)
    assert same(back.magnetic_field + back.magnetic_field_covariance, v)


#: Durations a builtin_interfaces/Duration holds [ns], negative ones included.
DURATIONS = st.integers(min_value=cdr.STAMP_MIN_NS, max_value=cdr.STAMP_MAX_NS)
TRAJECTORY_POINTS = st.builds(
    cdr.TrajectoryPointData,
    st.lists(st.tuples(*[DOUBLES] * 7), max_size=2).map(tuple),
    st.lists(st.tuples(*[DOUBLES] * 6), max_size=2).map(tuple),
    st.lists(st.tuples(*[DOUBLES] * 6), max_size=2).map(tuple),
    DURATIONS)


def _points_of(msg: MultiDOFJointTrajectory) -> list[cdr.TrajectoryPointData]:
    def twists(values):
        return tuple(vec(t.linear, 'xyz') + vec(t.angular, 'xyz') for t in values)
    return [cdr.TrajectoryPointData(
        tuple(vec(t.translation, 'xyz') + vec(t.rotation, 'xyzw') for t in p.transforms),
        twists(p.velocities), twists(p.accelerations),
        p.time_from_start.sec * 10**9 + p.time_from_start.nanosec) for p in msg.points]


def _same_points(a, b) -> bool:
    return len(a) == len(b) and all(
        x.time_from_start_ns == y.time_from_start_ns and all(
            len(u) == len(v) and all(same(e, f) for e, f in zip(u, v, strict=True))
            for u, v in zip(x[:3], y[:3], strict=True))
        for x, y in zip(a, b, strict=True))


@PROPERTY
@given(STAMPS, TEXT, st.lists(TEXT, max_size=3), st.lists(TRAJECTORY_POINTS, max_size=3))
def test_multi_dof_trajectory_both_ways(stamp, frame, names, points):
    data = cdr.multi_dof_trajectory_cdr(stamp, names, points, frame)
    msg = deserialize_message(data, MultiDOFJointTrajectory)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == stamp
    assert msg.header.frame_id == frame and list(msg.joint_names) == names
    assert _same_points(_points_of(msg), points)
    back = cdr.decode_multi_dof_trajectory(serialize_message(msg))
    assert (back.stamp_ns, back.frame_id, back.joint_names) == (stamp, frame, tuple(names))
    assert _same_points(back.points, points)


def test_a_trajectory_point_of_the_wrong_size_or_time_is_refused():
    point = cdr.TrajectoryPointData(((1.0,) * 7,), ((1.0,) * 5,), (), 0)
    with pytest.raises(ValueError, match='5 numbers where a Twist has 6'):
        cdr.multi_dof_trajectory_cdr(0, ['base_link'], [point])
    late = cdr.TrajectoryPointData((), (), (), cdr.STAMP_MAX_NS + 1)
    with pytest.raises(ValueError, match='outside builtin_interfaces'):
        cdr.multi_dof_trajectory_cdr(0, ['base_link'], [late])


@PROPERTY
@given(STAMPS)
def test_clock_both_ways(stamp):
    assert cdr.decode_stamp(serialize_message(Clock(clock=time_msg(stamp)))) == stamp
    msg = deserialize_message(cdr.clock_cdr(stamp), Clock)
    assert msg.clock.sec * 10**9 + msg.clock.nanosec == stamp


@pytest.mark.parametrize('decode, data', [
    (cdr.decode_odometry, odometry_bytes(5, [1, 2, 3], [0, 0, 0, 1], [4, 5, 6], [7, 8, 9])),
    (cdr.decode_imu, imu_bytes(5, [1, 2, 3], [4, 5, 6])),
    (cdr.decode_joint_state, motor_command_bytes(5, [1, 2, 3, 4])),
    (cdr.decode_stamp, cdr.clock_cdr(5)),
    (cdr.decode_fluid_pressure, cdr.fluid_pressure_cdr(5, 101_325.0, 1.44)),
    (cdr.decode_magnetic_field, cdr.magnetic_field_cdr(5, [2e-5, 0.0, -4e-5], [1e-14] * 9)),
    (cdr.decode_multi_dof_trajectory, cdr.multi_dof_trajectory_cdr(
        5, ['base_link'], [cdr.TrajectoryPointData(((1.0,) * 7,), ((2.0,) * 6,),
                                                   ((3.0,) * 6,), 16_000_000)] * 2, 'map')),
])
def test_every_truncation_is_a_value_error_naming_the_type(decode, data):
    name = {cdr.decode_odometry: 'Odometry', cdr.decode_imu: 'Imu',
            cdr.decode_joint_state: 'JointState', cdr.decode_stamp: 'stamp',
            cdr.decode_fluid_pressure: 'FluidPressure',
            cdr.decode_magnetic_field: 'MagneticField',
            cdr.decode_multi_dof_trajectory: 'MultiDOFJointTrajectory'}[decode]
    decode(data)
    for n in range(len(data)):  # none of these ends in padding: every cut loses a field
        with pytest.raises(ValueError, match=name):
            decode(data[:n])


@PROPERTY
@given(st.binary(max_size=300))
def test_random_bytes_decode_or_raise_value_error(data):
    for decode in (cdr.decode_odometry, cdr.decode_imu, cdr.decode_joint_state,
                   cdr.decode_stamp, cdr.decode_fluid_pressure, cdr.decode_magnetic_field,
                   cdr.decode_multi_dof_trajectory):
        try:
            decode(data)
        except ValueError:
            pass


def test_a_huge_sequence_count_is_refused_before_anything_is_allocated():
    data = bytearray(motor_command_bytes(5, [1, 2, 3, 4]))
    struct.pack_into('<I', data, 4 + 12 + 4, 2**31)  # the name sequence's count ('' frame)
    with pytest.raises(ValueError, match='sequence of 2147483648'):
        cdr.decode_joint_state(bytes(data))


def test_big_endian_cdr_is_read_too():
    data = b'\x00\x00\x00\x00' + struct.pack('>iI', 3, 7)
    assert cdr.decode_stamp(data) == 3 * 10**9 + 7
    with pytest.raises(ValueError, match='not plain CDR'):
        cdr.decode_stamp(b'\x00\x07\x00\x00' + bytes(8))


def test_the_conversions_agree_in_both_forms():
    q = np.array([0.1, -0.2, 0.3, 0.9]) / np.linalg.norm([0.1, -0.2, 0.3, 0.9])
    args = (1_500_000_000, [1.0, 2.0, 3.0], q, [4.0, -5.0, 6.0], [0.1, 0.2, 0.3],
            np.arange(36.0).reshape(6, 6), -np.arange(36.0).reshape(6, 6))
    from_bytes = odometry_arrays(odometry_bytes(*args))
    from_msg = odometry_arrays(odometry_msg(*args))
    for key, value in from_bytes.items():
        np.testing.assert_allclose(value, from_msg[key], atol=1e-12, err_msg=key)
    np.testing.assert_allclose(from_bytes['v_W'], [4.0, -5.0, 6.0], atol=1e-12)
    assert has_estimate(odometry_bytes(*args))
    assert not has_estimate(no_estimate_bytes(5))
    assert not has_estimate(decode_odometry(no_estimate_bytes(5)))
    thrusts = motor_command_arrays(motor_command_bytes(5, [1.0, 2.0, 3.0, 4.5]))
    np.testing.assert_array_equal(thrusts, [1.0, 2.0, 3.0, 4.5])
    with pytest.raises(ValueError, match='missing rotors'):
        motor_command_arrays(cdr.joint_state_cdr(5, ['a', 'b', 'c', 'd'], effort=[1.0] * 4))


def test_a_stream_of_joint_states_reads_right_when_its_names_repeat_and_when_they_change():
    first = cdr.decode_joint_state(motor_command_bytes(1, [1.0, 2.0, 3.0, 4.0]))
    again = cdr.decode_joint_state(motor_command_bytes(2, [5.0, 6.0, 7.0, 8.0]))
    assert again.name == first.name and again.effort == (5.0, 6.0, 7.0, 8.0)
    assert again.stamp_ns == 2
    other = cdr.decode_joint_state(cdr.joint_state_cdr(3, ['a'], [1.5], [], [2.5], 'f'))
    assert (other.frame_id, other.name, other.position, other.effort) == ('f', ('a',), (1.5,),
                                                                          (2.5,))
    big = b'\x00\x00\x00\x00' + bytes(motor_command_bytes(4, [1.0] * 4))[4:]  # same bytes, BE
    with pytest.raises(ValueError, match='JointState'):
        cdr.decode_joint_state(big)

"""Input fuzzing of the nodes (issue 9, point 3): the EKF, the controller and the planner,
built for real in-process with rclpy (one node per test, shared by its examples), get
hostile messages straight into every subscription callback, and then valid ones.

Hostile: random bytes, valid serialized messages with one mutation, valid messages with one
field hostile (NaN, infinities, 1e308, integers at the ends of their range, empty and long
sequences, wrong frames) and messages with every field hostile; typed subscriptions get them
as the wire delivers them (serialized and read back). The property: no exception escapes a
callback, and the node keeps working: valid messages afterwards (stamped later than every
valid one before) are still answered, with finite values. Budget and seed:
``fuzzing.NODE_FUZZ``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import TwistWithCovarianceStamped
from hypothesis import event, given
from hypothesis import strategies as st
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import (
    FluidPressure,
    Imu,
    MagneticField,
    NavSatFix,
    NavSatStatus,
    PointCloud2,
)
from trajectory_msgs.msg import MultiDOFJointTrajectory

from fuzzing import (
    FRAMES,
    HOSTILE_FLOATS,
    NODE_FUZZ,
    hostile_bytes,
    hostile_messages,
    wire,
)
from quad_common.ros import cdr
from quad_common.ros.conversions import (
    all_finite,
    cloud_msg,
    decode_odometry,
    has_estimate,
    imu_bytes,
    motor_command_arrays,
    no_estimate_bytes,
    odometry_arrays,
    odometry_bytes,
    path_points,
    pose_stamped_msg,
    time_msg,
)
from quad_common.world import World
from quad_common.world_io import save_colliders
from quad_control.cascade import Setpoint
from quad_control.controller_node import ControllerNode
from quad_control.conversions import setpoint_cdr
from quad_estimation.ekf_node import EkfNode
from quad_planning.planner_node import PlannerNode
from quad_sim.conversions import fluid_pressure_bytes

MS = 1_000_000
G = 9.80665


def callbacks(node) -> dict:
    """The node's subscription callbacks by topic (without the leading slash)."""
    return {s.topic_name.lstrip('/'): s.callback for s in node.subscriptions}


def recording(publisher) -> list:
    """Record what a publisher (a StreamPublisher or an rclpy one) publishes, and still
    publish it."""
    sent: list = []
    original = publisher.publish

    def publish(msg) -> None:
        sent.append(msg)
        original(msg)

    publisher.publish = publish
    return sent


class Bench:
    """A node under test, what it published (lists that fill) and the valid messages' time:
    later than every valid stamp before [ns]."""

    def __init__(self, node, start_ns: int, **published: list) -> None:
        self.node, self.on, self.t_ns = node, callbacks(node), start_ns
        self.published = published

    def advance(self, step_ns: int) -> int:
        self.t_ns += step_ns
        return self.t_ns

    def __repr__(self) -> str:  # hypothesis prints it with a failing example
        return f'Bench({self.node.get_name()} at {self.t_ns} ns)'


def odometry_strategy(t_ns: int) -> st.SearchStrategy:
    """Raw odometry a subscriber may get: hostile bytes of every kind, and well-formed
    odometry with hostile values (NaN, inf, 1e308, a bad quaternion) or a wrong frame."""
    valid = odometry_bytes(t_ns, [0.0, 0.0, 1.0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0],
                           np.eye(6), np.eye(6))
    hostile_values = st.builds(
        lambda stamp, p, q, v, w, cov, frame: cdr.odometry_cdr(
            stamp, p, q, [1.0] * 36 if cov else [-1.0] + [0.0] * 35, v, w, [0.0] * 36,
            frame, 'base_link'),
        st.integers(0, t_ns), *(st.lists(HOSTILE_FLOATS, min_size=n, max_size=n)
                                for n in (3, 4, 3, 3)), st.booleans(), FRAMES.filter(
            lambda f: '\x00' not in f))
    return st.one_of(hostile_bytes(deserialize_message(valid, Odometry)), hostile_values,
                     st.just(no_estimate_bytes(t_ns)))


# -- the controller -------------------------------------------------------------------------
@pytest.fixture
def controller(ros):
    node = ros.node('controller', ControllerNode)  # sync_setpoint: the lockstep default
    assert set(callbacks(node)) == {'imu/data', 'odom', 'setpoint'}
    return Bench(node, 10_000 * MS, commands=recording(node.pub))


def hover_setpoint(t_ns: int) -> bytes:
    return setpoint_cdr(t_ns, Setpoint(np.array([0.0, 0.0, 1.0])), hold_ns=20 * MS)


def imu_strategy(t_ns: int) -> st.SearchStrategy:
    """Raw IMU samples a subscriber may get: hostile bytes of every kind, and well-formed
    samples with hostile values (NaN, inf, 1e308) at any time up to ``t_ns``."""
    valid = imu_bytes(t_ns, np.array([0.0, 0.0, 9.8]), np.zeros(3))
    hostile_values = st.builds(
        lambda stamp, a, w: imu_bytes(stamp, np.array(a), np.array(w)),
        st.integers(0, t_ns), *(st.lists(HOSTILE_FLOATS, min_size=3, max_size=3)
                                for _ in range(2)))
    return st.one_of(hostile_bytes(deserialize_message(valid, Imu)), hostile_values)


@NODE_FUZZ
@given(st.lists(st.one_of(
    st.tuples(st.just('imu/data'), imu_strategy(20_000 * MS)),
    st.tuples(st.just('odom'), odometry_strategy(20_000 * MS)),
    st.tuples(st.just('setpoint'), hostile_bytes(deserialize_message(
        hover_setpoint(1_000 * MS), MultiDOFJointTrajectory)))),
    min_size=1, max_size=4))
def test_the_controller_survives_hostile_imu_odometry_and_setpoints(controller, inputs):
    node, on, sent = controller.node, controller.on, controller.published['commands']
    for topic, msg in inputs:
        on[topic](msg)
    t_ns = controller.advance(1_000 * MS)  # well after any valid stamp, on the 10 ms grid
    before = len(sent)
    on['setpoint'](hover_setpoint(t_ns))
    on['odom'](odometry_bytes(t_ns, [0.0, 0.0, 1.0], [0, 0, 0, 1], [0, 0, 0], [0, 0, 0],
                              np.eye(6), np.eye(6)))
    on['imu/data'](imu_bytes(t_ns + 2 * MS, np.array([0.0, 0.0, 9.8]), np.zeros(3)))
    answers = [cdr.decode_joint_state(m) for m in sent[before:]]
    assert any(a.stamp_ns == t_ns + 2 * MS for a in answers), 'no motor command for the IMU'
    thrusts = motor_command_arrays(answers[-1])
    assert answers[-1].stamp_ns == t_ns + 2 * MS and all_finite(thrusts), thrusts
    event(f'thrust {"above" if thrusts.min() > node.vehicle.thrust_min_n else "at"} idle')


# -- the EKF --------------------------------------------------------------------------------
def fix_msg(t_ns: int, lat: float, lon: float) -> NavSatFix:
    fix = NavSatFix()
    fix.header.stamp = time_msg(t_ns)
    fix.latitude, fix.longitude, fix.altitude = lat, lon, 0.0
    fix.status.status = NavSatStatus.STATUS_FIX
    fix.position_covariance = [0.5, 0, 0, 0, 0.5, 0, 0, 0, 2.0]
    fix.position_covariance_type = NavSatFix.COVARIANCE_TYPE_DIAGONAL_KNOWN
    return fix


#: The ENU field of config/ekf.yaml in body axes at yaw 90 degrees (body x north).
FIELD_B = [2.23769e-05, -5.1626e-06, -4.16127e-05]


def mag_msg(t_ns: int) -> MagneticField:
    m = MagneticField()
    m.header.stamp = time_msg(t_ns)
    m.magnetic_field.x, m.magnetic_field.y, m.magnetic_field.z = FIELD_B
    m.magnetic_field_covariance[0] = -1.0
    return m


def baro_msg(t_ns: int) -> FluidPressure:
    """A reading at the map origin (ISA sea level), 0.1 m of noise as its variance."""
    return deserialize_message(fluid_pressure_bytes(t_ns, 101_325.0, 1.44), FluidPressure)


def gps_velocity_msg(t_ns: int) -> TwistWithCovarianceStamped:
    v = TwistWithCovarianceStamped()
    v.header.stamp, v.header.frame_id = time_msg(t_ns), 'map'
    v.twist.covariance[0] = v.twist.covariance[7] = v.twist.covariance[14] = 0.01
    return v


def still(ekf, on, t0_ns: int, samples: int) -> None:
    """Level and still at the map origin: IMU at 500 Hz, the magnetometer and the barometer at
    100 Hz, GPS at 10 Hz (each stamped with an IMU sample, sent before it)."""
    frame = ekf.ekf.frame
    for k in range(1, samples + 1):
        t = t0_ns + 2 * MS * k
        if k % 5 == 0:
            on['magnetic_field'](serialize_message(mag_msg(t)))
            on['air_pressure'](serialize_message(baro_msg(t)))
        if k % 50 == 0:
            on['gps/fix'](serialize_message(fix_msg(t, frame.lat0_deg, frame.lon0_deg)))
            on['gps/vel'](serialize_message(gps_velocity_msg(t)))
        on['imu/data'](imu_bytes(t, [0.0, 0.0, G], [0.0, 0.0, 0.0]))


@pytest.fixture
def ekf(ros):
    node = ros.node('ekf', EkfNode)
    bench = Bench(node, 800 * MS, odom=recording(node.pub_odom))
    assert set(bench.on) == {'imu/data', 'gps/fix', 'gps/vel', 'magnetic_field', 'air_pressure'}
    still(node, bench.on, 0, 400)  # 0.8 s: initialized
    assert node.ekf.initialized
    return bench


def ekf_inputs(t_ns: int) -> st.SearchStrategy:
    """(topic, bytes) of the EKF's five inputs, hostile, stamped around ``t_ns`` when they
    are well-formed."""
    return st.one_of(
        st.tuples(st.just('imu/data'), hostile_bytes(wire_imu(t_ns))),
        st.tuples(st.just('gps/fix'), hostile_bytes(fix_msg(t_ns, 37.79, -122.39))),
        st.tuples(st.just('gps/vel'), hostile_bytes(gps_velocity_msg(t_ns))),
        st.tuples(st.just('magnetic_field'), hostile_bytes(mag_msg(t_ns))),
        st.tuples(st.just('air_pressure'), hostile_bytes(baro_msg(t_ns))))


def wire_imu(t_ns: int) -> Imu:
    return deserialize_message(imu_bytes(t_ns, [0.0, 0.0, G], [0.0, 0.0, 0.0]), Imu)


@NODE_FUZZ
@given(st.lists(ekf_inputs(900 * MS), min_size=1, max_size=4))
def test_the_ekf_survives_hostile_sensor_messages(ekf, inputs):
    node, on, sent = ekf.node, ekf.on, ekf.published['odom']
    t0 = ekf.t_ns
    for topic, data in inputs:
        on[topic](data)
    t_ns = ekf.advance(200 * MS)
    before = len(sent)
    still(node, on, t0 + 100 * MS, 50)  # 0.1 s of valid input after the hostile
    answers = [decode_odometry(m) for m in sent[before:]]
    assert answers and answers[-1].stamp_ns == t_ns, 'the last valid IMU sample unanswered'
    for answer in answers:
        arrays = odometry_arrays(answer)
        assert all_finite(arrays['p_W'], arrays['q_WB'], arrays['v_W'], arrays['pose_cov']), \
            arrays
    event('estimating' if has_estimate(answers[-1]) else 'reinitializing')


# -- the planner ----------------------------------------------------------------------------
#: A 120 m x 80 m block with one building in the middle of the route.
BOXES = [((40.0, 30.0, 10.0), (3.0, 6.0, 10.0)), ((5.0, -10.0, 1.0), (1.0, 1.0, 1.0)),
         ((115.0, 70.0, 1.0), (1.0, 1.0, 1.0))]
START = np.array([10.0, 30.0, 5.0])
GOAL = np.array([80.0, 30.0, 5.0])


def planner_node(ros, tmp_path, lockstep: bool):
    world = World(np.array([b[0] for b in BOXES]), np.array([b[1] for b in BOXES]),
                  37.79248, -122.39745)
    save_colliders(world, tmp_path / 'block.csv')
    node = ros.node('planner', PlannerNode, parameter_overrides=[
        Parameter('world_file', value=str(tmp_path / 'block.csv')),
        Parameter('resolution_m', value=2.0), Parameter('margin_m', value=2.0),
        Parameter('altitude_m', value=5.0), Parameter('lockstep', value=lockstep)])
    assert set(callbacks(node)) == {'goal_pose', 'odom', 'obstacles/detected'}
    return Bench(node, 1_000 * MS, plans=recording(node.pub_plan),
                 stats=recording(node.pub_stats))


@pytest.fixture(params=[False, True], ids=['free', 'lockstep'])
def planner(ros, tmp_path, request):
    return planner_node(ros, tmp_path, request.param)


def planner_inputs(t_ns: int) -> st.SearchStrategy:
    goal = pose_stamped_msg(t_ns, GOAL)
    cloud = cloud_msg(t_ns, [[60.0, 10.0, 5.0], [60.0, 11.0, 5.0]])
    return st.one_of(
        st.tuples(st.just('odom'), odometry_strategy(t_ns)),
        st.tuples(st.just('goal_pose'), st.one_of(
            hostile_messages(goal),
            st.builds(lambda p, frame: pose_stamped_msg(t_ns, p, 0.0, frame),
                      st.lists(HOSTILE_FLOATS, min_size=3, max_size=3),
                      st.sampled_from(['map', '', 'odom']))).map(wire)),
        st.tuples(st.just('obstacles/detected'), st.one_of(
            hostile_messages(cloud),
            st.builds(lambda points: cloud_msg(t_ns, points),
                      st.lists(st.lists(HOSTILE_FLOATS, min_size=3, max_size=3),
                               max_size=4))).map(wire)))


@NODE_FUZZ
@given(st.lists(planner_inputs(500 * MS), min_size=1, max_size=4))
def test_the_planner_survives_hostile_goals_odometry_and_detections(planner, inputs):
    node, on = planner.node, planner.on
    plans, stats = planner.published['plans'], planner.published['stats']
    for topic, msg in inputs:
        on[topic](msg)
    t_ns = planner.advance(1_000 * MS)
    before = len(plans)
    on['odom'](odometry_bytes(t_ns, START, [0, 0, 0, 1], [0, 0, 0], [0, 0, 0], np.eye(6),
                              np.eye(6)))
    on['goal_pose'](wire(pose_stamped_msg(t_ns, GOAL)))
    on['odom'](odometry_bytes(t_ns + MS, START, [0, 0, 0, 1], [0, 0, 0], [0, 0, 0],
                              np.eye(6), np.eye(6)))  # lockstep: the goal's time reached
    assert len(plans) > before, 'no plan for the valid goal'
    waypoints = path_points(deserialize_message(plans[-1], Path))
    assert len(waypoints) >= 2 and all_finite(waypoints)
    np.testing.assert_allclose(waypoints[-1][:2], GOAL[:2], atol=2.0)
    status = {kv.key: kv.value for kv in stats[-1].status[0].values}['status']
    assert status in ('ok', 'start_moved'), status
    # a valid detection away from the path is taken (no replan needed)
    on['obstacles/detected'](wire(cloud_msg(t_ns + MS, [[100.0, 60.0, 5.0]])))
    event(f'{len(node.waiting)} waiting' if node.lockstep else 'free')


def test_nan_in_every_node_input_is_not_a_crash_named(ros, tmp_path):
    """One hand-made example per input, so a failure names the input plainly."""
    controller = ros.node('controller_nan', ControllerNode)
    on = callbacks(controller)
    nan_odom = odometry_bytes(5 * MS, [math.nan] * 3, [0, 0, 0, 1], [0, 0, 0], [0, 0, 0])
    on['odom'](nan_odom)
    on['setpoint'](setpoint_cdr(5 * MS, Setpoint(np.array([math.nan, 0.0, 1.0]))))
    on = planner_node(ros, tmp_path, lockstep=False).on
    on['odom'](nan_odom)
    on['goal_pose'](wire(pose_stamped_msg(5 * MS, [math.nan, 0.0, 5.0])))
    on['obstacles/detected'](wire(cloud_msg(5 * MS, [[math.nan, 1.0, 2.0]])))
    bad = PointCloud2(fields=cloud_msg(0, []).fields, width=3, height=1, point_step=12,
                      row_step=36, data=bytes(12))  # data too short for its points
    on['obstacles/detected'](wire(bad))

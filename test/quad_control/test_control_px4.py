"""The cascade against the properties PX4's controller unit tests check (PositionControlTest,
AttitudeControlTest, ControlMath, ControlAllocationSequentialDesaturationTest): thrust direction
signs, the tilt and speed limits, attitude authority while the collective saturates, rejection
of non-finite input, the hover thrust, and attitude convergence including 180-degree yaw flips.

Frames: ``map`` ENU, ``base_link`` FLU, SI units, quaternions (x, y, z, w). The closed-loop tests
fly the simulator's dynamics (no noise) at 500 Hz as ``test_control_cascade`` does; the limits are
read from the cascade's own config (FCND QuadControlParams.txt, docs/references.md: tilt 0.7 rad,
5 m/s horizontally and up, 2 m/s down).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

import quad_control.cascade as cascade_module
from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    rotation_matrix,
    wrap_angle,
)
from quad_common.vehicle import VehicleParams, thrusts_from_wrench, wrench_from_thrusts
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_sim.dynamics import Quadrotor

DT = 0.002  # 500 Hz control, 1 kHz physics (FCND, docs/references.md)
LEVEL = np.array([0.0, 0.0, 0.0, 1.0])
ZERO = np.zeros(3)


def hovering_quad(p_W, params: VehicleParams | None = None, q_WB=None) -> Quadrotor:
    """An armed vehicle at rest at p_W, its rotors already at the hover thrust."""
    params = params or VehicleParams()
    quad = Quadrotor(params, p_W=p_W)
    quad.arm()
    quad.set_state(thrusts_n=np.full(4, params.hover_thrust_n))
    if q_WB is not None:
        quad.set_state(q_WB=q_WB)
    return quad


def fly(quad: Quadrotor, cascade: Cascade, setpoint: Setpoint, seconds: float):
    """Run the loop; yield (t, thrusts commanded) after every control period."""
    t = 0.0
    for _ in range(round(seconds / DT)):
        thrusts = cascade.update(DT, setpoint, quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
        quad.step(t, DT, thrusts)
        t += DT
        yield t, thrusts


def tilt_of(quad: Quadrotor) -> float:
    """Angle between the body z axis and the world's up [rad]."""
    return math.acos(min(1.0, max(-1.0, float(quad.R_WB[2, 2]))))


def body_z_acceleration_W(params: VehicleParams, q_WB, thrusts) -> np.ndarray:
    """How the body z axis starts to move [1/s^2; map ENU] under the thrusts' torques, from rest.

    With omega = 0, ``dR/dt = R [omega]x`` gives ``d^2 (R e_z)/dt^2 = R (alpha x e_z) =
    R (alpha_y, -alpha_x, 0)``, alpha = I^-1 tau: a positive torque about body +y swings the
    body z axis (the thrust) towards body +x (nose down), a positive torque about +x towards
    body -y (right side down).
    """
    _, tx, ty, _ = wrench_from_thrusts(params, thrusts)
    ixx, iyy, _ = params.inertia_kgm2
    return rotation_matrix(q_WB) @ np.array([ty / iyy, -tx / ixx, 0.0])


def cosine(a, b) -> float:
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


# -- 1. thrust direction signs (PositionControlBasicDirectionTest) ---------------------------

P0 = np.array([0.0, 0.0, 10.0])


@pytest.mark.parametrize('heading_deg, yaw_rad', [
    (0.0, 0.0),     # 1 m east
    (90.0, 0.0),    # 1 m north
    (180.0, 0.0),   # west
    (270.0, 0.0),   # south
    (30.0, 0.0),    # between the rotor axes
    (0.0, 1.0),     # east, the vehicle facing 57 degrees left of east
    (90.0, -2.5),   # north, facing south-west
])
def test_a_horizontal_error_tips_the_thrust_towards_it(heading_deg, yaw_rad):
    params = VehicleParams()
    q = quat_from_euler_zyx(0.0, 0.0, yaw_rad)
    error = np.array([math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg)),
                      0.0])
    setpoint = Setpoint(P0 + error, yaw_rad=yaw_rad)
    thrusts = Cascade(params).update(DT, setpoint, P0, ZERO, q, ZERO)
    collective, tx, ty, tz = wrench_from_thrusts(params, thrusts)
    assert np.all(thrusts >= params.thrust_min_n) and np.all(thrusts <= params.thrust_max_n)
    swing = body_z_acceleration_W(params, q, thrusts)
    assert cosine(swing[:2], error[:2]) > 0.999  # the thrust starts to tip towards the error
    assert np.linalg.norm(swing) > 10.0  # rad/s^2: a real command, not rounding
    assert abs(tz) < 1e-9  # the heading is already right: no yaw torque
    assert collective >= params.weight_n - 1e-9  # a level move does not drop the vehicle

    # closed loop: the vehicle tilts towards the point and accelerates that way
    quad = hovering_quad(P0, params, q)
    for _ in fly(quad, Cascade(params), setpoint, 0.3):
        pass
    assert cosine(quad.R_WB[:2, 2], error[:2]) > 0.99
    assert np.linalg.norm(quad.R_WB[:2, 2]) > 0.05  # tilted by more than 3 degrees
    assert quad.v_W[:2] @ error[:2] > 0.3  # m/s towards the point
    assert cosine(quad.p_W[:2] - P0[:2], error[:2]) > 0.99
    assert abs(quad.p_W[2] - P0[2]) < 0.05  # and stays at its height


def test_east_asks_a_positive_pitch_torque_and_north_a_negative_roll_torque():
    # facing east (yaw 0, body x = east, body y = north): the nose tips down towards east by a
    # positive rotation about body +y, and the thrust leans north by a negative one about +x
    params = VehicleParams()
    east = Cascade(params).update(DT, Setpoint(P0 + [1.0, 0.0, 0.0]), P0, ZERO, LEVEL, ZERO)
    _, tx, ty, _ = wrench_from_thrusts(params, east)
    assert ty > 0.05 and abs(tx) < 1e-9  # N m
    assert east[2] > east[0] and east[3] > east[1]  # the rear rotors push harder
    north = Cascade(params).update(DT, Setpoint(P0 + [0.0, 1.0, 0.0]), P0, ZERO, LEVEL, ZERO)
    _, tx, ty, _ = wrench_from_thrusts(params, north)
    assert tx < -0.05 and abs(ty) < 1e-9
    assert north[1] > north[0] and north[3] > north[2]  # the right (south) rotors push harder


def test_the_sign_conventions_the_direction_test_relies_on():
    # positive rotation about body +y swings the body z axis to +x (east at yaw 0): nose down;
    # about +x it swings to -y
    assert rotation_matrix(quat_from_euler_zyx(0.0, 0.1, 0.0))[0, 2] == pytest.approx(
        math.sin(0.1))
    assert rotation_matrix(quat_from_euler_zyx(0.1, 0.0, 0.0))[1, 2] == pytest.approx(
        -math.sin(0.1))
    # and the mixer's torques: more thrust on the rear rotors is a positive torque about +y
    params = VehicleParams()
    rear = np.array([1.0, 1.0, 1.2, 1.2])
    assert wrench_from_thrusts(params, rear)[2] == pytest.approx(2 * 0.2 * params.moment_arm_m)


@pytest.mark.parametrize('dz', [1.0, -1.0])
def test_a_height_error_moves_the_collective_past_the_weight(dz):
    params = VehicleParams()
    thrusts = Cascade(params).update(DT, Setpoint(P0 + [0.0, 0.0, dz]), P0, ZERO, LEVEL, ZERO)
    collective, tx, ty, tz = wrench_from_thrusts(params, thrusts)
    if dz > 0:
        assert collective > params.weight_n + 1.0  # N: more than 2 m/s^2 up on 0.5 kg
    else:
        assert collective < params.weight_n - 1.0
    assert max(abs(tx), abs(ty), abs(tz)) < 1e-9  # straight up or down: no torque
    np.testing.assert_allclose(thrusts, thrusts[0], atol=1e-12)

    quad = hovering_quad(P0, params)
    for _ in fly(quad, Cascade(params), Setpoint(P0 + [0.0, 0.0, dz]), 0.3):
        pass
    assert quad.v_W[2] * dz > 0.5  # m/s the right way
    assert np.linalg.norm(quad.p_W[:2]) < 1e-9 and tilt_of(quad) < 1e-9


def test_a_yaw_setpoint_to_the_left_gives_a_counter_clockwise_torque():
    params = VehicleParams()
    setpoint = Setpoint(P0, yaw_rad=0.5)
    thrusts = Cascade(params).update(DT, setpoint, P0, ZERO, LEVEL, ZERO)
    collective, tx, ty, tz = wrench_from_thrusts(params, thrusts)
    assert tz > 0.005  # N m about +z: counter-clockwise seen from above, +yaw in ENU
    assert max(abs(tx), abs(ty)) < 1e-9
    # rotors 1 and 2 (front-right, rear-left, spinning clockwise) speed up
    assert thrusts[1] > thrusts[0] and thrusts[2] > thrusts[3]
    # a yaw command that fits in the rotors' range leaves the collective alone
    # (PX4 AirmodeDisabledThrustAndYaw)
    assert collective == pytest.approx(params.weight_n, abs=1e-6)

    quad = hovering_quad(P0, params)
    for _ in fly(quad, Cascade(params), setpoint, 0.3):
        pass
    yaw = euler_zyx_from_quat(quad.q_WB)[2]
    assert 0.05 < yaw < 0.5 and quad.omega_B[2] > 0.2
    assert tilt_of(quad) < 1e-6 and np.linalg.norm(quad.p_W - P0) < 0.01


# -- 2. tilt limit (PositionControlBasicTest.TiltLimit) --------------------------------------

# Tolerance on the tilt limit: the limit applies to the commanded direction of the body z
# axis; the attitude reaches it through the roll-pitch loop (first order, 1/kp_bank = 62 ms)
# behind the body-rate loop and the rotor lag (10 ms up, 20 ms down), which overshoot a
# saturated command by a few milliradians (measured: 0.7000 rad at most, the peaks 0.5-0.85 s
# into the run, hence 1 s). 0.02 rad (1.1 degrees) leaves room for retuning without letting a
# missing limit pass (with the limit raised to 1.2 rad the same flights tilt to 0.96 rad).
TILT_TOLERANCE_RAD = 0.02


def test_the_tilt_stays_within_its_limit_for_large_errors_in_every_direction():
    params = VehicleParams()
    limit = CascadeConfig().max_tilt_rad
    start = np.array([0.0, 0.0, 60.0])
    worst = (0.0, None)
    for k in range(36):  # every 10 degrees; 10, 30 and 100 m; level, climbing or sinking
        heading = math.radians(10.0 * k)
        distance = (10.0, 30.0, 100.0)[k % 3]
        dz = (0.0, 0.5, -0.5)[(k // 3) % 3] * distance
        target = start + [distance * math.cos(heading), distance * math.sin(heading), dz]
        quad = hovering_quad(start, params)
        cascade = Cascade(params)
        peak = max(tilt_of(quad) for _ in fly(quad, cascade, Setpoint(target), 1.0))
        if peak > worst[0]:
            worst = (peak, (10 * k, distance, dz))
        assert peak > 0.5 * limit, f'heading {10 * k} deg, {distance} m: it hardly tilted'
    assert worst[0] <= limit + TILT_TOLERANCE_RAD, f'tilt {worst[0]:.4f} rad at {worst[1]}'


# -- 3. velocity limits (PositionControlBasicTest.VelocityLimit) -----------------------------

# Tolerances: the limits apply to the velocity command; the velocity loop (proportional, with
# the attitude behind it) overshoots it by less than 1 % (measured 5.017 m/s horizontally).
# 0.1 m/s (2 % of 5 m/s, 5 % of the 2 m/s descent) still fails a limit that is missing or
# applied per axis (7.1 m/s on a diagonal). Each run also has to come near its limit (drag
# costs 0.08 m/s horizontally and 0.2 m/s vertically at these speeds), so none passes by
# standing still.
SPEED_TOLERANCE_MPS = 0.1


def test_the_horizontal_speed_stays_within_its_limit_on_a_long_leg():
    params, config = VehicleParams(), CascadeConfig()
    start = np.array([0.0, 0.0, 10.0])
    heading = math.radians(33.0)  # neither along an axis nor the diagonal
    target = start + 100.0 * np.array([math.cos(heading), math.sin(heading), 0.0])
    quad = hovering_quad(start, params)
    speeds = [math.hypot(*quad.v_W[:2]) for _ in fly(quad, Cascade(params), Setpoint(target),
                                                     6.0)]
    assert max(speeds) <= config.max_speed_xy_mps + SPEED_TOLERANCE_MPS
    assert max(speeds) > 0.9 * config.max_speed_xy_mps
    assert cosine(quad.v_W[:2], target[:2] - start[:2]) > 0.999  # straight at the point


@pytest.mark.parametrize('start_z, target_z, seconds', [(5.0, 35.0, 8.0), (25.0, 5.0, 11.5)])
def test_the_climb_and_descent_rates_stay_within_their_limits(start_z, target_z, seconds):
    params, config = VehicleParams(), CascadeConfig()
    quad = hovering_quad([0.0, 0.0, start_z], params)
    rates = [quad.v_W[2] for _ in fly(quad, Cascade(params),
                                      Setpoint(np.array([0.0, 0.0, target_z])), seconds)]
    if target_z > start_z:
        assert max(rates) <= config.max_ascent_mps + SPEED_TOLERANCE_MPS
        assert max(rates) > 0.9 * config.max_ascent_mps
    else:
        assert min(rates) >= -config.max_descent_mps - SPEED_TOLERANCE_MPS
        assert min(rates) < -0.9 * config.max_descent_mps
    # the leg was flown to its end, through the arrival (the altitude integral, which runs
    # within 0.5 m of the height, overshoots it by about 0.15 m)
    assert abs(quad.p_W[2] - target_z) < 0.25


# -- 4. saturation keeps attitude authority (PositionControlMaxThrustLimit, PX4 allocation) --

# 50 m up and a correction 5 m east, 2 m north (not along a rotor axis, so clipping rotors one
# by one would also turn the torque): the climb asks for more than 4 x thrust_max.
SATURATING_ERROR = np.array([5.0, 2.0, 50.0])


def largest_roll_pitch_torque(params: VehicleParams, direction) -> float:
    """The largest |(tau_x, tau_y)| [N m] along ``direction`` the rotors' range can hold."""
    unit = np.asarray(direction, dtype=float) / np.linalg.norm(direction)
    delta = thrusts_from_wrench(params, 0.0, [unit[0], unit[1], 0.0])
    return (params.thrust_max_n - params.thrust_min_n) / float(delta.max() - delta.min())


def test_a_saturated_climb_still_delivers_the_tilt_torque():
    params = VehicleParams()
    thrusts = Cascade(params).update(DT, Setpoint(P0 + SATURATING_ERROR), P0, ZERO, LEVEL,
                                     ZERO)
    collective, tx, ty, _ = wrench_from_thrusts(params, thrusts)
    assert np.all(thrusts >= params.thrust_min_n - 1e-12)
    assert np.all(thrusts <= params.thrust_max_n + 1e-12)
    # the climb asks for more than the rotors give: the top rotor is at its limit
    assert thrusts.max() == pytest.approx(params.thrust_max_n)
    assert collective > params.weight_n + 1.0  # N: and it still climbs hard
    # the torque tips the thrust towards the horizontal error ...
    swing = body_z_acceleration_W(params, LEVEL, thrusts)
    assert cosine(swing[:2], SATURATING_ERROR[:2]) > math.cos(math.radians(1.0))
    # ... with a real share of the rotors' authority: at least a tenth of the largest torque
    # they can give in that direction (0.81 N m for this one), i.e. >= 35 rad/s^2, which tips
    # the vehicle to the 0.7 rad tilt limit within 0.3 s (bang-bang: 2 sqrt(0.7 / 35))
    largest = largest_roll_pitch_torque(params, [tx, ty])
    assert math.hypot(tx, ty) >= 0.1 * largest, (
        f'roll-pitch torque {math.hypot(tx, ty):.4f} N m, {math.hypot(tx, ty) / largest:.1%} '
        f'of the {largest:.3f} N m the rotors can give')

    # closed loop: it moves towards the point while climbing flat out
    quad = hovering_quad(P0, params)
    for _ in fly(quad, Cascade(params), Setpoint(P0 + SATURATING_ERROR), 1.0):
        pass
    moved = quad.p_W - P0
    assert moved[2] > 3.0  # m in 1 s: the climb went on (5 m/s limit)
    assert cosine(moved[:2], SATURATING_ERROR[:2]) > 0.99
    assert np.linalg.norm(moved[:2]) > 1.5  # m: most of the way to the 5.4 m correction


@pytest.fixture
def mixer_requests(monkeypatch):
    """The (collective [N], torques [N m]) the cascade hands its mixer, one per update."""
    requests = []
    patched = []
    for name in ('allocate', 'thrusts_from_wrench'):
        inner = getattr(cascade_module, name, None)
        if not callable(inner):
            continue

        def spy(vehicle, collective, torques, *args, _inner=inner, **kwargs):
            requests.append((float(collective), np.array(torques, dtype=float).reshape(3)))
            return _inner(vehicle, collective, torques, *args, **kwargs)

        monkeypatch.setattr(cascade_module, name, spy)
        patched.append(name)
    if not patched:
        pytest.fail('quad_control.cascade calls neither allocate nor thrusts_from_wrench: '
                    'update this spy')
    return requests


def test_a_saturated_collective_gives_way_to_the_full_roll_pitch_torque(mixer_requests):
    # PX4 ControlAllocationSequentialDesaturationTest.AirmodeDisabledReducedThrustAndPitch:
    # when collective and torque do not fit together, the collective is reduced so the roll
    # and pitch torque asked for is delivered in full (or, if even the rotors' whole range
    # cannot hold it, the largest torque in its direction).
    params = VehicleParams()
    thrusts = Cascade(params).update(DT, Setpoint(P0 + SATURATING_ERROR), P0, ZERO, LEVEL,
                                     ZERO)
    assert mixer_requests, 'the spy saw no call to the mixer'
    asked_collective, asked = mixer_requests[-1]
    collective, tx, ty, _ = wrench_from_thrusts(params, thrusts)
    assert asked_collective >= 4 * params.thrust_max_n - 1e-9  # it is saturated
    assert collective <= asked_collective + 1e-9
    delivered = np.array([tx, ty])
    assert cosine(delivered, asked[:2]) > math.cos(math.radians(0.5))
    wanted = min(float(np.linalg.norm(asked[:2])), largest_roll_pitch_torque(params, asked[:2]))
    assert np.linalg.norm(delivered) >= 0.99 * wanted, (
        f'roll-pitch torque {np.linalg.norm(delivered):.4f} N m delivered, '
        f'{np.linalg.norm(asked[:2]):.4f} N m asked, {wanted:.4f} N m possible')


# -- 5. non-finite and invalid input (PositionControlBasicTest.InvalidState) -----------------

def valid_inputs(k: int):
    """A varied valid input for period k: near the commanded height, so the altitude integral
    runs (the state that a rejected update must not touch)."""
    setpoint = Setpoint(np.array([1.0, -0.5, 10.0]), np.array([0.1, 0.0, 0.0]),
                        np.array([0.0, 0.2, 0.0]), 0.3)
    p = np.array([0.9, -0.4, 9.8 + 0.001 * k])
    v = np.array([0.05, 0.0, 0.01])
    q = quat_from_euler_zyx(0.02, -0.03, 0.25)
    w = np.array([0.1, -0.05, 0.02])
    return setpoint, p, v, q, w


def corrupt(field: str, index: int, value: float, setpoint: Setpoint, p, v, q, w):
    """The inputs with one component replaced by ``value``."""
    def replaced(a):
        a = np.array(a, dtype=float)
        a[index] = value
        return a

    if field == 'setpoint.p_W':
        setpoint = Setpoint(replaced(setpoint.p_W), setpoint.v_W, setpoint.a_W, setpoint.yaw_rad)
    elif field == 'setpoint.v_W':
        setpoint = Setpoint(setpoint.p_W, replaced(setpoint.v_W), setpoint.a_W, setpoint.yaw_rad)
    elif field == 'setpoint.a_W':
        setpoint = Setpoint(setpoint.p_W, setpoint.v_W, replaced(setpoint.a_W), setpoint.yaw_rad)
    elif field == 'setpoint.yaw_rad':
        setpoint = Setpoint(setpoint.p_W, setpoint.v_W, setpoint.a_W, value)
    elif field == 'p_W':
        p = replaced(p)
    elif field == 'v_W':
        v = replaced(v)
    elif field == 'q_WB':
        q = replaced(q)
    elif field == 'omega_B':
        w = replaced(w)
    return setpoint, p, v, q, w


FIELD_SIZES = {'setpoint.p_W': 3, 'setpoint.v_W': 3, 'setpoint.a_W': 3, 'setpoint.yaw_rad': 1,
               'p_W': 3, 'v_W': 3, 'q_WB': 4, 'omega_B': 3}


@pytest.mark.parametrize('field', list(FIELD_SIZES))
def test_non_finite_input_is_refused_and_leaves_no_trace(field):
    params = VehicleParams()
    cascade, twin = Cascade(params), Cascade(params)  # twin sees only the valid updates
    k = 0
    for index in range(FIELD_SIZES[field]):
        for bad in (math.nan, math.inf, -math.inf):
            good = valid_inputs(k)
            expected = twin.update(DT, *good)
            assert np.array_equal(cascade.update(DT, *good), expected)
            with pytest.raises(ValueError):
                cascade.update(DT, *corrupt(field, index, bad, *good))
            k += 1
    # the refused updates changed nothing: the next valid ones match the twin's exactly
    for _ in range(5):
        good = valid_inputs(k)
        thrusts = cascade.update(DT, *good)
        assert np.all(np.isfinite(thrusts))
        assert np.array_equal(thrusts, twin.update(DT, *good))
        k += 1


@pytest.mark.parametrize('dt_s', [math.nan, math.inf, 0.0, -DT])
def test_a_bad_period_is_refused_and_leaves_no_trace(dt_s):
    params = VehicleParams()
    cascade, twin = Cascade(params), Cascade(params)
    good = valid_inputs(0)
    assert np.array_equal(cascade.update(DT, *good), twin.update(DT, *good))
    with pytest.raises(ValueError):
        cascade.update(dt_s, *good)
    good = valid_inputs(1)
    assert np.array_equal(cascade.update(DT, *good), twin.update(DT, *good))


@pytest.mark.parametrize('q', [[0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1e-14, 0.0], [0.0, 0.0, 1.0]],
                         ids=['zero', 'nearly-zero', 'three-numbers'])
def test_a_quaternion_that_is_no_rotation_is_refused(q):
    cascade = Cascade(VehicleParams())
    with pytest.raises(ValueError):
        cascade.update(DT, Setpoint(P0), P0, ZERO, np.array(q), ZERO)
    assert np.all(np.isfinite(cascade.update(DT, Setpoint(P0), P0, ZERO, LEVEL, ZERO)))


@pytest.mark.parametrize('scale', [2.0, 0.5])
def test_a_non_unit_quaternion_is_refused_or_read_as_its_rotation(scale):
    # rotation_matrix normalizes; whatever the cascade does, it must not read a scaled
    # quaternion as a different attitude (e.g. a yaw from unnormalized components)
    # (small errors, so that no rotor saturates and hides a yaw torque)
    params = VehicleParams()
    q = quat_from_euler_zyx(0.02, -0.03, 0.5)
    setpoint = Setpoint(P0, yaw_rad=0.5)
    reference = Cascade(params).update(DT, setpoint, P0, ZERO, q, ZERO)
    assert np.all(reference > params.thrust_min_n) and np.all(reference < params.thrust_max_n)
    try:
        thrusts = Cascade(params).update(DT, setpoint, P0, ZERO, scale * q, ZERO)
    except ValueError:
        return
    np.testing.assert_allclose(thrusts, reference, atol=1e-9)


# -- 6. hover thrust (PositionControlBasicTest.UpdateHoverThrust, FCND scenario 1) -----------

@pytest.mark.parametrize('mass_kg', [0.5, 0.8, 1.1])
def test_the_hover_thrust_is_held(mass_kg):
    params = VehicleParams(mass_kg=mass_kg)
    hover = mass_kg * params.gravity_mps2 / 4
    cascade = Cascade(params)
    np.testing.assert_allclose(cascade.update(DT, Setpoint(P0), P0, ZERO, LEVEL, ZERO), hover,
                               atol=1e-6)
    quad = hovering_quad(P0, params)
    errors = [np.linalg.norm(quad.p_W - P0) for _ in fly(quad, cascade, Setpoint(P0), 10.0)]
    thrusts = cascade.update(DT, Setpoint(P0), quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
    np.testing.assert_allclose(thrusts, hover, rtol=0.01)
    assert max(errors) < 1e-3


def test_the_hover_thrust_of_a_heavier_vehicle_is_found():
    # the controller models 0.5 kg, the vehicle weighs 0.8 kg: the altitude integral must find
    # the hover thrust (0.8 g / 4 = 1.96 N per rotor) within 10 s
    params = VehicleParams(mass_kg=0.8)
    cascade = Cascade(VehicleParams())
    quad = hovering_quad(P0, params)
    for _ in fly(quad, cascade, Setpoint(P0), 10.0):
        pass
    thrusts = cascade.update(DT, Setpoint(P0), quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
    np.testing.assert_allclose(thrusts, params.hover_thrust_n, rtol=0.01)
    assert np.linalg.norm(quad.p_W - P0) < 0.01


# -- 7. attitude convergence (AttitudeControlTest, FCND scenario 2) --------------------------

# Settle time: yaw is the slow axis. Linearized, kp_yaw = 2 behind the yaw-rate loop (kp_r =
# 6) is s^2 + 6 s + 12 (zeta 0.87, decay 3 /s): pi rad fall under 0.05 rad in ln(63) / 3 =
# 1.4 s. The yaw torque is small (kappa = 0.016 m: 0.07 N m at most around hover) and gives
# way first when the rotors saturate, which adds ~0.5 s to a 180-degree turn; a large start
# tilt drifts the vehicle a few decimetres, which the position loop brings back. Measured:
# the pairs that converge are inside the tolerance after 0.4-1.7 s; 4 s leaves more than
# twice that for retuning, and each pair has to hold it for 0.5 s more.
SETTLE_S = 4.0
HOLD_S = 0.5
ATTITUDE_TOLERANCE_RAD = 0.05


def converged(quad: Quadrotor, yaw_error: float) -> bool:
    """At rest at the setpoint to 1e-3 in every state that moves the attitude (m, m/s, rad,
    rad/s): 50 times inside the tolerance, where the loop is linear and only decays (a 1 mm
    horizontal error asks for about 4 mrad of tilt), so the rest of the run need not be flown
    (it halves the test's runtime). The height, whose integral rings at the millimetre level
    for a few seconds, only scales the collective, so it is held to 1 cm only."""
    return (yaw_error < 1e-3 and tilt_of(quad) < 1e-3 and np.abs(quad.omega_B).max() < 1e-3
            and np.abs(quad.p_W[:2] - P0[:2]).max() < 1e-3
            and np.abs(quad.v_W[:2]).max() < 1e-3
            and abs(quad.p_W[2] - P0[2]) < 0.01 and abs(quad.v_W[2]) < 0.01)


def attitude_pairs(count: int):
    """(roll, pitch, start yaw, goal yaw): a seeded draw, every fourth goal exactly start + pi,
    every fourth start - pi (both beyond (-pi, pi] when the start yaw is not 0)."""
    rng = np.random.default_rng(20240611)
    pairs = []
    for i in range(count):
        roll, pitch = rng.uniform(-0.6, 0.6, 2)
        yaw = rng.uniform(-math.pi, math.pi)
        goal = (yaw + math.pi, yaw - math.pi, rng.uniform(-math.pi, math.pi),
                rng.uniform(-math.pi, math.pi))[i % 4]
        pairs.append((float(roll), float(pitch), float(yaw), float(goal)))
    return pairs


def test_the_attitude_converges_from_many_starts_including_yaw_flips():
    params = VehicleParams()
    failures = []
    for roll, pitch, yaw, goal in attitude_pairs(30):
        quad = hovering_quad(P0, params, quat_from_euler_zyx(roll, pitch, yaw))
        worst_yaw = worst_tilt = 0.0
        for t, _ in fly(quad, Cascade(params), Setpoint(P0, yaw_rad=goal), SETTLE_S + HOLD_S):
            yaw_error = abs(float(wrap_angle(goal - euler_zyx_from_quat(quad.q_WB)[2])))
            if t >= SETTLE_S - 1e-9:
                worst_yaw = max(worst_yaw, yaw_error)
                worst_tilt = max(worst_tilt, tilt_of(quad))
                if max(worst_yaw, worst_tilt) >= ATTITUDE_TOLERANCE_RAD:
                    break  # failed: no need to fly on
            elif converged(quad, yaw_error):
                break
        if max(worst_yaw, worst_tilt) >= ATTITUDE_TOLERANCE_RAD:
            failures.append(f'roll {roll:.3f} pitch {pitch:.3f} yaw {yaw:.3f} -> {goal:.3f}: '
                            f'yaw error {worst_yaw:.3f}, tilt {worst_tilt:.3f} rad')
    assert not failures, '\n'.join(failures)


def test_the_attitude_loop_recovers_from_a_30_rad_s_roll_rate():
    # FCND scenario 2 (config/2_AttitudeControl.txt): position and velocity gains 0, a level
    # start at 30 rad/s about body x, 1 s; |roll| < 0.025 rad and |roll rate| < 2.5 rad/s for
    # the last 0.75 s
    params = VehicleParams()
    config = CascadeConfig(kp_pos_xy=0.0, kp_pos_z=0.0, ki_pos_z=0.0, kp_vel_xy=0.0,
                           kp_vel_z=0.0)
    quad = hovering_quad(P0, params)
    quad.set_state(omega_B=[30.0, 0.0, 0.0])
    worst_roll = worst_rate = 0.0
    for t, _ in fly(quad, Cascade(params, config), Setpoint(P0), 1.0):
        if t > 0.25 + 1e-9:
            worst_roll = max(worst_roll, abs(euler_zyx_from_quat(quad.q_WB)[0]))
            worst_rate = max(worst_rate, abs(quad.omega_B[0]))
    assert worst_roll < 0.025 and worst_rate < 2.5, (
        f'over the last 0.75 s: |roll| up to {worst_roll:.4f} rad, |p| up to '
        f'{worst_rate:.3f} rad/s')

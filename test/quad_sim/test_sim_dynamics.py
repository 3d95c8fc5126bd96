"""Vehicle parameters, mixer, rigid-body dynamics and wind against closed-form results."""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    quat_from_rotation_vector,
    quat_multiply,
    rotation_matrix,
    wrap_angle,
)
from quad_common.vehicle import (
    VehicleParams,
    load_vehicle,
    mixer_matrix,
    rotor_positions_B,
    thrusts_from_wrench,
    wrench_from_thrusts,
    yaw_signs,
)
from quad_estimation.evaluation import attitude_error
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.wind import WindConfig, WindModel

ROOT = Path(__file__).resolve().parents[2]
G = 9.80665
DT = 1e-3
NO_DRAG = VehicleParams(drag_linear_ns_per_m=(0.0, 0.0, 0.0))


def _run(quad: Quadrotor, seconds: float, cmd, wind=(0.0, 0.0, 0.0), dt: float = DT,
         every=None) -> None:
    for k in range(round(seconds / dt)):
        quad.step(quad.time_s, dt, cmd, wind)
        if every is not None:
            every(k)


# -- vehicle parameters and the mixer --------------------------------------------------------
def test_shipped_vehicle_file_holds_the_fcnd_defaults():
    params = load_vehicle(ROOT / 'config' / 'vehicle.yaml')
    assert params == VehicleParams()
    assert params.mass_kg == 0.5 and params.inertia_kgm2 == (0.0023, 0.0023, 0.0046)
    assert params.kappa_m == 0.016 and params.thrust_max_n == 4.5
    assert params.gravity_mps2 == G


def test_every_key_of_the_vehicle_file_has_a_comment():
    lines = (ROOT / 'config' / 'vehicle.yaml').read_text().splitlines()
    keys = [i for i, line in enumerate(lines) if line.startswith('      ') and ':' in line
            and not line.strip().startswith('#')]
    assert len(keys) == len(VehicleParams().to_mapping())
    for i in keys:
        assert lines[i - 1].strip().startswith('#') and '[' in lines[i - 1], lines[i]


def test_vehicle_file_errors_name_the_key_and_the_file(tmp_path):
    good = (ROOT / 'config' / 'vehicle.yaml').read_text()
    path = tmp_path / 'heavy.yaml'
    path.write_text(good.replace('mass_kg: 0.5', 'mass_kg: 0.8'))
    assert load_vehicle(path) == replace(VehicleParams(), mass_kg=0.8)

    path.write_text(good.replace('mass_kg: 0.5', 'mas_kg: 0.8'))
    with pytest.raises(ValueError, match=r'heavy\.yaml.*mas_kg.*unknown'):
        load_vehicle(path)
    path.write_text(good.replace('mass_kg: 0.5', 'mass_kg: -0.5'))
    with pytest.raises(ValueError, match=r'heavy\.yaml.*vehicle\.mass_kg.*> 0'):
        load_vehicle(path)
    path.write_text(good.replace('[0.0, 0.0, 0.0]', '[0.0, 0.0]'))
    with pytest.raises(ValueError, match=r'heavy\.yaml.*com_offset_m.*3 finite numbers'):
        load_vehicle(path)
    path.write_text(good.replace('thrust_max_n: 4.5', 'thrust_max_n: lots'))
    with pytest.raises(ValueError, match=r'heavy\.yaml.*thrust_max_n.*number'):
        load_vehicle(path)
    path.write_text(good.replace('/**:', 'sim:'))
    with pytest.raises(ValueError, match=r'heavy\.yaml.*sim.*unknown'):
        load_vehicle(path)
    with pytest.raises(FileNotFoundError, match='missing.yaml'):
        load_vehicle(tmp_path / 'missing.yaml')


@pytest.mark.parametrize(('field', 'value', 'message'), [
    ('mass_kg', 0.0, '> 0'),
    ('mass_kg', float('nan'), 'finite'),
    ('mass_kg', True, 'number'),
    ('inertia_kgm2', (0.001, 0.001, 0.0046), 'rigid body'),
    ('inertia_kgm2', (0.0023, -0.0023, 0.0046), '> 0'),
    ('thrust_max_n', 0.05, 'thrust_min_n'),
    ('thrust_min_n', -0.1, '>= 0'),
    ('motor_tau_down_s', 0.0, '> 0'),
    ('drag_linear_ns_per_m', (0.1, -0.1, 0.1), '>= 0'),
    ('com_offset_m', (0.2, 0.0, 0.0), 'rotors'),
])
def test_bad_vehicle_values_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=rf'^VehicleParams\.{field} .*{message}'):
        VehicleParams(**{field: value})


def test_vehicle_mapping_round_trip():
    params = VehicleParams(mass_kg=0.8, com_offset_m=[0.05, 0, 0])
    assert params.com_offset_m == (0.05, 0.0, 0.0)  # lists become tuples of floats
    mapping = params.to_mapping()
    assert mapping['com_offset_m'] == [0.05, 0.0, 0.0]
    assert VehicleParams.from_mapping(mapping) == params
    assert VehicleParams.from_mapping({}) == VehicleParams()
    with pytest.raises(ValueError, match='^weight: unknown'):
        VehicleParams.from_mapping({'weight': 1.0})


def test_rotor_geometry_is_an_x_with_diagonals_spinning_alike():
    params = VehicleParams()
    arm = 0.17 / math.sqrt(2.0)
    np.testing.assert_allclose(rotor_positions_B(params), [[arm, arm, 0], [arm, -arm, 0],
                                                           [-arm, arm, 0], [-arm, -arm, 0]],
                               rtol=0, atol=1e-15)
    np.testing.assert_allclose(np.linalg.norm(rotor_positions_B(params), axis=1), 0.17, rtol=1e-15)
    signs = yaw_signs()
    assert signs[0] == signs[3] == -1.0 and signs[1] == signs[2] == 1.0  # FL, RR spin CCW


def test_mixer_matches_the_hand_derived_matrix():
    arm, k = 0.17 / math.sqrt(2.0), 0.016
    expected = [[1, 1, 1, 1], [arm, -arm, arm, -arm], [-arm, -arm, arm, arm], [-k, k, k, -k]]
    np.testing.assert_allclose(mixer_matrix(VehicleParams()), expected, rtol=1e-15, atol=0)


def test_mixer_round_trip():
    params = VehicleParams()
    rng = np.random.default_rng(4)
    for thrusts in rng.uniform(0.1, 4.5, size=(200, 4)):
        wrench = wrench_from_thrusts(params, thrusts)
        back = thrusts_from_wrench(params, wrench[0], wrench[1:])
        np.testing.assert_allclose(back, thrusts, rtol=0, atol=1e-12)
    np.testing.assert_allclose(thrusts_from_wrench(params, params.weight_n, [0, 0, 0]),
                               [params.hover_thrust_n] * 4, rtol=1e-15)


@pytest.mark.parametrize(('rotors', 'axis', 'sign', 'per_newton'), [
    ((0, 2), 1, +1, 'arm'),   # left rotors: left side up, positive roll about +x
    ((1, 3), 1, -1, 'arm'),   # right rotors: negative roll
    ((0, 1), 2, -1, 'arm'),   # front rotors: nose up, which is negative pitch about +y in FLU
    ((2, 3), 2, +1, 'arm'),   # rear rotors: nose down, positive pitch
    ((1, 2), 3, +1, 'kappa'),  # clockwise rotors: reaction torque counter-clockwise, +yaw
    ((0, 3), 3, -1, 'kappa'),  # counter-clockwise rotors: negative yaw
])
def test_mixer_torque_signs(rotors, axis, sign, per_newton):
    params = VehicleParams()
    delta = 0.3
    thrusts = np.full(4, 1.0)
    thrusts[list(rotors)] += delta
    wrench = wrench_from_thrusts(params, thrusts) - wrench_from_thrusts(params, np.ones(4))
    scale = params.moment_arm_m if per_newton == 'arm' else params.kappa_m
    expected = np.zeros(4)
    expected[0] = 2 * delta
    expected[axis] = sign * 2 * delta * scale
    np.testing.assert_allclose(wrench, expected, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(('rotors', 'index', 'sign', 'accel_axis', 'accel_sign'), [
    ((0, 2), 3, +1, 1, -1),   # more left thrust: roll right (+roll), drift toward -y (right)
    ((0, 1), 4, -1, 0, -1),   # more front thrust: nose up (-pitch), drift backwards (-x)
    ((1, 2), 5, +1, None, 0),  # clockwise rotors faster: yaw left (+yaw, counter-clockwise)
])
def test_differential_thrust_moves_the_vehicle_the_expected_way(rotors, index, sign,
                                                                accel_axis, accel_sign):
    params = NO_DRAG
    quad = Quadrotor(params, p_W=(0.0, 0.0, 10.0))
    hover = params.hover_thrust_n
    cmd = np.full(4, hover)
    cmd[list(rotors)] += 0.05
    cmd[[i for i in range(4) if i not in rotors]] -= 0.05
    quad.set_state(thrusts_n=cmd)
    quad.arm()
    _run(quad, 0.2, cmd)
    state = quad.twelve_state()
    assert sign * state[index] > 0.01
    assert sign * state[index + 6] > 0.1  # the body rate that produced it
    if accel_axis is not None:
        assert accel_sign * quad.acceleration_W()[accel_axis] > 0.01


# -- closed-form physics ---------------------------------------------------------------------
def test_free_fall_matches_closed_form():
    quad = Quadrotor(NO_DRAG, p_W=(3.0, -2.0, 100.0))  # disarmed, rotors at 0 N: no rotor force
    assert not quad.armed and np.all(quad.thrusts_n == 0.0)
    errors = []

    def check(k):
        t = (k + 1) * DT
        errors.append(abs(quad.p_W[2] - (100.0 - 0.5 * G * t * t)))

    _run(quad, 1.0, [1.0, 2.0, 3.0, 4.0], every=check)  # ignored while disarmed
    assert quad.time_s == pytest.approx(1.0, abs=1e-12)
    assert max(errors) < 1e-9
    assert quad.p_W[2] == pytest.approx(100.0 - 0.5 * G, abs=1e-9)
    assert quad.v_W[2] == pytest.approx(-G, abs=1e-9)
    np.testing.assert_array_equal(quad.p_W[:2], [3.0, -2.0])
    np.testing.assert_allclose(quad.specific_force_B(), 0.0, atol=1e-12)  # weightless


def test_the_integrating_accelerometer_sees_the_touchdown_the_instant_one_misses():
    """Dropped from 0.5 m (disarmed): in free fall both readings are zero; the ground stops the
    vehicle within one 1 ms step, which the instantaneous specific force never shows (it reads
    g, resting) while the mean over the reading's interval carries the whole stop: its
    integral is the velocity the ground took away."""
    quad = Quadrotor(NO_DRAG, p_W=(0.0, 0.0, 0.5))
    dt = 0.002  # a 2 ms IMU period (FCND's; the simulator's is 4 ms): two physics steps
    readings, instants, v_before = [], [], []
    quad.mean_specific_force_B()  # the first reading starts the integration
    for _ in range(300):
        v_before.append(quad.v_W[2])
        quad.step(quad.time_s, dt, [0.0] * 4)
        readings.append(quad.mean_specific_force_B())
        instants.append(quad.specific_force_B())
    landed = next(i for i, r in enumerate(readings) if quad.landed and r[2] > 1.0)
    np.testing.assert_allclose(readings[landed - 1], 0.0, atol=1e-9)  # still falling
    impact_speed = -v_before[landed]
    assert impact_speed == pytest.approx(math.sqrt(2 * G * 0.5), abs=0.03)
    # the reading of the impact interval: (delta v / dt + g), delta v = the impact speed
    # minus what gravity added within the interval before the contact
    spike = readings[landed][2]
    assert spike > 500.0  # about 1,600 m/s^2: no real 6 g accelerometer keeps that (it clips)
    assert (spike - G) * dt == pytest.approx(impact_speed, abs=G * dt)
    assert instants[landed][2] == pytest.approx(G)  # the instant reading: resting already
    np.testing.assert_allclose(readings[-1], [0.0, 0.0, G], atol=1e-9)  # then resting


def test_hover_holds_position_for_ten_seconds():
    params = VehicleParams()  # with drag: it does nothing at zero air-relative velocity
    p0 = np.array([5.0, -7.0, 10.0])
    quad = Quadrotor(params, p_W=p0, yaw_rad=0.7)
    hover = params.weight_n / 4.0
    quad.set_state(thrusts_n=[hover] * 4)
    quad.arm()
    worst = [0.0]

    def check(k):
        worst[0] = max(worst[0], float(np.linalg.norm(quad.p_W - p0)))

    _run(quad, 10.0, [hover] * 4, every=check)
    assert worst[0] < 1e-3
    assert not quad.landed
    np.testing.assert_allclose(quad.twelve_state()[3:6], [0.0, 0.0, 0.7], atol=1e-12)
    np.testing.assert_allclose(quad.specific_force_B(), [0.0, 0.0, G], atol=1e-9)


def test_torque_free_spin_conserves_energy_and_angular_momentum():
    inertia = np.array([0.0023, 0.0031, 0.0046])  # asymmetric; y is the intermediate axis
    params = replace(NO_DRAG, inertia_kgm2=tuple(inertia))
    quad = Quadrotor(params, p_W=(0.0, 0.0, 100.0))
    quad.set_state(q_WB=quat_from_euler_zyx(0.2, -0.3, 1.0), omega_B=[4.0, 0.0, 3.0])

    def invariants():
        omega = quad.omega_B
        energy = 0.5 * float(omega @ (inertia * omega))
        momentum_W = rotation_matrix(quad.q_WB) @ (inertia * omega)
        return energy, momentum_W

    e0, l0 = invariants()
    energy_drift, momentum_drift, omega_y = [], [], []

    def check(k):
        e, lw = invariants()
        energy_drift.append(abs(e - e0) / e0)
        momentum_drift.append(float(np.linalg.norm(lw - l0) / np.linalg.norm(l0)))
        omega_y.append(quad.omega_B[1])

    _run(quad, 2.0, [0.0] * 4, every=check)
    assert max(np.abs(omega_y)) > 0.5  # the body rates really change (no trivial spin)
    assert max(energy_drift) < 1e-8
    assert max(momentum_drift) < 1e-8
    assert abs(np.linalg.norm(quad.q_WB) - 1.0) < 1e-15


@pytest.mark.parametrize(('start', 'target', 'tau'), [(1.0, 3.0, 0.01), (3.0, 1.0, 0.02)])
def test_motor_lag_time_constant(start, target, tau):
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(0.0, 0.0, 100.0))
    quad.set_state(thrusts_n=[start] * 4)
    quad.arm()
    dt = 1e-4
    fractions = []
    _run(quad, tau, [target] * 4, dt=dt,
         every=lambda k: fractions.append((quad.thrusts_n[0] - start) / (target - start)))
    assert abs(fractions[-1] - (1.0 - math.exp(-1.0))) < 0.01
    assert np.all(np.diff(fractions) > 0.0) and fractions[-1] < 1.0  # monotonic, no overshoot
    np.testing.assert_array_equal(quad.thrusts_n, [quad.thrusts_n[0]] * 4)


def test_climb_after_a_thrust_step_integrates_the_exact_rotor_lag():
    params = NO_DRAG
    m, tau = params.mass_kg, params.motor_tau_up_s
    t0_n, tc_n = params.hover_thrust_n, 2.0  # per rotor: hover, then a step up to 2 N
    quad = Quadrotor(params, p_W=(0.0, 0.0, 10.0))
    quad.set_state(thrusts_n=[t0_n] * 4)
    quad.arm()
    _run(quad, 0.05, [tc_n] * 4)
    t = quad.time_s
    # 4 T(s) = 4 (Tc + (T0 - Tc) e^(-s/tau)); v = (1/m) int 4 T - g t, z = z0 + int v
    lag = 1.0 - math.exp(-t / tau)
    v_z = 4.0 * (tc_n * t + (t0_n - tc_n) * tau * lag) / m - G * t
    z = 10.0 + 4.0 * (tc_n * t * t / 2 + (t0_n - tc_n) * tau * (t - tau * lag)) / m - G * t * t / 2
    # RK4 on a known forcing is Simpson's rule: error ~ t h^4 max|f''''| / 2880 = 2e-9 m/s here;
    # thrust evaluated at the wrong stage times is off by ~2e-3
    assert quad.v_W[2] == pytest.approx(v_z, abs=1e-8)
    assert quad.p_W[2] == pytest.approx(z, abs=1e-9)


def test_rotor_commands_are_clipped_when_armed_and_zero_when_disarmed():
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(0.0, 0.0, 100.0))
    quad.set_state(thrusts_n=[2.0] * 4)
    quad.arm()
    _run(quad, 0.5, [-1.0, 0.0, 9.0, 2.0])
    np.testing.assert_allclose(quad.thrust_cmd_n, [0.1, 0.1, 4.5, 2.0])
    np.testing.assert_allclose(quad.thrusts_n, [0.1, 0.1, 4.5, 2.0], atol=1e-9)
    quad.disarm()
    _run(quad, 0.02, [2.0] * 4)  # one tau_down: the idle thrust does not apply
    np.testing.assert_allclose(quad.thrusts_n, np.array([0.1, 0.1, 4.5, 2.0]) / math.e,
                               rtol=1e-9)
    with pytest.raises(ValueError, match='thrust_cmd_n.*finite'):
        quad.step(quad.time_s, DT, [1.0, float('nan'), 1.0, 1.0])
    with pytest.raises(ValueError, match='thrust_cmd_n.*4 numbers'):
        quad.step(quad.time_s, DT, [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match='dt_s'):
        quad.step(quad.time_s, 0.0, [1.0] * 4)


def test_yaw_wraps_across_pi():
    quad = Quadrotor(NO_DRAG, p_W=(0.0, 0.0, 100.0), yaw_rad=3.0)
    quad.set_state(omega_B=[0.0, 0.0, 0.5])
    yaws = [quad.twelve_state()[5]]
    _run(quad, 4.0, [0.0] * 4, every=lambda k: yaws.append(quad.twelve_state()[5]))
    yaws = np.array(yaws)
    assert np.all(yaws > -math.pi) and np.all(yaws <= math.pi)
    assert yaws.max() > 3.1 and yaws.min() < -3.1  # it did cross
    steps = wrap_angle(np.diff(yaws))
    np.testing.assert_allclose(steps, 0.5 * DT, atol=1e-12)  # continuous modulo 2 pi
    assert yaws[-1] == pytest.approx(3.0 + 2.0 - 2.0 * math.pi, abs=1e-9)


def test_wrap_angle_interval():
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(3.0 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-3.0 * math.pi) == pytest.approx(math.pi)
    wrapped = wrap_angle(np.array([-math.pi, 0.5, 7.0, -7.0]))
    np.testing.assert_allclose(wrapped, [math.pi, 0.5, 7.0 - 2 * math.pi, 2 * math.pi - 7.0])
    _, _, yaw = euler_zyx_from_quat(quat_from_euler_zyx(0.0, 0.0, math.pi))
    assert yaw == math.pi


@pytest.mark.parametrize('pitch_deg', [89.9, 90.0, -89.9])
def test_pitch_near_ninety_degrees_stays_finite(pitch_deg):
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(0.0, 0.0, 50.0))
    quad.set_state(q_WB=quat_from_euler_zyx(0.3, math.radians(pitch_deg), -0.5),
                   omega_B=[1.0, 2.0, -1.5], thrusts_n=[params.hover_thrust_n] * 4)
    assert quad.twelve_state()[4] == pytest.approx(math.radians(pitch_deg), abs=1e-9)
    quad.arm()
    for _ in range(100):
        quad.step(quad.time_s, DT, [1.0, 2.0, 1.5, 1.2], [1.0, 0.0, 0.0])
        outputs = np.concatenate([quad.twelve_state(), quad.specific_force_B(),
                                  quad.acceleration_W(), quad.q_WB])
        assert np.all(np.isfinite(outputs))
        assert abs(quad.twelve_state()[4]) <= math.pi / 2


# -- ground contact --------------------------------------------------------------------------
def test_vehicle_rests_on_the_ground_then_takes_off():
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(1.0, 2.0, 0.0))
    assert quad.landed
    quad.arm()
    below = 0.9 * params.hover_thrust_n
    samples = []
    _run(quad, 5.0, [below] * 4, every=lambda k: samples.append(
        (quad.p_W[2], *quad.v_W, quad.landed)))
    samples = np.array(samples)
    assert np.all(samples[:, 0] == 0.0)          # z exactly 0, never negative
    assert np.all(samples[:, 1:4] == 0.0)        # at rest
    assert np.all(samples[:, 4] == 1.0)          # landed throughout
    np.testing.assert_array_equal(quad.p_W, [1.0, 2.0, 0.0])
    np.testing.assert_allclose(quad.specific_force_B(), [0.0, 0.0, G], atol=1e-12)

    above = 1.1 * params.hover_thrust_n
    heights, lifting = [], []
    _run(quad, 1.0, [above] * 4, every=lambda k: (
        heights.append(quad.p_W[2]), lifting.append(quad.thrusts_n.sum() > params.weight_n)))
    assert not quad.landed
    # the rotors spin up from 0.9 to 1.1 hover thrust (tau_up 10 ms): the weight is exceeded
    # after about tau_up ln 2 = 7 ms; from the step after that on, the vehicle climbs
    first = lifting.index(True)
    assert 5 <= first <= 8
    assert np.all(np.array(heights[:first]) == 0.0)
    assert np.all(np.diff(heights[first:]) > 0.0) and heights[first + 1] > 0.0
    # about 0.1 g upwards once the rotors have spun up: z ~ 0.05 g t^2 over 1 s, less the lag
    assert 0.3 < heights[-1] < 0.5


def test_falling_vehicle_stops_at_the_ground():
    quad = Quadrotor(VehicleParams(), p_W=(0.0, 0.0, 2.0))
    quad.set_state(v_W=[1.0, 0.0, 0.0], omega_B=[0.0, 0.0, 1.0])
    heights = []
    _run(quad, 2.0, [0.0] * 4, every=lambda k: heights.append(quad.p_W[2]))
    assert min(heights) == 0.0 and heights[-1] == 0.0
    assert quad.landed
    # horizontal speed and rates decay with ground_damping_tau_s (0.05 s) after touchdown
    assert np.all(np.abs(quad.v_W) < 1e-6) and np.all(np.abs(quad.omega_B) < 1e-6)
    stopped = Quadrotor(VehicleParams(), p_W=(0.0, 0.0, 2.0),
                        config=QuadrotorConfig(ground_damping_tau_s=0.0))
    stopped.set_state(v_W=[1.0, 0.0, 0.0])
    _run(stopped, 1.0, [0.0] * 4)
    assert stopped.landed and np.all(stopped.v_W == 0.0)


def _tilt_deg(quad: Quadrotor) -> float:
    x, y = quad.q_WB[0], quad.q_WB[1]
    return math.degrees(math.acos(1.0 - 2.0 * (x * x + y * y)))


@pytest.mark.parametrize('tilt_deg, legs, rest_deg', [
    (20.0, True, 0.0),     # the legs level it
    (50.0, True, 0.0),
    (80.0, True, 80.0),    # beyond the tip-over angle (57 deg): lies as it fell
    (20.0, False, 20.0),   # no legs: rests as it came down
])
def test_the_landing_gear_levels_a_vehicle_resting_on_it(tilt_deg, legs, rest_deg):
    config = QuadrotorConfig(gear_tip_angle_rad=1.0 if legs else 0.0)
    quad = Quadrotor(VehicleParams(), config=config, p_W=(0.0, 0.0, 0.3),
                     yaw_rad=0.5)
    quad.set_state(q_WB=quat_from_euler_zyx(math.radians(tilt_deg), 0.0, 0.5))
    quad.arm()
    rng = np.random.default_rng(3)
    hover = VehicleParams().hover_thrust_n
    q_gyro = quad.q_WB.copy()  # the attitude a gyro's readings give
    for _ in range(1000):  # 1 s of chattering rotors below the weight on the ground
        before = quad.omega_B.copy()
        quad.step(0.0, 0.001, rng.uniform(0.1, hover, size=4))
        q_gyro = quat_multiply(q_gyro, quat_from_rotation_vector(
            0.5 * (before + quad.omega_B) * 0.001))
    assert quad.landed
    # the levelling is a turn the body rates (a gyro) see
    assert np.degrees(np.linalg.norm(attitude_error(quad.q_WB, q_gyro))) < 1.0
    # levelled to within 0.5 deg; else about as it came down (the rotors' torques still turn
    # it a few degrees against the ground's damping)
    assert _tilt_deg(quad) == pytest.approx(rest_deg, abs=0.5 if rest_deg == 0 else 5.0)
    yaw = math.atan2(2 * (quad.q_WB[3] * quad.q_WB[2] + quad.q_WB[0] * quad.q_WB[1]),
                     1 - 2 * (quad.q_WB[1] ** 2 + quad.q_WB[2] ** 2))
    if legs and tilt_deg < 57:
        assert np.abs(quad.omega_B[:2]).max() < 1e-3  # at rest, level
        assert abs(yaw - 0.5) < 0.2  # the heading is kept (the yaw rate still decays)


# -- centre of mass, drag, wind --------------------------------------------------------------
def test_com_offset_creates_the_expected_moment():
    offset = 0.05  # FCND scenario 4: the centre of mass 5 cm forward
    params = replace(NO_DRAG, com_offset_m=(offset, 0.0, 0.0))
    quad = Quadrotor(params, p_W=(0.0, 0.0, 10.0))
    hover = params.hover_thrust_n
    quad.set_state(thrusts_n=[hover] * 4)
    quad.arm()
    quad.step(0.0, DT, [hover] * 4)
    # tau_y about the com = -(c x F)_y = +c_x * m g: the heavy nose drops (positive pitch in FLU)
    expected_rate = offset * params.weight_n / params.inertia_kgm2[1] * DT
    np.testing.assert_allclose(quad.omega_B, [0.0, expected_rate, 0.0], rtol=1e-9, atol=1e-15)

    # the mixer compensates with the moment about the geometric centre: front rotors work harder
    thrusts = thrusts_from_wrench(params, params.weight_n, [0.0, -offset * params.weight_n, 0.0])
    assert thrusts[0] > hover > thrusts[2]
    balanced = Quadrotor(params, p_W=(0.0, 0.0, 10.0))
    balanced.set_state(thrusts_n=thrusts)
    balanced.arm()
    _run(balanced, 2.0, thrusts)
    np.testing.assert_allclose(balanced.omega_B, 0.0, atol=1e-12)
    np.testing.assert_allclose(balanced.p_W, [0.0, 0.0, 10.0], atol=1e-9)


def test_drag_decelerates_exponentially():
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(0.0, 0.0, 100.0))  # disarmed: drag and gravity only
    quad.set_state(v_W=[4.0, -2.0, 0.0])
    _run(quad, 1.0, [0.0] * 4)
    d_x, d_y, _ = params.drag_linear_ns_per_m
    np.testing.assert_allclose(quad.v_W[:2], [4.0 * math.exp(-d_x / params.mass_kg),
                                              -2.0 * math.exp(-d_y / params.mass_kg)],
                               rtol=1e-10)
    # vertically: terminal-velocity approach, v = -(m g / d) (1 - exp(-d t / m))
    d_z = params.drag_linear_ns_per_m[2]
    v_terminal = params.weight_n / d_z
    assert quad.v_W[2] == pytest.approx(-v_terminal * (1 - math.exp(-d_z / params.mass_kg)),
                                        rel=1e-10)


def test_wind_pushes_on_the_air_relative_velocity():
    params = VehicleParams()
    hover = params.hover_thrust_n
    quad = Quadrotor(params, p_W=(0.0, 0.0, 10.0))
    quad.set_state(thrusts_n=[hover] * 4)
    quad.arm()
    wind = (2.0, -1.0, 0.0)
    quad.step(0.0, DT, [hover] * 4, wind)
    d = np.array(params.drag_linear_ns_per_m)
    np.testing.assert_allclose(quad.acceleration_W(), d * (np.array(wind) - quad.v_W) / 0.5,
                               atol=1e-12)
    _run(quad, 20.0, [hover] * 4, wind, dt=0.01)  # 1 kHz substeps inside each 10 ms step
    # carried along with the air: v = wind (1 - exp(-d t / m)), level and at hover thrust
    t = quad.time_s
    np.testing.assert_allclose(quad.v_W, np.array(wind) * (1 - np.exp(-d * t / 0.5)),
                               rtol=1e-9, atol=1e-12)


def test_one_long_step_equals_its_substeps():
    params = VehicleParams()
    quads = [Quadrotor(params, p_W=(0.0, 0.0, 10.0)) for _ in range(2)]
    for quad in quads:
        quad.set_state(thrusts_n=[1.0, 1.3, 1.2, 1.1], omega_B=[0.3, -0.2, 0.1])
        quad.arm()
    cmd, wind = [1.5, 1.0, 1.4, 1.2], (1.0, 2.0, -0.5)
    quads[0].step(0.0, 0.004, cmd, wind)
    for k in range(4):
        quads[1].step(k * DT, DT, cmd, wind)
    np.testing.assert_array_equal(quads[0].twelve_state(), quads[1].twelve_state())
    np.testing.assert_array_equal(quads[0].thrusts_n, quads[1].thrusts_n)


def test_wind_is_deterministic_for_a_seed():
    config = WindConfig(mean_W=(3.0, 0.0, 0.0), gust_std_mps=(1.0, 1.0, 0.3), seed=11)
    times = np.arange(0.0, 5.0, 0.01)
    first = np.array([v for v in map(WindModel(config).velocity_W, times)])
    model = WindModel(config)
    again = np.array([model.velocity_W(t) for t in times])
    np.testing.assert_array_equal(first, again)
    given = WindModel(config, np.random.default_rng(11))  # an explicit stream replaces the seed
    np.testing.assert_array_equal([given.velocity_W(t) for t in times], first)
    other = WindModel(replace(config, seed=12))
    assert not np.allclose([other.velocity_W(t) for t in times], first)
    np.testing.assert_array_equal(model.velocity_W(times[-1]), first[-1])  # same time, same wind
    with pytest.raises(ValueError, match='earlier'):
        model.velocity_W(1.0)
    calm = WindModel(WindConfig(mean_W=(1.0, 2.0, 0.0)))
    np.testing.assert_array_equal(calm.velocity_W(0.0), [1.0, 2.0, 0.0])
    np.testing.assert_array_equal(calm.velocity_W(100.0), [1.0, 2.0, 0.0])


def test_gust_statistics_match_the_configuration():
    std = np.array([1.5, 0.8, 0.3])
    tau, dt = 2.0, 0.1
    model = WindModel(WindConfig(mean_W=(3.0, -1.0, 0.0), gust_std_mps=tuple(std),
                                 gust_tau_s=tau, seed=3))
    samples = np.array([model.velocity_W(k * dt) for k in range(200_000)])  # 10,000 tau
    gusts = samples - [3.0, -1.0, 0.0]
    np.testing.assert_allclose(gusts.std(axis=0), std, rtol=0.10)
    np.testing.assert_allclose(gusts.mean(axis=0), 0.0, atol=0.1 * std.max())
    lag = round(tau / dt)  # autocorrelation after one correlation time: e^-1
    for axis in range(3):
        x = gusts[:, axis]
        rho = np.corrcoef(x[:-lag], x[lag:])[0, 1]
        assert rho == pytest.approx(math.exp(-1.0), abs=0.05)


@pytest.mark.parametrize(('field', 'value'), [
    ('gust_std_mps', (1.0, -1.0, 0.0)), ('gust_tau_s', 0.0), ('seed', -1),
    ('mean_W', (1.0, float('inf'), 0.0)),
])
def test_bad_wind_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=rf'^WindConfig\.{field} must be '):
        WindConfig(**{field: value})


# -- rotations -------------------------------------------------------------------------------
def test_rotation_helpers_agree_with_scipy():
    rng = np.random.default_rng(9)
    for roll, pitch, yaw in rng.uniform([-3, -1.5, -3], [3, 1.5, 3], size=(50, 3)):
        q = quat_from_euler_zyx(roll, pitch, yaw)
        ref = Rotation.from_euler('ZYX', [yaw, pitch, roll])
        np.testing.assert_allclose(rotation_matrix(q), ref.as_matrix(), atol=1e-14)
        np.testing.assert_allclose(euler_zyx_from_quat(q), [roll, pitch, yaw], atol=1e-12)
    a, b = Rotation.random(2, random_state=5)
    np.testing.assert_allclose(rotation_matrix(quat_multiply(a.as_quat(), b.as_quat())),
                               (a * b).as_matrix(), atol=1e-14)
    # FLU body x (forward) at yaw 90 degrees points north (ENU +y)
    np.testing.assert_allclose(rotation_matrix(quat_from_euler_zyx(0, 0, math.pi / 2)) @ [1, 0, 0],
                               [0, 1, 0], atol=1e-15)


# -- motor noise -----------------------------------------------------------------------------
def _hover_with_noise(seed: int, noise: float, seconds: float = 1.0, armed: bool = True,
                      params: VehicleParams | None = None):
    params = params or VehicleParams()
    quad = Quadrotor(params, QuadrotorConfig(motor_noise_n=noise), p_W=(0.0, 0.0, 10.0),
                     seed=seed)
    if armed:
        quad.arm()
        quad.set_state(thrusts_n=[params.hover_thrust_n] * 4)
    thrusts = []
    for _ in range(round(seconds / DT)):
        quad.step(quad.time_s, DT, [params.hover_thrust_n] * 4)
        thrusts.append(quad.thrusts_n.copy())
    return quad, np.array(thrusts)


def test_motor_noise_is_fcnd_uniform_seeded_and_unbiased_through_a_symmetric_lag():
    hover = VehicleParams().hover_thrust_n
    quad_a, a = _hover_with_noise(3, 0.25, 5.0)
    _, b = _hover_with_noise(3, 0.25, 5.0)
    _, c = _hover_with_noise(4, 0.25, 5.0)
    np.testing.assert_array_equal(a, b)  # the same seed, the same run
    assert not np.array_equal(a, c)
    deviation = a - hover
    # uniform +-0.25 N per 1 ms step through the 10/20 ms rotor lag: a few hundredths of a
    # newton; the lag rises faster than it falls, so the mean thrust is a little higher (as in
    # FCND, whose rotors have the same lag): a disturbance the altitude integral takes out
    assert 0.01 < deviation.std() < 0.06
    assert 0.02 < deviation.mean() < 0.06
    assert np.abs(deviation).max() < 0.25
    symmetric = VehicleParams(motor_tau_down_s=0.01)
    _, f = _hover_with_noise(3, 0.25, 5.0, params=symmetric)
    assert abs((f - symmetric.hover_thrust_n).mean()) < 0.005  # no bias from the noise itself
    quiet, d = _hover_with_noise(3, 0.0)
    np.testing.assert_allclose(d, hover, atol=1e-12)
    disarmed, e = _hover_with_noise(3, 0.25, armed=False)
    assert np.abs(e).max() == 0.0  # a disarmed vehicle's rotors make no noise
    with pytest.raises(ValueError, match='motor_noise_n'):
        QuadrotorConfig(motor_noise_n=-0.1)


def test_the_written_out_rk4_is_the_classical_rk4_of_the_rates():
    # Quadrotor._rk4 writes the equations out at each stage; a textbook RK4 over _rates (the
    # one statement of the equations) must give the same step, to rounding
    quad = Quadrotor(VehicleParams(com_offset_m=(0.01, -0.02, 0.0), inertia_kgm2=(
        0.002, 0.003, 0.005)))
    rng = np.random.default_rng(5)
    for _ in range(50):
        s = rng.normal(size=13)
        s[3:7] /= np.linalg.norm(s[3:7])
        w0, w_mid, w_end = (tuple(rng.normal(size=4)) for _ in range(3))
        wind, h = tuple(rng.normal(size=3)), 1e-3 * rng.uniform(0.5, 2.0)

        def rates(y, wrench, wind=wind):
            return np.array([*y[7:10], *quad._rates(*y[3:13], wrench, wind)])

        k1 = rates(s, w0)
        k2 = rates(s + 0.5 * h * k1, w_mid)
        k3 = rates(s + 0.5 * h * k2, w_mid)
        k4 = rates(s + h * k3, w_end)
        expected = s + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        step = quad._rk4(s.tolist(), w0, w_mid, w_end, wind, h)
        np.testing.assert_allclose(step, expected, rtol=0.0, atol=1e-14)


# -- the recorded reference flight -------------------------------------------------------------
REFERENCE = ROOT / 'test' / 'data' / 'sim_reference_flight.npz'
#: The control period the reference was recorded at [s] (the default until the 250 Hz step).
REFERENCE_PERIOD_S = 0.002
#: The two recorded flights: name, motor noise [N], faults, periods of 2 ms (the spike of one
#: 2 ms sample, the default duration then).
REFERENCE_FLIGHTS = (
    ('noisy', 0.25, ('imu-spike@0.5:0.002', 'gps-glitch@1.5:0.5', 'wind-gust@1.0:1.0',
                     'mag-disturbance@3.0:0.5', 'motor-degraded:2@3.2'), 2000),
    ('quiet', 0.0, (), 1500))
#: Ground truth and IMU biases are kept every TRUTH_EVERY-th period (the file stays small;
#: the IMU's readings of every period follow the physics in between).
TRUTH_EVERY = 10
_ROLL, _PITCH, _YAW = (1, -1, 1, -1), (-1, -1, 1, 1), (-1, 1, 1, -1)  # mixer sign patterns


def _reference_command(t_s: float, hover: float) -> list[float]:
    """The thrusts [N] the reference flight commands at t_s [s]: hover, a climb, strong roll,
    pitch and yaw torques, saturation at both limits, a drop to a touchdown, rest, take-off."""
    if t_s < 0.2:
        return [hover + 0.2 * math.sin(2 * math.pi * 3 * t_s)] * 4
    if t_s < 0.5:
        return [2.2] * 4
    for start, pattern, size in ((0.5, _ROLL, 0.8), (0.6, _PITCH, 0.8), (0.7, _YAW, 1.0)):
        if start <= t_s < start + 0.1:
            sign = 1.0 if t_s < start + 0.05 else -1.0
            return [hover + sign * size * p for p in pattern]
    if t_s < 1.0:
        return [hover + 0.3 * math.sin(2 * math.pi * 5 * t_s + i) for i in range(4)]
    if t_s < 1.1:
        return [4.5] * 4  # saturated: every rotor at thrust_max_n
    if t_s < 1.2:
        return [0.0, 0.0, 4.5, 0.0]  # below the minimum: clipped to thrust_min_n
    if t_s < 3.0:
        return [0.3] * 4  # sink, touch down, rest
    return [2.0 + 0.2 * math.sin(2 * math.pi * 2 * t_s + i) for i in range(4)]


def _reference_flight(noise_n: float, faults: tuple[str, ...], periods: int
                      ) -> dict[str, np.ndarray]:
    """Fly the reference flight on the default city (seed 1, gusty wind) and record it."""
    from quad_common.world_io import load_world
    from quad_sim.faults import parse_faults
    from quad_sim.sensors import ImuConfig, SensorConfig
    from quad_sim.simulator import SimConfig, Simulator
    vehicle = VehicleParams()
    # as recorded: 2 ms periods with the IMU at 500 Hz and FCND's per-sample sigmas at that
    # rate (the defaults then; now 4 ms, 250 Hz and the same noise densities)
    imu_500 = ImuConfig(rate_hz=500.0, accel_sigma=(0.5, 0.5, 1.5), gyro_sigma=(0.5, 0.5, 0.5))
    sim = Simulator(load_world('default_city'), vehicle, SensorConfig(imu=imu_500),
                    SimConfig(control_period_s=REFERENCE_PERIOD_S,
                              start_position_m=(-160.5, -240.5, 1.0), seed=1,
                              motor_noise_n=noise_n, gear_tip_angle_rad=0.0),  # as recorded
                    WindConfig(mean_W=(2.0, -1.0, 0.3), gust_std_mps=(1.0, 1.0, 0.3),
                               gust_tau_s=1.5), parse_faults(faults))
    sim.quad.arm()
    rec: dict[str, list] = {k: [] for k in ('events', 'truth', 'landed', 'imu', 'imu_clipped',
                                            'imu_bias', 'gps_deg', 'gps', 'mag')}
    kinds = ('ground_truth', 'imu', 'gps', 'magnetometer')
    for k in range(periods):
        t_s = k * REFERENCE_PERIOD_S
        if 2.6 <= t_s < 2.8:
            sim.quad.disarm()
        elif 2.8 <= t_s < 2.8 + REFERENCE_PERIOD_S:
            sim.quad.arm()
        sim.set_command(_reference_command(t_s, vehicle.hover_thrust_n))
        if k % 7 == 0:
            sim.set_command([math.nan] * 4)  # rejected: the last valid command is kept
        for out in sim.advance():
            if out.kind == 'barometer':  # newer than the recording, on its own random
                continue  # stream: everything else must fly as recorded beside it
            rec['events'].append((kinds.index(out.kind), out.t_ns))
            d = out.data
            if out.kind == 'ground_truth':
                rec['landed'].append(d['landed'])
                if k % TRUTH_EVERY == 0:
                    rec['truth'].append(np.concatenate([d['p_W'], d['q_WB'], d['v_W'],
                                                        d['omega_B'], d['thrusts_n'],
                                                        d['twelve'][3:6]]))
            elif out.kind == 'imu':
                rec['imu'].append(np.concatenate([d.accel_B, d.gyro_B]))
                rec['imu_clipped'].append(d.clipped)
                if k % TRUTH_EVERY == 0:
                    rec['imu_bias'].append(np.concatenate([d.accel_bias, d.gyro_bias]))
            elif out.kind == 'gps':
                rec['gps_deg'].append((d.lat_deg, d.lon_deg))
                rec['gps'].append(np.concatenate([[d.alt_m], d.v_enu, d.p_enu_measured,
                                                  d.position_covariance_enu,
                                                  d.velocity_covariance]))
            else:
                rec['mag'].append(np.concatenate([d.field_B, d.field_covariance]))
    return {key: np.array(value) for key, value in rec.items()}


def _record_reference() -> None:
    """Write REFERENCE from the current implementation (run once, by hand)."""
    arrays = {}
    for name, noise, faults, periods in REFERENCE_FLIGHTS:
        for key, value in _reference_flight(noise, faults, periods).items():
            arrays[f'{name}_{key}'] = value
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **arrays)


#: Tolerances of the reference flight, absolute. Reordered float operations (a sum written out
#: instead of numpy's matrix product) change the last bits of a step, and along a trajectory
#: such a difference can grow; 1e-9 in SI units (m, m/s, rad, N, m/s^2, rad/s) over these 3,500
#: periods leaves room for that, while any change of the model or of the random streams (one
#: normal drawn out of turn) misses it by many orders of magnitude. The field [T] is checked at
#: 1e-15 T (1e-9 uT), the fix's latitude and longitude at 1e-13 deg (about 1e-8 m; a few units
#: in the last place of a longitude near 122 deg). The rewrite on floats of issue 17 flies the
#: ground truth bit for bit; its IMU readings differ by up to 2e-14 m/s^2 and its field by
#: 7e-21 T (the rotation into the body summed in another order).
REFERENCE_ATOL = {'truth': 1e-9, 'imu': 1e-9, 'imu_bias': 1e-9, 'gps': 1e-9, 'gps_deg': 1e-13,
                  'mag': 1e-15}


def test_the_simulator_flies_its_recorded_reference_flight():
    # recorded by _record_reference from the numpy implementation of commit 9fbc704, before
    # issue 17's rewrite on floats
    reference = np.load(REFERENCE)
    for name, noise, faults, periods in REFERENCE_FLIGHTS:
        flown = _reference_flight(noise, faults, periods)
        assert set(flown) == {key.removeprefix(f'{name}_') for key in reference
                              if key.startswith(f'{name}_')}
        for key, value in flown.items():
            expected = reference[f'{name}_{key}']
            if key in REFERENCE_ATOL:
                np.testing.assert_allclose(value, expected, rtol=0.0, atol=REFERENCE_ATOL[key],
                                           err_msg=f'{name} {key}')
            else:  # the outputs' kinds and times, the landed and clipped flags: exactly
                np.testing.assert_array_equal(value, expected, err_msg=f'{name} {key}')


def test_the_collision_check_finds_every_building_the_boxes_do():
    """Simulator.collision skips the boxes inside its free sphere: along a seeded random walk
    through the default city, started inside buildings, on their walls and far from them, and
    with jumps, it answers as the plain search does at every step."""
    from quad_common.world_io import load_world
    from quad_sim.sensors import SensorConfig
    from quad_sim.simulator import SimConfig, Simulator
    world = load_world('default_city')
    sim = Simulator(world, VehicleParams(), SensorConfig(), SimConfig(seed=3))
    rng = np.random.default_rng(7)
    answers = {'inside': 0, 'searched outside': 0, 'skipped': 0}
    p = np.zeros(3)
    for k in range(6000):
        box = int(rng.integers(len(world)))
        if k % 300 == 0:  # into a building
            p = world.centers[box] + rng.uniform(-0.5, 0.5, 3) * world.half_sizes[box]
        elif k % 300 == 100:  # onto a wall, or just off it
            p = world.centers[box].copy()
            p[0] = world.upper[box][0] + rng.uniform(-0.05, 0.05)
        elif k % 300 == 200:  # far: 30-60 m above the roofs
            p = p + [0.0, 0.0, 30.0 + 30.0 * rng.random()]
        else:
            p = p + rng.normal(0.0, 0.3, 3)
        p[2] = abs(p[2])
        sim.quad.set_state(p_W=p)
        sim.t_ns += 4_000_000
        free = sim._free
        skipped = free is not None and float(np.sum((p - free[:3]) ** 2)) < free[3] ** 2
        rows = world.boxes_containing(p)
        expected = int(world.ids[rows[0]]) if len(rows) else -1
        assert sim.collision() == expected, (k, p)
        kind = 'inside' if expected >= 0 else 'skipped' if skipped else 'searched outside'
        answers[kind] += 1
    assert all(n > 100 for n in answers.values()), answers

"""The cascade closed around the simulator's dynamics (no noise): hover, steps, attitude, the
heavy-vehicle thrust scale, spin recovery, the rotor model; and the cascade, mixer and Pid
against outputs recorded from their numpy implementation (test/data/cascade_reference.npz)."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    quat_normalize,
    rotation_matrix,
    wrap_angle,
)
from quad_common.vehicle import VehicleParams, mixer_matrix
from quad_control.cascade import Cascade, CascadeConfig, Setpoint, sqrt_rate
from quad_control.mixer import allocate, largest_torque
from quad_control.pid import Pid, PidConfig
from quad_sim.dynamics import Quadrotor

DT = 0.002  # 500 Hz control, 1 kHz physics


def fly(quad: Quadrotor, cascade: Cascade, setpoint: Setpoint, seconds: float):
    """Run the loop; yield (t, p_W, roll, yaw, omega) after every control period."""
    t = 0.0
    for _ in range(round(seconds / DT)):
        thrusts = cascade.update(DT, setpoint, quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
        quad.step(t, DT, thrusts, np.zeros(3))
        t += DT
        roll, _, yaw = euler_zyx_from_quat(quad.q_WB)
        yield t, quad.p_W.copy(), roll, yaw, quad.omega_B.copy()


def hovering_quad(p_W, params=None) -> Quadrotor:
    params = params or VehicleParams()
    quad = Quadrotor(params, p_W=p_W)
    quad.arm()
    quad.set_state(thrusts_n=np.full(4, params.hover_thrust_n))
    return quad


def test_hover_holds_its_position():
    quad = hovering_quad([0.0, 0.0, 1.0])
    errors = [np.linalg.norm(p - [0, 0, 1]) for _, p, *_ in
              fly(quad, Cascade(quad.params), Setpoint(np.array([0, 0, 1.0])), 5.0)]
    assert max(errors) < 1e-3


@pytest.mark.parametrize('mass_kg', [0.5, 0.8, 1.1])
def test_a_2_m_step_settles_within_10_cm(mass_kg):
    # a horizontal step at constant height (FCND scenario 4's bar: position error < 0.1 m),
    # also for vehicles heavier than the controller's model (its altitude integrals, read as
    # a thrust scale); 1.1 kg is the masses scenario's heaviest
    params = VehicleParams(mass_kg=mass_kg)
    quad = hovering_quad([0.0, 0.0, 2.0], params)
    target = np.array([2.0, 1.0, 2.0])
    cascade = Cascade(VehicleParams())
    samples = list(fly(quad, cascade, Setpoint(target), 3.0))
    late = [np.linalg.norm(p - target) for t, p, *_ in samples if t >= 1.5]
    assert max(late) < 0.1
    # the thrust scale is the mass ratio (measured: within 0.1 %)
    assert cascade.thrust_scale == pytest.approx(mass_kg / 0.5, rel=0.01)


def test_yaw_turns_the_short_way_across_pi():
    quad = hovering_quad([0.0, 0.0, 1.0])
    quad.set_state(q_WB=np.array([0, 0, math.sin(3.0 / 2), math.cos(3.0 / 2)]))  # yaw 3.0
    samples = list(fly(quad, Cascade(quad.params), Setpoint(np.array([0, 0, 1.0]),
                                                            yaw_rad=-3.0), 4.0))
    yaws = np.unwrap([y for *_, y, _ in samples])
    assert yaws.max() < 3.0 + 2 * math.pi - 6.0 + 0.3  # went up through pi, not down through 0
    assert abs(math.remainder(samples[-1][3] + 3.0, 2 * math.pi)) < 0.1


def test_the_tilt_never_exceeds_its_limit_and_bad_input_is_refused():
    quad = hovering_quad([0.0, 0.0, 5.0])
    cascade = Cascade(quad.params)
    tilts = [math.acos(min(1.0, quad.R_WB[2, 2])) for _ in
             fly(quad, cascade, Setpoint(np.array([50.0, 0, 5.0])), 1.0)]
    assert max(tilts) < 0.7 + 0.05
    with pytest.raises(ValueError, match='not finite'):
        cascade.update(DT, Setpoint(np.array([np.nan, 0, 0])), quad.p_W, quad.v_W, quad.q_WB,
                       quad.omega_B)


def test_yaw_turns_a_half_turn_one_way_without_overshoot():
    # a goal exactly half a turn away: the wrapped error flips sign at every crossing of pi;
    # the loop keeps turning the way it started (measured: settled within 0.05 rad in 1.1 s)
    quad = hovering_quad([0.0, 0.0, 1.0])
    samples = list(fly(quad, Cascade(quad.params), Setpoint(np.array([0, 0, 1.0]),
                                                            yaw_rad=math.pi), 3.0))
    yaws = np.unwrap([0.0] + [y for *_, y, _ in samples])
    direction = math.copysign(1.0, yaws[-1])
    assert abs(abs(yaws[-1]) - math.pi) < 0.01
    assert (direction * yaws).min() > -0.01 and (direction * yaws).max() < math.pi + 0.05
    times = [t for t, *_ in samples]
    assert all(abs(abs(y) - math.pi) < 0.05 for t, y in zip(times, yaws[1:], strict=True)
               if t >= 1.5)


def test_a_30_rad_s_spin_is_stopped_in_time():
    # FCND scenario 2 without noise: position loops off, a 30 rad/s roll rate at the start;
    # the bar is |roll| < 0.025 rad and |p| < 2.5 rad/s from 0.25 s on; the tilt loop brakes
    # with the rotors' torque (measured: both hold from 0.20 s, the roll peaking at 1.3 rad)
    config = CascadeConfig(kp_pos_xy=0.0, kp_pos_z=0.0, ki_pos_z=0.0, kp_vel_xy=0.0,
                           kp_vel_z=0.0)
    quad = hovering_quad([0.0, 0.0, 1.0])
    quad.set_state(omega_B=[30.0, 0.0, 0.0])
    late = [(roll, omega[0]) for t, _, roll, _, omega in
            fly(quad, Cascade(quad.params, config), Setpoint(np.array([0, 0, 1.0])), 1.0)
            if t >= 0.22]
    assert max(abs(r) for r, _ in late) < 0.025
    assert max(abs(p) for _, p in late) < 2.5


def test_the_rotor_model_follows_the_simulated_rotors():
    # the controller's model of the rotor lag (VehicleParams' 10 ms up, 20 ms down, commands
    # held for a period) is the simulator's: through a hard step with saturated rotors it
    # stays on the simulated thrusts (noise-free; the rotors start at the first command, as
    # in the scenarios)
    quad = hovering_quad([0.0, 0.0, 5.0])
    cascade = Cascade(quad.params)
    setpoint = Setpoint(np.array([3.0, -2.0, 6.0]), yaw_rad=1.0)
    gaps = []
    for k in range(500):
        thrusts = cascade.update(DT, setpoint, quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
        if k == 0:
            quad.set_state(thrusts_n=thrusts)
        quad.step(k * DT, DT, thrusts, np.zeros(3))
        gaps.append(np.abs(cascade.rotor_thrusts_n - quad.thrusts_n).max())
    assert max(gaps) < 1e-9


def test_sqrt_rate_is_linear_near_zero_and_braking_beyond():
    gain, decel = 25.0, 200.0
    linear = decel / gain ** 2
    assert sqrt_rate(0.5 * linear, gain, decel) == pytest.approx(gain * 0.5 * linear)
    # continuous with a continuous slope where the two laws meet
    below, above = sqrt_rate(linear - 1e-7, gain, decel), sqrt_rate(linear + 1e-7, gain, decel)
    assert above == pytest.approx(below, abs=1e-5)
    assert (above - below) / 2e-7 == pytest.approx(gain, rel=1e-3)
    # far out: the speed from which the deceleration stops at the linear law's start
    error = 1.0
    rate = sqrt_rate(error, gain, decel)
    assert rate == pytest.approx(math.sqrt(2 * decel * (error - linear / 2)))
    assert rate < gain * error
    assert sqrt_rate(error, gain, 0.0) == gain * error  # no deceleration given: linear
    assert sqrt_rate(error, 0.0, decel) == 0.0  # the loop is off


# -- the recorded reference: the float rewrite of issue 17 computes what the numpy code did ----
# The outputs below were recorded once from the numpy implementation (before the rewrite on Python
# floats), by ``.venv/bin/python test/quad_control/test_control_cascade.py --record``; the inputs
# are regenerated here from the seed (numpy's default_rng, pinned in requirements.lock). The
# tolerance is 1e-9 (relative and absolute; thrusts in N, integrals in m/s^2): the rewrite reorders
# float operations (math.hypot for the norms, sums of products for the matrix products, math.exp
# for numpy's exp), which moves results by a few ulps, and the closed loops carry that on
# (measured: at most 1.3e-13 absolute, 5e-13 relative, 90 % of the random cases bit for bit); 1e-9
# leaves three orders of margin above that and is far below anything a flight could tell apart,
# while a changed branch, limit or gain moves some output by more.
# Re-recording records the code as it is: only for a change of behaviour that is meant.
REFERENCE = Path(__file__).resolve().parents[1] / 'data' / 'cascade_reference.npz'
REFERENCE_SEED = 17
REFERENCE_TOLERANCE = 1e-9


def _log_uniform(rng, low, high):
    return 10.0 ** rng.uniform(math.log10(low), math.log10(high))


def _direction(rng, size=3):
    v = rng.normal(size=size)
    return v / np.linalg.norm(v)


def _random_vehicle(rng) -> VehicleParams:
    if rng.random() < 0.5:
        return VehicleParams()
    ixx, iyy = rng.uniform(0.001, 0.006, size=2)
    izz = rng.uniform(max(abs(ixx - iyy), 0.3 * (ixx + iyy)), ixx + iyy)
    thrust_min = rng.uniform(0.01, 0.5)
    return VehicleParams(mass_kg=rng.uniform(0.3, 1.5), arm_length_m=rng.uniform(0.1, 0.3),
                         inertia_kgm2=(ixx, iyy, izz), kappa_m=rng.uniform(0.005, 0.03),
                         thrust_min_n=thrust_min, thrust_max_n=thrust_min + rng.uniform(1.5, 8),
                         motor_tau_up_s=rng.uniform(0.005, 0.03),
                         motor_tau_down_s=rng.uniform(0.005, 0.04))


def _random_config(rng) -> CascadeConfig:
    kind = rng.random()
    # the numpy implementation had no ground contact: recorded with it off
    if kind < 0.35:
        return CascadeConfig(ground_contact_speed_mps=0.0)
    if kind < 0.5:  # FCND scenarios 1 and 2: the position loops off
        return CascadeConfig(kp_pos_xy=0.0, kp_pos_z=0.0, ki_pos_z=0.0, kp_vel_xy=0.0,
                             kp_vel_z=0.0, ki_vel_z=rng.choice([0.0, 20.0]),
                             ground_contact_speed_mps=0.0)
    d = CascadeConfig()

    def gain(default):  # off one time in five
        return 0.0 if rng.random() < 0.2 else rng.uniform(0.2, 2.0) * default

    kp_vel_xy, kp_vel_z = gain(d.kp_vel_xy), gain(d.kp_vel_z)
    return CascadeConfig(
        kp_pos_xy=gain(d.kp_pos_xy) if kp_vel_xy > 0 else 0.0,
        kp_pos_z=gain(d.kp_pos_z) if kp_vel_z > 0 else 0.0,
        ki_pos_z=gain(d.ki_pos_z), ki_vel_z=gain(d.ki_vel_z), kp_vel_xy=kp_vel_xy,
        kp_vel_z=kp_vel_z, kp_bank=gain(d.kp_bank), kp_yaw=gain(d.kp_yaw),
        kp_pqr=tuple(gain(k) for k in d.kp_pqr), max_tilt_rad=rng.uniform(0.1, 1.5),
        max_ascent_mps=rng.uniform(0.0, 10.0), max_descent_mps=rng.uniform(0.0, 5.0),
        max_speed_xy_mps=rng.uniform(0.0, 15.0), max_accel_xy_mps2=rng.uniform(0.0, 25.0),
        integral_limit_mps2=rng.uniform(0.0, 20.0),
        max_collective_shift_n=rng.choice([0.0, rng.uniform(0.0, 3.0)]),
        integrate_within_m=rng.uniform(0.0, 2.0), position_brake_ratio=rng.uniform(0.0, 1.0),
        tilt_brake_ratio=rng.uniform(0.0, 1.0), accel_filter_s=rng.choice([0.0, 0.002, 0.05]),
        motor_lag_target_s=rng.choice([0.0, 0.005, 0.05]),
        gyro_lag_s=rng.choice([0.0, 0.004, 0.02]), ground_contact_speed_mps=0.0)


def _random_attitude(rng) -> np.ndarray:
    kind = rng.random()
    yaw = rng.uniform(-math.pi, math.pi)
    if kind < 0.3:  # any attitude, upside down included
        q = _direction(rng, 4)
    elif kind < 0.6:
        q = quat_from_euler_zyx(*rng.normal(0.0, 0.2, size=2), yaw)
    elif kind < 0.7:  # level
        q = np.array([0.0, 0.0, math.sin(yaw / 2), math.cos(yaw / 2)])
    elif kind < 0.8:  # upside down (exactly: any turn axis will do)
        q = np.array([math.cos(yaw / 2), math.sin(yaw / 2), 0.0, 0.0])
    else:  # tilted far
        q = quat_from_euler_zyx(rng.uniform(-2.5, 2.5), rng.uniform(-1.5, 1.5), yaw)
    return q * (rng.choice([1.0, -1.0, rng.uniform(0.5, 2.0)]))


def _random_vector(rng, low, high, zero=0.15):
    return np.zeros(3) if rng.random() < zero else _log_uniform(rng, low, high) * _direction(rng)


def _random_inputs(rng):
    """(dt_s, setpoint, p_W, v_W, q_WB, omega_B): plausible, often saturating, some as lists."""
    q = _random_attitude(rng)
    error = _random_vector(rng, 1e-4, 200.0, zero=0.1)
    kind = rng.random()
    if kind < 0.1:
        error[:2] = 0.0  # vertical only
    elif kind < 0.2:
        error[2] = 0.0  # horizontal only
    p_W = rng.uniform(-100.0, 100.0, size=3)
    _, _, yaw = euler_zyx_from_quat(quat_normalize(q))
    kind = rng.random()
    if kind < 0.15:  # half a turn away, either side (the yaw loop's hysteresis)
        yaw_sp = float(wrap_angle(yaw + math.pi + rng.normal(0.0, 0.2)))
    elif kind < 0.25:
        yaw_sp = yaw
    else:
        yaw_sp = rng.uniform(-4.0, 4.0)
    setpoint = Setpoint(p_W + error, _random_vector(rng, 1e-3, 10.0, zero=0.5),
                        _random_vector(rng, 1e-3, 20.0, zero=0.5), yaw_sp)
    v_W = _random_vector(rng, 1e-3, 20.0)
    omega_B = _random_vector(rng, 1e-3, 40.0, zero=0.2)
    if rng.random() < 0.1:
        omega_B[2] = rng.choice([-1.0, 1.0]) * rng.uniform(0.0, 3.0)  # turning (hysteresis)
    dt = 0.002 if rng.random() < 0.4 else _log_uniform(rng, 1e-4, 0.1)
    if rng.random() < 0.1:  # sequences instead of arrays
        setpoint = Setpoint(setpoint.p_W.tolist(), tuple(setpoint.v_W), setpoint.a_W.tolist(),
                            yaw_sp)
        p_W, v_W, q, omega_B = p_W.tolist(), tuple(v_W), q.tolist(), tuple(omega_B)
    return dt, setpoint, p_W, v_W, q, omega_B


def _state(cascade: Cascade) -> list[float]:
    """What an update leaves behind for the next one."""
    return [*cascade.rotor_thrusts_n, cascade.altitude_integral.integral_term,
            cascade.velocity_integral.integral_term, float(cascade.collective_saturated),
            cascade.thrust_scale]


def _random_cases(rng, cases: int) -> np.ndarray:
    """Per case: a fresh cascade (random vehicle and gains, often saturating inputs), up to 20
    unrecorded updates of one input at the controller's period (the rotor model and filter
    running, the integrals growing), the integrals sometimes set near their limits, then two
    recorded updates and the state they leave; shape (cases, 16).

    (The unrecorded updates repeat their input at DT: repeated at a long period, the rotor
    lead overshoots the rotor model more at every update, and the recording would amplify
    the last bits of the arithmetic instead of comparing it.)"""
    rows = []
    for _ in range(cases):
        cascade = Cascade(_random_vehicle(rng), _random_config(rng))
        warm = (DT, *_random_inputs(rng)[1:])
        for _ in range(rng.integers(0, 21)):
            cascade.update(*warm)
        limit = cascade.config.integral_limit_mps2
        for pid in (cascade.altitude_integral, cascade.velocity_integral):
            if rng.random() < 0.3:
                pid.integral_term = rng.choice([-1.0, 1.0]) * rng.uniform(0.9, 1.0) * limit
        first = cascade.update(*_random_inputs(rng))
        second = cascade.update(*_random_inputs(rng))
        rows.append([*first, *second, *_state(cascade)])
    return np.array(rows)


def _plant_step(params: VehicleParams, state: dict, command: np.ndarray, dt: float) -> None:
    """A plain rigid body with the rotors' first-order lag (Euler steps; the recorded loops
    need a plant that is fixed, not the simulator)."""
    rotors = state['rotors']
    tau = np.where(command > rotors, params.motor_tau_up_s, params.motor_tau_down_s)
    state['rotors'] = rotors = command + (rotors - command) * np.exp(-dt / tau)
    wrench = mixer_matrix(params) @ rotors
    inertia = np.array(params.inertia_kgm2)
    omega = state['omega_B']
    accel = rotation_matrix(state['q_WB'])[:, 2] * wrench[0] / params.mass_kg
    accel[2] -= params.gravity_mps2
    state['p_W'] = state['p_W'] + state['v_W'] * dt
    state['v_W'] = state['v_W'] + accel * dt
    state['omega_B'] = omega + (wrench[1:] - np.cross(omega, inertia * omega)) / inertia * dt
    x, y, z, w = state['q_WB']
    a, b, c = 0.5 * dt * omega  # q_WB times (a, b, c, 1): the body turning by omega dt
    state['q_WB'] = quat_normalize(np.array([x + w * a + y * c - z * b,
                                             y + w * b - x * c + z * a,
                                             z + w * c + x * b - y * a,
                                             w - x * a - y * b - z * c]))


CLOSED_LOOPS = {  # name: (vehicle kwargs, config kwargs, start state, setpoint)
    'hover': ({}, {}, {}, Setpoint(np.array([0.0, 0.0, 10.0]))),
    'spin': ({}, {'kp_pos_xy': 0.0, 'kp_pos_z': 0.0, 'ki_pos_z': 0.0, 'kp_vel_xy': 0.0,
                  'kp_vel_z': 0.0}, {'omega_B': [30.0, 0.0, 0.0]},
             Setpoint(np.array([0.0, 0.0, 10.0]))),
    'far_step': ({}, {}, {}, Setpoint(np.array([60.0, -30.0, 25.0]), yaw_rad=3.0)),
    'heavy_climb': ({'mass_kg': 1.1}, {}, {}, Setpoint(np.array([1.0, 2.0, 16.0]))),
    'upside_down': ({}, {}, {'q_WB': [1.0, 0.0, 0.0, 0.0], 'v_W': [2.0, 0.0, -3.0]},
                    Setpoint(np.array([0.0, 0.0, 10.0]), yaw_rad=-2.0)),
    'half_turn': ({}, {}, {'omega_B': [0.0, 0.0, 0.5]},
                  Setpoint(np.array([0.0, 0.0, 10.0]), np.array([3.0, 1.0, 0.5]),
                           np.array([0.0, -1.0, 0.2]), yaw_rad=math.pi)),
}


def _closed_loop(name: str, steps: int = 400) -> np.ndarray:
    """The thrusts of each period of a cascade flying the fixed plant (DT), shape (steps, 4);
    a moving setpoint is followed along with Setpoint.at."""
    vehicle_kwargs, config_kwargs, start, setpoint = CLOSED_LOOPS[name]
    params = VehicleParams(**vehicle_kwargs)
    cascade = Cascade(VehicleParams(), CascadeConfig(**{'ground_contact_speed_mps': 0.0,
                                                        **config_kwargs}))
    state = {'p_W': np.array([0.0, 0.0, 10.0]), 'v_W': np.zeros(3),
             'q_WB': np.array([0.0, 0.0, 0.0, 1.0]), 'omega_B': np.zeros(3),
             'rotors': np.full(4, params.hover_thrust_n)}
    state.update({key: np.array(value) for key, value in start.items()})
    rows = []
    for k in range(steps):
        thrusts = cascade.update(DT, setpoint.at(k * DT), state['p_W'], state['v_W'],
                                 state['q_WB'], state['omega_B'])
        _plant_step(params, state, thrusts, DT)
        rows.append(thrusts)
    return np.array(rows)


def _mixer_cases(rng, cases: int) -> tuple[np.ndarray, np.ndarray]:
    """allocate's four thrusts and largest_torque's torque for random vehicles, collectives,
    torques or axes and shift limits (as the tests and the cascade call them)."""
    thrusts, torques = [], []
    for _ in range(cases):
        params = _random_vehicle(rng)
        collective = rng.uniform(-2.0, 5.0 * params.thrust_max_n)
        shift = rng.choice([math.inf, 0.0, rng.uniform(0.0, 3.0)])
        drop = rng.choice([None, math.inf, 0.0, rng.uniform(0.0, 3.0)])
        torque = np.array([0.0 if rng.random() < 0.2 else rng.normal() * _log_uniform(
            rng, 1e-4, 3.0) for _ in range(3)])
        thrusts.append(allocate(params, collective, torque if rng.random() < 0.8 else
                                torque.tolist(), shift, drop))
        kind = rng.random()
        axis = (_direction(rng) if kind < 0.3 else np.array([0.0, 0.0, 1.0]) if kind < 0.4
                else np.array([*_direction(rng, 2), 0.0]))
        torques.append(largest_torque(params, collective, axis, shift, drop))
    return np.array(thrusts), np.array(torques)


def _pid_cases(rng, cases: int, steps: int = 10) -> np.ndarray:
    """Outputs and integrals of random Pids over a few steps, shape (cases, steps, 2)."""
    rows = []
    for _ in range(cases):
        low = rng.uniform(-5.0, 0.0)
        pid = Pid(PidConfig(kp=rng.choice([0.0, rng.uniform(0.0, 5.0)]),
                            ki=rng.choice([0.0, rng.uniform(0.0, 50.0)]),
                            kd=rng.choice([0.0, rng.uniform(0.0, 1.0)]),
                            integral_limit=rng.choice([math.inf, rng.uniform(0.0, 5.0)]),
                            output_min=rng.choice([-math.inf, low]),
                            output_max=rng.choice([math.inf, low + rng.uniform(1e-3, 10.0)])))
        row = []
        for _ in range(steps):
            output = pid.update(rng.normal() * 3, rng.normal() * 3, _log_uniform(rng, 1e-4, 0.1),
                                None if rng.random() < 0.5 else rng.normal(),
                                rng.choice([0.0, rng.normal()]), bool(rng.random() < 0.8))
            row.append((output, pid.integral_term))
        rows.append(row)
    return np.array(rows)


def recorded_outputs() -> dict[str, np.ndarray]:
    """Everything the reference holds, computed by the code under test."""
    rng = np.random.default_rng(REFERENCE_SEED)
    outputs = {'random_cases': _random_cases(rng, 3000)}
    outputs['allocate'], outputs['largest_torque'] = _mixer_cases(rng, 1500)
    outputs['pid'] = _pid_cases(rng, 200)
    outputs.update({f'closed_loop_{name}': _closed_loop(name) for name in CLOSED_LOOPS})
    return outputs


def test_the_cascade_computes_what_the_recorded_numpy_implementation_did():
    expected = np.load(REFERENCE)
    actual = recorded_outputs()
    assert sorted(actual) == sorted(expected.files)
    for key, values in actual.items():
        np.testing.assert_allclose(values, expected[key], rtol=REFERENCE_TOLERANCE,
                                   atol=REFERENCE_TOLERANCE, err_msg=key)


def test_on_the_ground_the_cascade_keeps_the_thrust_axis_up():
    # held up by the ground (collective asked at its minimum, no vertical motion): a position
    # error gives no horizontal force, so the thrust axis stays up (a 40 degree tilt on the
    # ground, the tilt limit, tipped the default mission over on touchdown)
    cascade = Cascade(VehicleParams())
    setpoint = Setpoint(np.array([0.3, 0.0, -1.0]), np.array([0.0, 0.0, -0.5]))
    level, still = np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3)
    thrusts = [cascade.update(DT, setpoint, np.zeros(3), np.array([0.0, 0.0, vz]), level,
                              still) for vz in (0.0,) * 60]
    assert np.ptp(thrusts[40]) > 0.05  # for 0.08 s it could be a vehicle about to fall
    assert np.ptp(thrusts[-1]) < 0.005  # then no torque (the rotor lead still settling)
    # the same error while sinking (in the air): the vehicle tilts to correct it
    sinking = Cascade(VehicleParams())
    thrusts = [sinking.update(DT, setpoint, np.zeros(3), np.array([0.0, 0.0, -0.5]), level,
                              still) for _ in range(20)]
    assert np.ptp(thrusts[-1]) > 0.05
    # off: the old behaviour, the tilt limit's worth of torque on the ground
    off = Cascade(VehicleParams(), CascadeConfig(ground_contact_speed_mps=0.0))
    thrusts = [off.update(DT, setpoint, np.zeros(3), np.zeros(3), level, still)
               for _ in range(20)]
    assert np.ptp(thrusts[-1]) > 0.05


def test_a_zero_force_on_rotors_that_can_stop_is_refused():
    # thrust_min_n 0 and a free fall asked for with no horizontal force: no thrust direction;
    # the numpy implementation failed in the mixer with a ValueError, so does this one
    cascade = Cascade(VehicleParams(thrust_min_n=0.0))
    with pytest.raises(ValueError):
        cascade.update(DT, Setpoint(np.zeros(3)), np.array([0.0, 0.0, 10.0]),
                       np.array([0.0, 0.0, 3.0]), np.array([0.0, 0.0, 0.0, 1.0]), np.zeros(3))


if __name__ == '__main__':
    import sys

    if sys.argv[1:] != ['--record']:
        raise SystemExit(f'usage: {sys.argv[0]} --record (writes {REFERENCE})')
    REFERENCE.parent.mkdir(exist_ok=True)
    np.savez_compressed(REFERENCE, **recorded_outputs())
    print(f'wrote {REFERENCE} ({REFERENCE.stat().st_size} bytes)')

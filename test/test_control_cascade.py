"""The cascade closed around the simulator's dynamics (no noise): hover, steps, attitude, the
heavy-vehicle thrust scale, spin recovery, the rotor model."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.rotations import euler_zyx_from_quat
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade, CascadeConfig, Setpoint, sqrt_rate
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

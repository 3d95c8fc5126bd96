"""The cascade closed around the simulator's dynamics (no noise): hover, steps, attitude."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.rotations import euler_zyx_from_quat
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade, Setpoint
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


@pytest.mark.parametrize('mass_kg', [0.5, 0.8])
def test_a_2_m_step_settles_within_10_cm(mass_kg):
    # a horizontal step at constant height (FCND scenario 4's bar: position error < 0.1 m),
    # also for a vehicle heavier than the controller's model (its altitude integrator)
    params = VehicleParams(mass_kg=mass_kg)
    quad = hovering_quad([0.0, 0.0, 2.0], params)
    target = np.array([2.0, 1.0, 2.0])
    samples = list(fly(quad, Cascade(VehicleParams()), Setpoint(target), 3.0))
    late = [np.linalg.norm(p - target) for t, p, *_ in samples if t >= 1.5]
    assert max(late) < 0.1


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

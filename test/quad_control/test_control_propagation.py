"""The state at each IMU sample from the estimate before it (quad_control.propagation)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.rotations import quat_from_euler_zyx
from quad_control.propagation import Estimate, EstimatePropagator

MS = 1_000_000
PERIOD = 10 * MS  # the odometry's


def _yaw(q) -> float:
    x, y, z, w = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def test_each_sample_pairs_with_the_grid_point_before_it():
    states = EstimatePropagator(PERIOD)
    assert [states.needed_ns(t * MS) for t in (0, 2, 10, 12, 20, 22)] == \
        [0, 0, 0, 10 * MS, 10 * MS, 20 * MS]
    assert not states.ready(0)  # time 0 waits for the estimate of time 0
    states.add_estimate(Estimate(0), 0)
    assert states.ready(2 * MS) and states.ready(10 * MS) and not states.ready(12 * MS)
    states.add_estimate(None, 10 * MS)  # arrived, unusable: ready all the same
    assert states.ready(12 * MS) and not states.ready(22 * MS)


def test_the_state_comes_from_the_newest_estimate_before_the_sample():
    states = EstimatePropagator(PERIOD)
    for t in (0, 10 * MS):
        states.add_estimate(Estimate(t, p_W=(t / 1e9, 0.0, 1.0), v_W=(1.0, 0.0, 0.0)), t)
    for k in range(0, 7):
        states.add_gyro(k * 2 * MS, (0.0, 0.0, 0.0))
    at_10 = states.state_at(10 * MS)  # the estimate of 10 ms is not used for 10 ms itself
    assert at_10.estimate_ns == 0 and at_10.p_W[0] == pytest.approx(0.01)
    at_12 = states.state_at(12 * MS)
    assert at_12.estimate_ns == 10 * MS and at_12.age_s == pytest.approx(0.002)
    assert at_12.p_W[0] == pytest.approx(0.01 + 0.002)  # moved on with its velocity
    assert states.state_at(0).estimate_ns == 0  # at time 0: the estimate of time 0
    states.add_estimate(Estimate(20 * MS, valid=False), 20 * MS)
    assert states.state_at(22 * MS) is None  # "no estimate"


def test_the_attitude_turns_on_with_the_gyro_and_its_bias_is_taken_out():
    bias = (0.01, -0.02, 0.03)
    states = EstimatePropagator(PERIOD, bias_filter_s=0.0)  # the bias in one step
    yaw_rate = 1.0
    gyro = (bias[0], bias[1], yaw_rate + bias[2])
    q0 = tuple(quat_from_euler_zyx(0.0, 0.0, 0.2))
    for k in range(6):
        states.add_gyro(k * 2 * MS, gyro)
    # an EKF's rates are the gyro less its bias estimate
    states.add_estimate(Estimate(0, q_WB=q0, omega_B=(0.0, 0.0, yaw_rate)), 0)
    states.state_at(2 * MS)  # takes the estimate of 0 into the bias
    state = states.state_at(10 * MS)
    assert states.bias_B == pytest.approx(list(bias))
    np.testing.assert_allclose(state.omega_B, (0.0, 0.0, yaw_rate), atol=1e-12)
    assert _yaw(state.q_WB) == pytest.approx(0.2 + yaw_rate * 0.010, abs=1e-9)


def test_an_estimate_before_or_after_its_sample_gives_the_same_states():
    def fly(estimate_first: bool) -> list[tuple]:
        states = EstimatePropagator(PERIOD)
        rng = np.random.default_rng(5)
        out = []
        for k in range(60):
            t = k * 2 * MS
            gyro = tuple(rng.normal(0.0, 0.5, size=3))
            estimate = Estimate(t, omega_B=(gyro[0] - 0.1, gyro[1], gyro[2])) \
                if t % PERIOD == 0 else None
            if estimate and (estimate_first or t == 0):  # 0 waits for its own (ready)
                states.add_estimate(estimate, t)
            states.add_gyro(t, gyro)
            assert states.ready(t)  # what a lockstep controller waits for
            out.append(states.state_at(t))
            if estimate and not estimate_first and t > 0:
                states.add_estimate(estimate, t)
        return [(s.q_WB, s.omega_B, s.estimate_ns) for s in out]

    first, after = fly(True), fly(False)
    assert first == after and len(first) == 60
    assert first[-1][2] == 110 * MS


def test_an_estimate_older_than_the_gyro_history_goes_on_turning():
    states = EstimatePropagator(PERIOD, bias_filter_s=0.0)
    states.add_gyro(0, (0.0, 0.0, 0.5))
    states.add_estimate(Estimate(0, omega_B=(0.0, 0.0, 0.5)), 0)
    for k in range(1, 1501):  # 3 s with no new estimate (an overloaded estimator)
        states.add_gyro(k * 2 * MS, (0.0, 0.0, 0.5))
        state = states.state_at(k * 2 * MS)
    assert state.age_s == pytest.approx(3.0)
    assert _yaw(state.q_WB) == pytest.approx(math.remainder(1.5, 2 * math.pi), abs=1e-9)


def test_a_restart_keeps_only_what_is_near_the_new_time():
    states = EstimatePropagator(PERIOD)
    states.add_estimate(Estimate(0), 0)
    states.add_estimate(Estimate(5_000 * MS), 5_000 * MS)  # a bogus stamp from the future
    states.restart(10 * MS, 1_000 * MS)
    assert [e.t_ns for e in states.estimates] == [0] and states.arrived_ns == 0
    with pytest.raises(ValueError):
        EstimatePropagator(0)

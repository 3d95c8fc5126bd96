"""Saturation that keeps attitude authority: the collective gives way first, then yaw."""
from __future__ import annotations

import numpy as np
import pytest

from quad_common.vehicle import VehicleParams, thrusts_from_wrench, wrench_from_thrusts
from quad_control.mixer import allocate

P = VehicleParams()


def test_a_feasible_wrench_is_met_exactly():
    torques = [0.01, -0.02, 0.003]
    thrusts = allocate(P, 4 * P.hover_thrust_n, torques)
    np.testing.assert_allclose(thrusts, thrusts_from_wrench(P, 4 * P.hover_thrust_n, torques))


def test_too_much_collective_gives_way_to_the_torques():
    torques = np.array([0.1, 0.05, 0.0])
    thrusts = allocate(P, 4 * P.thrust_max_n, torques)  # full throttle and a roll-pitch torque
    assert thrusts.max() == pytest.approx(P.thrust_max_n) and thrusts.min() >= P.thrust_min_n
    np.testing.assert_allclose(wrench_from_thrusts(P, thrusts)[1:], torques, atol=1e-12)
    assert wrench_from_thrusts(P, thrusts)[0] < 4 * P.thrust_max_n
    low = allocate(P, 0.0, torques)  # idle: the collective rises to make room
    assert low.min() == pytest.approx(P.thrust_min_n)
    np.testing.assert_allclose(wrench_from_thrusts(P, low)[1:], torques, atol=1e-12)


def test_yaw_gives_way_before_roll_and_pitch():
    torques = np.array([0.2, 0.0, 0.05])
    thrusts = allocate(P, 4 * P.hover_thrust_n, torques)
    wrench = wrench_from_thrusts(P, thrusts)
    assert wrench[1] == pytest.approx(0.2) and wrench[2] == pytest.approx(0.0, abs=1e-12)
    assert 0 <= wrench[3] < 0.05
    assert thrusts.min() >= P.thrust_min_n - 1e-12 and thrusts.max() <= P.thrust_max_n + 1e-12


def test_an_impossible_roll_pitch_torque_is_scaled_keeping_its_direction():
    torques = np.array([2.0, 1.0, 0.3])
    wrench = wrench_from_thrusts(P, allocate(P, 4 * P.hover_thrust_n, torques))
    assert wrench[1] / wrench[2] == pytest.approx(2.0)
    assert wrench[3] == pytest.approx(0.0, abs=1e-12)


def test_a_bounded_shift_keeps_the_collective_and_scales_the_torque_instead():
    # a hard roll from hover: unbounded, the mean would rise to mid-range (a 2 g climb)
    torques = np.array([2.0, 0.0, 0.0])
    free = wrench_from_thrusts(P, allocate(P, 4 * P.hover_thrust_n, torques))
    assert free[0] == pytest.approx(2 * (P.thrust_min_n + P.thrust_max_n))
    bounded = allocate(P, 4 * P.hover_thrust_n, torques, max_shift_n=0.25)
    wrench = wrench_from_thrusts(P, bounded)
    assert wrench[0] == pytest.approx(4 * (P.hover_thrust_n + 0.25))
    assert bounded.min() == pytest.approx(P.thrust_min_n)
    assert 0 < wrench[1] < 2.0 and wrench[2] == pytest.approx(0.0, abs=1e-12)
    # a feasible wrench still moves the mean only as far as needed
    small = allocate(P, 4 * P.hover_thrust_n, [0.05, 0.0, 0.0], max_shift_n=0.25)
    np.testing.assert_allclose(small, thrusts_from_wrench(P, 4 * P.hover_thrust_n,
                                                         [0.05, 0.0, 0.0]))
    with pytest.raises(ValueError, match='max_shift_n'):
        allocate(P, 4.0, torques, max_shift_n=-1.0)

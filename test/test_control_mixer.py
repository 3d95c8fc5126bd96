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

"""Saturation that keeps attitude authority: the collective gives way first, then yaw; and the
torque room a controller may plan with."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.vehicle import VehicleParams, thrusts_from_wrench, wrench_from_thrusts
from quad_control.mixer import allocate, largest_torque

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


def test_the_collective_may_fall_further_than_it_may_rise():
    # at full throttle a roll torque needs the mean lowered by 1.04 N: a free drop gives it,
    # a drop bounded like the rise (0.25 N) does not, and the torque shrinks instead
    torques = np.array([0.5, 0.0, 0.0])
    free = allocate(P, 4 * P.thrust_max_n, torques, max_shift_n=0.25, max_drop_n=math.inf)
    np.testing.assert_allclose(wrench_from_thrusts(P, free)[1:], torques, atol=1e-12)
    bounded = allocate(P, 4 * P.thrust_max_n, torques, max_shift_n=0.25, max_drop_n=0.25)
    wrench = wrench_from_thrusts(P, bounded)
    assert wrench[0] == pytest.approx(4 * (P.thrust_max_n - 0.25))
    assert 0 < wrench[1] < 0.5
    with pytest.raises(ValueError, match='max_drop_n'):
        allocate(P, 4.0, torques, max_shift_n=1.0, max_drop_n=-1.0)


def test_yaw_never_raises_the_collective():
    # around hover a large yaw torque only fits with the mean raised: it may not be (a
    # heading change is no reason to climb), so the yaw torque shrinks instead
    torques = np.array([0.0, 0.0, 0.1])
    thrusts = allocate(P, 4 * P.hover_thrust_n, torques, max_shift_n=1.0, max_drop_n=math.inf)
    wrench = wrench_from_thrusts(P, thrusts)
    assert wrench[0] == pytest.approx(4 * P.hover_thrust_n)
    assert 0.05 < wrench[3] < 0.1
    assert thrusts.min() == pytest.approx(P.thrust_min_n)
    # roll and pitch may still raise it, and yaw then uses the room that made
    rolled = allocate(P, 4 * P.hover_thrust_n, [0.6, 0.0, 0.1], max_shift_n=1.0)
    rolled_wrench = wrench_from_thrusts(P, rolled)
    assert rolled_wrench[0] > 4 * P.hover_thrust_n + 0.1
    assert rolled_wrench[1] == pytest.approx(0.6)


ROLL_PITCH_AXES = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.6, -0.8, 0.0],
                   [math.sqrt(0.5), math.sqrt(0.5), 0.0]]


@pytest.mark.parametrize('collective_n', [0.4, 4.9, 12.0, 18.0])
@pytest.mark.parametrize('shift_n, drop_n', [(1.0, math.inf), (0.25, 0.25), (math.inf, None)])
def test_largest_torque_is_what_allocate_delivers_in_full(collective_n, shift_n, drop_n):
    for axis in ROLL_PITCH_AXES:
        axis = np.array(axis)
        largest = largest_torque(P, collective_n, axis, shift_n, drop_n)
        assert largest > 0
        delivered = wrench_from_thrusts(P, allocate(P, collective_n, largest * axis, shift_n,
                                                    drop_n))[1:]
        np.testing.assert_allclose(delivered, largest * axis, atol=1e-9)
        beyond = wrench_from_thrusts(P, allocate(P, collective_n, 1.01 * largest * axis,
                                                 shift_n, drop_n))[1:]
        # scaled down to exactly the room there is, in the same direction
        np.testing.assert_allclose(beyond, largest * axis, atol=1e-9)


def test_largest_yaw_torque_without_a_rise_is_what_allocate_delivers():
    axis = np.array([0.0, 0.0, 1.0])
    for collective_n in (4 * P.hover_thrust_n, 12.0, 18.0):
        largest = largest_torque(P, collective_n, axis, 0.0, math.inf)
        delivered = wrench_from_thrusts(P, allocate(P, collective_n, largest * axis, 1.0,
                                                    math.inf))[1:]
        np.testing.assert_allclose(delivered, largest * axis, atol=1e-9)
        # around hover the low limit binds: 4 rotors x kappa x (hover - thrust_min)
    assert largest_torque(P, 4 * P.hover_thrust_n, axis, 0.0, math.inf) == pytest.approx(
        4 * P.kappa_m * (P.hover_thrust_n - P.thrust_min_n))
    with pytest.raises(ValueError, match='not a torque'):
        largest_torque(P, 4.9, [0.0, 0.0, 0.0])

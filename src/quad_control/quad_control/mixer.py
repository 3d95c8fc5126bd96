"""Rotor thrusts from a wrench within the rotors' range, keeping what matters most (ROS-free).

The exact inverse mixer (``quad_common.vehicle.thrusts_from_wrench``) can ask for thrusts
outside [thrust_min, thrust_max]. Clipping each rotor alone would change the torques, so here
the thrusts are split into a common part (the collective) and the differential part of the
torques, and saturation gives way in this order:

1. the collective moves (the vehicle climbs or sinks less than asked) so the differential part
   fits, but by at most ``max_shift_n`` per rotor from the asked value: the collective keeps
   its authority too (an unbounded shift turns a hard roll from hover into a climb at 2 g);
2. if that is not enough, the yaw torque shrinks;
3. only then roll and pitch are scaled down together (their ratio, so the tilt direction, kept).
"""
from __future__ import annotations

import math

import numpy as np

from quad_common.vehicle import VehicleParams, thrusts_from_wrench

#: Bisection steps on a torque scale (2^-40 of the torque: far below any rotor's resolution).
BISECTION_STEPS = 40


def allocate(params: VehicleParams, collective_n: float, torques_nm: np.ndarray,
             max_shift_n: float = math.inf) -> np.ndarray:
    """Four thrusts [N] within the rotors' range for a collective [N] and torques [N m; FLU];
    see the module docstring for what gives way when they cannot all be met. ``max_shift_n``:
    how far the mean rotor thrust may move from ``collective_n / 4`` to make room [N]."""
    if not max_shift_n >= 0:
        raise ValueError(f'allocate: max_shift_n must be >= 0, got {max_shift_n}')
    lo, hi = params.thrust_min_n, params.thrust_max_n
    torques = np.asarray(torques_nm, dtype=float).reshape(3)
    roll_pitch = thrusts_from_wrench(params, 0.0, [torques[0], torques[1], 0.0])
    yaw = thrusts_from_wrench(params, 0.0, [0.0, 0.0, torques[2]])
    asked = min(max(collective_n / 4.0, lo), hi)
    band = (max(lo, asked - max_shift_n), min(hi, asked + max_shift_n))

    def means(delta: np.ndarray) -> tuple[float, float]:
        """The mean thrusts that fit ``delta`` in the rotors' range and the allowed band."""
        return max(lo - delta.min(), band[0]), min(hi - delta.max(), band[1])

    def fits(delta: np.ndarray) -> bool:
        low, high = means(delta)
        return low <= high + 1e-12

    def largest_scale(fixed: np.ndarray, part: np.ndarray) -> float:
        """The largest k in [0, 1] with ``fixed + k * part`` fitting."""
        if fits(fixed + part):
            return 1.0
        low, high = 0.0, 1.0
        for _ in range(BISECTION_STEPS):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if fits(fixed + mid * part) else (low, mid)
        return low

    if not fits(roll_pitch + yaw):
        if fits(roll_pitch):
            yaw *= largest_scale(roll_pitch, yaw)
        else:
            yaw[:] = 0.0
            roll_pitch *= largest_scale(np.zeros(4), roll_pitch)
    delta = roll_pitch + yaw
    low, high = means(delta)
    mean = min(max(asked, low), max(low, high))
    return np.clip(mean + delta, lo, hi)  # the clip only removes rounding

"""Rotor thrusts from a wrench within the rotors' range, keeping what matters most (ROS-free).

The exact inverse mixer (``quad_common.vehicle.thrusts_from_wrench``) can ask for thrusts
outside [thrust_min, thrust_max]. Clipping each rotor alone would change the torques, so here
the thrusts are split into a common part (the collective) and the differential part of the
torques, and saturation gives way in this order: first the collective moves (the vehicle
climbs or sinks less than asked) so the differential part fits; if the differential part alone
spans more than the rotors' range, the yaw torque shrinks, and only then roll and pitch are
scaled down together (their ratio, so the tilt direction, kept).
"""
from __future__ import annotations

import numpy as np

from quad_common.vehicle import VehicleParams, thrusts_from_wrench


def allocate(params: VehicleParams, collective_n: float, torques_nm: np.ndarray) -> np.ndarray:
    """Four thrusts [N] within the rotors' range for a collective [N] and torques [N m; FLU];
    see the module docstring for what gives way when they cannot all be met."""
    lo, hi = params.thrust_min_n, params.thrust_max_n
    torques = np.asarray(torques_nm, dtype=float).reshape(3)
    roll_pitch = thrusts_from_wrench(params, 0.0, [torques[0], torques[1], 0.0])
    yaw = thrusts_from_wrench(params, 0.0, [0.0, 0.0, torques[2]])
    room = hi - lo

    def span(d: np.ndarray) -> float:
        return float(d.max() - d.min())

    if span(roll_pitch) > room:  # even without yaw it does not fit: scale roll and pitch
        roll_pitch *= room / span(roll_pitch)
        yaw[:] = 0.0
    elif span(roll_pitch + yaw) > room:  # shrink yaw until it fits (bisection on its scale)
        low, high = 0.0, 1.0
        for _ in range(40):
            mid = 0.5 * (low + high)
            low, high = (mid, high) if span(roll_pitch + mid * yaw) <= room else (low, mid)
        yaw *= low
    delta = roll_pitch + yaw
    mean = min(max(collective_n / 4.0, lo - delta.min()), hi - delta.max())
    return np.clip(mean + delta, lo, hi)  # the clip only removes rounding

"""Rotor thrusts from a wrench within the rotors' range, keeping what matters most (ROS-free).

The exact inverse mixer (``quad_common.vehicle.thrusts_from_wrench``, whose matrix is used
here) can ask for thrusts outside [thrust_min, thrust_max]. Clipping each rotor alone would
change the torques, so here the thrusts are split into a common part (the collective) and the
differential part of the torques, and saturation gives way in this order:

1. the collective moves (the vehicle climbs or sinks less than asked) so the differential part
   of roll and pitch fits, but up by at most ``max_shift_n`` per rotor from the asked value
   and down by at most ``max_drop_n`` (default: the same): the collective keeps its authority
   too (an unbounded rise turns a hard roll from hover into a climb at 2 g), while giving way
   downwards only costs height (PX4's allocation without air mode reduces the thrust freely
   for the same reason);
2. yaw then fits in what is left, with the mean free to go down (within ``max_drop_n``) but
   not up beyond what roll and pitch needed (no climb for a heading change, as in PX4), and
   its torque shrinks if it does not fit;
3. only then roll and pitch are scaled down together (their ratio, so the tilt direction, kept).

``largest_torque`` tells how much torque about an axis those rules leave room for, which is
what a controller may plan to brake with.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from quad_common.vehicle import VehicleParams, mixer_matrix


@functools.lru_cache(maxsize=16)
def _inverse_mixer(params: VehicleParams) -> np.ndarray:
    """Rotor thrusts per unit collective and torque (``thrusts_from_wrench``'s matrix), read
    only; cached: the cascade asks for it several times every period."""
    inverse = np.linalg.inv(mixer_matrix(params))
    inverse.flags.writeable = False
    return inverse


def _differential(params: VehicleParams, torques_nm: np.ndarray) -> np.ndarray:
    """The rotor thrusts' differential part [N] for torques [N m; FLU] (zero collective)."""
    return _inverse_mixer(params)[:, 1:] @ torques_nm


def _mean_band(params: VehicleParams, collective_n: float, max_shift_n: float,
               max_drop_n: float | None, caller: str) -> tuple[float, float, float]:
    """The asked mean rotor thrust and the band the mean may move in [N]."""
    drop = max_shift_n if max_drop_n is None else max_drop_n
    for name, value in (('max_shift_n', max_shift_n), ('max_drop_n', drop)):
        if not value >= 0:
            raise ValueError(f'{caller}: {name} must be >= 0, got {value}')
    lo, hi = params.thrust_min_n, params.thrust_max_n
    asked = min(max(collective_n / 4.0, lo), hi)
    return asked, max(lo, asked - drop), min(hi, asked + max_shift_n)


def allocate(params: VehicleParams, collective_n: float, torques_nm: np.ndarray,
             max_shift_n: float = math.inf, max_drop_n: float | None = None) -> np.ndarray:
    """Four thrusts [N] within the rotors' range for a collective [N] and torques [N m; FLU];
    see the module docstring for what gives way when they cannot all be met. ``max_shift_n``:
    how far the mean rotor thrust may rise above ``collective_n / 4`` to make room [N];
    ``max_drop_n``: how far it may fall below (None: ``max_shift_n``)."""
    asked, *band = _mean_band(params, collective_n, max_shift_n, max_drop_n, 'allocate')
    lo, hi = params.thrust_min_n, params.thrust_max_n
    torques = np.asarray(torques_nm, dtype=float).reshape(3)
    roll_pitch = _differential(params, np.array([torques[0], torques[1], 0.0]))
    yaw = _differential(params, np.array([0.0, 0.0, torques[2]]))

    def means(delta: np.ndarray, band: tuple[float, float]) -> tuple[float, float]:
        """The mean thrusts that fit ``delta`` in the rotors' range and ``band``."""
        return max(lo - delta.min(), band[0]), min(hi - delta.max(), band[1])

    def fits(delta: np.ndarray, band: tuple[float, float]) -> bool:
        low, high = means(delta, band)
        return low <= high + 1e-12

    def largest_scale(fixed: np.ndarray, part: np.ndarray, band: tuple[float, float]) -> float:
        """The largest k in [0, 1] with ``fixed + k * part`` fitting (``fixed`` fits).

        Fitting is linear in k: every pair of rotors within the range's width, (f_i - f_j)
        + k (p_i - p_j) <= hi - lo; every rotor above the floor with the highest mean,
        -f_i - k p_i <= band[1] - lo; and below the ceiling with the lowest, f_i + k p_i <=
        hi - band[0]. Each holds at k = 0, so k is bounded by the constraints whose
        left side grows with k: the smallest of their (c - a) / b."""
        if fits(fixed + part, band):
            return 1.0
        a = np.concatenate([(fixed[:, None] - fixed[None, :]).ravel(), -fixed, fixed])
        b = np.concatenate([(part[:, None] - part[None, :]).ravel(), -part, part])
        c = np.concatenate([np.full(16, hi - lo), np.full(4, band[1] - lo),
                            np.full(4, hi - band[0])])
        growing = b > 0.0
        return float(min(1.0, max(0.0, ((c - a)[growing] / b[growing]).min())))

    if not fits(roll_pitch, band):
        yaw[:] = 0.0
        roll_pitch *= largest_scale(np.zeros(4), roll_pitch, band)
    # yaw may lower the mean but not raise it beyond what roll and pitch needed
    low, high = means(roll_pitch, band)
    yaw_band = (band[0], max(asked, min(max(asked, low), high)))
    if not fits(roll_pitch + yaw, yaw_band):
        yaw *= largest_scale(roll_pitch, yaw, yaw_band)
    delta = roll_pitch + yaw
    low, high = means(delta, yaw_band)
    mean = min(max(asked, low), max(low, high))
    return np.clip(mean + delta, lo, hi)  # the clip only removes rounding


def largest_torque(params: VehicleParams, collective_n: float, axis: np.ndarray,
                   max_shift_n: float = math.inf, max_drop_n: float | None = None) -> float:
    """The largest torque [N m] about the unit ``axis`` (FLU) that ``allocate`` delivers in
    full with this collective [N] and these shift limits (as ``allocate``'s), with no other
    torque asked. For a yaw axis pass ``max_shift_n=0``: allocate never raises the mean for
    yaw. ValueError for an axis that is no torque."""
    _, low, high = _mean_band(params, collective_n, max_shift_n, max_drop_n,
                              'largest_torque')
    lo, hi = params.thrust_min_n, params.thrust_max_n
    delta = _differential(params, np.asarray(axis, dtype=float).reshape(3))
    d_max, d_min = float(delta.max()), float(delta.min())
    if d_max - d_min <= 0.0:
        raise ValueError(f'largest_torque: axis {np.asarray(axis).tolist()} is not a torque')
    # k delta must fit around some mean in [low, high]: lo <= mean + k d_min, mean + k d_max
    # <= hi, so k (d_max - d_min) <= hi - lo, k d_max <= hi - low and -k d_min <= high - lo
    limits = [(hi - lo) / (d_max - d_min)]
    if d_max > 0.0:
        limits.append((hi - low) / d_max)
    if d_min < 0.0:
        limits.append((high - lo) / -d_min)
    return max(0.0, min(limits))

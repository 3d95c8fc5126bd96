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

Both work on Python floats (:class:`Mixer`, one per vehicle, with the inverse mixer's columns
precomputed: numpy calls on 4-vectors cost more than their arithmetic); the module functions
take and return arrays and keep one ``Mixer`` per vehicle.
"""
from __future__ import annotations

import functools
import math

import numpy as np

from quad_common.vehicle import VehicleParams, mixer_matrix

Thrusts = tuple[float, float, float, float]
"""One value per rotor, in rotor order [N]."""


class Mixer:
    """``allocate`` and ``largest_torque`` of one vehicle on Python floats (the cascade's
    per-period path): torques and axes as three floats (FLU), thrusts as four."""

    def __init__(self, params: VehicleParams) -> None:
        self.thrust_min_n, self.thrust_max_n = params.thrust_min_n, params.thrust_max_n
        # rotor thrusts per unit torque about x, y, z (thrusts_from_wrench's matrix) [N / N m]
        per_torque = np.linalg.inv(mixer_matrix(params))[:, 1:].tolist()
        self._per_roll_pitch = tuple((x, y) for x, y, _ in per_torque)
        self._per_yaw = tuple(z for _, _, z in per_torque)
        self._per_torque = tuple(tuple(row) for row in per_torque)

    def _mean_band(self, collective_n: float, max_shift_n: float, max_drop_n: float | None,
                   caller: str) -> tuple[float, float, float]:
        """The asked mean rotor thrust and the band the mean may move in [N]."""
        drop = max_shift_n if max_drop_n is None else max_drop_n
        if not (max_shift_n >= 0 and drop >= 0):
            for name, value in (('max_shift_n', max_shift_n), ('max_drop_n', drop)):
                if not value >= 0:
                    raise ValueError(f'{caller}: {name} must be >= 0, got {value}')
        lo, hi = self.thrust_min_n, self.thrust_max_n
        asked = collective_n / 4.0
        asked = lo if asked < lo else hi if asked > hi else asked  # min(max(., lo), hi)
        low, high = asked - drop, asked + max_shift_n
        return asked, lo if low < lo else low, hi if high > hi else high

    def _means(self, delta: list[float], band: tuple[float, float]) -> tuple[float, float]:
        """The lowest and the highest mean thrust that fit ``delta`` in the rotors' range and
        in ``band`` (``delta`` fits if the first is not above the second, up to rounding)."""
        low, high = self.thrust_min_n - min(delta), self.thrust_max_n - max(delta)
        return (band[0] if band[0] > low else low), (band[1] if band[1] < high else high)

    def _largest_scale(self, fixed: list[float], part: list[float],
                       band: tuple[float, float]) -> float:
        """The largest k in [0, 1] with ``fixed + k * part`` fitting (``fixed`` fits,
        ``fixed + part`` does not).

        Fitting is linear in k: every pair of rotors within the range's width, (f_i - f_j)
        + k (p_i - p_j) <= hi - lo; every rotor above the floor with the highest mean,
        -f_i - k p_i <= band[1] - lo; and below the ceiling with the lowest, f_i + k p_i <=
        hi - band[0]. Each holds at k = 0, so k is bounded by the constraints whose
        left side grows with k: the smallest of their (c - a) / b."""
        lo, hi = self.thrust_min_n, self.thrust_max_n
        width, floor, ceiling = hi - lo, band[1] - lo, hi - band[0]
        rotors = list(zip(fixed, part, strict=True))
        bounds = [(width - (f_i - f_j)) / (p_i - p_j) for f_i, p_i in rotors
                  for f_j, p_j in rotors if p_i > p_j]
        for f, p in rotors:
            if p < 0.0:
                bounds.append((floor + f) / -p)
            elif p > 0.0:
                bounds.append((ceiling - f) / p)
        return min(1.0, max(0.0, min(bounds)))

    def allocate(self, collective_n: float, torque_x: float, torque_y: float, torque_z: float,
                 max_shift_n: float = math.inf, max_drop_n: float | None = None) -> Thrusts:
        """:func:`allocate` on floats: the four thrusts [N] for a collective [N] and the
        torques [N m; FLU]."""
        asked, *band = self._mean_band(collective_n, max_shift_n, max_drop_n, 'allocate')
        roll_pitch = [x * torque_x + y * torque_y for x, y in self._per_roll_pitch]
        yaw = [z * torque_z for z in self._per_yaw]
        low, high = self._means(roll_pitch, band)
        if not low <= high + 1e-12:  # roll and pitch do not fit: no yaw, and they shrink
            yaw = [0.0, 0.0, 0.0, 0.0]
            scale = self._largest_scale([0.0, 0.0, 0.0, 0.0], roll_pitch, band)
            roll_pitch = [d * scale for d in roll_pitch]
            low, high = self._means(roll_pitch, band)
        # yaw may lower the mean but not raise it beyond what roll and pitch needed
        yaw_band = (band[0], max(asked, min(max(asked, low), high)))
        delta = [r + y for r, y in zip(roll_pitch, yaw, strict=True)]
        low, high = self._means(delta, yaw_band)
        if not low <= high + 1e-12:  # yaw does not fit: it shrinks
            scale = self._largest_scale(roll_pitch, yaw, yaw_band)
            delta = [r + y * scale for r, y in zip(roll_pitch, yaw, strict=True)]
            low, high = self._means(delta, yaw_band)
        mean = min(max(asked, low), max(low, high))
        lo, hi = self.thrust_min_n, self.thrust_max_n
        thrusts = [mean + d for d in delta]  # the clip only removes rounding
        return tuple([lo if t < lo else hi if t > hi else t for t in thrusts])

    def largest_torque(self, collective_n: float, axis_x: float, axis_y: float, axis_z: float,
                       max_shift_n: float = math.inf, max_drop_n: float | None = None) -> float:
        """:func:`largest_torque` on floats: the torque [N m] about the unit axis (FLU)."""
        _, low, high = self._mean_band(collective_n, max_shift_n, max_drop_n, 'largest_torque')
        lo, hi = self.thrust_min_n, self.thrust_max_n
        delta = [x * axis_x + y * axis_y + z * axis_z for x, y, z in self._per_torque]
        d_max, d_min = max(delta), min(delta)
        if d_max - d_min <= 0.0:
            raise ValueError(f'largest_torque: axis {[axis_x, axis_y, axis_z]} is not a torque')
        # k delta must fit around some mean in [low, high]: lo <= mean + k d_min, mean + k d_max
        # <= hi, so k (d_max - d_min) <= hi - lo, k d_max <= hi - low and -k d_min <= high - lo
        limits = [(hi - lo) / (d_max - d_min)]
        if d_max > 0.0:
            limits.append((hi - low) / d_max)
        if d_min < 0.0:
            limits.append((high - lo) / -d_min)
        return max(0.0, min(limits))


@functools.lru_cache(maxsize=16)
def _cached_mixer(params: VehicleParams) -> Mixer:
    return Mixer(params)


_last_mixer: tuple[VehicleParams, Mixer] | None = None


def _mixer_of(params: VehicleParams) -> Mixer:
    """The vehicle's :class:`Mixer` (cached: one per vehicle; the last one asked for without
    hashing the parameters, which are frozen)."""
    global _last_mixer
    if _last_mixer is None or _last_mixer[0] is not params:
        _last_mixer = params, _cached_mixer(params)
    return _last_mixer[1]


def _three(values: np.ndarray, name: str) -> list[float]:
    """Three floats of a vector (ValueError if it is not three numbers)."""
    if type(values) is tuple and len(values) == 3:
        x, y, z = values
        if type(x) is float and type(y) is float and type(z) is float:  # the cascade's
            return [x, y, z]
    try:
        return np.asarray(values, dtype=float).reshape(3).tolist()
    except ValueError as exc:
        raise ValueError(f'{name} must be three numbers, got {values!r}') from exc


def allocate(params: VehicleParams, collective_n: float, torques_nm: np.ndarray,
             max_shift_n: float = math.inf, max_drop_n: float | None = None) -> np.ndarray:
    """Four thrusts [N] within the rotors' range for a collective [N] and torques [N m; FLU];
    see the module docstring for what gives way when they cannot all be met. ``max_shift_n``:
    how far the mean rotor thrust may rise above ``collective_n / 4`` to make room [N];
    ``max_drop_n``: how far it may fall below (None: ``max_shift_n``)."""
    torques = _three(torques_nm, 'allocate: torques_nm')
    return np.array(_mixer_of(params).allocate(collective_n, *torques, max_shift_n, max_drop_n))


def largest_torque(params: VehicleParams, collective_n: float, axis: np.ndarray,
                   max_shift_n: float = math.inf, max_drop_n: float | None = None) -> float:
    """The largest torque [N m] about the unit ``axis`` (FLU) that ``allocate`` delivers in
    full with this collective [N] and these shift limits (as ``allocate``'s), with no other
    torque asked. For a yaw axis pass ``max_shift_n=0``: allocate never raises the mean for
    yaw. ValueError for an axis that is no torque."""
    axis_xyz = _three(axis, 'largest_torque: axis')
    return _mixer_of(params).largest_torque(collective_n, *axis_xyz, max_shift_n, max_drop_n)

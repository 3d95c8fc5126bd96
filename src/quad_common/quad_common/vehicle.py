"""Vehicle parameters and rotor geometry of the quadcopter, shared by the simulator and the mixer.

Frames: ``base_link`` is FLU (x forward, y left, z up), REP 103. The rotors sit on the diagonals
(an X configuration) at ``arm_length_m`` from the geometric centre, in its x-y plane, so the
moment arm about each body axis is ``l = L / sqrt(2)``. Every rotor pushes along +z (FLU).

Rotor order, used everywhere (thrust vectors, commands, the mixer):

====  ===========  ==============  ============================  ========
index  rotor        position [l]    spin, seen from above          yaw_sign
====  ===========  ==============  ============================  ========
0      front-left   (+1, +1, 0)     counter-clockwise               -1
1      front-right  (+1, -1, 0)     clockwise                       +1
2      rear-left    (-1, +1, 0)     clockwise                       +1
3      rear-right   (-1, -1, 0)     counter-clockwise               -1
====  ===========  ==============  ============================  ========

Diagonal rotors spin the same way. A rotor spinning counter-clockwise seen from above (angular
velocity +z) drags the airframe clockwise: its reaction torque is ``-kappa * thrust`` about +z.
Hence the yaw torque is ``sum(yaw_sign[i] * kappa * thrust[i])`` [N m, about +z FLU]; speeding
up rotors 1 and 2 yaws the vehicle to the left (counter-clockwise, +yaw in ENU).

With a rotor at ``r = (x, y, 0)`` and force ``(0, 0, T)`` the moment is ``r x F = (y T, -x T, 0)``:

- roll torque (about +x) ``= l (T0 - T1 + T2 - T3)``: more thrust on the left rotors lifts the
  left side, a positive roll (right side down);
- pitch torque (about +y) ``= -l (T0 + T1 - T2 - T3)``: more thrust on the front rotors lifts
  the nose, which in FLU is a *negative* rotation about +y (positive pitch is nose down);
- yaw torque (about +z) ``= kappa (-T0 + T1 + T2 - T3)``.

The mixer's moments are about the geometric centre (the rotors' centre). The dynamics adds the
moment of the collective thrust about a centre of mass displaced by ``com_offset_m``.
"""
from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from quad_common.config_field import config_field, require, validate

#: Standard gravity [m/s^2] (CGPM 1901; REP 103 uses SI).
STANDARD_GRAVITY_MPS2 = 9.80665

#: Rotor names in index order.
ROTOR_NAMES = ('front_left', 'front_right', 'rear_left', 'rear_right')
#: Signs of the rotor positions along body x and y, in units of the moment arm L/sqrt(2).
ROTOR_SIGNS_XY = ((1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0))
#: Reaction yaw torque sign per rotor: yaw torque = sum(YAW_SIGN[i] * kappa * thrust[i]).
YAW_SIGN = (-1.0, 1.0, 1.0, -1.0)

#: Relative slack of the inertia triangle inequality (FCND's flat 0.0023 + 0.0023 = 0.0046).
_INERTIA_SLACK = 1e-9


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of one quadcopter; defaults are FCND's (udacity/FCND-Controls-CPP)."""

    mass_kg: float = config_field(0.5, 'kg', 'total mass', gt=0.0)
    arm_length_m: float = config_field(
        0.17, 'm', 'distance of each rotor from the geometric centre; moment arm L/sqrt(2) per '
        'axis', gt=0.0)
    inertia_kgm2: tuple[float, float, float] = config_field(
        (0.0023, 0.0023, 0.0046), 'kg m^2',
        'principal moments of inertia about the centre of mass, FLU axes (Ixx, Iyy, Izz); each '
        'at most the sum of the other two (a rigid body)', gt=0.0)
    kappa_m: float = config_field(
        0.016, 'm', 'yaw torque per unit thrust (N m / N): reaction torque = kappa * thrust per '
        'rotor', gt=0.0)
    thrust_min_n: float = config_field(
        0.1, 'N', 'smallest thrust of an armed rotor (the motors idle); disarmed rotors give 0',
        ge=0.0)
    thrust_max_n: float = config_field(
        4.5, 'N', 'largest thrust of one rotor (above thrust_min_n)')
    motor_tau_up_s: float = config_field(
        0.01, 's', "first-order time constant of a rotor's thrust when it increases", gt=0.0)
    motor_tau_down_s: float = config_field(
        0.02, 's', "first-order time constant of a rotor's thrust when it decreases", gt=0.0)
    # FCND's physics has no drag; these are ours. At the 5 m/s horizontal speed limit,
    # 0.1 N s/m gives 0.5 N (1 m/s^2 on 0.5 kg), about an eighth of the horizontal force at the
    # 0.7 rad tilt limit (m g tan 0.7 = 4.1 N): a visible but small effect, the order of the
    # rotor (induced) drag of a 0.5 kg, 0.34 m quadcopter near hover. Vertically the rotor discs
    # meet the flow broadside, so more: 0.15 N s/m costs 0.3 N (6 % of the weight) at the 2 m/s
    # descent limit.
    drag_linear_ns_per_m: tuple[float, float, float] = config_field(
        (0.1, 0.1, 0.15), 'N s/m',
        'linear drag per world axis (E, N, U): force = -drag * (v_W - wind_W)', ge=0.0)
    com_offset_m: tuple[float, float, float] = config_field(
        (0.0, 0.0, 0.0), 'm; FLU',
        'centre of mass relative to the geometric centre, closer to it than the rotors; the '
        'rotors are placed about the geometric centre, so an offset makes the collective thrust '
        'a moment about the centre of mass')
    gravity_mps2: float = config_field(
        STANDARD_GRAVITY_MPS2, 'm/s^2', 'magnitude of gravity; it acts along -z of map (ENU)',
        gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'thrust_max_n', self.thrust_max_n > self.thrust_min_n,
                f'> thrust_min_n ({self.thrust_min_n!r}) [N]')
        inertia = self.inertia_kgm2
        for i in range(3):
            others = sum(inertia) - inertia[i]
            require(self, 'inertia_kgm2', inertia[i] <= others * (1.0 + _INERTIA_SLACK),
                    'a rigid body (each principal moment <= the sum of the other two) [kg m^2]')
        require(self, 'com_offset_m', math.hypot(*self.com_offset_m) < self.arm_length_m,
                f'closer to the centre than the rotors (arm_length_m {self.arm_length_m!r}) [m]')

    @property
    def moment_arm_m(self) -> float:
        """Moment arm of each rotor about the body x and y axes, L/sqrt(2) [m]."""
        return self.arm_length_m / math.sqrt(2.0)

    @property
    def weight_n(self) -> float:
        """Weight m g [N]."""
        return self.mass_kg * self.gravity_mps2

    @property
    def hover_thrust_n(self) -> float:
        """Thrust per rotor that holds a level hover with no centre-of-mass offset [N]."""
        return self.weight_n / 4.0

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> VehicleParams:
        """Parameters from a mapping of field names (vectors as lists); missing keys default.

        Raises ValueError naming an unknown key or a bad value.
        """
        if not isinstance(values, Mapping):
            raise ValueError(f'vehicle parameters: expected a mapping, got {values!r}')
        known = {f.name for f in fields(cls)}
        for key in values:
            if key not in known:
                raise ValueError(f'{key}: unknown vehicle parameter (known: '
                                 f'{", ".join(sorted(known))})')
        return cls(**dict(values))

    def to_mapping(self) -> dict[str, Any]:
        """Field names to plain floats and lists (YAML/JSON friendly)."""
        return {key: list(value) if isinstance(value, tuple) else value
                for key, value in asdict(self).items()}


def rotor_positions_B(params: VehicleParams) -> np.ndarray:
    """Rotor positions relative to the geometric centre [m; FLU], shape (4, 3), rotor order."""
    arm = params.moment_arm_m
    return np.array([[sx * arm, sy * arm, 0.0] for sx, sy in ROTOR_SIGNS_XY])


def yaw_signs() -> np.ndarray:
    """Reaction yaw torque sign per rotor (see the module docstring), shape (4,)."""
    return np.array(YAW_SIGN)


def mixer_matrix(params: VehicleParams) -> np.ndarray:
    """Matrix M with ``M @ thrusts = (collective, torque_x, torque_y, torque_z)``.

    Thrusts [N] in rotor order; collective thrust [N] along +z FLU; torques [N m] about the FLU
    axes through the geometric centre (not the centre of mass; see the module docstring).
    """
    positions = rotor_positions_B(params)
    thrust_dir = np.array([0.0, 0.0, 1.0])
    moments = np.cross(positions, thrust_dir).T  # column i: r_i x z_B, the moment per newton
    moments[2] = params.kappa_m * yaw_signs()
    return np.vstack([np.ones(4), moments])


def wrench_from_thrusts(params: VehicleParams, thrusts_n: np.ndarray) -> np.ndarray:
    """(collective [N], torque_x, torque_y, torque_z [N m]) of the rotor thrusts (4,) [N]."""
    return mixer_matrix(params) @ np.asarray(thrusts_n, dtype=float).reshape(4)


def thrusts_from_wrench(params: VehicleParams, collective_n: float,
                        torques_nm: np.ndarray) -> np.ndarray:
    """Rotor thrusts (4,) [N] giving the collective thrust [N] and torques (3,) [N m; FLU about
    the geometric centre]; the exact inverse of ``mixer_matrix``, not clipped to the limits.
    """
    wrench = np.concatenate([[float(collective_n)],
                             np.asarray(torques_nm, dtype=float).reshape(3)])
    return np.linalg.solve(mixer_matrix(params), wrench)


def load_vehicle(path: str | os.PathLike[str]) -> VehicleParams:
    """Read a vehicle from a ROS 2 parameter file (``config/vehicle.yaml``).

    Layout: ``/**: {ros__parameters: {vehicle: {mass_kg: 0.5, inertia_kgm2: [...], ...}}}``.
    Missing keys take the defaults. Raises FileNotFoundError if the file does not exist, and
    ValueError naming the file and the key for any unknown key or bad value.
    """
    from quad_common.param_file import load_sections

    return load_sections(path, '/**', {'vehicle': VehicleParams})['vehicle']

"""The cascaded controller of the thesis and FCND (ROS-free): position and altitude loops give
accelerations, the roll-pitch loop turns them into body-rate commands, the body-rate loop into
moments, the mixer into four rotor thrusts.

Frames: ``map`` ENU for positions, velocities and accelerations, ``base_link`` FLU for rates
and moments, quaternions (x, y, z, w). Gains and limits come from ``CascadeConfig``, whose
defaults are ``config/control.yaml``'s (FCND's parallel-form gain set; the file says where and
why it differs). Every loop with an integrator uses the one :class:`quad_control.pid.Pid`.

The four thrusts come from ``quad_control.mixer.allocate``: when the rotors saturate, the
collective gives way (by at most ``max_collective_shift_n`` per rotor), then yaw, then roll and
pitch together, so a vehicle that climbs as hard as it can still keeps its horizontal control;
while the collective could not be delivered the altitude integral holds. A loop whose gain is
0 is off (FCND's scenarios 1 and 2 switch the position loops off that way): with
``kp_vel_xy = 0`` the lateral command is the acceleration feed-forward alone, likewise
vertically.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.rotations import euler_zyx_from_quat, rotation_matrix, wrap_angle
from quad_common.vehicle import VehicleParams
from quad_control.mixer import allocate
from quad_control.pid import Pid, PidConfig

#: The delivered collective may differ from the asked one by this before it counts as
#: saturated [N] (allocate's result is exact otherwise, up to rounding).
COLLECTIVE_TOLERANCE_N = 1e-6


@dataclass(frozen=True)
class CascadeConfig:
    """Gains [1/s, 1/s^2] and limits [SI] of the cascade."""

    kp_pos_xy: float = 30.0
    kp_pos_z: float = 20.0
    ki_pos_z: float = 40.0
    kp_vel_xy: float = 11.0
    kp_vel_z: float = 9.0
    kp_bank: float = 16.0
    kp_yaw: float = 2.0
    kp_pqr: tuple[float, float, float] = (95.0, 95.0, 6.0)
    max_tilt_rad: float = 0.7
    max_ascent_mps: float = 5.0
    max_descent_mps: float = 2.0
    max_speed_xy_mps: float = 5.0
    max_accel_xy_mps2: float = 12.0
    integral_limit_mps2: float = 10.0
    """Largest vertical acceleration the altitude integrator may add [m/s^2] (a vehicle
    60 % heavier than modelled needs 0.6 g)."""
    max_collective_shift_n: float = 0.25
    """How far the mixer may move the mean rotor thrust from the asked collective to keep
    the attitude torques when the rotors saturate [N per rotor] (quad_control.mixer)."""
    integrate_within_m: float = 0.5
    """The altitude integrator runs only this close to the commanded height [m]: it
    corrects a steady offset (mass, thrust), not the transient of a climb."""

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(v) and v >= 0 for v in values):
                raise ValueError(f'cascade: {name} must be finite and >= 0, got {value}')
        for pos, vel in (('kp_pos_xy', 'kp_vel_xy'), ('kp_pos_z', 'kp_vel_z')):
            if getattr(self, pos) > 0 and not getattr(self, vel) > 0:
                raise ValueError(f'cascade: {pos} > 0 needs {vel} > 0 (the position loop '
                                 f'commands a velocity)')
        if not 0 < self.max_tilt_rad < math.pi / 2:
            raise ValueError(f'cascade: max_tilt_rad must be in (0, pi/2), got '
                             f'{self.max_tilt_rad}')


@dataclass(frozen=True)
class Setpoint:
    """Where to be [m; map ENU], how fast [m/s] and with which extra acceleration [m/s^2],
    and the heading [rad, ENU: 0 faces east]."""

    p_W: np.ndarray
    v_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0


class Cascade:
    """See the module docstring. ``update`` returns the four rotor thrusts [N]."""

    def __init__(self, vehicle: VehicleParams, config: CascadeConfig | None = None) -> None:
        self.vehicle = vehicle
        self.config = c = config or CascadeConfig()
        # the altitude loop's integral of the height error (FCND's KiPosZ) [m/s^2]
        self.altitude_integral = Pid(PidConfig(ki=c.ki_pos_z,
                                               integral_limit=c.integral_limit_mps2))
        self.inertia = np.array(vehicle.inertia_kgm2, dtype=float)
        self.collective_saturated = False
        """The mixer could not give last period's collective (it gave way to attitude)."""

    def reset(self) -> None:
        """Forget the integrators (e.g. when landed)."""
        self.altitude_integral.reset()
        self.collective_saturated = False

    def update(self, dt_s: float, setpoint: Setpoint, p_W: np.ndarray, v_W: np.ndarray,
               q_WB: np.ndarray, omega_B: np.ndarray) -> np.ndarray:
        """One control period: the estimate in, four thrusts out (clipped to the rotors'
        range). ValueError for NaN or infinite inputs: the caller holds its last command."""
        arrays = (setpoint.p_W, setpoint.v_W, setpoint.a_W, p_W, v_W, q_WB, omega_B)
        if not all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays) or \
                not math.isfinite(setpoint.yaw_rad):
            raise ValueError('cascade: a setpoint or state value is not finite')
        c, m, g = self.config, self.vehicle.mass_kg, self.vehicle.gravity_mps2
        R = rotation_matrix(q_WB)

        # FCND's parallel form, a = kp_pos e_p + kp_vel e_v + a_ff, written as a velocity
        # command (kp_pos / kp_vel) e_p + v_ff so that the speed limits apply to it
        # altitude, with an integrator of the height error
        wanted = _ratio(c.kp_pos_z, c.kp_vel_z) * (setpoint.p_W[2] - p_W[2]) + setpoint.v_W[2]
        vz_cmd = min(max(wanted, -c.max_descent_mps), c.max_ascent_mps)
        # the integral holds during a climb towards the height (or a rate-limited one) and
        # while the rotors could not give the collective asked for last period: no wind-up;
        # it runs near the height, or when the vehicle is not closing the gap (a heavier
        # vehicle than modelled sinks: that is what the integral is for)
        error_z = setpoint.p_W[2] - p_W[2]
        closing = error_z * (v_W[2] - setpoint.v_W[2]) > 0
        near = ((abs(error_z) <= c.integrate_within_m or not closing) and vz_cmd == wanted
                and not self.collective_saturated)
        az = (c.kp_vel_z * (vz_cmd - v_W[2]) + setpoint.a_W[2]
              + self.altitude_integral.update(setpoint.p_W[2], p_W[2], dt_s, integrate=near))
        # tilt compensation only up to the tilt limit: a vehicle knocked further over needs
        # its rotors for the torque that rights it, not for height
        collective = m * (g + az) / max(R[2, 2], math.cos(c.max_tilt_rad))
        collective = min(max(collective, 4 * self.vehicle.thrust_min_n),
                         4 * self.vehicle.thrust_max_n)

        # lateral: velocity command, then acceleration, both limited
        v_cmd = _ratio(c.kp_pos_xy, c.kp_vel_xy) * (setpoint.p_W[:2] - p_W[:2]) + setpoint.v_W[:2]
        v_cmd *= min(1.0, c.max_speed_xy_mps / max(np.linalg.norm(v_cmd), 1e-9))
        a_cmd = c.kp_vel_xy * (v_cmd - v_W[:2]) + setpoint.a_W[:2]
        a_cmd *= min(1.0, c.max_accel_xy_mps2 / max(np.linalg.norm(a_cmd), 1e-9))

        # roll-pitch: the body z axis in the world, b = R[:2, 2], must point along a / c
        b_cmd = a_cmd * m / collective
        b_max = math.sin(c.max_tilt_rad)
        b_cmd *= min(1.0, b_max / max(np.linalg.norm(b_cmd), 1e-9))
        b_dot = c.kp_bank * (b_cmd - R[:2, 2])
        # b_dot = [[-R01, R00], [-R11, R10]] (p, q), whose determinant is R22
        p_cmd = (R[1, 0] * b_dot[0] - R[0, 0] * b_dot[1]) / R[2, 2]
        q_cmd = (R[1, 1] * b_dot[0] - R[0, 1] * b_dot[1]) / R[2, 2]

        # yaw, then body rates to moments
        yaw = euler_zyx_from_quat(q_WB)[2]
        r_cmd = c.kp_yaw * float(wrap_angle(setpoint.yaw_rad - yaw))
        rate_error = np.array([p_cmd, q_cmd, r_cmd]) - np.asarray(omega_B, dtype=float)
        torques = self.inertia * np.array(c.kp_pqr) * rate_error
        thrusts = allocate(self.vehicle, collective, torques, c.max_collective_shift_n)
        self.collective_saturated = abs(float(thrusts.sum()) - collective) > \
            COLLECTIVE_TOLERANCE_N
        return thrusts


def _ratio(kp_pos: float, kp_vel: float) -> float:
    """The parallel form's position gain as a velocity command's gain (0 when the loop is off)."""
    return kp_pos / kp_vel if kp_vel > 0 else 0.0

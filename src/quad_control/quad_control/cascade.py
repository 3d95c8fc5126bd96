"""The cascaded controller of the thesis and FCND (ROS-free): position and altitude loops give
accelerations, the roll-pitch loop turns them into body-rate commands, the body-rate loop into
moments, the mixer into four rotor thrusts.

Frames: ``map`` ENU for positions, velocities and accelerations, ``base_link`` FLU for rates
and moments, quaternions (x, y, z, w). Gains and limits come from ``CascadeConfig`` (the gain
set REFERENCE_BARS reports to pass all five FCND scenarios, in FCND's parallel form). Every loop
with an integrator uses the one :class:`quad_control.pid.Pid`.

The thrusts are clipped per rotor for now: ``quad_control.mixer.allocate`` (attitude first) is
not wired in yet; with it the closed-loop 2 m step test settles slightly slower (0.106 m at
1.5 s), so gains and allocation are to be tuned together (issue 5).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.rotations import euler_zyx_from_quat, rotation_matrix, wrap_angle
from quad_common.vehicle import VehicleParams, thrusts_from_wrench
from quad_control.pid import Pid, PidConfig


@dataclass(frozen=True)
class CascadeConfig:
    """Gains [1/s, 1/s^2] and limits [SI] of the cascade."""

    kp_pos_xy: float = 30.0
    kp_pos_z: float = 20.0
    ki_pos_z: float = 40.0
    kp_vel_xy: float = 13.0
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
    integrate_within_m: float = 0.5
    """The altitude integrator runs only this close to the commanded height [m]: it
    corrects a steady offset (mass, thrust), not the transient of a climb."""

    def __post_init__(self) -> None:
        for name, value in self.__dict__.items():
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(v) and v >= 0 for v in values):
                raise ValueError(f'cascade: {name} must be finite and >= 0, got {value}')
        if not (self.kp_vel_xy > 0 and self.kp_vel_z > 0):
            raise ValueError('cascade: kp_vel_xy and kp_vel_z must be > 0')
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

    def reset(self) -> None:
        """Forget the integrators (e.g. when landed)."""
        self.altitude_integral.reset()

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
        wanted = c.kp_pos_z / c.kp_vel_z * (setpoint.p_W[2] - p_W[2]) + setpoint.v_W[2]
        vz_cmd = min(max(wanted, -c.max_descent_mps), c.max_ascent_mps)
        # the integral holds during a climb (far from the height, or rate-limited): no wind-up
        near = abs(setpoint.p_W[2] - p_W[2]) <= c.integrate_within_m and vz_cmd == wanted
        az = (c.kp_vel_z * (vz_cmd - v_W[2]) + setpoint.a_W[2]
              + self.altitude_integral.update(setpoint.p_W[2], p_W[2], dt_s, integrate=near))
        collective = m * (g + az) / max(R[2, 2], 0.1)
        collective = min(max(collective, 4 * self.vehicle.thrust_min_n),
                         4 * self.vehicle.thrust_max_n)

        # lateral: velocity command, then acceleration, both limited
        v_cmd = c.kp_pos_xy / c.kp_vel_xy * (setpoint.p_W[:2] - p_W[:2]) + setpoint.v_W[:2]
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
        thrusts = thrusts_from_wrench(self.vehicle, collective, torques)
        return np.clip(thrusts, self.vehicle.thrust_min_n, self.vehicle.thrust_max_n)

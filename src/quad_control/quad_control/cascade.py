"""The cascaded controller of the thesis and FCND (ROS-free): position and altitude loops give
accelerations, the tilt loop turns them into body-rate commands, the body-rate loop into
moments, the mixer into four rotor thrusts.

Frames: ``map`` ENU for positions, velocities and accelerations, ``base_link`` FLU for rates
and moments, quaternions (x, y, z, w). Gains and limits come from ``CascadeConfig``, whose
defaults are ``config/control.yaml``'s (FCND's parallel-form gain set, retuned where the file
says why). Every loop with an integrator uses the one :class:`quad_control.pid.Pid`.

The loops, outside in:

- Altitude: FCND's parallel form written as a velocity command, ``(kp_pos_z / kp_vel_z) e_z +
  v_ff`` within the climb and sink limits, then ``kp_vel_z`` on the velocity error. Two
  integrals estimate what the model misses (a heavier vehicle, a downdraft): FCND's integral
  of the height error (``ki_pos_z``, only near the height or while the gap is not closing) and
  PX4's integral of the vertical velocity error (``ki_vel_z``, which reacts as soon as the
  vehicle sinks and stays put through a normal climb). Their sum is read as a thrust scale
  ``1 + integral / g``: the whole thrust vector, not only its vertical part, is scaled, so a
  vehicle twice as heavy as modelled also gets twice the force for its horizontal
  acceleration (PX4 scales by its estimated hover thrust the same way).
- Horizontal: the velocity command is ``(kp_pos_xy / kp_vel_xy) e_p`` near the point and, far
  from it, the speed from which the vehicle can still stop with ``position_brake_ratio`` of
  the acceleration its tilt limit allows (ArduPilot's square-root controller), plus the
  velocity feed-forward, within the speed limit; then ``kp_vel_xy`` on the velocity error
  plus the acceleration feed-forward, within the acceleration limit, through a first-order
  filter of ``accel_filter_s`` (a trajectory held for 20 ms between its points steps the
  velocity error; unfiltered, each step asks for the rotors' whole torque).
- Tilt: the desired thrust axis is the force's direction, within ``max_tilt_rad`` of up; the
  body-rate command turns the body z axis towards it about the shortest axis (reduced
  attitude: valid at any attitude, also upside down), at ``kp_bank`` times the angle near it
  and, farther, at the rate from which ``tilt_brake_ratio`` of the torque the rotors have
  left about that axis (``quad_control.mixer.largest_torque``) can still stop it. FCND's
  linear roll-pitch law asks for more than the rotors give after a 30 rad/s spin and
  overshoots; this one brakes in time.
- Yaw: ``kp_yaw`` times the heading error, the short way round; within
  ``YAW_HYSTERESIS_RAD`` of a half turn, the way the vehicle already turns (the wrapped
  error's sign flips at every crossing of the half turn, and following it dithers).
- Body rates: ``kp_pqr`` times the rate error, in moments (``I kp_pqr``). The measured rates
  are predicted ``gyro_lag_s`` ahead with the angular acceleration of the modelled rotor
  thrusts: FCND's gyro filter delays them by about 4 ms, which while braking at the rotors'
  400 rad/s^2 is 1.6 rad/s, and the loop would brake too late.
- Mixer: ``quad_control.mixer.allocate``; when the rotors saturate, the collective gives way
  (up by at most ``max_collective_shift_n`` per rotor, down freely), then yaw, then roll and
  pitch together, so a vehicle that climbs as hard as it can still keeps its horizontal
  control; while the collective could not be delivered the altitude integrals hold.
- Rotor lag: each rotor follows its command with a first-order lag (``VehicleParams``' 10 ms
  up, 20 ms down). The controller runs that model on its own commands and leads each command
  by the modelled gap so the rotor settles in about ``motor_lag_target_s`` instead (clipped
  to the rotor's range); the lag is what limits the body-rate loop's gain.

A loop whose gain is 0 is off (FCND's scenarios 1 and 2 switch the position loops off that
way): with ``kp_vel_xy = 0`` the lateral command is the acceleration feed-forward alone,
likewise vertically, and the velocity integral runs only with ``kp_vel_z > 0``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from quad_common.rotations import rotation_matrix, wrap_angle
from quad_common.vehicle import VehicleParams, mixer_matrix
from quad_control.mixer import allocate, largest_torque
from quad_control.pid import Pid, PidConfig

#: The delivered collective may differ from the asked one by this before it counts as
#: saturated [N] (allocate's result is exact otherwise, up to rounding).
COLLECTIVE_TOLERANCE_N = 1e-6
#: The thrust scale never falls below this (an integral that asks for less than a quarter of
#: the modelled thrust is a transient, not a lighter vehicle).
MIN_THRUST_SCALE = 0.25
#: Within this of a half turn [rad] the yaw loop keeps turning the way the vehicle already
#: turns (faster than YAW_TURNING_RADPS) instead of following the wrapped error's sign, which
#: flips at every crossing of the half turn.
YAW_HYSTERESIS_RAD = 0.3
YAW_TURNING_RADPS = 0.1


@dataclass(frozen=True)
class CascadeConfig:
    """Gains [1/s, 1/s^2, 1/s^3] and limits [SI] of the cascade (config/control.yaml says
    why each has its value)."""

    kp_pos_xy: float = 50.0
    kp_pos_z: float = 20.0
    ki_pos_z: float = 40.0
    ki_vel_z: float = 20.0
    """Integral gain of the vertical velocity error [1/s^2]."""
    kp_vel_xy: float = 15.0
    kp_vel_z: float = 9.0
    kp_bank: float = 32.0
    kp_yaw: float = 4.0
    kp_pqr: tuple[float, float, float] = (95.0, 95.0, 15.0)
    max_tilt_rad: float = 0.7
    max_ascent_mps: float = 5.0
    max_descent_mps: float = 2.0
    max_speed_xy_mps: float = 5.0
    max_accel_xy_mps2: float = 12.0
    integral_limit_mps2: float = 15.0
    """Largest vertical acceleration the altitude integrals may add, each and together
    [m/s^2] (a vehicle 2.2 times as heavy as modelled needs 1.2 g)."""
    max_collective_shift_n: float = 1.0
    """How far the mixer may raise the mean rotor thrust above the asked collective to keep
    the attitude torques when the rotors saturate [N per rotor] (quad_control.mixer)."""
    integrate_within_m: float = 0.5
    """The height-error integral runs only this close to the commanded height [m], or while
    the gap is not closing: it corrects a steady offset, not the transient of a climb."""
    position_brake_ratio: float = 0.6
    """Share of the horizontal acceleration the tilt limit allows (g tan max_tilt_rad) that
    the position loop plans to stop with [1]."""
    tilt_brake_ratio: float = 0.35
    """Share of the rotors' remaining torque the tilt loop plans to stop a rotation with
    [1]."""
    accel_filter_s: float = 0.01
    """Time constant of the low-pass filter on the horizontal acceleration command [s]."""
    motor_lag_target_s: float = 0.005
    """Settling time constant the rotor commands are led to [s] (0: no lead)."""
    gyro_lag_s: float = 0.004
    """How far the measured body rates lag [s] (FCND's 250 Hz gyro filter)."""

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
        for name in ('position_brake_ratio', 'tilt_brake_ratio'):
            if not getattr(self, name) <= 1:
                raise ValueError(f'cascade: {name} must be in [0, 1], got '
                                 f'{getattr(self, name)}')


@dataclass(frozen=True)
class Setpoint:
    """Where to be [m; map ENU], how fast [m/s] and with which extra acceleration [m/s^2],
    and the heading [rad, ENU: 0 faces east]."""

    p_W: np.ndarray
    v_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_W: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0

    def at(self, dt_s: float) -> Setpoint:
        """This setpoint ``dt_s`` later, moving on with its velocity and acceleration
        (constant acceleration, heading held): how a setpoint sent at a lower rate than the
        controller's is followed between its messages. ``dt_s`` <= 0: itself."""
        if dt_s <= 0.0:
            return self
        return Setpoint(self.p_W + self.v_W * dt_s + 0.5 * self.a_W * dt_s * dt_s,
                        self.v_W + self.a_W * dt_s, self.a_W, self.yaw_rad)


def sqrt_rate(error: float, gain: float, decel: float) -> float:
    """The rate that closes ``error`` (>= 0): ``gain * error`` near zero and, beyond
    ``decel / gain^2``, the rate from which a constant deceleration ``decel`` stops at zero
    (ArduPilot's sqrt_controller; continuous with a continuous slope). ``decel`` 0: linear."""
    if decel <= 0 or gain <= 0:
        return gain * error
    linear = decel / (gain * gain)
    if error <= linear:
        return gain * error
    return math.sqrt(2.0 * decel * (error - 0.5 * linear))


class Cascade:
    """See the module docstring. ``update`` returns the four rotor thrust commands [N]."""

    def __init__(self, vehicle: VehicleParams, config: CascadeConfig | None = None) -> None:
        self.vehicle = vehicle
        self.config = c = config or CascadeConfig()
        # the altitude loop's integrals (FCND's KiPosZ; PX4's velocity integral) [m/s^2]
        self.altitude_integral = Pid(PidConfig(ki=c.ki_pos_z,
                                               integral_limit=c.integral_limit_mps2))
        self.velocity_integral = Pid(PidConfig(ki=c.ki_vel_z,
                                               integral_limit=c.integral_limit_mps2))
        self.inertia = np.array(vehicle.inertia_kgm2, dtype=float)
        self._torque_per_thrust = mixer_matrix(vehicle)[1:]
        self._rate_gains = self.inertia * np.array(c.kp_pqr, dtype=float)  # [N m per rad/s]
        self.collective_saturated = False
        """The mixer could not give last period's collective (it gave way to attitude)."""
        self.rotor_thrusts_n: np.ndarray | None = None
        """The modelled thrust of each rotor now [N] (None before the first command)."""
        self._accel_xy: np.ndarray | None = None

    def reset(self) -> None:
        """Forget the integrators, filters and the rotor model (e.g. when landed)."""
        self.altitude_integral.reset()
        self.velocity_integral.reset()
        self.collective_saturated = False
        self.rotor_thrusts_n = None
        self._accel_xy = None

    @property
    def thrust_scale(self) -> float:
        """How much more thrust than modelled the vehicle needs (the altitude integrals)."""
        limit = self.config.integral_limit_mps2
        integral = self.altitude_integral.integral_term + self.velocity_integral.integral_term
        integral = min(max(integral, -limit), limit)
        return max(1.0 + integral / self.vehicle.gravity_mps2, MIN_THRUST_SCALE)

    def update(self, dt_s: float, setpoint: Setpoint, p_W: np.ndarray, v_W: np.ndarray,
               q_WB: np.ndarray, omega_B: np.ndarray) -> np.ndarray:
        """One control period: the estimate in, four thrusts out (within the rotors' range).
        ValueError for NaN or infinite inputs or a period that is not > 0, before any state
        changes: the caller holds its last command."""
        arrays = (setpoint.p_W, setpoint.v_W, setpoint.a_W, p_W, v_W, q_WB, omega_B)
        if not all(np.isfinite(np.asarray(a, dtype=float)).all() for a in arrays) or \
                not math.isfinite(setpoint.yaw_rad):
            raise ValueError('cascade: a setpoint or state value is not finite')
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f'cascade: dt_s must be finite and > 0, got {dt_s}')
        R = rotation_matrix(q_WB)  # normalizes; ValueError for no rotation
        p_W, v_W, omega_B = (np.asarray(a, dtype=float) for a in (p_W, v_W, omega_B))
        c, m, g = self.config, self.vehicle.mass_kg, self.vehicle.gravity_mps2

        specific_z = g + self._vertical_accel(dt_s, setpoint, p_W, v_W)
        accel_xy = self._horizontal_accel(dt_s, setpoint, p_W, v_W)
        # the force asked for, scaled by the thrust the vehicle turned out to need; tilt
        # compensation only up to the tilt limit: a vehicle knocked further over needs its
        # rotors for the torque that rights it, not for height
        force = m * self.thrust_scale * np.array([accel_xy[0], accel_xy[1], specific_z])
        lo, hi = 4 * self.vehicle.thrust_min_n, 4 * self.vehicle.thrust_max_n
        wanted = force[2] / max(R[2, 2], math.cos(c.max_tilt_rad))
        collective = min(max(wanted, lo), hi)
        axis_W = self._thrust_axis(force)

        rate_cmd = np.zeros(3)
        rate_cmd[:2] = self._tilt_rates(R, axis_W, collective)
        rate_cmd[2] = self._yaw_rate(R, setpoint.yaw_rad, float(omega_B[2]))
        torques = self._rate_gains * (rate_cmd - self._predicted_rates(omega_B))
        thrusts = allocate(self.vehicle, collective, torques, c.max_collective_shift_n,
                           math.inf)
        self.collective_saturated = wanted != collective or \
            abs(float(thrusts.sum()) - collective) > COLLECTIVE_TOLERANCE_N
        return self._lead_rotors(dt_s, thrusts)

    # -- the loops ------------------------------------------------------------------------
    def _vertical_accel(self, dt_s: float, setpoint: Setpoint, p_W: np.ndarray,
                        v_W: np.ndarray) -> float:
        """The vertical acceleration asked for [m/s^2] (the integrals enter as the thrust
        scale); updates the integrals."""
        c = self.config
        error_z = setpoint.p_W[2] - p_W[2]
        wanted = _ratio(c.kp_pos_z, c.kp_vel_z) * error_z + setpoint.v_W[2]
        vz_cmd = min(max(wanted, -c.max_descent_mps), c.max_ascent_mps)
        # the integrals hold while the rotors could not give the collective asked for last
        # period and while the climb or sink rate is limited (no wind-up: the velocity error
        # of a rate-limited leg is the leg's own transient); the height-error integral also
        # during a climb towards the height; it runs near the height, or when the vehicle is
        # not closing the gap (a heavier vehicle than modelled sinks: that is what it is for)
        free = vz_cmd == wanted and not self.collective_saturated
        closing = error_z * (v_W[2] - setpoint.v_W[2]) > 0
        near = (abs(error_z) <= c.integrate_within_m or not closing) and free
        self.altitude_integral.update(setpoint.p_W[2], p_W[2], dt_s, integrate=near)
        self.velocity_integral.update(vz_cmd, v_W[2], dt_s, integrate=free and c.kp_vel_z > 0)
        return c.kp_vel_z * (vz_cmd - v_W[2]) + setpoint.a_W[2]

    def _horizontal_accel(self, dt_s: float, setpoint: Setpoint, p_W: np.ndarray,
                          v_W: np.ndarray) -> np.ndarray:
        """The horizontal acceleration asked for [m/s^2; map], filtered; updates the filter."""
        c = self.config
        error = setpoint.p_W[:2] - p_W[:2]
        distance = float(np.linalg.norm(error))
        brake = c.position_brake_ratio * self.vehicle.gravity_mps2 * math.tan(c.max_tilt_rad)
        speed = sqrt_rate(distance, _ratio(c.kp_pos_xy, c.kp_vel_xy), brake)
        v_cmd = (error * (speed / distance) if distance > 0 else np.zeros(2)) + setpoint.v_W[:2]
        v_cmd *= min(1.0, c.max_speed_xy_mps / max(np.linalg.norm(v_cmd), 1e-9))
        a_cmd = c.kp_vel_xy * (v_cmd - v_W[:2]) + setpoint.a_W[:2]
        a_cmd *= min(1.0, c.max_accel_xy_mps2 / max(np.linalg.norm(a_cmd), 1e-9))
        if self._accel_xy is None or c.accel_filter_s <= 0:
            self._accel_xy = a_cmd
        else:
            self._accel_xy = self._accel_xy + (1.0 - math.exp(-dt_s / c.accel_filter_s)) * (
                a_cmd - self._accel_xy)
        return self._accel_xy

    def _thrust_axis(self, force: np.ndarray) -> np.ndarray:
        """The unit thrust direction [map] for a force, within the tilt limit of up."""
        up = max(float(force[2]), 4 * self.vehicle.thrust_min_n)  # never down or sideways
        horizontal = force[:2] / math.hypot(force[0], force[1], up)
        largest = math.sin(self.config.max_tilt_rad)
        horizontal = horizontal * min(1.0, largest / max(np.linalg.norm(horizontal), 1e-12))
        return np.array([horizontal[0], horizontal[1],
                         math.sqrt(max(0.0, 1.0 - float(horizontal @ horizontal)))])

    def _tilt_rates(self, R: np.ndarray, axis_W: np.ndarray, collective: float) -> np.ndarray:
        """Body rates p, q [rad/s] that turn the body z axis towards ``axis_W``."""
        c = self.config
        goal_B = R.T @ axis_W
        turn = np.array([-goal_B[1], goal_B[0]])  # e_z x goal: the shortest rotation's axis
        sine = math.hypot(turn[0], turn[1])
        angle = math.atan2(sine, goal_B[2])
        if sine < 1e-9:
            if angle < 1.0:
                return np.zeros(2)  # there already
            turn, sine = np.array([1.0, 0.0]), 1.0  # upside down: any axis will do
        unit = turn / sine
        inertia = float(unit @ (self.inertia[:2] * unit))
        authority = largest_torque(self.vehicle, collective, [unit[0], unit[1], 0.0],
                                   c.max_collective_shift_n, math.inf) / inertia
        return unit * sqrt_rate(angle, c.kp_bank, c.tilt_brake_ratio * authority)

    def _yaw_rate(self, R: np.ndarray, yaw_rad: float, turning_radps: float) -> float:
        """Body rate r [rad/s] that turns the heading to ``yaw_rad`` the short way (near a
        half turn: the way it already turns)."""
        error = float(wrap_angle(yaw_rad - math.atan2(R[1, 0], R[0, 0])))
        if abs(error) > math.pi - YAW_HYSTERESIS_RAD and abs(turning_radps) > \
                YAW_TURNING_RADPS and error * turning_radps < 0:
            error -= math.copysign(2.0 * math.pi, error)
        return self.config.kp_yaw * error

    def _predicted_rates(self, omega_B: np.ndarray) -> np.ndarray:
        """The body rates now [rad/s]: the measured ones moved ``gyro_lag_s`` ahead with the
        angular acceleration of the modelled rotor thrusts."""
        if self.rotor_thrusts_n is None or self.config.gyro_lag_s <= 0:
            return omega_B
        torque = self._torque_per_thrust @ self.rotor_thrusts_n
        return omega_B + self.config.gyro_lag_s * torque / self.inertia

    def _lead_rotors(self, dt_s: float, thrusts: np.ndarray) -> np.ndarray:
        """The rotor commands that bring the modelled thrusts to ``thrusts`` within about
        ``motor_lag_target_s``; advances the rotor model by one period."""
        v, target = self.vehicle, self.config.motor_lag_target_s
        modelled = self.rotor_thrusts_n
        if modelled is None:
            self.rotor_thrusts_n = thrusts.copy()  # the rotors start at the first command
            return thrusts
        command = thrusts
        if target > 0:
            tau = np.where(thrusts > modelled, v.motor_tau_up_s, v.motor_tau_down_s)
            gain = np.maximum(tau / target - 1.0, 0.0)
            command = np.clip(thrusts + gain * (thrusts - modelled), v.thrust_min_n,
                              v.thrust_max_n)
        tau = np.where(command > modelled, v.motor_tau_up_s, v.motor_tau_down_s)
        self.rotor_thrusts_n = command + (modelled - command) * np.exp(-dt_s / tau)
        return command


def _ratio(kp_pos: float, kp_vel: float) -> float:
    """The parallel form's position gain as a velocity command's gain (0 when the loop is off)."""
    return kp_pos / kp_vel if kp_vel > 0 else 0.0

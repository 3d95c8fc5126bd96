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

The period's arithmetic is on Python floats (3-vectors as tuples, the mixer's and the rotors'
constants precomputed): a numpy call on a 3-vector costs more than its arithmetic, and the
update runs 500 times a second on the control loop's critical path. ``update`` takes arrays
or sequences and returns an array.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from quad_common.config_field import config_field, require, validate
from quad_common.rotations import TWO_PI, rotation_rows
from quad_common.vehicle import VehicleParams, mixer_matrix
from quad_control.mixer import Mixer, Thrusts, allocate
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
#: How long the ground-contact condition must hold [s] (PX4's land detector waits a third of
#: its 1 s trigger time; at the lowest thrust a vehicle in the air falls faster than 0.2 m/s
#: after 20 ms, and the mission's touchdown wait is 0.5 s).
GROUND_CONTACT_S = 0.1
YAW_TURNING_RADPS = 0.1


@dataclass(frozen=True)
class CascadeConfig:
    """Gains [1/s, 1/s^2, 1/s^3] and limits [SI] of the cascade (config/control.yaml says
    why each has its value)."""

    kp_pos_xy: float = config_field(50.0, '1/s^2', 'horizontal position gain', ge=0.0)
    kp_pos_z: float = config_field(20.0, '1/s^2', 'vertical position gain (FCND kpPosZ)', ge=0.0)
    ki_pos_z: float = config_field(40.0, '1/s^3', 'integral gain of the height error (FCND '
                                   'KiPosZ)', ge=0.0)
    ki_vel_z: float = config_field(
        20.0, '1/s^2', "integral gain of the vertical velocity error (PX4's velocity integrator)",
        ge=0.0)
    kp_vel_xy: float = config_field(15.0, '1/s', 'horizontal velocity gain', ge=0.0)
    kp_vel_z: float = config_field(9.0, '1/s', 'vertical velocity gain (FCND kpVelZ)', ge=0.0)
    kp_bank: float = config_field(32.0, '1/s', 'tilt gain (roll and pitch)', ge=0.0)
    kp_yaw: float = config_field(4.0, '1/s', 'yaw gain', ge=0.0)
    kp_pqr: tuple[float, float, float] = config_field(
        (95.0, 95.0, 15.0), '1/s', 'body-rate gains p, q, r (FCND kpPQR)', ge=0.0)
    max_tilt_rad: float = config_field(
        0.7, 'rad', 'largest tilt of the thrust axis from vertical (FCND)', gt=0.0,
        lt=math.pi / 2)
    max_ascent_mps: float = config_field(5.0, 'm/s', 'largest climb rate (FCND maxAscentRate)',
                                         ge=0.0)
    max_descent_mps: float = config_field(2.0, 'm/s', 'largest sink rate (FCND maxDescentRate)',
                                          ge=0.0)
    max_speed_xy_mps: float = config_field(5.0, 'm/s', 'largest horizontal speed (FCND '
                                           'maxSpeedXY)', ge=0.0)
    max_accel_xy_mps2: float = config_field(
        12.0, 'm/s^2', 'largest horizontal acceleration (FCND maxHorizAccel)', ge=0.0)
    integral_limit_mps2: float = config_field(
        15.0, 'm/s^2', 'largest vertical acceleration the altitude integrals may add, each and '
        'together (a vehicle 2.2 times as heavy as modelled needs 1.2 g)', ge=0.0)
    max_collective_shift_n: float = config_field(
        1.0, 'N per rotor', 'how far the mixer may raise the mean rotor thrust above the asked '
        'collective to keep the attitude torques when the rotors saturate (quad_control.mixer)',
        ge=0.0)
    integrate_within_m: float = config_field(
        0.5, 'm', 'the height-error integral runs only this close to the commanded height, or '
        'while the gap is not closing: it corrects a steady offset, not the transient of a '
        'climb', ge=0.0)
    position_brake_ratio: float = config_field(
        0.6, '1', 'share of the horizontal acceleration the tilt limit allows (g tan '
        'max_tilt_rad) that the position loop plans to stop with', ge=0.0, le=1.0)
    tilt_brake_ratio: float = config_field(
        0.35, '1', "share of the rotors' remaining torque the tilt loop plans to stop a rotation "
        'with', ge=0.0, le=1.0)
    accel_filter_s: float = config_field(
        0.01, 's', 'time constant of the low-pass filter on the horizontal acceleration command',
        ge=0.0)
    motor_lag_target_s: float = config_field(
        0.005, 's', 'settling time constant the rotor commands are led to (0: no lead)', ge=0.0)
    gyro_lag_s: float = config_field(
        0.004, 's', "how far the measured body rates lag (FCND's 250 Hz gyro filter)", ge=0.0)
    ground_contact_speed_mps: float = config_field(
        0.2, 'm/s', 'with the collective asked for at its minimum and the vertical speed below '
        "this the vehicle is held up by the ground (PX4's land detector calls it ground "
        'contact): the horizontal force is dropped and the thrust axis held up, since a position '
        'correction on the ground only tips the vehicle over (0: off)', ge=0.0)

    def __post_init__(self) -> None:
        validate(self)
        for pos, vel in (('kp_pos_xy', 'kp_vel_xy'), ('kp_pos_z', 'kp_vel_z')):
            require(self, vel, not getattr(self, pos) > 0 or getattr(self, vel) > 0,
                    f'> 0 when {pos} is (the position loop commands a velocity) [1/s]')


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


Vector = tuple[float, float, float]
Rows = tuple[Vector, Vector, Vector]
"""A rotation matrix's rows (``quad_common.rotations.rotation_rows``)."""


class Cascade:
    """See the module docstring. ``update`` returns the four rotor thrust commands [N].
    ``vehicle`` and ``config`` are read once, when the cascade is made (their constants are
    precomputed)."""

    def __init__(self, vehicle: VehicleParams, config: CascadeConfig | None = None) -> None:
        self.vehicle = vehicle
        self.config = c = config or CascadeConfig()
        # the altitude loop's integrals (FCND's KiPosZ; PX4's velocity integral) [m/s^2]
        self.altitude_integral = Pid(PidConfig(ki=c.ki_pos_z,
                                               integral_limit=c.integral_limit_mps2))
        self.velocity_integral = Pid(PidConfig(ki=c.ki_vel_z,
                                               integral_limit=c.integral_limit_mps2))
        self.inertia = np.array(vehicle.inertia_kgm2, dtype=float)
        self.collective_saturated = False
        """The mixer could not give last period's collective (it gave way to attitude)."""
        self._mixer = Mixer(vehicle)
        self._constants(vehicle, c)
        self._rotors: Thrusts | None = None  # the rotor model [N]
        self._accel_xy: tuple[float, float] | None = None  # the filtered command [m/s^2; map]
        self._ground_s = 0.0  # how long the ground-contact condition has held [s]

    def _constants(self, v: VehicleParams, c: CascadeConfig) -> None:
        """The loops' constants as floats."""
        self._inertia: Vector = tuple(self.inertia.tolist())  # [kg m^2; FLU]
        # torque about x, y, z (FLU) per newton of each rotor [N m / N]
        self._torque_per_thrust = tuple(tuple(row) for row in mixer_matrix(v)[1:].tolist())
        # the body-rate loop's gains, I kp_pqr [N m per rad/s]
        self._rate_gains = tuple((self.inertia * np.array(c.kp_pqr, dtype=float)).tolist())
        self._gain_xy = _ratio(c.kp_pos_xy, c.kp_vel_xy)  # velocity per position error [1/s]
        self._gain_z = _ratio(c.kp_pos_z, c.kp_vel_z)
        # the deceleration the position loop plans to stop with [m/s^2]
        self._brake_xy = c.position_brake_ratio * v.gravity_mps2 * math.tan(c.max_tilt_rad)
        self._cos_max_tilt = math.cos(c.max_tilt_rad)
        self._sin_max_tilt = math.sin(c.max_tilt_rad)
        self._collective_range = 4 * v.thrust_min_n, 4 * v.thrust_max_n  # [N]
        target = c.motor_lag_target_s  # the rotor lead's gains, rising and falling [1]
        self._lead = None if not target > 0 else (max(v.motor_tau_up_s / target - 1.0, 0.0),
                                                  max(v.motor_tau_down_s / target - 1.0, 0.0))

    def reset(self) -> None:
        """Forget the integrators, filters and the rotor model (e.g. when landed)."""
        self.altitude_integral.reset()
        self.velocity_integral.reset()
        self.collective_saturated = False
        self._rotors = None
        self._accel_xy = None
        self._ground_s = 0.0

    @property
    def rotor_thrusts_n(self) -> np.ndarray | None:
        """The modelled thrust of each rotor now [N] (None before the first command)."""
        return None if self._rotors is None else np.array(self._rotors)

    @rotor_thrusts_n.setter
    def rotor_thrusts_n(self, thrusts_n: np.ndarray | None) -> None:
        self._rotors = (None if thrusts_n is None else
                        tuple(np.asarray(thrusts_n, dtype=float).reshape(4).tolist()))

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
        ValueError for NaN or infinite inputs, a vector that is not three numbers or a period
        that is not > 0, before any state changes: the caller holds its last command."""
        sp_p, sp_v, sp_a = _vector(setpoint.p_W), _vector(setpoint.v_W), _vector(setpoint.a_W)
        p, v, omega = _vector(p_W), _vector(v_W), _vector(omega_B)
        q = np.asarray(q_WB, dtype=float).reshape(-1).tolist()
        if not _finite([*sp_p, *sp_v, *sp_a, *p, *v, *q, *omega, setpoint.yaw_rad]):
            raise ValueError('cascade: a setpoint or state value is not finite')
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f'cascade: dt_s must be finite and > 0, got {dt_s}')
        R = rotation_rows(q)  # normalizes; ValueError for no rotation

        specific_z = self.vehicle.gravity_mps2 + self._vertical_accel(
            dt_s, sp_p[2], sp_v[2], sp_a[2], p[2], v[2])
        accel_x, accel_y = self._horizontal_accel(dt_s, sp_p, sp_v, sp_a, p, v)
        # the force asked for, scaled by the thrust the vehicle turned out to need; tilt
        # compensation only up to the tilt limit: a vehicle knocked further over needs its
        # rotors for the torque that rights it, not for height
        scale = self.vehicle.mass_kg * self.thrust_scale
        force = scale * accel_x, scale * accel_y, scale * specific_z
        lo, hi = self._collective_range
        wanted = force[2] / max(R[2][2], self._cos_max_tilt)
        collective = min(max(wanted, lo), hi)
        if self._on_ground(dt_s, wanted <= lo, v[2]):
            # held up by the ground: no horizontal force, which only tips a vehicle on its
            # legs over
            force = 0.0, 0.0, force[2]
        axis_W = self._thrust_axis(force)

        rate_p, rate_q = self._tilt_rates(R, axis_W, collective)
        rate_r = self._yaw_rate(R, setpoint.yaw_rad, omega[2])
        now_p, now_q, now_r = self._predicted_rates(omega)
        gain_p, gain_q, gain_r = self._rate_gains
        torques = gain_p * (rate_p - now_p), gain_q * (rate_q - now_q), gain_r * (rate_r - now_r)
        # the module's allocate (not self._mixer's): what the cascade asks of it is observable
        thrusts = tuple(allocate(self.vehicle, collective, torques,
                                 self.config.max_collective_shift_n, math.inf).tolist())
        self.collective_saturated = wanted != collective or \
            abs(sum(thrusts) - collective) > COLLECTIVE_TOLERANCE_N
        return np.array(self._lead_rotors(dt_s, thrusts))

    def _on_ground(self, dt_s: float, lowest: bool, vz: float) -> bool:
        """Ground contact (PX4's land detector): the collective asked for at its minimum and
        the vertical speed below ``ground_contact_speed_mps`` for ``GROUND_CONTACT_S``; in the
        air a vehicle at its lowest thrust is falling faster than that well before."""
        if lowest and abs(vz) < self.config.ground_contact_speed_mps:
            self._ground_s += dt_s
        else:
            self._ground_s = 0.0
        return self._ground_s >= GROUND_CONTACT_S - 1e-9

    # -- the loops ------------------------------------------------------------------------
    def _vertical_accel(self, dt_s: float, sp_z: float, sp_vz: float, sp_az: float, z: float,
                        vz: float) -> float:
        """The vertical acceleration asked for [m/s^2] for the setpoint's height, climb rate
        and acceleration and the vehicle's height and climb rate (the integrals enter as the
        thrust scale); updates the integrals."""
        c = self.config
        error_z = sp_z - z
        wanted = self._gain_z * error_z + sp_vz
        vz_cmd = min(max(wanted, -c.max_descent_mps), c.max_ascent_mps)
        # the integrals hold while the rotors could not give the collective asked for last
        # period and while the climb or sink rate is limited (no wind-up: the velocity error
        # of a rate-limited leg is the leg's own transient); the height-error integral also
        # during a climb towards the height; it runs near the height, or when the vehicle is
        # not closing the gap (a heavier vehicle than modelled sinks: that is what it is for)
        free = vz_cmd == wanted and not self.collective_saturated
        closing = error_z * (vz - sp_vz) > 0
        near = (abs(error_z) <= c.integrate_within_m or not closing) and free
        self.altitude_integral.update(sp_z, z, dt_s, integrate=near)
        self.velocity_integral.update(vz_cmd, vz, dt_s, integrate=free and c.kp_vel_z > 0)
        return c.kp_vel_z * (vz_cmd - vz) + sp_az

    def _horizontal_accel(self, dt_s: float, sp_p: Sequence[float], sp_v: Sequence[float],
                          sp_a: Sequence[float], p: Sequence[float],
                          v: Sequence[float]) -> tuple[float, float]:
        """The horizontal acceleration asked for [m/s^2; map], filtered, for the setpoint's
        and the vehicle's position and velocity [map]; updates the filter."""
        c = self.config
        error_x, error_y = sp_p[0] - p[0], sp_p[1] - p[1]
        distance = math.hypot(error_x, error_y)
        speed = sqrt_rate(distance, self._gain_xy, self._brake_xy)
        along = speed / distance if distance > 0 else 0.0
        vx_cmd, vy_cmd = error_x * along + sp_v[0], error_y * along + sp_v[1]
        limit = min(1.0, c.max_speed_xy_mps / max(math.hypot(vx_cmd, vy_cmd), 1e-9))
        vx_cmd, vy_cmd = vx_cmd * limit, vy_cmd * limit
        ax_cmd = c.kp_vel_xy * (vx_cmd - v[0]) + sp_a[0]
        ay_cmd = c.kp_vel_xy * (vy_cmd - v[1]) + sp_a[1]
        limit = min(1.0, c.max_accel_xy_mps2 / max(math.hypot(ax_cmd, ay_cmd), 1e-9))
        ax_cmd, ay_cmd = ax_cmd * limit, ay_cmd * limit
        if self._accel_xy is None or c.accel_filter_s <= 0:
            self._accel_xy = ax_cmd, ay_cmd
        else:
            ax, ay = self._accel_xy
            gain = 1.0 - math.exp(-dt_s / c.accel_filter_s)
            self._accel_xy = ax + gain * (ax_cmd - ax), ay + gain * (ay_cmd - ay)
        return self._accel_xy

    def _thrust_axis(self, force: Vector) -> Vector:
        """The unit thrust direction [map] for a force [N; map], within the tilt limit of up.
        ValueError for a zero force on rotors that can stop (``thrust_min_n`` 0)."""
        up = max(force[2], self._collective_range[0])  # never down or sideways
        norm = math.hypot(force[0], force[1], up)
        if not norm > 0:
            raise ValueError('cascade: no thrust direction for a zero force')
        x, y = force[0] / norm, force[1] / norm
        limit = min(1.0, self._sin_max_tilt / max(math.hypot(x, y), 1e-12))
        x, y = x * limit, y * limit
        return x, y, math.sqrt(max(0.0, 1.0 - (x * x + y * y)))

    def _tilt_rates(self, R: Rows, axis_W: Vector, collective: float) -> tuple[float, float]:
        """Body rates p, q [rad/s] that turn the body z axis towards ``axis_W``."""
        c = self.config
        (a, b, cc), (d, e, f), (g, h, i) = R
        x, y, z = axis_W
        goal_x, goal_y, goal_z = a * x + d * y + g * z, b * x + e * y + h * z, \
            cc * x + f * y + i * z  # R^T axis_W: the goal in base_link
        turn_x, turn_y = -goal_y, goal_x  # e_z x goal: the shortest rotation's axis
        sine = math.hypot(turn_x, turn_y)
        angle = math.atan2(sine, goal_z)
        if sine < 1e-9:
            if angle < 1.0:
                return 0.0, 0.0  # there already
            turn_x, turn_y, sine = 1.0, 0.0, 1.0  # upside down: any axis will do
        unit_x, unit_y = turn_x / sine, turn_y / sine
        inertia = unit_x * (self._inertia[0] * unit_x) + unit_y * (self._inertia[1] * unit_y)
        authority = self._mixer.largest_torque(collective, unit_x, unit_y, 0.0,
                                               c.max_collective_shift_n, math.inf) / inertia
        rate = sqrt_rate(angle, c.kp_bank, c.tilt_brake_ratio * authority)
        return unit_x * rate, unit_y * rate

    def _yaw_rate(self, R: Rows, yaw_rad: float, turning_radps: float) -> float:
        """Body rate r [rad/s] that turns the heading to ``yaw_rad`` the short way (near a
        half turn: the way it already turns)."""
        error = _wrapped(yaw_rad - math.atan2(R[1][0], R[0][0]))
        if abs(error) > math.pi - YAW_HYSTERESIS_RAD and abs(turning_radps) > \
                YAW_TURNING_RADPS and error * turning_radps < 0:
            error -= math.copysign(2.0 * math.pi, error)
        return self.config.kp_yaw * error

    def _predicted_rates(self, omega_B: Sequence[float]) -> Sequence[float]:
        """The body rates now [rad/s]: the measured ones moved ``gyro_lag_s`` ahead with the
        angular acceleration of the modelled rotor thrusts."""
        lag = self.config.gyro_lag_s
        if self._rotors is None or lag <= 0:
            return omega_B
        t0, t1, t2, t3 = self._rotors
        tx, ty, tz = [m0 * t0 + m1 * t1 + m2 * t2 + m3 * t3
                      for m0, m1, m2, m3 in self._torque_per_thrust]
        ix, iy, iz = self._inertia
        return (omega_B[0] + lag * tx / ix, omega_B[1] + lag * ty / iy,
                omega_B[2] + lag * tz / iz)

    def _lead_rotors(self, dt_s: float, thrusts: Thrusts) -> Thrusts:
        """The rotor commands that bring the modelled thrusts to ``thrusts`` within about
        ``motor_lag_target_s``; advances the rotor model by one period."""
        v, modelled = self.vehicle, self._rotors
        if modelled is None:
            self._rotors = thrusts  # the rotors start at the first command
            return thrusts
        command = thrusts
        if self._lead is not None:
            up, down = self._lead
            lo, hi = v.thrust_min_n, v.thrust_max_n
            led = [t + (up if t > m else down) * (t - m)
                   for t, m in zip(thrusts, modelled, strict=True)]
            command = tuple([lo if t < lo else hi if t > hi else t for t in led])  # clipped
        up, down = math.exp(-dt_s / v.motor_tau_up_s), math.exp(-dt_s / v.motor_tau_down_s)
        self._rotors = tuple([t + (m - t) * (up if t > m else down)
                              for t, m in zip(command, modelled, strict=True)])
        return command


def _ratio(kp_pos: float, kp_vel: float) -> float:
    """The parallel form's position gain as a velocity command's gain (0 when the loop is off)."""
    return kp_pos / kp_vel if kp_vel > 0 else 0.0


_FLOAT64 = np.dtype(np.float64)


def _vector(values: np.ndarray) -> list[float]:
    """Three floats (ValueError if ``values`` is not three numbers)."""
    if type(values) is np.ndarray and values.dtype is _FLOAT64 and values.shape == (3,):
        return values.tolist()
    return np.asarray(values, dtype=float).reshape(3).tolist()


def _wrapped(angle_rad: float) -> float:
    """``quad_common.rotations.wrap_angle`` of one float (without its test for an array)."""
    wrapped = math.remainder(angle_rad, TWO_PI)
    return math.pi if wrapped <= -math.pi else wrapped


def _finite(values: list[float]) -> bool:
    """Whether every value is finite (a finite sum says so at once; a sum that is not may be
    an overflow of finite values)."""
    return math.isfinite(sum(values)) or all(math.isfinite(value) for value in values)

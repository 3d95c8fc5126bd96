"""Rigid-body dynamics of one quadcopter with four lagged rotors, drag and ground (ROS-free).

Frames and units: world ``map`` ENU with gravity ``-g`` along z; body ``base_link`` FLU; SI.
State: position ``p_W`` [m], attitude ``q_WB`` (x, y, z, w; body to world, renormalized after
every step), velocity ``v_W`` [m/s], body rates ``omega_B`` [rad/s], and the actual thrust of
each rotor [N] (rotor order of ``quad_common.vehicle``).

Equations (about the centre of mass ``c``, which lies ``com_offset_m`` from the geometric
centre the rotors are placed about; inertia diagonal about ``c``):

- ``m dv_W/dt = R_WB (0, 0, sum T) - D (v_W - wind_W) + m (0, 0, -g)``, with D the diagonal
  linear drag in world axes (drag and gravity act at the centre of mass: no moment);
- ``I domega_B/dt = tau_B - omega_B x (I omega_B)``, with ``tau_B`` the mixer's torques about the
  geometric centre (``quad_common.vehicle.mixer_matrix``) minus ``c x (0, 0, sum T)``;
- ``dq_WB/dt = q_WB * (omega_B, 0) / 2``.

Rotors: each thrust follows its command with a first-order lag, time constant
``motor_tau_up_s`` while rising and ``motor_tau_down_s`` while falling. Within a step the
command is held, so the thrust moves monotonically toward it and the lag is solved exactly,
``T(t) = T_cmd + (T0 - T_cmd) exp(-t/tau)``; the RK4 stages use that exact thrust at their
times (start, middle, end). Armed, commands are clipped to ``[thrust_min_n, thrust_max_n]``;
disarmed, every rotor is commanded 0 N (the idle thrust does not apply) and spins down with
``motor_tau_down_s``. Rotor gyroscopic and rotor-drag effects are not modelled. Motor noise
(``QuadrotorConfig.motor_noise_n``, FCND's ``randomMotorForceMag``): while armed, each substep
adds to each rotor's command an independent uniform draw from ``[-n, n]`` newtons (clipped to
the rotor's range), seeded by the constructor's ``seed``, so a run is still reproducible.
Through the asymmetric lag (faster up than down) zero-mean noise raises the mean thrust a
little (0.04 N per rotor at FCND's values), as it does in FCND.

Integration: classical RK4 at ``physics_rate_hz``; ``step`` splits its interval into equal
substeps no longer than ``1 / physics_rate_hz``, holding the thrust command and the wind.
The hot loop is written on Python floats: on 3- and 4-vectors that is several times faster than
numpy calls, and it keeps one vehicle well above 50x real time at 1 kHz.

Ground: the plane z = 0. When a substep ends on or below it and the net vertical force on a
vehicle resting there (thrust along world z, drag at zero vertical speed, weight) points down or
is zero, the vehicle is ``landed``: z is 0 exactly, the vertical velocity 0, and the horizontal
velocity and body rates decay from their values at the start of the substep with
``ground_damping_tau_s`` (0: they stop at once), the ground taking up the horizontal forces and
the torques. Its legs (``gear_tip_angle_rad``) hold a vehicle resting tilted by less than the
tip-over angle: its roll and pitch rates are zero and its tilt decays to level with the same
time constant, whatever the rotors' torques (a tip-over by the rotors is not modelled); one
resting tilted further lies as it fell, turning with the decaying rates only, as does every
vehicle with ``gear_tip_angle_rad`` 0 (no legs).
The vehicle takes off in the first substep whose vertical thrust exceeds the weight; one that
reaches the ground with the thrust above the weight is stopped at z = 0 (no sinking, vertical
velocity clipped to >= 0) but not landed.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from quad_common.config_field import config_field, validate
from quad_common.rotations import (
    euler_zyx_from_quat_scalars,
    quat_from_euler_zyx,
    rotation_matrix,
)
from quad_common.vehicle import VehicleParams, mixer_matrix

#: Substeps of motor noise drawn per numpy call.
NOISE_BLOCK = 1000


@dataclass(frozen=True)
class QuadrotorConfig:
    """Integration and contact settings of the dynamics."""

    physics_rate_hz: float = config_field(
        1000.0, 'Hz', 'RK4 substep rate (FCND: 1 kHz); a step is split into substeps of at most '
        '1/rate', gt=0.0)
    ground_damping_tau_s: float = config_field(
        0.05, 's', 'decay time of horizontal velocity and body rates while landed; 0 stops them '
        'at once', ge=0.0)
    motor_noise_n: float = config_field(
        0.0, 'N', "half-width of the uniform noise added to every rotor command each substep "
        "(FCND's scenarios: 0.25); 0 turns it off", ge=0.0)
    gear_tip_angle_rad: float = config_field(
        1.0, 'rad', 'tilt below which the legs hold a vehicle on the ground and level it (a leg '
        'span of twice the height of the centre of mass tips over at 1.1 rad); 0: no legs',
        ge=0.0, le=math.pi)

    def __post_init__(self) -> None:
        validate(self)


def _floats(name: str, value: object, size: int) -> list[float]:
    """``value`` as a list of ``size`` finite floats, or ValueError naming ``name``."""
    items = value.tolist() if isinstance(value, np.ndarray) else value
    try:
        out = list(map(float, items))  # type: ignore[call-overload]
    except (TypeError, ValueError):
        raise ValueError(f'{name}: expected {size} numbers, got {value!r}') from None
    if len(out) != size:
        raise ValueError(f'{name}: expected {size} numbers, got {len(out)}')
    if not all(map(math.isfinite, out)):
        raise ValueError(f'{name}: values must be finite, got {out}')
    return out


#: Rates of (q_WB, v_W, omega_B) given the attitude/velocity/rate components, the wrench about
#: the centre of mass (a 4-tuple: collective [N], torques [N m; FLU]) and the wind (a 3-tuple
#: [m/s; map]).
RatesFn = Callable[..., tuple[float, ...]]
#: The wrench of four rotor thrusts [N]: (collective [N], torques [N m; FLU]).
WrenchFn = Callable[[Sequence[float]], tuple[float, float, float, float]]
#: One RK4 step: (state, wrench at the start, middle and end, wind, h [s]) -> the new state.
Rk4Fn = Callable[[list[float], tuple[float, ...], tuple[float, ...], tuple[float, ...],
                  tuple[float, float, float], float], list[float]]


def _constants(params: VehicleParams) -> tuple[float, ...]:
    """1/m, g, the drag coefficients, 1/I and the gyroscopic factors of the equations."""
    ixx, iyy, izz = params.inertia_kgm2
    # omega x (I omega) = (gx q r, gy r p, gz p q)
    return (1.0 / params.mass_kg, params.gravity_mps2, *params.drag_linear_ns_per_m,
            1.0 / ixx, 1.0 / iyy, 1.0 / izz, izz - iyy, ixx - izz, iyy - ixx)


def _make_rates(params: VehicleParams) -> RatesFn:
    """The equations of motion as a closure over the vehicle's constants (fast local lookups).

    Position is left out: its rate is the velocity, and nothing depends on it.
    """
    m_inv, g, dx, dy, dz, ix, iy, iz, gx, gy, gz = _constants(params)

    def rates(qx: float, qy: float, qz: float, qw: float, vx: float, vy: float, vz: float,
              wx: float, wy: float, wz: float, wrench: tuple[float, ...],
              wind: tuple[float, float, float]) -> tuple[float, ...]:
        force, tx, ty, tz = wrench
        ux, uy, uz = wind
        return (0.5 * (qw * wx + qy * wz - qz * wy),      # dq/dt = q * (omega, 0) / 2
                0.5 * (qw * wy - qx * wz + qz * wx),
                0.5 * (qw * wz + qx * wy - qy * wx),
                -0.5 * (qx * wx + qy * wy + qz * wz),
                # m dv/dt = R_WB (0, 0, F) - D (v - wind) - m g z_W; R_WB's third column
                (force * 2.0 * (qx * qz + qw * qy) - dx * (vx - ux)) * m_inv,
                (force * 2.0 * (qy * qz - qw * qx) - dy * (vy - uy)) * m_inv,
                (force * (1.0 - 2.0 * (qx * qx + qy * qy)) - dz * (vz - uz)) * m_inv - g,
                # I domega/dt = tau - omega x (I omega)
                (tx - gx * wy * wz) * ix,
                (ty - gy * wz * wx) * iy,
                (tz - gz * wx * wy) * iz)

    return rates


def _make_wrench(params: VehicleParams) -> WrenchFn:
    """(collective [N], torques [N m; FLU]) about the centre of mass of the four rotor thrusts
    [N], as a closure over the wrench per newton of each rotor: the mixer (about the geometric
    centre) minus the moment arm of the collective thrust, c x (0, 0, 1) = (c_y, -c_x, 0)."""
    per_n = mixer_matrix(params)
    cx, cy, _ = params.com_offset_m
    per_n[1] -= cy * per_n[0]
    per_n[2] += cx * per_n[0]
    (w00, w01, w02, w03), (w10, w11, w12, w13), (w20, w21, w22, w23), (w30, w31, w32, w33) = (
        [float(v) for v in row] for row in per_n)

    def wrench(thrust: Sequence[float]) -> tuple[float, float, float, float]:
        a, b, c, d = thrust
        return (w00 * a + w01 * b + w02 * c + w03 * d,
                w10 * a + w11 * b + w12 * c + w13 * d,
                w20 * a + w21 * b + w22 * c + w23 * d,
                w30 * a + w31 * b + w32 * c + w33 * d)

    return wrench


def _make_rk4(params: VehicleParams) -> Rk4Fn:
    """One classical RK4 step as a closure over the vehicle's constants (see ``rk4``)."""
    m_inv, g, dx, dy, dz, ix, iy, iz, gx, gy, gz = _constants(params)

    def rk4(s: list[float], wrench0: tuple[float, ...], wrench_mid: tuple[float, ...],
            wrench_end: tuple[float, ...], wind: tuple[float, float, float],
            h: float) -> list[float]:
        """One RK4 step of length h [s] of the 13-state s = (p_W, q_WB, v_W, omega_B): the
        wrench at the step's start, middle and end (the exact rotor lag), the wind held.

        The simulator's hot loop: ``rates`` written out at each stage (a, b, c, d) and the
        stage states (x: q_WB, v: v_W, y: omega_B) on local floats, with no calls. Bit for bit
        the same arithmetic, but for the quaternion's rates carried doubled (``2 dq/dt``) with
        the 1/2 moved into their step sizes, and 2 F computed once per wrench: scalings by
        powers of two, exact in floating point."""
        px, py, pz, qx, qy, qz, qw, vx, vy, vz, wx, wy, wz = s
        ux, uy, uz = wind
        hh, hq = 0.5 * h, 0.25 * h
        f, tx, ty, tz = wrench0
        f2 = f * 2.0
        a0, a1 = qw * wx + qy * wz - qz * wy, qw * wy - qx * wz + qz * wx
        a2, a3 = qw * wz + qx * wy - qy * wx, -(qx * wx + qy * wy + qz * wz)
        a4 = (f2 * (qx * qz + qw * qy) - dx * (vx - ux)) * m_inv
        a5 = (f2 * (qy * qz - qw * qx) - dy * (vy - uy)) * m_inv
        a6 = (f * (1.0 - 2.0 * (qx * qx + qy * qy)) - dz * (vz - uz)) * m_inv - g
        a7, a8, a9 = (tx - gx * wy * wz) * ix, (ty - gy * wz * wx) * iy, (tz - gz * wx * wy) * iz
        x0, x1, x2, x3 = qx + hq * a0, qy + hq * a1, qz + hq * a2, qw + hq * a3
        v2x, v2y, v2z = vx + hh * a4, vy + hh * a5, vz + hh * a6
        y0, y1, y2 = wx + hh * a7, wy + hh * a8, wz + hh * a9
        f, tx, ty, tz = wrench_mid
        f2 = f * 2.0
        b0, b1 = x3 * y0 + x1 * y2 - x2 * y1, x3 * y1 - x0 * y2 + x2 * y0
        b2, b3 = x3 * y2 + x0 * y1 - x1 * y0, -(x0 * y0 + x1 * y1 + x2 * y2)
        b4 = (f2 * (x0 * x2 + x3 * x1) - dx * (v2x - ux)) * m_inv
        b5 = (f2 * (x1 * x2 - x3 * x0) - dy * (v2y - uy)) * m_inv
        b6 = (f * (1.0 - 2.0 * (x0 * x0 + x1 * x1)) - dz * (v2z - uz)) * m_inv - g
        b7, b8, b9 = (tx - gx * y1 * y2) * ix, (ty - gy * y2 * y0) * iy, (tz - gz * y0 * y1) * iz
        x0, x1, x2, x3 = qx + hq * b0, qy + hq * b1, qz + hq * b2, qw + hq * b3
        v3x, v3y, v3z = vx + hh * b4, vy + hh * b5, vz + hh * b6
        y0, y1, y2 = wx + hh * b7, wy + hh * b8, wz + hh * b9
        c0, c1 = x3 * y0 + x1 * y2 - x2 * y1, x3 * y1 - x0 * y2 + x2 * y0
        c2, c3 = x3 * y2 + x0 * y1 - x1 * y0, -(x0 * y0 + x1 * y1 + x2 * y2)
        c4 = (f2 * (x0 * x2 + x3 * x1) - dx * (v3x - ux)) * m_inv
        c5 = (f2 * (x1 * x2 - x3 * x0) - dy * (v3y - uy)) * m_inv
        c6 = (f * (1.0 - 2.0 * (x0 * x0 + x1 * x1)) - dz * (v3z - uz)) * m_inv - g
        c7, c8, c9 = (tx - gx * y1 * y2) * ix, (ty - gy * y2 * y0) * iy, (tz - gz * y0 * y1) * iz
        x0, x1, x2, x3 = qx + hh * c0, qy + hh * c1, qz + hh * c2, qw + hh * c3
        v4x, v4y, v4z = vx + h * c4, vy + h * c5, vz + h * c6
        y0, y1, y2 = wx + h * c7, wy + h * c8, wz + h * c9
        f, tx, ty, tz = wrench_end
        f2 = f * 2.0
        d0, d1 = x3 * y0 + x1 * y2 - x2 * y1, x3 * y1 - x0 * y2 + x2 * y0
        d2, d3 = x3 * y2 + x0 * y1 - x1 * y0, -(x0 * y0 + x1 * y1 + x2 * y2)
        d4 = (f2 * (x0 * x2 + x3 * x1) - dx * (v4x - ux)) * m_inv
        d5 = (f2 * (x1 * x2 - x3 * x0) - dy * (v4y - uy)) * m_inv
        d6 = (f * (1.0 - 2.0 * (x0 * x0 + x1 * x1)) - dz * (v4z - uz)) * m_inv - g
        d7, d8, d9 = (tx - gx * y1 * y2) * ix, (ty - gy * y2 * y0) * iy, (tz - gz * y0 * y1) * iz
        h6 = h / 6.0
        h12 = 0.5 * h6
        return [px + h6 * (vx + 2.0 * (v2x + v3x) + v4x),
                py + h6 * (vy + 2.0 * (v2y + v3y) + v4y),
                pz + h6 * (vz + 2.0 * (v2z + v3z) + v4z),
                qx + h12 * (a0 + 2.0 * (b0 + c0) + d0), qy + h12 * (a1 + 2.0 * (b1 + c1) + d1),
                qz + h12 * (a2 + 2.0 * (b2 + c2) + d2), qw + h12 * (a3 + 2.0 * (b3 + c3) + d3),
                vx + h6 * (a4 + 2.0 * (b4 + c4) + d4), vy + h6 * (a5 + 2.0 * (b5 + c5) + d5),
                vz + h6 * (a6 + 2.0 * (b6 + c6) + d6), wx + h6 * (a7 + 2.0 * (b7 + c7) + d7),
                wy + h6 * (a8 + 2.0 * (b8 + c8) + d8), wz + h6 * (a9 + 2.0 * (b9 + c9) + d9)]

    return rk4


class Quadrotor:
    """One quadcopter: state, rotors, ``step`` in simulated time; see the module docstring."""

    def __init__(self, params: VehicleParams | None = None,
                 config: QuadrotorConfig | None = None, *,
                 p_W: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0),
                 yaw_rad: float = 0.0, seed: int = 0) -> None:
        """A level vehicle at rest at ``p_W`` [m; map ENU], heading ``yaw_rad`` [rad, ENU],
        disarmed with its rotors stopped; ``p_W[2]`` must be >= 0 (the ground is z = 0).
        ``seed``: of the motor noise (unused when it is off).
        """
        self.params = params if params is not None else VehicleParams()
        self.config = config if config is not None else QuadrotorConfig()
        prm = self.params
        self._rates = _make_rates(prm)
        self._rk4 = _make_rk4(prm)
        self._g = prm.gravity_mps2
        self._wrench = _make_wrench(prm)  # about the centre of mass, of rotor thrusts
        self._thrust_range = (prm.thrust_min_n, prm.thrust_max_n)
        self._rotor_max: tuple[float, ...] | None = None  # per rotor, when one is degraded
        self._dt_s, self._substeps = -1.0, 1  # the last step's length [s] and its substeps
        self._h = -1.0  # substep the cached decay factors belong to [s]
        self._decay = ((1.0, 1.0), (1.0, 1.0), 1.0)  # rising, falling (half, all), ground
        self._armed = False
        self._landed = False
        self._dv_v0: list[float] | None = None  # velocity at the last accelerometer reading
        self._dv_dt = 0.0  # time since it [s]
        self._t_s = 0.0
        self._wind = (0.0, 0.0, 0.0)
        self._cmd = [0.0, 0.0, 0.0, 0.0]
        self._s: list[float] = []
        self._thrust = [0.0, 0.0, 0.0, 0.0]
        self._wrench_now = (0.0, 0.0, 0.0, 0.0)  # of self._thrust (see _wrench)
        self._noise_rng = np.random.default_rng(seed)
        self._noise: list[list[float]] = []  # pre-drawn motor noise, one row per substep
        self.set_state(p_W=p_W, q_WB=quat_from_euler_zyx(0.0, 0.0, float(yaw_rad)),
                       v_W=(0.0, 0.0, 0.0), omega_B=(0.0, 0.0, 0.0),
                       thrusts_n=(0.0, 0.0, 0.0, 0.0))

    # -- state ----------------------------------------------------------------------------------
    def set_state(self, *, p_W: object = None, q_WB: object = None, v_W: object = None,
                  omega_B: object = None, thrusts_n: object = None) -> None:
        """Overwrite parts of the state (arrays as in the properties; others are kept).

        ``q_WB`` is normalized; the actual rotor thrusts [N] are set as given (they then follow
        the commands). ValueError for a position below the ground or non-finite values.
        """
        s = self._s or [0.0] * 13
        if p_W is not None:
            s[0:3] = _floats('p_W', p_W, 3)
        if q_WB is not None:
            q = _floats('q_WB', q_WB, 4)
            norm = math.sqrt(sum(v * v for v in q))
            if norm < 1e-12:
                raise ValueError(f'q_WB: {q} is not a rotation')
            s[3:7] = [v / norm for v in q]
        if v_W is not None:
            s[7:10] = _floats('v_W', v_W, 3)
        if omega_B is not None:
            s[10:13] = _floats('omega_B', omega_B, 3)
        if thrusts_n is not None:
            thrust = _floats('thrusts_n', thrusts_n, 4)
            if min(thrust) < 0.0:
                raise ValueError(f'thrusts_n: rotor thrusts must be >= 0, got {thrust}')
            self._thrust = thrust
            self._wrench_now = self._wrench(thrust)
        if s[2] < 0.0:
            raise ValueError(f'p_W: z = {s[2]!r} m is below the ground (z = 0)')
        self._s = s
        self._dv_v0 = None  # a new state: the next reading starts afresh
        self._landed = s[2] == 0.0 and s[9] <= 0.0 and self._rest_force_z(s) <= 0.0
        if self._landed:
            s[9] = 0.0

    @property
    def time_s(self) -> float:
        """Simulated time at the end of the last step [s] (0 before the first)."""
        return self._t_s

    @property
    def p_W(self) -> np.ndarray:
        """Position of the centre of mass [m; map ENU], shape (3,)."""
        return np.array(self._s[0:3])

    @property
    def q_WB(self) -> np.ndarray:
        """Attitude, body to world, unit quaternion (x, y, z, w), shape (4,)."""
        return np.array(self._s[3:7])

    @property
    def R_WB(self) -> np.ndarray:
        """Rotation matrix body (FLU) to world (ENU), shape (3, 3)."""
        return rotation_matrix(self.q_WB)

    @property
    def v_W(self) -> np.ndarray:
        """Velocity [m/s; map ENU], shape (3,)."""
        return np.array(self._s[7:10])

    @property
    def omega_B(self) -> np.ndarray:
        """Body rates p, q, r [rad/s; base_link FLU], shape (3,)."""
        return np.array(self._s[10:13])

    @property
    def omega_tuple_B(self) -> tuple[float, float, float]:
        """``omega_B`` as a tuple of floats (cheaper in a 1 kHz loop)."""
        s = self._s
        return s[10], s[11], s[12]

    def state_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(p_W, q_WB, v_W, omega_B, thrusts_n), the values of the properties, from one numpy
        call: views of one new array (cheaper in a 1 kHz loop)."""
        a = np.array(self._s + self._thrust)
        return a[0:3], a[3:7], a[7:10], a[10:13], a[13:17]

    @property
    def thrusts_n(self) -> np.ndarray:
        """Actual thrust of each rotor [N], rotor order, shape (4,)."""
        return np.array(self._thrust)

    @property
    def collective_thrust_n(self) -> float:
        """Sum of the four rotors' actual thrusts [N]."""
        return self._wrench_now[0]

    @property
    def thrust_cmd_n(self) -> np.ndarray:
        """Thrust command in effect (after clipping, or zeros when disarmed) [N], shape (4,)."""
        return np.array(self._cmd)

    @property
    def landed(self) -> bool:
        """True while the vehicle rests on the ground (see the module docstring)."""
        return self._landed

    @property
    def armed(self) -> bool:
        """True when the rotors follow the commands; False: they are commanded 0 N."""
        return self._armed

    def arm(self) -> None:
        """Let the rotors follow the (clipped) commands from the next step."""
        self._armed = True

    def set_rotor_max(self, fractions: Sequence[float] | None) -> None:
        """Limit each rotor to a fraction of ``thrust_max_n`` (a degraded motor; at least
        ``thrust_min_n``), or lift every limit with None."""
        if fractions is None:
            self._rotor_max = None
            return
        values = [float(f) for f in fractions]
        if len(values) != 4 or not all(0.0 < f <= 1.0 for f in values):
            raise ValueError(f'set_rotor_max: expected 4 fractions in (0, 1], got {fractions!r}')
        lo, hi = self._thrust_range
        self._rotor_max = tuple(max(lo, f * hi) for f in values)

    def disarm(self) -> None:
        """Command every rotor to 0 N from the next step (they spin down with tau_down)."""
        self._armed = False

    def twelve_state(self) -> np.ndarray:
        """(x, y, z, roll, pitch, yaw, vx, vy, vz, p, q, r), shape (12,).

        Position [m; map ENU], ZYX Euler angles of q_WB [rad] (yaw about z up, in (-pi, pi]),
        velocity [m/s; map ENU], body rates [rad/s; FLU]. Finite at any attitude (no division by
        cos(pitch): the attitude is a quaternion).
        """
        s = self._s
        roll, pitch, yaw = euler_zyx_from_quat_scalars(s[3], s[4], s[5], s[6])
        return np.array([s[0], s[1], s[2], roll, pitch, yaw, *s[7:13]])

    def acceleration_W(self) -> np.ndarray:
        """Acceleration of the centre of mass now [m/s^2; map ENU], shape (3,).

        In flight, from the current thrusts and the wind of the last step; landed, the ground's
        deceleration of the horizontal velocity and 0 vertically.
        """
        return np.array(self._acceleration_W())

    def _acceleration_W(self) -> tuple[float, float, float]:
        """``acceleration_W`` as a tuple of floats."""
        s = self._s
        if self._landed:
            tau = self.config.ground_damping_tau_s
            if tau == 0.0:
                return 0.0, 0.0, 0.0
            return -s[7] / tau, -s[8] / tau, 0.0
        rates = self._rates(*s[3:13], self._wrench_now, self._wind)
        return rates[4], rates[5], rates[6]

    def specific_force_B(self) -> np.ndarray:
        """What an ideal accelerometer at the centre of mass reads [m/s^2; base_link FLU].

        (Total non-gravitational force) / mass = R_WB^T (a_W - g_W): (0, 0, +g) when hovering
        level or resting level on the ground, zero in free fall.
        """
        ax, ay, az = self._acceleration_W()
        return np.array(self._to_body(ax, ay, az + self._g))

    def mean_specific_force_B(self) -> np.ndarray:
        """What an accelerometer that integrates between readings reads [m/s^2; base_link]:
        the mean specific force since the previous call, R_WB^T (delta v / delta t - g_W)
        (rotated with the attitude now). Unlike ``specific_force_B`` it sees impulses: a
        touchdown stopping the vehicle within one physics step shows as the spike a real
        IMU's delta-velocity records. The first call after construction or ``set_state``, or
        one with no time passed since the last: ``specific_force_B``."""
        return np.array(self.mean_specific_force_tuple_B())

    def mean_specific_force_tuple_B(self) -> tuple[float, float, float]:
        """``mean_specific_force_B`` as a tuple of floats (cheaper in a 1 kHz loop)."""
        v = self._s[7:10]
        v0, dt = self._dv_v0, self._dv_dt
        self._dv_v0, self._dv_dt = v, 0.0
        if v0 is None or dt <= 0.0:
            ax, ay, az = self._acceleration_W()
            return self._to_body(ax, ay, az + self._g)
        return self._to_body((v[0] - v0[0]) / dt, (v[1] - v0[1]) / dt,
                             (v[2] - v0[2]) / dt + self._g)

    def _to_body(self, x: float, y: float, z: float) -> tuple[float, float, float]:
        """R_WB^T (x, y, z) on floats: a vector in world axes in body axes (q_WB is a unit
        quaternion, renormalized after every step)."""
        qx, qy, qz, qw = self._s[3:7]
        return ((1.0 - 2.0 * (qy * qy + qz * qz)) * x + 2.0 * (qx * qy + qw * qz) * y
                + 2.0 * (qx * qz - qw * qy) * z,
                2.0 * (qx * qy - qw * qz) * x + (1.0 - 2.0 * (qx * qx + qz * qz)) * y
                + 2.0 * (qy * qz + qw * qx) * z,
                2.0 * (qx * qz + qw * qy) * x + 2.0 * (qy * qz - qw * qx) * y
                + (1.0 - 2.0 * (qx * qx + qy * qy)) * z)

    # -- dynamics -------------------------------------------------------------------------------
    def _rest_force_z(self, s: list[float]) -> float:
        """Net vertical force [N] on the vehicle at rest (v_z = 0) at state s, current thrusts."""
        force = self._wrench_now[0]
        qx, qy = s[3], s[4]
        return (force * (1.0 - 2.0 * (qx * qx + qy * qy))
                + self.params.drag_linear_ns_per_m[2] * self._wind[2] - self.params.weight_n)

    def _decay_factors(self, h: float
                       ) -> tuple[tuple[float, float], tuple[float, float], float]:
        """The rotor lag's decay over half and all of a substep of h [s], rising and falling,
        and the ground's decay over it."""
        if h != self._h:
            prm = self.params
            tau_g = self.config.ground_damping_tau_s
            self._h = h
            self._decay = ((math.exp(-0.5 * h / prm.motor_tau_up_s),
                            math.exp(-h / prm.motor_tau_up_s)),
                           (math.exp(-0.5 * h / prm.motor_tau_down_s),
                            math.exp(-h / prm.motor_tau_down_s)),
                           math.exp(-h / tau_g) if tau_g > 0.0 else 0.0)
        return self._decay

    def step(self, t_s: float, dt_s: float, thrust_cmd_n: object,
             wind_W: object = (0.0, 0.0, 0.0)) -> None:
        """Advance from time ``t_s`` [s] by ``dt_s`` [s] (substeps of at most 1/physics_rate_hz).

        ``thrust_cmd_n``: commanded thrust per rotor [N], rotor order, held over the step
        (clipped to the rotor limits when armed, ignored when disarmed); ``wind_W``: wind velocity
        [m/s; map ENU], held over the step. The dynamics are time-invariant: ``t_s`` is only
        recorded (``time_s`` becomes ``t_s + dt_s``). ValueError for non-finite or wrongly sized
        input or ``dt_s <= 0``; the state is then unchanged.
        """
        dt_s = float(dt_s)
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f'dt_s: must be a finite number > 0, got {dt_s!r}')
        t_s = float(t_s)
        if not math.isfinite(t_s):
            raise ValueError(f't_s: must be finite, got {t_s!r}')
        cmd = _floats('thrust_cmd_n', thrust_cmd_n, 4)
        wind = _floats('wind_W', wind_W, 3)
        self.step_unchecked(t_s, dt_s, cmd, (wind[0], wind[1], wind[2]))

    def step_unchecked(self, t_s: float, dt_s: float, thrust_cmd_n: list[float],
                       wind_W: tuple[float, float, float]) -> None:
        """``step`` without its checks, for a caller whose input is valid by construction (the
        simulator's 1 kHz loop): floats, finite, ``dt_s > 0``, a list of four thrusts [N] and
        the wind [m/s; map ENU] as a 3-tuple. Invalid input is not detected here."""
        if self._armed:
            lo, hi = self._thrust_range
            a, b, c, d = thrust_cmd_n
            cmd = [lo if a < lo else hi if a > hi else a, lo if b < lo else hi if b > hi else b,
                   lo if c < lo else hi if c > hi else c, lo if d < lo else hi if d > hi else d]
            if self._rotor_max is not None:
                cmd = [min(v, m) for v, m in zip(cmd, self._rotor_max, strict=True)]
        else:
            cmd = [0.0, 0.0, 0.0, 0.0]
        self._cmd = cmd
        self._wind = wind_W
        if dt_s != self._dt_s:
            self._dt_s = dt_s
            self._substeps = max(1, math.ceil(dt_s * self.config.physics_rate_hz - 1e-9))
        substeps = self._substeps
        h = dt_s / substeps
        noise = self.config.motor_noise_n if self._armed else 0.0
        for _ in range(substeps):
            self._substep(h, self._noisy(cmd) if noise else cmd, wind_W)
        self._t_s = t_s + dt_s
        self._dv_dt += dt_s

    def _noisy(self, cmd: list[float]) -> list[float]:
        """The clipped commands [N] plus the next substep's motor noise, clipped again."""
        lo, hi = self._thrust_range
        row = self._next_noise()
        noisy = [min(max(c + n, lo), hi) for c, n in zip(cmd, row, strict=True)]
        if self._rotor_max is not None:
            noisy = [min(v, m) for v, m in zip(noisy, self._rotor_max, strict=True)]
        return noisy

    def _next_noise(self) -> list[float]:
        if not self._noise:  # draw in blocks: one numpy call per 1,000 substeps
            n = self.config.motor_noise_n
            self._noise = self._noise_rng.uniform(-n, n, (NOISE_BLOCK, 4)).tolist()[::-1]
        return self._noise.pop()

    def _substep(self, h: float, cmd: list[float], wind: tuple[float, float, float]) -> None:
        up, down, ground = self._decay_factors(h)
        # the exact lag of each rotor toward its command, at the middle and the end
        a0, b0, c0, d0 = self._thrust
        a, b, c, d = cmd
        half_a, full_a = up if a > a0 else down
        half_b, full_b = up if b > b0 else down
        half_c, full_c = up if c > c0 else down
        half_d, full_d = up if d > d0 else down
        thrust_end = [a + (a0 - a) * full_a, b + (b0 - b) * full_b, c + (c0 - c) * full_c,
                      d + (d0 - d) * full_d]
        wrench_mid = self._wrench((a + (a0 - a) * half_a, b + (b0 - b) * half_b,
                                   c + (c0 - c) * half_c, d + (d0 - d) * half_d))
        wrench_end = self._wrench(thrust_end)
        s0 = self._s
        s = self._rk4(s0, self._wrench_now, wrench_mid, wrench_end, wind, h)
        qx, qy, qz, qw = s[3], s[4], s[5], s[6]
        norm_inv = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        s[3], s[4], s[5], s[6] = qx * norm_inv, qy * norm_inv, qz * norm_inv, qw * norm_inv
        self._thrust, self._wrench_now = thrust_end, wrench_end

        if s[2] > 0.0:
            self._landed = False
        elif self._rest_force_z(s) > 0.0:
            # Reached the ground with the thrust above the weight: no sinking, free to climb.
            self._landed = False
            s[2] = 0.0
            if s[9] < 0.0:
                s[9] = 0.0
        else:
            self._landed = True
            self._rest_on_ground(s0, s, h, ground, self.config.gear_tip_angle_rad)
        self._s = s

    @staticmethod
    def _rest_on_ground(s0: list[float], s: list[float], h: float, decay: float,
                        tip_angle_rad: float) -> None:
        """Overwrite the end state s of a substep from s0 with the ground (and below
        ``tip_angle_rad`` the legs) holding the vehicle."""
        for i in (7, 8, 10, 11, 12):
            s[i] = s0[i] * decay
        if tip_angle_rad > 0.0:
            _levelling_rates(s0, s, h, decay, tip_angle_rad)
        s[0] = s0[0] + 0.5 * h * (s0[7] + s[7])
        s[1] = s0[1] + 0.5 * h * (s0[8] + s[8])
        s[2] = 0.0
        s[9] = 0.0
        # Attitude: rotate by the mean body rate over the substep (exact for a constant rate).
        rx, ry, rz = (0.5 * h * (s0[i] + s[i]) for i in (10, 11, 12))
        angle = math.sqrt(rx * rx + ry * ry + rz * rz)
        if angle > 0.0:
            scale = math.sin(0.5 * angle) / angle
            bx, by, bz, bw = scale * rx, scale * ry, scale * rz, math.cos(0.5 * angle)
            ax, ay, az, aw = s0[3], s0[4], s0[5], s0[6]
            q = (aw * bx + ax * bw + ay * bz - az * by,
                 aw * by - ax * bz + ay * bw + az * bx,
                 aw * bz + ax * by - ay * bx + az * bw,
                 aw * bw - ax * bx - ay * by - az * bz)
            norm = math.sqrt(sum(v * v for v in q))
            s[3:7] = [v / norm for v in q]
        else:
            s[3:7] = s0[3:7]


def _levelling_rates(s0: list[float], s: list[float], h: float, decay: float,
                     tip_angle_rad: float) -> None:
    """The legs of a landed vehicle: tilted (at the start of the substep, s0) less than
    ``tip_angle_rad``, its body rates (in s) become those that turn it towards level by
    ``1 - decay`` of its tilt over the substep, about the horizontal axis body z x up, its
    yaw rate kept; the gyro sees the turn, as it would a real one."""
    x, y, z, w = s0[3], s0[4], s0[5], s0[6]
    zx, zy = 2.0 * (x * z + w * y), 2.0 * (y * z - w * x)  # the body z axis in map
    tilt = math.acos(min(1.0, max(-1.0, 1.0 - 2.0 * (x * x + y * y))))
    horizontal = math.hypot(zx, zy)
    if tilt >= tip_angle_rad or horizontal == 0.0:
        if horizontal == 0.0:
            s[10] = s[11] = 0.0  # level: held there
        return  # beyond the tip-over angle: lies as it fell
    rate = tilt * (1.0 - decay) / h / horizontal  # [rad/s] per unit of the axis
    wx, wy = zy * rate, -zx * rate  # the turn in map (no vertical part)
    # into the body: R^T w, R's first two rows (map x, y) from q0
    r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
    r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
    s[10] = r00 * wx + r10 * wy
    s[11] = r01 * wx + r11 * wy
    s[12] += r02 * wx + r12 * wy

"""Error-state EKF: IMU-driven INS aided by GPS, magnetometer, drag model and barometer (ROS-free).

State. The nominal state is the position ``p_W`` [m; map ENU], velocity ``v_W`` [m/s; map],
attitude ``q_WB`` (x, y, z, w; body FLU to map), accelerometer and gyro biases [m/s^2, rad/s;
body], and, when enabled, the horizontal wind ``wind_W`` [m/s; map E, N] (drag fusion) and the
barometer's offset [m] (barometer). The filter's state is the error of that nominal state,
``dx = (dp, dv, dtheta, dba, dbg[, dwind][, dbaro])``: 15, 17 or 18 numbers, with the attitude
error a rotation vector in map axes, ``R_true = Exp(dtheta) R_est`` (so ``dtheta_z`` is the
yaw error and the covariance's attitude block is what nav_msgs/Odometry's fixed-axis pose
covariance wants).

Prediction (:meth:`Ekf.predict_imu`, every IMU sample): the nominal state is integrated with
the bias-corrected specific force and rates held over the interval since the previous sample
(``q <- q * Exp((gyro - bg) dt)``, ``v <- v + (R f + g) dt``, ``p <- p + v dt + a dt^2 / 2``),
and the error covariance with ``F = I + A dt`` and ``Q = G Qc G^T dt`` from the noise densities
of ``config/ekf.yaml`` (the accelerometer's rotated into map axes each step).

Updates, each a linearized measurement of the error state, gated by its NIS against
``chi2.ppf(gate_probability, dof)``:

- GPS position (3 dof) and velocity (3 dof), separately: a position glitch does not cost the
  velocity. The fix's geodetic position is converted to map coordinates through
  :class:`quad_common.geodesy.LocalFrame` (its altitude is an ellipsoidal height). A run of
  rejected positions lasting ``gps_reset_after_s`` is a genuine step: the position is reset to
  the GPS (its covariance to the fix's, its correlations to zero); likewise the velocity. A
  drift, each fix passing the gate but all pulling one way, is caught by testing the whitened
  mean of the last ``gps_drift_window`` innovations against the same gate; while it fails, the
  positions are rejected, and a drift that lasts is reset like a step.
- Magnetometer yaw (1 dof): the reading rotated into map axes with the estimated attitude; the
  residual is the angle from its horizontal direction to the configured Earth field's, wrapped
  to (-pi, pi]. Its Jacobian carries the tilt terms of that tilt compensation
  (``dtheta_z - (m_z / h^2)(m_E dtheta_x + m_N dtheta_y)``), so a tilt error is not mistaken for
  a yaw error. Readings whose magnitude is far from the reference field are rejected.
- Drag (2 dof, every ``drag_window_samples`` IMU samples): a multicopter's thrust is along
  body z, so its body x and y specific force is the drag of the air-relative velocity,
  ``f_xy = -(R^T D (v - wind)) / m`` plus the accelerometer bias; the averaged accelerometer
  measures it. That makes the horizontal velocity, and with it the tilt and the horizontal
  accelerometer bias, observable without GPS (PX4 EKF2's multicopter drag fusion). Mass and the
  linear drag per map axis come from :class:`quad_common.vehicle.VehicleParams`, whose model
  the simulator flies; the wind is estimated (a random walk). The same samples also drive the
  prediction; the correlation this ignores is ``dt * drag / mass`` (below 0.1 %) of the
  measurement noise.
- Barometer (1 dof): the static pressure's ISA pressure altitude (:mod:`quad_common.atmosphere`)
  less the map origin's is ``p_z`` + an offset that is a state, fixed by the first reading
  (its error the height's, so the GPS height keeps pinning it down: PX4's baro bias against
  GNSS height). Without GPS it holds the height to the offset's drift. Near the ground the
  rotor wash makes a barometer read low: below ``baro_ground_effect_height_m`` a negative
  innovation inside the dead zone ``baro_ground_effect_deadzone_m`` is not fused, a larger one
  is reduced by it (PX4's dead zone, but without fusing the zeros). Gated like the GPS; a
  lasting run of rejections fixes the offset anew.

What filterpy does and what this module does. A ``filterpy.kalman.KalmanFilter`` (2.0.0) holds
the error state ``x`` (always 1-D, shape (n,), and zero between steps) and its covariance ``P``.
``KalmanFilter.predict(F=F, Q=Q)`` propagates ``P = F P F^T + Q`` (``x = F x`` stays zero);
``KalmanFilter.update(y, R=R, H=H)`` computes the gain with the per-sensor ``R`` and ``H`` given
and updates ``P`` in Joseph form, ``(I - KH) P (I - KH)^T + K R K^T``. This module computes
everything else: the nominal-state integration, ``F`` and ``Q``, each residual (the angle
wrapped) which it hands to filterpy as ``z`` with ``x = 0`` (so filterpy's ``z - Hx`` is the
residual itself), the NIS and the gate before calling ``update`` (filterpy has none), the
injection of the estimated error into the nominal state and the reset of the error (``x`` back
to zero and ``P <- G P G^T`` for the attitude), the symmetrization of ``P`` after every step,
drift and step detection, initialization, and the bookkeeping. filterpy 2.0.0's pitfalls are
avoided: ``predict_update`` (which stores the wrong prior) is not used, and ``z`` and ``x`` are
both 1-D with ``H`` given, so ``z - Hx`` never broadcasts into a matrix.

Time is explicit: every call takes ``t_ns``, integer nanoseconds of the sensor's stamp; no
clock is read. Measurements are applied at the filter's time (its last IMU sample) when within
``max_measurement_lag_s`` of it. Bad input (non-finite numbers, an unknown covariance, a
timestamp going backwards, a GPS without a fix) never raises: it is rejected, or handled with
the configured default, and the result says why; the node logs it, throttled.
"""
from __future__ import annotations

import math
import numbers
from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.stats import chi2

from quad_common import atmosphere
from quad_common.geodesy import LocalFrame
from quad_common.rotations import (
    quat_exp_scalars,
    quat_from_euler_zyx,
    quat_multiply_scalars,
    quat_normalize,
    rotation_matrix,
    unit_rotation_matrix,
    unit_rotation_rows,
    wrap_angle,
)
from quad_common.vehicle import VehicleParams
from quad_estimation.config import EkfConfig

NS_PER_S = 1_000_000_000
#: The IMU interval assumed until one is seen [s]: the simulator's 250 Hz.
NOMINAL_IMU_PERIOD_S = 0.004
#: sensor_msgs/NavSatStatus.status: no fix.
STATUS_NO_FIX = -1
#: Smallest variance accepted from a sensor's covariance [its unit^2]: keeps S invertible.
MIN_VARIANCE = 1e-12
#: Largest plausible specific force [m/s^2] (100 g, beyond any flight accelerometer's range)
#: and body rate [rad/s] (about 5700 deg/s): larger values are corrupt samples.
MAX_ACCEL_MPS2 = 1000.0
MAX_GYRO_RADPS = 100.0
#: Largest plausible GPS speed [m/s] and height above the ellipsoid [m] (receivers' COCOM
#: limits are 515 m/s and 18 km).
MAX_GPS_SPEED_MPS = 1000.0
MAX_GPS_ALTITUDE_M = 100_000.0
#: Largest plausible magnetometer component [T] (Earth's field is 22-67 uT; quad_sim's limit).
MAX_FIELD_T = 1.0e-3

# Error-state layout: the first 15 entries are always these.
IDX_P = 0
"""Position error [m; map]: entries 0-2."""
IDX_V = 3
"""Velocity error [m/s; map]: entries 3-5."""
IDX_THETA = 6
"""Attitude error, rotation vector in map axes [rad]: entries 6-8."""
IDX_ACCEL_BIAS = 9
"""Accelerometer bias error [m/s^2; body]: entries 9-11."""
IDX_GYRO_BIAS = 12
"""Gyro bias error [rad/s; body]: entries 12-14."""
CORE_STATES = 15


@dataclass(frozen=True)
class UpdateResult:
    """What one measurement did."""

    accepted: bool
    """True if it updated the state (reset included)."""
    nis: float
    """Normalized innovation squared y^T S^-1 y [1]; NaN when not computed."""
    reason: str = ''
    """Why it was rejected, or a note on an accepted one ('' for a clean update)."""
    dof: int = 0
    """Degrees of freedom of the measurement (0 when not computed)."""
    by_design: bool = False
    """Not fused by design, not for a fault (a barometer reading inside the ground-effect dead
    zone): nothing to warn about."""


@dataclass(frozen=True)
class GpsUpdateResult:
    """A GPS fix: its position update and, if a velocity came with it, the velocity update."""

    position: UpdateResult
    velocity: UpdateResult | None = None

    @property
    def accepted(self) -> bool:
        """True if either part updated the state."""
        return self.position.accepted or bool(self.velocity and self.velocity.accepted)

    @property
    def nis(self) -> float:
        """The position update's NIS [1] (NaN when not computed)."""
        return self.position.nis

    @property
    def reason(self) -> str:
        """The parts' reasons, labelled ('' when both are clean)."""
        parts = [f'position: {self.position.reason}'] if self.position.reason else []
        if self.velocity is not None and self.velocity.reason:
            parts.append(f'velocity: {self.velocity.reason}')
        return '; '.join(parts)


@dataclass(frozen=True, eq=False)
class EkfState:
    """The nominal state at ``t_ns`` (copies)."""

    t_ns: int
    """The filter's time: the stamp of the last IMU sample [ns]."""
    p_W: np.ndarray
    """Position [m; map ENU], (3,)."""
    v_W: np.ndarray
    """Velocity [m/s; map ENU], (3,)."""
    q_WB: np.ndarray
    """Attitude, body (FLU) to map, unit quaternion (x, y, z, w), (4,)."""
    accel_bias: np.ndarray
    """Accelerometer bias [m/s^2; body], (3,)."""
    gyro_bias: np.ndarray
    """Gyro bias [rad/s; body], (3,)."""
    omega_B: np.ndarray
    """Bias-corrected body rates of the last IMU sample [rad/s; body], (3,)."""
    wind_W: np.ndarray
    """Horizontal wind [m/s; map E, N], (2,) (zeros without drag fusion)."""
    baro_bias: float
    """Barometer offset [m] (0 without a barometer)."""


@dataclass
class SensorStats:
    """Counters of one input."""

    accepted: int = 0
    rejected: int = 0
    last_nis: float = math.nan
    last_reason: str = ''
    resets: int = 0
    nis_sum: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        """JSON-able."""
        mean = self.nis_sum / self.accepted if self.accepted else math.nan
        return {'accepted': self.accepted, 'rejected': self.rejected,
                'last_nis': _json_float(self.last_nis), 'mean_accepted_nis': _json_float(mean),
                'last_reason': self.last_reason, 'resets': self.resets}


class Ekf:
    """See the module docstring.

    ``frame``: the map frame's geodetic origin (GPS fixes are converted through it);
    ``vehicle``: mass and drag for the drag model (default ``VehicleParams()``, i.e.
    ``config/vehicle.yaml``'s values).
    """

    def __init__(self, config: EkfConfig | None = None, frame: LocalFrame | None = None,
                 vehicle: VehicleParams | None = None) -> None:
        self.config = c = config if config is not None else EkfConfig()
        if not isinstance(c, EkfConfig):
            raise TypeError(f'config must be an EkfConfig, got {type(c).__name__}')
        if frame is None:
            raise TypeError('frame: the map frame (quad_common.geodesy.LocalFrame) is needed '
                            'to convert GPS fixes')
        if not isinstance(frame, LocalFrame):
            raise TypeError(f'frame must be a LocalFrame, got {type(frame).__name__}')
        self.frame = frame
        self.vehicle = vehicle if vehicle is not None else VehicleParams()
        n = CORE_STATES
        self.idx_wind = n if c.drag_fusion else -1
        n += 2 if c.drag_fusion else 0
        self.idx_baro = n if c.baro_enabled else -1
        n += 1 if c.baro_enabled else 0
        self.dim = n
        """Number of error states (15, plus 2 wind, plus 1 barometer offset)."""

        self._kf = KalmanFilter(dim_x=n, dim_z=3)
        self._kf.x = np.zeros(n)
        self._gates = {dof: float(chi2.ppf(c.gate_probability, dof)) for dof in (1, 2, 3)}
        self._g = c.gravity_mps2
        self._accel_var = [d * d for d in c.accel_noise_density]
        self._gyro_var = [d * d for d in c.gyro_noise_density]
        self._accel_xy_iso = self._accel_var[0] == self._accel_var[1]
        self._gyro_iso = self._gyro_var[0] == self._gyro_var[1] == self._gyro_var[2]
        # the constant part of Q per second: bias, wind and barometer random walks
        qc = np.zeros(n)
        qc[IDX_ACCEL_BIAS:IDX_ACCEL_BIAS + 3] = np.square(c.accel_bias_rw)
        qc[IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3] = np.square(c.gyro_bias_rw)
        if self.idx_wind >= 0:
            qc[self.idx_wind:self.idx_wind + 2] = c.wind_rw ** 2
        if self.idx_baro >= 0:
            qc[self.idx_baro] = c.baro_bias_rw ** 2
        self._qc_diag = qc
        self._F = np.eye(n)
        self._Q = np.zeros((n, n))
        self._h_cached = -1.0
        self._h_nominal = NOMINAL_IMU_PERIOD_S  # the last regular IMU interval [s]
        self._H_pos = np.zeros((3, n))
        self._H_pos[:, IDX_P:IDX_P + 3] = np.eye(3)
        self._H_vel = np.zeros((3, n))
        self._H_vel[:, IDX_V:IDX_V + 3] = np.eye(3)
        self._H_baro = np.zeros((1, n))
        if self.idx_baro >= 0:
            self._H_baro[0, IDX_P + 2] = self._H_baro[0, self.idx_baro] = 1.0
        m = np.array(c.mag_field_enu_tesla)
        self._mag_ref = m
        self._mag_norm = float(np.linalg.norm(m))
        self._mag_h2 = float(m[0] ** 2 + m[1] ** 2)
        self._mag_angle = math.atan2(m[1], m[0])
        self._H_mag = np.zeros((1, n))
        self._H_mag[0, IDX_THETA:IDX_THETA + 3] = mag_yaw_jacobian(m)
        self._mag_J = np.array([-m[1], m[0], 0.0]) / self._mag_h2
        self._drag = np.diag(self.vehicle.drag_linear_ns_per_m) / self.vehicle.mass_kg
        self._gps_pos_default = np.diag(np.square(c.gps_position_sigma_m))
        self._gps_vel_default = np.diag(np.square(c.gps_velocity_sigma_mps))
        self._mag_default = np.full(3, c.mag_noise_tesla ** 2)

        # nominal state (floats in lists: the prediction is written on Python floats)
        self._t_ns: int | None = None
        self._initialized = False
        self._p = [0.0, 0.0, 0.0]
        self._v = [0.0, 0.0, 0.0]
        self._q = [0.0, 0.0, 0.0, 1.0]
        self._ba = [0.0, 0.0, 0.0]
        self._bg = [0.0, 0.0, 0.0]
        self._wind = [0.0, 0.0]
        self._baro_bias = 0.0
        self._baro_bias_known = False
        self._baro_reject_since: int | None = None
        self._baro_innovation = math.nan  # the last raw innovation [m]
        self._baro_ground_effect = False  # the last reading came below the ground-effect height
        self._baro_dead_zoned = 0  # negative innovations the dead zone reduced
        self._omega = [0.0, 0.0, 0.0]
        # before initialization: recent samples for the initial attitude
        self._init_accel: deque[tuple[float, float, float]] = deque(maxlen=c.init_imu_samples)
        self._init_mag: deque[tuple[float, float, float]] = deque(maxlen=10)
        # drag window accumulators: sum of accel x, y [m/s^2] and of the intervals [s]
        self._drag_sum = [0.0, 0.0]
        self._drag_n = 0
        self._drag_t = 0.0
        # GPS bookkeeping
        self._last_t: dict[str, int] = {}
        self._pos_reject_since: int | None = None
        self._vel_reject_since: int | None = None
        self._drift: deque[np.ndarray] = deque()
        self._drift_sum = np.zeros(3)
        self._drift_alarm = False
        self._t_aided_ns: int | None = None
        self.stats: dict[str, SensorStats] = {
            name: SensorStats() for name in ('imu', 'gps_position', 'gps_velocity',
                                             'magnetometer', 'barometer', 'drag')}
        self._drift_alarms = 0
        self._restarts = 0
        self._clipped = 0  # accelerometer readings at its full scale

    # -- outputs ----------------------------------------------------------------------------
    @property
    def initialized(self) -> bool:
        """True once the state has been initialized (from sensors or :meth:`initialize`)."""
        return self._initialized

    @property
    def t_ns(self) -> int | None:
        """The filter's time [ns]: the last IMU sample's stamp (None before any)."""
        return self._t_ns

    @property
    def state(self) -> EkfState:
        """The nominal state (copies)."""
        return EkfState(t_ns=self._t_ns if self._t_ns is not None else 0,
                        p_W=np.array(self._p), v_W=np.array(self._v), q_WB=np.array(self._q),
                        accel_bias=np.array(self._ba), gyro_bias=np.array(self._bg),
                        omega_B=np.array(self._omega), wind_W=np.array(self._wind),
                        baro_bias=self._baro_bias)

    @property
    def covariance(self) -> np.ndarray:
        """Error-state covariance (dim, dim), a copy; layout in the module docstring."""
        return self._kf.P.copy()

    @property
    def degraded(self) -> bool:
        """True when the horizontal solution has had no accepted GPS position or velocity for
        ``degraded_after_s`` (or none yet): dead reckoning on the IMU, magnetometer and drag
        model. The covariance says how good it still is."""
        if not self._initialized or self._t_aided_ns is None or self._t_ns is None:
            return True
        return (self._t_ns - self._t_aided_ns) > self.config.degraded_after_s * NS_PER_S

    @property
    def gps_age_s(self) -> float | None:
        """Filter time since the last accepted GPS position or velocity [s] (None: none yet,
        or not initialized): what ``degraded`` compares with ``degraded_after_s``, and what
        the mission's GPS failsafe reads off ``ekf/diagnostics``."""
        if not self._initialized or self._t_aided_ns is None or self._t_ns is None:
            return None
        return (self._t_ns - self._t_aided_ns) / NS_PER_S

    @property
    def drift_alarm(self) -> bool:
        """True while the GPS innovations' windowed mean fails the gate (a drift)."""
        return self._drift_alarm

    @property
    def diagnostics(self) -> dict[str, Any]:
        """Counters per input, the last NIS, resets, flags (JSON-able)."""
        out: dict[str, Any] = {name: s.to_dict() for name, s in self.stats.items()}
        out['initialized'] = self._initialized
        out['degraded'] = self.degraded
        out['gps_age_s'] = self.gps_age_s
        out['gps_drift_alarm'] = self._drift_alarm
        out['gps_drift_alarms'] = self._drift_alarms
        out['restarts'] = self._restarts
        out['accel_clipped'] = self._clipped
        out['gates'] = {str(dof): gate for dof, gate in self._gates.items()}
        if self.idx_baro >= 0:
            known = self._initialized and self._baro_bias_known
            out['barometer'].update(
                last_innovation_m=_json_float(self._baro_innovation),
                bias_m=self._baro_bias if known else None,
                bias_sigma_m=(math.sqrt(float(self._kf.P[self.idx_baro, self.idx_baro]))
                              if known else None),
                ground_effect=self._baro_ground_effect, dead_zoned=self._baro_dead_zoned)
        return out

    def sigma_yaw(self) -> float:
        """Standard deviation of the yaw error [rad] (the ZYX yaw of the attitude error)."""
        x, y, z, w = self._q
        r20 = 2.0 * (x * z - w * y)
        r00 = 1.0 - 2.0 * (y * y + z * z)
        r10 = 2.0 * (x * y + w * z)
        cos_pitch = math.hypot(r00, r10)
        # d yaw = dtheta_z + tan(pitch) (cos(yaw) dtheta_x + sin(yaw) dtheta_y)
        jac = np.zeros(3)
        if cos_pitch > 1e-6:
            tan_pitch = -r20 / cos_pitch
            jac[0] = tan_pitch * r00 / cos_pitch
            jac[1] = tan_pitch * r10 / cos_pitch
        jac[2] = 1.0
        block = self._kf.P[IDX_THETA:IDX_THETA + 3, IDX_THETA:IDX_THETA + 3]
        return math.sqrt(max(float(jac @ block @ jac), 0.0))

    def odometry_covariances(self) -> tuple[np.ndarray, np.ndarray]:
        """(pose, twist) covariances for nav_msgs/Odometry, each (6, 6).

        Pose: position [m; map] and orientation as a rotation vector about map's fixed axes
        (this filter's attitude error). Twist in ``base_link``: linear velocity rotated into
        the body, angular rates from the gyro noise of the last interval and the bias.
        """
        P = self._kf.P
        pose = np.zeros((6, 6))
        idx = [*range(IDX_P, IDX_P + 3), *range(IDX_THETA, IDX_THETA + 3)]
        pose[:, :] = P[np.ix_(idx, idx)]
        R = unit_rotation_matrix(self._q)
        twist = np.zeros((6, 6))
        twist[:3, :3] = R.T @ P[IDX_V:IDX_V + 3, IDX_V:IDX_V + 3] @ R
        dt = self._h_cached if self._h_cached > 0 else NOMINAL_IMU_PERIOD_S
        twist[3:, 3:] = (np.diag(self._gyro_var) / dt
                         + P[IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3, IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3])
        return pose, twist

    def initial_covariance(self, position_cov: np.ndarray | None = None,
                           velocity_cov: np.ndarray | None = None) -> np.ndarray:
        """The initial covariance from the config's sigmas (dim, dim); position and velocity
        (3, 3) default to the configured GPS noise."""
        c = self.config
        P = np.zeros((self.dim, self.dim))
        P[0:3, 0:3] = self._gps_pos_default if position_cov is None else position_cov
        P[3:6, 3:6] = self._gps_vel_default if velocity_cov is None else velocity_cov
        d = np.diag_indices(3)
        tilt, yaw = c.init_tilt_sigma_rad ** 2, c.init_yaw_sigma_rad ** 2
        P[IDX_THETA:IDX_THETA + 3, IDX_THETA:IDX_THETA + 3] = np.diag([tilt, tilt, yaw])
        P[IDX_ACCEL_BIAS:IDX_ACCEL_BIAS + 3, IDX_ACCEL_BIAS:IDX_ACCEL_BIAS + 3][d] = \
            c.init_accel_bias_sigma_mps2 ** 2
        P[IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3, IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3][d] = \
            c.init_gyro_bias_sigma_radps ** 2
        if self.idx_wind >= 0:
            P[self.idx_wind, self.idx_wind] = P[self.idx_wind + 1, self.idx_wind + 1] = \
                c.init_wind_sigma_mps ** 2
        if self.idx_baro >= 0:
            P[self.idx_baro, self.idx_baro] = c.init_baro_bias_sigma_m ** 2
        return P

    # -- initialization -----------------------------------------------------------------------
    def initialize(self, t_ns: int, p_W: Iterable[float], v_W: Iterable[float],
                   q_WB: Iterable[float], accel_bias: Iterable[float] = (0.0, 0.0, 0.0),
                   gyro_bias: Iterable[float] = (0.0, 0.0, 0.0),
                   wind_W: Iterable[float] = (0.0, 0.0), baro_bias: float | None = None,
                   covariance: np.ndarray | None = None) -> None:
        """Set the state explicitly at ``t_ns`` [ns] (which becomes the filter's time).

        ``covariance`` (dim, dim) defaults to :meth:`initial_covariance`; ``baro_bias`` [m]
        None: unknown, the first barometer reading sets it. ValueError for
        non-finite values, a zero quaternion or a covariance that is not symmetric positive
        definite.
        """
        t = _ns('t_ns', t_ns)
        p, v = _floats('p_W', p_W, 3), _floats('v_W', v_W, 3)
        q = quat_normalize(np.array(_floats('q_WB', q_WB, 4)))
        ba, bg = _floats('accel_bias', accel_bias, 3), _floats('gyro_bias', gyro_bias, 3)
        wind = _floats('wind_W', wind_W, 2)
        bb = _floats('baro_bias', (baro_bias,), 1)[0] if baro_bias is not None else 0.0
        P = self.initial_covariance() if covariance is None else np.array(covariance, float)
        if P.shape != (self.dim, self.dim) or not np.isfinite(P).all():
            raise ValueError(f'covariance must be a finite ({self.dim}, {self.dim}) array')
        P = 0.5 * (P + P.T)
        try:
            np.linalg.cholesky(P)
        except np.linalg.LinAlgError:
            raise ValueError('covariance must be positive definite') from None
        self._p, self._v, self._q = p, v, [float(e) for e in q]
        self._ba, self._bg, self._wind, self._baro_bias = ba, bg, wind, bb
        self._baro_bias_known = baro_bias is not None
        self._baro_reject_since = None
        self._kf.P = P
        self._kf.x = np.zeros(self.dim)
        self._t_ns = t
        self._t_aided_ns = t
        self._initialized = True
        self._reset_gps_monitors()

    def _initialize_from_sensors(self, t_ns: int, p_W: np.ndarray, v_W: np.ndarray | None,
                                 pos_cov: np.ndarray, vel_cov: np.ndarray | None) -> str:
        """Roll and pitch from the averaged accelerometer (at rest), yaw from the
        magnetometer, position and velocity from the fix. Returns '' or why it cannot."""
        if len(self._init_accel) < self.config.init_imu_samples:
            return (f'waiting to initialize: {len(self._init_accel)} of '
                    f'{self.config.init_imu_samples} IMU samples')
        if not self._init_mag:
            return 'waiting to initialize: no magnetometer reading yet'
        fx, fy, fz = (sum(a[i] for a in self._init_accel) / len(self._init_accel)
                      for i in range(3))
        roll = math.atan2(fy, fz)
        pitch = math.atan2(-fx, math.hypot(fy, fz))
        m_B = np.mean(np.array(self._init_mag), axis=0)
        m_L = rotation_matrix(quat_from_euler_zyx(roll, pitch, 0.0)) @ m_B
        yaw = self._mag_angle - math.atan2(m_L[1], m_L[0])
        P = self.initial_covariance(
            pos_cov, vel_cov if v_W is not None else
            np.eye(3) * self.config.init_velocity_sigma_mps ** 2)
        t = self._t_ns if self._t_ns is not None else t_ns
        self.initialize(t, p_W, v_W if v_W is not None else (0.0, 0.0, 0.0),
                        quat_from_euler_zyx(roll, pitch, yaw), covariance=P)
        return ''

    # -- prediction -------------------------------------------------------------------------
    def predict_imu(self, t_ns: int, accel_B: Sequence[float] | np.ndarray,
                    gyro_B: Sequence[float] | np.ndarray) -> str | None:
        """Propagate to ``t_ns`` [ns] with one IMU sample: specific force ``accel_B`` [m/s^2;
        base_link FLU] and rates ``gyro_B`` [rad/s; base_link].

        Returns None when applied, else why not (or a note: a bridged gap). Rejected (state
        unchanged): non-finite or implausible values, a time not after the previous sample's.
        A gap longer than ``max_imu_dt_s`` is bridged with this sample held (its noise counted
        as held); a jump of more than ``max_imu_gap_s`` either way (a dropout, a restarted
        clock) restarts the filter, which then re-initializes from the sensors. Before
        initialization the sample only feeds the initial attitude.
        """
        stats = self.stats['imu']
        try:
            t = _ns('t_ns', t_ns)
            ax, ay, az = accel_B
            gx, gy, gz = gyro_B
            ax, ay, az, gx, gy, gz = (float(ax), float(ay), float(az), float(gx), float(gy),
                                      float(gz))
        except (TypeError, ValueError) as exc:
            return self._reject_imu(f'bad sample: {exc}')
        if not (math.isfinite(ax) and math.isfinite(ay) and math.isfinite(az)
                and math.isfinite(gx) and math.isfinite(gy) and math.isfinite(gz)):
            return self._reject_imu('non-finite accelerometer or gyro value')
        if max(abs(ax), abs(ay), abs(az)) > MAX_ACCEL_MPS2 \
                or max(abs(gx), abs(gy), abs(gz)) > MAX_GYRO_RADPS:
            return self._reject_imu(f'implausible sample: accel {(ax, ay, az)} m/s^2, gyro '
                                    f'{(gx, gy, gz)} rad/s')
        last = self._t_ns
        gap_ns = self.config.max_imu_gap_s * NS_PER_S
        if last is not None and (t - last > gap_ns or last - t > gap_ns):
            self._restart(f'IMU time jumped by {(t - last) / NS_PER_S:.3f} s (more than '
                          f'max_imu_gap_s {self.config.max_imu_gap_s:g} s): filter restarted, '
                          're-initializing from the sensors')
            last = None
        elif last is not None and t <= last:
            return self._reject_imu(f'time went backwards or repeated: {t} ns after {last} ns'
                                    if t < last else f'repeated timestamp {t} ns')
        self._t_ns = t
        if not self._initialized:
            self._init_accel.append((ax, ay, az))
            if last is None and self._restarts:
                return self.stats['imu'].last_reason
            return 'not initialized: waiting for a GPS fix and a magnetometer reading'
        if last is None:  # cannot happen: initialize() sets the time
            return None
        dt = (t - last) / NS_PER_S
        note = None
        steps = 1
        scale = 1.0
        if dt > self.config.max_imu_dt_s:
            steps = math.ceil(dt / self.config.max_imu_dt_s - 1e-9)
            note = f'IMU gap of {dt:.3f} s bridged in {steps} steps with this sample held'
            # one sample's noise held over the gap: its variance grows with dt^2, not dt
            scale = dt / self._h_nominal
        else:
            self._h_nominal = dt
        h = dt / steps
        previous = self._kf.P
        for _ in range(steps):
            self._propagate(h, ax, ay, az, gx, gy, gz, scale)
        if not math.isfinite(float(self._kf.P.trace())):  # cannot happen with finite input
            self._kf.P = previous
            return self._reject_imu('covariance became non-finite; step undone')
        clip = self.config.accel_clip_mps2 * (1.0 - 1e-9)
        if clip > 0.0 and max(abs(ax), abs(ay), abs(az)) >= clip:
            # the lost velocity change lies along the clipped body axes: uncertain there only
            self._clipped += 1
            sigma2 = self.config.clip_velocity_sigma_mps ** 2
            lost_B = np.diag([sigma2 if abs(a) >= clip else 0.0 for a in (ax, ay, az)])
            R_WB = unit_rotation_matrix(self._q)
            P = self._kf.P.copy()
            P[IDX_V:IDX_V + 3, IDX_V:IDX_V + 3] += R_WB @ lost_B @ R_WB.T
            self._kf.P = P
            note = (f'accelerometer clipped at {clip:g} m/s^2 (reading {(ax, ay, az)}): '
                    'velocity uncertainty raised')
        stats.accepted += 1
        self._omega = [gx - self._bg[0], gy - self._bg[1], gz - self._bg[2]]
        if self.idx_wind >= 0:
            self._drag_sum[0] += ax
            self._drag_sum[1] += ay
            self._drag_n += 1
            self._drag_t += dt
            if self._drag_n >= self.config.drag_window_samples:
                self._update_drag()
        if note:
            stats.last_reason = note
        return note

    def _restart(self, reason: str) -> None:
        """Forget the state (a time jump the IMU cannot bridge): initialize anew."""
        self._initialized = False
        self._init_accel.clear()
        self._init_mag.clear()
        self._last_t.clear()
        self._drag_sum = [0.0, 0.0]
        self._drag_n = 0
        self._drag_t = 0.0
        self._t_aided_ns = None
        self._reset_gps_monitors()
        self._restarts += 1
        self.stats['imu'].last_reason = reason

    def _reject_imu(self, reason: str) -> str:
        stats = self.stats['imu']
        stats.rejected += 1
        stats.last_reason = reason
        return reason

    def _propagate(self, h: float, ax: float, ay: float, az: float, gx: float, gy: float,
                   gz: float, noise_scale: float = 1.0) -> None:
        """Integrate the nominal state over ``h`` [s] and propagate the covariance (the IMU
        noise variances times ``noise_scale``)."""
        x, y, z, w = self._q
        fx, fy, fz = ax - self._ba[0], ay - self._ba[1], az - self._ba[2]
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = unit_rotation_rows(x, y, z, w)
        ux = r00 * fx + r01 * fy + r02 * fz  # specific force in map axes
        uy = r10 * fx + r11 * fy + r12 * fz
        uz = r20 * fx + r21 * fy + r22 * fz
        awz = uz - self._g
        p, v = self._p, self._v
        hh = 0.5 * h * h
        p[0] += v[0] * h + ux * hh
        p[1] += v[1] * h + uy * hh
        p[2] += v[2] * h + awz * hh
        v[0] += ux * h
        v[1] += uy * h
        v[2] += awz * h
        # q <- q * Exp(omega h), omega the bias-corrected rates
        qx, qy, qz, qw = quat_multiply_scalars(x, y, z, w, *quat_exp_scalars(
            (gx - self._bg[0]) * h, (gy - self._bg[1]) * h, (gz - self._bg[2]) * h))
        norm = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        self._q = [qx * norm, qy * norm, qz * norm, qw * norm]

        F, Q = self._F, self._Q
        if h != self._h_cached:
            self._h_cached = h
            F[0, 3] = F[1, 4] = F[2, 5] = h
            Q[np.diag_indices(self.dim)] = self._qc_diag * h
        # dv' = -[R f]x dtheta - R dba ;  dtheta' = -R dbg ; F = I + A h + (A h)^2 / 2 in the
        # position rows (the only second-order terms above 1e-3 of the first-order ones)
        F[3, 7], F[3, 8] = uz * h, -uy * h
        F[4, 6], F[4, 8] = -uz * h, ux * h
        F[5, 6], F[5, 7] = uy * h, -ux * h
        Rh = np.array(((r00, r01, r02), (r10, r11, r12), (r20, r21, r22))) * -h
        F[3:6, 9:12] = Rh
        F[6:9, 12:15] = Rh
        half = 0.5 * h
        F[0:3, 6:9] = F[3:6, 6:9] * half
        F[0:3, 9:12] = Rh * half
        # Q of the velocity: R diag(density^2) R^T h; of the attitude likewise
        av, hq = self._accel_var, h * noise_scale
        if self._accel_xy_iso:
            a, k = av[0] * hq, (av[2] - av[0]) * hq  # a I + (c - a) r3 r3^T
            Q[3, 3], Q[4, 4], Q[5, 5] = a + k * r02 * r02, a + k * r12 * r12, a + k * r22 * r22
            Q[3, 4] = Q[4, 3] = k * r02 * r12
            Q[3, 5] = Q[5, 3] = k * r02 * r22
            Q[4, 5] = Q[5, 4] = k * r12 * r22
        else:
            Rm = Rh / -h
            Q[3:6, 3:6] = (Rm * av) @ Rm.T * hq
        if self._gyro_iso:
            Q[6, 6] = Q[7, 7] = Q[8, 8] = self._gyro_var[0] * hq
        else:
            Rm = Rh / -h
            Q[6:9, 6:9] = (Rm * self._gyro_var) @ Rm.T * hq
        self._kf.predict(F=F, Q=Q)
        P = self._kf.P
        P += P.T
        P *= 0.5

    # -- updates ------------------------------------------------------------------------------
    def update_gps(self, t_ns: int, lat_deg: float, lon_deg: float, alt_m: float,
                   v_enu: Sequence[float] | np.ndarray | None = None,
                   position_covariance: Any = None, velocity_covariance: Any = None,
                   status: int = 0) -> GpsUpdateResult:
        """Fuse a GPS fix: WGS-84 latitude, longitude [deg], ellipsoidal height [m]; optionally
        its velocity ``v_enu`` [m/s; map ENU].

        Covariances [m^2, (m/s)^2] may be (3, 3), 9 numbers row-major (NavSatFix), 3 variances,
        or None; an unknown one (None, -1, zeros, non-finite, not positive definite) is replaced
        by the configured GPS noise and noted. ``status`` is NavSatStatus.status: a fix with
        ``STATUS_NO_FIX`` (-1) is rejected. The first valid fix initializes the filter (once
        enough IMU samples and a magnetometer reading have arrived).
        """
        try:
            t = _ns('t_ns', t_ns)
        except ValueError as exc:
            return GpsUpdateResult(self._reject('gps_position', str(exc)))
        if isinstance(status, bool) or not isinstance(status, numbers.Integral):
            return GpsUpdateResult(self._reject('gps_position', f'bad status {status!r}'))
        if status <= STATUS_NO_FIX:
            return GpsUpdateResult(self._reject('gps_position', 'no fix (status NO_FIX)'))
        try:
            lat, lon, alt = float(lat_deg), float(lon_deg), float(alt_m)
        except (TypeError, ValueError):
            return GpsUpdateResult(self._reject('gps_position', 'latitude, longitude or '
                                                'altitude is not a number'))
        velocity: np.ndarray | None = None
        vel_reason = ''
        if v_enu is not None:
            try:
                velocity = np.array(_floats('v_enu', v_enu, 3))
            except ValueError as exc:
                vel_reason = str(exc)
        pos_ok = (math.isfinite(lat) and math.isfinite(lon) and math.isfinite(alt)
                  and -90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0
                  and abs(alt) <= MAX_GPS_ALTITUDE_M)
        if velocity is not None and float(np.abs(velocity).max()) > MAX_GPS_SPEED_MPS:
            velocity, vel_reason = None, f'implausible velocity {velocity.tolist()} m/s'

        p_meas = self.frame.geodetic_to_enu(lat, lon, alt) if pos_ok else None
        pos_cov, pos_note = _covariance3(position_covariance, self._gps_pos_default)
        vel_cov, _ = _covariance3(velocity_covariance, self._gps_vel_default)

        if not self._initialized:
            if p_meas is None:
                return GpsUpdateResult(self._reject('gps_position', 'non-finite or invalid '
                                                    'latitude, longitude or altitude'))
            why = self._initialize_from_sensors(t, p_meas, velocity, pos_cov,
                                                vel_cov if velocity is not None else None)
            if why:
                return GpsUpdateResult(self._reject('gps_position', why))
            self._last_t['gps_position'] = t
            self.stats['gps_position'].accepted += 1
            return GpsUpdateResult(UpdateResult(True, math.nan, 'initialized from this fix'))

        if p_meas is None:
            position = self._reject('gps_position', 'non-finite or invalid latitude, '
                                    'longitude or altitude')
        else:
            position = self._timed('gps_position', t)
            if position is None:
                position = self._update_gps_position(t, p_meas, pos_cov, pos_note)
        velocity_result: UpdateResult | None = None
        if v_enu is not None:
            if velocity is None:
                velocity_result = self._reject('gps_velocity', vel_reason)
            else:
                velocity_result = self.update_gps_velocity(t, velocity, velocity_covariance)
        return GpsUpdateResult(position, velocity_result)

    def update_gps_velocity(self, t_ns: int, v_enu: Sequence[float] | np.ndarray,
                            covariance: Any = None) -> UpdateResult:
        """Fuse a GPS velocity [m/s; map ENU] alone (geometry_msgs/TwistWithCovariance);
        ``covariance`` as in :meth:`update_gps`."""
        try:
            t = _ns('t_ns', t_ns)
            v = np.array(_floats('v_enu', v_enu, 3))
        except ValueError as exc:
            return self._reject('gps_velocity', str(exc))
        if float(np.abs(v).max()) > MAX_GPS_SPEED_MPS:
            return self._reject('gps_velocity', f'implausible velocity {v.tolist()} m/s')
        if not self._initialized:
            return self._reject('gps_velocity', 'not initialized')
        timed = self._timed('gps_velocity', t)
        if timed is not None:
            return timed
        cov, note = _covariance3(covariance, self._gps_vel_default)
        y = v - np.array(self._v)
        result = self._gated_update('gps_velocity', y, self._H_vel, cov, note)
        if result.accepted:
            self._vel_reject_since = None
            self._t_aided_ns = self._t_ns
            return result
        return self._after_gps_rejection('gps_velocity', t, v, cov, result, result.nis)

    def _update_gps_position(self, t: int, p_meas: np.ndarray, cov: np.ndarray,
                             note: str) -> UpdateResult:
        y = p_meas - np.array(self._p)
        S = self._H_pos @ self._kf.P @ self._H_pos.T + cov
        try:
            L = np.linalg.cholesky(S)
            white = np.linalg.solve(L, y)
        except np.linalg.LinAlgError:
            return self._reject('gps_position', 'innovation covariance not positive definite')
        nis = float(white @ white)
        gate = self._gates[3]
        drift = False
        if nis <= gate and self.config.gps_drift_window > 0:
            window = self.config.gps_drift_window
            self._drift.append(white)
            self._drift_sum += white
            if len(self._drift) > window:
                self._drift_sum -= self._drift.popleft()
            if len(self._drift) == window:
                statistic = float(self._drift_sum @ self._drift_sum) / window
                drift = statistic > gate
                if drift and not self._drift_alarm:
                    self._drift_alarms += 1
                self._drift_alarm = drift
        if nis <= gate and not drift:
            result = self._gated_update('gps_position', y, self._H_pos, cov, note)
        elif drift:
            result = self._reject('gps_position', f'drift: the mean of the last '
                                  f'{self.config.gps_drift_window} innovations fails the gate',
                                  nis, 3)
        else:
            result = self._reject('gps_position', f'gated: NIS {nis:.1f} > {gate:.2f}', nis, 3)
        if result.accepted:
            self._pos_reject_since = None
            self._t_aided_ns = self._t_ns
            return result
        return self._after_gps_rejection('gps_position', t, p_meas, cov, result, nis)

    def _after_gps_rejection(self, sensor: str, t: int, value: np.ndarray, cov: np.ndarray,
                             result: UpdateResult, nis: float) -> UpdateResult:
        """A GPS position or velocity (``sensor``) at ``t`` [ns] was rejected (``result``):
        start timing the run of rejections, or, once it has lasted ``gps_reset_after_s``, reset
        the three states to the measurement ``value`` with its covariance ``cov`` and count the
        fix as accepted (a position reset also restarts the drift and rejection monitors)."""
        position = sensor == 'gps_position'
        since = self._pos_reject_since if position else self._vel_reject_since
        if since is None:
            if position:
                self._pos_reject_since = t
            else:
                self._vel_reject_since = t
            return result
        if t - since < self.config.gps_reset_after_s * NS_PER_S:
            return result
        self._reset_block(IDX_P if position else IDX_V, value, cov)
        if position:
            self._reset_gps_monitors()
        else:
            self._vel_reject_since = None
        self._t_aided_ns = self._t_ns
        stats = self.stats[sensor]
        stats.resets += 1
        stats.rejected -= 1
        stats.accepted += 1
        reason = (f'{"position" if position else "velocity"} reset to the GPS after '
                  f'{(t - since) / NS_PER_S:.1f} s of rejections ({result.reason})')
        stats.last_reason = reason
        return UpdateResult(True, nis, reason, 3)

    def update_mag(self, t_ns: int, field_B: Sequence[float] | np.ndarray,
                   covariance: Any = None) -> UpdateResult:
        """Fuse a magnetometer reading [T; base_link] as a yaw measurement.

        ``covariance`` [T^2]: (3, 3), 9 numbers or 3 variances, or None/-1 for the configured
        noise. Rejected: non-finite values, a magnitude off the reference field by more than
        ``mag_field_tolerance``, a time going backwards, a gated innovation.
        """
        try:
            t = _ns('t_ns', t_ns)
            mx, my, mz = _floats('field_B', field_B, 3)
        except ValueError as exc:
            return self._reject('magnetometer', str(exc))
        if max(abs(mx), abs(my), abs(mz)) > MAX_FIELD_T:
            return self._reject('magnetometer', f'implausible field {[mx, my, mz]} T (not '
                                'tesla?)')
        norm = math.sqrt(mx * mx + my * my + mz * mz)
        if abs(norm - self._mag_norm) > self.config.mag_field_tolerance * self._mag_norm:
            return self._reject('magnetometer', f'field magnitude {norm * 1e6:.1f} uT is not '
                                f'the reference {self._mag_norm * 1e6:.1f} uT (disturbance, '
                                'or not tesla)')
        if not self._initialized:
            self._init_mag.append((mx, my, mz))
            return UpdateResult(False, math.nan, 'not initialized: kept for the initial yaw')
        timed = self._timed('magnetometer', t)
        if timed is not None:
            return timed
        R_WB = unit_rotation_matrix(self._q)
        m_B = np.array((mx, my, mz))
        y = mag_yaw_residual(R_WB, m_B, self._mag_ref)
        # the residual's noise: its gradient with respect to the body-axes field noise
        jac = self._mag_J @ R_WB
        variances = _variances3(covariance)
        if variances is not None:  # the usual case: a diagonal covariance, in floats
            j0, j1, j2 = jac.tolist()
            var, note = (j0 * j0 * variances[0] + j1 * j1 * variances[1]
                         + j2 * j2 * variances[2]), ''
        else:
            cov, note = _covariance3(covariance, np.diag(self._mag_default))
            var = float(jac @ cov @ jac)
        return self._gated_update('magnetometer', np.array([y]), self._H_mag,
                                  np.array([[max(var, MIN_VARIANCE)]]), note)

    def update_baro(self, t_ns: int, pressure_pa: float,
                    variance_pa2: float | None = None) -> UpdateResult:
        """Fuse a barometer's static pressure [Pa] (sensor_msgs/FluidPressure).

        Its ISA pressure altitude (:mod:`quad_common.atmosphere`) less the map origin's
        (``frame.alt0_m``) measures the height plus the barometer's offset, a state: the first
        reading after initialization fixes the offset (the height stays the GPS's), and the
        GPS height keeps it known. ``variance_pa2`` [Pa^2], None or 0 (unknown) for the
        configured ``baro_sigma_m``. While the estimated height is below
        ``baro_ground_effect_height_m`` a negative innovation (the reading low: rotor wash)
        goes through the ground-effect dead zone first (not fused inside it). Gated at the
        chi-square gate; a run of rejections lasting ``baro_reset_after_s`` fixes the offset
        anew.
        Rejected when ``baro_enabled`` is false."""
        if self.idx_baro < 0:
            return self._reject('barometer', 'barometer disabled (ekf.baro_enabled: false)')
        try:
            t = _ns('t_ns', t_ns)
            z, var, note = self._baro_height(pressure_pa, variance_pa2)
        except ValueError as exc:
            return self._reject('barometer', str(exc))
        if not self._initialized:
            return self._reject('barometer', 'not initialized')
        timed = self._timed('barometer', t)
        if timed is not None:
            return timed
        if not self._baro_bias_known:
            return self._fix_baro_bias(z, var, 'offset initialized from this reading')
        y = z - self._p[2] - self._baro_bias
        self._baro_innovation = y
        y, zone_note = self._ground_effect(y)
        if y is None:  # inside the dead zone: no information, no update (P keeps growing)
            self.stats['barometer'].last_reason = zone_note
            return UpdateResult(False, math.nan, zone_note, 1, by_design=True)
        result = self._gated_update('barometer', np.array([y]), self._H_baro, np.array([[var]]),
                                    zone_note or note)
        if result.accepted:
            self._baro_reject_since = None
            return result
        since = self._baro_reject_since
        if since is None:
            self._baro_reject_since = t
        elif t - since >= self.config.baro_reset_after_s * NS_PER_S:  # a step: take it
            stats = self.stats['barometer']
            stats.rejected -= 1
            stats.resets += 1
            return self._fix_baro_bias(z, var, f'offset reset after {(t - since) / NS_PER_S:.1f}'
                                       f' s of rejections ({result.reason})')
        return result

    def _baro_height(self, pressure_pa: Any, variance_pa2: Any) -> tuple[float, float, str]:
        """(height [m; map z] + offset, its variance [m^2], a note) of a pressure reading;
        ValueError for a pressure no barometer on Earth reads."""
        p = _floats('pressure_pa', (pressure_pa,), 1)[0]
        try:
            altitude = atmosphere.altitude_m(p)
        except ValueError as exc:
            raise ValueError(f'implausible pressure: {exc}') from None
        var = variance_pa2
        if var is None or not isinstance(var, numbers.Real) or not math.isfinite(var) \
                or var <= 0:
            return (altitude - self.frame.alt0_m, self.config.baro_sigma_m ** 2,
                    'variance unknown: configured noise used')
        gradient = atmosphere.pressure_gradient_pa_per_m(altitude)
        return (altitude - self.frame.alt0_m, max(float(var) / gradient ** 2, MIN_VARIANCE),
                '')

    def _ground_effect(self, y: float) -> tuple[float | None, str]:
        """The innovation [m] through the ground-effect dead zone: below
        ``baro_ground_effect_height_m`` a negative one (the reading low: rotor wash) inside
        ``baro_ground_effect_deadzone_m`` is not fused (None), a larger one is reduced by it
        (PX4's dead zone); a positive one is kept."""
        c = self.config
        self._baro_ground_effect = (c.baro_ground_effect_deadzone_m > 0.0
                                    and self._p[2] < c.baro_ground_effect_height_m)
        if not self._baro_ground_effect or y >= 0.0:
            return y, ''
        self._baro_dead_zoned += 1
        note = f'ground effect: innovation {y:+.2f} m through the dead zone'
        return (y + c.baro_ground_effect_deadzone_m if y < -c.baro_ground_effect_deadzone_m
                else None), note

    def _fix_baro_bias(self, z: float, var: float, reason: str) -> UpdateResult:
        """Set the offset from a reading ``z`` [m] of variance ``var`` [m^2]: ``z - p_z``, its
        error the height's and the reading's (``e_b = -e_z - noise``), correlated with every
        state as the height is, negatively."""
        self._baro_bias = z - self._p[2]
        self._baro_bias_known = True
        self._baro_reject_since = None
        self._baro_innovation = 0.0
        i, iz = self.idx_baro, IDX_P + 2
        P = self._kf.P.copy()
        row = -P[iz]
        row[i] = P[iz, iz] + var
        P[i, :] = row
        P[:, i] = row
        self._kf.P = P
        stats = self.stats['barometer']
        stats.accepted += 1
        stats.last_reason = reason
        return UpdateResult(True, math.nan, reason, 1)

    def _update_drag(self) -> None:
        """The averaged body x, y specific force against the drag model."""
        n, span = self._drag_n, self._drag_t
        mean = np.array(self._drag_sum) / n
        self._drag_sum = [0.0, 0.0]
        self._drag_n = 0
        self._drag_t = 0.0
        if span <= 0.0:
            return
        floor = self.config.drag_min_height_m
        if floor > 0.0 and self._p[2] < floor:
            self.stats['drag'].last_reason = (f'not fused below {floor:g} m (on the ground '
                                              'the drag model does not hold)')
            return
        av = self._accel_var
        model = self.config.drag_model_sigma_mps2 ** 2
        R_noise = np.diag([av[0] / span + model, av[1] / span + model])
        R_WB = unit_rotation_matrix(self._q)
        v = np.array(self._v)
        wind = np.array(self._wind)
        predicted = drag_specific_force(R_WB, v, wind, np.array(self._ba), self._drag)
        H = np.zeros((2, self.dim))
        d_v, d_theta, d_wind = drag_jacobian(R_WB, v, wind, self._drag)
        H[:, IDX_V:IDX_V + 3] = d_v
        H[:, IDX_THETA:IDX_THETA + 3] = d_theta
        H[0, IDX_ACCEL_BIAS] = H[1, IDX_ACCEL_BIAS + 1] = 1.0
        H[:, self.idx_wind:self.idx_wind + 2] = d_wind
        self._gated_update('drag', mean - predicted, H, R_noise, '')

    # -- machinery ----------------------------------------------------------------------------
    def _timed(self, sensor: str, t: int) -> UpdateResult | None:
        """None if ``t`` is usable for ``sensor``, else the rejection."""
        last = self._last_t.get(sensor)
        if last is not None and t <= last:
            return self._reject(sensor, f'time went backwards or repeated: {t} ns after '
                                f'{last} ns')
        lag = (t - self._t_ns) / NS_PER_S if self._t_ns is not None else 0.0
        if abs(lag) > self.config.max_measurement_lag_s:
            where = 'behind' if lag < 0 else 'ahead of'
            return self._reject(sensor, f'{abs(lag):.3f} s {where} the filter (last IMU '
                                f'sample), more than {self.config.max_measurement_lag_s:g} s')
        self._last_t[sensor] = t
        return None

    def _reject(self, sensor: str, reason: str, nis: float = math.nan,
                dof: int = 0) -> UpdateResult:
        stats = self.stats[sensor]
        stats.rejected += 1
        stats.last_reason = reason
        if not math.isnan(nis):
            stats.last_nis = nis
        return UpdateResult(False, nis, reason, dof)

    def _gated_update(self, sensor: str, y: np.ndarray, H: np.ndarray, R: np.ndarray,
                      note: str) -> UpdateResult:
        """Gate the residual ``y`` (1-D) by its NIS, then let filterpy update (Joseph form),
        inject the error into the nominal state and reset it."""
        kf = self._kf
        dof = len(y)
        S = H @ kf.P @ H.T + R
        try:
            nis = float(y @ np.linalg.solve(S, y))
        except np.linalg.LinAlgError:
            return self._reject(sensor, 'innovation covariance is singular')
        if not math.isfinite(nis):
            return self._reject(sensor, 'non-finite innovation')
        gate = self._gates[dof]
        if nis > gate:
            return self._reject(sensor, f'gated: NIS {nis:.1f} > {gate:.2f}', nis, dof)
        P_before = kf.P
        kf.x = np.zeros(self.dim)
        kf.update(y, R=R, H=H)
        dx = kf.x
        kf.x = np.zeros(self.dim)
        if dx.shape != (self.dim,) or not np.isfinite(dx).all() \
                or not math.isfinite(float(kf.P.trace())):
            kf.P = P_before
            return self._reject(sensor, 'update gave non-finite values; undone', nis, dof)
        self._inject(dx)
        P = kf.P
        P += P.T
        P *= 0.5
        stats = self.stats[sensor]
        stats.accepted += 1
        stats.last_nis = nis
        stats.nis_sum += nis
        if note:
            stats.last_reason = note
        return UpdateResult(True, nis, note, dof)

    def _inject(self, dx: np.ndarray) -> None:
        """Add the estimated error to the nominal state; reset the attitude error's covariance
        (``G = I + [dtheta / 2]x`` for a map-axes attitude error)."""
        d = dx.tolist()
        p, v, ba, bg = self._p, self._v, self._ba, self._bg
        for i in range(3):
            p[i] += d[IDX_P + i]
            v[i] += d[IDX_V + i]
            ba[i] += d[IDX_ACCEL_BIAS + i]
            bg[i] += d[IDX_GYRO_BIAS + i]
        if self.idx_wind >= 0:
            self._wind[0] += d[self.idx_wind]
            self._wind[1] += d[self.idx_wind + 1]
        if self.idx_baro >= 0:
            self._baro_bias += d[self.idx_baro]
        tx, ty, tz = d[IDX_THETA:IDX_THETA + 3]
        if tx * tx + ty * ty + tz * tz == 0.0:  # the rotation's angle is 0
            return
        # q <- Exp(dtheta) * q (map-axes error: applied on the left)
        qx, qy, qz, qw = quat_multiply_scalars(*quat_exp_scalars(tx, ty, tz), *self._q)
        norm = 1.0 / math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        if qw < 0.0:
            norm = -norm
        self._q = [qx * norm, qy * norm, qz * norm, qw * norm]
        # P <- G P G^T, G the identity but for its attitude block I + [dtheta / 2]x
        hx, hy, hz = 0.5 * tx, 0.5 * ty, 0.5 * tz
        G = np.array(((1.0, -hz, hy), (hz, 1.0, -hx), (-hy, hx, 1.0)))
        P = self._kf.P
        t = slice(IDX_THETA, IDX_THETA + 3)
        P[t, :] = G @ P[t, :]
        P[:, t] = P[:, t] @ G.T

    def _reset_block(self, index: int, value: np.ndarray, cov: np.ndarray) -> None:
        """Set three states (position or velocity) to a measurement: value, its covariance,
        no correlation with the rest."""
        target = self._p if index == IDX_P else self._v
        for i in range(3):
            target[i] = float(value[i])
        P = self._kf.P.copy()
        P[index:index + 3, :] = 0.0
        P[:, index:index + 3] = 0.0
        P[index:index + 3, index:index + 3] = cov
        self._kf.P = P

    def _reset_gps_monitors(self) -> None:
        self._pos_reject_since = None
        self._vel_reject_since = None
        self._drift.clear()
        self._drift_sum = np.zeros(3)
        self._drift_alarm = False


# -- measurement models --------------------------------------------------------------------------
def mag_yaw_residual(R_WB: np.ndarray, field_B: np.ndarray, field_ref_W: np.ndarray) -> float:
    """Yaw residual [rad, (-pi, pi]] of a magnetometer reading ``field_B`` [T; body]: the angle
    from the horizontal direction of the reading rotated into map axes with the estimated
    attitude ``R_WB`` to that of the reference field ``field_ref_W`` [T; map ENU]. Zero when
    the estimate is right and the reading noise-free; ``+d`` when the true heading is ``d``
    to the left (counter-clockwise) of the estimate."""
    m_W = R_WB @ field_B
    return float(wrap_angle(math.atan2(field_ref_W[1], field_ref_W[0])
                            - math.atan2(m_W[1], m_W[0])))


def mag_yaw_jacobian(field_ref_W: np.ndarray) -> tuple[float, float, float]:
    """d residual / d dtheta (3,) for the map-axes attitude error ``R = Exp(dtheta) R_est``:
    ``(-m_U m_E / h^2, -m_U m_N / h^2, 1)`` with ``h`` the horizontal field. The tilt terms are
    those of the tilt compensation with the estimated roll and pitch."""
    m_e, m_n, m_u = (float(v) for v in field_ref_W)
    h2 = m_e * m_e + m_n * m_n
    return -m_u * m_e / h2, -m_u * m_n / h2, 1.0


def drag_specific_force(R_WB: np.ndarray, v_W: np.ndarray, wind_W: np.ndarray,
                        accel_bias: np.ndarray, drag_over_mass: np.ndarray) -> np.ndarray:
    """The accelerometer's body x, y reading [m/s^2] (2,) of a multicopter with thrust along
    body z: ``-(R^T D (v - wind))_xy / m + bias_xy``; ``drag_over_mass`` is ``D / m`` (3, 3)
    [1/s] in map axes (the simulator's linear drag), ``wind_W`` (2,) horizontal."""
    v_rel = np.array([v_W[0] - wind_W[0], v_W[1] - wind_W[1], v_W[2]])
    return -(R_WB.T @ (drag_over_mass @ v_rel))[:2] + accel_bias[:2]


def drag_jacobian(R_WB: np.ndarray, v_W: np.ndarray, wind_W: np.ndarray,
                  drag_over_mass: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Derivatives of :func:`drag_specific_force` with respect to the velocity error (2, 3),
    the map-axes attitude error (2, 3) and the wind error (2, 2) (the bias's is the identity).
    With ``u = D (v - wind) / m``: ``R_true^T u = R^T u + R^T [u]x dtheta``."""
    v_rel = np.array([v_W[0] - wind_W[0], v_W[1] - wind_W[1], v_W[2]])
    u = drag_over_mass @ v_rel
    RtD = R_WB.T @ drag_over_mass
    skew_u = np.array(((0.0, -u[2], u[1]), (u[2], 0.0, -u[0]), (-u[1], u[0], 0.0)))
    return -RtD[:2], -(R_WB.T @ skew_u)[:2], RtD[:2, :2].copy()


# -- helpers -----------------------------------------------------------------------------------
def _ns(name: str, value: object) -> int:
    if type(value) is int:
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f'{name} must be an integer number of nanoseconds, got {value!r}')
    return int(value)


def _floats(name: str, values: Iterable[float], count: int) -> list[float]:
    try:
        out = [float(v) for v in values]
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be {count} numbers, got {values!r}') from None
    if len(out) != count:
        raise ValueError(f'{name} must be {count} numbers, got {len(out)}')
    if not all(math.isfinite(v) for v in out):
        raise ValueError(f'{name} has a non-finite value: {out}')
    return out


def _variances3(value: Any) -> tuple[float, float, float] | None:
    """Three positive finite variances given as such (a sequence of 3), else None."""
    if isinstance(value, tuple | list | np.ndarray) and len(value) == 3 \
            and np.ndim(value) == 1:
        try:
            a, b, c = (float(v) for v in value)
        except (TypeError, ValueError):
            return None
        if a > 0.0 and b > 0.0 and c > 0.0 and math.isfinite(a + b + c):
            return a, b, c
    return None


def _covariance3(value: Any, default: np.ndarray) -> tuple[np.ndarray, str]:
    """A 3x3 covariance from (3, 3), 9 or 3 numbers; the default (and a note) when unknown."""
    unknown = 'covariance unknown: configured noise used'
    if value is None:
        return default, unknown
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        return default, unknown
    if arr.shape == (3,):  # variances: positive ones are a covariance as they are
        if not (np.isfinite(arr).all() and (arr > 0.0).all()):
            return default, unknown
        return np.diag(arr), ''
    if arr.shape == (9,):
        arr = arr.reshape(3, 3)
    if arr.shape != (3, 3) or not np.isfinite(arr).all() or (np.diag(arr) <= 0.0).any():
        return default, unknown
    arr = 0.5 * (arr + arr.T)
    try:
        np.linalg.cholesky(arr)
    except np.linalg.LinAlgError:
        return default, 'covariance not positive definite: configured noise used'
    return arr, ''


def _json_float(value: float) -> float | None:
    return value if math.isfinite(value) else None


__all__ = ['CORE_STATES', 'IDX_ACCEL_BIAS', 'IDX_GYRO_BIAS', 'IDX_P', 'IDX_THETA', 'IDX_V',
           'STATUS_NO_FIX', 'Ekf', 'EkfState', 'GpsUpdateResult', 'SensorStats', 'UpdateResult',
           'drag_jacobian', 'drag_specific_force', 'mag_yaw_jacobian', 'mag_yaw_residual']

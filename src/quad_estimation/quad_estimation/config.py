"""The EKF's configuration, ``config/ekf.yaml`` (ROS-free).

One frozen dataclass, :class:`EkfConfig`, validated in ``__post_init__`` (a bad value raises
ValueError naming the key); :func:`load_ekf_config` reads it from the ROS 2 parameter file in
the layout ``/**: ros__parameters: ekf: {...}``, the same file the ekf node takes with
``--params-file``. Defaults equal the file's: FCND's sensor noise (``config/sensors.yaml``,
../shared/REFERENCE_BARS.md "Estimation") written as noise densities, the simulator's bias
random walks, the WMM2025 field at the FCND map origin. Every field documents its unit.

Noise densities: the simulator (like FCND) gives a standard deviation per sample ``sigma`` at a
rate ``r``; the equivalent white-noise density is ``sigma / sqrt(r)``, so FCND's 0.5 m/s^2 at
500 Hz is 0.02236 m/s^2/sqrt(Hz). The EKF uses densities so that its process noise is right
for any IMU period: the velocity variance added over ``dt`` is ``density^2 * dt``.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass

from quad_common.param_file import load_sections
from quad_common.paths import resolve_config_file

#: The parameter file's name in config/.
EKF_FILE = 'ekf.yaml'
#: Its node key: every node may read it (like config/control.yaml).
EKF_NODE = '/**'
#: The section of the EKF's keys under ``ros__parameters``.
EKF_SECTION = 'ekf'

#: FCND's per-sample sigmas at 500 Hz as densities: sigma * sqrt(0.002 s) (config/sensors.yaml).
_FCND_XY = 0.5 * math.sqrt(0.002)
_FCND_Z = 1.5 * math.sqrt(0.002)

_VECTORS = ('accel_noise_density', 'gyro_noise_density', 'accel_bias_rw', 'gyro_bias_rw',
            'gps_position_sigma_m', 'gps_velocity_sigma_mps', 'mag_field_enu_tesla')
_POSITIVE = ('gravity_mps2', 'mag_noise_tesla', 'baro_sigma_m', 'gate_probability',
             'gps_reset_after_s', 'degraded_after_s', 'max_imu_dt_s', 'max_imu_gap_s',
             'max_measurement_lag_s',
             'init_velocity_sigma_mps', 'init_tilt_sigma_rad', 'init_yaw_sigma_rad',
             'init_accel_bias_sigma_mps2', 'init_gyro_bias_sigma_radps', 'init_wind_sigma_mps',
             'init_baro_bias_sigma_m')
_NON_NEGATIVE = ('wind_rw', 'baro_bias_rw', 'drag_model_sigma_mps2', 'accel_clip_mps2',
                 'clip_velocity_sigma_mps', 'drag_min_height_m')


@dataclass(frozen=True)
class EkfConfig:
    """Noise, gates, timeouts and initial uncertainty of :class:`quad_estimation.ekf.Ekf`.

    Frames: ``map`` ENU, ``base_link`` FLU; vectors are (x, y, z) of the frame named.
    """

    gravity_mps2: float = 9.80665
    """Magnitude of gravity [m/s^2], along -z of map (the simulator's, quad_common.vehicle)."""
    accel_noise_density: tuple[float, float, float] = (_FCND_XY, _FCND_XY, _FCND_Z)
    """Accelerometer white noise per body axis [m/s^2/sqrt(Hz)] (FCND 0.5, 0.5, 1.5 per
    sample at 500 Hz)."""
    gyro_noise_density: tuple[float, float, float] = (_FCND_XY, _FCND_XY, _FCND_XY)
    """Gyro white noise per body axis [rad/s/sqrt(Hz)] (FCND 0.5 rad/s per sample, 500 Hz)."""
    accel_bias_rw: tuple[float, float, float] = (0.006, 0.006, 0.006)
    """Accelerometer bias random walk [m/s^2/sqrt(s)] (the simulator's, ADIS16448 x2)."""
    gyro_bias_rw: tuple[float, float, float] = (3.8785e-5, 3.8785e-5, 3.8785e-5)
    """Gyro bias random walk [rad/s/sqrt(s)] (the simulator's, ADIS16448 x2)."""
    gps_position_sigma_m: tuple[float, float, float] = (0.7, 0.7, 2.0)
    """GPS position noise E, N, U [m], used when a fix's covariance is unknown (FCND)."""
    gps_velocity_sigma_mps: tuple[float, float, float] = (0.1, 0.1, 0.3)
    """GPS velocity noise E, N, U [m/s], used when its covariance is unknown (FCND)."""
    gps_reset_after_s: float = 5.0
    """After GPS positions have been rejected for this long without a break [s], the position
    is reset to the GPS (a genuine step: re-acquisition, a new constellation); shorter runs of
    rejections are glitches and stay rejected."""
    gps_drift_window: int = 20
    """Gated GPS position innovations whose whitened mean is tested for a drift [1] (20 fixes
    at 10 Hz: 2 s); 0 turns drift detection off."""
    mag_field_enu_tesla: tuple[float, float, float] = (5.1626e-6, 22.3769e-6, -41.6127e-6)
    """Earth's field in map axes E, N, U [T] (WMM2025 at the FCND origin; declination 12.99 deg
    east). Must match the site: the yaw reference is its horizontal direction."""
    mag_noise_tesla: float = 2.3e-6
    """Magnetometer white noise per body axis [T], used when a reading's covariance is unknown
    (2.3 uT over the 22.96 uT horizontal field: FCND's 0.1 rad yaw sigma)."""
    mag_field_tolerance: float = 0.3
    """Readings whose magnitude differs from the reference field's by more than this fraction
    are rejected as magnetic disturbances [1]."""
    baro_enabled: bool = False
    """Fuse a barometric altitude (with a bias state); the simulator does not publish one."""
    baro_sigma_m: float = 0.1
    """Barometer white noise [m] (FCND SimBaro), used when a reading's variance is unknown."""
    baro_bias_rw: float = 0.01
    """Random walk of the barometer's offset [m/sqrt(s)] (the simulator's drift_rw)."""
    drag_fusion: bool = True
    """Fuse the multicopter drag model: with thrust along body z, the body x and y specific
    force is the linear drag of the air-relative velocity, so the accelerometer measures the
    velocity and horizontal wind states are added (PX4 EKF2's drag fusion). It is what bounds
    the drift without GPS; it needs the vehicle's mass and drag (quad_common.vehicle)."""
    drag_window_samples: int = 10
    """IMU samples averaged per drag update [1] (10 at 500 Hz: 50 Hz updates)."""
    drag_model_sigma_mps2: float = 0.02
    """Error of the drag model per body axis (rotor drag, unmodelled aerodynamics) [m/s^2],
    added to the averaged accelerometer noise."""
    drag_min_height_m: float = 0.5
    """Drag is fused only while the estimated height is at least this above the map's
    ground plane (z = 0) [m]: on the ground the ground holds the vehicle, not its drag, and
    the model would read the wind as calm (PX4 fuses drag only in the air). 0: at any
    height."""
    wind_rw: float = 0.01
    """Random walk of the horizontal wind [m/s/sqrt(s)]: a steady wind (0.1 m/s in 100 s);
    PX4's EKF2_WIND_NSD default, 0.05, suits gusty air."""
    gate_probability: float = 0.999
    """Chi-square gate of every update: an innovation whose NIS exceeds chi2.ppf(this, dof)
    is rejected [1]."""
    degraded_after_s: float = 5.0
    """Without an accepted GPS position or velocity for this long [s], the horizontal solution
    is flagged degraded (PX4: 5 s without aiding); the covariance keeps growing."""
    accel_clip_mps2: float = 58.8399
    """The accelerometer's full scale [m/s^2] (the simulator's 6 g, config/sensors.yaml): a
    reading at it on any axis was clipped, and the velocity change it lost is unknown (a hard
    touchdown: the ground stops the vehicle within milliseconds), so the velocity covariance
    along each clipped body axis grows by ``clip_velocity_sigma_mps`` squared and the GPS
    velocity is trusted again (PX4's EKF2 raises its process noise on clipping the same
    way). 0: no check."""
    clip_velocity_sigma_mps: float = 1.0
    """Velocity uncertainty added by one clipped accelerometer reading [m/s]: about the
    descent speed a touchdown stops."""
    max_imu_dt_s: float = 0.02
    """Longest IMU interval integrated in one step [s]; a longer gap is bridged in steps of
    this length with the new sample held (and reported)."""
    max_imu_gap_s: float = 1.0
    """An IMU time jump longer than this either way [s] (a dropout, a restarted clock) cannot
    be bridged: the filter restarts and re-initializes from the sensors."""
    max_measurement_lag_s: float = 0.1
    """Measurements more than this away from the filter's time (its last IMU sample) [s] are
    rejected; closer ones are applied at the filter's time."""
    init_imu_samples: int = 50
    """IMU samples averaged for the initial roll and pitch [1] (0.1 s at 500 Hz)."""
    init_velocity_sigma_mps: float = 0.5
    """Initial velocity sigma when the first fix has no velocity [m/s] (the velocity is 0)."""
    init_tilt_sigma_rad: float = 0.05
    """Initial roll and pitch sigma [rad] (from the averaged accelerometer, at rest)."""
    init_yaw_sigma_rad: float = 0.2
    """Initial yaw sigma [rad] (from the magnetometer)."""
    init_accel_bias_sigma_mps2: float = 0.1
    """Initial accelerometer bias sigma per axis [m/s^2] (the estimate starts at 0)."""
    init_gyro_bias_sigma_radps: float = 0.01
    """Initial gyro bias sigma per axis [rad/s] (0.57 deg/s; the estimate starts at 0)."""
    init_wind_sigma_mps: float = 2.0
    """Initial horizontal wind sigma per axis [m/s] (the estimate starts at 0)."""
    init_baro_bias_sigma_m: float = 100.0
    """Initial barometer offset sigma [m]: unknown; the first reading fixes it."""

    def __post_init__(self) -> None:
        for name in _VECTORS:
            value = getattr(self, name)
            if isinstance(value, str | bytes) or not hasattr(value, '__len__') \
                    or len(value) != 3:
                raise ValueError(f'ekf.{name} must be a list of 3 numbers, got {value!r}')
            numbers = tuple(float(v) for v in value)
            if not all(math.isfinite(v) for v in numbers):
                raise ValueError(f'ekf.{name} must be finite, got {value!r}')
            if name != 'mag_field_enu_tesla' and not all(v > 0.0 for v in numbers):
                raise ValueError(f'ekf.{name} must be > 0, got {value!r}')
            object.__setattr__(self, name, numbers)
        for name in _POSITIVE + _NON_NEGATIVE + ('mag_field_tolerance',):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int | float) \
                    or not math.isfinite(value):
                raise ValueError(f'ekf.{name} must be a finite number, got {value!r}')
            if name in _POSITIVE and not value > 0.0:
                raise ValueError(f'ekf.{name} must be > 0, got {value!r}')
            if name not in _POSITIVE and value < 0.0:
                raise ValueError(f'ekf.{name} must be >= 0, got {value!r}')
            object.__setattr__(self, name, float(value))
        if not self.gate_probability < 1.0:
            raise ValueError(f'ekf.gate_probability must be in (0, 1), got '
                             f'{self.gate_probability!r}')
        if not self.max_imu_gap_s >= self.max_imu_dt_s:
            raise ValueError(f'ekf.max_imu_gap_s ({self.max_imu_gap_s!r}) must be >= '
                             f'max_imu_dt_s ({self.max_imu_dt_s!r})')
        if not 0.0 < self.mag_field_tolerance < 1.0:
            raise ValueError(f'ekf.mag_field_tolerance must be in (0, 1), got '
                             f'{self.mag_field_tolerance!r}')
        for name, lowest in (('gps_drift_window', 0), ('drag_window_samples', 1),
                             ('init_imu_samples', 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < lowest:
                raise ValueError(f'ekf.{name} must be an integer >= {lowest}, got {value!r}')
        for name in ('baro_enabled', 'drag_fusion'):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f'ekf.{name} must be true or false, got '
                                 f'{getattr(self, name)!r}')
        east, north, _ = self.mag_field_enu_tesla
        if math.hypot(east, north) <= 0.0:
            raise ValueError('ekf.mag_field_enu_tesla must have a horizontal component (yaw is '
                             f'undefined without one), got {self.mag_field_enu_tesla!r}')

    def to_mapping(self) -> dict[str, object]:
        """The keys and values (lists for vectors), as in the parameter file."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


def load_ekf_config(path: str | os.PathLike[str] | None = None) -> EkfConfig:
    """Read ``path`` (default: the installed ``config/ekf.yaml``); FileNotFoundError, or
    ValueError naming the file and the key."""
    where = path if path is not None else resolve_config_file(EKF_FILE)
    return load_sections(where, EKF_NODE, {EKF_SECTION: EkfConfig})[EKF_SECTION]

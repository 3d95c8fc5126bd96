"""The EKF's configuration, ``config/ekf.yaml`` (ROS-free).

One frozen dataclass, :class:`EkfConfig`, validated in ``__post_init__`` (a bad value raises
ValueError naming the key); :func:`load_ekf_config` reads it from the ROS 2 parameter file in
the layout ``/**: ros__parameters: ekf: {...}``, the same file the ekf node takes with
``--params-file``. Defaults equal the file's, which are the simulator's (``config/sensors.yaml``):
the sensor noise Udacity's FCND estimation project publishes (udacity/FCND-Estimation-CPP,
``config/SimulatedSensors.txt``: accelerometer 0.5, 0.5, 1.5 m/s^2 and gyro 0.5 rad/s per
sample at 500 Hz, GPS position 0.7, 0.7, 2.0 m and velocity 0.1, 0.1, 0.3 m/s, magnetometer yaw
0.1 rad, barometer 0.1 m), written as noise densities; the bias random walks of the ADIS16448
datasheet doubled, as rotors_simulator's and PX4's Gazebo IMU plugin (``gazebo_imu_plugin.h``)
use them (accelerometer 2 x 3.0e-3 m/s^2/sqrt(s), gyro 2 x 4 deg/h/sqrt(h) = 3.8785e-5
rad/s/sqrt(s)); the WMM2025 field at the FCND map origin. Every field documents its unit.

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

from quad_common.config_field import config_field, require, validate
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


@dataclass(frozen=True)
class EkfConfig:
    """Noise, gates, timeouts and initial uncertainty of :class:`quad_estimation.ekf.Ekf`.

    Frames: ``map`` ENU, ``base_link`` FLU; vectors are (x, y, z) of the frame named.
    """

    gravity_mps2: float = config_field(
        9.80665, 'm/s^2', "magnitude of gravity, along -z of map (the simulator's, "
        'quad_common.vehicle)', gt=0.0)
    accel_noise_density: tuple[float, float, float] = config_field(
        (_FCND_XY, _FCND_XY, _FCND_Z), 'm/s^2/sqrt(Hz)', 'accelerometer white noise per body '
        'axis (FCND 0.5, 0.5, 1.5 per sample at 500 Hz)', gt=0.0)
    gyro_noise_density: tuple[float, float, float] = config_field(
        (_FCND_XY, _FCND_XY, _FCND_XY), 'rad/s/sqrt(Hz)', 'gyro white noise per body axis (FCND '
        '0.5 rad/s per sample, 500 Hz)', gt=0.0)
    accel_bias_rw: tuple[float, float, float] = config_field(
        (0.006, 0.006, 0.006), 'm/s^2/sqrt(s)', 'accelerometer bias random walk (the '
        "simulator's, ADIS16448 x2)", gt=0.0)
    gyro_bias_rw: tuple[float, float, float] = config_field(
        (3.8785e-5, 3.8785e-5, 3.8785e-5), 'rad/s/sqrt(s)', 'gyro bias random walk (the '
        "simulator's, ADIS16448 x2)", gt=0.0)
    gps_position_sigma_m: tuple[float, float, float] = config_field(
        (0.7, 0.7, 2.0), 'm', "GPS position noise E, N, U, used when a fix's covariance is "
        'unknown (FCND)', gt=0.0)
    gps_velocity_sigma_mps: tuple[float, float, float] = config_field(
        (0.1, 0.1, 0.3), 'm/s', 'GPS velocity noise E, N, U, used when its covariance is unknown '
        '(FCND)', gt=0.0)
    gps_reset_after_s: float = config_field(
        5.0, 's', 'after GPS positions have been rejected for this long without a break, the '
        'position is reset to the GPS (a genuine step: re-acquisition, a new constellation); '
        'shorter runs of rejections are glitches and stay rejected', gt=0.0)
    gps_drift_window: int = config_field(
        20, '1', 'gated GPS position innovations whose whitened mean is tested for a drift (20 '
        'fixes at 10 Hz: 2 s); 0 turns drift detection off', integer=True, ge=0)
    mag_field_enu_tesla: tuple[float, float, float] = config_field(
        (5.1626e-6, 22.3769e-6, -41.6127e-6), 'T', "Earth's field in map axes E, N, U (WMM2025 "
        'at the FCND origin; declination 12.99 deg east). Must match the site: the yaw reference '
        'is its horizontal direction')
    mag_noise_tesla: float = config_field(
        2.3e-6, 'T', "magnetometer white noise per body axis, used when a reading's covariance "
        "is unknown (2.3 uT over the 22.96 uT horizontal field: FCND's 0.1 rad yaw sigma)", gt=0.0)
    mag_field_tolerance: float = config_field(
        0.3, '1', "readings whose magnitude differs from the reference field's by more than this "
        'fraction are rejected as magnetic disturbances', gt=0.0, lt=1.0)
    baro_enabled: bool = config_field(
        True, doc='fuse the barometer (sensor_msgs/FluidPressure): its ISA pressure altitude is '
        "the height plus an offset, a state that the GPS height pins down (PX4's EKF2 estimates "
        'its baro bias against GNSS height the same way); without GPS it holds the height')
    baro_sigma_m: float = config_field(
        0.1, 'm', "barometer white noise as altitude (FCND SimBaro), used when a reading's "
        'variance is unknown (0)', gt=0.0)
    baro_bias_rw: float = config_field(
        0.01, 'm/sqrt(s)', "random walk of the barometer's offset (the simulator's drift_rw)",
        ge=0.0)
    baro_reset_after_s: float = config_field(
        5.0, 's', 'after barometer readings have been rejected for this long without a break, '
        'the offset is fixed anew from the reading (a step in the pressure), as a lasting run '
        'of rejected GPS fixes resets the position', gt=0.0)
    baro_ground_effect_deadzone_m: float = config_field(
        1.0, 'm', 'rotor wash striking the ground raises the pressure under the vehicle, so near '
        "the ground a thrusting vehicle's barometer reads low (the simulator's: 0.5 m on the "
        'ground at hover thrust, in proportion to it): below baro_ground_effect_height_m a '
        'negative innovation inside this dead zone is not fused and a larger one is reduced by '
        'it; a positive one is fused (PX4 EKF2_GND_EFF_DZ, 4 m by default: the dip its logs '
        'show plus 10 %; PX4 fuses 0 inside it, which shrinks the covariance while the reading '
        'says nothing, and then gates the readings that would correct a sinking estimate). '
        '0: off', ge=0.0)
    baro_ground_effect_height_m: float = config_field(
        1.5, 'm', "the dead zone applies while the estimated height above the map's ground plane "
        "(z = 0) is below this: the simulator's effect fades out at 1 m, plus 0.5 m for the "
        "estimate's own error (PX4 EKF2_GND_MAX_HGT, 0.5 m above a range-finder terrain "
        'estimate; PX4 applies it only while its land detector says a vehicle in the air takes '
        'off or lands, which this filter, taking only sensors, cannot know)', ge=0.0)
    drag_fusion: bool = config_field(
        True, doc='fuse the multicopter drag model: with thrust along body z, the body x and y '
        'specific force is the linear drag of the air-relative velocity, so the accelerometer '
        "measures the velocity and horizontal wind states are added (PX4 EKF2's drag fusion). It "
        "is what bounds the drift without GPS; it needs the vehicle's mass and drag "
        '(quad_common.vehicle)')
    drag_window_samples: int = config_field(
        5, '1', 'IMU samples averaged per drag update (5 at 250 Hz: 50 Hz updates)',
        integer=True, ge=1)
    drag_model_sigma_mps2: float = config_field(
        0.02, 'm/s^2', 'error of the drag model per body axis (rotor drag, unmodelled '
        'aerodynamics), added to the averaged accelerometer noise', ge=0.0)
    drag_min_height_m: float = config_field(
        0.5, 'm', 'drag is fused only while the estimated height is at least this above the '
        "map's ground plane (z = 0): on the ground the ground holds the vehicle, not its drag, "
        'and the model would read the wind as calm (PX4 fuses drag only in the air). 0: at any '
        'height', ge=0.0)
    wind_rw: float = config_field(
        0.01, 'm/s/sqrt(s)', 'random walk of the horizontal wind: a steady wind (0.1 m/s in 100 '
        "s); PX4's EKF2_WIND_NSD default, 0.05, suits gusty air", ge=0.0)
    gate_probability: float = config_field(
        0.999, '1', 'chi-square gate of every update: an innovation whose NIS exceeds '
        'chi2.ppf(this, dof) is rejected', gt=0.0, lt=1.0)
    degraded_after_s: float = config_field(
        5.0, 's', 'without an accepted GPS position or velocity for this long, the horizontal '
        'solution is flagged degraded (PX4: 5 s without aiding); the covariance keeps growing',
        gt=0.0)
    accel_clip_mps2: float = config_field(
        58.8399, 'm/s^2', "the accelerometer's full scale (the simulator's 6 g, "
        'config/sensors.yaml): a reading at it on any axis was clipped, and the velocity change '
        'it lost is unknown (a hard touchdown: the ground stops the vehicle within '
        'milliseconds), so the velocity covariance along each clipped body axis grows by '
        "clip_velocity_sigma_mps squared and the GPS velocity is trusted again (PX4's EKF2 "
        'raises its process noise on clipping the same way). 0: no check', ge=0.0)
    clip_velocity_sigma_mps: float = config_field(
        1.0, 'm/s', 'velocity uncertainty added by one clipped accelerometer reading: about the '
        'descent speed a touchdown stops', ge=0.0)
    max_imu_dt_s: float = config_field(
        0.02, 's', 'longest IMU interval integrated in one step; a longer gap is bridged in '
        'steps of this length with the new sample held (and reported)', gt=0.0)
    max_imu_gap_s: float = config_field(
        1.0, 's', 'an IMU time jump longer than this either way (a dropout, a restarted clock) '
        'cannot be bridged: the filter restarts and re-initializes from the sensors', gt=0.0)
    max_measurement_lag_s: float = config_field(
        0.1, 's', "measurements more than this away from the filter's time (its last IMU sample) "
        "are rejected; closer ones are applied at the filter's time", gt=0.0)
    init_imu_samples: int = config_field(
        25, '1', 'IMU samples averaged for the initial roll and pitch (0.1 s at 250 Hz)',
        integer=True, ge=1)
    init_velocity_sigma_mps: float = config_field(
        0.5, 'm/s', 'initial velocity sigma when the first fix has no velocity (the velocity is '
        '0)', gt=0.0)
    init_tilt_sigma_rad: float = config_field(
        0.05, 'rad', 'initial roll and pitch sigma (from the averaged accelerometer, at rest)',
        gt=0.0)
    init_yaw_sigma_rad: float = config_field(
        0.2, 'rad', 'initial yaw sigma (from the magnetometer)', gt=0.0)
    init_accel_bias_sigma_mps2: float = config_field(
        0.1, 'm/s^2', 'initial accelerometer bias sigma per axis (the estimate starts at 0)',
        gt=0.0)
    init_gyro_bias_sigma_radps: float = config_field(
        0.01, 'rad/s', 'initial gyro bias sigma per axis (0.57 deg/s; the estimate starts at 0)',
        gt=0.0)
    init_wind_sigma_mps: float = config_field(
        2.0, 'm/s', 'initial horizontal wind sigma per axis (the estimate starts at 0)', gt=0.0)
    init_baro_bias_sigma_m: float = config_field(
        100.0, 'm', 'initial barometer offset sigma: unknown; the first reading fixes it', gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'max_imu_gap_s', self.max_imu_gap_s >= self.max_imu_dt_s,
                f'>= max_imu_dt_s ({self.max_imu_dt_s!r}) [s]')
        east, north, _ = self.mag_field_enu_tesla
        require(self, 'mag_field_enu_tesla', math.hypot(east, north) > 0.0,
                'a field with a horizontal component (yaw is undefined without one) [T]')

    def to_mapping(self) -> dict[str, object]:
        """The keys and values (lists for vectors), as in the parameter file."""
        return {f.name: (list(v) if isinstance(v := getattr(self, f.name), tuple) else v)
                for f in dataclasses.fields(self)}


def load_ekf_config(path: str | os.PathLike[str] | None = None) -> EkfConfig:
    """Read ``path`` (default: the installed ``config/ekf.yaml``); FileNotFoundError, or
    ValueError naming the file and the key."""
    where = path if path is not None else resolve_config_file(EKF_FILE)
    return load_sections(where, EKF_NODE, {EKF_SECTION: EkfConfig})[EKF_SECTION]

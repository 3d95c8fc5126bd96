"""Seeded, time-explicit sensor models of the simulator, ROS-free: IMU, GPS, magnetometer, baro.

Every model takes its frozen config and an ``np.random.Generator`` (``np.random.default_rng``)
and is sampled with the simulated time ``t_s`` [s] passed in; times must not decrease. Each
sample draws a fixed number of normals, so a seed and a sequence of calls give identical output.
Frames follow REP 103/105: world ``map`` is ENU, body ``base_link`` is FLU, quaternions are
``(x, y, z, w)`` body-to-world ``q_WB``, units SI (the magnetic field in tesla).

Defaults are FCND's (udacity/FCND-Estimation-CPP ``config/SimulatedSensors.txt``; students'
measured 0.7 m and 0.51 m/s^2 confirm them; docs/references.md, "FCND vehicle and sensors"): IMU
500 Hz, accelerometer sigma 0.5, 0.5, 1.5 m/s^2, gyro sigma 0.5 rad/s (here at 250 Hz with the same
noise densities), clipping at 6 g; GPS 10 Hz, position sigma 0.7, 0.7, 2.0 m, velocity sigma 0.1,
0.1, 0.3 m/s; magnetometer 100 Hz, yaw sigma 0.1 rad; barometer 100 Hz, sigma 0.1 m. FCND has no
accelerometer bias and a gyro walk of unstated unit, so the bias random walks here are the
ADIS16448 values (twice the datasheet's) that rotors_simulator and PX4's Gazebo IMU plugin use. The
Earth field is WMM2025 at FCND's map origin (see :class:`MagnetometerConfig`).

:class:`SensorSchedule` says which sensors are due at a simulated time in integer nanoseconds;
:func:`load_sensor_config` reads ``config/sensors.yaml`` (``sim: ros__parameters: ...``).
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Any

import numpy as np
import yaml

from quad_common import atmosphere
from quad_common.config_field import (
    ConfigError,
    config_field,
    description,
    require,
    validate,
)
from quad_common.geodesy import LocalFrame
from quad_common.rotations import rotate_inverse, rotation_matrix

#: Standard gravity [m/s^2] (CGPM 1901, ISO 80000-3): the "g" of the accelerometer's range.
STANDARD_GRAVITY_MPS2 = 9.80665
#: Nanoseconds per second.
NS_PER_S = 1_000_000_000
#: Largest accepted magnetic field or field noise [T]: Earth's field is 22-67 uT, so a larger
#: value is almost surely given in microtesla or gauss by mistake.
MAX_FIELD_T = 1.0e-3
#: Samples' worth of standard normals the IMU and the magnetometer draw per numpy call.
NORMAL_BLOCK_SAMPLES = 100


#: A bad sensor configuration value (``key`` names the field or parameter): the common
#: :class:`quad_common.config_field.ConfigError`, which every sensor config raises.
SensorConfigError = ConfigError


class SensorConfigFileNotFoundError(SensorConfigError, FileNotFoundError):
    """The sensor parameter file does not exist."""


# --- config fields --------------------------------------------------------------------------

def _param(default: float | tuple[float, ...], unit: str, doc: str, *, lower: float | None = 0.0,
           strict: bool = False, upper: float | None = None) -> Any:
    """A sensor config field: every element at least ``lower`` (``strict``: above it; None: no
    lower bound) and at most ``upper``."""
    return config_field(default, unit, doc, ge=None if strict else lower,
                        gt=lower if strict else None, le=upper)


#: FCND's per-sample IMU sigmas (0.5, 0.5, 1.5 at 500 Hz) at 250 Hz with the same noise
#: density (sigma / sqrt(rate)): an integrating IMU's 4 ms mean has sqrt(2) less noise.
_FCND_250_XY = round(0.5 * math.sqrt(250.0 / 500.0), 6)
_FCND_250_Z = round(1.5 * math.sqrt(250.0 / 500.0), 6)


def _rate_field(default: float, doc: str) -> Any:
    return _param(default, 'Hz', doc, strict=True)


@dataclass(frozen=True)
class ImuConfig:
    """IMU noise model; vectors are per body axis (x forward, y left, z up: FLU)."""

    rate_hz: float = _rate_field(250.0, 'sample rate (the control period: PX4 SITL lockstep)')
    accel_sigma: tuple[float, float, float] = _param(
        (_FCND_250_XY, _FCND_250_XY, _FCND_250_Z), 'm/s^2',
        'accelerometer white noise, standard deviation per sample at rate_hz (FCND: 0.5, 0.5, '
        '1.5 per sample at 500 Hz, the same density at 250 Hz)')
    gyro_sigma: tuple[float, float, float] = _param(
        (_FCND_250_XY, _FCND_250_XY, _FCND_250_XY), 'rad/s',
        'gyro white noise, standard deviation per sample at rate_hz (FCND: 0.5 per sample at '
        '500 Hz, the same density at 250 Hz)')
    accel_bias_rw: tuple[float, float, float] = _param(
        (0.006, 0.006, 0.006), 'm/s^2/sqrt(s)',
        'accelerometer bias random walk (ADIS16448 x2, rotors_simulator / PX4 SITL)')
    gyro_bias_rw: tuple[float, float, float] = _param(
        (3.8785e-5, 3.8785e-5, 3.8785e-5), 'rad/s/sqrt(s)',
        'gyro bias random walk, 2 x 4 deg/h/sqrt(h) (ADIS16448 x2, rotors_simulator)')
    accel_bias_init: tuple[float, float, float] = _param(
        (0.0, 0.0, 0.0), 'm/s^2', 'accelerometer bias at the first sample', lower=None)
    gyro_bias_init: tuple[float, float, float] = _param(
        (0.0, 0.0, 0.0), 'rad/s', 'gyro bias at the first sample', lower=None)
    accel_range_mps2: float = _param(
        6.0 * STANDARD_GRAVITY_MPS2, 'm/s^2',
        'accelerometer full scale per axis: outputs clip at +-range (6 g, FCND)', strict=True)
    gyro_range_radps: float = _param(
        math.radians(2000.0), 'rad/s',
        'gyro full scale per axis (2000 deg/s, the MPU-6000/ICM-20602 largest range)',
        strict=True)

    def __post_init__(self) -> None:
        validate(self)


@dataclass(frozen=True)
class GpsConfig:
    """GPS noise model; vectors are along the ``map`` axes east, north, up."""

    rate_hz: float = _rate_field(10.0, 'fix rate (FCND SimGPS dt 0.1 s)')
    position_sigma_enu: tuple[float, float, float] = _param(
        (0.7, 0.7, 2.0), 'm', 'white position noise, standard deviation per fix (FCND)')
    velocity_sigma_enu: tuple[float, float, float] = _param(
        (0.1, 0.1, 0.3), 'm/s', 'white velocity noise, standard deviation per fix (FCND)')
    correlated_sigma_enu: tuple[float, float, float] = _param(
        (0.0, 0.0, 0.0), 'm',
        'stationary standard deviation of a first-order Gauss-Markov position error added to '
        'the white noise (0: off)')
    correlation_time_s: float = _param(
        60.0, 's', 'correlation time of that Gauss-Markov error', strict=True)

    def __post_init__(self) -> None:
        validate(self)


#: Earth's field at FCND's map origin (37.792480 N, 122.397450 W, 0 m), WMM2025 at 2025.0
#: (NOAA/BGS World Magnetic Model, evaluated with pygeomag 1.1.0): north 22376.9 nT, east
#: 5162.6 nT, down 41612.7 nT; declination 12.99 deg east, inclination 61.11 deg, horizontal
#: 22964.7 nT, total 47528.9 nT. As ENU [T]: (east, north, -down).
SAN_FRANCISCO_FIELD_ENU_T = (5.1626e-6, 22.3769e-6, -41.6127e-6)
#: Magnetometer noise per axis [T]: yaw from the level horizontal field then has a standard
#: deviation of sigma / H = 2.3 / 22.96 = 0.100 rad (FCND SimMag Std 0.1 rad; 0.1007 rad by Monte
#: Carlo, the atan2 of a noisy vector being slightly wider than the small-angle value).
DEFAULT_MAG_NOISE_T = 2.3e-6


@dataclass(frozen=True)
class MagnetometerConfig:
    """Magnetometer model: a constant Earth field in ``map`` (ENU) seen from the body, noise."""

    rate_hz: float = _rate_field(100.0, 'sample rate (FCND SimMag dt 0.01 s)')
    field_enu_tesla: tuple[float, float, float] = _param(
        SAN_FRANCISCO_FIELD_ENU_T, 'T',
        'Earth field in map axes (east, north, up); default WMM2025 at the FCND origin',
        lower=-MAX_FIELD_T, upper=MAX_FIELD_T)
    noise_sigma_tesla: tuple[float, float, float] = _param(
        (DEFAULT_MAG_NOISE_T,) * 3, 'T',
        'white noise per body axis, standard deviation per sample (level yaw sigma ~0.1 rad)',
        upper=MAX_FIELD_T)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'field_enu_tesla',
                math.hypot(self.field_enu_tesla[0], self.field_enu_tesla[1]) > 0.0,
                'a field with a horizontal component (yaw is undefined without one)')


@dataclass(frozen=True)
class BarometerConfig:
    """Barometer model: the ISA pressure of the true altitude plus errors given as altitude
    (white noise, a drifting offset, rotor wash near the ground); see :class:`BarometerModel`."""

    rate_hz: float = _rate_field(100.0, 'sample rate (FCND SimBaro dt 0.01 s)')
    altitude_sigma_m: float = _param(
        0.1, 'm', 'white altitude noise, standard deviation per sample (FCND SimBaro Std 0.1; '
        '1.2 Pa near sea level)')
    drift_rw: float = _param(
        0.01, 'm/sqrt(s)',
        'random walk of the altitude offset: 0.6 m (1 sigma) after an hour, the order of the '
        'pressure change of settled weather (0.1 hPa/h, about 0.8 m/h)')
    drift_init_m: float = _param(0.0, 'm', 'altitude offset at the first sample', lower=None)
    ground_effect_m: float = _param(
        0.5, 'm', 'rotor wash under the vehicle on the ground: the pressure rise, as altitude, '
        'read at the ground with the rotors at hover thrust (the reading is that much low); it '
        'grows with the thrust and fades with height (0: off)')
    ground_effect_height_m: float = _param(
        1.0, 'm', 'height above the ground (z = 0) at which the ground effect has faded out',
        strict=True)

    def __post_init__(self) -> None:
        validate(self)


#: The sections of the sensor parameters, by name (the keys under ``ros__parameters``).
SECTIONS: dict[str, type] = {
    'imu': ImuConfig,
    'gps': GpsConfig,
    'magnetometer': MagnetometerConfig,
    'barometer': BarometerConfig,
}


@dataclass(frozen=True)
class SensorConfig:
    """The four sensor configs together, as read from ``config/sensors.yaml``."""

    imu: ImuConfig = config_field(doc='the IMU', config=ImuConfig, default_factory=ImuConfig)
    gps: GpsConfig = config_field(doc='the GPS receiver', config=GpsConfig,
                                  default_factory=GpsConfig)
    magnetometer: MagnetometerConfig = config_field(doc='the magnetometer',
                                                    config=MagnetometerConfig,
                                                    default_factory=MagnetometerConfig)
    barometer: BarometerConfig = config_field(doc='the barometer', config=BarometerConfig,
                                              default_factory=BarometerConfig)

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_mapping(cls, params: Mapping[str, Any], source: str = 'parameters'
                     ) -> SensorConfig:
        """Build from ``{section: {key: value}}``, dotted ``{'imu.rate_hz': value}``, or both.

        The dotted form is what a ROS node gets from declared parameters. Missing keys keep
        their defaults; unknown sections or keys and bad values raise :class:`SensorConfigError`
        whose message starts with ``source`` and the key (``imu.accel_sigma``).
        """
        if not isinstance(params, Mapping):
            raise SensorConfigError(f'{source}: expected a mapping of sensor sections, got '
                                    f'{type(params).__name__}')
        nested: dict[str, dict[str, Any]] = {name: {} for name in SECTIONS}
        for key, value in params.items():
            section, dot, rest = str(key).partition('.')
            if section not in SECTIONS:
                raise SensorConfigError(f'{source}: unknown key {str(key)!r}; the sections are '
                                        + ', '.join(SECTIONS), str(key))
            if dot:
                entries = {rest: value}
            elif isinstance(value, Mapping):
                entries = dict(value)
            else:
                raise SensorConfigError(f'{source}: {section} must be a mapping of parameters, '
                                        f'got {value!r}', section)
            for name, item in entries.items():
                if str(name) in nested[section]:
                    raise SensorConfigError(f'{source}: {section}.{name} is given twice',
                                            f'{section}.{name}')
                nested[section][str(name)] = item
        built = {}
        for section, entries in nested.items():
            config_cls = SECTIONS[section]
            known = [spec.name for spec in dataclasses.fields(config_cls)]
            for name in entries:
                if name not in known:
                    raise SensorConfigError(f'{source}: unknown key {section}.{name}; '
                                            f'{section} has ' + ', '.join(known),
                                            f'{section}.{name}')
            try:
                built[section] = config_cls(**entries)
            except SensorConfigError as error:
                raise SensorConfigError(f'{source}: {section}.{error.key}: {error}',
                                        f'{section}.{error.key}') from None
        return cls(**built)

    def to_mapping(self) -> dict[str, dict[str, float | list[float]]]:
        """The nested ``{section: {key: value}}`` form (floats and lists of floats)."""
        out: dict[str, dict[str, float | list[float]]] = {}
        for section in SECTIONS:
            config = getattr(self, section)
            out[section] = {
                spec.name: (list(getattr(config, spec.name)) if spec.metadata['kind'] == 'vector'
                            else getattr(config, spec.name))
                for spec in dataclasses.fields(config)}
        return out

    def rates_hz(self) -> dict[str, float]:
        """Each sensor's rate [Hz], by section name (the input of :class:`SensorSchedule`)."""
        return {section: getattr(self, section).rate_hz for section in SECTIONS}


def parameter_descriptions() -> dict[str, str]:
    """``{'imu.rate_hz': 'sample rate ... [Hz]', ...}``: a description per dotted parameter."""
    return {f'{section}.{spec.name}': description(spec)
            for section, cls in SECTIONS.items() for spec in dataclasses.fields(cls)}


def load_sensor_config(path: str | os.PathLike[str], node_name: str = 'sim') -> SensorConfig:
    """Read a ROS 2 parameter file ``{node_name: {ros__parameters: {imu: {...}, ...}}}``.

    Raises :class:`SensorConfigError` (a ValueError) naming the file and the key for unknown
    keys, a wrong layout or bad values; :class:`SensorConfigFileNotFoundError` for a missing file.
    """
    where = os.fspath(path)
    try:
        with open(where, encoding='utf-8') as stream:
            document = yaml.safe_load(stream)
    except FileNotFoundError:
        raise SensorConfigFileNotFoundError(f'{where}: sensor parameter file not found') from None
    except yaml.YAMLError as error:
        raise SensorConfigError(f'{where}: not valid YAML: {error}') from None
    if not isinstance(document, Mapping) or node_name not in document:
        raise SensorConfigError(f'{where}: expected a top-level key {node_name!r} (the node '
                                'name) holding ros__parameters', node_name)
    for key in document:
        if key != node_name:
            raise SensorConfigError(f'{where}: unknown top-level key {key!r}; only '
                                    f'{node_name!r} is read', str(key))
    node = document[node_name]
    if not isinstance(node, Mapping) or 'ros__parameters' not in node:
        raise SensorConfigError(f'{where}: {node_name} must hold ros__parameters', node_name)
    for key in node:
        if key != 'ros__parameters':
            raise SensorConfigError(f'{where}: unknown key {node_name}.{key}; expected '
                                    'ros__parameters', f'{node_name}.{key}')
    params = node['ros__parameters']
    if params is None:
        params = {}
    return SensorConfig.from_mapping(params, source=where)


# --- rotations --------------------------------------------------------------------------------

def yaw_from_field(field_B: Iterable[float] | np.ndarray,
                   field_W: Iterable[float] | np.ndarray,
                   roll_rad: float | np.ndarray = 0.0,
                   pitch_rad: float | np.ndarray = 0.0) -> np.ndarray:
    """Yaw [rad, in [-pi, pi]] from a measured field [T; base_link], tilt-compensated.

    ``field_W`` is the reference field [T; map ENU]; ``roll_rad``/``pitch_rad`` are the ZYX roll
    and pitch (zero: level). The measured field is rotated back to the yaw-only frame,
    ``Ry(pitch) Rx(roll) field_B``, and the yaw is the angle that carries the reference field's
    horizontal direction onto it. Exact for a noise-free field and the true roll and pitch.
    ``field_B`` may hold many samples, shape (..., 3); the result has shape (...).
    """
    m = np.asarray(field_B, dtype=float)
    if m.shape[-1:] != (3,):
        raise ValueError(f'field_B must have shape (..., 3), got {m.shape}')
    ref = np.asarray(field_W, dtype=float)
    sr, cr = np.sin(roll_rad), np.cos(roll_rad)
    sp, cp = np.sin(pitch_rad), np.cos(pitch_rad)
    y1 = cr * m[..., 1] - sr * m[..., 2]
    z1 = sr * m[..., 1] + cr * m[..., 2]
    x_h = cp * m[..., 0] + sp * z1
    yaw = math.atan2(ref[1], ref[0]) - np.arctan2(y1, x_h)
    return np.arctan2(np.sin(yaw), np.cos(yaw))


# --- models -----------------------------------------------------------------------------------

class _Clock:
    """The last sample time of a model; rejects non-finite and decreasing times."""

    def __init__(self, owner: str) -> None:
        self._owner = owner
        self.last_s: float | None = None

    def advance(self, t_s: float) -> float:
        """Return the time elapsed since the previous sample [s] (0 for the first)."""
        t = float(t_s)
        if not math.isfinite(t):
            raise ValueError(f'{self._owner}.sample: t_s must be finite, got {t_s!r}')
        if self.last_s is None:
            self.last_s = t
            return 0.0
        if t < self.last_s:
            raise ValueError(f'{self._owner}.sample: time went backwards, {t!r} s after '
                             f'{self.last_s!r} s')
        dt, self.last_s = t - self.last_s, t
        return dt


def _floats3(owner: str, name: str, value: Iterable[float] | np.ndarray
             ) -> tuple[float, float, float]:
    """``value`` as three finite floats, or ValueError naming the model and ``name``."""
    items: Any = value
    if isinstance(value, np.ndarray):
        items = value.tolist() if value.shape == (3,) else ()
    elif isinstance(value, str | bytes):
        items = ()
    try:
        x, y, z = items
        x, y, z = float(x), float(y), float(z)
    except (TypeError, ValueError):
        x = y = z = math.nan
    if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z)):
        raise ValueError(f'{owner}.sample: {name} must be 3 finite numbers, got {value!r}')
    return x, y, z


def _vector3(owner: str, name: str, value: Iterable[float] | np.ndarray) -> np.ndarray:
    return np.array(_floats3(owner, name, value))


class _Normals:
    """The standard normals of a generator, drawn ``block`` per numpy call: ``take(n)`` gives
    the next n of the stream, the very values ``rng.standard_normal(n)`` would have drawn (the
    generator draws them one after another however many a call asks for); the generator itself
    runs up to a block ahead."""

    def __init__(self, rng: np.random.Generator, block: int) -> None:
        self._rng = rng
        self._block = block
        self._buffer: list[float] = []
        self._next = 0

    def take(self, n: int) -> list[float]:
        """The next ``n`` normals (n <= block)."""
        i = self._next
        if i + n > len(self._buffer):
            self._buffer = self._buffer[i:] + self._rng.standard_normal(self._block).tolist()
            i = 0
        self._next = i + n
        return self._buffer[i:i + n]


@dataclass(frozen=True, eq=False)
class ImuSample:
    """One IMU reading, body frame ``base_link`` (FLU)."""

    accel_B: np.ndarray
    """Measured specific force [m/s^2], (3,): truth + bias + noise, clipped at the range."""
    gyro_B: np.ndarray
    """Measured body rates [rad/s], (3,)."""
    accel_bias: np.ndarray
    """The accelerometer bias in this reading [m/s^2], (3,)."""
    gyro_bias: np.ndarray
    """The gyro bias in this reading [rad/s], (3,)."""
    clipped: bool
    """True if any accelerometer or gyro axis hit its range in this reading."""


class ImuModel:
    """Accelerometer and gyro: white noise, a bias random walk per axis, clipping.

    Inputs are the true specific force f_B = R_BW (a_W - g_W) [m/s^2; base_link], what an ideal
    accelerometer reads (+9.81 on z at rest), and the true body rates omega_B [rad/s; base_link].
    The white-noise sigmas are per-sample standard deviations at the configured rate (FCND's
    convention; the equivalent noise density is ``sigma / sqrt(rate_hz)``). The biases start at
    the configured initial values and advance by an exact discrete random walk,
    ``b += rw * sqrt(dt) * N(0, 1)``, with ``dt`` the time since the previous sample.
    Each sample takes the next 12 standard normals of its generator (drawn for
    ``NORMAL_BLOCK_SAMPLES`` samples at a time): the bias walks, then the white noise,
    accelerometer before gyro. The arithmetic is on Python floats (numpy calls cost more on
    3-vectors).
    """

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        if not isinstance(config, ImuConfig):
            raise TypeError(f'config must be an ImuConfig, got {type(config).__name__}')
        self._config = config
        self._clock = _Clock('ImuModel')
        self._accel_sigma = np.array(config.accel_sigma)
        self._gyro_sigma = np.array(config.gyro_sigma)
        self._normals = _Normals(rng, 12 * NORMAL_BLOCK_SAMPLES)
        # accelerometer then gyro, as 6-tuples of floats: biases, walks and sigmas
        self._bias: tuple[float, ...] = (*config.accel_bias_init, *config.gyro_bias_init)
        self._rw = (*config.accel_bias_rw, *config.gyro_bias_rw)
        self._sigma = (*config.accel_sigma, *config.gyro_sigma)
        self._range = (config.accel_range_mps2, config.gyro_range_radps)

    @property
    def config(self) -> ImuConfig:
        """The configuration."""
        return self._config

    @property
    def accel_sigma(self) -> np.ndarray:
        """Accelerometer white-noise standard deviation per axis [m/s^2], (3,)."""
        return self._accel_sigma.copy()

    @property
    def gyro_sigma(self) -> np.ndarray:
        """Gyro white-noise standard deviation per axis [rad/s], (3,)."""
        return self._gyro_sigma.copy()

    @property
    def accel_covariance(self) -> np.ndarray:
        """Diagonal accelerometer noise covariance [(m/s^2)^2], (3, 3) (sensor_msgs/Imu)."""
        return np.diag(self._accel_sigma ** 2)

    @property
    def gyro_covariance(self) -> np.ndarray:
        """Diagonal gyro noise covariance [(rad/s)^2], (3, 3) (sensor_msgs/Imu)."""
        return np.diag(self._gyro_sigma ** 2)

    @property
    def accel_bias(self) -> np.ndarray:
        """The current accelerometer bias [m/s^2], (3,)."""
        return np.array(self._bias[0:3])

    @property
    def gyro_bias(self) -> np.ndarray:
        """The current gyro bias [rad/s], (3,)."""
        return np.array(self._bias[3:6])

    def sample(self, t_s: float, specific_force_B: Iterable[float] | np.ndarray,
               omega_B: Iterable[float] | np.ndarray) -> ImuSample:
        """Read the IMU at simulated time ``t_s`` [s] (not before the previous sample)."""
        fx, fy, fz = _floats3('ImuModel', 'specific_force_B', specific_force_B)
        wx, wy, wz = _floats3('ImuModel', 'omega_B', omega_B)
        root_dt = math.sqrt(self._clock.advance(t_s))
        n0, n1, n2, n3, n4, n5, e0, e1, e2, e3, e4, e5 = self._normals.take(12)
        b0, b1, b2, b3, b4, b5 = self._bias
        r0, r1, r2, r3, r4, r5 = self._rw
        b0, b1, b2 = b0 + r0 * root_dt * n0, b1 + r1 * root_dt * n1, b2 + r2 * root_dt * n2
        b3, b4, b5 = b3 + r3 * root_dt * n3, b4 + r4 * root_dt * n4, b5 + r5 * root_dt * n5
        self._bias = b0, b1, b2, b3, b4, b5
        s0, s1, s2, s3, s4, s5 = self._sigma
        ax, ay, az = fx + b0 + s0 * e0, fy + b1 + s1 * e1, fz + b2 + s2 * e2
        gx, gy, gz = wx + b3 + s3 * e3, wy + b4 + s4 * e4, wz + b5 + s5 * e5
        a_max, w_max = self._range
        clipped = max(abs(ax), abs(ay), abs(az)) > a_max or max(abs(gx), abs(gy), abs(gz)) > w_max
        if clipped:
            ax, ay, az = (min(max(v, -a_max), a_max) for v in (ax, ay, az))
            gx, gy, gz = (min(max(v, -w_max), w_max) for v in (gx, gy, gz))
        out = np.array((ax, ay, az, gx, gy, gz, b0, b1, b2, b3, b4, b5))  # one call, four views
        return ImuSample(accel_B=out[0:3], gyro_B=out[3:6], accel_bias=out[6:9],
                         gyro_bias=out[9:12], clipped=clipped)


@dataclass(frozen=True, eq=False)
class GpsSample:
    """One GPS fix: geodetic position (WGS-84) and ENU velocity, with their variances."""

    lat_deg: float
    """Latitude [deg]."""
    lon_deg: float
    """Longitude [deg]."""
    alt_m: float
    """Height above the WGS-84 ellipsoid [m] (NavSatFix altitude)."""
    v_enu: np.ndarray
    """Measured velocity [m/s; map ENU], (3,)."""
    position_covariance_enu: np.ndarray
    """Position variances east, north, up [m^2], (3,) (NavSatFix diagonal, DIAGONAL_KNOWN)."""
    velocity_covariance: np.ndarray
    """Velocity variances east, north, up [(m/s)^2], (3,)."""
    p_enu_measured: np.ndarray
    """The measured position [m; map ENU], (3,): what lat, lon, alt are in the map frame."""


class GpsModel:
    """GPS receiver: the true position plus noise in ENU, reported as WGS-84 through the origin.

    The position error is white noise plus, optionally, a first-order Gauss-Markov error with
    stationary sigma ``correlated_sigma_enu`` and correlation time ``correlation_time_s``,
    propagated exactly over the time since the previous fix (``phi = exp(-dt / tau)``) and drawn
    from its stationary distribution at the first fix. Each fix draws 9 standard normals.
    """

    def __init__(self, config: GpsConfig, frame: LocalFrame, rng: np.random.Generator) -> None:
        if not isinstance(config, GpsConfig):
            raise TypeError(f'config must be a GpsConfig, got {type(config).__name__}')
        if not isinstance(frame, LocalFrame):
            raise TypeError(f'frame must be a LocalFrame, got {type(frame).__name__}')
        self._config = config
        self._frame = frame
        self._rng = rng
        self._clock = _Clock('GpsModel')
        self._pos_sigma = np.array(config.position_sigma_enu)
        self._vel_sigma = np.array(config.velocity_sigma_enu)
        self._corr_sigma = np.array(config.correlated_sigma_enu)
        self._corr_error = np.zeros(3)

    @property
    def config(self) -> GpsConfig:
        """The configuration."""
        return self._config

    @property
    def frame(self) -> LocalFrame:
        """The ``map`` frame's geodetic origin."""
        return self._frame

    @property
    def position_covariance_enu(self) -> np.ndarray:
        """Position error variances east, north, up [m^2], (3,): white plus correlated."""
        return self._pos_sigma ** 2 + self._corr_sigma ** 2

    @property
    def velocity_covariance(self) -> np.ndarray:
        """Velocity error variances east, north, up [(m/s)^2], (3,)."""
        return self._vel_sigma ** 2

    def sample(self, t_s: float, p_W: Iterable[float] | np.ndarray,
               v_W: Iterable[float] | np.ndarray) -> GpsSample:
        """Fix at simulated time ``t_s`` [s] of the true p_W [m; map] and v_W [m/s; map]."""
        p = _vector3('GpsModel', 'p_W', p_W)
        v = _vector3('GpsModel', 'v_W', v_W)
        first = self._clock.last_s is None
        dt = self._clock.advance(t_s)
        normals = self._rng.standard_normal(9)
        if first:
            self._corr_error = self._corr_sigma * normals[6:9]
        else:
            tau = self._config.correlation_time_s
            phi = math.exp(-dt / tau)
            self._corr_error = (phi * self._corr_error
                                + self._corr_sigma * math.sqrt(-math.expm1(-2.0 * dt / tau))
                                * normals[6:9])
        p_meas = p + self._pos_sigma * normals[0:3] + self._corr_error
        v_meas = v + self._vel_sigma * normals[3:6]
        lat, lon, alt = self._frame.enu_to_geodetic(p_meas)
        return GpsSample(lat_deg=float(lat), lon_deg=float(lon), alt_m=float(alt),
                         v_enu=v_meas, position_covariance_enu=self.position_covariance_enu,
                         velocity_covariance=self.velocity_covariance, p_enu_measured=p_meas)


@dataclass(frozen=True, eq=False)
class MagSample:
    """One magnetometer reading, body frame ``base_link`` (FLU)."""

    field_B: np.ndarray
    """Measured magnetic field [T], (3,)."""
    field_covariance: np.ndarray
    """Noise variances per body axis [T^2], (3,) (the diagonal of MagneticField's covariance)."""


class MagnetometerModel:
    """Three-axis magnetometer: the configured Earth field rotated into the body, plus noise.

    ``field_B = R_WB^T field_W + N(0, sigma^2)`` per axis; no hard- or soft-iron errors. Each
    sample takes the next 3 standard normals of its generator (drawn for
    ``NORMAL_BLOCK_SAMPLES`` samples at a time), on Python floats as the IMU.
    """

    def __init__(self, config: MagnetometerConfig, rng: np.random.Generator) -> None:
        if not isinstance(config, MagnetometerConfig):
            raise TypeError(f'config must be a MagnetometerConfig, got {type(config).__name__}')
        self._config = config
        self._clock = _Clock('MagnetometerModel')
        self._field_W = np.array(config.field_enu_tesla)
        self._sigma = np.array(config.noise_sigma_tesla)
        self._normals = _Normals(rng, 3 * NORMAL_BLOCK_SAMPLES)

    @property
    def config(self) -> MagnetometerConfig:
        """The configuration."""
        return self._config

    @property
    def field_W(self) -> np.ndarray:
        """The Earth field [T; map ENU], (3,)."""
        return self._field_W.copy()

    @property
    def noise_sigma(self) -> np.ndarray:
        """White-noise standard deviation per body axis [T], (3,)."""
        return self._sigma.copy()

    @property
    def yaw_sigma_rad(self) -> float:
        """Small-angle standard deviation of :meth:`yaw_from_level_field` when level [rad].

        ``sigma_h / H`` with ``sigma_h`` the rms of the x and y noise and H the horizontal field;
        exact to first order when the x and y sigmas are equal.
        """
        sigma_h = math.sqrt(0.5 * (self._sigma[0] ** 2 + self._sigma[1] ** 2))
        return sigma_h / math.hypot(self._field_W[0], self._field_W[1])

    def expected_field_B(self, q_WB: Iterable[float]) -> np.ndarray:
        """The noise-free reading R_WB^T field_W [T; base_link], (3,)."""
        return rotation_matrix(q_WB).T @ self._field_W

    def yaw_from_field(self, field_B: Iterable[float] | np.ndarray,
                       roll_rad: float | np.ndarray = 0.0,
                       pitch_rad: float | np.ndarray = 0.0) -> np.ndarray:
        """Tilt-compensated yaw [rad] of readings (..., 3); see :func:`yaw_from_field`."""
        return yaw_from_field(field_B, self._field_W, roll_rad, pitch_rad)

    def yaw_from_level_field(self, field_B: Iterable[float] | np.ndarray
                             ) -> np.ndarray:
        """Yaw [rad] of readings (..., 3) taken level (roll = pitch = 0)."""
        return yaw_from_field(field_B, self._field_W)

    def sample(self, t_s: float, q_WB: Iterable[float]) -> MagSample:
        """Read the field at simulated time ``t_s`` [s] with attitude q_WB (x, y, z, w)."""
        x, y, z = rotate_inverse(q_WB, self._config.field_enu_tesla)  # R_WB^T field_W
        self._clock.advance(t_s)
        n0, n1, n2 = self._normals.take(3)
        s0, s1, s2 = self._config.noise_sigma_tesla
        return MagSample(field_B=np.array((x + s0 * n0, y + s1 * n1, z + s2 * n2)),
                         field_covariance=np.array((s0 * s0, s1 * s1, s2 * s2)))


@dataclass(frozen=True)
class BaroSample:
    """One barometer reading (sensor_msgs/FluidPressure)."""

    pressure_pa: float
    """Measured static pressure [Pa]."""
    variance_pa2: float
    """Variance of its white noise [Pa^2]."""
    error_m: float
    """The reading's altitude error [m]: drift + ground effect + noise (negative: reads low)."""


class BarometerModel:
    """Barometer: the ISA pressure (:mod:`quad_common.atmosphere`) of the true altitude plus an
    altitude error, ``p = pressure_pa(origin_alt_m + z + e)``.

    ``e`` is the drift, white noise and the ground effect. The drift starts at ``drift_init_m``
    and walks by ``drift_rw * sqrt(dt) * N(0, 1)`` over the time since the previous sample;
    each sample draws 2 standard normals (walk, white). The ground effect is deterministic:
    rotor wash striking the ground raises the static pressure under the vehicle, so the
    barometer reads low near the ground while the rotors thrust (PX4 and ArduPilot compensate
    for it; docs/references.md, "Barometer"). Modelled as ``-ground_effect_m * r * (1 -
    h / H)^2`` for a height ``0 <= h < H = ground_effect_height_m`` above the ground plane z = 0
    and the thrust ``r`` in units of the hover thrust (linear in thrust, as ArduPilot's
    compensation); 0 above H and without thrust. The variance is the white noise's, through
    ``dp/dh`` at the altitude.
    """

    def __init__(self, config: BarometerConfig, rng: np.random.Generator,
                 origin_alt_m: float = 0.0) -> None:
        if not isinstance(config, BarometerConfig):
            raise TypeError(f'config must be a BarometerConfig, got {type(config).__name__}')
        self._config = config
        self._rng = rng
        self._clock = _Clock('BarometerModel')
        self._drift_m = config.drift_init_m
        self._origin_alt_m = float(origin_alt_m)

    @property
    def config(self) -> BarometerConfig:
        """The configuration."""
        return self._config

    @property
    def altitude_sigma_m(self) -> float:
        """White-noise standard deviation [m]."""
        return self._config.altitude_sigma_m

    @property
    def drift_m(self) -> float:
        """The current altitude offset [m]."""
        return self._drift_m

    def ground_effect_m(self, z_m: float, thrust_ratio: float) -> float:
        """The ground effect's altitude error [m] (<= 0) at height z_m [m] above the ground
        with the total thrust ``thrust_ratio`` times the hover thrust."""
        c = self._config
        fade = 1.0 - max(float(z_m), 0.0) / c.ground_effect_height_m
        if fade <= 0.0 or thrust_ratio <= 0.0:
            return 0.0
        return -c.ground_effect_m * float(thrust_ratio) * fade * fade

    def sample(self, t_s: float, z_m: float, thrust_ratio: float = 0.0) -> BaroSample:
        """Read the pressure at simulated time ``t_s`` [s] at the true height z_m [m; map z,
        above the origin] with the rotors' total thrust ``thrust_ratio`` times the hover
        thrust (0: stopped)."""
        z = float(z_m)
        if not math.isfinite(z) or not math.isfinite(float(thrust_ratio)):
            raise ValueError(f'BarometerModel.sample: z_m and thrust_ratio must be finite, got '
                             f'{z_m!r}, {thrust_ratio!r}')
        dt = self._clock.advance(t_s)
        walk, white = self._rng.standard_normal(2)
        c = self._config
        self._drift_m += c.drift_rw * math.sqrt(dt) * float(walk)
        error = (self._drift_m + self.ground_effect_m(z, thrust_ratio)
                 + c.altitude_sigma_m * float(white))
        altitude = self._origin_alt_m + z
        gradient = atmosphere.pressure_gradient_pa_per_m(altitude)
        return BaroSample(pressure_pa=atmosphere.pressure_pa(altitude + error),
                          variance_pa2=(gradient * c.altitude_sigma_m) ** 2, error_m=error)


@dataclass(frozen=True)
class SensorModels:
    """The four models of one vehicle."""

    imu: ImuModel
    gps: GpsModel
    magnetometer: MagnetometerModel
    barometer: BarometerModel


def make_sensor_models(config: SensorConfig, frame: LocalFrame, seed: int) -> SensorModels:
    """Build the four models with independent generators spawned from one seed.

    ``np.random.SeedSequence(seed).spawn(4)`` gives the IMU, GPS, magnetometer and barometer
    streams, so a model's output does not depend on how often the others are sampled. The
    barometer's altitudes are the frame origin's (``frame.alt0_m``, taken as above mean sea
    level) plus the map z.
    """
    if isinstance(seed, bool) or not isinstance(seed, numbers.Integral) or seed < 0:
        raise ValueError(f'seed must be an integer >= 0, got {seed!r}')
    imu_seq, gps_seq, mag_seq, baro_seq = np.random.SeedSequence(int(seed)).spawn(4)
    return SensorModels(
        imu=ImuModel(config.imu, np.random.default_rng(imu_seq)),
        gps=GpsModel(config.gps, frame, np.random.default_rng(gps_seq)),
        magnetometer=MagnetometerModel(config.magnetometer, np.random.default_rng(mag_seq)),
        barometer=BarometerModel(config.barometer, np.random.default_rng(baro_seq),
                                 frame.alt0_m))


# --- schedule ---------------------------------------------------------------------------------

class SensorSchedule:
    """Which sensors are due at a simulated time, in integer nanoseconds, without drift.

    A sensor of rate ``r`` [Hz] fires at ``t0_ns + ceil(k * 1e9 / r)`` ns for k = 0, 1, ...,
    computed exactly with the rate as the decimal fraction it is written as (500 Hz fires every
    2,000,000 ns exactly, 3 Hz at 0, 333,333,334, 666,666,667, 1,000,000,000, ...). :meth:`due`
    reports every sensor with a firing time in ``(previous t, t]``, once, however coarse the
    steps; firings skipped by a step longer than the period are counted in :meth:`missed`.
    """

    def __init__(self, rates_hz: Mapping[str, float], t0_ns: int = 0) -> None:
        if not rates_hz:
            raise ValueError('SensorSchedule needs at least one sensor')
        self._t0 = _integer_ns('t0_ns', t0_ns)
        self._names: tuple[str, ...] = tuple(rates_hz)
        self._rates: list[Fraction] = []
        for name, rate in rates_hz.items():
            if isinstance(rate, bool) or not isinstance(rate, numbers.Real) \
                    or not math.isfinite(float(rate)) or float(rate) <= 0.0:
                raise ValueError(f'SensorSchedule: rate of {name!r} must be a number > 0 [Hz], '
                                 f'got {rate!r}')
            self._rates.append(Fraction(repr(float(rate))))
        # rate = num / den [Hz]: firing k is at t0 + ceil(k * den_ns / num) with den_ns = den * 1e9
        self._num = [rate.numerator for rate in self._rates]
        self._den_ns = [rate.denominator * NS_PER_S for rate in self._rates]
        self._next_k = [0] * len(self._names)
        self._next_ns = [self._t0] * len(self._names)
        self._earliest = self._t0
        self._fired = [0] * len(self._names)
        self._missed = [0] * len(self._names)
        self._last_t: int | None = None

    @classmethod
    def from_config(cls, config: SensorConfig, t0_ns: int = 0) -> SensorSchedule:
        """A schedule of the four sensors of ``config``: imu, gps, magnetometer, barometer."""
        return cls(config.rates_hz(), t0_ns)

    @property
    def names(self) -> tuple[str, ...]:
        """The sensors, in the order given."""
        return self._names

    def period_ns(self, name: str) -> Fraction:
        """The exact period of a sensor [ns] (an integer for rates that divide 1e9 Hz)."""
        return NS_PER_S / self._rates[self._index(name)]

    def firing_time_ns(self, name: str, k: int) -> int:
        """The k-th firing time of a sensor [ns] (k = 0 is ``t0_ns``)."""
        i = self._index(name)
        return self._t0 + _ceil_div(k * self._den_ns[i], self._num[i])

    def next_due_ns(self) -> int:
        """The earliest time any sensor fires next [ns]: where an event-driven loop steps to."""
        return self._earliest

    def fired(self, name: str) -> int:
        """How many times :meth:`due` has reported a sensor."""
        return self._fired[self._index(name)]

    def missed(self, name: str) -> int:
        """Firing times of a sensor that passed within a single step and were not reported."""
        return self._missed[self._index(name)]

    def due(self, t_ns: int) -> tuple[str, ...]:
        """The sensors that fire in ``(previous t_ns, t_ns]``, in the order given.

        ``t_ns`` [ns] is an integer that must not decrease from call to call.
        """
        t = _integer_ns('t_ns', t_ns)
        if self._last_t is not None and t < self._last_t:
            raise ValueError(f'SensorSchedule.due: time went backwards, {t} ns after '
                             f'{self._last_t} ns')
        self._last_t = t
        if t < self._earliest:
            return ()
        due = []
        elapsed = t - self._t0
        next_ns = self._next_ns
        for i in range(len(next_ns)):
            if t < next_ns[i]:
                continue
            num, den_ns = self._num[i], self._den_ns[i]
            k_now = elapsed * num // den_ns  # the last firing at or before t
            self._missed[i] += k_now - self._next_k[i]
            self._fired[i] += 1
            self._next_k[i] = k_now + 1
            next_ns[i] = self._t0 - (-(k_now + 1) * den_ns // num)
            due.append(self._names[i])
        self._earliest = min(next_ns)
        return tuple(due)

    def _index(self, name: str) -> int:
        try:
            return self._names.index(name)
        except ValueError:
            raise KeyError(f'no sensor {name!r} in the schedule; it has '
                           + ', '.join(self._names)) from None


def _ceil_div(a: int, b: int) -> int:
    return -(-a // b)


def _integer_ns(name: str, value: object) -> int:
    if type(value) is int:  # the common case, checked first: due() runs at every sim step
        return value
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f'SensorSchedule: {name} must be an integer number of nanoseconds, '
                         f'got {value!r}')
    return int(value)

"""Sensor models over 10,000 samples: noise, bias walks, clipping, GPS geodesy, magnetometer yaw,
the integer-nanosecond schedule, seeding, configuration and the YAML loader (issue 4)."""
from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import numpy as np
import pytest

from quad_common import atmosphere
from quad_common.geodesy import LocalFrame
from quad_common.rotations import euler_zyx_from_quat
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG
from quad_sim.sensors import (
    STANDARD_GRAVITY_MPS2,
    BarometerConfig,
    BarometerModel,
    GpsConfig,
    GpsModel,
    ImuConfig,
    ImuModel,
    MagnetometerConfig,
    MagnetometerModel,
    SensorConfig,
    SensorConfigError,
    SensorSchedule,
    load_sensor_config,
    make_sensor_models,
    parameter_descriptions,
)

N = 10_000
SHIPPED = Path(__file__).resolve().parents[2] / 'config' / 'sensors.yaml'
G = STANDARD_GRAVITY_MPS2
AT_REST = np.array([0.0, 0.0, G])  # what an ideal accelerometer reads at rest [m/s^2; FLU]


@pytest.fixture
def frame() -> LocalFrame:
    return LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """q_WB (x, y, z, w) of R_WB = Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array([sr * cp * cy - cr * sp * sy,
                     cr * sp * cy + sr * cp * sy,
                     cr * cp * sy - sr * sp * cy,
                     cr * cp * cy + sr * sp * sy])


def wrap(angle):
    return np.arctan2(np.sin(angle), np.cos(angle))


def assert_std_within(samples: np.ndarray, sigma, rel: float = 0.05) -> None:
    std = samples.std(axis=0, ddof=1)
    np.testing.assert_allclose(std, sigma, rtol=rel)


def imu_run(model: ImuModel, n: int = N, rate_hz: float = ImuConfig().rate_hz):
    rows = [model.sample(k / rate_hz, AT_REST, np.zeros(3)) for k in range(n)]
    accel = np.array([r.accel_B for r in rows])
    gyro = np.array([r.gyro_B for r in rows])
    accel_bias = np.array([r.accel_bias for r in rows])
    gyro_bias = np.array([r.gyro_bias for r in rows])
    return accel, gyro, accel_bias, gyro_bias


# --- IMU ------------------------------------------------------------------------------------

#: FCND's per-sample IMU sigmas (SimIMU at 500 Hz): accelerometer [m/s^2], gyro [rad/s].
FCND_IMU_RATE_HZ = 500.0
FCND_ACCEL_SIGMA = np.array([0.5, 0.5, 1.5])
FCND_GYRO_SIGMA = np.array([0.5, 0.5, 0.5])


def test_imu_white_noise_matches_fcnd_sigmas():
    # the defaults keep FCND's noise densities (sigma / sqrt(rate)) at the 250 Hz step ...
    config = ImuConfig()
    assert config.rate_hz == 250.0
    sigma_a, sigma_g = np.array(config.accel_sigma), np.array(config.gyro_sigma)
    np.testing.assert_allclose(sigma_a / math.sqrt(config.rate_hz),
                               FCND_ACCEL_SIGMA / math.sqrt(FCND_IMU_RATE_HZ), rtol=2e-6)
    np.testing.assert_allclose(sigma_g / math.sqrt(config.rate_hz),
                               FCND_GYRO_SIGMA / math.sqrt(FCND_IMU_RATE_HZ), rtol=2e-6)
    np.testing.assert_allclose(sigma_a, [0.353553, 0.353553, 1.06066], rtol=1e-6)
    # ... and the samples at that rate have the configured per-sample spread
    model = ImuModel(config, np.random.default_rng(1))
    accel, gyro, accel_bias, gyro_bias = imu_run(model, rate_hz=config.rate_hz)
    accel_noise = accel - AT_REST - accel_bias
    gyro_noise = gyro - gyro_bias
    assert_std_within(accel_noise, sigma_a)
    assert_std_within(gyro_noise, sigma_g)
    assert np.all(np.abs(accel_noise.mean(axis=0)) < 4 * sigma_a / math.sqrt(N))
    np.testing.assert_array_equal(model.accel_sigma, sigma_a)
    np.testing.assert_array_equal(model.gyro_sigma, sigma_g)
    np.testing.assert_allclose(model.accel_covariance, np.diag(sigma_a ** 2))
    np.testing.assert_allclose(model.gyro_covariance, np.diag(sigma_g ** 2))
    np.testing.assert_allclose(np.diag(model.accel_covariance),
                               FCND_ACCEL_SIGMA ** 2 / 2, rtol=4e-6)  # (0.25, 0.25, 2.25) / 2
    np.testing.assert_allclose(np.diag(model.gyro_covariance),
                               FCND_GYRO_SIGMA ** 2 / 2, rtol=4e-6)


def test_imu_raw_readings_without_bias_walk_have_the_configured_spread():
    config = ImuConfig(accel_sigma=(0.2, 0.3, 0.4), gyro_sigma=(0.01, 0.02, 0.03),
                       accel_bias_rw=(0.0, 0.0, 0.0), gyro_bias_rw=(0.0, 0.0, 0.0),
                       accel_bias_init=(0.1, -0.2, 0.3), gyro_bias_init=(0.001, 0.0, -0.002))
    accel, gyro, _, _ = imu_run(ImuModel(config, np.random.default_rng(2)))
    assert_std_within(accel, [0.2, 0.3, 0.4])
    assert_std_within(gyro, [0.01, 0.02, 0.03])
    # a constant bias shows in the mean
    np.testing.assert_allclose(accel.mean(axis=0), AT_REST + [0.1, -0.2, 0.3], atol=0.02)
    np.testing.assert_allclose(gyro.mean(axis=0), [0.001, 0.0, -0.002], atol=0.001)


def test_imu_accel_x_inside_one_sigma_about_68_percent():
    # FCND scenario 06: |accel x| < sigma for 64-73 % of the samples at rest (FCND's 0.5 at
    # 500 Hz; the per-sample sigma at the configured rate, 0.353553 at 250 Hz)
    config = ImuConfig(accel_bias_rw=(0.0, 0.0, 0.0))
    accel, _, _, _ = imu_run(ImuModel(config, np.random.default_rng(3)))
    inside = np.mean(np.abs(accel[:, 0]) < config.accel_sigma[0])
    assert 0.64 <= inside <= 0.73


@pytest.mark.parametrize('runs', [4000])
def test_imu_bias_variance_grows_as_rw_squared_times_t(runs):
    rw_a, rw_g = np.array([0.006, 0.02, 0.05]), np.array([3.8785e-5, 1e-4, 5e-4])
    config = ImuConfig(accel_bias_rw=tuple(rw_a), gyro_bias_rw=tuple(rw_g),
                       accel_bias_init=(0.05, 0.0, -0.05))
    # irregular sample times from 0 to T: the walk must follow the elapsed time, not the count
    horizon_s = 2.0
    times = np.concatenate([[0.0], np.sort(np.random.default_rng(0).uniform(0, horizon_s, 18)),
                            [horizon_s]])
    final_a, final_g = np.empty((runs, 3)), np.empty((runs, 3))
    for seed in range(runs):
        model = ImuModel(config, np.random.default_rng(seed))
        for t in times:
            out = model.sample(t, AT_REST, np.zeros(3))
        final_a[seed], final_g[seed] = out.accel_bias, out.gyro_bias
    np.testing.assert_allclose(final_a.var(axis=0, ddof=1), rw_a ** 2 * horizon_s, rtol=0.10)
    np.testing.assert_allclose(final_g.var(axis=0, ddof=1), rw_g ** 2 * horizon_s, rtol=0.10)
    np.testing.assert_allclose(final_a.mean(axis=0), [0.05, 0.0, -0.05],
                               atol=4 * float(rw_a.max()) * math.sqrt(horizon_s / runs))


def test_imu_bias_increments_scale_with_sqrt_elapsed_time():
    rw_a, rw_g = np.array([0.01, 0.02, 0.03]), np.array([1e-3, 2e-3, 3e-3])
    model = ImuModel(ImuConfig(accel_bias_rw=tuple(rw_a), gyro_bias_rw=tuple(rw_g)),
                     np.random.default_rng(4))
    dts = np.random.default_rng(5).uniform(0.0005, 0.05, N)
    times = np.concatenate([[0.0], np.cumsum(dts)])
    rows = [model.sample(t, AT_REST, np.zeros(3)) for t in times]
    accel_bias = np.array([r.accel_bias for r in rows])
    gyro_bias = np.array([r.gyro_bias for r in rows])
    np.testing.assert_array_equal(accel_bias[0], [0.0, 0.0, 0.0])  # the initial bias
    assert_std_within(np.diff(accel_bias, axis=0) / np.sqrt(dts)[:, None], rw_a)
    assert_std_within(np.diff(gyro_bias, axis=0) / np.sqrt(dts)[:, None], rw_g)


def test_imu_bias_does_not_move_without_elapsed_time():
    model = ImuModel(ImuConfig(accel_bias_rw=(1.0, 1.0, 1.0)), np.random.default_rng(6))
    model.sample(1.0, AT_REST, np.zeros(3))
    first = model.sample(2.0, AT_REST, np.zeros(3))
    again = model.sample(2.0, AT_REST, np.zeros(3))
    np.testing.assert_array_equal(first.accel_bias, again.accel_bias)
    assert not np.array_equal(first.accel_B, again.accel_B)  # fresh white noise


def test_imu_clips_at_6g_and_flags_it():
    quiet = ImuConfig(accel_sigma=(0.0, 0.0, 0.0), gyro_sigma=(0.0, 0.0, 0.0),
                      accel_bias_rw=(0.0, 0.0, 0.0), gyro_bias_rw=(0.0, 0.0, 0.0),
                      gyro_range_radps=5.0)
    model = ImuModel(quiet, np.random.default_rng(7))
    assert quiet.accel_range_mps2 == pytest.approx(6 * 9.80665)
    hard = model.sample(0.0, [-70.0, 10.0, 80.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(hard.accel_B, [-6 * G, 10.0, 6 * G])
    assert hard.clipped
    normal = model.sample(0.002, [3.0, -2.0, 6 * G - 0.01], [1.0, -4.9, 0.0])
    np.testing.assert_allclose(normal.accel_B, [3.0, -2.0, 6 * G - 0.01])
    assert not normal.clipped
    spin = model.sample(0.004, AT_REST, [0.0, 0.0, -7.0])
    np.testing.assert_allclose(spin.gyro_B, [0.0, 0.0, -5.0])
    assert spin.clipped


def test_imu_clipping_with_noise_never_exceeds_the_range():
    config = ImuConfig()
    model = ImuModel(config, np.random.default_rng(8))
    sigma_z = config.accel_sigma[2]  # 1.06066 m/s^2 at 250 Hz
    f_B = np.array([0.0, 0.0, 6 * G - 2 / 3 * sigma_z])  # 0.71 m/s^2 below the range
    rows = [model.sample(k / config.rate_hz, f_B, np.zeros(3)) for k in range(2000)]
    z = np.array([r.accel_B[2] for r in rows])
    flags = np.array([r.clipped for r in rows])
    assert z.max() == pytest.approx(6 * G)
    np.testing.assert_array_equal(flags, z >= 6 * G)
    assert 0.2 < flags.mean() < 0.35  # P(N(0, sigma_z) > 2/3 sigma_z) = 0.25


def test_imu_rejects_bad_inputs():
    model = ImuModel(ImuConfig(), np.random.default_rng(9))
    model.sample(1.0, AT_REST, np.zeros(3))
    with pytest.raises(ValueError, match='backwards'):
        model.sample(0.5, AT_REST, np.zeros(3))
    with pytest.raises(ValueError, match='specific_force_B'):
        model.sample(2.0, [0.0, float('nan'), G], np.zeros(3))
    with pytest.raises(ValueError, match='omega_B'):
        model.sample(2.0, AT_REST, [0.0, 0.0])
    with pytest.raises(ValueError, match='t_s'):
        model.sample(float('inf'), AT_REST, np.zeros(3))


def test_imu_and_magnetometer_take_their_normals_in_stream_order():
    # drawn in blocks of 100 samples, they are the normals of one standard_normal(12) (or (3))
    # call per sample, in that order: across block boundaries, at uneven times
    config, mag_config = ImuConfig(), MagnetometerConfig()
    imu = ImuModel(config, np.random.default_rng(21))
    mag = MagnetometerModel(mag_config, np.random.default_rng(22))
    imu_rng, mag_rng = np.random.default_rng(21), np.random.default_rng(22)
    accel_rw, gyro_rw = np.array(config.accel_bias_rw), np.array(config.gyro_bias_rw)
    accel_sigma, gyro_sigma = np.array(config.accel_sigma), np.array(config.gyro_sigma)
    accel_bias, gyro_bias = np.zeros(3), np.zeros(3)
    times = np.cumsum(np.random.default_rng(23).uniform(0.001, 0.003, 250))
    last = times[0]
    for k, t in enumerate(times):
        f_B, w_B = np.array([0.1 * k, -0.2, G]), np.array([0.01, 0.002 * k, -0.03])
        q = quat_from_euler(0.01 * k, -0.2, 0.03 * k)
        out, field = imu.sample(t, f_B, w_B), mag.sample(t, q)
        n, root_dt = imu_rng.standard_normal(12), math.sqrt(t - last)
        accel_bias = accel_bias + accel_rw * root_dt * n[0:3]
        gyro_bias = gyro_bias + gyro_rw * root_dt * n[3:6]
        np.testing.assert_array_equal(out.accel_bias, accel_bias)
        np.testing.assert_array_equal(out.gyro_bias, gyro_bias)
        np.testing.assert_array_equal(out.accel_B, f_B + accel_bias + accel_sigma * n[6:9])
        np.testing.assert_array_equal(out.gyro_B, w_B + gyro_bias + gyro_sigma * n[9:12])
        expected = mag.expected_field_B(q) + mag.noise_sigma * mag_rng.standard_normal(3)
        np.testing.assert_allclose(field.field_B, expected, rtol=0.0, atol=1e-18)  # T
        last = t


# --- GPS ------------------------------------------------------------------------------------

def _gps_run(model: GpsModel, n: int = N, rate_hz: float = 10.0):
    """Fixes along a 2 km-wide figure over the map; returns truth and the fixes."""
    t = np.arange(n) / rate_hz
    p_true = np.stack([900.0 * np.sin(0.01 * t), 900.0 * np.cos(0.013 * t),
                       50.0 + 40.0 * np.sin(0.02 * t)], axis=1)
    v_true = np.stack([9.0 * np.cos(0.01 * t), -11.7 * np.sin(0.013 * t),
                       0.8 * np.cos(0.02 * t)], axis=1)
    fixes = [model.sample(ti, pi, vi) for ti, pi, vi in zip(t, p_true, v_true, strict=True)]
    return p_true, v_true, fixes


def test_gps_position_noise_matches_fcnd_sigmas(frame):
    model = GpsModel(GpsConfig(), frame, np.random.default_rng(10))
    p_true, _, fixes = _gps_run(model)
    lat = np.array([f.lat_deg for f in fixes])
    lon = np.array([f.lon_deg for f in fixes])
    alt = np.array([f.alt_m for f in fixes])
    p_decoded = frame.geodetic_to_enu(lat, lon, alt)  # what a receiver of NavSatFix recovers
    errors = p_decoded - p_true
    assert_std_within(errors, [0.7, 0.7, 2.0])
    assert np.all(np.abs(errors.mean(axis=0)) < 4 * np.array([0.7, 0.7, 2.0]) / math.sqrt(N))
    p_measured = np.array([f.p_enu_measured for f in fixes])
    assert np.abs(p_decoded - p_measured).max() < 0.01
    np.testing.assert_allclose(fixes[0].position_covariance_enu, [0.49, 0.49, 4.0])
    np.testing.assert_allclose(model.position_covariance_enu, [0.49, 0.49, 4.0])
    # FCND scenario 06: |GPS x error| < sigma for 64-73 % of the fixes
    assert 0.64 <= np.mean(np.abs(errors[:, 0]) < 0.7) <= 0.73


def test_gps_velocity_noise_matches_fcnd_sigmas(frame):
    model = GpsModel(GpsConfig(), frame, np.random.default_rng(11))
    _, v_true, fixes = _gps_run(model)
    errors = np.array([f.v_enu for f in fixes]) - v_true
    assert_std_within(errors, [0.1, 0.1, 0.3])
    np.testing.assert_allclose(fixes[-1].velocity_covariance, [0.01, 0.01, 0.09])


@pytest.mark.parametrize('origin', [(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG, 0.0),
                                    (78.2232, 15.6267, 0.0), (-33.8568, 151.2153, 20.0)],
                         ids=['san_francisco', 'svalbard', 'sydney'])
def test_gps_geodesy_round_trip_under_1cm_anywhere_in_a_2km_map(origin):
    frame = LocalFrame(*origin)
    exact = GpsConfig(position_sigma_enu=(0.0, 0.0, 0.0), velocity_sigma_enu=(0.0, 0.0, 0.0))
    model = GpsModel(exact, frame, np.random.default_rng(12))
    side = np.linspace(-1000.0, 1000.0, 21)
    worst = 0.0
    t = 0.0
    for up in (0.0, 30.0, 150.0, 400.0):
        for east in side:
            for north in side:
                p = np.array([east, north, up])
                fix = model.sample(t, p, np.zeros(3))
                t += 0.1
                back = frame.geodetic_to_enu(fix.lat_deg, fix.lon_deg, fix.alt_m)
                worst = max(worst, float(np.abs(back - p).max()))
    assert worst < 0.01
    assert worst < 1e-6  # in fact exact to rounding


def test_gps_altitude_is_height_above_the_ellipsoid(frame):
    elevated = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG, 12.5)
    exact = GpsConfig(position_sigma_enu=(0.0, 0.0, 0.0))
    fix = GpsModel(exact, elevated, np.random.default_rng(0)).sample(0.0, [0, 0, 7.5], [0, 0, 0])
    assert fix.alt_m == pytest.approx(20.0, abs=1e-8)
    assert fix.lat_deg == pytest.approx(DEFAULT_LAT0_DEG, abs=1e-12)


def test_gps_correlated_error_is_first_order_gauss_markov(frame):
    sigma, tau, rate = np.array([1.0, 2.0, 0.5]), 0.5, 10.0
    config = GpsConfig(position_sigma_enu=(0.0, 0.0, 0.0), correlated_sigma_enu=tuple(sigma),
                       correlation_time_s=tau)
    model = GpsModel(config, frame, np.random.default_rng(13))
    p_true, _, fixes = _gps_run(model, rate_hz=rate)
    errors = np.array([f.p_enu_measured for f in fixes]) - p_true
    assert_std_within(errors, sigma, rel=0.10)
    phi = math.exp(-1.0 / (rate * tau))
    for axis in range(3):
        e = errors[:, axis] - errors[:, axis].mean()
        lag1 = float(np.dot(e[:-1], e[1:]) / np.dot(e, e))
        assert lag1 == pytest.approx(phi, abs=0.03)
    np.testing.assert_allclose(model.position_covariance_enu, sigma ** 2)
    # the first fix already has the stationary spread (no start-up transient)
    first = np.array([GpsModel(config, frame, np.random.default_rng(seed))
                      .sample(0.0, [0, 0, 0], [0, 0, 0]).p_enu_measured for seed in range(2000)])
    assert_std_within(first, sigma, rel=0.10)
    # white noise alone is uncorrelated
    white = GpsModel(GpsConfig(), frame, np.random.default_rng(14))
    p_true, _, fixes = _gps_run(white, n=2000)
    e = np.array([f.p_enu_measured for f in fixes])[:, 0] - p_true[:, 0]
    assert abs(float(np.dot(e[:-1], e[1:]) / np.dot(e, e))) < 0.1


# --- magnetometer -----------------------------------------------------------------------------

def _mag_run(model: MagnetometerModel, q_WB, n: int = N) -> np.ndarray:  # noqa: N803
    return np.array([model.sample(k / 100.0, q_WB).field_B for k in range(n)])


def test_mag_default_field_is_san_francisco_and_noise_gives_0_1_rad():
    model = MagnetometerModel(MagnetometerConfig(), np.random.default_rng(0))
    east, north, up = model.field_W * 1e6
    assert north == pytest.approx(22.4, abs=0.5)  # uT, WMM2025 at the FCND origin
    assert east == pytest.approx(5.2, abs=0.5)
    assert up == pytest.approx(-41.6, abs=0.5)
    assert math.degrees(math.atan2(east, north)) == pytest.approx(13.0, abs=0.5)  # declination
    assert model.yaw_sigma_rad == pytest.approx(0.1, rel=0.01)


def test_mag_noise_per_axis_matches_config():
    config = MagnetometerConfig(noise_sigma_tesla=(1e-6, 2e-6, 3e-6))
    model = MagnetometerModel(config, np.random.default_rng(15))
    q = quat_from_euler(0.2, -0.1, 1.0)
    readings = _mag_run(model, q)
    assert_std_within(readings - model.expected_field_B(q), [1e-6, 2e-6, 3e-6])
    sample = model.sample(1000.0, q)
    np.testing.assert_allclose(sample.field_covariance, [1e-12, 4e-12, 9e-12])


@pytest.mark.parametrize('yaw', [-3.1, -1.2, 0.0, 0.7, 2.5, math.pi])
def test_mag_level_yaw_has_0_1_rad_sigma_and_the_true_mean(yaw):
    model = MagnetometerModel(MagnetometerConfig(), np.random.default_rng(16))
    readings = _mag_run(model, quat_from_euler(0.0, 0.0, yaw))
    errors = wrap(model.yaw_from_level_field(readings) - yaw)
    mean_error = math.atan2(np.sin(errors).mean(), np.cos(errors).mean())
    assert abs(mean_error) < 4 * 0.1 / math.sqrt(N)
    assert float(errors.std(ddof=1)) == pytest.approx(0.1, rel=0.05)
    assert float(errors.std(ddof=1)) == pytest.approx(model.yaw_sigma_rad, rel=0.05)
    # FCND scenario 10: 55-85 % of the yaw samples inside +-sigma
    assert 0.55 <= np.mean(np.abs(errors) < 0.1) <= 0.85


@pytest.mark.parametrize(('roll', 'pitch', 'yaw'), [(0.3, -0.2, 1.2), (-0.5, 0.4, -2.8)])
def test_mag_tilted_yaw_mean_equals_the_true_yaw(roll, pitch, yaw):
    model = MagnetometerModel(MagnetometerConfig(), np.random.default_rng(17))
    q = quat_from_euler(roll, pitch, yaw)
    assert euler_zyx_from_quat(q) == pytest.approx((roll, pitch, yaw), abs=1e-12)
    readings = _mag_run(model, q)
    errors = wrap(model.yaw_from_field(readings, roll, pitch) - yaw)
    mean_error = math.atan2(np.sin(errors).mean(), np.cos(errors).mean())
    assert abs(mean_error) < 4 * 0.1 / math.sqrt(N)
    # tilt compensation is what makes it right: the level formula is biased when tilted
    level_errors = wrap(model.yaw_from_level_field(readings) - yaw)
    assert abs(math.atan2(np.sin(level_errors).mean(), np.cos(level_errors).mean())) > 0.05


def test_mag_noise_free_yaw_is_exact_for_any_attitude():
    quiet = MagnetometerModel(MagnetometerConfig(noise_sigma_tesla=(0.0, 0.0, 0.0)),
                              np.random.default_rng(0))
    rng = np.random.default_rng(18)
    for k in range(200):
        roll, pitch, yaw = rng.uniform(-1.4, 1.4), rng.uniform(-1.4, 1.4), rng.uniform(-3.1, 3.1)
        q = quat_from_euler(roll, pitch, yaw)
        field_B = quiet.sample(k * 0.01, q).field_B
        assert np.linalg.norm(field_B) == pytest.approx(np.linalg.norm(quiet.field_W), rel=1e-12)
        r, p, y = euler_zyx_from_quat(q)
        assert float(quiet.yaw_from_field(field_B, r, p)) == pytest.approx(yaw, abs=1e-10)


def test_mag_body_field_for_a_known_attitude():
    quiet = MagnetometerModel(MagnetometerConfig(noise_sigma_tesla=(0.0, 0.0, 0.0)),
                              np.random.default_rng(0))
    east, north, up = quiet.field_W
    # level, nose north (yaw +90 deg from east): body x = north, body y (left) = west
    np.testing.assert_allclose(quiet.sample(0.0, quat_from_euler(0, 0, math.pi / 2)).field_B,
                               [north, -east, up], atol=1e-18)
    # level, nose east: body axes are the map axes
    np.testing.assert_allclose(quiet.sample(0.01, [0.0, 0.0, 0.0, 1.0]).field_B,
                               [east, north, up], atol=1e-18)
    # upside down about body x (roll pi), nose east: y and z flip
    np.testing.assert_allclose(quiet.sample(0.02, [1.0, 0.0, 0.0, 0.0]).field_B,
                               [east, -north, -up], atol=1e-18)


def test_mag_rejects_a_bad_quaternion():
    model = MagnetometerModel(MagnetometerConfig(), np.random.default_rng(0))
    with pytest.raises(ValueError, match='q_WB'):
        model.sample(0.0, [0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='q_WB'):
        model.sample(0.0, [0.0, 0.0, 1.0])


# --- barometer --------------------------------------------------------------------------------

def _altitude_errors(samples, z, origin_m: float = 0.0) -> np.ndarray:
    """The readings' pressure altitudes less the true altitudes [m]."""
    return np.array([atmosphere.altitude_m(b.pressure_pa) for b in samples]) - origin_m - z


def test_baro_reads_the_isa_pressure_with_its_noise_and_offset():
    """The pressure of the ISA at the origin's altitude + z, 0.1 m of white noise (1.2 Pa at
    sea level: the variance it reports), the initial offset; error_m says what it was."""
    model = BarometerModel(BarometerConfig(drift_rw=0.0, drift_init_m=0.3),
                           np.random.default_rng(19), origin_alt_m=250.0)
    z = np.linspace(0.0, 100.0, N)
    out = [model.sample(k / 100.0, zk) for k, zk in enumerate(z)]
    errors = _altitude_errors(out, z, 250.0)
    np.testing.assert_allclose(errors, [b.error_m for b in out], atol=1e-6)
    assert_std_within(errors[:, None], [0.1])
    assert float(errors.mean()) == pytest.approx(0.3, abs=4 * 0.1 / math.sqrt(N))
    gradient = atmosphere.pressure_gradient_pa_per_m(250.0 + z[-1])
    assert out[-1].variance_pa2 == pytest.approx((0.1 * gradient) ** 2, rel=1e-12)
    assert out[0].pressure_pa == pytest.approx(atmosphere.pressure_pa(250.3), abs=4 * 1.2)
    at_sea = BarometerModel(BarometerConfig(), np.random.default_rng(1)).sample(0.0, 0.0)
    assert at_sea.variance_pa2 == pytest.approx(1.443, abs=1e-3)


def test_baro_offset_drifts_as_a_random_walk():
    drifting = BarometerModel(BarometerConfig(altitude_sigma_m=0.0, drift_rw=0.05),
                              np.random.default_rng(20))
    dts = np.random.default_rng(21).uniform(0.001, 0.1, N)
    times = np.concatenate([[0.0], np.cumsum(dts)])
    samples = [drifting.sample(t, 10.0) for t in times]
    drift = _altitude_errors(samples, 10.0)
    assert abs(drift[0]) < 1e-9
    assert_std_within((np.diff(drift) / np.sqrt(dts))[:, None], [0.05])
    assert drifting.drift_m == pytest.approx(drift[-1], abs=1e-9)
    with pytest.raises(ValueError, match='finite'):
        drifting.sample(times[-1] + 1.0, math.nan)


def test_baro_reads_low_near_the_ground_while_the_rotors_thrust():
    """Rotor wash: 0.5 m low on the ground at hover thrust (6 Pa at sea level), in proportion
    to the thrust, fading as (1 - h / 1 m)^2; nothing with the rotors stopped or from 1 m up.
    It draws no random numbers: the noise is the same with and without it."""
    model = BarometerModel(BarometerConfig(), np.random.default_rng(0))
    expected = {(0.0, 1.0): -0.5, (0.0, 2.0): -1.0, (0.5, 1.0): -0.125, (0.9, 1.2): -0.006,
                (1.0, 1.0): 0.0, (5.0, 1.0): 0.0, (0.0, 0.0): 0.0, (0.2, 0.0): 0.0}
    for (z, thrust), error in expected.items():
        assert model.ground_effect_m(z, thrust) == pytest.approx(error, abs=1e-12), (z, thrust)
    quiet = BarometerConfig(altitude_sigma_m=0.0, drift_rw=0.0)
    on_ground = BarometerModel(quiet, np.random.default_rng(0)).sample(0.0, 0.0, 1.0)
    assert on_ground.pressure_pa - atmosphere.pressure_pa(0.0) == pytest.approx(6.0, abs=0.01)
    off = dataclasses.replace(BarometerConfig(), ground_effect_m=0.0)
    with_effect = BarometerModel(BarometerConfig(), np.random.default_rng(3))
    without = BarometerModel(off, np.random.default_rng(3))
    for k in range(100):
        a, b = with_effect.sample(k * 0.01, 0.2, 1.0), without.sample(k * 0.01, 0.2, 1.0)
        assert a.error_m - b.error_m == pytest.approx(-0.5 * 0.8 ** 2, abs=1e-12)


# --- schedule ---------------------------------------------------------------------------------

def test_schedule_fires_exact_counts_and_times_over_one_hour():
    schedule = SensorSchedule.from_config(SensorConfig())
    assert schedule.names == ('imu', 'gps', 'magnetometer', 'barometer')
    hour_ns = 3600 * 10 ** 9
    times: dict[str, list[int]] = {name: [] for name in schedule.names}
    while schedule.next_due_ns() <= hour_ns:
        t = schedule.next_due_ns()
        for name in schedule.due(t):
            times[name].append(t)
    for name, period in (('imu', 4_000_000), ('gps', 100_000_000),
                         ('magnetometer', 10_000_000), ('barometer', 10_000_000)):
        assert schedule.period_ns(name) == period
        fired = np.array(times[name], dtype=np.int64)
        assert len(fired) == hour_ns // period + 1  # t = 0 and t = 1 h included
        np.testing.assert_array_equal(fired, np.arange(0, hour_ns + 1, period, dtype=np.int64))
        assert schedule.fired(name) == len(fired)
        assert schedule.missed(name) == 0


def test_schedule_at_the_physics_step_reports_each_firing_once():
    # a 1 kHz physics loop, and an awkward 0.7 ms one: counts are exact, nothing is missed
    for step_ns in (1_000_000, 700_000):
        schedule = SensorSchedule({'imu': 500.0, 'gps': 10.0, 'magnetometer': 100.0})
        end_ns = 60 * 10 ** 9
        imu_times = []
        for t in range(0, end_ns + 1, step_ns):
            if 'imu' in schedule.due(t):
                imu_times.append(t)
        # 0.7 ms steps end at 59.9998 s, before the firings at 60 s
        last_step = end_ns // step_ns * step_ns
        assert schedule.fired('imu') == last_step // 2_000_000 + 1
        assert schedule.fired('gps') == last_step // 100_000_000 + 1
        assert (schedule.fired('imu'), schedule.fired('gps')) == (
            (30_001, 601) if step_ns == 1_000_000 else (30_000, 600))
        assert schedule.missed('imu') == schedule.missed('gps') == 0
        # each report is the first step at or after the exact firing time
        expected = [-(-k * 2_000_000 // step_ns) * step_ns for k in range(len(imu_times))]
        assert imu_times == expected


def test_schedule_coarse_steps_count_missed_firings():
    schedule = SensorSchedule({'imu': 500.0, 'gps': 10.0})
    for t in range(0, 10 ** 9 + 1, 10_000_000):  # 100 Hz steps for 1 s
        schedule.due(t)
    assert schedule.fired('imu') == 101
    assert schedule.fired('imu') + schedule.missed('imu') == 501
    assert schedule.fired('gps') == 11 and schedule.missed('gps') == 0


def test_schedule_rate_that_does_not_divide_a_second():
    schedule = SensorSchedule({'lidar': 3.0}, t0_ns=5)
    assert [schedule.firing_time_ns('lidar', k) for k in range(4)] == \
        [5, 333_333_339, 666_666_672, 1_000_000_005]
    fired = []
    while schedule.next_due_ns() <= 3600 * 10 ** 9 + 5:
        t = schedule.next_due_ns()
        assert schedule.due(t) == ('lidar',)
        fired.append(t)
    # k-th firing at 5 + ceil(k * 1e9 / 3) ns, over an hour: no drift
    assert fired == [5 + (k * 10 ** 9 + 2) // 3 for k in range(3 * 3600 + 1)]
    assert fired[-1] == 3600 * 10 ** 9 + 5
    assert schedule.firing_time_ns('lidar', 3 * 3600) == 3600 * 10 ** 9 + 5


def test_schedule_rejects_bad_input():
    with pytest.raises(ValueError, match="'imu'"):
        SensorSchedule({'imu': 0.0})
    with pytest.raises(ValueError, match='at least one'):
        SensorSchedule({})
    schedule = SensorSchedule({'imu': 500.0})
    with pytest.raises(ValueError, match='integer'):
        schedule.due(0.002)
    schedule.due(10)
    with pytest.raises(ValueError, match='backwards'):
        schedule.due(5)
    with pytest.raises(KeyError, match='gps'):
        schedule.fired('gps')


# --- seeding ----------------------------------------------------------------------------------

def _drive(models, steps: int = 200):
    """Sample every model of a bundle; return everything they produced as one flat array."""
    out = []
    for k in range(steps):
        t = k * 0.01
        q = quat_from_euler(0.1 * math.sin(t), 0.05, t)
        imu = models.imu.sample(t, [0.1, 0.2, G], [0.01, 0.0, 0.3])
        out.extend([imu.accel_B, imu.gyro_B, imu.accel_bias, imu.gyro_bias])
        if k % 10 == 0:
            fix = models.gps.sample(t, [t, 2 * t, 5.0], [1.0, 2.0, 0.0])
            out.extend([[fix.lat_deg, fix.lon_deg, fix.alt_m], fix.v_enu])
        out.append(models.magnetometer.sample(t, q).field_B)
        out.append([models.barometer.sample(t, 5.0).pressure_pa])
    return np.concatenate([np.ravel(a) for a in out])


def test_same_seed_identical_samples_different_seed_differs(frame):
    config = SensorConfig()
    first = _drive(make_sensor_models(config, frame, seed=42))
    again = _drive(make_sensor_models(config, frame, seed=42))
    other = _drive(make_sensor_models(config, frame, seed=43))
    np.testing.assert_array_equal(first, again)
    assert first.shape == other.shape
    assert np.mean(first != other) > 0.5


def test_each_model_is_reproducible_from_its_generator(frame):
    def imu_seq(seed):
        model = ImuModel(ImuConfig(), np.random.default_rng(seed))
        return np.array([model.sample(k * 0.002, AT_REST, [0, 0, 1]).accel_B for k in range(50)])

    def gps_seq(seed):
        model = GpsModel(GpsConfig(correlated_sigma_enu=(1.0, 1.0, 1.0)), frame,
                         np.random.default_rng(seed))
        return np.array([model.sample(k * 0.1, [1, 2, 3], [0, 0, 0]).p_enu_measured
                         for k in range(50)])

    for sequence in (imu_seq, gps_seq):
        np.testing.assert_array_equal(sequence(7), sequence(7))
        assert not np.array_equal(sequence(7), sequence(8))


def test_model_streams_are_independent(frame):
    # sampling the GPS more often must not change what the IMU reads
    a = make_sensor_models(SensorConfig(), frame, seed=5)
    b = make_sensor_models(SensorConfig(), frame, seed=5)
    for k in range(30):
        b.gps.sample(k * 0.01, [0, 0, 0], [0, 0, 0])
    imu_a = [a.imu.sample(k * 0.002, AT_REST, [0, 0, 0]).accel_B for k in range(30)]
    imu_b = [b.imu.sample(k * 0.002, AT_REST, [0, 0, 0]).accel_B for k in range(30)]
    np.testing.assert_array_equal(imu_a, imu_b)


# --- configuration ----------------------------------------------------------------------------

@pytest.mark.parametrize(('cls', 'name', 'value'), [
    (ImuConfig, 'rate_hz', 0.0),
    (ImuConfig, 'rate_hz', float('nan')),
    (ImuConfig, 'rate_hz', True),
    (ImuConfig, 'accel_sigma', (0.5, -0.1, 1.5)),
    (ImuConfig, 'accel_sigma', (0.5, 0.5)),
    (ImuConfig, 'accel_sigma', 'abc'),
    (ImuConfig, 'gyro_sigma', 0.5),
    (ImuConfig, 'accel_bias_rw', (0.0, float('inf'), 0.0)),
    (ImuConfig, 'gyro_bias_init', (0.0, None, 0.0)),
    (ImuConfig, 'accel_range_mps2', 0.0),
    (ImuConfig, 'gyro_range_radps', -1.0),
    (GpsConfig, 'rate_hz', -10.0),
    (GpsConfig, 'position_sigma_enu', (0.7, 0.7, -2.0)),
    (GpsConfig, 'velocity_sigma_enu', ('a', 0.1, 0.3)),
    (GpsConfig, 'correlated_sigma_enu', (1.0, 1.0, 1.0, 1.0)),
    (GpsConfig, 'correlation_time_s', 0.0),
    (MagnetometerConfig, 'field_enu_tesla', (5.2, 22.4, -41.6)),  # microtesla by mistake
    (MagnetometerConfig, 'field_enu_tesla', (0.0, 0.0, -4e-5)),  # no horizontal field
    (MagnetometerConfig, 'noise_sigma_tesla', (-1e-6, 1e-6, 1e-6)),
    (BarometerConfig, 'altitude_sigma_m', -0.1),
    (BarometerConfig, 'drift_rw', float('nan')),
])
def test_bad_config_values_are_rejected_naming_the_field(cls, name, value):
    with pytest.raises(ValueError, match=rf'{cls.__name__}\.{name}') as caught:
        cls(**{name: value})
    assert caught.value.key == name


def test_configs_normalise_and_freeze():
    config = ImuConfig(accel_sigma=[1, 1, 2], rate_hz=250)
    assert config.accel_sigma == (1.0, 1.0, 2.0)
    assert isinstance(config.rate_hz, float)
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.rate_hz = 100.0
    with pytest.raises(ValueError, match='SensorConfig.imu'):
        SensorConfig(imu=GpsConfig())


def test_defaults_are_fcnd():
    config = SensorConfig()
    # the IMU at the 250 Hz step with FCND's noise densities (0.5, 0.5, 1.5 m/s^2 and 0.5 rad/s
    # per sample at 500 Hz: the same sigma / sqrt(rate))
    assert config.imu.rate_hz == 250.0 and config.gps.rate_hz == 10.0
    assert config.magnetometer.rate_hz == 100.0
    assert config.imu.accel_sigma == (0.353553, 0.353553, 1.06066)
    assert config.imu.gyro_sigma == (0.353553,) * 3
    np.testing.assert_allclose(np.array(config.imu.accel_sigma) / math.sqrt(config.imu.rate_hz),
                               np.array([0.5, 0.5, 1.5]) / math.sqrt(500.0), rtol=2e-6)
    np.testing.assert_allclose(np.array(config.imu.gyro_sigma) / math.sqrt(config.imu.rate_hz),
                               0.5 / math.sqrt(500.0), rtol=2e-6)
    assert config.gps.position_sigma_enu == (0.7, 0.7, 2.0)
    assert config.gps.velocity_sigma_enu == (0.1, 0.1, 0.3)
    assert config.gps.correlated_sigma_enu == (0.0, 0.0, 0.0)  # off by default
    assert config.imu.accel_range_mps2 == pytest.approx(6 * 9.80665)


# --- the YAML loader --------------------------------------------------------------------------

def test_shipped_file_holds_the_defaults():
    assert load_sensor_config(SHIPPED) == SensorConfig()


def test_every_key_of_the_shipped_file_has_a_comment_with_a_unit():
    keys = set()
    for line in SHIPPED.read_text().splitlines():
        match = re.match(r'^\s+(\w+): (\S.*)$', line)
        if match is None or match.group(2).startswith('#'):
            continue
        keys.add(match.group(1))
        assert re.search(r'#.*\[[^\]]+\]', line), f'no "# ... [unit]" comment: {line!r}'
    for section in SensorConfig().to_mapping().values():
        assert set(section) <= keys


def test_partial_file_keeps_defaults(tmp_path):
    path = tmp_path / 'sensors.yaml'
    path.write_text('sim:\n  ros__parameters:\n    imu:\n      rate_hz: 250.0\n'
                    '    gps:\n      position_sigma_enu: [1.0, 1.0, 3.0]\n')
    config = load_sensor_config(path)
    assert config.imu.rate_hz == 250.0
    assert config.gps.position_sigma_enu == (1.0, 1.0, 3.0)
    assert config.imu.accel_sigma == ImuConfig().accel_sigma
    assert config.magnetometer == MagnetometerConfig()


@pytest.mark.parametrize(('body', 'key'), [
    ('sim:\n  ros__parameters:\n    imu:\n      accel_sgima: [0.5, 0.5, 1.5]\n',
     'imu.accel_sgima'),
    ('sim:\n  ros__parameters:\n    lidar:\n      rate_hz: 10.0\n', 'lidar'),
    ('sim:\n  ros__parameters:\n    gps:\n      position_sigma_enu: [0.7, -1.0, 2.0]\n',
     'gps.position_sigma_enu'),
    ('sim:\n  ros__parameters:\n    magnetometer:\n      rate_hz: fast\n',
     'magnetometer.rate_hz'),
    ('sim:\n  ros__parameters:\n    barometer: 3.0\n', 'barometer'),
    ('sim:\n  ros__parameters: {}\n  extra: 1\n', 'sim.extra'),
    ('simulator:\n  ros__parameters: {}\n', "'sim'"),
    ('sim:\n  ros__parameters: {}\nother:\n  ros__parameters: {}\n', "'other'"),
    ('sim: [1, 2\n', 'YAML'),
])
def test_loader_rejects_unknown_keys_and_bad_values_naming_key_and_file(tmp_path, body, key):
    path = tmp_path / 'bad_sensors.yaml'
    path.write_text(body)
    with pytest.raises(ValueError) as caught:
        load_sensor_config(path)
    message = str(caught.value)
    assert str(path) in message
    assert key in message


def test_loader_missing_file(tmp_path):
    with pytest.raises(FileNotFoundError, match='nowhere.yaml'):
        load_sensor_config(tmp_path / 'nowhere.yaml')
    with pytest.raises(SensorConfigError):
        load_sensor_config(tmp_path / 'nowhere.yaml')


def test_from_mapping_takes_ros_flattened_parameters():
    flat = {'imu.rate_hz': 250.0, 'gps.position_sigma_enu': [1.0, 1.0, 3.0],
            'magnetometer': {'rate_hz': 50.0}}
    config = SensorConfig.from_mapping(flat)
    assert config.imu.rate_hz == 250.0
    assert config.gps.position_sigma_enu == (1.0, 1.0, 3.0)
    assert config.magnetometer.rate_hz == 50.0
    with pytest.raises(ValueError, match='imu.rate_hz is given twice'):
        SensorConfig.from_mapping({'imu.rate_hz': 1.0, 'imu': {'rate_hz': 2.0}})
    with pytest.raises(ValueError, match=r'node params: unknown key imu\.bogus'):
        SensorConfig.from_mapping({'imu.bogus': 1.0}, source='node params')
    # the round trips a node relies on: declare from to_mapping, read back
    tuned = SensorConfig(gps=GpsConfig(correlated_sigma_enu=(0.5, 0.5, 1.0)))
    assert SensorConfig.from_mapping(tuned.to_mapping()) == tuned
    dotted = {f'{s}.{k}': v for s, keys in tuned.to_mapping().items() for k, v in keys.items()}
    assert SensorConfig.from_mapping(dotted) == tuned
    descriptions = parameter_descriptions()
    assert set(descriptions) == set(dotted)
    assert descriptions['imu.accel_bias_rw'].endswith('[m/s^2/sqrt(s)]')

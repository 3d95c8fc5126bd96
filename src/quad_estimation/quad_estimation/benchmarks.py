"""Timing of the EKF's steps (ROS-free): what ``quad bench ekf --json`` reports.

:func:`ekf_benchmarks` flies a synthetic hover (level, at rest, FCND sensor noise drawn from a
seeded generator) through a freshly initialized :class:`quad_estimation.ekf.Ekf` at the
simulator's rates, IMU 250 Hz, magnetometer and barometer 100 Hz, GPS 10 Hz, and times every
public call
with ``time.perf_counter_ns``. An IMU step that also ran a drag update (every
``drag_window_samples``-th) is reported apart, and the amortized cost per IMU sample with it.
Wall-clock times: the numbers depend on the machine and drift by about 10 % between runs.
"""
from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np

from quad_common import atmosphere
from quad_common.geodesy import LocalFrame
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import Ekf

#: FCND's per-sample noise (config/sensors.yaml): accel [m/s^2], gyro [rad/s], GPS position
#: [m] and velocity [m/s], magnetometer [T].
_ACCEL_SIGMA = np.array([0.353553, 0.353553, 1.06066])  # FCND's densities at 250 Hz
_GYRO_SIGMA = 0.353553
_GPS_SIGMA = np.array([0.7, 0.7, 2.0])
_GPS_VEL_SIGMA = np.array([0.1, 0.1, 0.3])
_MAG_SIGMA = 2.3e-6
_BARO_SIGMA_M = 0.1
_IMU_PERIOD_NS = 4_000_000
#: The magnetometer's and barometer's period (100 Hz) and the GPS's (10 Hz) [ns]: not
#: multiples of the IMU's, so each is applied after the first IMU step at or after its time.
_MAG_PERIOD_NS = 10_000_000
_GPS_PERIOD_NS = 100_000_000


def _summary(samples_ns: list[int]) -> dict[str, float | int]:
    """Median, 95th percentile and mean [us] of timings [ns]."""
    if not samples_ns:
        return {'count': 0, 'median_us': math.nan, 'p95_us': math.nan, 'mean_us': math.nan}
    us = sorted(s / 1000.0 for s in samples_ns)
    p95 = us[min(len(us) - 1, math.ceil(0.95 * len(us)) - 1)]
    return {'count': len(us), 'median_us': round(statistics.median(us), 2),
            'p95_us': round(p95, 2), 'mean_us': round(statistics.fmean(us), 2)}


def ekf_benchmarks(duration_s: float = 10.0, seed: int = 0,
                   config: EkfConfig | None = None) -> dict[str, Any]:
    """Time the EKF over ``duration_s`` of simulated hover; a JSON-able dict.

    Keys: ``predict`` (IMU steps without a drag update), ``predict_with_drag``,
    ``imu_amortized_us`` (mean cost per IMU sample, drag updates included), ``gps_update``
    (position and velocity of one fix), ``mag_update``, ``baro_update``, each with count,
    median_us, p95_us and mean_us; ``config`` notes the state size and rates. Target (issue
    6): predict <= 100 us.
    """
    if not duration_s > 0:
        raise ValueError(f'duration_s must be > 0, got {duration_s!r}')
    config = config or EkfConfig()
    frame = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
    ekf = Ekf(config, frame)
    rng = np.random.default_rng(seed)
    g = config.gravity_mps2
    field_W = np.array(config.mag_field_enu_tesla)
    p_true = np.array([0.0, 0.0, 10.0])
    ekf.initialize(0, p_true, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    predict: list[int] = []
    predict_drag: list[int] = []
    gps: list[int] = []
    mag: list[int] = []
    baro: list[int] = []
    baro_var = (atmosphere.pressure_gradient_pa_per_m(p_true[2]) * _BARO_SIGMA_M) ** 2
    clock = time.perf_counter_ns
    steps = round(duration_s * 1e9 / _IMU_PERIOD_NS)
    # draw the noise up front: the loop times the filter, not the generator
    accel = np.array([0.0, 0.0, g]) + _ACCEL_SIGMA * rng.standard_normal((steps, 3))
    gyro = _GYRO_SIGMA * rng.standard_normal((steps, 3))
    accel_rows, gyro_rows = accel.tolist(), gyro.tolist()
    next_mag_ns, next_gps_ns = _MAG_PERIOD_NS, _GPS_PERIOD_NS
    for k in range(1, steps + 1):
        t = k * _IMU_PERIOD_NS
        drags = ekf.stats['drag'].accepted + ekf.stats['drag'].rejected
        begin = clock()
        ekf.predict_imu(t, accel_rows[k - 1], gyro_rows[k - 1])
        elapsed = clock() - begin
        if ekf.stats['drag'].accepted + ekf.stats['drag'].rejected != drags:
            predict_drag.append(elapsed)
        else:
            predict.append(elapsed)
        while next_mag_ns <= t:
            field_B = field_W + _MAG_SIGMA * rng.standard_normal(3)
            begin = clock()
            ekf.update_mag(next_mag_ns, field_B, (_MAG_SIGMA ** 2,) * 3)
            mag.append(clock() - begin)
            pressure = atmosphere.pressure_pa(p_true[2] + _BARO_SIGMA_M * rng.standard_normal())
            begin = clock()
            ekf.update_baro(next_mag_ns, pressure, baro_var)
            baro.append(clock() - begin)
            next_mag_ns += _MAG_PERIOD_NS
        while next_gps_ns <= t:
            p = p_true + _GPS_SIGMA * rng.standard_normal(3)
            v = _GPS_VEL_SIGMA * rng.standard_normal(3)
            lat, lon, alt = frame.enu_to_geodetic(p)
            begin = clock()
            ekf.update_gps(next_gps_ns, float(lat), float(lon), float(alt), v, _GPS_SIGMA ** 2,
                           _GPS_VEL_SIGMA ** 2)
            gps.append(clock() - begin)
            next_gps_ns += _GPS_PERIOD_NS
    imu_total = sum(predict) + sum(predict_drag)
    return {
        'predict': _summary(predict),
        'predict_with_drag': _summary(predict_drag),
        'imu_amortized_us': round(imu_total / 1000.0 / max(1, len(predict) + len(predict_drag)),
                                  2),
        'gps_update': _summary(gps),
        'mag_update': _summary(mag),
        'baro_update': _summary(baro),
        'target_predict_us': 100.0,
        'config': {'states': ekf.dim, 'drag_fusion': config.drag_fusion,
                   'baro': config.baro_enabled, 'imu_rate_hz': 1e9 / _IMU_PERIOD_NS,
                   'mag_rate_hz': 1e9 / _MAG_PERIOD_NS, 'baro_rate_hz': 1e9 / _MAG_PERIOD_NS,
                   'gps_rate_hz': 1e9 / _GPS_PERIOD_NS,
                   'duration_s': duration_s, 'seed': seed},
    }

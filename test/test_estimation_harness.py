"""Monte Carlo harness of the EKF's acceptance tests, and tests of the harness itself.

A flight is flown once, noise-free, with the simulator's dynamics (``quad_sim.dynamics``, the
physics of ``quad_sim.simulator.Simulator``) and the cascade fed ground truth, at the
simulator's 500 Hz control period; the truth (position, velocity, attitude, the ideal
accelerometer's specific force, body rates) is kept at every IMU tick. Each seed then samples
the simulator's own sensor models (``quad_sim.sensors.make_sensor_models``, FCND noise from
``SensorConfig()``, i.e. ``config/sensors.yaml``'s defaults) on the simulator's schedule and
feeds the EKF, as the sim node would: the controller does not see the estimate, so every seed
flies the same path (FCND's Monte Carlo scenario 11 flies 20 quads on one path likewise) and a
seed costs the EKF and the sensor models only.

The EKF starts from the truth perturbed by a draw from its own initial covariance, so that the
initial error is what the covariance claims (the precondition of a NEES test); ``init='sensors'``
starts it from the sensors instead.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pytest

from quad_common.geodesy import LocalFrame
from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_rotation_vector,
    quat_multiply,
    rotation_matrix,
    wrap_angle,
)
from quad_common.vehicle import VehicleParams
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import Ekf
from quad_estimation.evaluation import attitude_error, error_state, nees
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.sensors import SensorConfig, SensorSchedule, make_sensor_models

#: The simulator's control period and IMU period [ns] (500 Hz).
TICK_NS = 2_000_000
NS_PER_S = 1_000_000_000
FRAME = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
#: Where the test flights start [m; map ENU]: in the air, hovering.
START_W = (0.0, 0.0, 10.0)


@dataclass
class Flight:
    """The truth at every IMU tick (500 Hz)."""

    t_ns: np.ndarray
    p_W: np.ndarray
    v_W: np.ndarray
    q_WB: np.ndarray
    specific_force_B: np.ndarray
    omega_B: np.ndarray

    def truth(self, k: int) -> dict[str, np.ndarray]:
        """Tick ``k``'s state as a mapping (evaluation.error_state's ``truth``)."""
        return {'p_W': self.p_W[k], 'v_W': self.v_W[k], 'q_WB': self.q_WB[k]}


def lap_reference(t: float) -> Setpoint:
    """The acceptance flight: hover 2 s, then a 16 m x 8 m figure eight at 10 m (16 s a lap,
    up to 3.5 m/s and 2.5 m/s^2, with feed-forward) while the heading turns at 0.25 rad/s (it
    crosses +-pi at 14.6 s: the magnetometer's wrap-around)."""
    c = np.array(START_W)
    yaw = 0.25 * max(t - 2.0, 0.0)
    if t < 2.0:
        return Setpoint(c, yaw_rad=yaw)
    w = 2.0 * math.pi / 16.0
    s = t - 2.0
    ramp = min(s / 4.0, 1.0)  # ease the amplitude in over 4 s
    a, b = 8.0 * ramp, 4.0 * ramp
    s1, c1, s2, c2 = math.sin(w * s), math.cos(w * s), math.sin(2 * w * s), math.cos(2 * w * s)
    p = c + [a * s1, b * s2, 0.0]
    v = np.array([a * w * c1, 2 * b * w * c2, 0.0])
    acc = np.array([-a * w * w * s1, -4 * b * w * w * s2, 0.0])
    return Setpoint(p, v, acc, yaw_rad=yaw)


@functools.cache
def flight(duration_s: float = 30.0) -> Flight:
    """Fly :func:`lap_reference` for ``duration_s`` with the cascade on truth (cached)."""
    vehicle = VehicleParams()
    quad = Quadrotor(vehicle, QuadrotorConfig(), p_W=START_W, yaw_rad=0.0)
    quad.arm()
    quad.set_state(thrusts_n=[vehicle.hover_thrust_n] * 4)
    cascade = Cascade(vehicle, CascadeConfig())
    dt = TICK_NS / NS_PER_S
    steps = round(duration_s / dt)
    rows = []
    for k in range(steps + 1):
        rows.append((k * TICK_NS, quad.p_W, quad.v_W, quad.q_WB, quad.specific_force_B(),
                     quad.omega_B))
        if k == steps:
            break
        t = k * dt
        thrusts = cascade.update(dt, lap_reference(t), quad.p_W, quad.v_W, quad.q_WB,
                                 quad.omega_B)
        quad.step(t, dt, thrusts)
    cols = list(zip(*rows, strict=True))
    return Flight(np.array(cols[0], dtype=np.int64), *(np.array(c) for c in cols[1:]))


GpsFault = Callable[[float, np.ndarray], 'np.ndarray | None']
"""(t [s], measured p_W) -> the position the receiver reports, or None (no fix)."""


@dataclass
class Run:
    """One seed's run, sampled every ``record_every`` IMU ticks."""

    t_s: np.ndarray
    pos_err: np.ndarray
    """Truth minus estimate [m], (K, 3)."""
    vel_err: np.ndarray
    att_err: np.ndarray
    """Attitude error rotation vector [rad; map], (K, 3)."""
    euler_err: np.ndarray
    """True minus estimated roll, pitch, yaw [rad], wrapped, (K, 3) (FCND's Euler errors)."""
    yaw_sigma: np.ndarray
    accel_bias_err: np.ndarray
    gyro_bias_err: np.ndarray
    nees: np.ndarray
    pos_sigma: np.ndarray
    """Position sigmas E, N, U [m], (K, 3)."""
    min_eig: np.ndarray
    """Smallest eigenvalue of the covariance, (K,)."""
    asym: np.ndarray
    """max |P - P^T|, (K,)."""
    degraded: np.ndarray
    gps_nis: list[tuple[float, float, bool]] = field(default_factory=list)
    """(t [s], NIS, accepted) of each GPS position update."""
    gps_vel_nis: list[tuple[float, float, bool]] = field(default_factory=list)
    mag_nis: list[float] = field(default_factory=list)
    drag_nis: list[float] = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    dim: int = 0
    final_accel_bias: np.ndarray | None = None
    final_accel_bias_sigma: np.ndarray | None = None
    final_true_accel_bias: np.ndarray | None = None
    errors: list[np.ndarray] = field(default_factory=list)
    """The error state at each record (with ``keep_covariances``)."""
    covariances: list[np.ndarray] = field(default_factory=list)


def perturbed_start(ekf: Ekf, fl: Flight, rng: np.random.Generator,
                    accel_bias: np.ndarray, gyro_bias: np.ndarray,
                    unknown_accel_bias: bool = False) -> None:
    """Initialize ``ekf`` at tick 0 with truth minus a draw from its initial covariance;
    ``unknown_accel_bias``: the accelerometer bias estimate starts at 0 instead (an injected
    bias the filter must find)."""
    P0 = ekf.initial_covariance()
    e = rng.multivariate_normal(np.zeros(ekf.dim), P0)
    if unknown_accel_bias:
        e[9:12] = accel_bias
    q_est = quat_multiply(quat_from_rotation_vector(-e[6:9]), fl.q_WB[0])
    wind = -e[ekf.idx_wind:ekf.idx_wind + 2] if ekf.idx_wind >= 0 else (0.0, 0.0)
    ekf.initialize(int(fl.t_ns[0]), fl.p_W[0] - e[0:3], fl.v_W[0] - e[3:6], q_est,
                   accel_bias=accel_bias - e[9:12], gyro_bias=gyro_bias - e[12:15],
                   wind_W=wind, covariance=P0)


def run_seed(seed: int, duration_s: float = 20.0, *, sensors: SensorConfig | None = None,
             config: EkfConfig | None = None, gps_fault: GpsFault | None = None,
             init: str = 'perturbed', record_every: int = 10, baro: bool = False,
             check: Callable[[Ekf], None] | None = None,
             keep_covariances: bool = False) -> Run:
    """Run the EKF over the first ``duration_s`` of the 30 s flight with ``seed``'s noise.

    ``check(ekf)`` is called after every EKF call (for invariants at every step).
    """
    fl = flight()
    sensors = sensors or SensorConfig()
    config = config or EkfConfig()
    if baro and not config.baro_enabled:
        config = dataclasses.replace(config, baro_enabled=True)
    models = make_sensor_models(sensors, FRAME, seed)
    rates = {k: v for k, v in sensors.rates_hz().items() if baro or k != 'barometer'}
    schedule = SensorSchedule(rates)
    ekf = Ekf(config, FRAME)
    rng = np.random.default_rng([seed, 7])
    truth_accel_bias = np.array(sensors.imu.accel_bias_init)
    truth_gyro_bias = np.array(sensors.imu.gyro_bias_init)
    if init in ('perturbed', 'unknown_accel_bias'):
        perturbed_start(ekf, fl, rng, truth_accel_bias, truth_gyro_bias,
                        unknown_accel_bias=init == 'unknown_accel_bias')
    steps = round(duration_s * NS_PER_S / TICK_NS)
    rec: dict[str, list] = {k: [] for k in ('t', 'pos', 'vel', 'att', 'euler', 'yaw_sigma',
                                            'ba', 'bg', 'nees', 'pos_sigma', 'eig', 'asym',
                                            'deg')}
    run = Run(*([np.zeros(0)] * 13))
    last_imu = None
    for k in range(steps + 1):
        t_ns = int(fl.t_ns[k])
        t_s = t_ns / NS_PER_S
        for kind in schedule.due(t_ns):
            if kind == 'imu':
                last_imu = models.imu.sample(t_s, fl.specific_force_B[k], fl.omega_B[k])
                if t_ns > (ekf.t_ns if ekf.t_ns is not None else -1):
                    ekf.predict_imu(t_ns, last_imu.accel_B, last_imu.gyro_B)
            elif kind == 'gps':
                fix = models.gps.sample(t_s, fl.p_W[k], fl.v_W[k])
                p = fix.p_enu_measured
                if gps_fault is not None:
                    p = gps_fault(t_s, p)
                    if p is None:
                        continue
                lat, lon, alt = FRAME.enu_to_geodetic(p)
                result = ekf.update_gps(t_ns, float(lat), float(lon), float(alt), fix.v_enu,
                                        fix.position_covariance_enu, fix.velocity_covariance)
                run.gps_nis.append((t_s, result.position.nis, result.position.accepted))
                if result.velocity is not None:
                    run.gps_vel_nis.append((t_s, result.velocity.nis, result.velocity.accepted))
            elif kind == 'magnetometer':
                mag = models.magnetometer.sample(t_s, fl.q_WB[k])
                result = ekf.update_mag(t_ns, mag.field_B, mag.field_covariance)
                if result.accepted:
                    run.mag_nis.append(result.nis)
            elif kind == 'barometer':
                z = models.barometer.sample(t_s, fl.p_W[k][2])
                ekf.update_baro(t_ns, z, sensors.barometer.altitude_sigma_m ** 2)
            if check is not None:
                check(ekf)
        if not ekf.initialized or k % record_every:
            continue
        truth = fl.truth(k)
        truth['accel_bias'] = last_imu.accel_bias
        truth['gyro_bias'] = last_imu.gyro_bias
        if baro:
            truth['baro_bias'] = models.barometer.drift_m
        s = ekf.state
        P = ekf.covariance
        e = error_state(ekf, truth, s)
        rec['t'].append(t_s)
        rec['pos'].append(e[0:3])
        rec['vel'].append(e[3:6])
        rec['att'].append(e[6:9])
        rec['euler'].append(wrap_angle(np.subtract(euler_zyx_from_quat(fl.q_WB[k]),
                                                   euler_zyx_from_quat(s.q_WB))))
        rec['yaw_sigma'].append(ekf.sigma_yaw())
        rec['ba'].append(e[9:12])
        rec['bg'].append(e[12:15])
        rec['nees'].append(nees(e, P))
        rec['pos_sigma'].append(np.sqrt(np.diag(P)[0:3]))
        rec['eig'].append(float(np.linalg.eigvalsh(P)[0]))
        rec['asym'].append(float(np.abs(P - P.T).max()))
        rec['deg'].append(ekf.degraded)
        if keep_covariances:
            run.errors.append(e)
            run.covariances.append(P)
    run.t_s = np.array(rec['t'])
    run.pos_err, run.vel_err, run.att_err = (np.array(rec[k]) for k in ('pos', 'vel', 'att'))
    run.euler_err, run.yaw_sigma = np.array(rec['euler']), np.array(rec['yaw_sigma'])
    run.accel_bias_err, run.gyro_bias_err = np.array(rec['ba']), np.array(rec['bg'])
    run.nees, run.pos_sigma = np.array(rec['nees']), np.array(rec['pos_sigma'])
    run.min_eig, run.asym = np.array(rec['eig']), np.array(rec['asym'])
    run.degraded = np.array(rec['deg'])
    run.diagnostics = ekf.diagnostics
    run.dim = ekf.dim
    s = ekf.state
    run.final_accel_bias = s.accel_bias
    run.final_accel_bias_sigma = np.sqrt(np.diag(ekf.covariance)[9:12])
    run.final_true_accel_bias = last_imu.accel_bias
    return run


# -- tests of the harness -----------------------------------------------------------------------
def test_flight_truth_is_what_the_ekf_integrates():
    """Dead reckoning on the flight's noise-free IMU truth with the EKF's own mechanization
    (no aiding) stays on the true path: the harness's truth and the EKF's model agree."""
    fl = flight()
    ekf = Ekf(EkfConfig(drag_fusion=False), FRAME)
    ekf.initialize(0, fl.p_W[0], fl.v_W[0], fl.q_WB[0])
    worst_p, worst_att = 0.0, 0.0
    for k in range(1, round(10.0 * NS_PER_S / TICK_NS)):
        # sample k holds over (t_k-1, t_k]: the mean of the interval's two ends is closer
        ekf.predict_imu(int(fl.t_ns[k]), 0.5 * (fl.specific_force_B[k - 1]
                                                + fl.specific_force_B[k]),
                        0.5 * (fl.omega_B[k - 1] + fl.omega_B[k]))
        s = ekf.state
        worst_p = max(worst_p, float(np.linalg.norm(s.p_W - fl.p_W[k])))
        worst_att = max(worst_att, float(np.linalg.norm(attitude_error(fl.q_WB[k], s.q_WB))))
    assert worst_p < 0.05
    assert worst_att < 1e-3


def test_flight_exercises_the_filter():
    """The flight moves: speeds, accelerations and a full heading turn."""
    fl = flight()
    speed = np.linalg.norm(fl.v_W[:, :2], axis=1)
    assert speed.max() > 2.5
    R_end = rotation_matrix(fl.q_WB[-1])
    assert abs(math.atan2(R_end[1, 0], R_end[0, 0])) < 2.0  # turned past +-pi
    assert np.abs(fl.specific_force_B[:, :2]).max() < 1.5  # thrust along body z: only drag


@pytest.mark.parametrize('seed', [0])
def test_run_seed_records_a_consistent_run(seed):
    run = run_seed(seed, duration_s=2.0)
    assert run.nees.shape == run.t_s.shape
    assert np.isfinite(run.nees).all()

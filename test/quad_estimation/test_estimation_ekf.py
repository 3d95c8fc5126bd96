"""The EKF core (quad_estimation.ekf) on its own: models, gates, resets, bad input, invariants.

A still vehicle (hovering, or resting) with FCND sensor noise drawn here keeps these tests fast;
the Monte Carlo acceptance on the simulator's flight is in test_estimation_acceptance.py.
"""
from __future__ import annotations

import dataclasses
import json
import math

import numpy as np
import pytest

from quad_common import atmosphere
from quad_common.geodesy import LocalFrame
from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_euler_zyx,
    quat_from_rotation_vector,
    quat_multiply,
    rotation_matrix,
)
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG
from quad_estimation.benchmarks import ekf_benchmarks
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import (
    IDX_P,
    IDX_THETA,
    IDX_V,
    STATUS_NO_FIX,
    Ekf,
    drag_jacobian,
    drag_specific_force,
    mag_yaw_jacobian,
    mag_yaw_residual,
)
from quad_estimation.evaluation import error_state

FRAME = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
G = 9.80665
IMU_NS = 2_000_000
FIELD_W = np.array(EkfConfig().mag_field_enu_tesla)
ACCEL_SIGMA = np.array([0.5, 0.5, 1.5])
GYRO_SIGMA = 0.5
GPS_SIGMA = np.array([0.7, 0.7, 2.0])
GPS_VEL_SIGMA = np.array([0.1, 0.1, 0.3])
MAG_SIGMA = 2.3e-6
BARO_SIGMA = 0.1
#: The barometer's variance [Pa^2] near sea level: 0.1 m through dp/dh = -12.01 Pa/m.
BARO_VAR_PA2 = (atmosphere.pressure_gradient_pa_per_m(10.0) * BARO_SIGMA) ** 2


class Still:
    """A vehicle holding still at ``p_W`` with attitude ``q_WB`` (hovering: the specific force
    is gravity's reaction), read by FCND-noise sensors at 500 / 100 / 10 Hz."""

    def __init__(self, seed: int = 0, p_W=(0.0, 0.0, 10.0), rpy=(0.0, 0.0, 0.0)) -> None:
        self.rng = np.random.default_rng(seed)
        self.p_W = np.array(p_W, dtype=float)
        self.q_WB = quat_from_euler_zyx(*rpy)
        self.R = rotation_matrix(self.q_WB)
        self.t_ns = 0

    def imu(self) -> tuple[np.ndarray, np.ndarray]:
        accel = self.R.T @ np.array([0.0, 0.0, G]) + ACCEL_SIGMA * self.rng.standard_normal(3)
        return accel, GYRO_SIGMA * self.rng.standard_normal(3)

    def mag(self) -> np.ndarray:
        return self.R.T @ FIELD_W + MAG_SIGMA * self.rng.standard_normal(3)

    def gps(self, offset_W=(0.0, 0.0, 0.0)) -> tuple[float, float, float, np.ndarray]:
        p = self.p_W + np.asarray(offset_W) + GPS_SIGMA * self.rng.standard_normal(3)
        lat, lon, alt = FRAME.enu_to_geodetic(p)
        return float(lat), float(lon), float(alt), GPS_VEL_SIGMA * self.rng.standard_normal(3)

    def baro(self, offset_m: float = 0.0) -> float:
        """A static pressure [Pa] at the height, read ``offset_m`` high, with 0.1 m noise."""
        return atmosphere.pressure_pa(FRAME.alt0_m + self.p_W[2] + offset_m
                                      + BARO_SIGMA * self.rng.standard_normal())

    def step(self, ekf: Ekf, gps: bool = True, offset_W=(0.0, 0.0, 0.0),
             baro: float | None = None) -> list:
        """One IMU period; the magnetometer, the GPS and (``baro``: a reading that much high)
        the barometer when due. Returns the results."""
        self.t_ns += IMU_NS
        k = self.t_ns // IMU_NS
        out = [ekf.predict_imu(self.t_ns, *self.imu())]
        if k % 5 == 0:
            out.append(ekf.update_mag(self.t_ns, self.mag(), (MAG_SIGMA ** 2,) * 3))
            if baro is not None:
                out.append(ekf.update_baro(self.t_ns, self.baro(baro), BARO_VAR_PA2))
        if gps and k % 50 == 0:
            lat, lon, alt, v = self.gps(offset_W)
            out.append(ekf.update_gps(self.t_ns, lat, lon, alt, v, GPS_SIGMA ** 2,
                                      GPS_VEL_SIGMA ** 2))
        return out

    def run(self, ekf: Ekf, seconds: float, **kwargs) -> list:
        out = []
        for _ in range(round(seconds * 1e9 / IMU_NS)):
            out += self.step(ekf, **kwargs)
        return out

    def truth(self) -> dict[str, np.ndarray]:
        return {'p_W': self.p_W, 'v_W': np.zeros(3), 'q_WB': self.q_WB}


def started(still: Still, config: EkfConfig | None = None) -> Ekf:
    """An EKF initialized at the truth with the default initial covariance."""
    ekf = Ekf(config or EkfConfig(), FRAME)
    ekf.initialize(still.t_ns, still.p_W, (0.0, 0.0, 0.0), still.q_WB)
    return ekf


def assert_healthy(ekf: Ekf) -> None:
    s = ekf.state
    for value in (s.p_W, s.v_W, s.q_WB, s.accel_bias, s.gyro_bias, s.wind_W):
        assert np.isfinite(value).all()
    P = ekf.covariance
    assert np.isfinite(P).all()
    np.testing.assert_array_equal(P, P.T)
    np.linalg.cholesky(P)  # positive definite


def assert_consistent(ekf: Ekf, truth: dict, bound: float = 3.5) -> None:
    """Each error component within ``bound`` of its sigma."""
    e = error_state(ekf, truth)
    sigma = np.sqrt(np.diag(ekf.covariance))
    worst = np.abs(e[:9]) / sigma[:9]
    assert worst.max() < bound, f'errors / sigma {np.round(worst, 2)}'


# -- measurement models ---------------------------------------------------------------------
@pytest.mark.parametrize('rpy', [(0.0, 0.0, 0.3), (0.3, -0.2, 2.9), (-0.5, 0.4, -3.0)])
def test_mag_jacobian_matches_finite_differences(rpy):
    q_est = quat_from_euler_zyx(*rpy)
    R_est = rotation_matrix(q_est)
    jac = np.array(mag_yaw_jacobian(FIELD_W))
    for axis in range(3):
        dtheta = np.zeros(3)
        dtheta[axis] = 1e-6
        R_true = rotation_matrix(quat_multiply(quat_from_rotation_vector(dtheta), q_est))
        field_B = R_true.T @ FIELD_W
        assert mag_yaw_residual(R_est, field_B, FIELD_W) / 1e-6 == pytest.approx(
            jac[axis], rel=1e-4, abs=1e-6)


def test_mag_residual_wraps_across_pi():
    """Estimate 3.10 rad, true heading -3.10 rad (just past +pi, counter-clockwise): the
    residual is +0.083 rad, not -6.2 rad; and the other way round -0.083 rad."""
    at = [rotation_matrix(quat_from_euler_zyx(0.0, 0.0, yaw)) for yaw in (3.10, -3.10)]
    residual = mag_yaw_residual(at[0], at[1].T @ FIELD_W, FIELD_W)
    assert residual == pytest.approx(2 * math.pi - 6.20, abs=1e-9)
    residual = mag_yaw_residual(at[1], at[0].T @ FIELD_W, FIELD_W)
    assert residual == pytest.approx(6.20 - 2 * math.pi, abs=1e-9)


def test_drag_jacobian_matches_finite_differences():
    q = quat_from_euler_zyx(0.2, -0.1, 1.2)
    R = rotation_matrix(q)
    v, wind, bias = np.array([3.0, -2.0, 0.5]), np.array([1.0, 0.5]), np.array([0.1, -0.2, 0.0])
    D = np.diag([0.1, 0.1, 0.15]) / 0.5
    d_v, d_theta, d_wind = drag_jacobian(R, v, wind, D)
    base = drag_specific_force(R, v, wind, bias, D)
    eps = 1e-6
    for i in range(3):
        dv = np.zeros(3)
        dv[i] = eps
        np.testing.assert_allclose((drag_specific_force(R, v + dv, wind, bias, D) - base) / eps,
                                   d_v[:, i], atol=1e-6)
        R_true = rotation_matrix(quat_multiply(quat_from_rotation_vector(dv), q))
        np.testing.assert_allclose(
            (drag_specific_force(R_true, v, wind, bias, D) - base) / eps, d_theta[:, i],
            atol=1e-5)
    for i in range(2):
        dw = np.zeros(2)
        dw[i] = eps
        np.testing.assert_allclose((drag_specific_force(R, v, wind + dw, bias, D) - base) / eps,
                                   d_wind[:, i], atol=1e-6)


def test_transition_matrix_propagates_small_errors():
    """Two filters a small error apart, fed the same IMU sample, stay F * error apart."""
    rng = np.random.default_rng(3)
    q = quat_from_euler_zyx(0.3, -0.2, 1.0)
    a = Ekf(EkfConfig(drag_fusion=False, baro_enabled=False), FRAME)
    b = Ekf(EkfConfig(drag_fusion=False, baro_enabled=False), FRAME)
    a.initialize(0, (1.0, 2.0, 3.0), (2.0, -1.0, 0.5), q, accel_bias=(0.1, 0.0, -0.1),
                 gyro_bias=(0.01, -0.02, 0.0))
    e0 = 1e-5 * rng.standard_normal(15)
    sa = a.state
    b.initialize(0, sa.p_W + e0[0:3], sa.v_W + e0[3:6],
                 quat_multiply(quat_from_rotation_vector(e0[6:9]), q),
                 accel_bias=sa.accel_bias + e0[9:12], gyro_bias=sa.gyro_bias + e0[12:15])
    accel, gyro = np.array([1.0, -2.0, 10.0]), np.array([0.5, -0.3, 1.0])
    a.predict_imu(10_000_000, accel, gyro)
    b.predict_imu(10_000_000, accel, gyro)
    sb = b.state
    e1 = error_state(a, {'p_W': sb.p_W, 'v_W': sb.v_W, 'q_WB': sb.q_WB,
                         'accel_bias': sb.accel_bias, 'gyro_bias': sb.gyro_bias})
    np.testing.assert_allclose(e1, a._F @ e0, atol=2e-9)  # noqa: SLF001 (the filter's F)


def test_drag_is_fused_in_the_air_and_not_on_the_ground():
    """On the ground the ground holds the vehicle, not drag (drag_min_height_m)."""
    air, ground = Still(4), Still(4, p_W=(0.0, 0.0, 0.0))
    flying, resting = started(air), started(ground)
    air.run(flying, 2.0)
    ground.run(resting, 2.0)
    assert flying.stats['drag'].accepted >= 90  # 50 Hz for 2 s, a few gated
    assert resting.stats['drag'].accepted + resting.stats['drag'].rejected == 0
    assert 'not fused below 0.5 m' in resting.stats['drag'].last_reason
    anywhere = started(Still(4, p_W=(0.0, 0.0, 0.0)), EkfConfig(drag_min_height_m=0.0))
    Still(4, p_W=(0.0, 0.0, 0.0)).run(anywhere, 2.0)
    assert anywhere.stats['drag'].accepted >= 90


# -- filterpy usage -------------------------------------------------------------------------
def test_error_state_stays_a_zero_1d_vector():
    """filterpy's x is the error state: 1-D (no (n, 1) broadcasting), zero between steps."""
    still = Still(1)
    ekf = started(still)
    still.run(ekf, 1.0)
    assert ekf._kf.x.shape == (ekf.dim,)  # noqa: SLF001
    assert not ekf._kf.x.any()  # noqa: SLF001
    assert ekf.dim == 18  # 15 + 2 wind states with the drag model + the barometer's offset


def test_state_sizes_follow_the_options():
    assert Ekf(EkfConfig(drag_fusion=False, baro_enabled=False), FRAME).dim == 15
    assert Ekf(EkfConfig(drag_fusion=True, baro_enabled=False), FRAME).dim == 17
    assert Ekf(EkfConfig(drag_fusion=False), FRAME).dim == 16
    assert Ekf(EkfConfig(), FRAME).dim == 18 and EkfConfig().baro_enabled


# -- initialization -------------------------------------------------------------------------
@pytest.mark.parametrize('rpy', [(0.0, 0.0, 0.0), (0.1, -0.05, 2.0), (0.0, 0.0, -3.1)])
def test_initializes_from_the_first_fix_accelerometer_and_magnetometer(rpy):
    still = Still(2, rpy=rpy)
    ekf = Ekf(EkfConfig(), FRAME)
    results = still.run(ekf, 0.05)  # 25 IMU samples: not enough yet
    assert not ekf.initialized
    assert any(isinstance(r, str) and 'not initialized' in r for r in results)
    still.run(ekf, 0.2)
    assert ekf.initialized
    assert_healthy(ekf)
    assert_consistent(ekf, still.truth(), bound=3.0)
    roll, pitch, yaw = euler_zyx_from_quat(ekf.state.q_WB)
    assert abs(roll - rpy[0]) < 0.05 and abs(pitch - rpy[1]) < 0.05
    assert abs(math.remainder(yaw - rpy[2], 2 * math.pi)) < 0.3


def test_waits_for_the_magnetometer_before_initializing():
    still = Still(3)
    ekf = Ekf(EkfConfig(), FRAME)
    for _ in range(60):
        still.t_ns += IMU_NS
        ekf.predict_imu(still.t_ns, *still.imu())
    lat, lon, alt, v = still.gps()
    result = ekf.update_gps(still.t_ns, lat, lon, alt, v)
    assert not result.accepted and 'magnetometer' in result.reason
    ekf.update_mag(still.t_ns, still.mag())
    result = ekf.update_gps(still.t_ns + 1, lat, lon, alt, v)
    assert result.accepted and ekf.initialized


def test_converges_and_stays_consistent_in_hover():
    still = Still(4, rpy=(0.05, 0.02, 1.0))
    ekf = Ekf(EkfConfig(), FRAME)
    still.run(ekf, 20.0)
    assert_healthy(ekf)
    assert_consistent(ekf, still.truth())
    assert np.linalg.norm(ekf.state.p_W - still.p_W) < 1.0
    assert not ekf.degraded


# -- gating, steps, drift, degraded ----------------------------------------------------------
def test_outliers_are_gated_per_sensor():
    still = Still(5)
    ekf = started(still)
    still.run(ekf, 5.0)
    far = still.gps(offset_W=(40.0, 0.0, 0.0))
    result = ekf.update_gps(still.t_ns + 1, *far[:3], far[3], GPS_SIGMA ** 2, GPS_VEL_SIGMA ** 2)
    assert not result.position.accepted and result.position.nis > 16.27
    assert 'gated' in result.position.reason
    assert result.velocity is not None and result.velocity.accepted  # velocity is fine
    turned = rotation_matrix(quat_from_euler_zyx(0.0, 0.0, 1.0)).T @ FIELD_W
    result = ekf.update_mag(still.t_ns + 2, turned)
    assert not result.accepted and result.nis > 10.83
    assert ekf.diagnostics['gps_position']['rejected'] >= 1
    assert_healthy(ekf)


def test_a_short_gps_glitch_is_rejected_and_a_lasting_step_is_reset_to():
    still = Still(6)
    ekf = started(still)
    still.run(ekf, 5.0)
    glitch = still.run(ekf, 3.0, offset_W=(10.0, 0.0, 0.0))
    positions = [r.position for r in glitch if hasattr(r, 'position')]
    assert all(not r.accepted for r in positions)
    assert np.linalg.norm(ekf.state.p_W - still.p_W) < 1.0
    still.run(ekf, 2.0)  # back to normal: accepted again
    assert ekf.diagnostics['gps_position']['resets'] == 0
    # a genuine step: rejected until gps_reset_after_s, then taken
    step = still.run(ekf, 7.0, offset_W=(15.0, 0.0, 0.0))
    positions = [r.position for r in step if hasattr(r, 'position')]
    reset = [i for i, r in enumerate(positions) if 'reset' in r.reason]
    assert len(reset) == 1
    assert 5.0 <= (reset[0] + 1) * 0.1 <= 5.3  # fixes are 0.1 s apart
    assert all(r.accepted for r in positions[reset[0]:])
    assert abs(ekf.state.p_W[0] - (still.p_W[0] + 15.0)) < 1.5
    assert ekf.diagnostics['gps_position']['resets'] == 1
    assert_healthy(ekf)


def test_a_slow_gps_drift_is_detected():
    """A receiver walking away at 0.3 m/s while the vehicle holds still: each fix passes the
    gate for a while, but the innovations all point one way; the drift test catches it
    before the estimate has followed the GPS by 2 m."""
    still = Still(7)
    ekf = started(still)
    still.run(ekf, 10.0)
    alarm_at = None
    for k in range(200):
        still.run(ekf, 0.1, offset_W=(0.3 * 0.1 * k, 0.0, 0.0))
        if ekf.drift_alarm and alarm_at is None:
            alarm_at = k * 0.1
            error_at_alarm = abs(ekf.state.p_W[0] - still.p_W[0])
    assert alarm_at is not None and alarm_at < 8.0
    assert error_at_alarm < 2.0
    assert ekf.diagnostics['gps_drift_alarms'] >= 1
    assert_healthy(ekf)


def test_degraded_after_5s_without_gps_and_the_covariance_keeps_growing():
    still = Still(8)
    ekf = started(still)
    still.run(ekf, 5.0)
    sigmas = []
    flags = []
    for _ in range(80):  # 8 s without GPS
        still.run(ekf, 0.1, gps=False)
        sigmas.append(math.sqrt(ekf.covariance[IDX_P, IDX_P]))
        flags.append(ekf.degraded)
    assert not any(flags[:48]) and all(flags[52:])  # flagged at 5 s
    assert all(b >= a for a, b in zip(sigmas, sigmas[1:], strict=False))
    assert sigmas[-1] > 2 * sigmas[0]
    assert_consistent(ekf, still.truth())
    still.run(ekf, 1.0)
    assert not ekf.degraded


# -- bad input --------------------------------------------------------------------------------
def test_bad_imu_samples_are_rejected_and_leave_the_state_alone():
    still = Still(9)
    ekf = started(still)
    still.run(ekf, 1.0)
    before = ekf.state
    t = still.t_ns
    for accel, gyro in (((math.nan, 0.0, 9.8), (0.0, 0.0, 0.0)),
                        ((0.0, 0.0, 9.8), (0.0, math.inf, 0.0)),
                        ((0.0, 0.0), (0.0, 0.0, 0.0)),
                        ('abc', (0.0, 0.0, 0.0)),
                        (None, None)):
        reason = ekf.predict_imu(t + IMU_NS, accel, gyro)
        assert isinstance(reason, str) and reason
    assert 'backwards' in ekf.predict_imu(t - IMU_NS, *still.imu())
    assert 'repeated' in ekf.predict_imu(t, *still.imu())
    assert 'integer' in ekf.predict_imu(float(t + IMU_NS), *still.imu())
    np.testing.assert_array_equal(ekf.state.p_W, before.p_W)
    assert ekf.state.t_ns == t
    assert ekf.diagnostics['imu']['rejected'] == 8
    still.run(ekf, 1.0)
    assert_healthy(ekf)


def test_a_clipped_accelerometer_reading_raises_the_velocity_uncertainty():
    """A hard touchdown clips the accelerometer: the velocity change beyond the range is
    lost, so the filter must stop trusting its velocity (and take the GPS's again)."""
    still = Still(4)
    ekf = started(still)
    still.run(ekf, 1.0)
    config = EkfConfig()
    before = np.diag(ekf.covariance)[IDX_V:IDX_V + 3].copy()
    still.t_ns += IMU_NS
    note = ekf.predict_imu(still.t_ns, (0.0, 0.0, config.accel_clip_mps2), (0.0, 0.0, 0.0))
    assert note and 'clipped' in note
    after = np.diag(ekf.covariance)[IDX_V:IDX_V + 3]
    # along the clipped axis (body z, level: map z) the clip's (1 m/s)^2; the propagation
    # itself adds far less, and the horizontal velocity stays as certain as it was
    assert after[2] - before[2] == pytest.approx(config.clip_velocity_sigma_mps ** 2, rel=0.01)
    assert np.all(after[:2] - before[:2] < 0.01 * config.clip_velocity_sigma_mps ** 2)
    assert ekf.diagnostics['accel_clipped'] == 1
    still.run(ekf, 0.2)  # readings inside the range raise nothing
    assert ekf.diagnostics['accel_clipped'] == 1
    assert_healthy(ekf)
    # with the check off, the same reading is an ordinary one
    off = started(Still(4), dataclasses.replace(EkfConfig(), accel_clip_mps2=0.0))
    assert off.predict_imu(IMU_NS, (0.0, 0.0, config.accel_clip_mps2), (0.0, 0.0, 0.0)) \
        is None
    assert off.diagnostics['accel_clipped'] == 0


def test_an_imu_gap_is_bridged_honestly():
    still = Still(10)
    ekf = started(still)
    still.run(ekf, 2.0)
    var_before = ekf.covariance[IDX_V, IDX_V]
    still.t_ns += 500_000_000  # half a second without IMU samples
    note = ekf.predict_imu(still.t_ns, *still.imu())
    assert note and 'gap' in note
    assert ekf.covariance[IDX_V, IDX_V] > var_before + 0.5 * 0.02236 ** 2
    still.run(ekf, 1.0)
    assert_healthy(ekf)
    assert_consistent(ekf, still.truth())


@pytest.mark.parametrize('jump_s', [30.0, -5.0, 1e9])
def test_a_clock_jump_restarts_the_filter_which_reinitializes(jump_s):
    """A jump the IMU cannot bridge (a long dropout, a restarted clock, a corrupt stamp)
    restarts the filter instead of integrating across it or rejecting every later sample."""
    still = Still(17, rpy=(0.0, 0.0, 1.0))
    ekf = started(still)
    still.run(ekf, 2.0)
    still.t_ns += round(jump_s * 1e9)
    reason = ekf.predict_imu(still.t_ns, *still.imu())
    assert reason and 'restarted' in reason
    assert not ekf.initialized and ekf.diagnostics['restarts'] == 1
    still.run(ekf, 1.0)
    assert ekf.initialized
    still.run(ekf, 3.0)
    assert_healthy(ekf)
    assert_consistent(ekf, still.truth())


def test_bad_gps_fixes_are_rejected_or_use_the_configured_noise():
    still = Still(11)
    ekf = started(still)
    still.run(ekf, 3.0)
    t = still.t_ns
    lat, lon, alt, v = still.gps()
    no_fix = ekf.update_gps(t + 1, lat, lon, alt, v, status=STATUS_NO_FIX)
    assert not no_fix.accepted and 'no fix' in no_fix.reason
    nan = ekf.update_gps(t + 2, math.nan, lon, alt, v)
    assert not nan.position.accepted
    unknown = ekf.update_gps(t + 3, lat, lon, alt, v, position_covariance=[-1.0] * 9,
                             velocity_covariance=np.zeros(9))
    assert unknown.position.accepted and 'configured noise' in unknown.position.reason
    assert unknown.velocity.accepted and 'configured noise' in unknown.velocity.reason
    bad_velocity = ekf.update_gps(t + 4, lat, lon, alt, (0.0, math.nan, 0.0))
    assert bad_velocity.position.accepted and not bad_velocity.velocity.accepted
    backwards = ekf.update_gps(t + 3, lat, lon, alt, v)
    assert not backwards.position.accepted and 'backwards' in backwards.position.reason
    stale = ekf.update_gps(t - 300_000_000 + 5, lat, lon, alt)
    assert not stale.position.accepted
    late = ekf.update_gps(t + 300_000_000, lat, lon, alt)
    assert not late.position.accepted and 'ahead' in late.position.reason
    assert not ekf.update_gps(t + 6, lat, lon, alt, status=True).accepted
    assert not ekf.update_gps(t + 7, 'north', lon, alt).accepted
    still.run(ekf, 2.0)
    assert_healthy(ekf)
    assert_consistent(ekf, still.truth())


def test_bad_magnetometer_and_barometer_readings_are_rejected():
    still = Still(12)
    ekf = started(still)
    still.run(ekf, 2.0)
    t = still.t_ns
    assert not ekf.update_mag(t + 1, (math.nan, 0.0, 0.0)).accepted
    assert not ekf.update_mag(t + 2, still.mag() * 1e6).accepted  # microtesla, not tesla
    unknown = ekf.update_mag(t + 3, still.mag(), [-1.0, 0, 0, 0, 0, 0, 0, 0, 0])
    assert unknown.accepted and 'configured noise' in unknown.reason
    assert not ekf.update_mag(t + 2, still.mag()).accepted  # backwards
    for pressure in (math.nan, math.inf, -5.0, 0.0, 10.0, 2e5, 'high'):  # 10 Pa: 36 km up
        result = ekf.update_baro(t + 4, pressure)
        assert not result.accepted and 'pressure' in result.reason, (pressure, result)
    assert 'not initialized' in Ekf(EkfConfig(), FRAME).update_baro(t, still.baro()).reason
    off = started(still, EkfConfig(baro_enabled=False))
    assert 'disabled' in off.update_baro(t + 4, still.baro()).reason
    assert_healthy(ekf)


def test_barometer_offset_is_estimated():
    """A barometer reading 37 m high (a QNH altimeter, not the height above the map origin):
    its offset is found, and the GPS keeps the height."""
    still = Still(13)
    ekf = started(still)
    offset = 37.0
    still.run(ekf, 5.0, baro=offset)
    sigma = math.sqrt(ekf.covariance[-1, -1])
    assert abs(ekf.state.baro_bias - offset) < 3 * sigma and sigma < 0.6
    assert abs(ekf.state.p_W[2] - still.p_W[2]) < 3 * math.sqrt(ekf.covariance[2, 2])
    assert ekf.stats['barometer'].accepted > 0.99 * 5.0 * 100
    assert not ekf.update_baro(still.t_ns + 1, math.nan).accepted
    assert_healthy(ekf)


def test_the_first_reading_fixes_the_offset_with_the_heights_uncertainty():
    """offset = reading - height, its error the height's and the reading's: var(b) = P_zz +
    R, cov(b, z) = -P_zz, and with every other state as the height's, negatively."""
    still = Still(21)
    ekf = started(still)
    still.run(ekf, 1.0)
    P = ekf.covariance
    reading = still.baro(2.5)
    z = atmosphere.altitude_m(reading) - FRAME.alt0_m
    var = BARO_VAR_PA2 / atmosphere.pressure_gradient_pa_per_m(z + FRAME.alt0_m) ** 2
    assert var == pytest.approx(BARO_SIGMA ** 2, rel=1e-3)
    result = ekf.update_baro(still.t_ns + 1, reading, BARO_VAR_PA2)
    assert result.accepted and 'initialized' in result.reason
    after = ekf.covariance
    assert ekf.state.baro_bias == pytest.approx(z - ekf.state.p_W[2])
    assert ekf.state.p_W[2] == pytest.approx(still.p_W[2], abs=3 * math.sqrt(P[2, 2]))
    np.testing.assert_allclose(after[-1, -1], P[2, 2] + var, rtol=1e-12)
    np.testing.assert_allclose(after[-1, :-1], -P[2, :-1], rtol=1e-12)
    np.testing.assert_array_equal(after[:-1, :-1], P[:-1, :-1])  # nothing else moved
    assert_healthy(ekf)


def test_the_barometer_holds_the_height_without_gps():
    """20 s of hover without GPS: with the barometer the height stays within 0.3 m and its
    sigma under 0.5 m; without, the height is the accelerometer's double integral (FCND's
    1.5 m/s^2 vertical noise) and its sigma passes 2 m."""
    runs = {}
    for baro in (True, False):
        still = Still(22)
        ekf = started(still, EkfConfig(baro_enabled=baro))
        still.run(ekf, 5.0, baro=0.0)  # GPS and barometer: the offset is learnt
        still.run(ekf, 20.0, gps=False, baro=0.0)
        runs[baro] = (abs(ekf.state.p_W[2] - still.p_W[2]), math.sqrt(ekf.covariance[2, 2]))
        assert_healthy(ekf)
    (error, sigma), (error_off, sigma_off) = runs[True], runs[False]
    assert error < 0.3 and sigma < 0.5
    assert sigma_off > 2.0 and error_off < 3 * sigma_off


def test_a_pressure_step_is_gated_then_taken_as_a_new_offset():
    """A reading 5 m low (60 Pa: a sensor fault or a pressure step) is rejected at the
    chi-square gate, every reading of it, until the run of rejections has lasted
    baro_reset_after_s: then the offset is fixed anew and the readings are taken again; the
    height stays the GPS's throughout."""
    still = Still(23)
    ekf = started(still)
    still.run(ekf, 3.0, baro=0.0)
    stats = ekf.stats['barometer']
    accepted, rejected = stats.accepted, stats.rejected
    still.run(ekf, 4.0, baro=-5.0)
    assert (stats.accepted, stats.rejected) == (accepted, rejected + 400)  # 100 Hz for 4 s
    assert 'gated' in stats.last_reason and stats.last_nis > 100 and stats.resets == 0
    still.run(ekf, 1.5, baro=-5.0)  # 5 s of rejections: reset
    assert stats.resets == 1 and 'reset after 5.0 s' in stats.last_reason
    assert ekf.state.baro_bias == pytest.approx(-5.0, abs=0.6)
    before = stats.accepted
    still.run(ekf, 1.0, baro=-5.0)
    assert stats.accepted - before >= 95  # 100 readings, the gate's 0.1 % aside
    assert abs(ekf.state.p_W[2] - still.p_W[2]) < 1.0
    assert_healthy(ekf)


@pytest.mark.parametrize('height, near', [(0.5, True), (3.0, False)])
def test_readings_low_near_the_ground_go_through_the_dead_zone(height, near):
    """Below baro_ground_effect_height_m (1.5 m) readings 0.25 m low (rotor wash), inside the
    1 m dead zone, are not fused: the barometer's height stays where it was; readings high
    are fused there, as readings low are higher up. The price: readings at the truth go
    through the dead zone whenever their noise puts them below the estimate, so near the
    ground the barometer's height creeps up (the noise's upper spread; bounded by the dead
    zone), where higher up it holds to centimetres."""
    error, moved, dead = {}, {}, {}
    for offset in (0.0, -0.25, 0.25):
        still = Still(24, p_W=(0.0, 0.0, height))
        ekf = started(still)
        still.run(ekf, 3.0, baro=0.0)  # the offset learnt (its first reading fixes it)
        z0 = float(ekf.state.p_W[2] + ekf.state.baro_bias)
        zoned = ekf.diagnostics['barometer']['dead_zoned']
        still.run(ekf, 2.0, baro=offset)
        z1 = float(ekf.state.p_W[2] + ekf.state.baro_bias)
        error[offset], moved[offset] = z1 - height, z1 - z0  # the true offset is 0
        diag = ekf.diagnostics['barometer']
        dead[offset] = diag['dead_zoned'] - zoned
        assert diag['ground_effect'] is near and ekf.stats['barometer'].rejected < 10
        assert_healthy(ekf)
    if near:
        assert abs(moved[-0.25]) < 0.1 and dead[-0.25] >= 195  # of 200 readings
        assert 0.05 < error[0.0] < 0.6 and dead[0.0] > 100  # the creep
        assert error[0.25] > error[0.0] + 0.15  # high readings pull it up
    else:
        assert error[-0.25] == pytest.approx(-0.25, abs=0.05) and abs(error[0.0]) < 0.05
        assert error[0.25] == pytest.approx(0.25, abs=0.05)
        assert dead == {0.0: 0, -0.25: 0, 0.25: 0}


def test_a_barrage_of_bad_input_never_gives_nan():
    still = Still(14)
    ekf = Ekf(EkfConfig(), FRAME)
    rng = np.random.default_rng(14)
    junk = [math.nan, math.inf, -math.inf, -1.0, 0.0, 1e300, -1e300]
    for _ in range(3000):
        choice = rng.integers(12)
        t = still.t_ns + int(rng.integers(-3, 3)) * IMU_NS
        if choice < 6:
            still.step(ekf)
        elif choice == 6:
            ekf.predict_imu(t, rng.choice(junk, 3), rng.choice(junk, 3))
        elif choice == 7:
            ekf.update_gps(t, *rng.choice(junk, 3), rng.choice(junk, 3), rng.choice(junk, 9),
                           rng.choice(junk, 3), status=int(rng.integers(-2, 3)))
        elif choice == 8:
            ekf.update_mag(t, rng.choice(junk, 3), rng.choice(junk, 3))
        elif choice == 9:
            ekf.update_gps_velocity(t, rng.choice(junk, 3))
        elif choice == 10:
            ekf.update_baro(t, float(rng.choice(junk)), float(rng.choice(junk)))
        else:
            lat, lon, alt, v = still.gps()
            ekf.update_gps(t, lat, lon, alt, v, -np.ones(9), -np.ones(9))
    assert ekf.initialized
    assert_healthy(ekf)
    json.dumps(ekf.diagnostics, allow_nan=False)


def test_covariance_is_symmetric_positive_definite_after_every_call():
    still = Still(15, rpy=(0.1, 0.1, 3.0))
    ekf = Ekf(EkfConfig(), FRAME)
    for k in range(round(12.0 * 500)):
        offset = (10.0, 0.0, 0.0) if 3000 <= k < 4500 else (0.0, 0.0, 0.0)
        for _ in still.step(ekf, gps=not 1500 <= k < 2500, offset_W=offset,
                            baro=-5.0 if 5000 <= k < 5500 else 0.0):
            pass
        if ekf.initialized:
            P = ekf._kf.P  # noqa: SLF001 (checked in place: no copy per step)
            assert (P == P.T).all()
            np.linalg.cholesky(P)


# -- outputs ----------------------------------------------------------------------------------
def test_outputs_for_the_node():
    still = Still(16, rpy=(0.0, 0.0, 0.5))
    ekf = started(still)
    still.run(ekf, 2.0)
    pose, twist = ekf.odometry_covariances()
    for cov in (pose, twist):
        assert cov.shape == (6, 6)
        np.testing.assert_allclose(cov, cov.T, atol=1e-15)
        np.linalg.cholesky(cov)
    np.testing.assert_allclose(pose[3:, 3:], ekf.covariance[IDX_THETA:IDX_THETA + 3,
                                                            IDX_THETA:IDX_THETA + 3])
    assert ekf.sigma_yaw() == pytest.approx(math.sqrt(ekf.covariance[8, 8]), rel=1e-2)
    d = ekf.diagnostics
    assert set(d) >= {'imu', 'gps_position', 'gps_velocity', 'magnetometer', 'drag',
                      'degraded', 'initialized', 'gps_drift_alarms'}
    json.dumps(d, allow_nan=False)
    assert ekf.state.omega_B.shape == (3,)


def test_constructor_and_initialize_reject_nonsense():
    with pytest.raises(TypeError):
        Ekf(EkfConfig())
    with pytest.raises(TypeError):
        Ekf({'gate_probability': 0.9}, FRAME)
    ekf = Ekf(EkfConfig(), FRAME)
    with pytest.raises(ValueError):
        ekf.initialize(0, (0, 0, math.nan), (0, 0, 0), (0, 0, 0, 1))
    with pytest.raises(ValueError):
        ekf.initialize(0, (0, 0, 0), (0, 0, 0), (0, 0, 0, 0))
    with pytest.raises(ValueError):
        ekf.initialize(0, (0, 0, 0), (0, 0, 0), (0, 0, 0, 1), covariance=-np.eye(17))


def test_the_step_benchmark_times_every_kind_of_step():
    """The benchmark behind issue 6's <= 100 us per IMU prediction step. The bar itself is
    checked by running it (``quad bench ekf --json``, recorded in docs/benchmarks.md), not by
    a timed test: on a loaded CI machine the times say more about the load than the code."""
    bench = ekf_benchmarks(duration_s=2.0)
    assert bench['target_predict_us'] == 100.0
    kinds = ('predict', 'predict_with_drag', 'gps_update', 'mag_update', 'baro_update')
    # 2 s at the simulator's rates: 500 IMU samples (250 Hz), a drag update every fifth (50 Hz),
    # 20 fixes (10 Hz), 200 magnetometer and barometer samples (100 Hz)
    assert {k: bench[k]['count'] for k in kinds} == {
        'predict': 400, 'predict_with_drag': 100, 'gps_update': 20, 'mag_update': 200,
        'baro_update': 200}
    assert bench['config']['states'] == 18 and bench['config']['baro']
    assert {k: bench['config'][k] for k in ('imu_rate_hz', 'mag_rate_hz', 'baro_rate_hz',
                                            'gps_rate_hz')} == {
        'imu_rate_hz': 250.0, 'mag_rate_hz': 100.0, 'baro_rate_hz': 100.0, 'gps_rate_hz': 10.0}
    for kind in kinds:
        assert 0 < bench[kind]['median_us'] <= bench[kind]['p95_us'], kind
    # amortized over the IMU samples: the plain and the drag-fused predictions, weighted
    mean = (400 * bench['predict']['mean_us'] + 100 * bench['predict_with_drag']['mean_us']) \
        / 500
    assert bench['imu_amortized_us'] == pytest.approx(mean, rel=0.01)
    json.dumps(bench, allow_nan=False)


def test_config_changes_reach_the_filter():
    tight = dataclasses.replace(EkfConfig(), gate_probability=0.9)
    assert Ekf(tight, FRAME).diagnostics['gates']['3'] == pytest.approx(6.2514, abs=1e-3)
    assert Ekf(EkfConfig(), FRAME).diagnostics['gates']['3'] == pytest.approx(16.266,
                                                                                abs=1e-3)
    assert IDX_V == 3

"""Issue 6's acceptance of the EKF: Monte Carlo over 20 seeds with FCND sensor noise.

Every seed flies the same 30 s flight (test_estimation_harness: hover, then a figure eight at
up to 3.5 m/s while the heading turns through +-pi) and draws its own sensor noise from the
simulator's models (``SensorConfig()``: config/sensors.yaml's FCND values, bias random walks
included). The filter starts from the truth perturbed by a draw from its initial covariance.
Each batch of runs is computed once per module and shared by the tests that grade it; every
test prints what it measured (``pytest -s``).

Bars (issue 6): FCND's attitude (< 0.1 rad), yaw (< 0.12 rad, 55-85 % of samples within one
sigma, graded over 60 s: see YAW_RUN_S) and position (< 1 m for 20 s) bars; average NEES and
GPS NIS inside their two-sided 95 % chi-square bands; a 10 m GPS jump for 3 s (>= 99 % of its
fixes rejected, peak error < 1 m); a 10 s GPS outage (issue 19: the vertical error at most 1 m
and the horizontal within 3 of the filter's own sigma on every seed, the horizontal peaks' mean
at most 2 m; the error within 3 sigma per axis); a 0.05 m/s^2 accelerometer bias estimated to
0.01 m/s^2 in 30 s; the covariance symmetric positive definite throughout. Two are graded on
the seeds' average, not on every seed: the outage's horizontal peak (measured: mean 1.52 m, the
worst seed 3.4 m: FCND's accelerometer noise and the simulator's bias walk leave about 1.2 m
per axis (1 sigma) after 10 s without GPS; the barometer holds the vertical, worst 0.38 m,
where without it the worst seed's was 4.1 m) and the bias to 0.01 m/s^2 (mean error within
0.01; per seed the rms is 0.012, 0.014, 0.029 m/s^2: the Cramer-Rao bound of 30 s of FCND's
vertical noise alone is 0.012). Per seed the filter knows it: each error is within 3 of its own
sigma.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from test_estimation_harness import FRAME, run_seed

from quad_common.vehicle import VehicleParams
from quad_common.world import World
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import Ekf
from quad_estimation.evaluation import chi2_band, fraction_inside
from quad_evaluation.ekf_scenarios import (
    JUMP_S,
    JUMP_START_S,
    OUTAGE_HORIZONTAL_MEAN_M,
    OUTAGE_S,
    OUTAGE_START_S,
    OUTAGE_VERTICAL_M,
    jump_fault,
    outage_aggregate,
    outage_fault,
    outage_figures,
)
from quad_sim.sensors import ImuConfig, SensorConfig
from quad_sim.simulator import SimConfig, Simulator

pytestmark = pytest.mark.slow

SEEDS = tuple(range(20))
#: Nominal runs: graded from SETTLE_S (the start's errors are the prior's) for 20 s.
NOMINAL_S, SETTLE_S = 25.0, 5.0
#: FCND 10's one-sigma band is graded per run, and a run's fraction scatters by how long its
#: yaw error stays correlated: for a filter whose model is exact (scripts/yaw_fraction_mc.py
#: --path lap), graded from 5 s to 25 s its sd over runs is 0.071 and 4.2 % of runs fall outside
#: 55-85 %, so all 20 seeds pass with probability 0.43; graded to 65 s, 0.041, 0.15 % and 0.97.
#: The yaw bar's runs fly 65 s, the same flight and noise as the nominal runs for their 25 s.
YAW_RUN_S = 65.0
#: The GPS jump: 10 m east from JUMP_START_S for 3 s, during the figure eight (graded until
#: 2 s after it).
JUMP_RUN_S = 13.0
#: The GPS outage: no fix from OUTAGE_START_S for 10 s, in the figure eight (the heading
#: crosses +-pi in it), once the filter has settled (its horizontal accelerometer bias, which
#: the drag model turns into a velocity error, takes about 10 s from the prior's 0.1 m/s^2).
OUTAGE_RUN_S = 21.0
#: The injected accelerometer bias [m/s^2; body], each axis, and the run's length [s].
INJECTED_BIAS, BIAS_RUN_S = 0.05, 30.0


def _report(name: str, **values: object) -> None:
    print(f'\n[{name}] ' + ', '.join(f'{k}={v}' for k, v in values.items()))


@pytest.fixture(scope='module')
def nominal():
    return [run_seed(seed, NOMINAL_S, record_every=20) for seed in SEEDS]


@pytest.fixture(scope='module')
def yaw_runs():
    return [run_seed(seed, YAW_RUN_S, record_every=20) for seed in SEEDS]


@pytest.fixture(scope='module')
def jumps():
    return [run_seed(seed, JUMP_RUN_S, gps_fault=jump_fault, record_every=25) for seed in SEEDS]


@pytest.fixture(scope='module')
def outages():
    return [run_seed(seed, OUTAGE_RUN_S, gps_fault=outage_fault, record_every=25)
            for seed in SEEDS]


@pytest.fixture(scope='module')
def biased():
    sensors = SensorConfig(imu=ImuConfig(accel_bias_init=(INJECTED_BIAS,) * 3))
    return [run_seed(seed, BIAS_RUN_S, sensors=sensors, init='unknown_accel_bias',
                     record_every=500) for seed in SEEDS]


# -- FCND bars ----------------------------------------------------------------------------------
def _graded(run) -> np.ndarray:
    return run.t_s >= SETTLE_S - 1e-9


def test_fcnd_attitude_bar(nominal):
    """FCND 07: every Euler angle's error < 0.1 rad (here for 20 s, after 5 s to settle)."""
    worst = [float(np.abs(r.euler_err[_graded(r)]).max()) for r in nominal]
    rms = math.sqrt(np.mean([np.mean(r.euler_err[_graded(r)] ** 2) for r in nominal]))
    _report('attitude', worst_rad=round(max(worst), 4), mean_of_seed_max=round(
        float(np.mean(worst)), 4), rms_rad=round(rms, 4))
    assert max(worst) < 0.1


def test_fcnd_yaw_bar(yaw_runs):
    """FCND 10: yaw error < 0.12 rad, and 55-85 % of the samples within one sigma, per seed
    (from 5 s to 65 s)."""
    worst, inside = [], []
    for r in yaw_runs:
        g = _graded(r)
        yaw = np.abs(r.euler_err[g, 2])
        worst.append(float(yaw.max()))
        inside.append(float(np.mean(yaw <= r.yaw_sigma[g])))
    _report('yaw', worst_rad=round(max(worst), 4), inside_1sigma_min=round(min(inside), 3),
            inside_1sigma_max=round(max(inside), 3), inside_1sigma_mean=round(
                float(np.mean(inside)), 3), graded_s=YAW_RUN_S - SETTLE_S)
    assert max(worst) < 0.12
    assert 0.55 <= min(inside) and max(inside) <= 0.85


def test_fcnd_position_bar(nominal):
    """FCND 11 (Monte Carlo: 20 quads): position error < 1 m for 20 s."""
    worst = [float(np.linalg.norm(r.pos_err[_graded(r)], axis=1).max()) for r in nominal]
    horizontal = [float(np.linalg.norm(r.pos_err[_graded(r), :2], axis=1).max())
                  for r in nominal]
    rms = np.sqrt(np.mean([np.mean(r.pos_err[_graded(r)] ** 2, axis=0) for r in nominal],
                          axis=0))
    _report('position', worst_3d_m=round(max(worst), 3), worst_horizontal_m=round(
        max(horizontal), 3), rms_enu_m=np.round(rms, 3).tolist(),
        graded_s=NOMINAL_S - SETTLE_S)
    assert NOMINAL_S - SETTLE_S >= 20.0
    assert max(worst) < 1.0


# -- consistency ------------------------------------------------------------------------------
def test_average_nees_is_inside_its_chi2_band(nominal):
    """Bar-Shalom's test: the NEES averaged over the 20 runs, at each sample time, against
    chi2(n N) / N; n = 18 (15 + 2 wind states + the barometer's offset). Its time average
    must be inside, and so must most samples (95 % if they were independent)."""
    dim, runs = nominal[0].dim, len(nominal)
    anees = np.mean([r.nees for r in nominal], axis=0)
    low, high = chi2_band(dim, runs)
    inside = fraction_inside(anees, low, high)
    _report('nees', states=dim, runs=runs, band=(round(low, 2), round(high, 2)),
            anees_mean=round(float(anees.mean()), 3), anees_min=round(float(anees.min()), 2),
            anees_max=round(float(anees.max()), 2), samples_inside=round(inside, 3))
    assert low <= anees.mean() <= high
    assert inside >= 0.9


@pytest.mark.parametrize('kind', ['gps_nis', 'gps_vel_nis'])
def test_average_gps_nis_is_inside_its_chi2_band(nominal, kind):
    """The NIS of the GPS position (and velocity) updates, 3 dof, averaged over the runs at
    each fix (gated ones included: the test is of the distribution, tail and all). Its time
    average must be inside the band of 20 runs, and the mean of all fixes inside its own."""
    nis = np.array([[n for _, n, _ in getattr(r, kind)] for r in nominal])
    anis = nis.mean(axis=0)
    low, high = chi2_band(3, len(nominal))
    pooled_low, pooled_high = chi2_band(3, nis.size)
    inside = fraction_inside(anis, low, high)
    rejected = float(np.mean([[not a for _, _, a in getattr(r, kind)] for r in nominal]))
    alarms = sum(r.diagnostics['gps_drift_alarms'] for r in nominal)
    _report(kind, band=(round(low, 2), round(high, 2)), anis_mean=round(float(anis.mean()), 3),
            pooled_band=(round(pooled_low, 3), round(pooled_high, 3)),
            samples_inside=round(inside, 3), rejected_fraction=round(rejected, 5),
            false_drift_alarms=alarms)
    assert all(r.diagnostics['gps_position']['resets'] == 0 for r in nominal)
    assert rejected < 0.005  # the gate's 0.1 %, give or take
    assert low <= anis.mean() <= high
    # all fixes of all runs together: chi2(3 K N) / (K N), a band 20 times narrower
    assert pooled_low <= nis.mean() <= pooled_high
    assert inside >= 0.85  # 0.95 for independent chi2 samples; measured 0.91 and 0.93


def test_average_baro_nis_is_inside_its_chi2_band(nominal):
    """The barometer's NIS (1 dof, 100 Hz), averaged over the runs at each reading: inside
    the band of 20 runs on average, all readings together inside their own (20 x 2,500)."""
    nis = np.array([[n for _, n, _ in r.baro_nis] for r in nominal])
    anis = nis.mean(axis=0)
    low, high = chi2_band(1, len(nominal))
    pooled_low, pooled_high = chi2_band(1, nis.size)
    rejected = float(np.mean([[not a for _, _, a in r.baro_nis] for r in nominal]))
    _report('baro_nis', readings_per_seed=nis.shape[1], band=(round(low, 3), round(high, 3)),
            anis_mean=round(float(anis.mean()), 4), pooled_band=(round(pooled_low, 4), round(
                pooled_high, 4)), samples_inside=round(fraction_inside(anis, low, high), 3),
            rejected_fraction=round(rejected, 5))
    assert nis.shape[1] == round(NOMINAL_S * 100)  # every reading but the offset's first
    assert low <= anis.mean() <= high
    assert pooled_low <= nis.mean() <= pooled_high
    assert rejected < 0.003  # the gate's 0.1 %
    assert all(r.diagnostics['barometer']['resets'] == 0 for r in nominal)


def test_covariance_stays_symmetric_positive_definite(nominal, jumps, outages, biased):
    """At every sample of every run of every batch (test_estimation_ekf checks every call)."""
    runs = [*nominal, *jumps, *outages, *biased]
    smallest = min(float(r.min_eig.min()) for r in runs)
    worst_asym = max(float(r.asym.max()) for r in runs)
    _report('spd', runs=len(runs), smallest_eigenvalue=smallest, max_asymmetry=worst_asym)
    assert smallest > 0.0
    assert worst_asym == 0.0


# -- GPS jump -----------------------------------------------------------------------------------
def test_gps_jump_is_rejected_and_the_error_stays_small(jumps):
    """A 10 m jump east for 3 s: >= 99 % of its fixes rejected, peak position error < 1 m,
    no reset (3 s is a glitch, shorter than gps_reset_after_s)."""
    end = JUMP_START_S + JUMP_S
    during = [[a for t, _, a in r.gps_nis if JUMP_START_S <= t < end - 1e-9] for r in jumps]
    rejected = 1.0 - float(np.mean([a for fixes in during for a in fixes]))
    per_seed = [1.0 - float(np.mean(fixes)) for fixes in during]
    peaks = [float(np.linalg.norm(r.pos_err[r.t_s >= JUMP_START_S], axis=1).max())
             for r in jumps]
    _report('gps_jump', fixes_per_seed=len(during[0]), rejected_fraction=round(rejected, 4),
            rejected_min_per_seed=round(min(per_seed), 4), peak_error_worst_m=round(
                max(peaks), 3), peak_error_mean_m=round(float(np.mean(peaks)), 3))
    assert len(during[0]) == round(JUMP_S * 10)
    assert rejected >= 0.99
    assert max(peaks) < 1.0
    assert all(r.diagnostics['gps_position']['resets'] == 0 for r in jumps)


# -- GPS outage ---------------------------------------------------------------------------------
def _outage_window(run) -> np.ndarray:
    return (run.t_s >= OUTAGE_START_S) & (run.t_s < OUTAGE_START_S + OUTAGE_S)


def test_gps_outage_error_stays_within_3_sigma_and_is_flagged(outages):
    """10 s without GPS in flight: the error stays within 3 sigma per axis (all but a
    fraction as small as a Gaussian's 0.27 %), the horizontal solution is flagged degraded
    after 5 s, the horizontal covariance grows honestly, GPS is taken back afterwards (no reset
    needed)."""
    z = np.concatenate([np.abs(r.pos_err[_outage_window(r)]) / r.pos_sigma[_outage_window(r)]
                        for r in outages])
    beyond = float(np.mean(z > 3.0))
    per_seed_worst = [float((np.abs(r.pos_err[_outage_window(r)])
                             / r.pos_sigma[_outage_window(r)]).max()) for r in outages]
    sigma_end = np.mean([r.pos_sigma[_outage_window(r)][-1] for r in outages], axis=0)
    _report('gps_outage', beyond_3sigma=round(beyond, 5), worst_normalized=round(
        max(per_seed_worst), 2), sigma_at_end_m=np.round(sigma_end, 2).tolist())
    assert beyond <= 0.005
    assert max(per_seed_worst) < 4.0
    for r in outages:
        w = _outage_window(r)
        t = r.t_s[w] - OUTAGE_START_S
        assert not r.degraded[w][t < 4.9].any() and r.degraded[w][t > 5.2].all()
        assert not r.degraded[r.t_s > OUTAGE_START_S + OUTAGE_S + 0.2].any()
        sigma_h = np.linalg.norm(r.pos_sigma[w][:, :2], axis=1)
        assert (np.diff(sigma_h) >= 0).all()
        assert r.diagnostics['gps_position']['resets'] == 0
    # the barometer holds the vertical: its sigma stays decimetres (GPS alone: 2 m)
    assert sigma_end[2] < 0.3


def test_gps_outage_meets_issue_19s_bars(outages):
    """Issue 19: through the 10 s outage the vertical error is at most 1 m and the horizontal
    within 3 of the filter's horizontal sigma sqrt(P_EE + P_NN) on every seed, and the
    horizontal peaks' mean is at most 2 m (graded as quad scenario gps-outage grades them:
    outage_figures, outage_aggregate). Measured over the 20 seeds: vertical worst 0.38 m,
    horizontal / 3 sigma worst 0.81, mean peak 1.52 m (worst 3.4 m); without the barometer
    the vertical reached 4.1 m (docs/benchmarks.md, "Barometer")."""
    figures = [outage_figures(r.t_s, r.pos_err, r.pos_sigma) for r in outages]
    vertical = [f['vertical_error_max_m'] for f in figures]
    ratio = [f['horizontal_error_over_3sigma_max'] for f in figures]
    (mean,) = outage_aggregate(figures)
    _report('gps_outage_issue_19', vertical_worst_m=round(max(vertical), 3),
            vertical_mean_m=round(float(np.mean(vertical)), 3),
            horizontal_over_3sigma_worst=round(max(ratio), 3),
            horizontal_peak_mean_m=round(mean.value, 3), horizontal_peak_worst_m=round(
                max(f['horizontal_error_max_m'] for f in figures), 3))
    assert max(vertical) <= OUTAGE_VERTICAL_M
    assert max(ratio) <= 1.0
    assert mean.passed and mean.value <= OUTAGE_HORIZONTAL_MEAN_M


# -- accelerometer bias ---------------------------------------------------------------------------
def _bias_errors(biased) -> tuple[np.ndarray, np.ndarray]:
    errors = np.array([r.final_true_accel_bias - r.final_accel_bias for r in biased])
    sigmas = np.array([r.final_accel_bias_sigma for r in biased])
    return errors, sigmas


def test_injected_accel_bias_is_estimated(biased):
    """0.05 m/s^2 on every body axis, unknown to the filter (its estimate starts at 0), on top
    of the simulator's bias random walk: after 30 s the estimate's error averaged over the
    seeds is within 0.01 m/s^2 per axis (it has found the bias), each seed's is within 3 of
    its sigma (it knows how well), and that sigma is down from 0.1 to under 0.025."""
    errors, sigmas = _bias_errors(biased)
    mean = errors.mean(axis=0)
    rms = np.sqrt((errors ** 2).mean(axis=0))
    normalized = errors / sigmas
    _report('accel_bias', mean_error=np.round(mean, 4).tolist(), rms_error=np.round(
        rms, 4).tolist(), worst_error=np.round(np.abs(errors).max(axis=0), 4).tolist(),
        sigma_mean=np.round(sigmas.mean(axis=0), 4).tolist(),
        within_001=np.round(np.mean(np.abs(errors) < 0.01, axis=0), 2).tolist(),
        nees_per_axis=np.round((normalized ** 2).mean(axis=0), 2).tolist())
    assert (np.abs(mean) < 0.01).all()
    assert (np.abs(normalized) < 3.0).all()
    assert (sigmas < 0.025).all()


# -- in the loop ----------------------------------------------------------------------------------
def _feed(ekf: Ekf, out) -> None:
    """A simulator output into the EKF, as the ekf node takes its message."""
    d = out.data
    if out.kind == 'imu':
        ekf.predict_imu(out.t_ns, d.accel_B, d.gyro_B)
    elif out.kind == 'gps':
        ekf.update_gps(out.t_ns, d.lat_deg, d.lon_deg, d.alt_m, d.v_enu,
                       d.position_covariance_enu, d.velocity_covariance)
    elif out.kind == 'magnetometer':
        ekf.update_mag(out.t_ns, d.field_B, d.field_covariance)
    elif out.kind == 'barometer':
        ekf.update_baro(out.t_ns, d.pressure_pa, d.variance_pa2)


@pytest.mark.parametrize('seed', [1])
def test_flies_on_its_own_estimate(seed):
    """The real Simulator (its sensor outputs, FCND noise) and the cascade fed by the EKF:
    initialized from the sensors on the ground, take-off to 5 m, a 6 m x 3 m figure eight; the
    estimate stays within 1 m of the truth and the vehicle within 1.5 m of its setpoint."""
    world = World(np.zeros((0, 3)), np.zeros((0, 3)))
    vehicle = VehicleParams()
    sim = Simulator(world, vehicle, SensorConfig(), SimConfig(seed=seed))
    ekf = Ekf(EkfConfig(), FRAME)
    cascade = Cascade(vehicle, CascadeConfig())
    sim.quad.arm()
    period = sim.config.control_period_s
    outputs = sim.outputs_now()
    worst_est, worst_track, t_init = 0.0, 0.0, None
    for k in range(round(15.0 / period)):
        t = k * period
        for out in outputs:
            _feed(ekf, out)
            if out.kind == 'ground_truth' and ekf.initialized and t_init is not None \
                    and t > t_init + 1.0:
                worst_est = max(worst_est, float(np.linalg.norm(ekf.state.p_W
                                                                - out.data['p_W'])))
        if not ekf.initialized:
            sim.set_command(np.zeros(4))
        else:
            if t_init is None:
                t_init = t
            s = ekf.state
            setpoint = _takeoff_and_eight(t - t_init)
            thrusts = cascade.update(period, setpoint, s.p_W, s.v_W, s.q_WB, s.omega_B)
            assert sim.set_command(thrusts) == ''
            if t - t_init > 6.0:
                worst_track = max(worst_track, float(np.linalg.norm(setpoint.p_W - sim.quad.p_W)))
        outputs = sim.advance()
    _report('closed_loop', seed=seed, initialized_at_s=t_init, worst_estimate_error_m=round(
        worst_est, 3), worst_tracking_error_m=round(worst_track, 3))
    assert t_init is not None and t_init < 0.5
    assert worst_est < 1.0
    assert worst_track < 1.5


def _takeoff_and_eight(t: float) -> Setpoint:
    if t < 5.0:
        return Setpoint(np.array([0.0, 0.0, 5.0]))
    w = 2.0 * math.pi / 10.0
    s = t - 5.0
    return Setpoint(np.array([3.0 * math.sin(w * s), 1.5 * math.sin(2 * w * s), 5.0]),
                    np.array([3.0 * w * math.cos(w * s), 3.0 * w * math.cos(2 * w * s), 0.0]),
                    yaw_rad=0.3 * s)


def _up_and_down(t: float) -> Setpoint:
    """Climb to 5 m at 1 m/s, hover, from 8 s sink at 0.5 m/s to 0.3 m below the ground."""
    if t < 8.0:
        return Setpoint(np.array([0.0, 0.0, min(5.0, t)]),
                        np.array([0.0, 0.0, 1.0 if t < 5.0 else 0.0]))
    z = max(5.0 - 0.5 * (t - 8.0), -0.3)
    return Setpoint(np.array([0.0, 0.0, z]), np.array([0.0, 0.0, -0.5 if z > -0.3 else 0.0]))


def _take_off_and_land(seed: int, config: EkfConfig) -> dict[str, float]:
    """The simulator's ground effect (config/sensors.yaml: 0.5 m low on the ground at hover
    thrust, gone at 1 m) in the loop: take off, hover, land on the EKF's estimate; disarm 1 s
    after touchdown. Returns the touchdown time, the final heights, the EKF's errors."""
    world = World(np.zeros((0, 3)), np.zeros((0, 3)))
    vehicle = VehicleParams()
    sim = Simulator(world, vehicle, SensorConfig(), SimConfig(seed=seed))
    ekf = Ekf(config, FRAME)
    cascade = Cascade(vehicle, CascadeConfig())
    period = sim.config.control_period_s
    outputs, touchdown, airborne, errors = sim.outputs_now(), math.inf, False, []
    for k in range(round(24.0 / period)):
        t = k * period
        for out in outputs:
            _feed(ekf, out)
        if ekf.initialized:
            errors.append((t, float(ekf.state.p_W[2] - sim.quad.p_W[2])))
        airborne = airborne or sim.quad.p_W[2] > 1.0
        if airborne and sim.quad.landed and touchdown == math.inf:
            touchdown = t
        if t > touchdown + 1.0:
            sim.quad.disarm()
        elif ekf.initialized and not sim.quad.armed:
            sim.quad.arm()
        s = ekf.state
        sim.set_command(cascade.update(period, _up_and_down(t), s.p_W, s.v_W, s.q_WB,
                                       s.omega_B) if sim.quad.armed else np.zeros(4))
        outputs = sim.advance()
    e = np.array(errors)
    return {'touchdown_s': touchdown, 'final_height_m': float(sim.quad.p_W[2]),
            'error_after_touchdown_m': float(np.abs(e[e[:, 0] > touchdown, 1]).max(initial=0)),
            'error_rms_m': float(np.sqrt(np.mean(e[:, 1] ** 2))),
            'dead_zoned': ekf.diagnostics['barometer'].get('dead_zoned', 0)}


@pytest.mark.parametrize('seed', [0])
def test_lands_through_the_barometers_ground_effect(seed):
    """Rotor wash makes the barometer read low near the ground (PX4's "climb back into the
    air" on landing): fused at any height (no dead zone) it keeps the vehicle off the ground,
    and the landing never ends (measured on seeds 0-5: 0.04-0.44 m up after 24 s, and once
    8.7 m up, climbed away); with the default dead zone below 1.5 m it touches down at
    17.9-18.4 s and the estimate stays within 0.17-0.46 m of the ground after (without the
    barometer at all: 0.17-0.34 m, GPS-limited)."""
    default = _take_off_and_land(seed, EkfConfig())
    fused = _take_off_and_land(seed, EkfConfig(baro_ground_effect_deadzone_m=0.0))
    _report('ground_effect', seed=seed, **{f'{k}_default': round(v, 3)
                                            for k, v in default.items()},
            **{f'{k}_fused': round(v, 3) for k, v in fused.items()})
    assert default['touchdown_s'] < 20.0 and default['final_height_m'] == 0.0
    assert default['error_after_touchdown_m'] < 0.5 and default['dead_zoned'] > 300
    assert fused['touchdown_s'] == math.inf and fused['final_height_m'] > 0.1
    assert fused['dead_zoned'] == 0

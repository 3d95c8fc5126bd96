"""The estimator's ``quad scenario`` entries (issue 6): each runs, grades one seed against the
issue's bars and records a bag with the sensor messages, ``/odom`` and ``/ground_truth/odom``;
the grading itself; bad input.

The CLI runs flights of 13-30 s (a 30 s flight takes about 13 s here), so the two 30 s
scenarios are marked slow. Per run the bias error that issue 6 sets on the average over seeds
and the one-sigma yaw fraction can miss on a single seed (see quad_evaluation.ekf_scenarios);
the tests check that such a run is reported as failed, and assert the bars that every seed
meets. The outage's horizontal bar on the seeds' mean (issue 19) is graded over the runs
together (``aggregate``); its 20-seed figures are in docs/benchmarks.md ("Barometer").
"""
from __future__ import annotations

import json
import math
import subprocess
from pathlib import Path

import numpy as np
import pytest

from harness import PYTHON, run_quad
from quad_bag.reader import bag_info, read_messages
from quad_common.ros.conversions import odometry_arrays, time_ns
from quad_estimation.evaluation import chi2_band
from quad_evaluation.ekf_scenario_conversions import bag_position_errors, regrade_outage_bag
from quad_evaluation.ekf_scenarios import (
    EKF_SCENARIO_NAMES,
    EKF_SCENARIOS,
    FRAME,
    JUMP_M,
    JUMP_S,
    JUMP_START_S,
    OUTAGE_S,
    OUTAGE_START_S,
    Metric,
    flight,
    jump_fault,
    noise_free_sensors,
    nominal_metrics,
    outage_fault,
    run_seed,
    summarize,
)

#: The repository (its scripts/).
REPOSITORY = Path(__file__).resolve().parents[2]
#: Every scenario's metrics: (comparison, threshold) as issue 6 sets them; None: a chi-square
#: band checked apart (it depends on the run's state and fix counts).
NOMINAL = {'attitude_error': ('<', 0.1), 'yaw_error': ('<', 0.12),
           'yaw_within_1sigma': ('within', [0.55, 0.85]), 'position_error': ('<', 1.0),
           'nees_mean': ('within', None), 'gps_nis_mean': ('within', None),
           'gps_velocity_nis_mean': ('within', None), 'baro_nis_mean': ('within', None)}
SPD = {'covariance_min_eigenvalue': ('>', 0.0), 'covariance_asymmetry': ('<=', 0.0)}
BARS = {
    'ekf-hover': {**NOMINAL, **SPD},
    'ekf-circle': {**NOMINAL, **SPD},
    'gps-glitch': {'glitch_rejected_fraction': ('>=', 0.99),
                   'glitch_peak_position_error': ('<', 1.0), 'gps_resets': ('<=', 0.0), **SPD},
    'gps-outage': {'outage_vertical_error': ('<=', 1.0),
                   'outage_horizontal_within_3sigma': ('<=', 1.0),
                   'outage_beyond_3sigma': ('<=', 0.005),
                   'outage_worst_normalized_error': ('<', 4.0), 'degraded_flag': ('>=', 1.0),
                   'gps_resets': ('<=', 0.0), **SPD},
    'accel-bias': {'accel_bias_error_x': ('<', 0.01), 'accel_bias_error_y': ('<', 0.01),
                   'accel_bias_error_z': ('<', 0.01), 'accel_bias_normalized_error': ('<', 3.0),
                   'accel_bias_sigma': ('<', 0.025), **SPD},
}
#: The bars every seed meets (10 of 10 measured; the others are reported, pass or fail).
ROBUST = {
    'ekf-hover': ('position_error', 'yaw_error', 'nees_mean'),
    'ekf-circle': ('attitude_error', 'yaw_error', 'position_error', 'nees_mean'),
    'gps-glitch': ('glitch_rejected_fraction', 'glitch_peak_position_error', 'gps_resets'),
    'gps-outage': ('outage_vertical_error', 'outage_horizontal_within_3sigma',
                   'outage_beyond_3sigma', 'outage_worst_normalized_error', 'degraded_flag',
                   'gps_resets'),
    'accel-bias': ('accel_bias_normalized_error', 'accel_bias_sigma'),
}
#: Message rates [Hz] of the bag's topics (the simulator's sensor rates; one message per tick
#: for the truth, the estimate and the clock), plus the sample at t = 0.
RATES = {'/imu/data': 250, '/ground_truth/odom': 250, '/odom': 250, '/clock': 250,
         '/gps/fix': 10, '/gps/vel': 10, '/magnetic_field': 100, '/air_pressure': 100}
#: Each scenario with its seed: (name, seed, slow).
RUNS = [('ekf-hover', 2, False), ('gps-glitch', 0, False), ('gps-outage', 0, False),
        ('ekf-circle', 0, True), ('accel-bias', 0, True)]


@pytest.fixture(scope='module')
def recorded(tmp_path_factory):
    """``recorded(name, seed)``: (exit code, JSON report, bag) of ``quad scenario NAME --seed
    SEED --record BAG --json``, run once per module."""
    done: dict[tuple[str, int], tuple] = {}

    def run(name: str, seed: int) -> tuple:
        if (name, seed) not in done:
            bag = tmp_path_factory.mktemp('ekf') / f'{name}-{seed}'
            result = run_quad('scenario', name, '--seed', str(seed), '--record', str(bag),
                              '--json', timeout_s=180.0)
            assert result.returncode in (0, 3), result.stderr
            done[name, seed] = result.returncode, json.loads(result.stdout), bag
        return done[name, seed]
    return run


def test_the_scenario_table_is_issue_6s():
    assert EKF_SCENARIO_NAMES == ('ekf-hover', 'ekf-circle', 'gps-outage', 'gps-glitch',
                                  'accel-bias')
    assert set(BARS) == set(EKF_SCENARIO_NAMES) == set(ROBUST)
    assert EKF_SCENARIOS['ekf-hover'].duration_s == 20.0
    assert EKF_SCENARIOS['ekf-circle'].duration_s == 30.0
    assert EKF_SCENARIOS['accel-bias'].duration_s == 30.0
    assert EKF_SCENARIOS['accel-bias'].injected_accel_bias == 0.05
    assert (JUMP_M, JUMP_S, OUTAGE_S) == (10.0, 3.0, 10.0)


@pytest.mark.parametrize('name, seed', [
    pytest.param(name, seed, id=name, marks=[pytest.mark.slow] if slow else [])
    for name, seed, slow in RUNS])
def test_quad_scenario_grades_the_estimator_and_records_a_bag(recorded, name, seed):
    code, report, bag = recorded(name, seed)
    (entry,) = report['scenarios']
    (run,) = entry['runs']
    assert entry['scenario'] == name and entry['seeds'] == [seed] and report['noise']
    # exit 0 exactly when every metric passed, the bars on the runs together too
    passed = all(m['passed'] for m in run['metrics'])
    assert run['passed'] == passed
    passed = passed and all(m['passed'] for m in entry['aggregate'])
    assert report['passed'] == entry['passed'] == passed
    assert code == (0 if passed else 3)
    if name == 'gps-outage':  # the mean of the runs' horizontal peaks: here one run's
        (mean,) = entry['aggregate']
        assert mean['name'] == 'outage_horizontal_error_mean' and mean['threshold'] == 2.0
        assert mean['value'] == run['figures']['horizontal_error_max_m']
    else:
        assert entry['aggregate'] == [] and 'figures' not in run
    # every bar of the issue is there, with its threshold; the worst margins are the run's
    metrics = {m['name']: m for m in run['metrics']}
    assert set(metrics) == set(BARS[name])
    for metric, (comparison, threshold) in BARS[name].items():
        m = metrics[metric]
        assert m['comparison'] == comparison, metric
        if threshold is not None:
            assert m['threshold'] == threshold, metric
        assert m['passed'] == (m['margin'] >= 0 if comparison in ('<=', '>=', 'within')
                               else m['margin'] > 0), metric
    worst = {m['name']: m for m in entry['metrics']}
    assert all(worst[k]['worst_margin'] == metrics[k]['margin'] and worst[k]['runs'] == 1
               for k in metrics)
    if 'nees_mean' in metrics:
        assert metrics['nees_mean']['threshold'] == list(chi2_band(run['states'], 1))
        fixes = round(EKF_SCENARIOS[name].duration_s * 10) + 1
        assert metrics['gps_nis_mean']['threshold'] == list(chi2_band(3, fixes))
        readings = round(EKF_SCENARIOS[name].duration_s * 100)  # the first fixes the offset
        assert metrics['baro_nis_mean']['threshold'] == list(chi2_band(1, readings))
        assert run['states'] == 18
    for metric in ROBUST[name]:
        assert metrics[metric]['passed'], (metric, metrics[metric])

    # the bag: every topic, with one message per sample
    duration = EKF_SCENARIOS[name].duration_s
    counts = {t.name: t.message_count for t in bag_info(bag).topics}
    expected = {topic: round(duration * rate) + 1 for topic, rate in RATES.items()}
    if name == 'gps-outage':  # no fix in the outage
        expected['/gps/fix'] = expected['/gps/vel'] = expected['/gps/fix'] - round(OUTAGE_S * 10)
    assert counts == {**expected, '/scenario/result': 1}
    (_, _, result), = read_messages(bag, ['/scenario/result'])
    assert json.loads(result.data) == run


def test_the_bag_alone_reproduces_the_graded_glitch(recorded):
    """gps-glitch's bag: the jumped fixes are 10 m east of the truth, and the estimate against
    the truth at the graded stamps gives the graded peak error."""
    _, report, bag = recorded('gps-glitch', 0)
    metrics = {m['name']: m for m in report['scenarios'][0]['runs'][0]['metrics']}
    truth, estimate, fixes = {}, {}, []
    for topic, _, msg in read_messages(bag, ['/ground_truth/odom', '/odom', '/gps/fix']):
        t = time_ns(msg.header.stamp)
        if topic == '/gps/fix':
            fixes.append((t, msg))
        else:
            (truth if topic == '/ground_truth/odom' else estimate)[t] = odometry_arrays(msg)
    for t, fix in fixes:
        east = FRAME.geodetic_to_enu(fix.latitude, fix.longitude, fix.altitude)[0] \
            - truth[t]['p_W'][0]
        jumped = JUMP_START_S <= t / 1e9 < JUMP_START_S + JUMP_S - 1e-9
        assert abs(east - (JUMP_M if jumped else 0.0)) < 4.0, t  # 0.7 m noise: 5 sigma
    # the run's records: every fifth 4 ms tick (50 Hz)
    graded = [t for t in truth if t >= JUMP_START_S * 1e9 and t % 20_000_000 == 0]
    peak = max(np.linalg.norm(estimate[t]['p_W'] - truth[t]['p_W']) for t in graded)
    assert peak == pytest.approx(metrics['glitch_peak_position_error']['value'], abs=1e-9)
    # the recorded covariance is the filter's: positive position variances
    assert all(np.diag(estimate[t]['pose_cov'])[:3].min() > 0 for t in graded)


def test_the_bag_alone_reproduces_the_graded_outage(recorded):
    """gps-outage's bag regraded from its messages (/odom against /ground_truth/odom at all
    250 Hz stamps, the scenario's own outage_figures): the run's figures (graded at 50 Hz)
    within what the samples between its records add; the barometer holds the height."""
    _, report, bag = recorded('gps-outage', 0)
    figures = report['scenarios'][0]['runs'][0]['figures']
    regraded = regrade_outage_bag(bag)
    assert set(regraded) == set(figures)
    for key, value in figures.items():
        assert value <= regraded[key] <= value * 1.05 + 0.01, (key, value, regraded[key])
    assert regraded['vertical_error_max_m'] < 1.0
    assert regraded['horizontal_error_over_3sigma_max'] < 1.0
    t, error, sigma = bag_position_errors(bag)
    assert len(t) == round(EKF_SCENARIOS['gps-outage'].duration_s * 250) + 1
    assert (np.diff(t) > 0).all() and (sigma > 0).all() and error.shape == sigma.shape
    # scripts/regrade_outage.py says the same from the bag's folder, and grades the bars
    done = subprocess.run([PYTHON, str(REPOSITORY / 'scripts' / 'regrade_outage.py'),
                           str(bag.parent)], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    script = json.loads(done.stdout)
    assert script['bags'] == 1 and script['passed'] and script['runs'][0]['bag'] == bag.name
    assert script['horizontal_error_mean_m'] == round(regraded['horizontal_error_max_m'], 4)
    assert script['vertical_error_max_m'] == round(regraded['vertical_error_max_m'], 4)


def test_quad_scenario_exits_3_when_a_bar_is_missed(tmp_path):
    """A filter that resets to the GPS after 1 s of rejected fixes takes the 3 s glitch for a
    genuine step: it jumps with it, and the run says so."""
    hasty = tmp_path / 'hasty.yaml'
    hasty.write_text('/**:\n  ros__parameters:\n    ekf:\n      gps_reset_after_s: 1.0\n')
    done = run_quad('scenario', 'gps-glitch', '--config', str(hasty), timeout_s=120.0)
    assert done.returncode == 3, done.stdout + done.stderr
    assert 'gps-glitch: FAIL (0/1 runs)' in done.stdout
    failed = {line.split()[0] for line in done.stdout.splitlines()
              if line.startswith('  ') and ': 0/1 ok' in line}
    assert {'glitch_peak_position_error', 'gps_resets'} <= failed


def test_quad_scenario_rejects_bad_input(tmp_path):
    done = run_quad('scenario', 'ekf-hover', '--seeds', '0')
    assert done.returncode == 2 and '--seeds' in done.stderr
    done = run_quad('scenario', 'gps-glitch', '--config', str(tmp_path / 'missing.yaml'))
    assert done.returncode == 2 and 'missing.yaml' in done.stderr
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    ekf:\n      gate_probability: 2.0\n')
    done = run_quad('scenario', 'gps-glitch', '--config', str(bad))
    assert done.returncode == 2 and 'gate_probability' in done.stderr
    taken = tmp_path / 'taken'
    taken.mkdir()
    (taken / 'file').write_text('x')
    done = run_quad('scenario', 'accel-bias', '--record', str(taken))
    assert done.returncode == 2 and '--record' in done.stderr
    assert run_quad('scenario', 'ekf-nope').returncode == 2


# -- the grading --------------------------------------------------------------------------------
def test_a_metric_passes_by_its_comparison_and_reports_its_margin():
    assert Metric('a', 0.09, 0.1, '<', 'rad', '').margin == pytest.approx(0.01)
    assert not Metric('a', 0.1, 0.1, '<', 'rad', '').passed
    assert Metric('a', 0.1, 0.1, '<=', 'rad', '').passed
    assert Metric('f', 0.995, 0.99, '>=', '', '').margin == pytest.approx(0.005)
    assert not Metric('e', 0.0, 0.0, '>', '', '').passed
    band = Metric('n', 3.2, (2.7, 3.3), 'within', '', '')
    assert band.passed and band.margin == pytest.approx(0.1)
    low = Metric('n', 2.5, (2.7, 3.3), 'within', '', '')
    assert not low.passed and low.margin == pytest.approx(-0.2)
    nan = Metric('n', math.nan, 1.0, '<', 'm', '')
    assert not nan.passed and nan.to_dict()['value'] is None and nan.to_dict()['margin'] is None
    with pytest.raises(ValueError, match='comparison'):
        Metric('a', 1.0, 1.0, '!=', '', '')


def test_the_faults_are_the_issues():
    p = np.array([1.0, 2.0, 3.0])
    assert np.array_equal(jump_fault(JUMP_START_S - 0.1, p), p)
    assert np.array_equal(jump_fault(JUMP_START_S, p), p + [JUMP_M, 0.0, 0.0])
    assert np.array_equal(jump_fault(JUMP_START_S + JUMP_S, p), p)  # 3 s: 30 fixes, not 31
    assert outage_fault(OUTAGE_START_S - 0.1, p) is p
    assert outage_fault(OUTAGE_START_S, p) is None
    assert outage_fault(OUTAGE_START_S + OUTAGE_S - 0.1, p) is None
    assert outage_fault(OUTAGE_START_S + OUTAGE_S, p) is p


def test_a_run_is_repeatable_and_the_seed_matters():
    a, b = (run_seed(3, 6.0, path='hover', flight_s=6.0) for _ in range(2))
    other = run_seed(4, 6.0, path='hover', flight_s=6.0)
    np.testing.assert_array_equal(a.pos_err, b.pos_err)
    assert not np.array_equal(a.pos_err, other.pos_err)
    assert np.ptp(flight(6.0, 'hover').p_W, axis=0).max() < 1e-9  # hover on truth stays put
    # a shorter flight is the beginning of a longer one (runs share the 30 s flight)
    np.testing.assert_array_equal(flight(1.0).p_W, flight(2.0).p_W[:251])  # 1 s at 250 Hz


def test_noise_free_sensors_read_the_truth_and_drop_the_consistency_bars():
    """Without noise the errors after 5 s are centimetres (the start's perturbation decays),
    and the bars that measure the filter's noise assumptions are not graded."""
    run = run_seed(3, 6.0, path='hover', flight_s=6.0, sensors=noise_free_sensors())
    free = {m.name: m for m in nominal_metrics(run, noise=False)}
    assert free['position_error'].value < 0.1 and free['attitude_error'].value < 0.05
    consistency = {'nees_mean', 'gps_nis_mean', 'gps_velocity_nis_mean', 'yaw_within_1sigma'}
    assert not consistency & set(free)
    assert consistency <= {m.name for m in nominal_metrics(run, noise=True)}


def test_summarize_keeps_the_worst_run_per_metric():
    class Result:
        def __init__(self, seed, value):
            self.scenario, self.seed, self.noise = 'gps-glitch', seed, True
            self.metrics = [Metric('glitch_peak_position_error', value, 1.0, '<', 'm', '')]
            self.passed = value < 1.0

        def to_dict(self):
            return {'seed': self.seed, 'passed': self.passed,
                    'metrics': [m.to_dict() for m in self.metrics]}

    report = summarize([Result(0, 0.4), Result(1, 1.2), Result(2, 0.7)])
    (entry,) = report['scenarios']
    (m,) = entry['metrics']
    assert not report['passed'] and entry['seeds'] == [0, 1, 2]
    assert m['ok_runs'] == 2 and m['runs'] == 3
    assert m['worst_value'] == 1.2 and m['worst_margin'] == pytest.approx(-0.2)


def test_quad_bench_ekf_prints_the_step_times():
    done = run_quad('bench', 'ekf', '--seconds', '1', '--json')
    assert done.returncode == 0, done.stderr
    bench = json.loads(done.stdout)
    assert bench['target_predict_us'] == 100.0 and bench['config']['duration_s'] == 1.0
    counts = {k: bench[k]['count'] for k in ('predict', 'predict_with_drag', 'gps_update',
                                             'mag_update')}
    # 1 s at 250 Hz: every fifth IMU step also runs the drag update (50 Hz)
    assert counts == {'predict': 200, 'predict_with_drag': 50, 'gps_update': 10,
                      'mag_update': 100}
    assert 0 < bench['predict']['median_us'] <= bench['predict']['p95_us']
    done = run_quad('bench', 'ekf', '--seconds', '-1')
    assert done.returncode == 2 and '--seconds' in done.stderr

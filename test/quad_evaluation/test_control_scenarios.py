"""The control scenarios: every one passes on 10 noise seeds and stays within its bars to the
end; the grading itself; determinism; ``quad scenario`` and its bags."""
from __future__ import annotations

import json

import numpy as np
import pytest

from harness import run_quad
from quad_bag.reader import read_messages
from quad_common.ros.conversions import odometry_arrays
from quad_control.conversions import setpoint_from_msg
from quad_evaluation.scenarios import (
    CONTROL_PERIOD_S,
    SCENARIO_NAMES,
    MetricSpec,
    NoiseConfig,
    Trace,
    build_scenarios,
    grade,
    run_scenario,
)

SEEDS = range(10)
SCENARIOS = build_scenarios()


@pytest.mark.slow
@pytest.mark.parametrize('name', SCENARIO_NAMES)
def test_every_scenario_passes_on_ten_noise_seeds_and_holds_to_the_end(name):
    failures = []
    for seed in SEEDS:
        result = run_scenario(SCENARIOS[name], seed, NoiseConfig())
        failures += [f'seed {seed}: {m.vehicle}.{m.name} passed={m.passed} held={m.held} '
                     f'margin={m.margin:+.4f} {m.unit} settle={m.settle_s}'
                     for m in result.metrics if not m.ok]
    assert not failures, '\n'.join(failures)


def _trace(values: list[float]) -> Trace:
    n = len(values)
    t = np.arange(n) * CONTROL_PERIOD_S
    zeros = np.zeros((n, 3))
    p = zeros.copy()
    p[:, 1] = values  # north error = the values
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 1))
    return Trace('quad', t, p, q, zeros, zeros, zeros, zeros, zeros, np.zeros(n),
                 np.zeros((n, 4)))


def test_grading_latches_like_fcnd_and_also_requires_the_bar_to_hold():
    metric = MetricSpec('north_error', 'quad', 'north_error', 0.1,
                        window_s=5 * CONTROL_PERIOD_S, unit='m')
    # 5 samples over, 10 under (a window is 5 samples), then 5 over again, 10 under
    values = [0.2] * 5 + [0.05] * 10 + [0.3] * 5 + [0.02] * 10
    result = grade(metric, _trace(values))
    assert result.passed and not result.held  # FCND would pass it; we do not
    assert result.settle_s == pytest.approx(20 * CONTROL_PERIOD_S)
    assert result.max_abs == pytest.approx(0.02) and result.margin == pytest.approx(0.08)
    assert result.time_margin_s == pytest.approx((30 - 5 - 20) * CONTROL_PERIOD_S)
    steady = grade(metric, _trace([0.2] * 5 + [0.05] * 25))
    assert steady.ok and steady.settle_s == pytest.approx(5 * CONTROL_PERIOD_S)
    never = grade(metric, _trace([0.2] * 30))
    assert not never.passed and never.settle_s is None and never.margin == pytest.approx(-0.1)
    # negative signals count by magnitude
    assert not grade(metric, _trace([-0.5] * 30)).passed


def test_a_run_is_deterministic_and_the_seed_matters():
    scenario = SCENARIOS['fcnd3']
    a, b = (run_scenario(scenario, 7, NoiseConfig()) for _ in range(2))
    other = run_scenario(scenario, 8, NoiseConfig())
    for name in a.traces:
        np.testing.assert_array_equal(a.traces[name].p_W, b.traces[name].p_W)
        assert not np.array_equal(a.traces[name].p_W, other.traces[name].p_W)
    clean = run_scenario(scenario, 7, None)
    assert not np.array_equal(clean.traces['quad2'].p_W, a.traces['quad2'].p_W)


def test_noise_is_what_the_config_says():
    # the motor noise reaches the vehicle: hover with the loops closed moves it a little
    quiet = run_scenario(SCENARIOS['fcnd1'], 0, None).traces['quad']
    noisy = run_scenario(SCENARIOS['fcnd1'], 0, NoiseConfig()).traces['quad']
    assert np.abs(quiet.p_W - quiet.p_W[0]).max() < 1e-6
    assert np.abs(noisy.p_W - noisy.p_W[0]).max() > 1e-3
    with pytest.raises(ValueError, match='motor_noise_n'):
        NoiseConfig(motor_noise_n=-1.0)


def test_quad_scenario_prints_json_and_records_a_namespaced_bag(tmp_path):
    bag = tmp_path / 'fcnd4'
    done = run_quad('scenario', 'fcnd4', '--seed', '3', '--record', str(bag), '--json',
                    timeout_s=120.0)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout)
    (entry,) = report['scenarios']
    assert report['passed'] and entry['scenario'] == 'fcnd4' and entry['seeds'] == [3]
    metrics = {m['vehicle']: m for m in entry['metrics']}
    assert set(metrics) == {'quad1', 'quad2', 'quad3'}
    assert all(m['threshold'] == 0.1 and m['window_s'] == 1.5 and m['ok_runs'] == 1
               for m in metrics.values())
    assert all(0 < m['worst_margin'] < 0.1 for m in metrics.values())
    topics: dict[str, list] = {}
    for topic, _, msg in read_messages(bag):
        topics.setdefault(topic, []).append(msg)
    assert set(topics) == {f'/quad{i}/{t}' for i in (1, 2, 3)
                           for t in ('ground_truth/odom', 'setpoint', 'motor_commands')} | {
        '/scenario/result'}
    assert len(topics['/quad2/ground_truth/odom']) == 750  # 3 s at 250 Hz
    # the bag alone reproduces the graded error: quad2's last pose against its setpoint
    last = odometry_arrays(topics['/quad2/ground_truth/odom'][-1])['p_W']
    _, setpoint = setpoint_from_msg(topics['/quad2/setpoint'][-1])
    error = float(np.linalg.norm(last - setpoint.p_W))
    assert error < 0.1 - metrics['quad2']['worst_margin'] + 1e-9
    recorded = json.loads(topics['/scenario/result'][0].data)
    assert recorded['scenario'] == 'fcnd4' and recorded['passed']


def test_quad_scenario_exits_3_when_a_bar_is_missed_and_2_on_bad_input(tmp_path):
    weak = tmp_path / 'weak.yaml'
    weak.write_text('/**:\n  ros__parameters:\n    cascade:\n      kp_pos_xy: 2.0\n')
    done = run_quad('scenario', 'fcnd4', '--config', str(weak), timeout_s=120.0)
    assert done.returncode == 3, done.stdout + done.stderr
    assert 'FAIL' in done.stdout
    assert run_quad('scenario', 'nope').returncode == 2
    bad = tmp_path / 'bad.yaml'
    bad.write_text('/**:\n  ros__parameters:\n    cascade:\n      kp_bank: fast\n')
    done = run_quad('scenario', 'fcnd1', '--config', str(bad))
    assert done.returncode == 2 and 'kp_bank' in done.stderr
    done = run_quad('scenario', 'fcnd1', '--config', str(tmp_path / 'missing.yaml'))
    assert done.returncode == 2 and 'missing.yaml' in done.stderr
    done = run_quad('scenario', 'fcnd1', '--seeds', '0')
    assert done.returncode == 2 and '--seeds' in done.stderr

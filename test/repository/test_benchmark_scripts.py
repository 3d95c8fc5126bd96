"""The measuring scripts in scripts/ run and say what they measured (structure and sanity of
their JSON, not timings: those are recorded in docs/benchmarks.md)."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from harness import PYTHON

SCRIPTS = Path(__file__).resolve().parents[2] / 'scripts'


def run_script(name: str, *args: str) -> dict:
    done = subprocess.run([PYTHON, str(SCRIPTS / name), *args], capture_output=True, text=True,
                          timeout=180, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout)


def test_dds_cost_measures_every_subscriber_the_publisher_and_a_round_trip():
    result = run_script('dds_cost.py', '--messages', '200', '--subscribers', '2')
    assert result['benchmark'] == 'dds_cost' and result['subscribers'] == 2
    # every subscriber took the warm-up and the timed messages, nothing lost (reliable)
    assert result['subscriber_messages'] == [300, 300]
    assert all(cpu > 0 for cpu in result['subscriber_cpu_us_per_message'])
    assert result['publisher_cpu_us_per_subscriber'] * 2 == pytest.approx(
        result['publisher_cpu_us_per_message'], abs=0.2)
    assert result['round_trip_us'] > 0


def test_period_cost_times_the_cores_and_the_conversions():
    result = run_script('period_cost.py', '--calls', '100')
    timed = {k: v for k, v in result.items() if k.endswith('_us')}
    assert {'sim_advance_us', 'ekf_predict_imu_us', 'cascade_update_us',
            'odometry_bytes_build_us', 'odometry_rclpy_deserialize_us'} <= timed.keys()
    assert all(v > 0 for v in timed.values())


def test_yaw_fraction_mc_draws_the_filters_own_errors():
    """The Monte Carlo of the filter's linear model reproduces the filter's own yaw sigma (its
    errors are drawn through the logged F, Q, H, R, K), and grades the simulator's seeds."""
    result = run_script('yaw_fraction_mc.py', '--path', 'hover', '--duration', '8', '--runs',
                        '300', '--seeds', '2')
    model, sim = result['model'], result['simulator']
    assert model['runs'] == 300 and sim['runs'] == 2 and len(sim['fractions']) == 2
    for spread in model['spread_vs_sigma'].values():
        assert spread['rms_over_runs_rad'] == pytest.approx(spread['mean_sigma_rad'], rel=0.15)
    assert 0.55 < model['fraction_mean'] < 0.8
    assert set(model['autocorrelation_by_lag_s']) == {'0.1', '0.25', '0.5', '1', '2'}
    assert result['outside_of_seeds']['observed'] in (0, 1, 2)

"""Bag replay (issue 6): the IMU, GPS, magnetometer and barometer messages of a recorded EKF
scenario are fed to a real EKF node, and its /odom is compared with the ground truth in the
same bag.

``quad scenario ... --record`` writes the sensor samples the scenario's EKF was fed, as the sim
node publishes them, with ``/clock`` and ``/ground_truth/odom`` at every tick. Here
``harness.replay_ekf_inputs`` publishes the bag's ``/imu/data``, ``/gps/fix``, ``/gps/vel``,
``/magnetic_field`` and ``/air_pressure`` in stamp order into
:class:`quad_estimation.ekf_node.EkfNode`, which starts from nothing (it initializes from the
sensors, unlike the scenario's filter, which started from a perturbed truth) and applies its
inputs in stamp order as the IMU samples arrive; the replay waits for the node to take each
sensor message before the next IMU sample, as the lockstep simulator does, so no queue (keep
last 100) ever overflows. About 25 s: 10 s to fly and record the 30 s scenario, 15 s to read
66,000 messages and replay 51,000 of them.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from harness import replay_ekf_inputs, run_quad
from quad_bag.reader import read_messages
from quad_common.rates import NAV_PERIOD_S
from quad_common.ros.conversions import has_estimate, odometry_arrays, time_ns
from quad_estimation.ekf_node import EkfNode
from quad_estimation.evaluation import attitude_error

#: The recorded flight: the figure eight, heading through +-pi (``quad scenario ekf-circle``).
SCENARIO, SEED = 'ekf-circle', 1
#: The node's inputs (bag topics).
INPUTS = ('/imu/data', '/gps/fix', '/gps/vel', '/magnetic_field', '/air_pressure')
#: Graded after this [s]: the node initializes from the sensors and converges first.
SETTLE_S = 5.0


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp('replay') / SCENARIO
    done = run_quad('scenario', SCENARIO, '--seed', str(SEED), '--record', str(path), '--json',
                    timeout_s=180.0)
    assert done.returncode in (0, 3), done.stderr  # graded either way: the bag is the point
    return path


@pytest.mark.slow
def test_a_recorded_bag_replayed_into_the_ekf_node_follows_its_ground_truth(ros, bag):
    inputs, truth, recorded, result = [], {}, {}, None
    for topic, _, msg in read_messages(bag):
        if topic in INPUTS:
            inputs.append((topic, msg))
        elif topic == '/ground_truth/odom':
            truth[time_ns(msg.header.stamp)] = odometry_arrays(msg)
        elif topic == '/odom':
            recorded[time_ns(msg.header.stamp)] = odometry_arrays(msg)
        elif topic == '/scenario/result':
            result = json.loads(msg.data)
    assert result is not None and result['scenario'] == SCENARIO and result['seed'] == SEED
    imu_stamps = [time_ns(m.header.stamp) for t, m in inputs if t == '/imu/data']

    ekf = ros.node('ekf', EkfNode)
    estimates = {t: odometry_arrays(m)
                 for t, m in replay_ekf_inputs(ros, ekf, inputs).items() if has_estimate(m)}

    # an estimate for (nearly) every IMU stamp on the odometry's 10 ms grid, each at a stamp
    # of the bag's ground truth
    on_grid = [t for t in imu_stamps if t % round(NAV_PERIOD_S * 1e9) == 0]
    assert len(estimates) >= 0.95 * len(on_grid)
    assert set(estimates) <= set(truth)
    late = [t for t in sorted(estimates) if t >= SETTLE_S * 1e9]
    pos = np.array([np.linalg.norm(estimates[t]['p_W'] - truth[t]['p_W']) for t in late])
    att = np.array([np.linalg.norm(attitude_error(truth[t]['q_WB'], estimates[t]['q_WB']))
                    for t in late])
    print(f'\n[replay] {SCENARIO} seed {SEED}: {len(estimates)} estimates for '
          f'{len(imu_stamps)} IMU samples; from {SETTLE_S:g} s: position error max '
          f'{pos.max():.3f} m, rms {math.sqrt(np.mean(pos ** 2)):.3f} m; attitude error max '
          f'{att.max():.4f} rad; barometer {ekf.ekf.stats["barometer"]}')
    assert pos.max() < 1.0
    assert att.max() < 0.1
    # the barometer came through and holds the height: every reading of the bag fused but
    # the gate's 0.1 %, the vertical error decimetres (GPS alone: its 2 m sigma)
    baro = ekf.ekf.stats['barometer']
    readings = sum(topic == '/air_pressure' for topic, _ in inputs)
    assert readings == round(30.0 * 100) + 1 and baro.accepted >= 0.99 * readings
    vertical = np.array([abs(estimates[t]['p_W'][2] - truth[t]['p_W'][2]) for t in late])
    assert vertical.max() < 0.6
    # the node's covariance is the filter's: 3 sigma covers the position error
    sigma = np.array([np.sqrt(np.diag(estimates[t]['pose_cov'])[:3]) for t in late])
    errors = np.array([estimates[t]['p_W'] - truth[t]['p_W'] for t in late])
    assert np.mean(np.abs(errors) <= 3.0 * sigma) > 0.99
    # and the node agrees with the scenario's own filter (recorded in the same bag) to within
    # what two filters on the same data, started differently, may differ by
    common = [t for t in late if t in recorded]
    gap = max(np.linalg.norm(estimates[t]['p_W'] - recorded[t]['p_W']) for t in common)
    assert len(common) == len(late) and gap < 1.0

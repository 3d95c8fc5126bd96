"""Tests of the EKF's Monte Carlo harness (quad_evaluation.ekf_scenarios: the flights, the
seeded runs, the perturbed start), which test_estimation_acceptance and the ``quad scenario``
EKF entries share. The names test_estimation_acceptance imports are re-exported here."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.rotations import rotation_matrix
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import Ekf
from quad_estimation.evaluation import attitude_error
from quad_evaluation.ekf_scenarios import (
    FRAME,
    NS_PER_S,
    TICK_NS,
    flight,
    run_seed,
)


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

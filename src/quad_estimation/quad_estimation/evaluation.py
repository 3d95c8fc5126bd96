"""Consistency metrics of the EKF against ground truth (ROS-free): error state, NEES, bands.

The error state follows the filter's convention (:mod:`quad_estimation.ekf`): ``truth - est``
for vectors and ``Log(R_true R_est^T)`` (a rotation vector in map axes) for the attitude, so
``e^T P^-1 e`` is the NEES of a filter whose covariance is honest. Averaged over N runs the
NEES of an n-state consistent filter is ``chi2(n N) / N``; :func:`chi2_band` gives that
average's two-sided band (Bar-Shalom, Li, Kirubarajan, "Estimation with Applications to Tracking
and Navigation", 2001, sec. 5.4.2). The same holds for the NIS of an m-dof measurement.
"""
from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from quad_common.rotations import euler_zyx_from_quat, wrap_angle
from quad_estimation.ekf import (
    IDX_ACCEL_BIAS,
    IDX_GYRO_BIAS,
    IDX_P,
    IDX_THETA,
    IDX_V,
    Ekf,
    EkfState,
)


def attitude_error(q_true: np.ndarray, q_est: np.ndarray) -> np.ndarray:
    """``Log(R_true R_est^T)`` [rad; map axes], (3,): the filter's attitude error."""
    return (Rotation.from_quat(q_true) * Rotation.from_quat(q_est).inv()).as_rotvec()


def yaw_error(q_true: np.ndarray, q_est: np.ndarray) -> float:
    """True minus estimated ZYX yaw [rad], wrapped to (-pi, pi]."""
    return float(wrap_angle(euler_zyx_from_quat(q_true)[2] - euler_zyx_from_quat(q_est)[2]))


def error_state(ekf: Ekf, truth: Mapping[str, np.ndarray],
                state: EkfState | None = None) -> np.ndarray:
    """The true error of ``ekf``'s state (dim,), from ``truth``: ``p_W``, ``v_W``, ``q_WB``
    and, where known, ``accel_bias``, ``gyro_bias`` [body], ``wind_W`` (2,) and ``baro_bias``
    (missing ones count as 0)."""
    s = state if state is not None else ekf.state
    e = np.zeros(ekf.dim)
    e[IDX_P:IDX_P + 3] = np.asarray(truth['p_W']) - s.p_W
    e[IDX_V:IDX_V + 3] = np.asarray(truth['v_W']) - s.v_W
    e[IDX_THETA:IDX_THETA + 3] = attitude_error(np.asarray(truth['q_WB']), s.q_WB)
    e[IDX_ACCEL_BIAS:IDX_ACCEL_BIAS + 3] = np.asarray(truth.get('accel_bias', np.zeros(3))) \
        - s.accel_bias
    e[IDX_GYRO_BIAS:IDX_GYRO_BIAS + 3] = np.asarray(truth.get('gyro_bias', np.zeros(3))) \
        - s.gyro_bias
    if ekf.idx_wind >= 0:
        e[ekf.idx_wind:ekf.idx_wind + 2] = np.asarray(truth.get('wind_W', np.zeros(2))) \
            - s.wind_W
    if ekf.idx_baro >= 0:
        e[ekf.idx_baro] = float(truth.get('baro_bias', 0.0)) - s.baro_bias
    return e


def nees(error: np.ndarray, covariance: np.ndarray) -> float:
    """Normalized estimation error squared ``e^T P^-1 e`` [1]."""
    return float(error @ np.linalg.solve(covariance, error))


def chi2_band(dof: int, runs: int, probability: float = 0.95) -> tuple[float, float]:
    """Two-sided ``probability`` band of the average over ``runs`` of a chi2(``dof``) variable:
    ``chi2.ppf((1 -+ p) / 2, dof * runs) / runs``. For dof 7 and 20 runs: (5.46, 8.73)."""
    if dof < 1 or runs < 1 or not 0.0 < probability < 1.0:
        raise ValueError(f'chi2_band: dof {dof} and runs {runs} must be >= 1 and probability '
                         f'{probability} in (0, 1)')
    tail = 0.5 * (1.0 - probability)
    return (float(chi2.ppf(tail, dof * runs)) / runs,
            float(chi2.ppf(1.0 - tail, dof * runs)) / runs)


def fraction_inside(values: np.ndarray, low: float, high: float) -> float:
    """Fraction of ``values`` within [low, high] [1] (NaN for none)."""
    values = np.asarray(values, dtype=float)
    if values.size == 0:
        return math.nan
    return float(np.mean((values >= low) & (values <= high)))

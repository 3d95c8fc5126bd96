#!/usr/bin/env python3
"""The per-run one-sigma yaw fraction of a filter whose model is exact, against the simulator's.

    .venv/bin/python scripts/yaw_fraction_mc.py --path hover --duration 20 --runs 2000 --seeds 20

FCND's scenario 10 bar (55-85 % of the samples from 5 s with the yaw error within one sigma,
``quad scenario ekf-hover``'s ``yaw_within_1sigma``) is graded on single runs, so how widely a
consistent filter's fraction scatters depends on how long its yaw error stays correlated. This
script measures that from the EKF's own model: one run (seed 0 of ``path``) logs every
prediction's ``F`` and ``Q`` and every accepted update's ``H``, ``R`` and gain ``K`` (filterpy's
``KalmanFilter`` replaced by a logging subclass), then ``runs`` error processes are drawn as the
linear filter model says they evolve, ``e <- F e + w`` (w ~ N(0, Q)) and at each update ``e <-
(I - K H) e - K v`` (v ~ N(0, R)), from ``e ~ N(0, P0)``: the errors of a filter whose noise,
dynamics and measurement models are exactly right. Their yaw error (the filter's ZYX yaw
Jacobian on the attitude error) is graded against that run's yaw sigma, as the scenario grades.

Prints one JSON document: for the model's Monte Carlo and (``--seeds`` > 0) for the simulator's
seeds 0..seeds-1 (``quad_evaluation.ekf_scenarios.run_seed``, the scenario's runs), the per-run
fraction (mean, sd, quantiles, the share outside 55-85 %), the share of runs whose yaw error
passes 0.1 rad from 5 s (FCND 07's attitude bar), the yaw error's pooled autocorrelation from
5 s (lags up to 8 s, within the graded samples), the rms over runs of each run's mean yaw error
and the mean of the within-run sd, and the spread over runs against the filter's sigma at a
few times.
"""
from __future__ import annotations

import argparse
import json
import math
import sys

import filterpy.kalman
import numpy as np

import quad_estimation.ekf as ekf_module
from quad_common.rotations import unit_rotation_matrix
from quad_estimation.ekf import IDX_THETA, Ekf
from quad_evaluation import ekf_scenarios as es

#: The bar's band and the autocorrelation lags reported [s].
BAND = (0.55, 0.85)
LAGS_S = (0.1, 0.25, 0.5, 1.0, 2.0, 4.0, 8.0)


class _LoggingKalmanFilter(filterpy.kalman.KalmanFilter):
    """filterpy's filter, appending each predict's (F, Q) and update's (H, R, K) to ``log``."""

    log: list[tuple] = []

    def predict(self, u=None, B=None, F=None, Q=None):
        """Log (F, Q), then predict."""
        self.log.append(('predict', np.array(F), np.array(Q)))
        return super().predict(u=u, B=B, F=F, Q=Q)

    def update(self, z, R=None, H=None):
        """Update, then log (H, R, K)."""
        super().update(z, R=R, H=H)
        self.log.append(('update', np.array(H), np.atleast_2d(np.array(R, float)),
                         np.array(self.K)))


def _yaw_jacobian(q_WB: np.ndarray) -> np.ndarray:
    """d yaw / d dtheta (3,) at attitude ``q_WB``: ``Ekf.sigma_yaw``'s."""
    r = unit_rotation_matrix(q_WB)
    cos_pitch = math.hypot(r[0, 0], r[1, 0])
    jac = np.array([0.0, 0.0, 1.0])
    if cos_pitch > 1e-6:
        tan_pitch = -r[2, 0] / cos_pitch
        jac[0], jac[1] = tan_pitch * r[0, 0] / cos_pitch, tan_pitch * r[1, 0] / cos_pitch
    return jac


def logged_run(path: str, duration_s: float) -> tuple[es.Run, list[tuple], list[int]]:
    """Seed 0's run with the filter's steps logged; for each record, how many steps precede
    it (the record follows the tick's last call)."""
    marks: list[tuple[int, int]] = []
    log: list[tuple] = []
    _LoggingKalmanFilter.log = log
    original = ekf_module.KalmanFilter
    ekf_module.KalmanFilter = _LoggingKalmanFilter
    try:
        run = es.run_seed(0, duration_s, path=path,
                          check=lambda ekf: marks.append((len(log), ekf.t_ns)))
    finally:
        ekf_module.KalmanFilter = original
    last: dict[int, int] = {}
    for steps, t_ns in marks:
        last[t_ns] = steps
    at = [last[round(t * es.NS_PER_S)] for t in run.t_s]
    return run, log, at


def model_yaw_errors(run: es.Run, log: list[tuple], at: list[int], runs: int,
                     path: str, seed: int = 1) -> np.ndarray:
    """(runs, K) yaw errors at the records of ``run`` of the filter's own linear model."""
    ekf = Ekf(es.EkfConfig(), es.FRAME)
    P0 = ekf.initial_covariance()
    n = ekf.dim
    drawn = [i for i in range(n) if i != ekf.idx_baro]  # as perturbed_start: the barometer's
    rng = np.random.default_rng(seed)                   # offset is fixed by its first reading
    e = np.zeros((runs, n))
    e[:, drawn] = rng.multivariate_normal(np.zeros(len(drawn)), P0[np.ix_(drawn, drawn)],
                                          size=runs)
    fl = es.flight(max(es.FLIGHT_S, float(run.t_s[-1])), path)
    ticks = np.round(run.t_s * es.NS_PER_S / es.TICK_NS).astype(int)
    jac = np.array([_yaw_jacobian(fl.q_WB[k]) for k in ticks])
    records: dict[int, list[int]] = {}
    for j, steps in enumerate(at):
        records.setdefault(steps, []).append(j)
    yaw = np.zeros((runs, len(at)))
    eye = np.eye(n)
    for i in range(len(log) + 1):
        for j in records.get(i, ()):
            yaw[:, j] = e[:, IDX_THETA:IDX_THETA + 3] @ jac[j]
        if i == len(log):
            break
        step = log[i]
        if step[0] == 'predict':
            F, Q = step[1], step[2]
            w, V = np.linalg.eigh(Q)
            e = e @ F.T + (rng.standard_normal((runs, n)) * np.sqrt(np.maximum(w, 0.0))) @ V.T
        else:
            H, R, K = step[1], step[2], step[3]
            v = rng.standard_normal((runs, H.shape[0])) @ np.linalg.cholesky(R).T
            e = e @ (eye - K @ H).T - v @ K.T
    return yaw


def statistics(t_s: np.ndarray, yaw: np.ndarray, sigma: np.ndarray) -> dict:
    """The per-run fraction and the error's correlation of (runs, K) yaw errors ``yaw``
    against the sigmas ``sigma`` (runs, K) or (K,)."""
    g = t_s >= es.SETTLE_S - 1e-9
    sigma = np.broadcast_to(sigma, yaw.shape)
    frac = np.mean(np.abs(yaw[:, g]) <= sigma[:, g], axis=1)
    y = yaw[:, g]
    dt = float(t_s[1] - t_s[0])
    c0 = float(np.mean(y * y))
    acf = {}
    for lag_s in LAGS_S:
        lag = round(lag_s / dt)
        if lag >= y.shape[1]:  # longer than the graded samples
            break
        acf[f'{lag_s:g}'] = round(float(np.mean(y[:, :-lag] * y[:, lag:])) / c0, 3)
    spread = {}
    for t in (5.0, 10.0, float(t_s[-1])):
        k = int(np.argmin(np.abs(t_s - t)))
        spread[f'{t_s[k]:g}'] = {'rms_over_runs_rad': round(float(np.sqrt(np.mean(
            yaw[:, k] ** 2))), 4), 'mean_sigma_rad': round(float(sigma[:, k].mean()), 4)}
    low, high = BAND
    outside = (frac < low) | (frac > high)
    return {
        'runs': int(len(frac)),
        'fraction_mean': round(float(frac.mean()), 3),
        'fraction_sd': round(float(frac.std()), 3),
        'fraction_quantiles_2.5_10_50_90_97.5': np.round(np.quantile(
            frac, [0.025, 0.1, 0.5, 0.9, 0.975]), 3).tolist(),
        'share_below_band': round(float(np.mean(frac < low)), 4),
        'share_above_band': round(float(np.mean(frac > high)), 4),
        'share_outside_band': round(float(np.mean(outside)), 4),
        'share_yaw_error_over_0.1_rad': round(float(np.mean(np.abs(y).max(axis=1) > 0.1)), 4),
        'autocorrelation_by_lag_s': acf,
        'per_run_mean_rms_rad': round(float(np.sqrt(np.mean(y.mean(axis=1) ** 2))), 4),
        'within_run_sd_mean_rad': round(float(y.std(axis=1).mean()), 4),
        'spread_vs_sigma': spread,
        'fractions': np.round(frac, 3).tolist() if len(frac) <= 100 else None,
    }


def main(argv: list[str] | None = None) -> int:
    """Run the model's Monte Carlo and the simulator's seeds; print JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--path', choices=sorted(es.REFERENCES), default='hover')
    parser.add_argument('--duration', type=float, default=20.0, help='run length [s]')
    parser.add_argument('--runs', type=int, default=2000, help="the model's Monte Carlo runs")
    parser.add_argument('--seeds', type=int, default=20, help="the simulator's seeds (0: none)")
    args = parser.parse_args(argv)
    run, log, at = logged_run(args.path, args.duration)
    yaw = model_yaw_errors(run, log, at, args.runs, args.path)
    low, high = BAND
    model = statistics(run.t_s, yaw, run.yaw_sigma)
    p = model['share_outside_band']
    out = {'path': args.path, 'duration_s': args.duration, 'band': list(BAND),
           'model': model}
    if args.seeds > 0:
        sims = [es.run_seed(s, args.duration, path=args.path) for s in range(args.seeds)]
        sim = statistics(run.t_s, np.array([r.euler_err[:, 2] for r in sims]),
                         np.array([r.yaw_sigma for r in sims]))
        k = sum(f < low or f > high for f in sim['fractions'])
        out['simulator'] = sim
        out['outside_of_seeds'] = {
            'observed': int(k),
            'expected_from_model': round(p * args.seeds, 2),
            'p_at_least_observed_from_model': round(float(sum(
                math.comb(args.seeds, i) * p ** i * (1 - p) ** (args.seeds - i)
                for i in range(k, args.seeds + 1))), 3),
            'p_all_inside_from_model': round((1 - p) ** args.seeds, 4)}
    print(json.dumps(out, indent=2))
    return 0


if __name__ == '__main__':
    sys.exit(main())

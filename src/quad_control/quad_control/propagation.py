"""The vehicle state at each IMU sample, from the latest estimate before it (ROS-free).

A flight controller runs its body-rate loop on the gyro and its outer loops on the estimator's
output (PX4's rate controller takes ``vehicle_angular_velocity``, the bias-corrected gyro, at
the IMU rate, and its attitude and position loops the EKF's outputs): the estimator is then
off the fast loop's critical path. ``EstimatePropagator`` gives the cascade the state at the
time ``t`` of an IMU sample from the newest estimate stamped before ``t`` (stamp ``s``):

- body rates: the gyro sample of ``t`` less the gyro bias, the difference between the gyro
  sample of an estimate's stamp and that estimate's rates (an EKF's rates are the gyro less
  its bias estimate), low-passed with ``bias_filter_s`` (so an estimate whose rates are not
  the gyro's, such as ground truth, gives the mean of the noise, not one sample of it); an
  estimate that arrives before its gyro sample is taken in when the sample comes, so the
  bias does not depend on which message arrived first;
- attitude: the estimate's, turned on by those rates over the gyro samples in (s, t];
- position: the estimate's moved on with its velocity for t - s; velocity: the estimate's.

Time: integer nanoseconds. Frames: ``map`` ENU, ``base_link`` FLU, quaternions x, y, z, w.

Deterministic pairing (lockstep): estimates come every ``period_ns`` (their stamps on that
grid). The estimate for ``t`` is the one on the grid's last point before ``t`` (at ``t`` = 0,
the one of time 0), so an
estimate computed from the IMU sample of ``s`` is used from the next sample on, while the
estimator runs beside the controller instead of before it; ``ready(t)`` says whether it (or a
newer one) has arrived. An estimate that arrived unusable (NaN, a wrong frame) still counts
as arrived: the previous one goes on, getting older.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

#: Gyro samples kept for the attitude propagation (at 250 Hz, 2 s; an estimate in use goes on
#: turning with each new sample, however old it gets).
GYRO_HISTORY = 500
#: Estimates kept (the one in use and the ones that arrived ahead of their time).
ESTIMATE_HISTORY = 4


@dataclass(frozen=True)
class Estimate:
    """One estimate: stamp [ns], position [m], velocity [m/s] (map), attitude q_WB (x, y, z,
    w), body rates [rad/s] (base_link); ``valid`` False for "no estimate" (an estimator still
    initializing)."""

    t_ns: int
    p_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    v_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
    q_WB: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    omega_B: tuple[float, float, float] = (0.0, 0.0, 0.0)
    valid: bool = True


@dataclass(frozen=True)
class State:
    """The state the cascade acts on at ``t_ns``, and the stamp of the estimate it came from."""

    t_ns: int
    estimate_ns: int
    p_W: tuple[float, float, float]
    v_W: tuple[float, float, float]
    q_WB: tuple[float, float, float, float]
    omega_B: tuple[float, float, float]

    @property
    def age_s(self) -> float:
        """How old the estimate is at ``t_ns`` [s]."""
        return (self.t_ns - self.estimate_ns) / 1e9


class EstimatePropagator:
    """See the module docstring."""

    def __init__(self, period_ns: int, bias_filter_s: float = 1.0) -> None:
        if period_ns <= 0:
            raise ValueError(f'propagation: the estimate period must be > 0 ns, got {period_ns}')
        if not (math.isfinite(bias_filter_s) and bias_filter_s >= 0):
            raise ValueError(f'propagation: bias_filter_s must be >= 0, got {bias_filter_s}')
        self.period_ns = period_ns
        self.bias_filter_s = bias_filter_s
        self.gyro: deque[tuple[int, float, float, float]] = deque(maxlen=GYRO_HISTORY)
        self.estimates: deque[Estimate] = deque(maxlen=ESTIMATE_HISTORY)
        self.arrived_ns = -1  # the newest stamp of an estimate that arrived, usable or not
        self.bias_B = [0.0, 0.0, 0.0]
        self._bias_ns: int | None = None
        self._bias_queue: list[Estimate] = []  # estimates not yet taken into the bias
        self._cache: tuple[Estimate, int, tuple[float, ...], tuple[float, ...]] | None = None

    def restart(self, t_ns: int, window_ns: int) -> None:
        """Time jumped to ``t_ns`` (a restarted clock, a bogus stamp): forget the gyro and
        every estimate farther than ``window_ns`` from it."""
        kept = [e for e in self.estimates if abs(e.t_ns - t_ns) <= window_ns]
        self.gyro.clear()
        self.estimates = deque(kept, maxlen=ESTIMATE_HISTORY)
        self.arrived_ns = max((e.t_ns for e in kept), default=-1)
        self._bias_ns = None
        self._bias_queue = []
        self._cache = None

    def add_gyro(self, t_ns: int, gyro_B: tuple[float, float, float]) -> None:
        """A gyro sample [rad/s; base_link] of time ``t_ns`` (in time order; a repeat of the
        newest is ignored)."""
        if self.gyro and t_ns <= self.gyro[-1][0]:
            return
        self.gyro.append((t_ns, float(gyro_B[0]), float(gyro_B[1]), float(gyro_B[2])))

    def add_estimate(self, estimate: Estimate | None, t_ns: int) -> None:
        """The estimate stamped ``t_ns`` arrived: ``estimate`` None when it was unusable."""
        self.arrived_ns = max(self.arrived_ns, t_ns)
        if estimate is None or any(e.t_ns == t_ns for e in self.estimates):
            return
        self.estimates.append(estimate)
        if len(self.estimates) > 1 and self.estimates[-2].t_ns > t_ns:  # out of order
            self.estimates = deque(sorted(self.estimates, key=lambda e: e.t_ns),
                                   maxlen=ESTIMATE_HISTORY)
        if estimate.valid:
            self._bias_queue.append(estimate)

    def needed_ns(self, t_ns: int) -> int:
        """The stamp of the estimate that pairs with the IMU sample of ``t_ns``: the grid's
        last point before it, and at time 0 the estimate of time 0 (there is none before)."""
        return max((t_ns - 1) // self.period_ns * self.period_ns, 0)

    def ready(self, t_ns: int) -> bool:
        """Whether the estimate for ``t_ns`` (or a newer one) has arrived."""
        return self.arrived_ns >= self.needed_ns(t_ns)

    def state_at(self, t_ns: int) -> State | None:
        """The state at the IMU sample of ``t_ns`` (``add_gyro`` first) from the newest estimate
        stamped before it (or, with none, at it: a controller that joined late); None when
        there is none, or it says "no estimate"."""
        chosen = None
        for e in self.estimates:
            if e.t_ns < t_ns or (chosen is None and e.t_ns == t_ns):
                chosen = e
        self._take_bias(t_ns)
        if chosen is None or not chosen.valid:
            return None
        return self._propagate(chosen, t_ns)

    # -- internals ----------------------------------------------------------------------------
    def _gyro_at(self, t_ns: int) -> tuple[int, float, float, float] | None:
        for sample in reversed(self.gyro):
            if sample[0] == t_ns:
                return sample
            if sample[0] < t_ns:
                return None
        return None

    def _take_bias(self, t_ns: int) -> None:
        """Take the estimates stamped before ``t_ns`` into the bias, in stamp order (so the
        bias at t does not depend on whether a later estimate arrived before the sample)."""
        queue = self._bias_queue
        queue.sort(key=lambda e: e.t_ns)
        while queue and queue[0].t_ns < t_ns:
            self._update_bias(queue.pop(0))

    def _update_bias(self, e: Estimate) -> None:
        sample = self._gyro_at(e.t_ns)
        if sample is None:
            return
        raw = [sample[i + 1] - e.omega_B[i] for i in range(3)]
        if self._bias_ns is None or self.bias_filter_s <= 0:
            gain = 1.0 if self.bias_filter_s <= 0 else 0.0
        else:
            gain = 1.0 - math.exp(-(e.t_ns - self._bias_ns) / 1e9 / self.bias_filter_s)
        self._bias_ns = e.t_ns
        self.bias_B = [b + gain * (r - b) for b, r in zip(self.bias_B, raw, strict=True)]

    def _propagate(self, e: Estimate, t_ns: int) -> State:
        """The attitude turned on from the estimate's (or, for the same estimate as last
        time, from where that left it: an estimate older than the gyro history kept goes on
        turning) over the gyro samples up to ``t_ns``."""
        bx, by, bz = self.bias_B
        cache = self._cache
        if cache is not None and cache[0] is e and cache[1] <= t_ns:
            _, last, q, rates = cache
        else:
            last, q, rates = e.t_ns, e.q_WB, e.omega_B
        qx, qy, qz, qw = q
        samples = []
        for sample in reversed(self.gyro):  # the newest first: those after ``last``
            if sample[0] <= last:
                break
            if sample[0] <= t_ns:
                samples.append(sample)
        for t, gx, gy, gz in reversed(samples):
            rates = (gx - bx, gy - by, gz - bz)
            qx, qy, qz, qw = _turn(qx, qy, qz, qw, rates, (t - last) / 1e9)
            last = t
        norm = math.sqrt(qx * qx + qy * qy + qz * qz + qw * qw)
        q = (qx / norm, qy / norm, qz / norm, qw / norm) if samples else q
        self._cache = (e, last, q, rates)
        dt = (t_ns - e.t_ns) / 1e9
        p = (e.p_W[0] + e.v_W[0] * dt, e.p_W[1] + e.v_W[1] * dt, e.p_W[2] + e.v_W[2] * dt)
        return State(t_ns, e.t_ns, p, e.v_W, tuple(q), tuple(rates))


def _turn(qx: float, qy: float, qz: float, qw: float, w: tuple[float, float, float],
          dt: float) -> tuple[float, float, float, float]:
    """q_WB turned by body rates ``w`` [rad/s] for ``dt`` [s] (q * exp(w dt / 2))."""
    wx, wy, wz = w[0] * dt, w[1] * dt, w[2] * dt
    angle = math.sqrt(wx * wx + wy * wy + wz * wz)
    if angle < 1e-12:
        return qx, qy, qz, qw
    s = math.sin(0.5 * angle) / angle
    dx, dy, dz, dw = wx * s, wy * s, wz * s, math.cos(0.5 * angle)
    return (qw * dx + qx * dw + qy * dz - qz * dy,
            qw * dy - qx * dz + qy * dw + qz * dx,
            qw * dz + qx * dy - qy * dx + qz * dw,
            qw * dw - qx * dx - qy * dy - qz * dz)

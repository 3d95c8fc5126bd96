"""Fault injection: what can go wrong in flight, when, and what it does to the vehicle (ROS-free).

A fault is written ``KIND@T[:DURATION]`` (``quad fly --fault``, repeatable): it starts at
simulated time ``T`` [s] and lasts ``DURATION`` [s], or to the end of the flight when that is
left out (except the instantaneous kinds, below). The kinds:

=====================  ============================================================  =========
kind                   effect (magnitudes: :class:`FaultConfig`, config/faults.yaml)  default
                                                                                     duration
=====================  ============================================================  =========
``gps-loss``           no GPS fix or velocity                                        to the end
``gps-glitch``         every fix jumps by ``gps_glitch_offset_m`` (a multipath jump)  3 s
``imu-spike``          ``imu_spike_accel_mps2`` and ``imu_spike_gyro_radps`` added to  4 ms (one
                       every IMU sample (clipped at the IMU's range)               sample)
``mag-disturbance``    the field the magnetometer reads is the Earth field turned by  to the end
                       ``mag_disturbance_rad`` about up (a steel structure nearby)
``lidar-blackout``     the scan sees nothing (the scan node applies it)              to the end
``wind-gust``          ``wind_gust_mps`` added to the wind                           5 s
``node-crash:NAME``    SIGKILL of node NAME (the fault injector node applies it)     instant
``motor-degraded:I``   rotor I (0-3, quad_common.vehicle's order) gives at most       to the end
                       ``motor_degraded_fraction`` of its maximum thrust
``cpu-hog``            two busy processes per core at a higher priority than the      2 s
                       graph's (the fault injector node starts and stops them): an
                       overloaded flight computer
=====================  ============================================================  =========

``FaultSchedule`` answers which faults are active at a time and which started or ended in an
interval, so the simulator and the nodes apply them and report each change (the sim node on
``faults``). Nothing here reads a clock: time is passed in, in integer nanoseconds.
"""
from __future__ import annotations

import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_common.config_field import config_field, validate
from quad_common.rotations import rotate_inverse
from quad_sim.sensors import GpsSample, ImuSample, MagSample

NS_PER_S = 1_000_000_000

#: Kinds and whether they need a target (``:NAME`` or ``:I``).
KINDS = {'gps-loss': '', 'gps-glitch': '', 'imu-spike': '', 'mag-disturbance': '',
         'lidar-blackout': '', 'wind-gust': '', 'node-crash': 'NAME',
         'motor-degraded': 'I', 'cpu-hog': ''}
#: Default durations [s] (inf: to the end of the flight; 0: instantaneous, node-crash only).
DEFAULT_DURATION_S = {'gps-loss': math.inf, 'gps-glitch': 3.0, 'imu-spike': 0.004,
                      'mag-disturbance': math.inf, 'lidar-blackout': math.inf,
                      'wind-gust': 5.0, 'node-crash': 0.0, 'motor-degraded': math.inf,
                      'cpu-hog': 2.0}
#: Faults the simulator applies; the scan node applies lidar-blackout, the injector node-crash
#: and cpu-hog (INJECTOR_KINDS).
SIM_KINDS = ('gps-loss', 'gps-glitch', 'imu-spike', 'mag-disturbance', 'wind-gust',
             'motor-degraded')
#: Of those, the kinds that change the sensors' samples, and those that change the dynamics.
INJECTOR_KINDS = ('node-crash', 'cpu-hog')
SENSOR_KINDS = ('gps-loss', 'gps-glitch', 'imu-spike', 'mag-disturbance')
DYNAMICS_KINDS = ('wind-gust', 'motor-degraded')
_NAME = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


class FaultSpecError(ValueError):
    """A fault that cannot be parsed, naming what is wrong."""


@dataclass(frozen=True)
class Fault:
    """One fault: ``kind`` from ``start_s`` for ``duration_s`` (inf: to the end)."""

    kind: str
    start_s: float
    duration_s: float
    target: str = ''
    """The node's name (node-crash) or the rotor index (motor-degraded); else ''."""
    spec: str = ''
    """The text it was parsed from (how reports name it)."""

    @property
    def start_ns(self) -> int:
        """Start [ns]."""
        return round(self.start_s * NS_PER_S)

    @property
    def end_ns(self) -> float:
        """End [ns] (exclusive; inf for open-ended; a zero duration covers one instant)."""
        return math.inf if math.isinf(self.duration_s) else \
            self.start_ns + round(self.duration_s * NS_PER_S)

    def active(self, t_ns: int) -> bool:
        """Whether the fault acts at ``t_ns`` (a node crash: never; it happens once, see
        :meth:`FaultSchedule.step`)."""
        return self.start_ns <= t_ns < self.end_ns

    def to_dict(self) -> dict:
        """JSON-friendly form."""
        return {'spec': self.spec, 'kind': self.kind, 'start_s': self.start_s,
                'duration_s': None if math.isinf(self.duration_s) else self.duration_s,
                'target': self.target}


def _number(text: str, what: str, spec: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise FaultSpecError(f'fault {spec!r}: {what} {text!r} is not a number') from None
    if not math.isfinite(value) or value < 0:
        raise FaultSpecError(f'fault {spec!r}: {what} must be a finite number >= 0 s, got '
                             f'{text}')
    return value


def parse_fault(spec: str) -> Fault:
    """A fault from ``KIND[:TARGET]@T[:DURATION]``; FaultSpecError naming what is wrong."""
    text = str(spec).strip()
    kind_part, at, time_part = text.partition('@')
    if not at or not kind_part or not time_part:
        raise FaultSpecError(f'fault {spec!r}: expected KIND@T[:DURATION], e.g. gps-loss@30:10 '
                             f'(kinds: {", ".join(_kind_names())})')
    kind, _, target = kind_part.partition(':')
    if kind not in KINDS:
        raise FaultSpecError(f'fault {spec!r}: unknown kind {kind!r}; choose one of '
                             f'{", ".join(_kind_names())}')
    needs = KINDS[kind]
    if needs and not target:
        raise FaultSpecError(f'fault {spec!r}: {kind} needs a target, {kind}:{needs}@T')
    if not needs and target:
        raise FaultSpecError(f'fault {spec!r}: {kind} takes no target (got {target!r})')
    if needs == 'I':
        if target not in ('0', '1', '2', '3'):
            raise FaultSpecError(f'fault {spec!r}: the rotor index must be 0, 1, 2 or 3, got '
                                 f'{target!r}')
    elif needs == 'NAME' and not _NAME.fullmatch(target):
        raise FaultSpecError(f'fault {spec!r}: {target!r} is not a node name')
    start_text, colon, duration_text = time_part.partition(':')
    start = _number(start_text, 'the start time', spec)
    if colon:
        if kind == 'node-crash':
            raise FaultSpecError(f'fault {spec!r}: a node crash has no duration (restartable '
                                 'nodes are restarted by the launcher)')
        duration = _number(duration_text, 'the duration', spec)
        if duration == 0.0:
            raise FaultSpecError(f'fault {spec!r}: the duration must be > 0 s')
    else:
        duration = DEFAULT_DURATION_S[kind]
    return Fault(kind, start, duration, target, text)


def _kind_names() -> list[str]:
    return [f'{k}:{v}' if v else k for k, v in KINDS.items()]


def parse_faults(specs: Iterable[str]) -> list[Fault]:
    """Every fault of ``specs``, in start order (stable)."""
    return sorted((parse_fault(s) for s in specs), key=lambda f: f.start_ns)


@dataclass(frozen=True)
class FaultConfig:
    """How strong each fault is (config/faults.yaml)."""

    gps_glitch_offset_m: tuple[float, float, float] = config_field(
        (10.0, 0.0, 0.0), 'm; map E, N, U',
        "gps-glitch: the jump of every fix (the EKF scenario's 10 m east)")
    imu_spike_accel_mps2: tuple[float, float, float] = config_field(
        (40.0, -40.0, 40.0), 'm/s^2; base_link',
        'imu-spike: added to the specific force (then clipped at the range)')
    imu_spike_gyro_radps: tuple[float, float, float] = config_field(
        (8.0, -8.0, 4.0), 'rad/s; base_link', 'imu-spike: added to the body rates')
    mag_disturbance_rad: float = config_field(
        0.8, 'rad', 'mag-disturbance: the turn of the field read about up (46 degrees)')
    wind_gust_mps: tuple[float, float, float] = config_field(
        (6.0, 4.0, 0.0), 'm/s; map E, N, U', 'wind-gust: added to the wind (7.2 m/s across)')
    motor_degraded_fraction: float = config_field(
        0.5, '1', "motor-degraded: the rotor's maximum thrust as a fraction of the vehicle's",
        gt=0.0, le=1.0)

    def __post_init__(self) -> None:
        validate(self)


@dataclass
class FaultChange:
    """A fault starting (``active`` True) or ending at ``t_ns``."""

    fault: Fault
    t_ns: int
    active: bool

    def __str__(self) -> str:
        return (f'fault {self.fault.spec} {"starts" if self.active else "ends"} at '
                f'{self.t_ns / NS_PER_S:.3f} s')


@dataclass
class FaultSchedule:
    """The faults of a flight and which act when; see the module docstring."""

    faults: Sequence[Fault] = ()
    kinds: Sequence[str] | None = None
    """Only these kinds (None: all), e.g. the simulator's :data:`SIM_KINDS`."""
    _on: set[int] = field(default_factory=set)   # indices of the active faults
    _done: set[int] = field(default_factory=set)  # indices that have ended

    def __post_init__(self) -> None:
        self.faults = [f for f in self.faults if self.kinds is None or f.kind in self.kinds]

    def __bool__(self) -> bool:
        return bool(self.faults)

    def step(self, t_ns: int) -> list[FaultChange]:
        """The changes at ``t_ns`` (call with increasing times): faults whose start has come
        begin, faults whose end has passed end. A zero-duration fault begins at the first time
        at or after its start and ends at the next call."""
        changes = []
        for i, f in enumerate(self.faults):
            if i in self._done:
                continue
            if i in self._on:
                if t_ns >= f.end_ns or f.duration_s == 0.0:
                    self._on.discard(i)
                    self._done.add(i)
                    changes.append(FaultChange(f, t_ns, False))
            elif t_ns >= f.start_ns:
                if t_ns >= f.end_ns and f.duration_s > 0.0:  # wholly skipped: both at once
                    self._done.add(i)
                    changes += [FaultChange(f, t_ns, True), FaultChange(f, t_ns, False)]
                else:
                    self._on.add(i)
                    changes.append(FaultChange(f, t_ns, True))
        return changes

    def active(self, kind: str) -> list[Fault]:
        """The faults of ``kind`` active since the last ``step``."""
        return [self.faults[i] for i in sorted(self._on) if self.faults[i].kind == kind]

    def any_active(self, kind: str) -> bool:
        """Whether a fault of ``kind`` is active since the last ``step``."""
        return any(self.faults[i].kind == kind for i in self._on)


class FaultInjector:
    """What the active faults do to the sensors' samples and to the dynamics: the one place
    where each fault's effect is written, for the simulator and the scenario runner.

    ``step(t_ns)`` at each instant (increasing) starts and ends the faults due and returns
    the changes; then ``gust_W``, ``rotor_fractions`` and the sample methods apply the faults
    active since.
    """

    def __init__(self, faults: Sequence[Fault], config: FaultConfig | None = None,
                 kinds: Sequence[str] = SIM_KINDS) -> None:
        self.schedule = FaultSchedule(list(faults), kinds)
        self.config = config or FaultConfig()
        self.gust_W: tuple[float, float, float] = (0.0, 0.0, 0.0)
        """The wind the active gusts add [m/s; map ENU]."""
        self.rotor_fractions: list[float] | None = None
        """Each rotor's maximum thrust as a fraction of the nominal, or None (all nominal)."""

    def __bool__(self) -> bool:
        return bool(self.schedule)

    def step(self, t_ns: int) -> list[FaultChange]:
        """Start and end the faults due at ``t_ns``; update the gust and the rotor limits."""
        changes = self.schedule.step(t_ns)
        if changes:
            fc, schedule = self.config, self.schedule
            gusts = len(schedule.active('wind-gust'))
            self.gust_W = (gusts * fc.wind_gust_mps[0], gusts * fc.wind_gust_mps[1],
                           gusts * fc.wind_gust_mps[2])
            degraded = {int(f.target) for f in schedule.active('motor-degraded')}
            self.rotor_fractions = [fc.motor_degraded_fraction if i in degraded else 1.0
                                    for i in range(4)] if degraded else None
        return changes

    def gps(self, sample: GpsSample, frame: Any) -> GpsSample | None:
        """A fix as the active faults make it (None: lost); ``frame`` a LocalFrame."""
        if self.schedule.any_active('gps-loss'):
            return None
        if not self.schedule.any_active('gps-glitch'):
            return sample
        p = sample.p_enu_measured + np.array(self.config.gps_glitch_offset_m)
        lat, lon, alt = frame.enu_to_geodetic(p)
        return GpsSample(float(lat), float(lon), float(alt), sample.v_enu,
                         sample.position_covariance_enu, sample.velocity_covariance, p)

    def imu(self, sample: ImuSample, accel_range_mps2: float,
            gyro_range_radps: float) -> ImuSample:
        """An IMU sample with the active spike added and clipped at the ranges."""
        if not self.schedule.any_active('imu-spike'):
            return sample
        fc = self.config
        accel = np.clip(sample.accel_B + fc.imu_spike_accel_mps2, -accel_range_mps2,
                        accel_range_mps2)
        gyro = np.clip(sample.gyro_B + fc.imu_spike_gyro_radps, -gyro_range_radps,
                       gyro_range_radps)
        clipped = bool((np.abs(accel) >= accel_range_mps2).any()
                       or (np.abs(gyro) >= gyro_range_radps).any())
        return ImuSample(accel, gyro, sample.accel_bias, sample.gyro_bias,
                         clipped or sample.clipped)

    def magnetometer(self, sample: MagSample, field_W: Sequence[float],
                     q_WB: Sequence[float]) -> MagSample:
        """A reading of the Earth field ``field_W`` turned about up by the disturbance:
        ``R_BW Rz(a) m_W + noise = sample + R_BW (Rz(a) - I) m_W``."""
        if not self.schedule.any_active('mag-disturbance'):
            return sample
        a, m = self.config.mag_disturbance_rad, field_W
        turned = (math.cos(a) * m[0] - math.sin(a) * m[1] - m[0],
                  math.sin(a) * m[0] + math.cos(a) * m[1] - m[1], 0.0)
        extra = rotate_inverse(tuple(q_WB), turned)
        return MagSample(sample.field_B + np.array(extra), sample.field_covariance)


def injector_for(faults: Sequence[Fault], kinds: Sequence[str], why: str,
                 config: FaultConfig | None = None) -> FaultInjector:
    """An injector of ``faults`` that all are of ``kinds``; ValueError naming the first that
    is not, with ``why`` (what the runner cannot simulate)."""
    wrong = [f.spec for f in faults if f.kind not in kinds]
    if wrong:
        raise ValueError(f'fault {wrong[0]}: {why}, so only {", ".join(kinds)} apply')
    return FaultInjector(faults, config, kinds)

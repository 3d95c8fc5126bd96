"""Control scenarios: the FCND bars and ours, headless and deterministic (ROS-free).

Each scenario flies one or more vehicles (the simulator's dynamics, ``quad_sim.dynamics``)
with the cascade (``quad_control.cascade``) at 250 Hz against a reference, and grades signals
as FCND does: a metric passes once ``|signal|`` stays under its threshold for its window. We
also require it to stay there until the end of the run (``held``), and report two margins: how
far under the threshold the signal ends (the largest ``|signal|`` over the last window) and how
much sooner than needed it settled for good.

FCND scenarios (``udacity/FCND-Controls-CPP config/1..5_*.txt``, docs/references.md), converted
once from FCND's NED to ``map`` ENU (E = y_ned, N = x_ned, U = -z_ned; FCND's yaw 0 faces
north, so yaw_enu = pi/2 - yaw_ned):

- ``fcnd1``: hover at 1 m with every gain 0 (each rotor at m g / 4): position error < 0.5 m
  for 0.8 s; 1 s.
- ``fcnd2``: a 30 rad/s roll rate at start, position loops off (as FCND's file sets):
  |roll| < 0.025 rad and |roll rate| < 2.5 rad/s for 0.75 s; 1 s.
- ``fcnd3``: quad1 climbs 0.5 m, quad2 starts 0.5 m north of its target at yaw 0.7 rad off:
  |north error| < 0.1 m for 1.25 s (both), |yaw error| < 0.1 rad for 1.0 s (quad2); 2 s.
- ``fcnd4``: 2 m steps north; quad1 weighs 0.8 kg, quad3's centre of mass is 5 cm off (the
  controller knows neither): position error < 0.1 m for 1.5 s (each); 3 s.
- ``fcnd5``: FCND's figure eight (points every 20 ms, velocity feed-forward), starting 2.3 m
  away: position error < 0.25 m for 3 s; 10 s.

Ours: ``masses`` (0.5, 0.8 and 1.1 kg, each with the 0.5 kg controller, 5 m north and 1 m
up: position error < 0.1 m for 2 s), ``wind`` (a 10 m/s downdraft from 2 s to 5 s pushes
against the thrust, then stops: height error < 0.15 m for 2 s while it blows, position error
< 0.1 m for 2 s after it stopped) and ``figure8`` (a 12 m x 6 m figure eight at 5 m, 12 s a
lap, velocity and acceleration feed-forward: position error < 0.15 m for 8 s).

Noise (``NoiseConfig``, on unless ``noise=False``): FCND's motor noise (each rotor's command
plus a uniform +-0.25 N draw every physics step) and sensor noise on what the controller
sees: FCND's gyro noise (``gyroNoiseInt`` 1e-5 rad^2/s, through its 250 Hz filter) and errors
on the position (0.01 m), velocity (0.02 m/s) and attitude (0.005 rad) it is given, wandering
with a 1 s correlation time as a navigation solution's do (FCND gives its controller the true
state; ours is no better than a good navigation solution).
"""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from quad_common.config_field import config_field, validate
from quad_common.rotations import euler_zyx_from_quat, quat_from_euler_zyx, quat_multiply
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.faults import DYNAMICS_KINDS, Fault, injector_for
from quad_sim.simulator import SimConfig

#: Control period of every scenario [s]: the simulator's, 250 Hz (FCND: a 500 Hz controller;
#: both 1 kHz physics).
CONTROL_PERIOD_S = SimConfig().control_period_s
#: FCND's trajectory files hold a point every 20 ms.
FCND_TRAJECTORY_STEP_S = 0.02


@dataclass(frozen=True)
class NoiseConfig:
    """Motor and sensor noise of a scenario run (see the module docstring)."""

    motor_noise_n: float = config_field(
        0.25, 'N', 'half-width of the uniform noise on each rotor command per physics step '
        '(FCND)', ge=0.0)
    gyro_noise_int: float = config_field(
        1e-5, 'rad^2/s', 'gyro white-noise intensity (FCND gyroNoiseInt): sigma sqrt(int / dt)',
        ge=0.0)
    gyro_filter_tau_s: float = config_field(
        0.004, 's', "time constant of the gyro's low-pass filter (FCND: 250 Hz)", ge=0.0)
    position_sigma_m: float = config_field(
        0.01, 'm', 'error of the position the controller is given (one sigma, per axis)', ge=0.0)
    velocity_sigma_mps: float = config_field(
        0.02, 'm/s', 'error of the velocity it is given', ge=0.0)
    attitude_sigma_rad: float = config_field(
        0.005, 'rad', 'error of each attitude angle it is given', ge=0.0)
    correlation_time_s: float = config_field(
        1.0, 's', "correlation time of those errors: a navigation solution's error wanders "
        '(first-order Gauss-Markov), it does not jump every sample', gt=0.0)

    def __post_init__(self) -> None:
        validate(self)


#: A reference: the setpoint at time t [s].
Reference = Callable[[float], Setpoint]
#: A wind profile: the wind velocity [m/s; map ENU] at time t [s].
WindProfile = Callable[[float], np.ndarray]


@dataclass(frozen=True)
class VehicleSpec:
    """One vehicle of a scenario: its true physics, start, controller and reference."""

    name: str
    reference: Reference
    p0_W: tuple[float, float, float]
    yaw0_rad: float = 0.0
    omega0_B: tuple[float, float, float] = (0.0, 0.0, 0.0)
    params: VehicleParams = field(default_factory=VehicleParams)
    """The true vehicle (the controller always uses the nominal one)."""
    cascade: CascadeConfig | None = None
    """Gains and limits; None: those given to ``run_scenario`` (default CascadeConfig())."""
    wind: WindProfile | None = None


@dataclass(frozen=True)
class MetricSpec:
    """A graded signal: ``|signal|`` must stay under ``threshold`` for ``window_s``."""

    name: str
    vehicle: str
    signal: str
    """One of SIGNALS."""
    threshold: float
    window_s: float
    unit: str
    start_s: float = 0.0
    """Graded from this time ..."""
    end_s: float = math.inf
    """... to this one (default: the end of the run)."""


@dataclass(frozen=True)
class Scenario:
    """A named scenario: vehicles, duration and metrics."""

    name: str
    description: str
    duration_s: float
    vehicles: tuple[VehicleSpec, ...]
    metrics: tuple[MetricSpec, ...]


@dataclass
class Trace:
    """A vehicle's run, one row per control period: at time t the true state, the setpoint
    for t and the command computed for it."""

    name: str
    t: np.ndarray
    p_W: np.ndarray
    q_WB: np.ndarray
    v_W: np.ndarray
    omega_B: np.ndarray
    setpoint_p_W: np.ndarray
    setpoint_v_W: np.ndarray
    setpoint_a_W: np.ndarray
    setpoint_yaw: np.ndarray
    thrusts_n: np.ndarray

    def euler(self) -> np.ndarray:
        """Roll, pitch, yaw [rad] per row."""
        return np.array([euler_zyx_from_quat(q) for q in self.q_WB])


def _signal(trace: Trace, name: str) -> np.ndarray:
    if name == 'position_error':
        return np.linalg.norm(trace.p_W - trace.setpoint_p_W, axis=1)
    if name == 'north_error':
        return trace.p_W[:, 1] - trace.setpoint_p_W[:, 1]
    if name == 'height_error':
        return trace.p_W[:, 2] - trace.setpoint_p_W[:, 2]
    if name == 'roll':
        return trace.euler()[:, 0]
    if name == 'roll_rate':
        return trace.omega_B[:, 0]
    if name == 'yaw_error':
        return np.remainder(trace.euler()[:, 2] - trace.setpoint_yaw + math.pi,
                            2 * math.pi) - math.pi
    raise ValueError(f'unknown signal {name!r}')


#: The signals a metric can grade.
SIGNALS = ('position_error', 'north_error', 'height_error', 'roll', 'roll_rate', 'yaw_error')


@dataclass(frozen=True)
class MetricResult:
    """How a metric did: FCND's latched pass, ours (held to the end) and the margins."""

    name: str
    vehicle: str
    signal: str
    unit: str
    threshold: float
    window_s: float
    passed: bool
    """FCND: under the threshold for a whole window at some point."""
    held: bool
    """And from that window's start to the end of the graded span."""
    settle_s: float | None
    """Since when it stays under the threshold to the end (None: it ends over it)."""
    max_abs: float
    """Largest |signal| over the last window of the graded span."""
    margin: float
    """threshold - max_abs: how far under the bar it ends (negative: over it)."""
    time_margin_s: float | None
    """How much sooner than needed it settled for good: the latest settle time that still
    leaves a whole window before the end, minus ``settle_s`` (negative: too late)."""

    @property
    def ok(self) -> bool:
        """Passed and held."""
        return self.passed and self.held

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly."""
        return {'name': self.name, 'vehicle': self.vehicle, 'signal': self.signal,
                'unit': self.unit, 'threshold': self.threshold, 'window_s': self.window_s,
                'passed': self.passed, 'held': self.held, 'ok': self.ok,
                'settle_s': self.settle_s, 'max_abs': self.max_abs, 'margin': self.margin,
                'time_margin_s': self.time_margin_s}


def grade(metric: MetricSpec, trace: Trace) -> MetricResult:
    """Grade one metric on a vehicle's trace (see the module docstring)."""
    span = (trace.t >= metric.start_s - 1e-9) & (trace.t <= metric.end_s + 1e-9)
    t = trace.t[span]
    values = np.abs(_signal(trace, metric.signal)[span])
    n = max(1, round(metric.window_s / CONTROL_PERIOD_S))
    under = values < metric.threshold
    # FCND: a window of n consecutive samples under the threshold, found with a running count
    run = np.zeros(len(under) + 1, dtype=int)
    for i, ok in enumerate(under):
        run[i + 1] = run[i] + 1 if ok else 0
    complete = np.flatnonzero(run[1:] >= n)
    passed = bool(len(complete))
    first_start = int(complete[0]) - n + 1 if passed else len(under)
    over = np.flatnonzero(~under)
    settle_index = int(over[-1]) + 1 if len(over) else 0
    settle_s = float(t[settle_index]) if settle_index < len(t) else None
    latest = float(t[-1]) + CONTROL_PERIOD_S - metric.window_s
    max_abs = float(values[-n:].max())
    return MetricResult(metric.name, metric.vehicle, metric.signal, metric.unit,
                        metric.threshold, metric.window_s, passed,
                        passed and settle_index <= first_start, settle_s, max_abs,
                        metric.threshold - max_abs,
                        None if settle_s is None else round(latest - settle_s, 6))


@dataclass
class ScenarioResult:
    """A scenario run: its traces and graded metrics."""

    scenario: str
    seed: int
    noise: bool
    duration_s: float
    wall_s: float
    traces: dict[str, Trace]
    metrics: list[MetricResult]
    faults: tuple[str, ...] = ()
    """The faults injected (quad_sim.faults specs)."""

    @property
    def passed(self) -> bool:
        """Every metric passed and held."""
        return all(m.ok for m in self.metrics)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly (no traces)."""
        return {'scenario': self.scenario, 'seed': self.seed, 'noise': self.noise,
                'passed': self.passed, 'duration_s': self.duration_s,
                'wall_s': round(self.wall_s, 3), 'vehicles': list(self.traces),
                'faults': list(self.faults), 'metrics': [m.to_dict() for m in self.metrics]}


class _SensedState:
    """What the controller is given: the true state through the noise model."""

    def __init__(self, noise: NoiseConfig | None, rng: np.random.Generator) -> None:
        self.noise = noise
        self.rng = rng
        self.gyro: np.ndarray | None = None
        self.errors = np.zeros(9)  # position, velocity, attitude-angle errors
        if noise:
            self.c = math.exp(-CONTROL_PERIOD_S / noise.gyro_filter_tau_s) \
                if noise.gyro_filter_tau_s > 0 else 0.0
            self.phi = math.exp(-CONTROL_PERIOD_S / noise.correlation_time_s)
            sigmas = np.repeat([noise.position_sigma_m, noise.velocity_sigma_mps,
                                noise.attitude_sigma_rad], 3)
            self.drive = sigmas * math.sqrt(1 - self.phi ** 2)
            self.errors = sigmas * rng.standard_normal(9)  # stationary from the start

    def __call__(self, quad: Quadrotor) -> tuple[np.ndarray, ...]:
        p, v, q, w = quad.p_W, quad.v_W, quad.q_WB, quad.omega_B
        n = self.noise
        if n is None:
            return p, v, q, w
        r = self.rng
        raw = w + math.sqrt(n.gyro_noise_int / CONTROL_PERIOD_S) * r.standard_normal(3)
        self.gyro = raw if self.gyro is None else (1 - self.c) * raw + self.c * self.gyro
        e = self.errors = self.phi * self.errors + self.drive * r.standard_normal(9)
        q_noisy = quat_multiply(q, quat_from_euler_zyx(*e[6:9]))
        return p + e[0:3], v + e[3:6], q_noisy, self.gyro.copy()


def run_scenario(scenario: Scenario, seed: int = 0, noise: NoiseConfig | None = None,
                 cascade: CascadeConfig | None = None,
                 progress: Callable[[str], None] | None = None,
                 faults: Sequence[Fault] = ()) -> ScenarioResult:
    """Fly ``scenario``; ``noise`` None flies it noise-free. ``cascade``: the gains of vehicles
    that do not bring their own (default CascadeConfig(), i.e. config/control.yaml's).
    ``faults``: wind gusts and degraded motors (quad_sim.faults), on every vehicle; the
    controller is fed the true state (with noise), so sensor faults do not apply (ValueError).
    """
    began = time.perf_counter()
    injector = injector_for(faults, DYNAMICS_KINDS, 'the control scenarios feed the cascade '
                            'the true state (sensor faults: the estimator scenarios, quad fly)')
    seeds = np.random.SeedSequence(seed).spawn(len(scenario.vehicles))
    nominal = VehicleParams()
    runs = []
    for spec, seq in zip(scenario.vehicles, seeds, strict=True):
        motor_seed, sensor_seed = seq.generate_state(2)
        quad = Quadrotor(spec.params, QuadrotorConfig(
            motor_noise_n=noise.motor_noise_n if noise else 0.0), p_W=spec.p0_W,
            yaw_rad=spec.yaw0_rad, seed=int(motor_seed))
        quad.set_state(omega_B=spec.omega0_B)
        quad.arm()
        controller = Cascade(nominal, spec.cascade or cascade or CascadeConfig())
        runs.append((spec, quad, controller,
                     _SensedState(noise, np.random.default_rng(int(sensor_seed))), []))
    steps = round(scenario.duration_s / CONTROL_PERIOD_S)
    for k in range(steps):
        t = k * CONTROL_PERIOD_S
        if injector and injector.step(round(t * 1e9)):
            for _, quad, *_ in runs:
                quad.set_rotor_max(injector.rotor_fractions)
        for spec, quad, controller, sense, rows in runs:
            setpoint = spec.reference(t)
            p, v, q, w = sense(quad)
            thrusts = controller.update(CONTROL_PERIOD_S, setpoint, p, v, q, w)
            if k == 0:  # FCND: the rotors start at the first command
                quad.set_state(thrusts_n=thrusts)
            # the row of time t: the true state, the setpoint and the command (as FCND
            # grades it, before the step)
            rows.append((t, quad.p_W, quad.q_WB, quad.v_W, quad.omega_B, setpoint, thrusts))
            wind = spec.wind(t) if spec.wind else (0.0, 0.0, 0.0)
            if injector:
                wind = tuple(w + g for w, g in zip(wind, injector.gust_W, strict=True))
            quad.step(t, CONTROL_PERIOD_S, thrusts, wind)
        if progress and k % 500 == 0:
            progress(f'{scenario.name}: {t:.1f} / {scenario.duration_s:g} s')
    traces = {spec.name: _trace(spec.name, rows) for spec, *_, rows in runs}
    metrics = [grade(m, traces[m.vehicle]) for m in scenario.metrics]
    return ScenarioResult(scenario.name, seed, noise is not None, scenario.duration_s,
                          time.perf_counter() - began, traces, metrics,
                          tuple(f.spec for f in faults))


def _trace(name: str, rows: list[tuple]) -> Trace:
    col = list(zip(*rows, strict=True))
    setpoints = col[5]
    return Trace(name, np.array(col[0]), np.array(col[1]), np.array(col[2]), np.array(col[3]),
                 np.array(col[4]), np.array([s.p_W for s in setpoints], dtype=float),
                 np.array([s.v_W for s in setpoints], dtype=float),
                 np.array([s.a_W for s in setpoints], dtype=float),
                 np.array([s.yaw_rad for s in setpoints], dtype=float), np.array(col[6]))


# -- the scenarios --------------------------------------------------------------------------
def _ned(x: float, y: float, z: float) -> tuple[float, float, float]:
    """An FCND NED point as map ENU."""
    return (y, x, -z)


def _yaw_ned(yaw: float) -> float:
    """An FCND yaw (0 faces north, clockwise) as an ENU yaw (0 faces east, counter-clockwise)."""
    return math.pi / 2 - yaw


def hold(p_W: Sequence[float], yaw_rad: float = 0.0) -> Reference:
    """A fixed setpoint."""
    setpoint = Setpoint(np.array(p_W, dtype=float), yaw_rad=yaw_rad)
    return lambda t: setpoint


def fcnd_figure_eight(offset_ned: tuple[float, float, float]) -> Reference:
    """FCND's FigureEightFF trajectory (MakePeriodicTrajectory.py: periods 4, 2, 4 s,
    amplitudes 1.5, 0.6, 0.75 m about (0, 0, -2) NED), a point every 20 ms held until the
    next, with its velocity as feed-forward, in ENU."""
    def at(t: float) -> Setpoint:
        t = math.floor(t / FCND_TRAJECTORY_STEP_S + 1e-9) * FCND_TRAJECTORY_STEP_S
        w4, w2 = 2 * math.pi / 4, 2 * math.pi / 2
        x, y, z = 1.5 * math.sin(w4 * t), 0.6 * math.sin(w2 * t), -2 + 0.75 * math.sin(w4 * t)
        vx, vy, vz = 1.5 * w4 * math.cos(w4 * t), 0.6 * w2 * math.cos(w2 * t), \
            0.75 * w4 * math.cos(w4 * t)
        ox, oy, oz = offset_ned
        return Setpoint(np.array(_ned(x + ox, y + oy, z + oz)), np.array(_ned(vx, vy, vz)),
                        yaw_rad=_yaw_ned(0.0))
    return at


def figure_eight(center_W: Sequence[float], size_m: tuple[float, float],
                 period_s: float) -> Reference:
    """A figure eight (E = a sin wt, N = b sin 2wt) with velocity and acceleration
    feed-forward."""
    c = np.array(center_W, dtype=float)
    a, b = size_m[0] / 2, size_m[1] / 2
    w = 2 * math.pi / period_s

    def at(t: float) -> Setpoint:
        s1, c1, s2, c2 = math.sin(w * t), math.cos(w * t), math.sin(2 * w * t), \
            math.cos(2 * w * t)
        return Setpoint(c + [a * s1, b * s2, 0.0], np.array([a * w * c1, 2 * b * w * c2, 0.0]),
                        np.array([-a * w * w * s1, -4 * b * w * w * s2, 0.0]))
    return at


def downdraft(start_s: float, end_s: float, speed_mps: float) -> WindProfile:
    """A vertical wind blowing down at ``speed_mps`` between two times."""
    blowing, calm = np.array([0.0, 0.0, -speed_mps]), np.zeros(3)
    return lambda t: blowing if start_s <= t < end_s else calm


def _off(config: CascadeConfig, *names: str) -> CascadeConfig:
    return replace(config, **{n: (0.0, 0.0, 0.0) if n == 'kp_pqr' else 0.0 for n in names})


def build_scenarios(cascade: CascadeConfig | None = None) -> dict[str, Scenario]:
    """Every scenario by name, with ``cascade`` (default: CascadeConfig()) as the gains."""
    c = cascade or CascadeConfig()
    north = _yaw_ned(0.0)
    scenarios = [
        Scenario('fcnd1', 'FCND 1: open-loop hover at 1 m, each rotor at m g / 4', 1.0, (
            VehicleSpec('quad', hold(_ned(0, 0, -1), north), _ned(0, 0, -1), north,
                        cascade=_off(c, 'kp_pos_xy', 'kp_pos_z', 'ki_pos_z', 'kp_vel_xy',
                                     'kp_vel_z', 'kp_bank', 'kp_yaw', 'kp_pqr')),), (
            MetricSpec('position_error', 'quad', 'position_error', 0.5, 0.8, 'm'),)),
        Scenario('fcnd2', 'FCND 2: attitude, a 30 rad/s roll rate at start', 1.0, (
            VehicleSpec('quad', hold(_ned(0, 0, -1), north), _ned(0, 0, -1), north,
                        omega0_B=(30.0, 0.0, 0.0),
                        cascade=_off(c, 'kp_pos_xy', 'kp_pos_z', 'ki_pos_z', 'kp_vel_xy',
                                     'kp_vel_z')),), (
            MetricSpec('roll', 'quad', 'roll', 0.025, 0.75, 'rad'),
            MetricSpec('roll_rate', 'quad', 'roll_rate', 2.5, 0.75, 'rad/s'))),
        Scenario('fcnd3', 'FCND 3: position, a 0.5 m climb and a 0.5 m step with a yaw of 0.7 '
                 'rad', 2.0, (
                     VehicleSpec('quad1', hold(_ned(0, 0, -1.5), north), _ned(0, 0, -1), north),
                     VehicleSpec('quad2', hold(_ned(0, -1, -1), north), _ned(0.5, -1, -1),
                                 _yaw_ned(0.7))), (
            MetricSpec('north_error', 'quad1', 'north_error', 0.1, 1.25, 'm'),
            MetricSpec('north_error', 'quad2', 'north_error', 0.1, 1.25, 'm'),
            MetricSpec('yaw_error', 'quad2', 'yaw_error', 0.1, 1.0, 'rad'))),
        Scenario('fcnd4', 'FCND 4: non-idealities, 2 m steps with a 0.8 kg vehicle and one whose '
                 'centre of mass is 5 cm off', 3.0, tuple(
                     VehicleSpec(f'quad{i + 1}', hold(_ned(0, y, -1), north), _ned(-2, y, -1),
                                 north, params=params)
                     for i, (y, params) in enumerate([
                         (1.0, VehicleParams(mass_kg=0.8)), (0.0, VehicleParams()),
                         (-1.0, VehicleParams(com_offset_m=(0.0, 0.05, 0.0)))])), tuple(
            MetricSpec('position_error', f'quad{i}', 'position_error', 0.1, 1.5, 'm')
            for i in (1, 2, 3))),
        Scenario('fcnd5', 'FCND 5: the figure eight with velocity feed-forward', 10.0, (
            VehicleSpec('quad', fcnd_figure_eight((0, -1.5, 0)), _ned(-2, -1, -1), north),), (
            MetricSpec('position_error', 'quad', 'position_error', 0.25, 3.0, 'm'),)),
        Scenario('masses', 'three vehicles of 0.5, 0.8 and 1.1 kg (the controller assumes 0.5) '
                 'flying 5 m north and 1 m up', 5.0, tuple(
                     VehicleSpec(f'quad{i + 1}', hold((2.0 * i, 5.0, 3.0)), (2.0 * i, 0.0, 2.0),
                                 params=VehicleParams(mass_kg=m))
                     for i, m in enumerate((0.5, 0.8, 1.1))), tuple(
            MetricSpec('position_error', f'quad{i}', 'position_error', 0.1, 2.0, 'm')
            for i in (1, 2, 3))),
        Scenario('wind', 'a 10 m/s downdraft from 2 s to 5 s against the thrust, then calm',
                 9.0, (VehicleSpec('quad', hold((0.0, 0.0, 3.0)), (0.0, 0.0, 3.0),
                                   wind=downdraft(2.0, 5.0, 10.0)),), (
            MetricSpec('height_error_in_wind', 'quad', 'height_error', 0.15, 2.0, 'm',
                       start_s=2.0, end_s=5.0),
            MetricSpec('position_error_after', 'quad', 'position_error', 0.1, 2.0, 'm',
                       start_s=5.0))),
        Scenario('figure8', 'a 12 m x 6 m figure eight at 5 m, 12 s a lap, with velocity and '
                 'acceleration feed-forward', 14.0, (
                     VehicleSpec('quad', figure_eight((0.0, 0.0, 5.0), (12.0, 6.0), 12.0),
                                 (0.0, 0.0, 5.0)),), (
            MetricSpec('position_error', 'quad', 'position_error', 0.15, 8.0, 'm'),)),
    ]
    # every vehicle without its own gains flies with ``c``
    return {s.name: replace(s, vehicles=tuple(v if v.cascade else replace(v, cascade=c)
                                              for v in s.vehicles)) for s in scenarios}


#: Every scenario's name, in order.
SCENARIO_NAMES = tuple(build_scenarios())

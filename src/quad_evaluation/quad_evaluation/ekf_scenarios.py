"""EKF scenarios: the estimator's Monte Carlo harness and issue 6's bars, per run (ROS-free).

The harness. A flight is flown once, noise-free, with the simulator's dynamics
(``quad_sim.dynamics``, the physics of ``quad_sim.simulator.Simulator``) and the cascade fed
ground truth, at the simulator's 250 Hz control period; the truth (position, velocity,
attitude, the ideal accelerometer's specific force, body rates) is kept at every IMU tick. Each
seed then samples the simulator's own sensor models (``quad_sim.sensors.make_sensor_models``,
FCND noise from ``SensorConfig()``, i.e. ``config/sensors.yaml``'s defaults) on the
simulator's schedule and feeds the EKF, as the sim node would: the controller does not see the
estimate, so every seed flies the same path (FCND's Monte Carlo scenario 11 flies 20 quads on
one path likewise) and a seed costs the EKF and the sensor models only.

The EKF starts from the truth perturbed by a draw from its own initial covariance, so that the
initial error is what the covariance claims (the precondition of a NEES test); ``init='sensors'``
starts it from the sensors instead.

The scenarios (``quad scenario ekf-hover`` etc.), each graded per run against issue 6's bars
(the same bars as test_estimation_acceptance, which grades 20 seeds together):

- ``ekf-hover``: hover at 10 m for 20 s; ``ekf-circle``: the acceptance flight (hover 2 s, a
  16 m x 8 m figure eight at up to 3.5 m/s while the heading turns through +-pi), 30 s. Graded
  from 5 s (the start's errors are the prior's): every Euler angle's error < 0.1 rad (FCND 07),
  yaw < 0.12 rad and 55-85 % of the samples within one sigma (FCND 10), position < 1 m (FCND
  11); over the whole run: the mean NEES inside the two-sided 95 % chi-square band of one run
  (Bar-Shalom's test with N = 1; the time average only narrows it, so the band is
  conservative), and the mean GPS position and velocity NIS inside the band of the run's K
  fixes, ``chi2(3 K) / K`` (innovations of a consistent filter are white), the barometer's
  inside ``chi2(K) / K`` of its K readings.
- ``gps-glitch``: the fixes jump 10 m east from 8 s for 3 s (13 s): >= 99 % of the jumped
  fixes rejected, peak position error from 8 s < 1 m, no reset.
- ``gps-outage``: no fix from 10 s for 10 s (21 s), issue 19's bars: the vertical error at most
  1 m (the barometer holds it), the horizontal error at most 3 times the filter's horizontal
  sigma ``sqrt(P_EE + P_NN)`` (PX4's eph) at every sample; at most 0.5 % of the per-axis errors
  beyond 3 sigma and none beyond 4, the degraded flag raised after 5 s and cleared when GPS is
  back, no reset. Over the runs together (``summarize``'s ``aggregate``): the mean of their
  peak horizontal errors at most 2 m. The same figures come from a recorded bag alone
  (``quad_evaluation.ekf_scenario_conversions.regrade_outage_bag``).
- ``accel-bias``: 0.05 m/s^2 on every accelerometer axis, unknown to the filter (its estimate
  starts at 0), 30 s: the final bias error < 0.01 m/s^2 on each axis, within 3 of its sigma,
  and that sigma < 0.025 m/s^2.

Every scenario also checks the covariance symmetric positive definite at every sample. The bias
error, which issue 6 sets on the average over seeds, is graded here on the single run,
threshold unchanged: per-axis bias errors have an rms over the seeds of 0.012, 0.014 and 0.029
m/s^2, so most single runs miss 0.01 m/s^2 on some axis and are reported as a FAIL (the
Cramer-Rao bound of 30 s of FCND's vertical accelerometer noise alone is 0.012 m/s^2). A
single outage run's horizontal peak is reported (``figures``), not graded: 20 seeds measured
a mean of 1.54 m with the worst at 3.4 m. In hover a single run's one-sigma yaw fraction
scatters widely (0.22-0.91 over seeds 0-19, 8 outside 55-85 %) though the filter is consistent:
hovering, a horizontal accelerometer bias looks like a tilt (and to the drag model like wind),
so the tilt keeps the error its prior leaves it (0.016-0.018 rad); the magnetometer's yaw, tilt
compensated through the field's 61 degree inclination, reads ``dtheta_z + 0.41 dtheta_x + 1.77
dtheta_y``: the yaw error inherits the tilt's, constant over a run, about 40 % of its variance
(its autocorrelation 0.38 from 2 s to 8 s). The filter's own linear model, run as a Monte Carlo
(``scripts/yaw_fraction_mc.py``), gives the same correlation and misses 55-85 % on 29 % of hover
runs, 3 % of the lap's (whose turning heading separates tilt from bias). Without sensor noise
(``noise=False``) the consistency bars (NEES, NIS, the one-sigma fraction, the outage's sigma
containment) are not graded: the filter still assumes its configured noise, so they would
measure that assumption only.
"""
from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from quad_common.geodesy import LocalFrame
from quad_common.rotations import (
    euler_zyx_from_quat,
    quat_from_rotation_vector,
    quat_multiply,
    wrap_angle,
)
from quad_common.vehicle import VehicleParams
from quad_common.world import DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_estimation.config import EkfConfig
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.faults import SENSOR_KINDS, Fault, injector_for
from quad_sim.sensors import SensorConfig, SensorSchedule, make_sensor_models
from quad_sim.simulator import SimConfig

# The filter (filterpy) and scipy.stats are imported where they are used: they take 0.7 s, and
# every ``quad`` command lists the scenario names.
if TYPE_CHECKING:
    from quad_estimation.ekf import Ekf

#: The simulator's control period and IMU period [ns] (250 Hz).
TICK_NS = SimConfig().period_ns
NS_PER_S = 1_000_000_000
#: A run's records (what it is graded on) are this far apart [ns]: 50 Hz.
RECORD_PERIOD_NS = 20_000_000
#: IMU ticks between two records (``run_seed``'s default ``record_every``): 5 at 250 Hz.
RECORD_EVERY = max(1, RECORD_PERIOD_NS // TICK_NS)
#: The map frame's origin: the default city's (``config/worlds/default_city.csv``), which the
#: sim and ekf nodes use by default.
FRAME = LocalFrame(DEFAULT_LAT0_DEG, DEFAULT_LON0_DEG)
#: Where the flights start [m; map ENU]: in the air, hovering.
START_W = (0.0, 0.0, 10.0)
#: The length of the acceptance flight [s]; shorter runs use its beginning.
FLIGHT_S = 30.0


# -- the flights --------------------------------------------------------------------------------
@dataclass
class Flight:
    """The truth at every IMU tick (250 Hz)."""

    t_ns: np.ndarray
    p_W: np.ndarray
    """Position [m; map ENU], (K, 3)."""
    v_W: np.ndarray
    """Velocity [m/s; map], (K, 3)."""
    q_WB: np.ndarray
    """Attitude, body to map, (x, y, z, w), (K, 4)."""
    specific_force_B: np.ndarray
    """What an ideal accelerometer reads [m/s^2; base_link], (K, 3)."""
    omega_B: np.ndarray
    """Body rates [rad/s; base_link], (K, 3)."""
    thrust_ratio: np.ndarray
    """The rotors' total thrust over the hover thrust [1], (K,) (the barometer's ground
    effect)."""

    def truth(self, k: int) -> dict[str, np.ndarray]:
        """Tick ``k``'s state as a mapping (evaluation.error_state's ``truth``)."""
        return {'p_W': self.p_W[k], 'v_W': self.v_W[k], 'q_WB': self.q_WB[k]}


def lap_reference(t: float) -> Setpoint:
    """The acceptance flight: hover 2 s, then a 16 m x 8 m figure eight at 10 m (16 s a lap,
    up to 3.5 m/s and 2.5 m/s^2, with feed-forward) while the heading turns at 0.25 rad/s (it
    crosses +-pi at 14.6 s: the magnetometer's wrap-around)."""
    c = np.array(START_W)
    yaw = 0.25 * max(t - 2.0, 0.0)
    if t < 2.0:
        return Setpoint(c, yaw_rad=yaw)
    w = 2.0 * math.pi / 16.0
    s = t - 2.0
    ramp = min(s / 4.0, 1.0)  # ease the amplitude in over 4 s
    a, b = 8.0 * ramp, 4.0 * ramp
    s1, c1, s2, c2 = math.sin(w * s), math.cos(w * s), math.sin(2 * w * s), math.cos(2 * w * s)
    p = c + [a * s1, b * s2, 0.0]
    v = np.array([a * w * c1, 2 * b * w * c2, 0.0])
    acc = np.array([-a * w * w * s1, -4 * b * w * w * s2, 0.0])
    return Setpoint(p, v, acc, yaw_rad=yaw)


def hover_reference(t: float) -> Setpoint:
    """Hover at :data:`START_W`, heading east."""
    return Setpoint(np.array(START_W))


#: The flights by name.
REFERENCES: dict[str, Callable[[float], Setpoint]] = {'lap': lap_reference,
                                                      'hover': hover_reference}


@functools.cache
def flight(duration_s: float = FLIGHT_S, path: str = 'lap') -> Flight:
    """Fly ``REFERENCES[path]`` for ``duration_s`` with the cascade on truth (cached; a
    shorter flight is the beginning of a longer one, bit for bit)."""
    if path not in REFERENCES:
        raise ValueError(f'unknown flight {path!r}; choose one of {", ".join(REFERENCES)}')
    if not duration_s > 0:
        raise ValueError(f'flight duration_s must be > 0, got {duration_s!r}')
    reference = REFERENCES[path]
    vehicle = VehicleParams()
    quad = Quadrotor(vehicle, QuadrotorConfig(), p_W=START_W, yaw_rad=0.0)
    quad.arm()
    quad.set_state(thrusts_n=[vehicle.hover_thrust_n] * 4)
    cascade = Cascade(vehicle, CascadeConfig())
    dt = TICK_NS / NS_PER_S
    steps = round(duration_s / dt)
    rows = []
    for k in range(steps + 1):
        rows.append((k * TICK_NS, quad.p_W, quad.v_W, quad.q_WB, quad.mean_specific_force_B(),
                     quad.omega_B, quad.collective_thrust_n / vehicle.weight_n))
        if k == steps:
            break
        t = k * dt
        thrusts = cascade.update(dt, reference(t), quad.p_W, quad.v_W, quad.q_WB, quad.omega_B)
        quad.step(t, dt, thrusts)
    cols = list(zip(*rows, strict=True))
    return Flight(np.array(cols[0], dtype=np.int64), *(np.array(c) for c in cols[1:]))


# -- one seed's run -----------------------------------------------------------------------------
GpsFault = Callable[[float, np.ndarray], 'np.ndarray | None']
"""(t [s], measured p_W) -> the position the receiver reports, or None (no fix)."""


@dataclass
class SensorLog:
    """The sensor samples fed to the EKF, with their stamps [ns] (as the sim node publishes
    them: IMU with its noise variances, GPS as WGS-84 with ENU variances, magnetometer)."""

    imu_t_ns: list[int] = field(default_factory=list)
    accel_B: list[np.ndarray] = field(default_factory=list)
    """Specific force [m/s^2; base_link]."""
    gyro_B: list[np.ndarray] = field(default_factory=list)
    """Rates [rad/s; base_link]."""
    accel_variance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Accelerometer noise variance per axis [(m/s^2)^2]."""
    gyro_variance: np.ndarray = field(default_factory=lambda: np.zeros(3))
    """Gyro noise variance per axis [(rad/s)^2]."""
    gps_t_ns: list[int] = field(default_factory=list)
    gps_lla: list[tuple[float, float, float]] = field(default_factory=list)
    """Latitude, longitude [deg] and ellipsoidal height [m] reported (a glitch included)."""
    gps_v_enu: list[np.ndarray] = field(default_factory=list)
    """Velocity [m/s; map ENU]."""
    gps_position_variance: list[np.ndarray] = field(default_factory=list)
    """Position variances E, N, U [m^2]."""
    gps_velocity_variance: list[np.ndarray] = field(default_factory=list)
    """Velocity variances E, N, U [(m/s)^2]."""
    mag_t_ns: list[int] = field(default_factory=list)
    mag_field_B: list[np.ndarray] = field(default_factory=list)
    """Magnetic field [T; base_link]."""
    mag_variance: list[np.ndarray] = field(default_factory=list)
    """Field noise variances per axis [T^2]."""
    baro_t_ns: list[int] = field(default_factory=list)
    baro_pressure_pa: list[float] = field(default_factory=list)
    """Static pressure [Pa]."""
    baro_variance_pa2: list[float] = field(default_factory=list)
    """Its noise variance [Pa^2]."""


@dataclass
class EstimateTrace:
    """The estimate at every IMU tick once the filter is initialized (after that tick's
    updates), as the ekf node publishes it: state and nav_msgs/Odometry covariances."""

    t_ns: list[int] = field(default_factory=list)
    p_W: list[np.ndarray] = field(default_factory=list)
    v_W: list[np.ndarray] = field(default_factory=list)
    q_WB: list[np.ndarray] = field(default_factory=list)
    omega_B: list[np.ndarray] = field(default_factory=list)
    pose_cov: list[np.ndarray] = field(default_factory=list)
    """(6, 6): position [m; map] and attitude about map's axes [rad]."""
    twist_cov: list[np.ndarray] = field(default_factory=list)
    """(6, 6): velocity [m/s] and rates [rad/s] in base_link."""


@dataclass
class Run:
    """One seed's run, sampled every ``record_every`` IMU ticks."""

    t_s: np.ndarray
    pos_err: np.ndarray
    """Truth minus estimate [m], (K, 3)."""
    vel_err: np.ndarray
    att_err: np.ndarray
    """Attitude error rotation vector [rad; map], (K, 3)."""
    euler_err: np.ndarray
    """True minus estimated roll, pitch, yaw [rad], wrapped, (K, 3) (FCND's Euler errors)."""
    yaw_sigma: np.ndarray
    accel_bias_err: np.ndarray
    gyro_bias_err: np.ndarray
    nees: np.ndarray
    pos_sigma: np.ndarray
    """Position sigmas E, N, U [m], (K, 3)."""
    min_eig: np.ndarray
    """Smallest eigenvalue of the covariance, (K,)."""
    asym: np.ndarray
    """max |P - P^T|, (K,)."""
    degraded: np.ndarray
    gps_nis: list[tuple[float, float, bool]] = field(default_factory=list)
    """(t [s], NIS, accepted) of each GPS position update."""
    gps_vel_nis: list[tuple[float, float, bool]] = field(default_factory=list)
    mag_nis: list[float] = field(default_factory=list)
    baro_nis: list[tuple[float, float, bool]] = field(default_factory=list)
    """(t [s], NIS, accepted) of each barometer update (the offset's first reading aside)."""
    drag_nis: list[float] = field(default_factory=list)
    diagnostics: dict = field(default_factory=dict)
    dim: int = 0
    final_accel_bias: np.ndarray | None = None
    final_accel_bias_sigma: np.ndarray | None = None
    final_true_accel_bias: np.ndarray | None = None
    errors: list[np.ndarray] = field(default_factory=list)
    """The error state at each record (with ``keep_covariances``)."""
    covariances: list[np.ndarray] = field(default_factory=list)
    trace: EstimateTrace | None = None
    """The estimate at every tick (with ``keep_trace``)."""
    samples: SensorLog | None = None
    """The sensor samples fed (with ``keep_trace``)."""


def perturbed_start(ekf: Ekf, fl: Flight, rng: np.random.Generator,
                    accel_bias: np.ndarray, gyro_bias: np.ndarray,
                    unknown_accel_bias: bool = False) -> None:
    """Initialize ``ekf`` at tick 0 with truth minus a draw from its initial covariance (the
    barometer's offset aside: unknown, its first reading fixes it); ``unknown_accel_bias``: the
    accelerometer bias estimate starts at 0 instead (an injected bias the filter must find)."""
    P0 = ekf.initial_covariance()
    drawn = [i for i in range(ekf.dim) if i != ekf.idx_baro]  # the barometer's first reading
    e = np.zeros(ekf.dim)  # fixes its offset (Ekf.update_baro): not drawn
    e[drawn] = rng.multivariate_normal(np.zeros(len(drawn)), P0[np.ix_(drawn, drawn)])
    if unknown_accel_bias:
        e[9:12] = accel_bias
    q_est = quat_multiply(quat_from_rotation_vector(-e[6:9]), fl.q_WB[0])
    wind = -e[ekf.idx_wind:ekf.idx_wind + 2] if ekf.idx_wind >= 0 else (0.0, 0.0)
    ekf.initialize(int(fl.t_ns[0]), fl.p_W[0] - e[0:3], fl.v_W[0] - e[3:6], q_est,
                   accel_bias=accel_bias - e[9:12], gyro_bias=gyro_bias - e[12:15],
                   wind_W=wind, covariance=P0)


#: What ``run_seed``'s ``init`` may be.
INITS = ('perturbed', 'unknown_accel_bias', 'sensors')


def run_seed(seed: int, duration_s: float = 20.0, *, path: str = 'lap',
             flight_s: float | None = None, sensors: SensorConfig | None = None,
             config: EkfConfig | None = None, gps_fault: GpsFault | None = None,
             init: str = 'perturbed', record_every: int = RECORD_EVERY,
             check: Callable[[Ekf], None] | None = None,
             keep_covariances: bool = False, keep_trace: bool = False,
             faults: Sequence[Fault] = ()) -> Run:
    """Run the EKF over the first ``duration_s`` of flight ``path`` with ``seed``'s noise.

    The flight is ``flight(flight_s, path)`` (default: the longer of :data:`FLIGHT_S` and
    ``duration_s``, so runs of one process share it). ``check(ekf)`` is called after every EKF
    call (for invariants at every step). ``keep_trace``: also keep the estimate at every tick
    and the sensor samples (``Run.trace``, ``Run.samples``), for a bag. ``faults``: sensor
    faults (quad_sim.faults) applied to the samples fed; the flight is flown beforehand, so
    faults of the dynamics do not apply (ValueError).
    """
    from quad_estimation.ekf import Ekf
    from quad_estimation.evaluation import error_state, nees

    if init not in INITS:
        raise ValueError(f'init must be one of {", ".join(INITS)}, got {init!r}')
    if record_every < 1:
        raise ValueError(f'record_every must be >= 1, got {record_every}')
    flight_s = max(FLIGHT_S, duration_s) if flight_s is None else flight_s
    if flight_s < duration_s:
        raise ValueError(f'flight_s {flight_s} is shorter than duration_s {duration_s}')
    fl = flight(flight_s, path)
    sensors = sensors or SensorConfig()
    config = config or EkfConfig()
    injector = injector_for(faults, SENSOR_KINDS, 'the estimator scenarios fly their path '
                            'beforehand (faults of the dynamics: the control scenarios, quad '
                            'fly)')
    models = make_sensor_models(sensors, FRAME, seed)
    schedule = SensorSchedule.from_config(sensors)
    ekf = Ekf(config, FRAME)
    rng = np.random.default_rng([seed, 7])
    truth_accel_bias = np.array(sensors.imu.accel_bias_init)
    truth_gyro_bias = np.array(sensors.imu.gyro_bias_init)
    if init in ('perturbed', 'unknown_accel_bias'):
        perturbed_start(ekf, fl, rng, truth_accel_bias, truth_gyro_bias,
                        unknown_accel_bias=init == 'unknown_accel_bias')
    steps = round(duration_s * NS_PER_S / TICK_NS)
    rec: dict[str, list] = {k: [] for k in ('t', 'pos', 'vel', 'att', 'euler', 'yaw_sigma',
                                            'ba', 'bg', 'nees', 'pos_sigma', 'eig', 'asym',
                                            'deg')}
    run = Run(*([np.zeros(0)] * 13))
    trace = samples = None
    if keep_trace:
        trace = run.trace = EstimateTrace()
        samples = run.samples = SensorLog(accel_variance=np.diag(models.imu.accel_covariance),
                                          gyro_variance=np.diag(models.imu.gyro_covariance))
    last_imu = None
    for k in range(steps + 1):
        t_ns = int(fl.t_ns[k])
        t_s = t_ns / NS_PER_S
        if injector:
            injector.step(t_ns)
        for kind in schedule.due(t_ns):
            if kind == 'imu':
                last_imu = models.imu.sample(t_s, fl.specific_force_B[k], fl.omega_B[k])
                if injector:
                    last_imu = injector.imu(last_imu, sensors.imu.accel_range_mps2,
                                            sensors.imu.gyro_range_radps)
                if samples is not None:
                    samples.imu_t_ns.append(t_ns)
                    samples.accel_B.append(last_imu.accel_B)
                    samples.gyro_B.append(last_imu.gyro_B)
                if t_ns > (ekf.t_ns if ekf.t_ns is not None else -1):
                    ekf.predict_imu(t_ns, last_imu.accel_B, last_imu.gyro_B)
            elif kind == 'gps':
                fix = models.gps.sample(t_s, fl.p_W[k], fl.v_W[k])
                if injector:
                    fix = injector.gps(fix, FRAME)
                    if fix is None:
                        continue
                p = fix.p_enu_measured
                if gps_fault is not None:
                    p = gps_fault(t_s, p)
                    if p is None:
                        continue
                lat, lon, alt = (float(x) for x in FRAME.enu_to_geodetic(p))
                if samples is not None:
                    samples.gps_t_ns.append(t_ns)
                    samples.gps_lla.append((lat, lon, alt))
                    samples.gps_v_enu.append(fix.v_enu)
                    samples.gps_position_variance.append(fix.position_covariance_enu)
                    samples.gps_velocity_variance.append(fix.velocity_covariance)
                result = ekf.update_gps(t_ns, lat, lon, alt, fix.v_enu,
                                        fix.position_covariance_enu, fix.velocity_covariance)
                run.gps_nis.append((t_s, result.position.nis, result.position.accepted))
                if result.velocity is not None:
                    run.gps_vel_nis.append((t_s, result.velocity.nis, result.velocity.accepted))
            elif kind == 'magnetometer':
                mag = models.magnetometer.sample(t_s, fl.q_WB[k])
                if injector:
                    mag = injector.magnetometer(mag, models.magnetometer.field_W, fl.q_WB[k])
                if samples is not None:
                    samples.mag_t_ns.append(t_ns)
                    samples.mag_field_B.append(mag.field_B)
                    samples.mag_variance.append(mag.field_covariance)
                result = ekf.update_mag(t_ns, mag.field_B, mag.field_covariance)
                if result.accepted:
                    run.mag_nis.append(result.nis)
            elif kind == 'barometer':
                baro = models.barometer.sample(t_s, fl.p_W[k][2], fl.thrust_ratio[k])
                if samples is not None:
                    samples.baro_t_ns.append(t_ns)
                    samples.baro_pressure_pa.append(baro.pressure_pa)
                    samples.baro_variance_pa2.append(baro.variance_pa2)
                result = ekf.update_baro(t_ns, baro.pressure_pa, baro.variance_pa2)
                if math.isfinite(result.nis):
                    run.baro_nis.append((t_s, result.nis, result.accepted))
            if check is not None:
                check(ekf)
        if trace is not None and ekf.initialized:
            s = ekf.state
            pose_cov, twist_cov = ekf.odometry_covariances()
            trace.t_ns.append(t_ns)
            trace.p_W.append(s.p_W)
            trace.v_W.append(s.v_W)
            trace.q_WB.append(s.q_WB)
            trace.omega_B.append(s.omega_B)
            trace.pose_cov.append(pose_cov)
            trace.twist_cov.append(twist_cov)
        if not ekf.initialized or k % record_every:
            continue
        truth = fl.truth(k)
        truth['accel_bias'] = last_imu.accel_bias
        truth['gyro_bias'] = last_imu.gyro_bias
        truth['baro_bias'] = models.barometer.drift_m  # at 10 m: no ground effect
        s = ekf.state
        P = ekf.covariance
        e = error_state(ekf, truth, s)
        rec['t'].append(t_s)
        rec['pos'].append(e[0:3])
        rec['vel'].append(e[3:6])
        rec['att'].append(e[6:9])
        rec['euler'].append(wrap_angle(np.subtract(euler_zyx_from_quat(fl.q_WB[k]),
                                                   euler_zyx_from_quat(s.q_WB))))
        rec['yaw_sigma'].append(ekf.sigma_yaw())
        rec['ba'].append(e[9:12])
        rec['bg'].append(e[12:15])
        rec['nees'].append(nees(e, P))
        rec['pos_sigma'].append(np.sqrt(np.diag(P)[0:3]))
        rec['eig'].append(float(np.linalg.eigvalsh(P)[0]))
        rec['asym'].append(float(np.abs(P - P.T).max()))
        rec['deg'].append(ekf.degraded)
        if keep_covariances:
            run.errors.append(e)
            run.covariances.append(P)
    run.t_s = np.array(rec['t'])
    run.pos_err, run.vel_err, run.att_err = (np.array(rec[k]) for k in ('pos', 'vel', 'att'))
    run.euler_err, run.yaw_sigma = np.array(rec['euler']), np.array(rec['yaw_sigma'])
    run.accel_bias_err, run.gyro_bias_err = np.array(rec['ba']), np.array(rec['bg'])
    run.nees, run.pos_sigma = np.array(rec['nees']), np.array(rec['pos_sigma'])
    run.min_eig, run.asym = np.array(rec['eig']), np.array(rec['asym'])
    run.degraded = np.array(rec['deg'])
    run.diagnostics = ekf.diagnostics
    run.dim = ekf.dim
    s = ekf.state
    run.final_accel_bias = s.accel_bias
    run.final_accel_bias_sigma = np.sqrt(np.diag(ekf.covariance)[9:12])
    run.final_true_accel_bias = last_imu.accel_bias if last_imu is not None else None
    return run


def noise_free_sensors(sensors: SensorConfig | None = None) -> SensorConfig:
    """``sensors`` (default ``SensorConfig()``) with every white noise and bias random walk 0:
    the readings are the truth (plus the configured initial biases)."""
    s = sensors or SensorConfig()
    zero = (0.0, 0.0, 0.0)
    return dataclasses.replace(
        s, imu=dataclasses.replace(s.imu, accel_sigma=zero, gyro_sigma=zero,
                                   accel_bias_rw=zero, gyro_bias_rw=zero),
        gps=dataclasses.replace(s.gps, position_sigma_enu=zero, velocity_sigma_enu=zero,
                                correlated_sigma_enu=zero),
        magnetometer=dataclasses.replace(s.magnetometer, noise_sigma_tesla=zero),
        barometer=dataclasses.replace(s.barometer, altitude_sigma_m=0.0, drift_rw=0.0))


# -- grading ------------------------------------------------------------------------------------
#: How a metric's value is compared with its threshold.
COMPARISONS = ('<', '<=', '>', '>=', 'within')


@dataclass(frozen=True)
class Metric:
    """One graded figure of a run: ``value`` against ``threshold`` by ``comparison``
    (``within``: ``threshold`` is a closed interval (low, high))."""

    name: str
    value: float
    threshold: float | tuple[float, float]
    comparison: str
    unit: str
    """The unit of value and threshold ("" for a ratio or a count)."""
    description: str

    def __post_init__(self) -> None:
        if self.comparison not in COMPARISONS:
            raise ValueError(f'metric {self.name}: comparison must be one of '
                             f'{", ".join(COMPARISONS)}, got {self.comparison!r}')

    @property
    def passed(self) -> bool:
        """Whether the value meets the bar (NaN never does)."""
        v, c = self.value, self.comparison
        if not math.isfinite(v):
            return False
        if c == 'within':
            low, high = self.threshold
            return low <= v <= high
        t = float(self.threshold)
        return {'<': v < t, '<=': v <= t, '>': v > t, '>=': v >= t}[c]

    @property
    def margin(self) -> float:
        """How far inside the bar the value is, in the metric's unit (negative: outside; for
        a band, the distance to its nearer edge)."""
        v, c = self.value, self.comparison
        if not math.isfinite(v):
            return -math.inf
        if c == 'within':
            low, high = self.threshold
            return min(v - low, high - v)
        t = float(self.threshold)
        return t - v if c in ('<', '<=') else v - t

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly (a NaN value as None)."""
        threshold = list(self.threshold) if self.comparison == 'within' else self.threshold
        return {'name': self.name, 'value': _finite_or_none(self.value),
                'threshold': threshold, 'comparison': self.comparison, 'unit': self.unit,
                'passed': self.passed, 'margin': _finite_or_none(self.margin),
                'description': self.description}


def _finite_or_none(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


#: Nominal runs are graded from here [s]: the start's errors are the prior's.
SETTLE_S = 5.0
#: The GPS glitch: 10 m east from JUMP_START_S for JUMP_S (issue 6).
JUMP_START_S, JUMP_S, JUMP_M = 8.0, 3.0, 10.0
#: The GPS outage: no fix from OUTAGE_START_S for OUTAGE_S, once the filter has settled
#: (its horizontal accelerometer bias takes about 10 s from the prior's 0.1 m/s^2).
OUTAGE_START_S, OUTAGE_S = 10.0, 10.0
#: The injected accelerometer bias [m/s^2; body], each axis (issue 6).
INJECTED_ACCEL_BIAS = 0.05
#: The degraded flag must be down until this long into the outage and up from this long
#: (the filter's degraded_after_s is 5 s; the samples are 20 ms apart) [s].
DEGRADED_NOT_BEFORE_S, DEGRADED_BY_S = 4.9, 5.2


def jump_fault(t_s: float, p: np.ndarray) -> np.ndarray:
    """The glitch: the reported position 10 m east of the measured one in the jump."""
    if JUMP_START_S <= t_s < JUMP_START_S + JUMP_S - 1e-9:
        return p + np.array([JUMP_M, 0.0, 0.0])
    return p


def outage_fault(t_s: float, p: np.ndarray) -> np.ndarray | None:
    """The outage: no fix in it."""
    return None if OUTAGE_START_S <= t_s < OUTAGE_START_S + OUTAGE_S - 1e-9 else p


def _spd_metrics(run: Run) -> list[Metric]:
    return [
        Metric('covariance_min_eigenvalue', float(run.min_eig.min()), 0.0, '>', '',
               'smallest eigenvalue of the covariance over the run (positive definite)'),
        Metric('covariance_asymmetry', float(run.asym.max()), 0.0, '<=', '',
               'largest |P - P^T| over the run (symmetric)'),
    ]


def _nis_metric(name: str, fixes: list[tuple[float, float, bool]], what: str,
                dof: int = 3) -> Metric:
    from quad_estimation.evaluation import chi2_band

    nis = np.array([n for _, n, _ in fixes], dtype=float)
    band = chi2_band(dof, max(1, len(nis)))
    value = float(nis.mean()) if len(nis) else math.nan
    return Metric(name, value, band, 'within', '',
                  f'mean {what} NIS of all {len(nis)} updates (gated ones included) inside the '
                  f'95 % band of their mean, chi2({dof} K) / K')


def nominal_metrics(run: Run, noise: bool = True) -> list[Metric]:
    """FCND's attitude, yaw and position bars from :data:`SETTLE_S`, the NEES and GPS NIS
    bands (with noise only), the covariance's symmetry and definiteness."""
    g = run.t_s >= SETTLE_S - 1e-9
    yaw = np.abs(run.euler_err[g, 2])
    metrics = [
        Metric('attitude_error', float(np.abs(run.euler_err[g]).max()), 0.1, '<', 'rad',
               f'largest roll, pitch or yaw error from {SETTLE_S:g} s (FCND 07)'),
        Metric('yaw_error', float(yaw.max()), 0.12, '<', 'rad',
               f'largest yaw error from {SETTLE_S:g} s (FCND 10)'),
        Metric('position_error', float(np.linalg.norm(run.pos_err[g], axis=1).max()), 1.0,
               '<', 'm', f'largest 3-D position error from {SETTLE_S:g} s (FCND 11)'),
    ]
    if noise:
        from quad_estimation.evaluation import chi2_band

        band = chi2_band(run.dim, 1)
        metrics += [
            Metric('yaw_within_1sigma', float(np.mean(yaw <= run.yaw_sigma[g])), (0.55, 0.85),
                   'within', '', f'fraction of the samples from {SETTLE_S:g} s whose yaw '
                   'error is within one sigma (FCND 10)'),
            Metric('nees_mean', float(run.nees.mean()), band, 'within', '',
                   f'time-averaged NEES ({run.dim} states) inside the 95 % chi-square band of '
                   'one run'),
            _nis_metric('gps_nis_mean', run.gps_nis, 'GPS position'),
            _nis_metric('gps_velocity_nis_mean', run.gps_vel_nis, 'GPS velocity'),
        ]
        if run.baro_nis:
            metrics.append(_nis_metric('baro_nis_mean', run.baro_nis, 'barometer', dof=1))
    return metrics + _spd_metrics(run)


def glitch_metrics(run: Run, noise: bool = True) -> list[Metric]:
    """The 10 m jump: rejected, the error small, no reset."""
    end = JUMP_START_S + JUMP_S
    during = [a for t, _, a in run.gps_nis if JUMP_START_S <= t < end - 1e-9]
    rejected = 1.0 - float(np.mean(during)) if during else math.nan
    after = run.t_s >= JUMP_START_S - 1e-9
    return [
        Metric('glitch_rejected_fraction', rejected, 0.99, '>=', '',
               f'fraction of the {len(during)} jumped fixes rejected'),
        Metric('glitch_peak_position_error', float(np.linalg.norm(run.pos_err[after],
                                                                  axis=1).max()),
               1.0, '<', 'm', f'largest 3-D position error from the jump at '
               f'{JUMP_START_S:g} s to the end'),
        Metric('gps_resets', float(run.diagnostics['gps_position']['resets']), 0.0, '<=', '',
               'GPS position resets (a 3 s glitch is shorter than gps_reset_after_s)'),
    ] + _spd_metrics(run)


#: The outage's bars (issue 19): the vertical error at most this [m] at every sample, the
#: horizontal error within this many of the filter's own sigmas, its peak's mean over the
#: seeds at most this [m].
OUTAGE_VERTICAL_M, OUTAGE_SIGMAS, OUTAGE_HORIZONTAL_MEAN_M = 1.0, 3.0, 2.0


def outage_window(t_s: np.ndarray) -> np.ndarray:
    """The samples of the outage, [OUTAGE_START_S, OUTAGE_START_S + OUTAGE_S)."""
    return (t_s >= OUTAGE_START_S - 1e-9) & (t_s < OUTAGE_START_S + OUTAGE_S - 1e-9)


def outage_figures(t_s: np.ndarray, pos_err: np.ndarray,
                   pos_sigma: np.ndarray) -> dict[str, float]:
    """The outage's errors from the position errors [m] (K, 3) and the filter's sigmas [m]
    (K, 3) at the times ``t_s`` [s] (a run's, or a bag's ``/odom`` against its ground truth):
    the largest vertical and horizontal errors, and the largest horizontal error over
    ``OUTAGE_SIGMAS`` times the filter's horizontal sigma ``sqrt(P_EE + P_NN)`` (PX4's eph)."""
    w = outage_window(np.asarray(t_s))
    e, sigma = np.asarray(pos_err)[w], np.asarray(pos_sigma)[w]
    horizontal = np.linalg.norm(e[:, :2], axis=1)
    eph = np.linalg.norm(sigma[:, :2], axis=1)
    return {'vertical_error_max_m': float(np.abs(e[:, 2]).max()),
            'horizontal_error_max_m': float(horizontal.max()),
            'horizontal_error_over_3sigma_max': float((horizontal / (OUTAGE_SIGMAS
                                                                     * eph)).max())}


def outage_metrics(run: Run, noise: bool = True) -> list[Metric]:
    """The 10 s outage: the vertical error held by the barometer, the horizontal within the
    filter's sigma, an honest covariance, the degraded flag, no reset."""
    w = outage_window(run.t_s)
    z = np.abs(run.pos_err[w]) / run.pos_sigma[w]
    figures = outage_figures(run.t_s, run.pos_err, run.pos_sigma)
    metrics = [
        Metric('outage_vertical_error', figures['vertical_error_max_m'], OUTAGE_VERTICAL_M,
               '<=', 'm', 'largest vertical position error in the outage'),
    ]
    if noise:
        metrics += [
            Metric('outage_horizontal_within_3sigma',
                   figures['horizontal_error_over_3sigma_max'], 1.0, '<=', '',
                   'largest horizontal error in the outage over 3 times the filter\'s '
                   'horizontal sigma sqrt(P_EE + P_NN)'),
            Metric('outage_beyond_3sigma', float(np.mean(z > 3.0)), 0.005, '<=', '',
                   'fraction of the per-axis position errors in the outage beyond 3 sigma'),
            Metric('outage_worst_normalized_error', float(z.max()), 4.0, '<', 'sigma',
                   'largest per-axis position error in the outage over its sigma'),
        ]
    return metrics + [
        Metric('degraded_flag', _degraded_flag_ok(run), 1.0, '>=', '',
               f'fraction of the samples whose degraded flag is right: down until '
               f'{DEGRADED_NOT_BEFORE_S:g} s into the outage, up from {DEGRADED_BY_S:g} s, '
               'down 0.2 s after GPS is back'),
        Metric('gps_resets', float(run.diagnostics['gps_position']['resets']), 0.0, '<=', '',
               'GPS position resets (GPS taken back without one)'),
    ] + _spd_metrics(run)


def _degraded_flag_ok(run: Run) -> float:
    """The fraction of the samples whose degraded flag is what the outage makes it."""
    w = outage_window(run.t_s)
    since = run.t_s - OUTAGE_START_S
    expected = np.zeros(len(run.t_s), dtype=bool)
    expected[w & (since > DEGRADED_BY_S)] = True
    graded = ~(w & (since >= DEGRADED_NOT_BEFORE_S) & (since <= DEGRADED_BY_S))
    back = run.t_s > OUTAGE_START_S + OUTAGE_S + 0.2
    graded &= w | back  # before the outage the flag is not graded (the start has GPS)
    return float(np.mean(run.degraded[graded] == expected[graded]))


def outage_aggregate(figures: Sequence[dict[str, float]]) -> list[Metric]:
    """The bar on the seeds together: the mean of the runs' peak horizontal errors."""
    peaks = [f['horizontal_error_max_m'] for f in figures]
    return [Metric('outage_horizontal_error_mean', float(np.mean(peaks)),
                   OUTAGE_HORIZONTAL_MEAN_M, '<=', 'm',
                   f'mean over the {len(peaks)} runs of the largest horizontal position error '
                   'in the outage')]


def bias_metrics(run: Run, noise: bool = True) -> list[Metric]:
    """The injected accelerometer bias: found, known, the sigma down."""
    error = np.asarray(run.final_true_accel_bias) - run.final_accel_bias
    sigma = run.final_accel_bias_sigma
    metrics = [
        Metric(f'accel_bias_error_{axis}', float(abs(error[i])), 0.01, '<', 'm/s^2',
               f'final accelerometer bias error on body {axis} (the issue\'s bar is on the '
               "seeds' mean)") for i, axis in enumerate('xyz')]
    if noise:
        metrics.append(Metric('accel_bias_normalized_error', float(np.abs(error / sigma).max()),
                              3.0, '<', 'sigma', 'largest final bias error over its sigma'))
    return metrics + [
        Metric('accel_bias_sigma', float(sigma.max()), 0.025, '<', 'm/s^2',
               'largest final bias sigma (from the prior\'s 0.1)'),
    ] + _spd_metrics(run)


#: The graders by scenario kind.
GRADERS: dict[str, Callable[[Run, bool], list[Metric]]] = {
    'nominal': nominal_metrics, 'glitch': glitch_metrics, 'outage': outage_metrics,
    'bias': bias_metrics}
#: A run's figures by scenario kind (reported with the run; the aggregate bars take them).
FIGURES: dict[str, Callable[[Run], dict[str, float]]] = {
    'outage': lambda run: outage_figures(run.t_s, run.pos_err, run.pos_sigma)}
#: The bars on the runs together, from their figures, by scenario kind.
AGGREGATES: dict[str, Callable[[Sequence[dict[str, float]]], list[Metric]]] = {
    'outage': outage_aggregate}


@dataclass(frozen=True)
class EkfScenario:
    """A named estimator scenario: a flight, a fault or an injected bias, a grader."""

    name: str
    description: str
    duration_s: float
    path: str
    """A flight of :data:`REFERENCES`."""
    kind: str
    """A grader of :data:`GRADERS`."""
    gps_fault: GpsFault | None = None
    injected_accel_bias: float = 0.0
    """Added to every accelerometer axis, unknown to the filter [m/s^2]."""

    def __post_init__(self) -> None:
        if self.path not in REFERENCES or self.kind not in GRADERS:
            raise ValueError(f'scenario {self.name}: unknown flight {self.path!r} or kind '
                             f'{self.kind!r}')


EKF_SCENARIOS: dict[str, EkfScenario] = {s.name: s for s in (
    EkfScenario('ekf-hover', 'hover at 10 m for 20 s', 20.0, 'hover', 'nominal'),
    EkfScenario('ekf-circle', 'the acceptance flight: a 16 m x 8 m figure eight at up to 3.5 '
                'm/s while the heading turns through +-pi, 30 s', 30.0, 'lap', 'nominal'),
    EkfScenario('gps-outage', f'no GPS from {OUTAGE_START_S:g} s for {OUTAGE_S:g} s in the '
                'figure eight', OUTAGE_START_S + OUTAGE_S + 1.0, 'lap', 'outage',
                gps_fault=outage_fault),
    EkfScenario('gps-glitch', f'the fixes jump {JUMP_M:g} m east from {JUMP_START_S:g} s for '
                f'{JUMP_S:g} s in the figure eight', JUMP_START_S + JUMP_S + 2.0, 'lap',
                'glitch', gps_fault=jump_fault),
    EkfScenario('accel-bias', f'{INJECTED_ACCEL_BIAS:g} m/s^2 on every accelerometer axis, '
                'unknown to the filter, in the figure eight for 30 s', 30.0, 'lap', 'bias',
                injected_accel_bias=INJECTED_ACCEL_BIAS),
)}
#: Every EKF scenario's name, in order.
EKF_SCENARIO_NAMES = tuple(EKF_SCENARIOS)


@dataclass
class EkfScenarioResult:
    """One run of an EKF scenario: its graded metrics, the run and the truth."""

    scenario: str
    seed: int
    noise: bool
    duration_s: float
    wall_s: float
    metrics: list[Metric]
    run: Run
    flight: Flight
    """The truth (from tick 0; the run covers the first ``duration_s``)."""
    faults: tuple[str, ...] = ()
    """The faults injected (quad_sim.faults specs)."""
    figures: dict[str, float] = field(default_factory=dict)
    """The run's figures of its scenario kind (:data:`FIGURES`), e.g. the outage's peaks."""

    @property
    def passed(self) -> bool:
        """Every metric passed."""
        return all(m.passed for m in self.metrics)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly (no traces)."""
        diag = self.run.diagnostics
        counters = {k: {c: diag[k][c] for c in ('accepted', 'rejected', 'resets')}
                    for k in ('imu', 'gps_position', 'gps_velocity', 'magnetometer', 'drag',
                              'barometer')}
        return {'scenario': self.scenario, 'seed': self.seed, 'noise': self.noise,
                'passed': self.passed, 'duration_s': self.duration_s,
                'wall_s': round(self.wall_s, 3), 'states': self.run.dim,
                'faults': list(self.faults),
                'metrics': [m.to_dict() for m in self.metrics], 'updates': counters,
                **({'figures': self.figures} if self.figures else {})}


def run_ekf_scenario(scenario: EkfScenario, seed: int = 0, noise: bool = True,
                     config: EkfConfig | None = None,
                     keep_trace: bool = False,
                     faults: Sequence[Fault] = ()) -> EkfScenarioResult:
    """Run ``scenario`` with ``seed``'s sensor noise (``noise=False``: noise-free sensors,
    the filter unchanged) and grade it; ``keep_trace`` for a bag; ``faults``: sensor faults
    on top of the scenario's own."""
    began = time.perf_counter()
    sensors = SensorConfig()
    init = 'perturbed'
    if scenario.injected_accel_bias:
        sensors = dataclasses.replace(sensors, imu=dataclasses.replace(
            sensors.imu, accel_bias_init=(scenario.injected_accel_bias,) * 3))
        init = 'unknown_accel_bias'
    if not noise:
        sensors = noise_free_sensors(sensors)
    run = run_seed(seed, scenario.duration_s, path=scenario.path,
                   flight_s=scenario.duration_s, sensors=sensors, config=config,
                   gps_fault=scenario.gps_fault, init=init, keep_trace=keep_trace,
                   faults=faults)
    metrics = GRADERS[scenario.kind](run, noise)
    figures = FIGURES[scenario.kind](run) if scenario.kind in FIGURES else {}
    return EkfScenarioResult(scenario.name, seed, noise, scenario.duration_s,
                             time.perf_counter() - began, metrics, run,
                             flight(scenario.duration_s, scenario.path),
                             tuple(f.spec for f in faults), figures)


def summarize(results: Sequence[EkfScenarioResult]) -> dict[str, Any]:
    """One document: per scenario, every run's metrics, per metric the worst margin over the
    runs (and that run's value), and the bars on the runs together (``aggregate``)."""
    scenarios: dict[str, dict[str, Any]] = {}
    for r in results:
        entry = scenarios.setdefault(r.scenario, {
            'scenario': r.scenario, 'description': EKF_SCENARIOS[r.scenario].description,
            'runs': [], 'metrics': {}})
        entry['runs'].append(r.to_dict())
        for m in r.metrics:
            worst = entry['metrics'].setdefault(m.name, {
                'name': m.name, 'unit': m.unit, 'comparison': m.comparison,
                'threshold': m.to_dict()['threshold'], 'description': m.description,
                'ok_runs': 0, 'runs': 0, 'worst_margin': m.margin, 'worst_value': m.value})
            worst['runs'] += 1
            worst['ok_runs'] += int(m.passed)
            if m.margin < worst['worst_margin']:
                worst['worst_margin'], worst['worst_value'] = m.margin, m.value
    out = []
    for entry in scenarios.values():
        metrics = list(entry['metrics'].values())
        for m in metrics:
            m['worst_margin'] = _finite_or_none(m['worst_margin'])
            m['worst_value'] = _finite_or_none(m['worst_value'])
        entry['metrics'] = metrics
        aggregate = _aggregate(entry['scenario'], [run.get('figures', {})
                                                   for run in entry['runs']])
        entry['aggregate'] = [m.to_dict() for m in aggregate]
        entry['passed'] = (all(run['passed'] for run in entry['runs'])
                           and all(m.passed for m in aggregate))
        entry['seeds'] = [run['seed'] for run in entry['runs']]
        out.append(entry)
    return {'passed': all(e['passed'] for e in out),
            'noise': bool(results[0].noise) if results else True, 'scenarios': out}


def _aggregate(name: str, figures: list[dict[str, float]]) -> list[Metric]:
    """The aggregate bars of scenario ``name`` over its runs' figures (none without)."""
    kind = EKF_SCENARIOS[name].kind if name in EKF_SCENARIOS else ''
    if kind not in AGGREGATES or not all(figures):
        return []
    return AGGREGATES[kind](figures)

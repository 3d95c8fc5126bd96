"""The simulator core: one vehicle in the city, stepped in simulated time (ROS-free).

``Simulator.advance()`` moves simulated time on by one control period with the current motor
command, running the physics at its own rate, and returns the sensor samples that fell due, in
time order; integer nanoseconds throughout, so a run is exactly reproducible. The sim node only
converts these outputs to messages; ``quad scenario`` can run the same core with no ROS at all.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from quad_common.config_field import config_field, require, validate
from quad_common.geodesy import LocalFrame
from quad_common.vehicle import VehicleParams
from quad_common.world import World
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.faults import SIM_KINDS, Fault, FaultChange, FaultConfig, FaultInjector
from quad_sim.sensors import (
    GpsSample,
    ImuSample,
    MagSample,
    SensorConfig,
    SensorSchedule,
    make_sensor_models,
)
from quad_sim.wind import WindConfig, WindModel

NS_PER_S = 1_000_000_000
#: The collision check: the least distance to a building [m] worth remembering as a free
#: sphere, and how long [ns] it searches the boxes at every check when nearer than that.
FREE_RADIUS_MIN_M = 1.0
NEAR_RECHECK_NS = 200_000_000


@dataclass(frozen=True)
class SimConfig:
    """Timing, start and seed of a simulation."""

    control_period_s: float = config_field(
        0.004, 's', "simulated time per command: the controller's period and the lockstep step "
        '(250 Hz, PX4 SITL\'s)', gt=0.0)
    physics_rate_hz: float = config_field(
        1000.0, 'Hz', 'rigid-body integration rate; a whole number of steps per control period, '
        'each of whole nanoseconds', gt=0.0)
    start_position_m: tuple[float, float, float] = config_field(
        (0.0, 0.0, 0.0), 'm; map ENU', 'where the vehicle starts')
    start_yaw_rad: float = config_field(0.0, 'rad', 'initial heading (ENU: 0 faces east)')
    seed: int = config_field(
        0, '1', 'seed of every random process (sensor noise, gusts, motor noise)', integer=True,
        ge=0)
    motor_noise_n: float = config_field(
        0.0, 'N', 'uniform noise on every rotor command, half-width per physics step (FCND: '
        '0.25)', ge=0.0)
    gear_tip_angle_rad: float = config_field(
        1.0, 'rad', 'tilt below which the landing gear holds the vehicle on the ground level (0: '
        'no legs; quad_sim.dynamics)', ge=0.0, le=math.pi)

    def __post_init__(self) -> None:
        validate(self)
        steps = self.control_period_s * self.physics_rate_hz
        require(self, 'physics_rate_hz', abs(steps - round(steps)) <= 1e-9 and round(steps) >= 1,
                f'a whole number of steps per control period ({self.control_period_s} s) [Hz]')
        require(self, 'physics_rate_hz',
                round(self.control_period_s * NS_PER_S) % round(steps) == 0,
                f'a rate that splits the control period ({self.control_period_s} s) into '
                f'{round(steps)} physics steps of whole nanoseconds [Hz]')

    @property
    def period_ns(self) -> int:
        """Control period [ns]."""
        return round(self.control_period_s * NS_PER_S)

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return round(self.control_period_s * self.physics_rate_hz)


@dataclass
class Output:
    """A sensor sample (or ground truth) due at ``t_ns``."""

    kind: str
    """'imu', 'gps', 'magnetometer', 'barometer' or 'ground_truth'."""
    t_ns: int
    data: Any


@dataclass
class Simulator:
    """See the module docstring."""

    world: World
    vehicle: VehicleParams
    sensors: SensorConfig
    config: SimConfig = field(default_factory=SimConfig)
    wind: WindConfig = field(default_factory=WindConfig)
    faults: list[Fault] = field(default_factory=list)
    """Faults to inject (quad_sim.faults; the kinds of SIM_KINDS, others are ignored)."""
    fault_config: FaultConfig = field(default_factory=FaultConfig)

    def __post_init__(self) -> None:
        sensor_seed, wind_seed, motor_seed = np.random.SeedSequence(
            self.config.seed).generate_state(3)
        self.quad = Quadrotor(self.vehicle, QuadrotorConfig(
            physics_rate_hz=self.config.physics_rate_hz,
            motor_noise_n=self.config.motor_noise_n,
            gear_tip_angle_rad=self.config.gear_tip_angle_rad),
            p_W=np.array(self.config.start_position_m, dtype=float),
            yaw_rad=self.config.start_yaw_rad, seed=int(motor_seed))
        models = make_sensor_models(self.sensors, LocalFrame(self.world.lat0_deg,
                                                             self.world.lon0_deg),
                                    int(sensor_seed))
        self.imu, self.gps, self.mag = models.imu, models.gps, models.magnetometer
        self.baro = models.barometer
        self._weight_n = self.vehicle.weight_n  # the hover thrust, all four rotors
        self.wind_model = WindModel(self.wind, np.random.default_rng(int(wind_seed)))
        self.schedule = SensorSchedule.from_config(self.sensors)
        self.t_ns = 0
        self.command = np.zeros(4)
        self.rejected_commands = 0
        self.injector = FaultInjector(self.faults, self.fault_config, SIM_KINDS)
        # the collision check's free sphere (centre E, N, U [m], radius [m]) and until when
        # [ns] it searches the boxes at every check, near a building
        self._free: tuple[float, float, float, float] | None = None
        self._near_until_ns = 0
        self.fault_changes: list[FaultChange] = []
        """Faults that started or ended, in time order (the node drains it)."""
        self._apply_faults()

    # -- commands -----------------------------------------------------------------------------
    def set_command(self, thrusts_n: np.ndarray) -> str:
        """Take a motor command (four thrusts [N], rotor order of quad_common.vehicle); return
        '' when accepted, else why it was rejected (the last valid command is kept)."""
        thrusts = np.asarray(thrusts_n, dtype=float).reshape(-1)
        reason = ''
        if thrusts.shape != (4,):
            reason = f'expected 4 thrusts, got {thrusts.size}'
        elif not np.isfinite(thrusts).all():
            reason = f'non-finite thrust in {thrusts.tolist()}'
        elif (thrusts < 0).any() or (thrusts > self.vehicle.thrust_max_n + 1e-9).any():
            reason = (f'thrust outside [0, {self.vehicle.thrust_max_n:g}] N: '
                      f'{np.round(thrusts, 3).tolist()}')
        if reason:
            self.rejected_commands += 1
            return reason
        self.command = thrusts
        return ''

    # -- time ---------------------------------------------------------------------------------
    def outputs_now(self) -> list[Output]:
        """The samples due at the current time (use once at start, before the first advance)."""
        return (self._sample(self.t_ns, bool(self.injector))
                + [Output('ground_truth', self.t_ns, self.ground_truth())])

    def advance(self) -> list[Output]:
        """One control period on: physics at its rate, sensors when due, ground truth at the
        end. Returns the outputs in time order."""
        outputs: list[Output] = []
        dt_ns = self.config.period_ns // self.config.substeps
        dt_s = dt_ns / NS_PER_S
        command = self.command.tolist()  # checked by set_command
        faults = bool(self.injector)
        quad, wind_model, injector = self.quad, self.wind_model, self.injector
        for _ in range(self.config.substeps):
            t_s = self.t_ns / NS_PER_S
            wind = wind_model.velocity_tuple_W(t_s)
            gust = injector.gust_W
            if gust != (0.0, 0.0, 0.0):
                wind = (wind[0] + gust[0], wind[1] + gust[1], wind[2] + gust[2])
            quad.step_unchecked(t_s, dt_s, command, wind)
            self.t_ns += dt_ns
            if faults:  # those of this instant act on its samples and on the next step
                self._apply_faults()
            if self.t_ns >= self.schedule.next_due_ns():
                outputs += self._sample(self.t_ns, faults)
        outputs.append(Output('ground_truth', self.t_ns, self.ground_truth()))
        return outputs

    def _sample(self, t_ns: int, faults: bool) -> list[Output]:
        """The samples of the sensors due at ``t_ns`` (``faults``: as the injector makes them)."""
        out = []
        t_s = t_ns / NS_PER_S
        quad = self.quad
        for kind in self.schedule.due(t_ns):
            if kind == 'imu':
                data = self.imu.sample(t_s, quad.mean_specific_force_tuple_B(),
                                       quad.omega_tuple_B)
            elif kind == 'gps':
                data = self.gps.sample(t_s, quad.p_W, quad.v_W)
            elif kind == 'magnetometer':
                data = self.mag.sample(t_s, quad.q_WB)
            elif kind == 'barometer':
                data = self.baro.sample(t_s, quad.p_W[2],
                                        quad.collective_thrust_n / self._weight_n)
            else:
                continue
            if faults:
                data = self._faulty(kind, data, quad.q_WB)
                if data is None:
                    continue
            out.append(Output(kind, t_ns, data))
        return out

    # -- faults -------------------------------------------------------------------------------
    def _apply_faults(self) -> None:
        """Start and end the faults due at the current time; set the gust and rotor limits."""
        changes = self.injector.step(self.t_ns)
        if changes:
            self.fault_changes += changes
            self.quad.set_rotor_max(self.injector.rotor_fractions)

    def _faulty(self, kind: str, data: object, q_WB: np.ndarray) -> object | None:
        """A sensor sample as the active faults make it (None: no sample)."""
        if kind == 'gps' and isinstance(data, GpsSample):
            return self.injector.gps(data, self.gps.frame)
        if kind == 'imu' and isinstance(data, ImuSample):
            config = self.imu.config
            return self.injector.imu(data, config.accel_range_mps2, config.gyro_range_radps)
        if kind == 'magnetometer' and isinstance(data, MagSample):
            return self.injector.magnetometer(data, self.mag.field_W, q_WB)
        return data

    # -- state --------------------------------------------------------------------------------
    def ground_truth(self) -> dict[str, np.ndarray]:
        """True state: p_W, q_WB (x, y, z, w), v_W, omega_B, rotor thrusts, twelve_state."""
        quad = self.quad
        p_W, q_WB, v_W, omega_B, thrusts_n = quad.state_arrays()  # new each call
        return {'p_W': p_W, 'q_WB': q_WB, 'v_W': v_W, 'omega_B': omega_B,
                'thrusts_n': thrusts_n, 'twelve': quad.twelve_state(), 'landed': quad.landed}

    def collision(self) -> int:
        """Id of the true building the vehicle is inside, or -1.

        Exact, and cheap away from buildings: a check that finds the vehicle outside keeps
        its distance to the nearest building, and until the vehicle has moved that far from
        where it was checked it cannot be inside one, so the boxes are not searched. Within
        ``FREE_RADIUS_MIN_M`` of a building every check searches them."""
        p = self.quad.p_W
        x, y, z = p.tolist()
        free = self._free
        if free is not None:
            fx, fy, fz, radius = free
            if (x - fx) ** 2 + (y - fy) ** 2 + (z - fz) ** 2 < radius * radius:
                return -1
            self._free = None
        rows = self.world.boxes_containing(p)
        if len(rows):
            return int(self.world.ids[rows[0]])
        if self.t_ns >= self._near_until_ns:
            distance = float(self.world.nearest(p)[0][0])
            if distance >= FREE_RADIUS_MIN_M:
                self._free = (x, y, z, distance * (1.0 - 1e-9))
            else:  # near a building: search the boxes at every check for a while
                self._near_until_ns = self.t_ns + NEAR_RECHECK_NS
        return -1

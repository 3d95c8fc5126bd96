"""Sim node: the simulated quadcopter in the city, publishing clock, sensors and ground truth.

Lockstep (``lockstep: true``, the default): simulated time advances one control period only
after the motor command stamped with the current time has arrived on ``motor_commands``, and
after every node listed in ``lockstep_participants`` has reported on ``lockstep/<name>``
(rosgraph_msgs/Clock) that it processed its inputs up to the current time. Without a command
time stands still, and every 0.2 s of wall time the ground truth and clock of the current
time are published again for nodes that joined late, and, while no command for the current
time has come, its IMU sample too (the estimator answers a repeated sample without applying
it again, and its odometry gets a late or restarted controller going). Real time
(``lockstep: false``): the simulated clock follows the steady wall clock times
``realtime_factor``: a wall timer steps every period that is due (several after a stall: the
world does not wait) with the last valid command. A period stepped before its command (stamped
with the period's start) arrived is late; a command that comes after its period was stepped is
counted with its lateness (arrival minus step, wall time), one that never comes is missed: a
command for a later period came first (the controller skipped it), or none for
``MISSED_AFTER_S`` of simulated time since its period (a command still on its way is not yet
missed).

Timing health: ``sim/diagnostics`` (diagnostic_msgs/DiagnosticArray, status ``sim``) every
``DIAGNOSTICS_PERIOD_S`` of simulated time carries the running totals: ``lockstep``,
``periods``, ``late_commands``, ``missed_commands``, ``worst_lateness_ms``, ``sim_time_s``,
``wall_time_s`` (since time started) and ``clock_rate`` (their ratio: in lockstep the
real-time factor); WARN when a period was late.

Clock: ``/clock`` goes out every ``clock_period_s`` of simulated time (0, the default: every
control period), and whenever time starts or stands still (the heartbeat). No node of the
graph needs it per period (the estimator orders its inputs by the IMU samples, lockstep
answers carry their own stamps); a 20 ms clock (``quad fly``) spares every node's time source
four of five messages.

Start: with ``start_when_subscribed`` (entries ``topic:count``, e.g. ``imu/data:2``, any topic
of the graph) time stands at 0, commands ignored, until each of those topics has that many
subscribers in the ROS graph
and ``start_settle_s`` of wall time have passed since, so the whole graph (estimator, recorder,
the nodes they feed) is up and matched before the first period: a run does not depend on which
process started first.

Collision: with ``stop_on_collision`` the node ends (exit code 3, mission failed) at the
first period the vehicle is inside a true building, logging the building's id, the position
and the time; otherwise that is logged once and the flight goes on.

Arming: the ``arm`` service (std_srvs/SetBool: true arms, false disarms). Disarmed rotors
produce no thrust whatever the command. NaN or out-of-range commands are rejected with a
throttled warning and the last valid command is held.
"""
from __future__ import annotations

import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistWithCovarianceStamped
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, Imu, JointState, MagneticField, NavSatFix
from std_srvs.srv import SetBool
from visualization_msgs.msg import MarkerArray

from quad_common.rates import NAV_PERIOD_S, on_period, period_ns
from quad_common.ros.cdr import clock_cdr, decode_joint_state, decode_stamp
from quad_common.ros.conversions import (
    imu_bytes,
    motor_command_arrays,
    odometry_bytes,
    time_msg,
)
from quad_common.ros.intra import StreamPublisher, local_subscriber_count, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import HISTORY_QOS, LATCHED_QOS, SENSOR_QOS
from quad_common.vehicle import VehicleParams
from quad_common.world_io import WorldFormatError
from quad_common.world_io import load_world as load_named_world
from quad_sim.conversions import (
    fault_status_msgs,
    fluid_pressure_bytes,
    gps_velocity_msg,
    magnetic_field_bytes,
    navsatfix_msg,
    world_markers,
)
from quad_sim.faults import FaultConfig, FaultSpecError, parse_faults
from quad_sim.sensors import (
    BarometerConfig,
    GpsConfig,
    ImuConfig,
    MagnetometerConfig,
    SensorConfig,
)
from quad_sim.simulator import Output, SimConfig, Simulator
from quad_sim.wind import WindConfig

WARN_PERIOD_S = 1.0
#: Exit code after a collision with stop_on_collision (the `quad` convention: mission failed).
EXIT_COLLISION = 3
#: Wall period of the clock repeated while lockstep waits [s].
HEARTBEAT_PERIOD_S = 0.2
#: Simulated time between two sim/diagnostics [s].
DIAGNOSTICS_PERIOD_S = 1.0
#: Late periods remembered for matching their commands when they come (20 s at 250 Hz).
LATE_MEMORY = 5000
#: A late period's command not come this long [s of simulated time] after it is missed.
MISSED_AFTER_S = 0.1


def load_world(name: str) -> Any:
    """The true world from a path or a name in config/worlds/; ValueError saying what failed."""
    try:
        return load_named_world(name)
    except (WorldFormatError, OSError) as exc:
        raise ValueError(f'world_file {name!r}: {exc}') from exc


class SimNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'sim')
        super().__init__(**kwargs)
        world_file = self.declare_parameter('world_file', '', ParameterDescriptor(
            description='true world: a colliders.csv path or a name in config/worlds/ '
                        '(default default_city)')).value
        self.lockstep = self.declare_parameter('lockstep', True, ParameterDescriptor(
            description='advance only on commands (true) or with the wall clock')).value
        self.realtime_factor = self.declare_parameter('realtime_factor', 1.0, ParameterDescriptor(
            description='real-time mode: simulated seconds per wall second')).value
        participants = self.declare_parameter(
            'lockstep_participants', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description='nodes that must report on lockstep/<name> before time advances')
        ).value or []
        armed = self.declare_parameter('armed_at_start', False, ParameterDescriptor(
            description='start armed (tests, scenarios); normally the mission arms')).value
        start_when = self.declare_parameter(
            'start_when_subscribed', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description='topic:count entries: time stands at 0 until each of these topics '
                            'has that many subscribers')).value or []
        self.settle_s = float(self.declare_parameter('start_settle_s', 1.0, ParameterDescriptor(
            description='wall time after start_when_subscribed is met before time starts '
                        '[s]')).value)
        self.start_when = {}
        for entry in start_when:
            topic, _, count = entry.rpartition(':')
            if not topic or not count.isdigit():
                raise ValueError(f'start_when_subscribed: expected topic:count, got {entry!r}')
            self.start_when[self.resolve_topic_name(topic)] = int(count)
        self.started = not self.start_when
        self._met_at: float | None = None
        stop_on_collision = self.declare_parameter('stop_on_collision', False,
                                                   ParameterDescriptor(
            description='end the node (exit code 3) when the vehicle hits a building')).value
        clock_period_s = float(self.declare_parameter('clock_period_s', 0.0,
                                                      ParameterDescriptor(
            description='simulated time between /clock messages [s] (0: every control '
                        'period)')).value)
        if not clock_period_s >= 0:
            raise ValueError(f'sim: clock_period_s must be >= 0, got {clock_period_s}')
        self.clock_period_ns = round(clock_period_s * 1e9)
        self.truth_period_ns = period_ns(float(self.declare_parameter(
            'ground_truth_period_s', NAV_PERIOD_S, ParameterDescriptor(
                description='simulated time between ground-truth messages [s]: the control '
                            'periods ending on multiples of it (0: every period)')).value),
            'sim: ground_truth_period_s')
        self._clock_ns = -1  # the time the last /clock said
        if not self.realtime_factor > 0:
            raise ValueError(f'sim: realtime_factor must be > 0, got {self.realtime_factor}')
        config = declare_dataclass(self, '', SimConfig)
        sensors = SensorConfig(imu=declare_dataclass(self, 'imu', ImuConfig),
                               gps=declare_dataclass(self, 'gps', GpsConfig),
                               magnetometer=declare_dataclass(self, 'magnetometer',
                                                              MagnetometerConfig),
                               barometer=declare_dataclass(self, 'barometer', BarometerConfig))
        specs = self.declare_parameter('faults', Parameter.Type.STRING_ARRAY,
                                       ParameterDescriptor(
            description='faults to inject, KIND@T[:DURATION] each (quad_sim.faults); the '
                        'sim applies the sensor, wind and motor kinds')).value or []
        try:
            faults = parse_faults(specs)
        except FaultSpecError as exc:
            raise ValueError(f'sim: {exc}') from exc
        self.sim = Simulator(load_world(world_file), declare_dataclass(self, 'vehicle',
                                                                       VehicleParams),
                             sensors, config, declare_dataclass(self, 'wind', WindConfig),
                             faults, declare_dataclass(self, 'fault_config', FaultConfig))
        if armed:
            self.sim.quad.arm()
        # the IMU's noise variances, constant: on every imu/data message
        self._imu_var = (np.diag(self.sim.imu.accel_covariance),
                         np.diag(self.sim.imu.gyro_covariance))
        self.finished = Future() if stop_on_collision else None
        self.exit_code = 0
        self.collided = -1  # the id of the building hit first

        self.pub_clock = StreamPublisher(self, Clock, '/clock', 10)  # bytes, acknowledged
        # the control loop's streams: CDR bytes (quad_common.ros.cdr), in a composed process
        # straight to its nodes (quad_common.ros.intra)
        self.pub_imu = StreamPublisher(self, Imu, 'imu/data', SENSOR_QOS)
        # (the slower sensors too, serialized: the estimator gets every sensor in publish order)
        self.pub_fix = StreamPublisher(self, NavSatFix, 'gps/fix', SENSOR_QOS)
        self.pub_vel = StreamPublisher(self, TwistWithCovarianceStamped, 'gps/vel', SENSOR_QOS)
        self.pub_mag = StreamPublisher(self, MagneticField, 'magnetic_field', SENSOR_QOS)
        self.pub_baro = StreamPublisher(self, FluidPressure, 'air_pressure', SENSOR_QOS)
        self.pub_truth = StreamPublisher(self, Odometry, 'ground_truth/odom', SENSOR_QOS)
        self.pub_markers = self.create_publisher(MarkerArray, 'world/markers', LATCHED_QOS)
        self.pub_faults = self.create_publisher(DiagnosticArray, 'faults', HISTORY_QOS)
        self.pub_markers.publish(world_markers(self.sim.world))
        stream_subscription(self, JointState, 'motor_commands', self._on_command, SENSOR_QOS)
        self.create_service(SetBool, 'arm', self._on_arm)
        self._acks = {name: -1 for name in participants}
        for name in participants:
            stream_subscription(self, Clock, f'lockstep/{name}',
                                lambda data, n=name: self._on_ack(n, data), SENSOR_QOS)
        self._command_ready = False
        self._last_imu: Output | None = None
        if self.started:
            self._publish(self.sim.outputs_now())
        else:  # the outputs of time 0 once everyone listens; until then the clock
            self.pub_clock.publish(clock_cdr(self.sim.t_ns))
        self.timing = StepTiming(self.lockstep)
        self.pub_diag = self.create_publisher(DiagnosticArray, 'sim/diagnostics', SENSOR_QOS)
        self._diag_ns = 0
        if not self.lockstep:
            self.create_timer(config.control_period_s / self.realtime_factor, self._realtime)
        else:  # while waiting, repeat the clock so late joiners learn where time stands
            self.create_timer(HEARTBEAT_PERIOD_S, self._heartbeat)
        self._last_heartbeat_t = -1
        self.get_logger().info(
            f'{len(self.sim.world)} buildings, {"lockstep" if self.lockstep else "real time"}'
            f', control period {config.control_period_s * 1e3:g} ms')

    # -- inputs -------------------------------------------------------------------------------
    def _on_command(self, data: bytes) -> None:
        try:
            command = decode_joint_state(data)
            stamp, thrusts = command.stamp_ns, motor_command_arrays(command)
        except ValueError as exc:
            self.get_logger().warn(f'motor command unreadable, ignored: {exc}',
                                   throttle_duration_sec=WARN_PERIOD_S)
            return
        if not self.lockstep:
            self.timing.command_came(stamp, time.monotonic())
        if self.lockstep and stamp < self.sim.t_ns:
            self.get_logger().warn(f'motor command for {stamp} ns ignored: time is already '
                                   f'{self.sim.t_ns} ns', throttle_duration_sec=WARN_PERIOD_S)
            return
        try:
            reason = self.sim.set_command(thrusts)
        except ValueError as exc:
            reason = str(exc)
        if reason:
            self.get_logger().warn(f'motor command rejected, holding the last one: {reason}',
                                   throttle_duration_sec=WARN_PERIOD_S)
        if self.lockstep:  # the controller has answered for this period (held if rejected)
            self._command_ready = True
            self._advance_while_ready()

    def _on_ack(self, name: str, data: bytes) -> None:
        try:
            stamp = decode_stamp(data)
        except ValueError as exc:
            self.get_logger().warn(f'lockstep/{name} unreadable, ignored: {exc}',
                                   throttle_duration_sec=WARN_PERIOD_S)
            return
        self._acks[name] = max(self._acks[name], stamp)
        self._advance_while_ready()

    def _on_arm(self, request: SetBool.Request, response: SetBool.Response) -> Any:
        if request.data:
            self.sim.quad.arm()
        else:
            self.sim.quad.disarm()
        response.success = True
        response.message = 'armed' if request.data else 'disarmed'
        self.get_logger().info(response.message)
        return response

    # -- time ---------------------------------------------------------------------------------
    def _check_start(self) -> bool:
        """Whether time may start (see the module docstring)."""
        if self.started:
            return True
        met = all(self.count_subscribers(topic) + local_subscriber_count(self, topic) >= count
                  for topic, count in self.start_when.items())
        now = time.monotonic()
        if not met:
            self._met_at = None
        elif self._met_at is None:
            self._met_at = now
        elif now - self._met_at >= self.settle_s:
            self.started = True
            self.get_logger().info('every listed topic is subscribed: time starts')
            self._publish(self.sim.outputs_now())  # the sensors of time 0, to all of them
            return False  # the command for time 0 comes as the answer to these
        return self.started

    def _advance_while_ready(self) -> None:
        if not self._check_start():
            self._command_ready = False  # asked again after the next clock
            return
        if self._command_ready and all(t >= self.sim.t_ns for t in self._acks.values()):
            self._command_ready = False
            self._step()

    def _realtime(self) -> None:
        """Step every period the wall clock has made due since time started (once every
        listed topic is subscribed, as in lockstep)."""
        if not self._check_start():
            return
        now = time.monotonic()
        if self.timing.wall0 is None:
            self.timing.start(now, self.sim.t_ns)
        due = self.timing.sim0_ns + (now - self.timing.wall0) * self.realtime_factor * 1e9
        period = self.sim.config.period_ns
        while self.sim.t_ns + period <= due and not (
                self.finished is not None and self.finished.done()):
            self._step()

    def _step(self) -> None:
        if self.finished is not None and self.finished.done():
            return  # ended by a collision: time stops there
        now = time.monotonic()
        if self.timing.wall0 is None:
            self.timing.start(now, self.sim.t_ns)
        self.timing.stepped(self.sim.t_ns, now)
        if self.sim.t_ns - self._diag_ns >= DIAGNOSTICS_PERIOD_S * 1e9:
            self._diag_ns = self.sim.t_ns
            self.pub_diag.publish(self.timing.diagnostics(self.sim.t_ns, now, self.get_name()))
        self._publish(self.sim.advance(),
                      clock=self.sim.t_ns - self._clock_ns >= self.clock_period_ns)
        if self.collided < 0:
            hit = self.sim.collision()
            if hit >= 0:
                self._on_collision(hit)

    def _on_collision(self, building: int) -> None:
        self.collided = building
        p = self.sim.quad.p_W
        text = (f'collision with building {building} at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) '
                f'm, t = {self.sim.t_ns / 1e9:.3f} s')
        if self.finished is None:
            self.get_logger().error(f'{text}; flying on')
            return
        self.get_logger().error(f'{text}: stopping (stop_on_collision)')
        self.exit_code = EXIT_COLLISION
        self.finished.set_result(EXIT_COLLISION)

    def _heartbeat(self) -> None:
        """No progress since the last beat: repeat the ground truth and the clock, so nodes
        that joined late (a controller, a lockstep participant) learn where time stands."""
        if not self.started:
            self._check_start()  # also when no controller answers the clock yet
            if not self.started:
                self.pub_clock.publish(clock_cdr(self.sim.t_ns))
        elif self._last_heartbeat_t == self.sim.t_ns:
            repeat = [Output('ground_truth', self.sim.t_ns, self.sim.ground_truth())]
            if not self._command_ready and self._last_imu is not None \
                    and self._last_imu.t_ns == self.sim.t_ns:
                # nobody answered it: the estimator answers it with its odometry again
                # (applied once), and a late or restarted controller gets going
                repeat.insert(0, self._last_imu)
            self._publish(repeat, truth=True)
        self._last_heartbeat_t = self.sim.t_ns

    def _publish(self, outputs: list, clock: bool = True, truth: bool = False) -> None:
        """The outputs as messages, then (with ``clock``) the clock of the current time; the
        ground truth at its period (``truth``: whatever its time)."""
        sim = self.sim
        if sim.fault_changes:  # before the samples they change
            self._publish_faults()
        for out in outputs:
            data = out.data
            if out.kind == 'imu':
                self._last_imu = out
                self.pub_imu.publish(imu_bytes(out.t_ns, data.accel_B, data.gyro_B,
                                               *self._imu_var))
            elif out.kind == 'gps':
                self.pub_fix.publish(serialize_message(navsatfix_msg(
                    out.t_ns, data.lat_deg, data.lon_deg, data.alt_m,
                    data.position_covariance_enu)))
                self.pub_vel.publish(serialize_message(gps_velocity_msg(
                    out.t_ns, data.v_enu, data.velocity_covariance)))
            elif out.kind == 'magnetometer':
                self.pub_mag.publish(magnetic_field_bytes(out.t_ns, data.field_B,
                                                          data.field_covariance))
            elif out.kind == 'barometer':
                self.pub_baro.publish(fluid_pressure_bytes(out.t_ns, data.pressure_pa,
                                                           data.variance_pa2))
            elif out.kind == 'ground_truth' and (truth or on_period(out.t_ns,
                                                                   self.truth_period_ns)):
                self.pub_truth.publish(odometry_bytes(out.t_ns, data['p_W'], data['q_WB'],
                                                      data['v_W'], data['omega_B']))
        if clock:
            self._clock_ns = sim.t_ns
            self.pub_clock.publish(clock_cdr(sim.t_ns))


    def _publish_faults(self) -> None:
        changes, self.sim.fault_changes = self.sim.fault_changes, []
        for change in changes:
            self.get_logger().warn(str(change))
        for msg in fault_status_msgs(changes, self.get_name()):
            self.pub_faults.publish(msg)


class StepTiming:
    """Whether each period's command came in time (see the module docstring)."""

    def __init__(self, lockstep: bool) -> None:
        self.lockstep = lockstep
        self.wall0: float | None = None
        self.sim0_ns = 0
        self.periods = 0
        self.late_periods = 0  # stepped before their command came
        self.late_commands = 0  # ... whose command came afterwards
        self.missed = 0  # ... whose command a later period's came before, or fell from memory
        self.worst_lateness_s = 0.0
        self.last_command_ns = -1
        self._late: dict[int, float] = {}  # period start -> wall time it was stepped, in order

    def start(self, wall: float, t_ns: int) -> None:
        """Time starts at ``t_ns``, wall time ``wall`` [s, steady]."""
        self.wall0, self.sim0_ns = wall, t_ns

    def command_came(self, stamp_ns: int, wall: float) -> None:
        """A command for the period starting at ``stamp_ns`` arrived at ``wall``."""
        self.last_command_ns = max(self.last_command_ns, stamp_ns)
        stepped = self._late.pop(stamp_ns, None)
        if stepped is not None:
            self.late_commands += 1
            self.worst_lateness_s = max(self.worst_lateness_s, wall - stepped)
        late = self._late
        while late and next(iter(late)) < stamp_ns:  # commands come in order: skipped
            del late[next(iter(late))]
            self.missed += 1

    def stepped(self, t_ns: int, wall: float) -> None:
        """The period starting at ``t_ns`` is being stepped at ``wall``."""
        self.periods += 1
        if self.lockstep or self.last_command_ns >= t_ns:
            return
        self.late_periods += 1
        self._late[t_ns] = wall
        if len(self._late) > LATE_MEMORY:
            del self._late[next(iter(self._late))]
            self.missed += 1

    def missed_commands(self, t_ns: int) -> int:
        """Periods whose command never came, as of simulated time ``t_ns``."""
        due = t_ns - MISSED_AFTER_S * 1e9
        return self.missed + sum(1 for start in self._late if start <= due)

    def diagnostics(self, t_ns: int, wall: float, name: str) -> DiagnosticArray:
        """The running totals as a DiagnosticArray stamped ``t_ns``."""
        wall_s = wall - self.wall0 if self.wall0 is not None else 0.0
        sim_s = (t_ns - self.sim0_ns) / 1e9
        values = {'lockstep': self.lockstep, 'periods': self.periods,
                  'late_commands': self.late_commands,
                  'missed_commands': self.missed_commands(t_ns),
                  'worst_lateness_ms': round(self.worst_lateness_s * 1e3, 3),
                  'sim_time_s': round(sim_s, 6), 'wall_time_s': round(wall_s, 6),
                  'clock_rate': round(sim_s / wall_s, 6) if wall_s > 0 else 0.0}
        array = DiagnosticArray()
        array.header.stamp = time_msg(t_ns)
        array.status.append(DiagnosticStatus(
            level=DiagnosticStatus.WARN if self.late_periods else DiagnosticStatus.OK,
            name='sim', hardware_id=name,
            message=f'{self.late_periods} late periods' if self.late_periods else 'ok',
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
        return array


NODE_CLASS = SimNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_sim_node``."""
    return run_node(SimNode, __doc__.splitlines()[0], argv, prog='quad_sim_node')


if __name__ == '__main__':
    raise SystemExit(main())

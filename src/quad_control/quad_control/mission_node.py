"""Mission node: arms, asks the planner for a path, takes off, follows it, lands, disarms.

It runs ``quad_control.mission.Mission`` every ``setpoint_period_s`` of simulated time (16
ms, ``quad_common.rates.SETPOINT_PERIOD_S``, near FCND's 20 ms trajectory rate and a multiple of
the odometry's period; 0: at every odometry), at the first ``odom`` message
(nav_msgs/Odometry) at or after each multiple of it, with that message's time, and publishes,
stamped with it, the ``setpoint`` for the controller (trajectory_msgs/MultiDOFJointTrajectory,
idle when no point; see ``quad_control.conversions``) holding until the next multiple, which
the controller follows moving on with its velocity and acceleration: so the controller pairs
each estimate with the setpoint that covers its time. The odometry between steps is taken
raw and not decoded (it comes at 125 Hz). It publishes
``goal_pose`` (geometry_msgs/PoseStamped, transient local) when it enters PLANNING,
``mission/state`` (std_msgs/String, transient local) on every change, and calls the vehicle's
``arm`` service (std_srvs/SetBool) to arm and disarm. Plans arrive on ``plan`` (nav_msgs/Path,
transient local): the first starts the takeoff, later ones are joined mid-flight, an empty one
makes the vehicle hold (and land if no plan follows within ``mission.plan_timeout_s``).

Lockstep (``lockstep: true``, in a lockstep graph): while the ``arm`` service has not
answered, or the planner has not answered the goal, the setpoint for the current odometry is
withheld, so the controller and a lockstep simulator wait; the answer is applied at that same
time and the setpoint published. Arming and the first plan then happen at the same simulated
time on every run, however long they take in wall time.

The mission starts at the first odometry when ``goal`` (E, N, U [m]) is set, or on a pose
received on ``mission/goal``. With ``exit_on_complete`` the node exits when the mission has
ended: 0 after a landing at the goal, 3 (mission failed) otherwise. Bad input (NaN in the
odometry, a malformed plan, a goal outside ``goal_bounds``) is logged and changes nothing:
the vehicle holds.

Failsafes (``quad_control.mission``): each step passes the odometry's horizontal position
sigma (the larger of its east and north variances' roots) as ``eph_m``; a planner whose
``plan`` publisher loses its liveliness (``PLAN_QOS``: a lease of 2 s; a SIGKILLed process says
nothing) is a lost planner, one that is alive again is back; the geofence is
``goal_bounds`` (the map) with ``ceiling_m``; a ``controller/diagnostics`` status
``controller`` at WARN (the controller acting on a stale estimate: the graph fell behind) is an
overload (hold, then land after ``mission.overload_timeout_s``), one back at OK its end; the
arrival of each ``scan/points`` cloud (sensor_msgs/PointCloud2, taken raw: only its stamp is
read) is a scan of the lidar, whose silence for ``mission.lidar_timeout_s`` of simulated time
(stamps, never the wall clock: a lockstep flight stays deterministic) holds, then lands;
``ekf/diagnostics`` (status ``ekf``) gives the last GPS fix the estimator fused (its stamp
minus ``gps_age_s``), whose silence for ``mission.gps_timeout_s`` holds at that fix, then
lands.
Every event of the mission (transitions, holds, failsafe actions, whose text starts with
``failsafe:``) also goes out on ``mission/events`` (std_msgs/String, the whole history for
late joiners), so the bag shows what it did and why.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message
from rclpy.task import Future
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from std_srvs.srv import SetBool
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quad_common.rates import SETPOINT_PERIOD_S
from quad_common.ros.cdr import decode_stamp
from quad_common.ros.conversions import (
    all_finite,
    decode_odometry,
    has_estimate,
    odometry_arrays,
    path_points,
    pose_point,
    pose_stamped_msg,
    time_ns,
)
from quad_common.ros.intra import StreamPublisher, current_bus, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import (
    HISTORY_QOS,
    LATCHED_QOS,
    PLAN_WATCH_QOS,
    SENSOR_QOS,
)
from quad_common.rotations import euler_zyx_from_quat
from quad_control.conversions import setpoint_cdr
from quad_control.mission import Geofence, Mission, MissionConfig, MissionState

WARN_PERIOD_S = 1.0
NS_PER_S = 1_000_000_000
#: Exit code of a mission that ended without landing at its goal (the `quad` convention).
EXIT_MISSION_FAILED = 3


class MissionNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'mission')
        super().__init__(**kwargs)
        goal = self.declare_parameter('goal', Parameter.Type.DOUBLE_ARRAY, ParameterDescriptor(
            description='goal E, N, U [m; map]: the mission starts at the first odometry '
                        '(empty: wait for mission/goal)')).value
        bounds = self.declare_parameter('goal_bounds', Parameter.Type.DOUBLE_ARRAY,
                                        ParameterDescriptor(
            description='accepted goals: [e_min, e_max, n_min, n_max] [m] (empty: any)')
        ).value
        self.exit_on_complete = self.declare_parameter('exit_on_complete', False,
                                                       ParameterDescriptor(
            description='exit when the mission ends (0 landed at the goal, 3 failed)')).value
        self.lockstep = self.declare_parameter('lockstep', False, ParameterDescriptor(
            description='withhold the setpoint while the arm service or the planner has not '
                        'answered (lockstep graphs: deterministic timing)')).value
        period_s = float(self.declare_parameter('setpoint_period_s', SETPOINT_PERIOD_S,
                                                ParameterDescriptor(
            description='simulated time between mission steps and setpoints [s] (0: every '
                        'odometry)')).value)
        if not period_s >= 0:
            raise ValueError(f'setpoint_period_s must be >= 0, got {period_s}')
        self.period_ns = round(period_s * NS_PER_S)
        self.next_step_ns = -1  # the first odometry at or after this steps the mission
        ceiling = float(self.declare_parameter('ceiling_m', 120.0, ParameterDescriptor(
            description='geofence ceiling [m; map z] (120 m: the usual legal limit for small '
                        'drones)')).value)
        self.bounds = list(bounds or [])
        if self.bounds and len(self.bounds) != 4:
            raise ValueError(f'goal_bounds: expected 4 numbers, got {self.bounds}')
        fence = Geofence((self.bounds[0], self.bounds[1]), (self.bounds[2], self.bounds[3]),
                         ceiling) if self.bounds else Geofence(ceiling_m=ceiling)
        self.mission = Mission(declare_dataclass(self, 'mission', MissionConfig), fence)
        self.goal = None
        if goal:
            self.goal = self._checked_goal(np.asarray(goal, dtype=float))
            if self.goal is None:
                raise ValueError(f'goal {list(goal)}: not 3 finite numbers inside goal_bounds')
        self.finished = Future() if self.exit_on_complete else None
        self.t_ns = 0
        self.arm_pending = False
        self.arm_wanted: bool | None = None  # a request the service was not ready for
        self.plan_awaited = False  # the goal is out, no plan has answered yet
        self.held: tuple[int, dict] | None = None  # lockstep: the odometry withheld
        self.result: bool | None = None
        self.pub_setpoint = StreamPublisher(self, MultiDOFJointTrajectory, 'setpoint',
                                            SENSOR_QOS)
        self.last_setpoint: bytes | None = None
        self.pub_goal = self.create_publisher(PoseStamped, 'goal_pose', LATCHED_QOS)
        self.pub_state = self.create_publisher(String, 'mission/state', LATCHED_QOS)
        self.pub_events = self.create_publisher(String, 'mission/events', HISTORY_QOS)
        self.arm_client = self.create_client(SetBool, 'arm')
        # the plan first: a plan and an odometry ready together are taken in this order
        stream_subscription(self, Path, 'plan', self._on_plan_bytes, LATCHED_QOS)
        # the planner's liveliness: only its PLAN_QOS publisher matches this one (none on a
        # composed process's bus: there the planner cannot die alone)
        if current_bus() is None:
            self.create_subscription(
                Path, 'plan', lambda _: None, PLAN_WATCH_QOS, raw=True,
                event_callbacks=SubscriptionEventCallbacks(
                    liveliness=self._on_planner_liveliness))
        # the lidar's scans before the odometry too: only their stamps (the lidar failsafe)
        stream_subscription(self, PointCloud2, 'scan/points', self._on_scan, SENSOR_QOS)
        stream_subscription(self, Odometry, 'odom', self._on_odom, SENSOR_QOS)  # bytes
        # the estimator's word on its GPS (the GPS failsafe)
        self.create_subscription(DiagnosticArray, 'ekf/diagnostics', self._on_ekf_status,
                                 SENSOR_QOS)
        # the controller's word on the graph keeping up (the overload failsafe)
        self.create_subscription(DiagnosticArray, 'controller/diagnostics',
                                 self._on_controller_status, SENSOR_QOS)
        if self.lockstep:  # retries an arm request the service was not ready for
            self.create_timer(0.05, self._release)
        self.create_subscription(PoseStamped, 'mission/goal', self._on_goal, SENSOR_QOS)
        self.state = None
        self._publish_state(self.mission.state)

    # -- inputs ---------------------------------------------------------------------------------
    def _checked_goal(self, goal: np.ndarray) -> np.ndarray | None:
        if goal.shape != (3,) or not np.isfinite(goal).all():
            return None
        if self.bounds:
            e0, e1, n0, n1 = self.bounds
            if not (e0 <= goal[0] <= e1 and n0 <= goal[1] <= n1):
                return None
        return goal

    def _on_goal(self, msg: PoseStamped) -> None:
        goal = self._checked_goal(pose_point(msg))
        if goal is None:
            self.get_logger().error(f'goal {pose_point(msg).tolist()} rejected: not finite or '
                                    f'outside the map bounds {self.bounds}')
        elif self.mission.state is not MissionState.MANUAL:
            self.get_logger().warn(f'goal ignored: a mission is under way '
                                   f'({self.mission.state.value})')
        else:
            self.goal = goal
            self._log(self.mission.start(goal, self.t_ns / NS_PER_S))

    def _on_plan_bytes(self, data: bytes) -> None:
        try:
            msg = deserialize_message(data, Path)
        except RuntimeError as exc:  # rclpy: RMWError for malformed CDR
            self.get_logger().error(f'plan unreadable, ignored: {exc}')
            return
        self._on_plan(msg)

    def _on_plan(self, msg: Path) -> None:
        if msg.header.frame_id not in ('', 'map'):
            self.get_logger().error(f'plan in frame {msg.header.frame_id!r} ignored: expected '
                                    'map')
            return
        points = path_points(msg)
        if len(points) == 0:
            self.get_logger().warn('the planner sent an empty plan (no path): holding')
        self.plan_awaited = False
        self._log(self.mission.on_plan(points, self.t_ns / NS_PER_S))
        self._release()

    def _on_planner_liveliness(self, info: Any) -> None:
        """The plan's publishers alive (the DDS liveliness lease, PLAN_QOS): none left is a
        dead planner (the failsafe holds), one again is a planner back (or restarted)."""
        t_s = self.t_ns / NS_PER_S
        if info.alive_count == 0 and info.not_alive_count > 0:
            self._log(self.mission.on_planner_lost(t_s))
        elif info.alive_count > 0:
            self._log(self.mission.on_planner_back(t_s))

    def _on_controller_status(self, msg: DiagnosticArray) -> None:
        """A controller acting on a stale estimate (WARN) is an overloaded graph: the mission
        holds, then lands; back to OK, it resumes."""
        for status in msg.status:
            if status.name != 'controller':
                continue
            t_s = self.t_ns / NS_PER_S
            if status.level == DiagnosticStatus.WARN:
                self._log(self.mission.on_overloaded(t_s, status.message))
            elif status.level == DiagnosticStatus.OK:
                self._log(self.mission.on_overload_cleared(t_s))

    def _on_ekf_status(self, msg: DiagnosticArray) -> None:
        """The estimator's diagnostics: its stamp minus ``gps_age_s`` is the last GPS fix it
        fused (nothing while it has fused none)."""
        for status in msg.status:
            if status.name != 'ekf':
                continue
            age = next((kv.value for kv in status.values if kv.key == 'gps_age_s'), None)
            try:
                age_s = float(age)  # 'None' (no fix yet) and a missing key are no fix
            except (TypeError, ValueError):
                continue
            if math.isfinite(age_s) and age_s >= 0.0:
                self.mission.on_gps(time_ns(msg.header.stamp) / NS_PER_S - age_s)

    def _on_scan(self, data: bytes) -> None:
        """A lidar scan: its stamp is the lidar alive at that simulated time."""
        try:
            t_ns = decode_stamp(data)
        except ValueError as exc:
            self.get_logger().warn(f'scan ignored: {exc}', throttle_duration_sec=WARN_PERIOD_S)
            return
        self._log(self.mission.on_scan(t_ns / NS_PER_S))

    def _on_odom(self, data: bytes) -> None:
        try:
            t_ns = decode_stamp(data)
            # between steps only the time: the rest is decoded one message in ten
            msg = decode_odometry(data) if t_ns >= self.next_step_ns else None
        except ValueError as exc:
            self.get_logger().warn(f'odometry ignored: {exc}',
                                   throttle_duration_sec=WARN_PERIOD_S)
            return
        if msg is None:
            if t_ns == self.t_ns and self.last_setpoint is not None and self.held is None:
                # the odometry again (the simulator's heartbeat: time stands still), so the
                # setpoint again, for a controller that (re)started after it went out
                self.pub_setpoint.publish(self.last_setpoint)
            self.t_ns = max(self.t_ns, t_ns)
            return
        if not has_estimate(msg):  # an estimator still initializing: nothing to act on
            self.t_ns = max(self.t_ns, t_ns)
            return
        state = odometry_arrays(msg)
        if not all_finite(state['p_W'], state['v_W'], state['q_WB']):
            self.get_logger().warn(f'odometry at {t_ns / NS_PER_S:.3f} s has non-finite '
                                   'values: ignored', throttle_duration_sec=WARN_PERIOD_S)
            return
        self.t_ns = max(self.t_ns, t_ns)
        self.next_step_ns = t_ns + (self._hold_ns(t_ns) or 1)
        if self.goal is not None and self.mission.state is MissionState.MANUAL and \
                self.result is None:
            self._log(self.mission.start(self.goal, t_ns / NS_PER_S))
        self._step(t_ns, state)

    def _waiting(self) -> bool:
        return self.arm_pending or self.arm_wanted is not None or self.plan_awaited

    def _release(self) -> None:
        """Lockstep: an answer came (or the arm service appeared): step the withheld
        odometry again at its own time."""
        if self.arm_wanted is not None and not self.arm_pending:
            self._request_arm(self.arm_wanted)
        if self.held is not None and not self._waiting():
            (t_ns, state), self.held = self.held, None
            self._step(t_ns, state)

    def _step(self, t_ns: int, state: dict) -> None:
        t_s = t_ns / NS_PER_S
        yaw = euler_zyx_from_quat(state['q_WB'])[2]
        cov = state['pose_cov']
        eph = math.sqrt(max(cov[0, 0], cov[1, 1], 0.0))
        epv = math.sqrt(max(cov[2, 2], 0.0))
        try:
            out = self.mission.step(t_s, state['p_W'], state['v_W'], yaw, eph, epv)
        except ValueError as exc:
            self.get_logger().warn(f'mission step failed: {exc}',
                                   throttle_duration_sec=WARN_PERIOD_S)
            return
        self._log(out.event)
        if out.goal_request is not None:
            self.plan_awaited = self.lockstep
            self.pub_goal.publish(pose_stamped_msg(t_ns, out.goal_request))
        if out.arm_request is not None:
            self._request_arm(out.arm_request)
        self._publish_state(out.state)
        if self.lockstep and self._waiting():
            self.held = (t_ns, state)  # published once the answer is in
        else:
            self.last_setpoint = setpoint_cdr(t_ns, out.setpoint, hold_ns=self._hold_ns(t_ns))
            self.pub_setpoint.publish(self.last_setpoint)
        if out.success is not None:
            self._finish(out.success)

    def _hold_ns(self, t_ns: int) -> int:
        """How long the setpoint of ``t_ns`` holds: until the next step's multiple (0: the
        mission steps at every odometry)."""
        return (t_ns // self.period_ns + 1) * self.period_ns - t_ns if self.period_ns else 0

    # -- outputs --------------------------------------------------------------------------------
    def _request_arm(self, arm: bool) -> None:
        if self.arm_pending:
            return
        if not self.arm_client.service_is_ready():
            self.get_logger().warn('the arm service is not available yet',
                                   throttle_duration_sec=WARN_PERIOD_S)
            if self.lockstep:
                self.arm_wanted = arm  # asked again as soon as it is
            return
        self.arm_wanted = None
        self.arm_pending = True
        future = self.arm_client.call_async(SetBool.Request(data=arm))
        future.add_done_callback(lambda f, a=arm: self._on_arm_reply(f, a))

    def _on_arm_reply(self, future: Future, arm: bool) -> None:
        self.arm_pending = False
        reply = future.result()
        if reply is None or not reply.success:
            self.get_logger().warn(f'{"arming" if arm else "disarming"} refused: '
                                   f'{getattr(reply, "message", "no reply")}')
        else:
            self.mission.on_armed(arm, self.t_ns / NS_PER_S)
        self._release()

    def _publish_state(self, state: MissionState) -> None:
        if state is not self.state:
            self.state = state
            self.pub_state.publish(String(data=state.value))

    def _log(self, event: str) -> None:
        if event:
            for part in event.split('; '):
                if part.startswith('failsafe:'):
                    self.get_logger().warn(part)
                else:
                    self.get_logger().info(part)
                self.pub_events.publish(String(data=part))

    def _finish(self, success: bool) -> None:
        self.result = success
        self.get_logger().info(f'mission {"succeeded" if success else "failed"} at '
                               f'{self.t_ns / NS_PER_S:.2f} s')
        self.exit_code = 0 if success else EXIT_MISSION_FAILED
        if self.finished is not None and not self.finished.done():
            self.finished.set_result(self.exit_code)


NODE_CLASS = MissionNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_mission``."""
    return run_node(MissionNode, __doc__.splitlines()[0], argv, prog='quad_mission')


if __name__ == '__main__':
    raise SystemExit(main())

"""Planner node: plans on a goal, repairs on discovered obstacles, republishes nav_msgs/Path.

The planner's map is the world file minus ``hidden_ids`` (the buildings the vehicle does not
know about); ``quad_planning.planner.CityPlanner`` plans on it with ``algorithm`` (D* Lite or
A*) in ``mode``. On ``goal_pose`` (geometry_msgs/PoseStamped) it plans from the vehicle's
position (the latest ``odom``) and publishes ``plan`` (nav_msgs/Path in ``map``, transient
local: the pruned waypoints, the first at the vehicle, the last at the goal; a start or goal
below ``altitude_m``, such as the vehicle on the ground, is planned at that altitude). Each
``obstacles/detected`` cloud (centres of newly found occupied voxels) is added to the map; only
when a new cell touches the rest of the path being flown (the pruned legs from the vehicle on,
within one cell of them, so a blocked diagonal counts) does it plan again from the vehicle's
position, D* Lite repairing its search, A* starting over, and publish the new plan. Every
search and repair is reported on ``planner/stats`` (diagnostic_msgs/DiagnosticArray, one
status named ``planner`` whose values
are algorithm, mode, event, status, expansions, allocations, time_ms, cost, length_m,
waypoints, changed_cells, replans) and logged. Each callback runs at most one search, so the
executor is never held for longer than that.

Bad input: a goal outside the map or inside a building (or its margin) is refused with an
error log and a stats status ``rejected``, and an empty plan is published (no poses: the mission
holds and gives up); no path likewise (status ``no_path``). A vehicle that drifted into the
inflated margin plans from the nearest free cell (status ``start_moved``, a warning). NaN in a
message, odometry or detections in another frame than ``map`` and a point cloud that cannot be
read are ignored with a throttled warning (in lockstep such a detection is still answered, as
one with no points).

Lockstep (``lockstep: true``, in a lockstep graph): a goal or detection stamped t is handled
once odometry stamped t or later has arrived (so the plan starts where the vehicle was at t,
whatever the arrival order; a detection before any goal needs no position and is handled at
once; one that waited 2 s of wall time for that odometry, lost before this node matched, is
handled with the latest, with a warning), and after each detection the node reports t on
``lockstep/planner`` (rosgraph_msgs/Clock): "a plan, or no replan needed" (a repeated
detection, already handled, is only answered again). The scan node
withholds its own report until then (``lockstep_wait_for``), so simulated time does not move
while the planner works: its latency shows as wall time, not as a different flight.
"""
from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from quad_common.ros.cdr import clock_cdr
from quad_common.ros.conversions import (
    all_finite,
    cloud_points,
    decode_odometry,
    has_estimate,
    path_msg,
    pose_point,
    time_msg,
    time_ns,
)
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.qos import HISTORY_QOS, LATCHED_QOS, PLAN_QOS, SENSOR_QOS
from quad_common.world_io import load_world
from quad_planning.grid import GridConfig
from quad_planning.planner import CityPlanner, PlannerConfig, PlanningError, PlanResult

WARN_PERIOD_S = 1.0
#: Lockstep: longest wall time an input waits for the odometry of its time [s].
STALE_S = 2.0
NS_PER_S = 1_000_000_000
#: Statuses in planner/stats and their diagnostic levels.
LEVELS = {'ok': DiagnosticStatus.OK, 'start_moved': DiagnosticStatus.WARN,
          'rejected': DiagnosticStatus.ERROR, 'no_path': DiagnosticStatus.ERROR}


class PlannerNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'planner')
        super().__init__(**kwargs)
        grid_defaults = GridConfig()

        def param(name: str, default: Any, description: str) -> Any:
            return self.declare_parameter(name, default, ParameterDescriptor(
                description=description)).value

        world_file = param('world_file', '', 'the map: a colliders.csv path or a name in '
                                              'config/worlds/ (default default_city)')
        hidden = self.declare_parameter('hidden_ids', Parameter.Type.INTEGER_ARRAY,
                                        ParameterDescriptor(
            description='ids of buildings missing from the planner\'s map')).value or []
        config = PlannerConfig(
            algorithm=param('algorithm', 'dstar_lite', 'dstar_lite or astar'),
            mode=param('mode', 'grid2d', 'grid2d, grid3d, prm or medial'),
            grid=GridConfig(
                resolution_m=float(param('resolution_m', grid_defaults.resolution_m,
                                         'grid cell size [m]')),
                margin_m=float(param('margin_m', grid_defaults.margin_m,
                                     'safety distance around buildings [m]')),
                altitude_m=float(param('altitude_m', grid_defaults.altitude_m,
                                       'flight altitude of the planar modes [m]')),
                ceiling_m=float(param('ceiling_m', grid_defaults.ceiling_m,
                                      'top of the 3D grid [m]'))),
            seed=int(param('seed', 0, 'roadmap sampling seed')))
        self.lockstep = bool(param('lockstep', False, 'handle goals and detections stamped t '
                                                      'with the odometry of t, and report '
                                                      'each detection on lockstep/planner'))
        world = load_world(world_file)
        unknown = sorted(set(hidden) - {int(i) for i in world.ids})
        if unknown:
            raise ValueError(f'hidden_ids: no building with id {unknown[0]} in the map')
        self.planner = CityPlanner(world.without(list(hidden)) if hidden else world, config)
        self.config = config
        self.position: np.ndarray | None = None
        self.pending_goal: np.ndarray | None = None
        self.goal: np.ndarray | None = None
        self.result: PlanResult | None = None
        self.path_cells: np.ndarray | None = None
        self.flown = np.zeros((0, 3))
        self.replans = 0
        self.t_ns = -1  # stamp of the latest odometry
        self.waiting: list[tuple[int, str, Any]] = []  # lockstep: (stamp, kind, data) ahead
        self.answered_ns = -1  # lockstep: the latest detection answered
        # the whole history for a late joiner (the recorder): every plan, every report
        # (serialized, and in a composed process straight to the mission: a plan reaches it
        # before this node's lockstep answer reaches the simulator)
        self.pub_plan = StreamPublisher(self, Path, 'plan', PLAN_QOS)  # with a liveliness lease
        self.pub_stats = self.create_publisher(DiagnosticArray, 'planner/stats', HISTORY_QOS)
        self.create_subscription(PoseStamped, 'goal_pose', self._on_goal, LATCHED_QOS)
        stream_subscription(self, Odometry, 'odom', self._on_odom, SENSOR_QOS)  # bytes
        # any publisher (volatile), and the history of one that keeps it (the scan): a planner
        # restarted after a crash learns every obstacle found; a detection heard on both is
        # handled once (by its stamp and points)
        self.detections_seen: set[tuple[int, int]] = set()
        for qos in (SENSOR_QOS, HISTORY_QOS):
            self.create_subscription(PointCloud2, 'obstacles/detected', self._on_detected, qos)
        self.pub_ack = StreamPublisher(self, Clock, 'lockstep/planner', SENSOR_QOS) \
            if self.lockstep else None
        self._waiting_since: tuple[tuple[int, str], float] | None = None
        if self.lockstep:
            self.create_timer(STALE_S / 4, self._check_stale)
        self.get_logger().info(
            f'{config.algorithm} in {config.mode} on {len(self.planner.world)} buildings '
            f'({len(hidden)} hidden), map built in {self.planner.build_time_s:.2f} s')

    # -- inputs ---------------------------------------------------------------------------------
    def _warn(self, text: str) -> None:
        self.get_logger().warn(text, throttle_duration_sec=WARN_PERIOD_S)

    def _on_odom(self, data: bytes) -> None:
        # 125 Hz: taken raw, decoded without a message object (quad_common.ros.cdr)
        try:
            msg = decode_odometry(data)
        except ValueError as exc:
            self._warn(f'odometry ignored: {exc}')
            return
        if not has_estimate(msg):  # an estimator still initializing: no position yet
            return
        if msg.frame_id not in ('', 'map'):
            self._warn(f'odometry in frame {msg.frame_id!r} ignored, expected map')
            return
        p = np.array(msg.position)
        if not all_finite(p):
            self._warn('odometry with non-finite position ignored')
            return
        self.position = p
        self.t_ns = max(self.t_ns, msg.stamp_ns)
        if self.pending_goal is not None:  # a goal that came before the first odometry
            goal, self.pending_goal = self.pending_goal, None
            self._plan(goal)
        self._handle_waiting()

    def _stamp_ns(self, msg: Any, what: str) -> int | None:
        """A typed message's stamp [ns], or None (warned) when it is no time (nanoseconds
        not below a second: answered, it could not be stamped)."""
        if msg.header.stamp.nanosec >= NS_PER_S:
            self._warn(f'{what} ignored: a stamp of {msg.header.stamp.nanosec} nanoseconds')
            return None
        return time_ns(msg.header.stamp)

    def _on_goal(self, msg: PoseStamped) -> None:
        goal = pose_point(msg)
        stamp = self._stamp_ns(msg, 'goal')
        if stamp is None:
            return
        if msg.header.frame_id not in ('', 'map'):
            self._report('plan', 'rejected', f'goal in frame {msg.header.frame_id!r}, '
                                             'expected map')
            return
        if self.lockstep:
            self._wait(stamp, 'goal', goal)
        elif self.position is None:
            self.pending_goal = goal
            self.get_logger().info('goal received; planning at the first odometry')
        else:
            self._plan(goal)

    def _on_detected(self, msg: PointCloud2) -> None:
        stamp = self._stamp_ns(msg, 'detections')
        if stamp is None:
            return
        try:
            if msg.header.frame_id not in ('', 'map'):
                raise ValueError(f'in frame {msg.header.frame_id!r}, expected map')
            points = cloud_points(msg)
        except ValueError as exc:  # answered as no detection: lockstep must not wait on it
            self._warn(f'detections ignored: {exc}')
            points = np.zeros((0, 3))
        points = points[np.isfinite(points).all(axis=1)]
        if self.lockstep:
            if stamp <= self.answered_ns or any(w[:2] == (stamp, 'detected')
                                                for w in self.waiting):
                if stamp <= self.answered_ns:  # a repeat of one answered: answer again
                    self.pub_ack.publish(clock_cdr(self.answered_ns))
                return
            self._wait(stamp, 'detected', points)
        elif len(points):
            key = (time_ns(msg.header.stamp), hash(points.tobytes()))
            if key not in self.detections_seen:  # not the same message from the history
                self.detections_seen.add(key)
                self._detected(points)

    def _check_stale(self) -> None:
        """Lockstep: an input that waited ``STALE_S`` of wall time for its odometry is handled
        with the latest one (a warning: the run may then differ from one without the loss)."""
        if not self.waiting:
            self._waiting_since = None
            return
        now = time.monotonic()
        head = self.waiting[0][:2]
        if self._waiting_since is None or self._waiting_since[0] != head:
            self._waiting_since = (head, now)
        elif now - self._waiting_since[1] >= STALE_S and self.position is not None:
            self.get_logger().warn(
                f'{head[1]} at {head[0] / NS_PER_S:.3f} s waited {STALE_S:g} s for odometry of '
                f'its time (the latest is {self.t_ns / NS_PER_S:.3f} s): using the latest')
            self._waiting_since = None
            self._handle_waiting(stale=True)

    def _wait(self, stamp: int, kind: str, data: Any) -> None:
        """Lockstep: handle an input stamped ``stamp`` once the odometry has caught up."""
        self.waiting.append((stamp, kind, data))
        self.waiting.sort(key=lambda item: item[0])  # stable: one topic keeps its order
        self._handle_waiting()

    def _handle_waiting(self, stale: bool = False) -> None:
        # a detection with no plan to repair needs no position: handled at once (an estimator
        # still starting up publishes no odometry yet); ``stale``: the odometry of its time
        # never came (lost before this node matched), so the latest position is used
        if self.position is None and self.result is None and any(
                kind == 'detected' for _, kind, _ in self.waiting):
            # no odometry and no plan yet, a goal waiting for one (a planner restarted in
            # flight: the simulator waits for these answers before it sends odometry again):
            # the detections go into the map now and are answered; the goal is planned with
            # them at the first odometry
            for item in [w for w in self.waiting if w[1] == 'detected']:
                self.waiting.remove(item)
                stamp, _, data = item
                if len(data):
                    self.planner.add_points(data)
                self.answered_ns = max(self.answered_ns, stamp)
                self.pub_ack.publish(clock_cdr(stamp))
        while self.waiting and (stale or self.waiting[0][0] <= self.t_ns or (
                self.waiting[0][1] == 'detected' and self.goal is None)):
            if stale and self.position is None:
                return
            stale = False
            stamp, kind, data = self.waiting.pop(0)
            if kind == 'goal':
                self._plan(data)
                continue
            if len(data):
                self._detected(data)
            self.answered_ns = max(self.answered_ns, stamp)
            self.pub_ack.publish(clock_cdr(stamp))  # answered, replan or not

    def _detected(self, points: np.ndarray) -> None:
        changed = self.planner.add_points(points)
        if self.goal is None or self.result is None or not self.result.found:
            return
        if self._touches_path(points, changed):
            self.replans += 1
            self._replan()

    # -- planning -------------------------------------------------------------------------------
    def _level(self, point: np.ndarray) -> np.ndarray:
        """A point below the flight altitude (the vehicle on the ground, a goal on it) is
        planned at the altitude above it (the planar modes do so anyway)."""
        point = np.array(point, dtype=float)
        point[2] = max(point[2], self.config.grid.altitude_m)
        return point

    def _start(self) -> tuple[np.ndarray, str]:
        """The vehicle's position, or the nearest free cell when it is in the margin."""
        position = self._level(self.position)
        try:
            return self.planner.check_point(position, 'start'), 'ok'
        except PlanningError as exc:
            if 'outside' in str(exc) or self.planner.grid is None:
                raise
            moved = self.planner.nearest_free(position)
            self._warn(f'{exc}: planning from the nearest free cell {np.round(moved, 2)}')
            return moved, 'start_moved'

    def _plan(self, goal: np.ndarray) -> None:
        try:
            start, status = self._start()
            result = self.planner.plan(start, self._level(goal))
        except PlanningError as exc:
            self.goal = self.result = None
            self._publish_path(np.zeros((0, 3)))
            self._report('plan', 'rejected', str(exc))
            return
        self.goal = goal
        self._publish(result, 'plan', status)

    def _replan(self) -> None:
        event = 'repair' if self.config.algorithm == 'dstar_lite' and \
            self.planner.grid is not None else 'replan'
        try:
            start, status = self._start()
            result = self.planner.replan(start)
        except PlanningError as exc:
            self._publish_path(np.zeros((0, 3)))
            self._report(event, 'rejected', str(exc))
            return
        self._publish(result, event, status)

    def _publish(self, result: PlanResult, event: str, status: str) -> None:
        self.result = result
        if not result.found:
            self.path_cells = None
            self._publish_path(np.zeros((0, 3)))
            self._report(event, 'no_path', result.reason or 'no path', result)
            return
        # what the vehicle flies: the pruned legs (a shortcut leaves the search's cells), a
        # point every half cell, and their cells
        grid = self.planner.grid
        step = 0.5 * (float(grid.cell_size.min()) if grid is not None
                      else self.config.grid.resolution_m)
        self.flown = _densify(result.waypoints, step)
        self.path_cells = (np.floor((self.flown[:, :grid.ndim] - grid.origin)
                                    / grid.cell_size).astype(np.int64)
                           if grid is not None else None)  # world_to_cell, vectorized
        self._publish_path(result.waypoints)
        self._report(event, status, '', result)

    def _touches_path(self, points: np.ndarray, changed: np.ndarray) -> bool:
        """Whether new obstacles touch the rest of the current path (see the docstring)."""
        rest = self._remaining(self.flown)
        if self.path_cells is not None:
            if not len(changed):
                return False
            cells = self.path_cells[len(self.flown) - len(rest):]
            gap = np.abs(changed[:, None, :] - cells[None, :, :]).max(axis=2)
            return bool((gap <= 1).any())
        # roadmaps: any new point closer to the rest of the path than the margin
        return bool((_distance_to_polyline(points, rest)
                     < self.config.grid.margin_m + self.config.grid.resolution_m).any())

    def _remaining(self, path: np.ndarray) -> np.ndarray:
        """The path from its point nearest to the vehicle on."""
        if self.position is None or len(path) < 2:
            return path
        nearest = int(np.argmin(np.linalg.norm(path - self.position, axis=1)))
        return path[nearest:]

    # -- outputs --------------------------------------------------------------------------------
    def _publish_path(self, waypoints: np.ndarray) -> None:
        self.pub_plan.publish(serialize_message(path_msg(max(self.t_ns, 0), waypoints)))

    def _report(self, event: str, status: str, reason: str,
                result: PlanResult | None = None) -> None:
        values = {'algorithm': self.config.algorithm, 'mode': self.config.mode,
                  'event': event, 'status': status, 'replans': self.replans}
        if result is not None:
            values.update({
                'expansions': result.expansions, 'allocations': result.allocations,
                'time_ms': round(result.total_time_s * 1e3, 3),
                'cost': round(result.cost_m, 3) if math.isfinite(result.cost_m) else 'inf',
                'length_m': round(result.length_m, 3), 'waypoints': len(result.waypoints),
                'changed_cells': result.changed_cells})
        message = reason or f'{event}: {values.get("waypoints", 0)} waypoints, ' \
                            f'{values.get("length_m", 0)} m in {values.get("time_ms", 0)} ms'
        array = DiagnosticArray()
        array.header.stamp = time_msg(max(self.t_ns, 0))
        array.status.append(DiagnosticStatus(
            level=LEVELS[status], name='planner', message=message, hardware_id='',
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()]))
        self.pub_stats.publish(array)
        log = self.get_logger()
        text = f'{event} ({status}): {message}'
        if status == 'ok':
            log.info(text)
        elif status == 'start_moved':
            log.warn(text)
        else:
            log.error(text)


def _densify(points: np.ndarray, step: float) -> np.ndarray:
    """A polyline (N, 3) with a point at least every ``step`` [m] along each leg."""
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(points) < 2:
        return points
    legs = [np.linspace(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1))[:-1]
            for a, b in zip(points[:-1], points[1:], strict=True)]
    return np.vstack([*legs, points[-1:]])


def _distance_to_polyline(points: np.ndarray, polyline: np.ndarray) -> np.ndarray:
    """Horizontal distance of each point to a polyline (N, 3) [m]."""
    if len(polyline) < 2:
        return np.linalg.norm(points[:, :2] - polyline[:1, :2], axis=1)
    a, b = polyline[:-1, None, :2], polyline[1:, None, :2]
    p = points[None, :, :2]
    ab = b - a
    t = np.clip(((p - a) * ab).sum(axis=2) / np.maximum((ab * ab).sum(axis=2), 1e-12), 0, 1)
    return np.linalg.norm(a + t[..., None] * ab - p, axis=2).min(axis=0)


NODE_CLASS = PlannerNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_planner``."""
    return run_node(PlannerNode, __doc__.splitlines()[0], argv, prog='quad_planner')


if __name__ == '__main__':
    raise SystemExit(main())

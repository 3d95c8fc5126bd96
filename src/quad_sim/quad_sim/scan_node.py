"""Scan node: the lidar window around the vehicle, ray cast against the true city.

At ``lidar.rate_hz`` of simulated time it casts the scan from the ground-truth pose (a scan
due between two ground truths, every ``ground_truth_period_s``, from the earlier one, at its
time: ``quad_common.rates.next_on_grid``) and
publishes the hits on ``scan/points`` (PointCloud2 in ``map``) and, on ``obstacles/detected``,
the centres of occupied voxels never reported before (each once; only when there are new
ones). The voxels line up with the planner's grid: same world, ``cell_resolution_m`` and origin
(quad_common.world.grid_origin), ``cell_vertical_m`` from the ground. With ``lockstep_report``
it reports on ``lockstep/scan`` the time up to which it has nothing left to do: after the
scan of time t, the instant before its next scan (t + 1 / rate_hz), so a lockstep simulator
waits for it only at scan times (a report per scan, not per ground-truth message; a repeated
ground truth, the simulator's heartbeat, is answered with the report again). With
``lockstep_wait_for`` (node names) the report for a scan that found something waits until
each of those nodes has reported that time on
``lockstep/<name>`` (the planner: "replanned, or no replan needed"), so the simulator waits
for them too. While it waits it publishes that scan's detections again every
``HOLD_REPEAT_S`` of wall time, for a node that joined after they were sent (or whose answer
was lost); the listed nodes answer a repeat without handling it again.

Detections are kept for late joiners (transient local, the last 1000 messages), so a planner
restarted after a crash learns every obstacle found before. With ``faults`` (quad_sim.faults
specs; only ``lidar-blackout`` acts here) a blacked-out lidar delivers nothing: no
``scan/points`` (the mission notices the silence, an empty cloud would be open sky), no
detections, while the lockstep reports go on so that time does; its start and end go out on
``faults``. A ground truth that cannot be scanned (NaN, a bad quaternion) gives an empty cloud.
"""
from __future__ import annotations

from typing import Any

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from quad_common.rates import NAV_PERIOD_S, next_on_grid, period_ns
from quad_common.ros.cdr import clock_cdr, decode_stamp
from quad_common.ros.conversions import (
    cloud_msg,
    odometry_arrays,
)
from quad_common.ros.intra import StreamPublisher, stream_subscription
from quad_common.ros.node_main import run_node
from quad_common.ros.params import declare_dataclass
from quad_common.ros.qos import HISTORY_QOS, SENSOR_QOS
from quad_common.world import grid_origin
from quad_sim.conversions import fault_status_msgs
from quad_sim.faults import FaultSchedule, FaultSpecError, parse_faults
from quad_sim.lidar import CellMemory, Lidar, LidarConfig
from quad_sim.sim_node import load_world

NS_PER_S = 1_000_000_000
#: Wall period of the repeated detections while the lockstep waits for an answer [s].
HOLD_REPEAT_S = 0.5


class ScanNode(Node):
    """See the module docstring."""

    def __init__(self, **kwargs: Any) -> None:
        kwargs.setdefault('node_name', 'scan')
        super().__init__(**kwargs)
        world_file = self.declare_parameter('world_file', '', ParameterDescriptor(
            description='true world (as the sim node\'s)')).value
        resolution = self.declare_parameter('cell_resolution_m', 1.0, ParameterDescriptor(
            description='horizontal cell size of the planner\'s grid [m]')).value
        vertical = self.declare_parameter('cell_vertical_m', 1.0, ParameterDescriptor(
            description='vertical cell size [m]: detections are voxel centres, so a 2D planner '
                        'can still tell a low roof from a wall')).value
        self.report = self.declare_parameter('lockstep_report', False, ParameterDescriptor(
            description='report processed time on lockstep/scan')).value
        wait_for = self.declare_parameter(
            'lockstep_wait_for', Parameter.Type.STRING_ARRAY, ParameterDescriptor(
                description='nodes whose lockstep/<name> report a scan with detections waits '
                            'for')).value or []
        specs = self.declare_parameter('faults', Parameter.Type.STRING_ARRAY,
                                       ParameterDescriptor(
            description='faults to inject, KIND@T[:DURATION] each (quad_sim.faults); only '
                        'lidar-blackout acts here')).value or []
        try:
            self.faults = FaultSchedule(parse_faults(specs), ('lidar-blackout',))
        except FaultSpecError as exc:
            raise ValueError(f'scan: {exc}') from exc
        config = declare_dataclass(self, 'lidar', LidarConfig)
        self.truth_period_ns = period_ns(float(self.declare_parameter(
            'ground_truth_period_s', NAV_PERIOD_S, ParameterDescriptor(
                description='the simulator\'s ground_truth_period_s [s]: a scan due between '
                            'two ground truths is cast from the earlier one, at its time (0: '
                            'every control period)')).value), 'scan: ground_truth_period_s')
        if not resolution > 0 or not vertical > 0:
            raise ValueError('scan: cell_resolution_m and cell_vertical_m must be > 0')
        world = load_world(world_file)
        self.lidar = Lidar(world, config)
        origin = grid_origin(world, resolution)
        self.memory = CellMemory([*origin, 0.0], resolution, vertical)
        self.period_ns = round(NS_PER_S / config.rate_hz)
        self.next_ns = 0
        # bytes, on the bus of a composed process: the mission takes the scans' arrival in
        # publish order with the rest of the lockstep
        self.pub_points = StreamPublisher(self, PointCloud2, 'scan/points', SENSOR_QOS)
        self.pub_new = self.create_publisher(PointCloud2, 'obstacles/detected', HISTORY_QOS)
        self.pub_faults = self.create_publisher(DiagnosticArray, 'faults', HISTORY_QOS)
        self.pub_ack = StreamPublisher(self, Clock, 'lockstep/scan', SENSOR_QOS)
        # raw: only the ground truth of scan times is deserialized (it comes at 125 Hz)
        stream_subscription(self, Odometry, 'ground_truth/odom', self._on_truth,
                            SENSOR_QOS)  # bytes
        self.scans = 0
        self.acks = {name: -1 for name in wait_for}
        for name in wait_for:
            stream_subscription(self, Clock, f'lockstep/{name}',
                                lambda data, n=name: self._on_ack(n, data), SENSOR_QOS)
        self.hold_ns = -1  # a detection's time the listed nodes have still to answer
        self.held: PointCloud2 | None = None  # those detections, repeated while waiting
        self.last_ns = -1  # the latest ground truth processed
        self.reported_ns = -1  # the latest report sent
        if wait_for:
            self.create_timer(HOLD_REPEAT_S, self._repeat)

    def _repeat(self) -> None:
        if self.hold_ns >= 0 and self.held is not None:
            self.pub_new.publish(self.held)

    def _on_ack(self, name: str, data: bytes) -> None:
        try:
            stamp = decode_stamp(data)
        except ValueError as exc:
            self.get_logger().warn(f'lockstep/{name} ignored: {exc}', throttle_duration_sec=1.0)
            return
        self.acks[name] = max(self.acks[name], stamp)
        self._report()

    def _report(self, again: bool = False) -> None:
        """Report the time up to which nothing is left to do, when it moved on (or ``again``)."""
        if self.hold_ns >= 0 and all(t >= self.hold_ns for t in self.acks.values()):
            self.hold_ns, self.held = -1, None
        if not self.report or self.hold_ns >= 0 or self.last_ns < 0:
            return
        done_ns = max(self.last_ns, self.next_ns - 1)  # the instant before the next scan
        if done_ns > self.reported_ns or again:
            self.reported_ns = done_ns
            self.pub_ack.publish(clock_cdr(done_ns))

    def _on_truth(self, data: bytes) -> None:
        try:
            t = decode_stamp(data)
        except ValueError as exc:
            self.get_logger().warn(f'ground truth ignored: {exc}', throttle_duration_sec=1.0)
            return
        repeated = t == self.last_ns
        if t >= self.next_ns:
            self.next_ns = next_on_grid(t, self.period_ns, self.truth_period_ns)
            self._scan(t, data)
        self.last_ns = max(self.last_ns, t)
        self._report(again=repeated)  # also after a scan that saw nothing: lockstep goes on

    def _scan(self, t: int, data: bytes) -> None:
        """The scan of time ``t``: its hits, and the cells never reported before; nothing in a
        blackout, no hits from a ground truth that cannot be scanned (NaN, a bad
        quaternion)."""
        try:
            state = odometry_arrays(data)
        except ValueError as exc:
            self.get_logger().warn(f'ground truth ignored: {exc}', throttle_duration_sec=1.0)
            return
        if self.faults and self._blackout(t):
            return  # a blacked-out lidar delivers no scan at all
        try:
            scan = self.lidar.scan(state['p_W'], state['q_WB'])
        except ValueError as exc:
            self.get_logger().warn(f'ground truth not scanned: {exc}', throttle_duration_sec=1.0)
            scan = None
        self.scans += 1
        if scan is None:
            self.pub_points.publish(serialize_message(cloud_msg(t, np.zeros((0, 3)))))
            return
        self.pub_points.publish(serialize_message(cloud_msg(t, scan.points_W)))
        new = self.memory.new_cells_of_scan(scan)  # face points nudged into their box
        if len(new):
            msg = cloud_msg(t, new)
            self.pub_new.publish(msg)
            if self.acks:
                self.hold_ns, self.held = t, msg

    def _blackout(self, t_ns: int) -> bool:
        """Whether the lidar is blacked out at ``t_ns``; reports the changes on ``faults``."""
        changes = self.faults.step(t_ns)
        for change in changes:
            self.get_logger().warn(str(change))
        for msg in fault_status_msgs(changes, self.get_name()):
            self.pub_faults.publish(msg)
        return self.faults.any_active('lidar-blackout')


NODE_CLASS = ScanNode


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``quad_scan_node``."""
    return run_node(ScanNode, __doc__.splitlines()[0], argv, prog='quad_scan_node')


if __name__ == '__main__':
    raise SystemExit(main())

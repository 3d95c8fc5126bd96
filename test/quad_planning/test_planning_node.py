"""The planner node, for real: plans on a goal, replans only when a discovery touches the rest
of the path (with the cost of a fresh optimal search), both algorithms agree, bad input."""
from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Odometry, Path
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import PointCloud2

from quad_common.ros.conversions import (
    cloud_msg,
    odometry_msg,
    path_points,
    pose_stamped_msg,
    time_ns,
)
from quad_common.ros.qos import LATCHED_QOS, SENSOR_QOS
from quad_common.world import World
from quad_common.world_io import save_colliders
from quad_planning.planner import CityPlanner, PlannerConfig
from quad_planning.planner_node import PlannerNode

# a 120 m x 80 m block: a wall of known buildings (0, 1) with a gap in the middle, where
# building 2 (hidden from the planner) stands; building 3 is hidden too, far from every route;
# 4 and 5 mark the corners (ids are the rows of the map file)
BOXES = {0: ((40.0, 14.0, 10.0), (3.0, 6.0, 10.0)),
         1: ((40.0, 46.0, 10.0), (3.0, 6.0, 10.0)),
         2: ((40.0, 30.0, 10.0), (3.0, 4.0, 10.0)),
         3: ((100.0, 55.0, 10.0), (2.0, 2.0, 10.0)),
         4: ((5.0, -10.0, 1.0), (1.0, 1.0, 1.0)),
         5: ((115.0, 70.0, 1.0), (1.0, 1.0, 1.0))}
HIDDEN = [2, 3]
START = np.array([10.0, 30.0, 5.0])
GOAL = np.array([80.0, 30.0, 5.0])


def _world() -> World:
    ids = list(BOXES)
    return World(np.array([BOXES[i][0] for i in ids]), np.array([BOXES[i][1] for i in ids]),
                 37.79248, -122.39745, np.array(ids))


@pytest.fixture
def world_file(tmp_path):
    path = tmp_path / 'block.csv'
    save_colliders(_world(), path)
    return path


def _face_points(box_id: int) -> np.ndarray:
    """Voxel centres on the west face of a building, as the scan node reports them."""
    (cx, cy, cz), (hx, hy, hz) = BOXES[box_id]
    ys = np.arange(cy - hy + 0.5, cy + hy, 1.0)
    zs = np.arange(0.5, min(2 * hz, 12.0), 1.0)
    return np.array([[cx - hx + 0.5, y, z] for y in ys for z in zs])


class Bench:
    """The planner node with synthetic odometry and detections, listening to its outputs."""

    def __init__(self, ros, world_file, algorithm: str, mode: str = 'grid2d',
                 hidden=tuple(HIDDEN), lockstep: bool = False) -> None:
        self.node = ros.node('planner', PlannerNode, parameter_overrides=[
            Parameter('world_file', value=str(world_file)),
            Parameter('hidden_ids', value=list(hidden)),
            Parameter('algorithm', value=algorithm), Parameter('mode', value=mode),
            Parameter('resolution_m', value=1.0), Parameter('margin_m', value=3.0),
            Parameter('altitude_m', value=5.0), Parameter('lockstep', value=lockstep)])
        self.ros = ros
        probe = ros.node('probe')
        self.plans: list[Path] = []
        self.stats: list[dict] = []
        probe.create_subscription(Path, 'plan', self.plans.append, LATCHED_QOS)
        probe.create_subscription(DiagnosticArray, 'planner/stats', self._on_stats, SENSOR_QOS)
        self.acks: list[int] = []
        probe.create_subscription(Clock, 'lockstep/planner',
                                  lambda m: self.acks.append(time_ns(m.clock)), SENSOR_QOS)
        self.odom = probe.create_publisher(Odometry, 'odom', SENSOR_QOS)
        self.goal = probe.create_publisher(PoseStamped, 'goal_pose', LATCHED_QOS)
        self.detected = probe.create_publisher(PointCloud2, 'obstacles/detected', SENSOR_QOS)
        ros.spin_until(lambda: self.odom.get_subscription_count() > 0 and
                       self.detected.get_subscription_count() > 0, 10.0, 'the planner')

    def _on_stats(self, msg: DiagnosticArray) -> None:
        status = msg.status[0]
        self.stats.append({kv.key: kv.value for kv in status.values} |
                          {'level': int.from_bytes(status.level, 'little')
                           if isinstance(status.level, bytes) else int(status.level),
                           'message': status.message})

    def at(self, p, t_ns: int = 1_000_000) -> None:
        self.odom.publish(odometry_msg(t_ns, p, [0, 0, 0, 1], [0, 0, 0], [0, 0, 0]))
        self.ros.spin_until(lambda: self.node.position is not None and
                            np.allclose(self.node.position, p), 5.0, 'the odometry')

    def ask(self, goal, count: int = 1) -> None:
        self.goal.publish(pose_stamped_msg(0, goal))
        self.wait(count)

    def discover(self, points, count: int) -> None:
        self.detected.publish(cloud_msg(2_000_000, points))
        self.wait(count)

    def wait(self, count: int) -> None:
        self.ros.spin_until(lambda: len(self.plans) >= count and len(self.stats) >= count,
                            30.0, f'{count} plans')
        self.ros.spin_for(0.2)  # nothing else is on its way


def _fresh_cost(world: World, known_extra: int | None, start, algorithm='astar',
                mode='grid2d') -> float:
    from quad_planning.grid import GridConfig

    planner = CityPlanner(world.without(HIDDEN), PlannerConfig(
        algorithm=algorithm, mode=mode, grid=GridConfig(resolution_m=1.0, margin_m=3.0,
                                                        altitude_m=5.0)))
    if known_extra is not None:
        planner.add_points(_face_points(known_extra))
    return planner.plan(start, GOAL).cost_m


@pytest.mark.parametrize('algorithm', ['dstar_lite', 'astar'])
def test_a_plan_then_no_replan_off_the_path_then_one_optimal_replan_on_it(ros, world_file,
                                                                          algorithm):
    bench = Bench(ros, world_file, algorithm)
    bench.at(START)
    bench.ask(GOAL)
    first = path_points(bench.plans[0])
    np.testing.assert_allclose(first[0], START)
    np.testing.assert_allclose(first[-1], GOAL)
    assert bench.stats[0]['event'] == 'plan' and bench.stats[0]['status'] == 'ok'
    assert float(bench.stats[0]['cost']) == pytest.approx(_fresh_cost(_world(), None, START),
                                                          abs=1e-3)
    # through the gap: straight east at y = 30
    assert np.abs(first[:, 1] - 30.0).max() < 1e-6

    bench.discover(_face_points(3), 1)  # far from the path: no replan, no stats
    assert len(bench.plans) == 1 and len(bench.stats) == 1

    here = np.array([20.0, 30.0, 5.0])
    bench.at(here, 3_000_000)
    bench.discover(_face_points(2), 2)  # blocks the gap: exactly one replan
    assert len(bench.plans) == 2 and len(bench.stats) == 2
    stats = bench.stats[1]
    assert stats['event'] == ('repair' if algorithm == 'dstar_lite' else 'replan')
    assert stats['status'] == 'ok' and stats['replans'] == '1'
    fresh = _fresh_cost(_world(), 2, here)
    assert float(stats['cost']) == pytest.approx(fresh, abs=1e-3)
    second = path_points(bench.plans[1])
    np.testing.assert_allclose(second[0], here)
    np.testing.assert_allclose(second[-1], GOAL)
    assert np.abs(second[:, 1] - 30.0).max() > 10.0  # around the wall now
    for key in ('expansions', 'allocations', 'time_ms', 'length_m', 'waypoints'):
        assert float(stats[key]) > 0
    # the same cell reported again changes nothing
    bench.discover(_face_points(2), 2)
    assert len(bench.plans) == 2


def test_both_algorithms_give_equal_costs_in_3d(ros, world_file):
    costs = {}
    for algorithm in ('dstar_lite', 'astar'):
        bench = Bench(ros, world_file, algorithm, mode='grid3d')
        bench.at(START * [1, 1, 0])  # on the ground: planned from the flight altitude
        bench.ask(GOAL * [1, 1, 0])
        ends = path_points(bench.plans[0])[[0, -1]]
        np.testing.assert_allclose(ends, [START, GOAL])
        bench.discover(_face_points(2), 2)
        costs[algorithm] = [float(s['cost']) for s in bench.stats]
        for node in ros.nodes[-2:]:  # the next pair takes the names again
            ros.executor.remove_node(node)
            node.destroy_node()
        del ros.nodes[-2:]
    assert costs['dstar_lite'] == pytest.approx(costs['astar'], abs=1e-3)
    assert costs['astar'][1] >= costs['astar'][0]


def test_in_lockstep_inputs_wait_for_the_odometry_of_their_time_and_each_detection_is_answered(
        ros, world_file):
    bench = Bench(ros, world_file, 'dstar_lite', lockstep=True)
    bench.at(START, 1_000_000)
    bench.goal.publish(pose_stamped_msg(4_000_000, GOAL))  # ahead of the odometry
    ros.spin_for(0.5)
    assert not bench.plans and not bench.stats
    bench.at(START, 4_000_000)
    bench.wait(1)
    assert bench.stats[0]['event'] == 'plan'
    assert time_ns(bench.plans[0].header.stamp) == 4_000_000
    # a detection off the path: answered ("no replan needed") once the odometry has caught up
    bench.detected.publish(cloud_msg(10_000_000, _face_points(3)))
    bench.at(START, 8_000_000)
    ros.spin_for(0.3)
    assert bench.acks == [] and len(bench.plans) == 1
    bench.at(START, 10_000_000)
    ros.spin_until(lambda: bench.acks == [10_000_000], 5.0, 'the answer to the detection')
    assert len(bench.plans) == 1
    # one on the path: the replan starts where the vehicle was at that time, then the answer
    here = np.array([20.0, 30.0, 5.0])
    bench.detected.publish(cloud_msg(12_000_000, _face_points(2)))
    bench.at(here, 12_000_000)
    bench.wait(2)
    ros.spin_until(lambda: bench.acks[-1:] == [12_000_000], 5.0, 'the second answer')
    assert bench.stats[1]['event'] == 'repair'
    np.testing.assert_allclose(path_points(bench.plans[1])[0], here)
    assert float(bench.stats[1]['cost']) == pytest.approx(_fresh_cost(_world(), 2, here),
                                                          abs=1e-3)


def test_in_lockstep_an_input_whose_odometry_never_comes_is_handled_with_the_latest(
        ros, world_file):
    bench = Bench(ros, world_file, 'dstar_lite', lockstep=True)
    bench.at(START, 1_000_000)
    bench.goal.publish(pose_stamped_msg(9_000_000, GOAL))  # odometry of 9 ms lost
    ros.spin_for(1.0)
    assert not bench.plans  # still waiting for it
    bench.wait(1)  # after 2 s of wall time: planned from the latest position
    np.testing.assert_allclose(path_points(bench.plans[0])[0], START)
    assert bench.stats[0]['event'] == 'plan' and bench.stats[0]['status'] == 'ok'


def test_bad_goals_and_a_drifted_start_are_reported_and_the_node_keeps_running(ros,
                                                                               world_file):
    bench = Bench(ros, world_file, 'dstar_lite')
    bench.at(START)
    bench.ask([40.0, 14.0, 5.0])  # inside building 0
    assert bench.stats[0]['status'] == 'rejected' and 'building 0' in bench.stats[0]['message']
    assert bench.stats[0]['level'] == 2 and len(path_points(bench.plans[0])) == 0
    bench.ask([500.0, 30.0, 5.0], 2)  # outside the map
    assert bench.stats[1]['status'] == 'rejected' and 'outside' in bench.stats[1]['message']
    bench.at(np.array([36.5, 14.0, 5.0]), 5_000_000)  # inside building 0's 3 m margin
    bench.ask(GOAL, 3)
    assert bench.stats[2]['status'] == 'start_moved' and bench.stats[2]['level'] == 1
    assert len(path_points(bench.plans[2])) >= 2
    # NaN odometry is ignored, the node still plans
    bench.odom.publish(odometry_msg(6_000_000, [np.nan, 0, 0], [0, 0, 0, 1], [0, 0, 0],
                                    [0, 0, 0]))
    bench.at(START, 7_000_000)
    bench.ask(GOAL, 4)
    assert bench.stats[3]['status'] == 'ok'


def test_an_unknown_hidden_id_or_map_stops_the_node_at_start(ros, tmp_path, world_file):
    with pytest.raises(ValueError, match='hidden_ids: no building with id 42'):
        ros.node('planner', PlannerNode, parameter_overrides=[
            Parameter('world_file', value=str(world_file)), Parameter('hidden_ids',
                                                                      value=[42])])
    with pytest.raises(ValueError, match='nothere.csv'):
        ros.node('planner2', PlannerNode, parameter_overrides=[
            Parameter('world_file', value=str(tmp_path / 'nothere.csv'))])

"""Fault injection (quad_sim.faults, the simulator's faults) and the mission's failsafes,
ROS-free: each fault changes what it should, when it should; each failsafe answers its
condition as docs/faults.md's table says."""
from __future__ import annotations

import math

import numpy as np
import pytest

from quad_common.vehicle import VehicleParams
from quad_common.world import World
from quad_control.mission import Geofence, Mission, MissionConfig, MissionState
from quad_sim.faults import FaultSchedule, FaultSpecError, parse_fault, parse_faults
from quad_sim.sensors import SensorConfig
from quad_sim.simulator import SimConfig, Simulator


# -- parsing -----------------------------------------------------------------------------------
def test_a_fault_spec_gives_kind_target_start_and_duration():
    f = parse_fault('gps-loss@30:10')
    assert (f.kind, f.start_s, f.duration_s, f.target, f.spec) == \
        ('gps-loss', 30.0, 10.0, '', 'gps-loss@30:10')
    assert parse_fault('node-crash:planner@20').target == 'planner'
    assert parse_fault('motor-degraded:2@5').duration_s == math.inf  # to the end
    assert parse_fault('gps-glitch@1').duration_s == 3.0
    assert parse_fault('imu-spike@1').duration_s == 0.004  # one 250 Hz sample
    assert parse_fault('imu-spike@1').duration_s == SimConfig().control_period_s
    assert [f.spec for f in parse_faults(['wind-gust@9', 'gps-loss@2'])] == \
        ['gps-loss@2', 'wind-gust@9']


@pytest.mark.parametrize('spec, words', [
    ('gps-loss', 'expected KIND@T'), ('teleport@3', "unknown kind 'teleport'"),
    ('gps-loss@-1', '>= 0'), ('gps-loss@x', "'x' is not a number"),
    ('gps-loss@nan', 'finite'), ('gps-loss@3:0', 'must be > 0'),
    ('node-crash@3', 'needs a target'), ('node-crash:planner@3:4', 'no duration'),
    ('motor-degraded:4@1', 'rotor index'), ('gps-loss:x@1', 'takes no target'),
    ('node-crash:bad-name@1', 'not a node name')])
def test_a_bad_fault_spec_is_a_clear_error(spec, words):
    with pytest.raises(FaultSpecError, match='fault') as err:
        parse_fault(spec)
    assert words in str(err.value)


def test_the_schedule_starts_and_ends_each_fault_once_in_time_order():
    schedule = FaultSchedule(parse_faults(['gps-loss@0.01:0.02', 'node-crash:scan@0.02',
                                           'lidar-blackout@0.5']), kinds=('gps-loss',
                                                                          'node-crash'))
    log = []
    for t_ns in range(0, 60_000_000, 5_000_000):
        log += [(c.fault.kind, c.t_ns, c.active) for c in schedule.step(t_ns)]
    assert log == [('gps-loss', 10_000_000, True), ('node-crash', 20_000_000, True),
                   ('node-crash', 25_000_000, False), ('gps-loss', 30_000_000, False)]


# -- the simulator -----------------------------------------------------------------------------
def _sim(faults: list[str], seconds: float, thrust: float | None = None) -> tuple:
    world = World(np.zeros((0, 3)), np.zeros((0, 3)))
    sim = Simulator(world, VehicleParams(), SensorConfig(),
                    SimConfig(start_position_m=(0.0, 0.0, 0.0), seed=2),
                    faults=parse_faults(faults))
    sim.quad.arm()
    sim.set_command(np.full(4, thrust if thrust is not None else 0.5 * 9.80665 / 4 + 0.3))
    outputs = []
    for _ in range(round(seconds / sim.config.control_period_s)):  # 4 ms periods
        outputs += sim.advance()
    return sim, outputs


def test_gps_loss_removes_the_fixes_of_its_interval_only():
    _, outputs = _sim(['gps-loss@0.25:0.3'], 1.0)
    times = [round(o.t_ns / 1e9, 3) for o in outputs if o.kind == 'gps']
    assert times == [0.001, 0.1, 0.2, 0.6, 0.7, 0.8, 0.9, 1.0]


def test_a_gps_glitch_shifts_every_fix_by_the_offset():
    clean = [o.data.p_enu_measured for o in _sim([], 0.6)[1] if o.kind == 'gps']
    glitched = [o.data.p_enu_measured for o in _sim(['gps-glitch@0.25:0.2'], 0.6)[1]
                if o.kind == 'gps']
    shift = np.array(glitched) - np.array(clean)
    # fixes at 1 ms, 0.1, 0.2, 0.3, 0.4, 0.5 s: those at 0.3 and 0.4 s jumped
    np.testing.assert_allclose(shift[[3, 4]], [[10, 0, 0]] * 2, atol=1e-6)
    np.testing.assert_allclose(shift[[0, 1, 2, 5]], 0.0, atol=1e-9)


def test_an_imu_spike_hits_one_sample_and_is_clipped_at_the_range():
    clean = [o for o in _sim([], 0.02)[1] if o.kind == 'imu']
    spiked = [o for o in _sim(['imu-spike@0.012'], 0.02)[1] if o.kind == 'imu']
    diff = {a.t_ns: np.abs(a.data.gyro_B - b.data.gyro_B).max()
            for a, b in zip(clean, spiked, strict=True)}
    # the first sample at the first physics step (1 ms), then every 4 ms (250 Hz)
    assert [o.t_ns for o in clean] == [1_000_000, *range(4_000_000, 20_000_001, 4_000_000)]
    assert [t for t, d in diff.items() if d > 1e-9] == [12_000_000]  # one sample, at 12 ms
    i = [o.t_ns for o in clean].index(12_000_000)
    np.testing.assert_allclose(spiked[i].data.gyro_B - clean[i].data.gyro_B, [8, -8, 4],
                               atol=1e-9)
    np.testing.assert_allclose(spiked[i].data.accel_B - clean[i].data.accel_B, [40, -40, 40],
                               atol=1e-9)  # within the 6 g range: not clipped


def test_a_mag_disturbance_turns_the_heading_it_reads():
    sim, clean = _sim([], 0.2)
    _, turned = _sim(['mag-disturbance@0.05'], 0.2)
    a = [o.data.field_B for o in clean if o.kind == 'magnetometer'][-1]
    b = [o.data.field_B for o in turned if o.kind == 'magnetometer'][-1]
    yaw = math.atan2(b[1], b[0]) - math.atan2(a[1], a[0])
    assert abs(yaw - 0.8) < 0.15  # the level vehicle reads the field turned by 0.8 rad
    assert abs(np.linalg.norm(b) - np.linalg.norm(a)) < 0.1 * np.linalg.norm(a)


def test_a_wind_gust_pushes_and_a_degraded_motor_caps_its_thrust():
    calm, _ = _sim([], 1.0)
    gusty, _ = _sim(['wind-gust@0:1'], 1.0)
    push = gusty.quad.p_W[:2] - calm.quad.p_W[:2]
    assert push[0] > 0.05 and push[1] > 0.03  # drag of a (6, 4) m/s gust
    full, _ = _sim([], 0.2, thrust=4.0)
    weak, _ = _sim(['motor-degraded:1@0'], 0.2, thrust=4.0)
    assert full.quad.thrusts_n[1] > 3.9 and weak.quad.thrusts_n[1] <= 2.25 + 1e-9
    np.testing.assert_allclose(weak.quad.thrusts_n[[0, 2, 3]], full.quad.thrusts_n[[0, 2, 3]])


# -- the mission's failsafes ---------------------------------------------------------------------
PATH = np.array([[0.0, 0.0, 5.0], [60.0, 0.0, 5.0]])


#: The other failsafe tests move the estimate by metres between steps: no jump failsafe there.
NO_JUMPS = MissionConfig(position_jump_m=1e6)


def _flying(fence: Geofence | None = None,
            config: MissionConfig = NO_JUMPS) -> tuple[Mission, float]:
    """A mission in WAYPOINT at (10, 0, 5), its estimate settled (eph 0.1 m; given from
    there on)."""
    m = Mission(config, fence)
    m.start(np.array([60.0, 0.0, 0.0]), 0.0)
    m.step(0.0, np.zeros(3), np.zeros(3), 0.0)  # no sigma given: no preflight wait
    m.on_armed(True, 0.02)
    m.step(0.02, np.zeros(3), np.zeros(3), 0.0)
    m.on_plan(PATH, 0.04)
    m.step(0.04, np.array([0.0, 0.0, 5.0]), np.zeros(3), 0.0)
    assert m.state is MissionState.WAYPOINT
    out = m.step(0.06, np.array([10.0, 0.0, 5.0]), np.array([5.0, 0, 0]), 0.0, 0.1)
    assert out.event == '' and np.linalg.norm(out.setpoint.v_W) == pytest.approx(5.0)
    return m, 0.06


def test_a_degraded_estimate_slows_down_and_a_lost_one_holds_then_lands():
    m, t = _flying()
    p = np.array([12.0, 0.0, 5.0])
    out = m.step(t + 0.02, p, np.array([5.0, 0, 0]), 0.0, 0.4)
    assert out.event.startswith('failsafe: estimator degraded')
    assert np.linalg.norm(out.setpoint.v_W) == pytest.approx(2.0)
    out = m.step(t + 0.04, p, np.zeros(3), 0.0, 0.7)
    assert 'failsafe: position estimate lost' in out.event
    np.testing.assert_allclose(out.setpoint.p_W, p)
    np.testing.assert_allclose(out.setpoint.v_W, 0.0)
    out = m.step(t + 5.0, p + 0.3, np.zeros(3), 0.0, 1.5)  # still holding where it began
    assert out.state is MissionState.WAYPOINT and out.event == ''
    np.testing.assert_allclose(out.setpoint.p_W, p)
    out = m.step(t + 0.04 + 10.0, p, np.zeros(3), 0.0, 2.0)
    assert out.state is MissionState.LANDING and 'landing where it holds' in out.event
    assert out.event.startswith('failsafe: ')
    np.testing.assert_allclose(out.setpoint.p_W[:2], p[:2])


def test_a_position_estimate_that_comes_back_resumes_the_path():
    m, t = _flying()
    p = np.array([12.0, 0.0, 5.0])
    m.step(t + 0.02, p, np.zeros(3), 0.0, 0.8)
    out = m.step(t + 3.0, p, np.zeros(3), 0.0, 0.2)
    assert 'position estimate back' in out.event and 'estimator recovered' in out.event
    assert out.state is MissionState.WAYPOINT and out.setpoint.v_W[0] > 2.0


def test_a_lost_planner_holds_and_lands_when_it_does_not_come_back():
    m, t = _flying()
    assert m.on_planner_lost(t).startswith('failsafe: planner lost')
    out = m.step(t + 0.02, np.array([11.0, 0, 5]), np.array([4.0, 0, 0]), 0.0, 0.1)
    np.testing.assert_allclose(out.setpoint.p_W, [11, 0, 5])
    np.testing.assert_allclose(out.setpoint.v_W, 0.0)
    assert m.on_planner_back(t + 1.0) == 'failsafe: planner back: resuming'
    out = m.step(t + 1.02, np.array([11.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    assert out.setpoint.v_W[0] > 1.0  # on along the same path
    assert m.on_planner_lost(t + 2.0) != ''
    assert m.on_plan(PATH, t + 2.5).startswith('plan replaced (hold ended)')  # a new planner
    assert m.on_planner_lost(t + 3.0) != ''
    m.step(t + 3.02, np.array([12.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    out = m.step(t + 3.0 + 10.0, np.array([12.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    assert out.state is MissionState.LANDING and 'planner not back' in out.event
    np.testing.assert_allclose(out.setpoint.p_W[:2], [12, 0])


def test_an_overloaded_graph_holds_resumes_and_lands_when_it_does_not_keep_up():
    """The controller acting on a stale estimate (controller/diagnostics WARN) holds the
    mission where it is; back to OK the path goes on; overloaded for overload_timeout_s (5 s)
    it lands where it holds, and a lost planner at the same time is one hold, not two."""
    m, t = _flying()
    event = m.on_overloaded(t, 'estimate stale: 42 ms old')
    assert event == ('failsafe: graph overloaded (estimate stale: 42 ms old): holding for up '
                     'to 5 s, then landing')
    assert m.on_overloaded(t + 0.01) == ''  # already holding for it
    out = m.step(t + 0.02, np.array([11.0, 0, 5]), np.array([4.0, 0, 0]), 0.0, 0.1)
    np.testing.assert_allclose(out.setpoint.p_W, [11, 0, 5])
    np.testing.assert_allclose(out.setpoint.v_W, 0.0)
    assert m.on_overload_cleared(t + 1.0) == 'failsafe: graph keeps up again: resuming'
    assert m.on_overload_cleared(t + 1.1) == ''
    out = m.step(t + 1.02, np.array([11.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    assert out.setpoint.v_W[0] > 1.0  # on along the same path
    assert m.on_overloaded(t + 2.0) != '' and m.on_planner_lost(t + 2.5) != ''
    out = m.step(t + 2.02, np.array([12.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    np.testing.assert_allclose(out.setpoint.p_W, [12, 0, 5])
    assert m.on_planner_back(t + 3.0) != ''  # still overloaded: still holding
    out = m.step(t + 3.02, np.array([12.2, 0, 5]), np.zeros(3), 0.0, 0.1)
    np.testing.assert_allclose(out.setpoint.p_W, [12, 0, 5])
    out = m.step(t + 6.99, np.array([12.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    assert out.state is MissionState.WAYPOINT
    out = m.step(t + 7.0, np.array([12.0, 0, 5]), np.zeros(3), 0.0, 0.1)
    assert out.state is MissionState.LANDING
    assert out.event.startswith('failsafe: ') and 'graph still overloaded after 5 s' in out.event
    np.testing.assert_allclose(out.setpoint.p_W[:2], [12, 0])
    assert m.on_overloaded(t + 7.1) == ''  # landing: nothing to hold


def test_the_geofence_clamps_setpoints_and_a_breach_lands_inside():
    fence = Geofence((-5.0, 20.0), (-10.0, 10.0), ceiling_m=30.0, margin_m=2.0)
    m, t = _flying(fence)
    out = m.step(t + 0.02, np.array([17.5, 0.0, 5.0]), np.array([5.0, 0, 0]), 0.0, 0.1)
    assert out.setpoint.p_W[0] == pytest.approx(18.0) or out.setpoint.p_W[0] <= 18.0
    assert out.setpoint.p_W[0] <= 18.0
    out = m.step(t + 0.04, np.array([18.5, 0.0, 5.0]), np.array([5.0, 0, 0]), 0.0, 0.1)
    assert out.setpoint.p_W[0] == pytest.approx(18.0) and out.setpoint.v_W[0] == 0.0
    out = m.step(t + 0.06, np.array([20.5, 0.0, 5.0]), np.zeros(3), 0.0, 0.1)
    assert out.state is MissionState.LANDING and 'geofence breached' in out.event
    np.testing.assert_allclose(out.setpoint.p_W[:2], [18.0, 0.0])
    with pytest.raises(ValueError, match=r'Geofence\.east_m must be \(min, max\) with max - '
                                         r'min > 2 \* margin \(4 m\)'):
        Geofence((0.0, 3.0), (0.0, 10.0))


def test_a_landing_with_the_position_lost_is_taken_as_down_by_the_clock():
    m, t = _flying()
    p = np.array([12.0, 0.0, 5.0])
    m.step(t + 0.02, p, np.zeros(3), 0.0, 0.8)  # lost: hold
    out = m.step(t + 0.02 + 5.0, p, np.zeros(3), 0.0, 1.0)  # not back: land
    assert out.state is MissionState.LANDING
    t0 = t + 5.02
    # the estimate sinks at 1 m/s forever (drifting), so no touchdown is ever seen; the ramp
    # from 5 m to 1.5 m below the ground takes 6.5 s, then 3 s of grace
    for k in range(1, 500):
        tk = t0 + 0.02 * k
        z = 5.0 - (tk - t0)
        out = m.step(tk, [12.0, 0.0, z], [0.0, 0.0, -1.0], 0.0, 1.5)
        if out.state is not MissionState.LANDING:
            break
    assert out.state is MissionState.DISARMING and 'down by the clock' in out.event
    assert tk - t0 == pytest.approx(6.5 + 3.0, abs=0.03)


# -- the scenario runner ------------------------------------------------------------------
def test_the_control_scenarios_take_gusts_and_degraded_motors_only():
    from quad_evaluation.scenarios import build_scenarios, run_scenario

    hover = build_scenarios()['fcnd2']  # FCND's attitude scenario: a hard roll-rate start
    calm = run_scenario(hover, 0, None)
    for spec in ('wind-gust@0.2:0.5', 'motor-degraded:0@0.1'):
        hit = run_scenario(hover, 0, None, faults=parse_faults([spec]))
        drift = max(float(np.abs(hit.traces[v].p_W - calm.traces[v].p_W).max())
                    for v in hit.traces)
        assert drift > 0.005, spec  # the vehicle felt it ...
        assert hit.to_dict()['faults'] == [spec]
        first_hit, first_calm = (t.traces[next(iter(t.traces))] for t in (hit, calm))
        before = first_calm.t < 0.1  # before the earlier fault: 25 periods of 4 ms
        assert before.sum() == 25
        assert np.allclose(first_hit.p_W[before], first_calm.p_W[before])  # ... not before
    with pytest.raises(ValueError, match='gps-loss@1: the control scenarios'):
        run_scenario(hover, 0, None, faults=parse_faults(['gps-loss@1']))


def test_the_estimator_scenarios_take_sensor_faults_only():
    from quad_evaluation.ekf_scenarios import EKF_SCENARIOS, run_ekf_scenario

    hover = EKF_SCENARIOS['ekf-hover']
    lost = run_ekf_scenario(hover, 0, faults=parse_faults(['gps-loss@5']))
    assert lost.run.degraded[-1] and lost.to_dict()['faults'] == ['gps-loss@5']
    assert lost.run.diagnostics['gps_position']['accepted'] <= 52  # 10 Hz until 5 s
    with pytest.raises(ValueError, match='wind-gust@1: the estimator scenarios'):
        run_ekf_scenario(hover, 0, faults=parse_faults(['wind-gust@1']))


def test_an_estimate_that_jumps_lands_where_it_now_is_and_a_correction_does_not():
    m, t = _flying(config=MissionConfig())
    p = np.array([10.1, 0.0, 5.0])
    out = m.step(t + 0.02, p, np.array([5.0, 0, 0]), 0.0, 0.1)
    assert out.event == ''  # 0.1 m on at 5 m/s: where its velocity took it
    out = m.step(t + 0.04, p + [0.1, 10.0, 0.0], np.array([5.0, 0, 0]), 0.0, 0.1)
    assert out.state is MissionState.LANDING
    assert out.event.startswith('failsafe: position estimate jumped 10.0 m')
    np.testing.assert_allclose(out.setpoint.p_W[:2], [10.2, 10.0])  # no chase back
    out = m.step(t + 0.06, [10.2, 0.0, 4.9], np.zeros(3), 0.0, 0.1)  # and back again
    assert 'landing where it now is' in out.event
    np.testing.assert_allclose(out.setpoint.p_W[:2], [10.2, 0.0])
    # a GPS back after a loss corrects a large eph by metres: no jump
    m2, t2 = _flying(config=MissionConfig())
    m2.step(t2 + 0.02, [10.1, 0.0, 5.0], np.array([5.0, 0, 0]), 0.0, 1.5)
    out = m2.step(t2 + 0.04, [10.2, 4.0, 5.0], np.array([5.0, 0, 0]), 0.0, 0.3)
    assert 'jumped' not in out.event

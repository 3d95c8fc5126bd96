"""The mission state machine and waypoint follower: every transition on an ideal kinematic
vehicle, as docs/mission.md's tables say (the test reads them), and the dead-band flight
closed around the cascade and the simulator's dynamics."""
from __future__ import annotations

import functools
import itertools
import math
import re
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from quad_common.rotations import euler_zyx_from_quat
from quad_common.vehicle import VehicleParams
from quad_control.cascade import Cascade
from quad_control.mission import Geofence, Mission, MissionConfig, MissionOutput, MissionState
from quad_sim.dynamics import Quadrotor

S = MissionState
M, A, P, T, W, L, D = (S.MANUAL, S.ARMING, S.PLANNING, S.TAKEOFF, S.WAYPOINT, S.LANDING,
                       S.DISARMING)
NOMINAL = [M, A, P, T, W, L, D, M]
#: A short path at 5 m from above the start (the origin); a 90-degree and a -90-degree corner.
PATH = np.array([[0.0, 0.0, 5.0], [20.0, 0.0, 5.0], [20.0, 20.0, 5.0], [40.0, 20.0, 5.0]])
GOAL = PATH[-1]
NO_POSES = np.zeros((0, 3))
DT = 0.002  # 500 Hz control


# -- an ideal vehicle, an arming service and a script of inputs ---------------------------------
class Kinematic:
    """Drives a Mission at 50 Hz. The vehicle moves to the setpoint advanced by its velocity
    feed-forward, at most ``max_speed`` [m/s], and not below the ground (z = 0, where it
    stops: vertical velocity 0); without a setpoint it sits on the ground. It arms
    ``arm_delay_s`` after an arm request (None: never) and disarms when asked. ``triggers``:
    (state, seconds in that state, action(sim)), each fired once; an action may return an
    event. The estimate given to the mission is the vehicle's position plus ``offset`` (None:
    exact), which grows at ``drift`` [m/s] (also in the velocity), with the sigmas ``eph`` and
    ``epv``; the
    vehicle moves so that the estimate goes to the setpoint. While ``lidar`` is on, the lidar
    scans at 10 Hz (``scans``: their times), each before that time's step; while ``gps`` is on,
    the estimator fuses a GPS fix at 10 Hz (``fixes``: their times), each before that time's
    step. ``events``: every
    event of the inputs and steps, split at '; ', with the state after it."""

    dt = 0.02

    def __init__(self, mission: Mission | None = None, *, arm_delay_s: float | None = 0.1,
                 triggers: tuple = (), max_speed: float = 6.0) -> None:
        self.mission = mission or Mission()
        self.arm_delay_s = arm_delay_s
        self.triggers = list(triggers)
        self.max_speed = max_speed
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.t = 0.0
        self.armed = False
        self.arm_at: float | None = None
        self.log: list[tuple[float, np.ndarray, MissionOutput]] = []
        self.states = [self.mission.state]
        self.entered = 0.0
        self.fired: set[int] = set()
        self.notes: dict[str, object] = {}
        self.eph: float | None = None
        self.epv: float | None = None
        self.offset: np.ndarray | None = None
        self.drift: np.ndarray | None = None
        self.lidar = False
        self.scans: list[float] = []
        self.gps = False
        self.fixes: list[float] = []
        self.events: list[tuple[MissionState, str]] = []

    def observe(self) -> None:
        if self.mission.state is not self.states[-1]:
            self.states.append(self.mission.state)
            self.entered = self.t

    def run(self, until_s: float = 120.0) -> Kinematic:
        if self.mission.state is M:
            self.say(self.mission.start(GOAL, self.t))
            self.observe()
        while self.t < until_s:
            if self.arm_at is not None and self.t >= self.arm_at - 1e-9:
                self.armed, self.arm_at = True, None
            self.mission.on_armed(self.armed, self.t)
            for k, (state, after_s, action) in enumerate(self.triggers):
                if (k not in self.fired and self.mission.state is state
                        and self.t - self.entered >= after_s - 1e-9):
                    self.fired.add(k)
                    self.say(action(self))
                    self.observe()
            if self.lidar and abs(self.t * 10 - round(self.t * 10)) < 1e-6:
                self.scans.append(self.t)
                self.say(self.mission.on_scan(self.t))
                self.observe()
            if self.gps and abs(self.t * 10 - round(self.t * 10)) < 1e-6:
                self.fixes.append(self.t)
                self.mission.on_gps(self.t)
            if self.drift is not None:
                self.offset = self.offset + self.drift * self.dt
            out = self.mission.step(self.t, *self.estimate(), 0.0, self.eph, self.epv)
            self.log.append((self.t, self.p.copy(), out))
            self.say(out.event)
            self.observe()
            if out.arm_request is True and self.arm_delay_s is not None and self.arm_at is None:
                self.arm_at = self.t + self.arm_delay_s
            elif out.arm_request is False:
                self.armed = False
            self.move(out)
            self.t = round(self.t + self.dt, 9)
            if out.success is not None:
                break
        return self

    def say(self, event: str | None) -> None:
        self.events += [(self.mission.state, e) for e in (event or '').split('; ') if e]

    def estimate(self) -> tuple[np.ndarray, np.ndarray]:
        if self.offset is None:
            return self.p, self.v
        return self.p + self.offset, self.v if self.drift is None else self.v + self.drift

    def move(self, out: MissionOutput) -> None:
        if out.setpoint is None:
            self.p[2], self.v = 0.0, np.zeros(3)
            return
        target = out.setpoint.p_W if self.offset is None else out.setpoint.p_W - self.offset
        step = target + out.setpoint.v_W * self.dt - self.p
        step *= min(1.0, self.max_speed * self.dt / max(np.linalg.norm(step), 1e-12))
        p = self.p + step
        p[2] = max(p[2], 0.0)  # the ground
        self.v = (p - self.p) / self.dt
        self.p = p

    @property
    def outputs(self) -> list[MissionOutput]:
        return [out for *_, out in self.log]

    def first(self, state: MissionState) -> tuple[float, np.ndarray, MissionOutput]:
        return next(entry for entry in self.log if entry[2].state is state)


Action = Callable[[Kinematic], 'str | None']


def give(waypoints: np.ndarray = PATH) -> Action:
    def action(sim: Kinematic) -> str:
        sim.notes.setdefault('plan events', []).append(sim.mission.on_plan(waypoints, sim.t))
        return sim.notes['plan events'][-1]
    return action


def abort(sim: Kinematic) -> str:
    sim.notes['abort at'] = sim.p.copy()
    sim.notes['abort t'] = sim.t
    sim.notes['abort event'] = sim.mission.abort(sim.t)
    return sim.notes['abort event']


def no_path(sim: Kinematic) -> str:
    sim.notes['hold at'] = sim.p.copy()
    sim.notes['hold t'] = sim.t
    sim.notes.setdefault('plan events', []).append(sim.mission.on_plan(NO_POSES, sim.t))
    return sim.notes['plan events'][-1]


def vehicle_disarms(sim: Kinematic) -> None:
    sim.armed = False


def sigma(eph: float) -> Action:
    """The estimate's eph from now on (GPS: 0.1 m; none given before)."""
    def action(sim: Kinematic) -> None:
        sim.eph = eph
    return action


def hold_begins(begin: Action) -> Action:
    """``begin``, noting where and when (a hold begins where the vehicle is)."""
    def action(sim: Kinematic) -> str | None:
        sim.notes['hold at'] = sim.estimate()[0].copy()
        sim.notes['hold t'] = sim.t
        return begin(sim)
    return action


def hold_ends(end: Action) -> Action:
    """``end``, noting when."""
    def action(sim: Kinematic) -> str | None:
        sim.notes['end t'] = sim.t
        return end(sim)
    return action


def jumped(offset: tuple[float, float, float]) -> Action:
    """The estimate jumps by ``offset`` [m] (an estimator reset), noting where to."""
    def action(sim: Kinematic) -> None:
        sim.offset = np.array(offset, dtype=float)
        sim.notes['jump to'] = sim.estimate()[0].copy()
        sim.notes['jump t'] = sim.t
    return action


def drifting(sim: Kinematic) -> None:
    """The position and the height lost (eph 1.5 m, epv 2 m) and the estimate sinking at 1 m/s
    (it may never show a touchdown)."""
    sim.eph, sim.epv = 1.5, 2.0
    sim.offset, sim.drift = np.zeros(3), np.array([0.0, 0.0, -1.0])


def height_kept(sim: Kinematic) -> None:
    """The vertical sigma of an estimator with a barometer, GPS or not (0.2 m)."""
    sim.epv = 0.2


#: A geofence 10 m short of the goal (east): setpoints stay 2 m inside it.
FENCE = Geofence((-50.0, 30.0), (-50.0, 50.0))


def fenced(sim: Kinematic) -> None:
    sim.mission.fence = FENCE


def lidar_on(sim: Kinematic) -> None:
    sim.lidar = True


def blackout(sim: Kinematic) -> None:
    """The lidar stops scanning (the hold begins 0.5 s after its last scan)."""
    sim.lidar = False
    sim.notes['blackout t'] = sim.t


def gps_on(sim: Kinematic) -> None:
    sim.gps = True


def gps_lost(sim: Kinematic) -> None:
    """No more GPS fixes fused (the hold begins 0.5 s after the last)."""
    sim.gps = False
    sim.notes['gps lost t'] = sim.t


def gps_back(sim: Kinematic) -> None:
    sim.gps = True
    sim.notes['end t'] = sim.t


settled = sigma(0.1)
position_lost = hold_begins(sigma(0.7))
position_back = hold_ends(sigma(0.1))
planner_lost = hold_begins(lambda sim: sim.mission.on_planner_lost(sim.t))
planner_back = hold_ends(lambda sim: sim.mission.on_planner_back(sim.t))
overloaded = hold_begins(lambda sim: sim.mission.on_overloaded(sim.t, 'estimate stale: 42 ms old'))
overload_cleared = hold_ends(lambda sim: sim.mission.on_overload_cleared(sim.t))
lidar_back = hold_ends(lidar_on)


def horizontal(a, b) -> float:
    return math.hypot(a[0] - b[0], a[1] - b[1])


# -- checks of single rows ----------------------------------------------------------------------
def check_nominal(sim: Kinematic) -> None:
    requests = [out.goal_request for out in sim.outputs if out.goal_request is not None]
    assert len(requests) == 1 and np.array_equal(requests[0], GOAL)
    assert [i for i, _ in sim.mission.passed_speeds] == [1, 2]
    assert sim.mission.overshot_waypoints == []
    assert horizontal(sim.p, GOAL) < 0.2 and sim.p[2] == 0.0
    arm = [t for t, _, out in sim.log if out.arm_request is True]
    disarm = [t for t, _, out in sim.log if out.arm_request is False]
    assert arm == [0.0] and len(disarm) == 1
    t_takeoff, _, out = sim.first(T)
    assert out.setpoint is not None and np.allclose(out.setpoint.p_W, [0, 0, 5])


def check_arm_timeout(sim: Kinematic) -> None:
    # asked once a second, given up after 5 s
    assert [t for t, _, out in sim.log if out.arm_request] == pytest.approx([0, 1, 2, 3, 4])
    t_end, _, out = sim.log[-1]
    assert t_end == pytest.approx(5.0) and out.state is M and 'not armed' in out.event
    assert all(out.setpoint is None for out in sim.outputs)


def check_plan_timeout(sim: Kinematic) -> None:
    t_planning, *_ = sim.first(P)
    t_disarming, _, out = sim.first(D)
    assert t_disarming - t_planning == pytest.approx(10.0)
    assert out.arm_request is False and 'no valid plan' in out.event
    assert all(out.setpoint is None for out in sim.outputs)


def check_waits_for_a_path(sim: Kinematic) -> None:
    assert sim.notes['plan events'][0].startswith('planner found no path: still waiting')
    t_planning, *_ = sim.first(P)
    t_takeoff, *_ = sim.first(T)
    assert t_takeoff - t_planning == pytest.approx(3.0)


def hold_outputs(sim: Kinematic) -> list[MissionOutput]:
    """The outputs from the empty plan on that hover where the vehicle was, velocity 0."""
    held = []
    for t, _, out in sim.log:
        if t >= sim.notes['hold t']:
            if not (out.state is W and np.array_equal(out.setpoint.p_W, sim.notes['hold at'])
                    and not out.setpoint.v_W.any()):
                break
            held.append(out)
    return held


def check_hold_then_resume(sim: Kinematic) -> None:
    events = [out.event for out in sim.outputs if out.event.startswith('holding:')]
    assert len(events) == 1
    # held from the empty plan (2 s into WAYPOINT) to the new plan (5 s into WAYPOINT)
    assert len(hold_outputs(sim)) == round(3.0 / Kinematic.dt)
    assert sim.notes['plan events'][-1].startswith('plan replaced (hold ended)')
    assert horizontal(sim.p, GOAL) < 0.2


def check_hold_then_land(sim: Kinematic) -> None:
    assert len(hold_outputs(sim)) == round(10.0 / Kinematic.dt)
    t_landing, _, out = sim.first(L)
    assert t_landing - sim.notes['hold t'] == pytest.approx(10.0)
    assert out.setpoint is not None
    assert np.allclose(out.setpoint.p_W[:2], sim.notes['hold at'][:2])
    assert horizontal(sim.p, sim.notes['hold at']) < 1e-9


def check_abort_in_flight(sim: Kinematic) -> None:
    check_abort_in_takeoff(sim, 'WAYPOINT')
    # the descent: 1 m/s from 5 m to the ground; touched down once the setpoint is 0.5 m below
    # (0.5 s later) and 0.5 s more
    t_landing, *_ = sim.first(L)
    t_contact = next(t for t, p, out in sim.log if out.state is L and p[2] == 0.0)
    t_disarming, p, out = sim.first(D)
    assert t_contact - t_landing == pytest.approx(5.0 - Kinematic.dt, abs=0.03)
    assert t_disarming - t_contact == pytest.approx(1.0 + 2 * Kinematic.dt, abs=0.03)
    assert p[2] == 0.0
    assert out.event == 'LANDING -> DISARMING: touched down (height 0.00 m above home)'


def check_abort_in_takeoff(sim: Kinematic, state: str = 'TAKEOFF') -> None:
    assert sim.notes['abort event'] == f'{state} -> LANDING: aborted, landing where it is'
    assert horizontal(sim.p, sim.notes['abort at']) < 1e-9


def check_disarm_requested(sim: Kinematic) -> None:
    assert sim.notes['abort event'].endswith('-> DISARMING: aborted on the ground')
    assert [out.arm_request for out in sim.outputs if out.state is D] == [False]


def check_disarmed_in_flight(sim: Kinematic) -> None:
    assert sim.outputs[-1].event == 'WAYPOINT -> MANUAL: the vehicle disarmed unexpectedly'


def disarmed_in(state: MissionState) -> Callable[[Kinematic], None]:
    def check(sim: Kinematic) -> None:
        assert sim.outputs[-1].event == f'{state.value} -> MANUAL: the vehicle disarmed ' \
            'unexpectedly'
    return check


def check_preflight(sim: Kinematic) -> None:
    # no arm request until the estimate settled (1 s into ARMING), the wait logged once
    assert [t for t, _, out in sim.log if out.arm_request][0] == pytest.approx(1.0)
    waits = [e for _, e in sim.events if e.startswith('preflight:')]
    assert waits == ['preflight: waiting for the estimate to settle (eph 1.00 m, epv nan m)']


def check_new_plan_in_takeoff(sim: Kinematic) -> None:
    assert sim.notes['plan events'][-1] == 'plan replaced during takeoff: 4 waypoints'
    assert np.array_equal(sim.mission.waypoints, PATH + [0, 0, 1.0])
    _, _, out = sim.first(W)  # the new flight height, 6 m
    assert out.event.startswith('TAKEOFF -> WAYPOINT: at 5.7') and horizontal(sim.p, GOAL) < 0.2


def check_new_plan_in_flight(sim: Kinematic) -> None:
    assert sim.notes['plan events'][-1] == 'plan replaced: 4 waypoints, joined at waypoint 1'
    assert horizontal(sim.p, GOAL + [0, 2.0, 0]) < 0.2


def held(sim: Kinematic, state: MissionState) -> list[MissionOutput]:
    """The outputs from the hold's beginning on that hover where it began, velocity 0."""
    outputs = []
    for t, _, out in sim.log:
        if t >= sim.notes['hold t'] - 1e-9:
            if not (out.state is state and np.array_equal(out.setpoint.p_W,
                                                          sim.notes['hold at'])
                    and not out.setpoint.v_W.any()):
                break
            outputs.append(out)
    return outputs


def holds_then_resumes(state: MissionState) -> Callable[[Kinematic], None]:
    def check(sim: Kinematic) -> None:
        seconds = sim.notes['end t'] - sim.notes['hold t']
        assert len(held(sim, state)) == round(seconds / Kinematic.dt) > 0
        assert horizontal(sim.p, GOAL) < 0.2
    return check


def holds_then_lands(state: MissionState, seconds: float) -> Callable[[Kinematic], None]:
    def check(sim: Kinematic) -> None:
        assert len(held(sim, state)) == round(seconds / Kinematic.dt)
        t_landing, _, out = sim.first(L)
        assert t_landing - sim.notes['hold t'] == pytest.approx(seconds)
        assert np.array_equal(out.setpoint.p_W[:2], sim.notes['hold at'][:2])
        assert horizontal(sim.p, sim.notes['hold at']) < 1e-9
    return check


def note_lidar_hold(sim: Kinematic) -> None:
    """Note when and where the lidar-lost hold began: on the first step more than
    ``lidar_timeout_s`` (0.5 s) after the last scan before the blackout, where the vehicle
    was on it."""
    last = max(t for t in sim.scans if t <= sim.notes['blackout t'])
    t, p, _ = next(entry for entry in sim.log if entry[0] - last > 0.5 + 1e-9)
    sim.notes['hold t'], sim.notes['hold at'] = t, p.copy()


def lidar_holds_then_resumes(sim: Kinematic) -> None:
    note_lidar_hold(sim)
    back = min(t for t in sim.scans if t >= sim.notes['end t'])  # the first scan again
    assert len(held(sim, W)) == round((back - sim.notes['hold t']) / Kinematic.dt) > 0
    assert horizontal(sim.p, GOAL) < 0.2


def lidar_holds_then_lands(state: MissionState) -> Callable[[Kinematic], None]:
    def check(sim: Kinematic) -> None:
        note_lidar_hold(sim)
        holds_then_lands(state, 10.0)(sim)
    return check


def note_gps_hold(sim: Kinematic, state: MissionState) -> None:
    """Note when and where the GPS-lost hold began: on the first step more than
    ``gps_timeout_s`` (0.5 s) after the last fix fused, at the horizontal position of the
    estimate the mission had when that fix came (the step before it) and the height of the
    vehicle on that first step."""
    last = max(t for t in sim.fixes if t <= sim.notes['gps lost t'])
    t, p, _ = next(entry for entry in sim.log if entry[0] - last > 0.5 + 1e-9)
    at_fix = next(q for u, q, _ in sim.log if abs(u - (last - Kinematic.dt)) < 1e-9)
    sim.notes['hold t'], sim.notes['hold at'] = t, np.array([at_fix[0], at_fix[1], p[2]])
    held_at = {tuple(out.setpoint.p_W) for u, _, out in sim.log
               if out.state is state and t <= u < sim.notes.get('end t', math.inf)}
    assert held_at == {tuple(sim.notes['hold at'])}
    if state is W:
        assert horizontal(at_fix, p) > 1.0  # it flew on, and went back


def gps_holds_then_resumes(sim: Kinematic) -> None:
    note_gps_hold(sim, W)
    back = min(t for t in sim.fixes if t >= sim.notes['end t'])  # the first fix again
    assert len(held(sim, W)) == round((back - sim.notes['hold t']) / Kinematic.dt) > 0
    assert horizontal(sim.p, GOAL) < 0.2


def gps_holds_then_lands(state: MissionState) -> Callable[[Kinematic], None]:
    def check(sim: Kinematic) -> None:
        note_gps_hold(sim, state)
        holds_then_lands(state, 5.0)(sim)
    return check


def check_lands_inside(sim: Kinematic) -> None:
    t_landing, _, out = sim.first(L)
    assert t_landing == sim.notes['jump t']
    assert np.array_equal(out.setpoint.p_W[:2], FENCE.clamp(sim.notes['jump to'])[:2])
    assert out.setpoint.p_W[0] == FENCE.east_m[1] - FENCE.margin_m


def check_lands_where_it_now_is(sim: Kinematic) -> None:
    t, p, out = next(entry for entry in sim.log if entry[0] == sim.notes['jump t'])
    assert out.state is L and np.array_equal(out.setpoint.p_W[:2], sim.notes['jump to'][:2])
    assert horizontal(sim.p, p) < 1e-9  # no move to chase the jump


def check_abort_while_landing(sim: Kinematic) -> None:
    assert sim.notes['abort event'] == 'LANDING -> LANDING: aborted, landing where it is'
    t, p, out = next(entry for entry in sim.log if entry[0] == sim.notes['abort t'])
    assert np.array_equal(out.setpoint.p_W, p) and out.setpoint.v_W[2] == -1.0  # starts again


def check_down_by_the_clock(sim: Kinematic) -> None:
    # the ramp from 5 m to 1.5 m below the ground takes 6.5 s, then 3 s of grace
    t_landing, *_ = sim.first(L)
    t_disarming, p, _ = sim.first(D)
    assert t_disarming - t_landing == pytest.approx(6.5 + 3.0, abs=0.03) and p[2] > 0.5


def touched_down_after_the_hold(sim: Kinematic) -> None:
    # the hold, its landing where it held, and the touchdown found on the estimate 1 s after
    # contact (0.5 s until the setpoint is 0.5 m below, 0.5 s of touchdown), not by the clock
    holds_then_lands(W, 5.0)(sim)
    t_contact = next(t for t, p, out in sim.log if out.state is L and p[2] == 0.0)
    t_disarming, p, out = sim.first(D)
    assert t_disarming - t_contact == pytest.approx(1.0 + 2 * Kinematic.dt, abs=0.03)
    assert out.event == 'LANDING -> DISARMING: touched down (height 0.00 m above home)'
    assert sim.eph == 0.7 and p[2] == 0.0


def check_degraded(sim: Kinematic) -> None:
    speed = {t: np.linalg.norm(out.setpoint.v_W) for t, _, out in sim.log if out.state is W}
    slow = [v for t, v in speed.items() if sim.notes['hold t'] <= t < sim.notes['end t']]
    assert max(slow) == pytest.approx(2.0)
    assert max(v for t, v in speed.items() if t >= sim.notes['end t']) == pytest.approx(5.0)


ROWS = [
    # (name, arm delay [s] (None: never), triggers, expected states, success, check)
    ('nominal', 0.1, [(P, 0.5, give())], NOMINAL, True, check_nominal),
    ('arm timeout', None, [], [M, A, M], False, check_arm_timeout),
    ('plan timeout on the ground', 0.1, [], [M, A, P, D, M], False, check_plan_timeout),
    ('no path while planning: keeps waiting', 0.1, [(P, 0.5, no_path), (P, 3.0, give())],
     NOMINAL, True, check_waits_for_a_path),
    ('no path in flight: hold, a plan resumes', 0.1,
     [(P, 0.5, give()), (W, 2.0, no_path), (W, 5.0, give())], NOMINAL, True,
     check_hold_then_resume),
    ('no path in flight: hold, timeout, land', 0.1, [(P, 0.5, give()), (W, 2.0, no_path)],
     NOMINAL, False, check_hold_then_land),
    ('user abort in flight', 0.1, [(P, 0.5, give()), (W, 2.0, abort)], NOMINAL, False,
     check_abort_in_flight),
    ('user abort during takeoff', 0.1, [(P, 0.5, give()), (T, 0.2, abort)],
     [M, A, P, T, L, D, M], False, check_abort_in_takeoff),
    ('user abort on the ground', 0.1, [(P, 0.2, abort)], [M, A, P, D, M], False,
     check_disarm_requested),
    ('user abort while arming', None, [(A, 0.5, abort)], [M, A, D, M], False,
     check_disarm_requested),
    ('vehicle disarmed in flight', 0.1, [(P, 0.5, give()), (W, 1.0, vehicle_disarms)],
     [M, A, P, T, W, M], False, check_disarmed_in_flight),
    ('vehicle disarmed while planning', 0.1, [(P, 0.2, vehicle_disarms)], [M, A, P, M], False,
     disarmed_in(P)),
    ('vehicle disarmed during takeoff', 0.1, [(P, 0.5, give()), (T, 0.2, vehicle_disarms)],
     [M, A, P, T, M], False, disarmed_in(T)),
    ('vehicle disarmed while landing', 0.1, [(P, 0.5, give()), (L, 0.5, vehicle_disarms)],
     [M, A, P, T, W, L, M], False, disarmed_in(L)),
    ('preflight: arming waits for a settled estimate', 0.1,
     [(A, 0.0, sigma(1.0)), (A, 1.0, settled), (P, 0.5, give())], NOMINAL, True,
     check_preflight),
    ('a new plan during takeoff', 0.1, [(P, 0.5, give()), (T, 0.2, give(PATH + [0, 0, 1.0]))],
     NOMINAL, True, check_new_plan_in_takeoff),
    ('a new plan in flight', 0.1, [(P, 0.5, give()), (W, 2.0, give(PATH + [0, 2.0, 0]))],
     NOMINAL, True, check_new_plan_in_flight),
    ('user abort while landing', 0.1, [(P, 0.5, give()), (L, 0.5, abort)], NOMINAL, False,
     check_abort_while_landing),
    ('no path during takeoff: hold, a plan resumes', 0.1,
     [(P, 0.5, give()), (T, 0.2, no_path), (T, 3.0, hold_ends(give()))], NOMINAL, True,
     holds_then_resumes(T)),
    ('no path during takeoff: hold, timeout, land', 0.1, [(P, 0.5, give()), (T, 0.2, no_path)],
     [M, A, P, T, L, D, M], False, holds_then_lands(T, 10.0)),
    ('estimator degraded in flight: slower, then full speed', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (W, 1.0, hold_begins(sigma(0.4))),
      (W, 3.0, hold_ends(settled))], NOMINAL, True, check_degraded),
    ('position lost in flight: hold, back, resume', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (W, 2.0, position_lost), (W, 4.0, position_back)],
     NOMINAL, True, holds_then_resumes(W)),
    ('position lost in flight: hold, timeout, land', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (W, 2.0, position_lost)], NOMINAL, False,
     holds_then_lands(W, 5.0)),
    ('position lost during takeoff: hold, timeout, land', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (T, 0.2, position_lost)], [M, A, P, T, L, D, M],
     False, holds_then_lands(T, 5.0)),
    ('planner lost in flight: hold, back, resume', 0.1,
     [(P, 0.5, give()), (W, 2.0, planner_lost), (W, 4.0, planner_back)], NOMINAL, True,
     holds_then_resumes(W)),
    ('planner lost in flight: a new plan resumes', 0.1,
     [(P, 0.5, give()), (W, 2.0, planner_lost), (W, 3.0, hold_ends(give()))], NOMINAL, True,
     holds_then_resumes(W)),
    ('planner lost in flight: hold, timeout, land', 0.1,
     [(P, 0.5, give()), (W, 2.0, planner_lost)], NOMINAL, False, holds_then_lands(W, 10.0)),
    ('planner lost during takeoff: hold, timeout, land', 0.1,
     [(P, 0.5, give()), (T, 0.2, planner_lost)], [M, A, P, T, L, D, M], False,
     holds_then_lands(T, 10.0)),
    ('graph overloaded in flight: hold, cleared, resume', 0.1,
     [(P, 0.5, give()), (W, 2.0, overloaded), (W, 3.0, overload_cleared)], NOMINAL, True,
     holds_then_resumes(W)),
    ('graph overloaded in flight: hold, timeout, land', 0.1,
     [(P, 0.5, give()), (W, 2.0, overloaded)], NOMINAL, False, holds_then_lands(W, 5.0)),
    ('graph overloaded during takeoff: hold, timeout, land', 0.1,
     [(P, 0.5, give()), (T, 0.2, overloaded)], [M, A, P, T, L, D, M], False,
     holds_then_lands(T, 5.0)),
    # no eph: no jump failsafe, the estimate jumps out of the fence
    ('geofence breached in flight: land inside', 0.1,
     [(A, 0.0, fenced), (P, 0.5, give()), (W, 2.0, jumped((40.0, 0.0, 0.0)))], NOMINAL, False,
     check_lands_inside),
    ('geofence breached during takeoff: land inside', 0.1,
     [(A, 0.0, fenced), (P, 0.5, give()), (T, 0.2, jumped((40.0, 0.0, 0.0)))],
     [M, A, P, T, L, D, M], False, check_lands_inside),
    ('estimate jump in flight: land where it now is', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (W, 2.0, jumped((0.0, 10.0, 0.0)))], NOMINAL, False,
     check_lands_where_it_now_is),
    ('estimate jump during takeoff: land where it now is', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (T, 0.2, jumped((0.0, 10.0, 0.0)))],
     [M, A, P, T, L, D, M], False, check_lands_where_it_now_is),
    ('estimate jump while landing: land where it now is', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (L, 0.5, jumped((0.0, 10.0, 0.0)))], NOMINAL, True,
     check_lands_where_it_now_is),
    ('lidar lost in flight: hold, back, resume', 0.1,
     [(A, 0.0, lidar_on), (P, 0.5, give()), (W, 2.0, blackout), (W, 4.0, lidar_back)], NOMINAL,
     True, lidar_holds_then_resumes),
    ('lidar lost in flight: hold, timeout, land', 0.1,
     [(A, 0.0, lidar_on), (P, 0.5, give()), (W, 2.0, blackout)], NOMINAL, False,
     lidar_holds_then_lands(W)),
    ('lidar lost during takeoff: hold, timeout, land', 0.1,
     [(A, 0.0, lidar_on), (P, 0.5, give()), (T, 0.0, blackout)], [M, A, P, T, L, D, M], False,
     lidar_holds_then_lands(T)),
    ('GPS lost in flight: hold at the last fix, back, resume', 0.1,
     [(A, 0.0, settled), (A, 0.0, gps_on), (P, 0.5, give()), (W, 2.0, gps_lost),
      (W, 4.0, gps_back)], NOMINAL, True, gps_holds_then_resumes),
    ('GPS lost in flight: hold at the last fix, timeout, land', 0.1,
     [(A, 0.0, settled), (A, 0.0, gps_on), (P, 0.5, give()), (W, 2.0, gps_lost)], NOMINAL,
     False, gps_holds_then_lands(W)),
    ('GPS lost during takeoff: hold at the last fix, timeout, land', 0.1,
     [(A, 0.0, settled), (A, 0.0, gps_on), (P, 0.5, give()), (T, 0.3, gps_lost)],
     [M, A, P, T, L, D, M], False, gps_holds_then_lands(T)),
    ('position lost in flight, the height kept: hold, land, touched down', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (W, 2.0, height_kept), (W, 2.0, position_lost)],
     NOMINAL, False, touched_down_after_the_hold),
    ('landing with the position lost: down by the clock', 0.1,
     [(A, 0.0, settled), (P, 0.5, give()), (L, 0.5, drifting)], NOMINAL, True,
     check_down_by_the_clock),
]
SCENARIOS = {row[0]: row for row in ROWS}


@functools.cache
def simulate(name: str) -> Kinematic:
    """The run of the scenario ``name`` of ROWS (once per session)."""
    _, arm_delay_s, triggers, *_ = SCENARIOS[name]
    return Kinematic(arm_delay_s=arm_delay_s, triggers=triggers).run()


# -- docs/mission.md's tables -------------------------------------------------------------------
DOC = Path(__file__).resolve().parents[2] / 'docs' / 'mission.md'


def doc_table(heading: str) -> list[dict[str, str]]:
    """The first Markdown table after ``## heading`` in docs/mission.md: a dict per row."""
    lines = DOC.read_text(encoding='utf-8').splitlines()
    start = lines.index(f'## {heading}')
    rows = []
    for line in lines[start:]:
        if line.startswith('|'):
            rows.append([cell.strip() for cell in line.strip().strip('|').split('|')])
        elif rows:
            break
    header, separator, *body = rows
    assert all(set(cell) <= set('-:') for cell in separator), f'{heading}: no table'
    return [dict(zip(header, row, strict=True)) for row in body]


def code(cell: str) -> list[str]:
    """The code spans of a cell."""
    return re.findall(r'`([^`]*)`', cell)


def event_regex(pattern: str, from_state: str) -> str:
    """An event written in the tables as a regular expression: ``<from>`` is ``from_state``
    (a regular expression), any other ``<...>`` any text."""
    parts = re.split(r'(<[a-z ]+>)', pattern)
    return ''.join(from_state if part == '<from>' else '.*' if re.fullmatch(r'<[a-z ]+>', part)
                   else re.escape(part) for part in parts)


def shown(row: dict[str, str], sim: Kinematic) -> set[str]:
    """The from states of a transition row (all of them for a failsafe row) whose transition
    ``sim`` made, saying the row's event."""
    (pattern,) = code(row['event'])
    if 'from' not in row:  # a failsafe: its event, said in any state
        rx = event_regex(pattern, '[A-Z]+')
        return {'any'} if any(re.fullmatch(rx, e) for _, e in sim.events) else set()
    out = set()
    for source in row['from'].split(', '):
        to = source if row['to'] == '(same)' else row['to']
        rx = event_regex(pattern, source)
        pairs = set(itertools.pairwise(sim.states))
        if any(s.value == to and re.fullmatch(rx, e) for s, e in sim.events) \
                and (to == source or (S(source), S(to)) in pairs):
            out.add(source)
    return out


TRANSITIONS = doc_table('Transitions')
FAILSAFES = doc_table('Failsafes')


@pytest.mark.parametrize('name, arm_delay_s, triggers, states, success, check', ROWS,
                         ids=[row[0] for row in ROWS])
def test_transitions(name, arm_delay_s, triggers, states, success, check):
    sim = simulate(name)
    assert sim.states == states
    assert sim.outputs[-1].success is success
    # success is only reported on the step that returns to MANUAL
    assert [out.success for out in sim.outputs[:-1]] == [None] * (len(sim.log) - 1)
    assert len(sim.fired) == len(triggers)
    # the yaw is held (0 when armed) and setpoints are None exactly on the ground
    for out in sim.outputs:
        assert (out.setpoint is None) == (out.state in (M, A, P, D))
        assert out.setpoint is None or out.setpoint.yaw_rad == 0.0
    check(sim)
    # and it does what each row of docs/mission.md that names it says
    for row in TRANSITIONS + FAILSAFES:
        if name in code(row['scenarios']):
            assert shown(row, sim), f'docs/mission.md: {name!r} does not show {row}'


def test_docs_mission_md_tables_are_complete():
    # every row is shown by the scenarios it names, for each of its from states ...
    for row in TRANSITIONS + FAILSAFES:
        names = code(row['scenarios'])
        assert names and set(names) <= set(SCENARIOS), row
        expected = set(row['from'].split(', ')) if 'from' in row else {'any'}
        assert set().union(*(shown(row, simulate(n)) for n in names)) == expected, row
    # ... every scenario is named, and every transition a scenario makes has its row
    assert {n for row in TRANSITIONS + FAILSAFES for n in code(row['scenarios'])} \
        == set(SCENARIOS)
    for name in SCENARIOS:
        sim = simulate(name)
        for a, b in itertools.pairwise(sim.states):
            assert any(a.value in row['from'].split(', ') and row['to'] == b.value
                       for row in TRANSITIONS), f'{name}: {a.value} -> {b.value} not in the doc'
    # the thresholds are the configuration's
    config, fence = MissionConfig(), Geofence()
    for row in FAILSAFES:
        for name in code(row['threshold']):
            assert hasattr(config, name) or hasattr(fence, name), (name, row)


def test_a_wrong_row_in_docs_mission_md_fails():
    sim = simulate('nominal')
    row = {'from': 'WAYPOINT', 'trigger': '', 'to': 'LANDING',
           'event': '`WAYPOINT -> LANDING: at the final waypoint`', 'scenarios': '`nominal`'}
    assert shown(row, sim) == {'WAYPOINT'}
    for wrong in ({'to': 'DISARMING'}, {'from': 'TAKEOFF'},
                  {'event': '`WAYPOINT -> LANDING: at the goal`'}):
        assert not shown(row | wrong, sim), wrong


def test_yaw_and_ground_height_are_the_ones_when_armed():
    mission = Mission()
    mission.start([10.0, 0.0, 7.0], 0.0)
    mission.step(0.0, [1.0, 2.0, 3.0], np.zeros(3), 0.4)
    mission.on_armed(True, 0.1)
    out = mission.step(0.1, [1.0, 2.0, 3.0], np.zeros(3), 0.4)
    assert out.state is P and np.array_equal(out.goal_request, [10.0, 0.0, 7.0])
    # the first waypoint is at ground level (3 m, where it armed): fly at the second's height
    assert mission.on_plan([[1.0, 2.0, 3.0], [1.0, 2.0, 7.0], [10.0, 0.0, 7.0]], 0.2) \
        .startswith('PLANNING -> TAKEOFF')
    out = mission.step(0.2, [1.0, 2.0, 3.0], np.zeros(3), -1.0)
    assert np.array_equal(out.setpoint.p_W, [1.0, 2.0, 7.0]) and out.setpoint.yaw_rad == 0.4
    out = mission.step(0.3, [1.0, 2.0, 6.7], np.zeros(3), -1.0)  # 3.7 m of 4 m: not yet
    assert out.state is T
    out = mission.step(0.4, [1.0, 2.0, 6.9], np.zeros(3), -1.0)  # 3.9 m > 0.95 * 4 m
    assert out.state is W and out.event == 'TAKEOFF -> WAYPOINT: at 3.90 m, joined at ' \
        'waypoint 2 of 3'
    assert mission.target_index == 2  # the vertical first segment is passed within 1 m


# -- the dead-band flight, closed loop ----------------------------------------------------------
def zigzag(rng: np.random.Generator, n: int = 20) -> np.ndarray:
    """n waypoints at 5 m from above the origin: segments of 8-15 m, turns of 20-45 degrees
    alternating left and right."""
    points, heading = [np.array([0.0, 0.0, 5.0])], rng.uniform(0, 2 * math.pi)
    for k in range(n - 1):
        if k:
            heading += (-1) ** k * math.radians(rng.uniform(20, 45))
        length = rng.uniform(8, 15)
        points.append(points[-1] + [length * math.cos(heading), length * math.sin(heading), 0])
    return np.array(points)


def fly_mission(mission: Mission, path: np.ndarray, seconds: float = 200.0,
                replans: tuple = (), home_error_m: float = 0.0) -> dict:
    """Start on the ground below path[0]; the planner answers 0.2 s after the request. Runs
    the mission and the cascade at 500 Hz until back in MANUAL, then 1 s more on the ground.
    replans: (time after entering WAYPOINT [s], path) handed to on_plan. home_error_m: the
    estimate is the truth but for z, too high by this [m] (negative: too low) until armed (a
    freshly started estimator), so the home height is off by that much. 'landing' in the
    result: (t [s], true z [m], estimated height above home [m], landed, setpoint z [m] (NaN:
    none), estimated vertical velocity [m/s]) on the steps in LANDING and the one that leaves
    it."""
    params = VehicleParams()
    quad = Quadrotor(params, p_W=[path[0, 0], path[0, 1], 0.0])
    cascade = Cascade(params)
    states, out = [mission.state], None
    mission.start(path[-1], 0.0)
    states.append(mission.state)
    plan_at, t, t_waypoint = None, 0.0, None
    replans = list(replans)
    joined, landing = [], []
    for k in range(round(seconds / DT)):
        t = k * DT
        mission.on_armed(quad.armed, t)
        if plan_at is not None and t >= plan_at:
            mission.on_plan(path, t)
            plan_at = None
        if replans and t_waypoint is not None and t - t_waypoint >= replans[0][0]:
            _, new_path = replans.pop(0)
            joined.append((quad.p_W, mission.on_plan(new_path, t), mission.target_index))
        p_est = quad.p_W + [0.0, 0.0, home_error_m if mission.state in (M, A) else 0.0]
        out = mission.step(t, p_est, quad.v_W, euler_zyx_from_quat(quad.q_WB)[2])
        if out.state is L or states[-1] is L:
            z_set = math.nan if out.setpoint is None else out.setpoint.p_W[2]
            landing.append((t, quad.p_W[2], p_est[2] - home_error_m, quad.landed, z_set,
                            quad.v_W[2]))
        if out.state is not states[-1]:
            states.append(out.state)
            if out.state is W:
                t_waypoint = t
        if out.arm_request is True:
            quad.arm()
        elif out.arm_request is False:
            quad.disarm()
        if out.goal_request is not None:
            plan_at = t + 0.2
        if out.setpoint is None:
            cascade.reset()
            thrusts = np.full(4, params.thrust_min_n)
        else:
            thrusts = cascade.update(DT, out.setpoint, quad.p_W, quad.v_W, quad.q_WB,
                                     quad.omega_B)
        quad.step(t, DT, thrusts, np.zeros(3))
        if out.success is not None:
            break
    for k in range(round(1.0 / DT)):
        quad.step(t + (k + 1) * DT, DT, np.zeros(4), np.zeros(3))
    return {'states': states, 'success': out.success, 'quad': quad, 't': t, 'joined': joined,
            'landing': np.array(landing)}


def test_waypoints_are_passed_at_speed_and_the_flight_lands_at_the_goal():
    path = zigzag(np.random.default_rng(5))
    mission = Mission()
    result = fly_mission(mission, path)
    assert result['states'] == NOMINAL and result['success'] is True
    passed = mission.passed_speeds
    assert [i for i, _ in passed] == list(range(1, len(path) - 1))
    assert mission.overshot_waypoints == []
    slowest = min(speed for _, speed in passed)
    assert slowest >= 0.5 * mission.config.cruise_speed_mps, passed
    quad = result['quad']
    assert not quad.armed and quad.landed
    assert horizontal(quad.p_W, path[-1]) < 0.2


# -- landing: touchdown, not a height ----------------------------------------------------------
@pytest.mark.parametrize('home_error_m', [0.0, 0.35, -0.35, 1.63])
def test_the_landing_disarms_on_the_ground_whatever_the_error_of_the_home_height(home_error_m):
    # closed loop; the home height is off by the EKF's error soon after it started (up to
    # ~0.35 m with GPS' 2 m vertical sigma, and 1.63 m was seen in a flight that armed on the
    # first fixes: the floor follows the estimate down)
    result = fly_mission(Mission(), PATH, home_error_m=home_error_m)
    assert result['states'] == NOMINAL and result['success'] is True
    t, z, height, landed, z_set, vz = result['landing'].T
    contact = int(np.argmax(landed > 0))
    assert landed[contact:].all() and (z[:contact] > 0).all()
    # disarmed on the ground, 1 s after contact (0.5 s until the setpoint is 0.5 m below, 0.5 s
    # of touchdown), the estimated height above home being the error of the home height
    assert z[-1] < 0.05 and landed[-1]
    assert t[-1] - t[contact] == pytest.approx(1.0, abs=0.01)
    assert height[-1] == pytest.approx(-home_error_m, abs=1e-6)
    # the descent from 5 m at 1 m/s tracks the ramp within 0.15 m: no touchdown in the air
    assert z[0] == pytest.approx(5.0, abs=0.01) and t[contact] - t[0] == pytest.approx(5.0,
                                                                                         abs=0.1)
    assert np.max(z[:contact] - z_set[:contact]) < 0.15
    assert np.median(vz[:contact]) == pytest.approx(-1.0, abs=0.05)
    # FCND's rule (height above home below 0.1 m) would have disarmed in the air (0.1 m up with
    # the right home height, 0.45 m up with one 0.35 m too high) or never (0.35 m too low)
    old_rule = np.nonzero(height < 0.1)[0]
    if home_error_m >= 0:
        assert height[-1] < 0.1 and z[old_rule[0]] == pytest.approx(0.1 + home_error_m,
                                                                    abs=0.01)
    else:
        assert height[-1] > 0.1 + 0.2 and len(old_rule) == 0


def descend(z_of_t: Callable[[float], float], seconds: float = 25.0) -> tuple[float, float]:
    """Lands a mission from 5 m (home z 0) with the estimate z(t) [m] for t [s] after landing
    began (the vertical velocity its backward difference) at 50 Hz; returns the times of the
    first contact (z = 0) and of LANDING -> DISARMING [s] (inf: never)."""
    mission = flying(PATH)
    mission.abort(0.0)
    dt, z_prev, contact = Kinematic.dt, 5.0, math.inf
    for k in range(round(seconds / dt) + 1):
        t = k * dt
        z = max(z_of_t(t), 0.0)
        if z == 0.0:
            contact = min(contact, t)
        out = mission.step(t, [0.0, 0.0, z], [0.0, 0.0, (z - z_prev) / dt], 0.0)
        z_prev = z
        if out.state is D:
            assert out.event.startswith('LANDING -> DISARMING: touched down (height 0.00 m')
            return contact, t
        assert out.state is L
    return contact, math.inf


def _paused(t: float) -> float:
    """Follows the ramp, stops 0.9 s at 3 m, then catches up at 2 m/s."""
    return max(5.0 - t, min(3.0, 3.0 - 2.0 * (t - 2.9)))


@pytest.mark.parametrize('name, z_of_t, contact_s, delay_s', [
    # the setpoint runs 0.5 m ahead 0.5 s after contact, then 0.5 s of touchdown
    ('on the ramp', lambda t: 5.0 - t, 5.0, 1.02),
    ('0.45 m behind the ramp', lambda t: 5.45 - t if t > 0.45 else 5.0, 5.46, 0.56),
    # far behind, but not slow enough: touched down 0.5 s after contact
    ('sinking at 0.3 m/s', lambda t: 5.0 - 0.3 * t, 16.68, 0.5),
    # stopped 0.9 s: the setpoint is more than 0.5 m below for 0.4 s only
    ('stopped 0.9 s in the air', _paused, 5.0, 1.02),
])
def test_no_touchdown_is_detected_in_the_air(name, z_of_t, contact_s, delay_s):
    contact, disarm = descend(z_of_t)
    assert contact == pytest.approx(contact_s, abs=1e-6)
    assert disarm - contact == pytest.approx(delay_s, abs=1e-6)


@pytest.mark.parametrize('eph, epv, disarm_s', [
    (1.5, 2.0, 9.5), (1.5, None, 9.5), (1.5, 0.41, 9.5),  # position and height lost: the clock
    (1.5, 0.4, math.inf), (1.5, 0.2, math.inf),  # the height kept (a barometer): no clock
    (0.5, 2.0, math.inf),  # the position kept: no clock either
])
def test_only_a_landing_with_the_position_and_the_height_lost_goes_by_the_clock(eph, epv,
                                                                               disarm_s):
    # the estimate sinks at 1 m/s from 5 m and never shows a touchdown: the clock takes the
    # ramp from 5 m to 1.5 m below the ground (6.5 s) and 3 s of grace, or nothing ends it
    mission = flying(PATH)
    mission.abort(0.0)
    for k in range(round(20.0 / Kinematic.dt) + 1):
        t = k * Kinematic.dt
        out = mission.step(t, [0.0, 0.0, 5.0 - t], [0.0, 0.0, -1.0], 0.0, eph, epv)
        if out.state is not L:
            break
    assert (t if out.state is D else math.inf) == pytest.approx(disarm_s)
    assert out.state is D or out.event == ''


def test_the_landing_setpoint_goes_on_below_the_ground_to_the_floor():
    # from 5 m at 1 m/s past the home height (z 0) down to 1.5 m below it, then held there; a
    # vehicle still sinking at 1 m/s has not touched down however far the setpoint is below
    mission = flying(PATH)
    mission.abort(0.0)
    for t, z, vz in ((0.0, 5.0, -1.0), (4.0, 1.0, -1.0), (5.0, 0.0, -1.0), (6.4, -1.4, -1.0),
                     (6.6, -1.5, 0.0), (30.0, -1.5, 0.0)):
        out = mission.step(t, [0.0, 0.0, 5.0 if t == 0.0 else 1.0], [0.0, 0.0, -1.0], 0.0)
        assert out.state is L
        assert out.setpoint.p_W[2] == pytest.approx(z) and out.setpoint.v_W[2] == vz
        assert np.array_equal(out.setpoint.p_W[:2], [0.0, 0.0])


# -- dead-band, speed profile, safety distance, configuration -----------------------------------
def flying(path: np.ndarray, config: MissionConfig | None = None) -> Mission:
    """A mission in WAYPOINT at path[0], armed on the ground below it."""
    mission = Mission(config)
    mission.start(path[-1], 0.0)
    mission.on_armed(True, 0.0)
    mission.step(0.0, [path[0, 0], path[0, 1], 0.0], np.zeros(3), 0.0)
    mission.on_plan(path, 0.0)
    assert mission.step(0.0, path[0], np.zeros(3), 0.0).state is W
    return mission


def test_the_deadband_grows_with_speed():
    config = MissionConfig()
    assert config.deadband_radius(0.0) == 1.0
    assert config.deadband_radius(5.0) == pytest.approx(2.5)
    straight = np.array([[0.0, 0, 5], [10, 0, 5], [20, 0, 5]])
    # 1.5 m before waypoint 1: hovering it is outside the 1 m dead-band ...
    mission = flying(straight)
    mission.step(1.0, [8.5, 0, 5], np.zeros(3), 0.0)
    assert mission.target_index == 1 and mission.passed_speeds == []
    # ... at 4 m/s inside the 2.2 m one
    mission.step(1.1, [8.5, 0, 5], [4.0, 0, 0], 0.0)
    assert mission.target_index == 2 and mission.passed_speeds == [(1, 4.0)]
    # the final waypoint has no dead-band: 0.5 m before it the setpoint still leads there
    out = mission.step(1.2, [19.5, 0, 5], [1.0, 0, 0], 0.0)
    assert out.state is W and np.allclose(out.setpoint.p_W, [19.5, 0, 5])
    assert out.setpoint.v_W[0] == pytest.approx(math.sqrt(2 * 3.0 * 0.5))


@pytest.mark.parametrize('turn_deg, fraction', [(0, 1.0), (45, 0.75), (90, 0.5), (135, 0.25),
                                                (180, 0.0)])
def test_the_speed_profile_slows_for_corners_and_the_final_stop(turn_deg, fraction):
    config = MissionConfig()
    assert config.corner_fraction(math.radians(turn_deg)) == pytest.approx(fraction)
    turn = math.radians(turn_deg)
    corner = np.array([30.0, 0, 5])
    path = np.array([[0.0, 0, 5], corner, corner + 30 * np.array([math.cos(turn),
                                                                    math.sin(turn), 0])])
    mission = flying(path)
    for d in (20.0, 2.0, 1.2):  # distance before the corner, hovering (dead-band 1 m)
        out = mission.step(1.0, corner - [d, 0, 0], np.zeros(3), 0.0)
        v_c = 5.0 * fraction
        expected = min(5.0, math.sqrt(v_c ** 2 + 2 * 3.0 * d))
        if turn_deg == 0:  # not a corner: only the final stop 30 m after it
            expected = min(5.0, math.sqrt(2 * 3.0 * (d + 30)))
        assert np.allclose(out.setpoint.p_W, corner - [d, 0, 0])
        assert np.allclose(out.setpoint.v_W, [expected, 0, 0])
    # inside the dead-band, then past the final waypoint: hold it with zero velocity
    mission.step(1.5, corner - [0.5, 0, 0], np.zeros(3), 0.0)
    out = mission.step(2.0, path[-1] + 0.5 * (path[-1] - path[1]) / 30, np.zeros(3), 0.0)
    assert mission.target_index == 2
    assert np.array_equal(out.setpoint.p_W, path[-1]) and not out.setpoint.v_W.any()


def test_the_cruise_speed_is_capped_by_the_safety_distance():
    config = MissionConfig(planner_margin_m=3.0)
    assert config.safety_distance(0.0) == 1.0
    assert config.safety_distance(4.0) == pytest.approx(3.0)
    assert config.max_safe_speed_mps == pytest.approx(4.0)  # (3 - 1) / 0.5 < 5
    assert MissionConfig().max_safe_speed_mps == 5.0          # (5 - 1) / 0.5 = 8 > 5
    assert MissionConfig(safety_distance_per_speed_s=0.0).max_safe_speed_mps == 5.0
    # and the follower flies no faster, also on a long straight
    mission = flying(np.array([[0.0, 0, 5], [100, 0, 5]]), config)
    out = mission.step(1.0, [50.0, 0, 5], np.zeros(3), 0.0)
    assert np.allclose(out.setpoint.v_W, [4.0, 0, 0])
    sim = Kinematic(Mission(config), triggers=[(P, 0.5, give())]).run()
    assert sim.states == NOMINAL
    assert max(np.linalg.norm(out.setpoint.v_W) for out in sim.outputs if out.state is W) \
        == pytest.approx(4.0)


@pytest.mark.parametrize('field, value', [
    ('cruise_speed_mps', 0.0), ('max_accel_mps2', -1.0), ('deadband_m', -0.1),
    ('deadband_per_speed_s', math.nan), ('arrival_radius_m', math.inf),
    ('takeoff_fraction', 1.5), ('takeoff_fraction', 0.0), ('descent_speed_mps', 0.0),
    ('arm_timeout_s', 0.0), ('plan_timeout_s', -5.0), ('corner_speed_fraction_at_90deg', 1.2),
    ('planner_margin_m', 1.0), ('land_speed_max_mps', True), ('disarm_altitude_m', '0.1'),
    ('lidar_timeout_s', 0.0), ('lidar_lost_timeout_s', -1.0),
])
def test_the_configuration_is_validated(field, value):
    with pytest.raises(ValueError, match=field):
        MissionConfig(**{field: value})


TOUCHDOWN_FIELDS = ('landing_floor_m', 'touchdown_speed_mps', 'touchdown_stall_m',
                    'touchdown_time_s')


@pytest.mark.parametrize('field, value, message', [
    *[(f, v, rf'MissionConfig\.{f} must be a finite number > 0 \[') for f in TOUCHDOWN_FIELDS
      for v in (-0.1, 0.0, math.nan, math.inf, '0.5', True)],
    ('landing_floor_m', 0.5, r'MissionConfig\.landing_floor_m must be > touchdown_stall_m '
                             r'\(0\.5\).*, got 0\.5'),
    ('touchdown_stall_m', 2.0, r'MissionConfig\.landing_floor_m must be > touchdown_stall_m '
                               r'\(2\.0\).*, got 1\.5'),
])
def test_the_touchdown_configuration_is_validated(field, value, message):
    with pytest.raises(ValueError, match=message):
        MissionConfig(**{field: value})
    assert MissionConfig(landing_floor_m=0.6, touchdown_stall_m=0.5, touchdown_time_s=0.01,
                         touchdown_speed_mps=1e-3).landing_floor_m == 0.6


def test_integers_are_accepted_as_floats():
    config = MissionConfig(cruise_speed_mps=4, plan_timeout_s=np.int64(3))
    assert config.cruise_speed_mps == 4.0 and isinstance(config.plan_timeout_s, float)


# -- replanning ---------------------------------------------------------------------------------
#: After PATH's first 10 m: a parallel path 5 m to the north, 4 waypoints behind the vehicle.
NEW_PATH = np.array([[-10.0, 5, 5], [0, 5, 5], [4, 5, 5], [16, 5, 5], [16, 25, 5],
                     [30, 25, 5]])


def test_a_new_path_is_joined_at_the_nearest_point_ahead():
    mission = flying(PATH)
    mission.step(1.0, [10.0, 0.3, 5], [5.0, 0, 0], 0.0)
    event = mission.on_plan(NEW_PATH, 1.0)
    # nearest: the segment (4, 5) - (16, 5), 4.7 m away; (0, 5) - (4, 5) is 7.6 m away
    assert mission.target_index == 3 and event == 'plan replaced: 6 waypoints, joined at ' \
        'waypoint 3'
    assert np.array_equal(mission.waypoints, NEW_PATH) and mission.passed_speeds == []
    out = mission.step(1.02, [10.1, 0.3, 5], [5.0, 0, 0], 0.0)
    assert np.allclose(out.setpoint.p_W, [10.1, 5, 5]) and out.setpoint.v_W[0] > 0
    # a tie goes to the earlier segment: a path that comes back is flown in order (and the
    # vehicle on a shared vertex passes it within the dead-band)
    mission.step(1.04, [10.1, 0, 5], [5.0, 0, 0], 0.0)
    loop = np.array([[0.0, 0, 5], [20, 0, 5], [20, 10, 5], [10.1, 10, 5], [10.1, -10, 5]])
    mission.on_plan(loop, 1.1)
    assert mission.target_index == 1
    mission.on_plan(np.array([[0.0, 0, 5], [10.1, 0, 5], [20, 0.3, 5], [30, 0.3, 5]]), 1.1)
    assert mission.target_index == 2 and mission.passed_speeds == [(1, 5.0)]


def test_a_new_path_in_takeoff_replaces_the_old_one():
    mission = Mission()
    mission.start(GOAL, 0.0)
    mission.on_armed(True, 0.0)
    mission.step(0.0, np.zeros(3), np.zeros(3), 0.0)
    mission.on_plan(PATH, 0.1)
    assert mission.step(0.1, [0, 0, 1.0], np.zeros(3), 0.0).setpoint.p_W[2] == 5.0
    higher = PATH + [0, 0, 3.0]
    assert mission.on_plan(higher, 0.2) == 'plan replaced during takeoff: 4 waypoints'
    out = mission.step(0.2, [0, 0, 4.9], np.zeros(3), 0.0)  # above 0.95 * 5 m, not 0.95 * 8
    assert out.state is T and np.array_equal(out.setpoint.p_W, [0, 0, 8.0])
    assert np.array_equal(mission.waypoints, higher)


def test_a_replanned_flight_ends_at_the_new_goal():
    # closed loop: PATH, replaced 2 s into WAYPOINT by NEW_PATH
    mission = Mission()
    result = fly_mission(mission, PATH, replans=[(2.0, NEW_PATH)])
    (p_at_replan, event, index), = result['joined']
    assert 6.0 < p_at_replan[0] < 14.0 and abs(p_at_replan[1]) < 0.3
    assert event.startswith('plan replaced') and index == 3
    assert result['states'] == NOMINAL and result['success'] is True
    assert [i for i, _ in mission.passed_speeds] == [3, 4]
    assert horizontal(result['quad'].p_W, NEW_PATH[-1]) < 0.2


# -- bad input ----------------------------------------------------------------------------------
def test_a_bad_plan_is_rejected_and_changes_nothing():
    mission = flying(PATH)
    before = mission.step(1.0, [10.0, 0.5, 5], [5.0, 0, 0], 0.0)
    bad = PATH.copy()
    bad[2, 1] = math.nan
    assert mission.on_plan(bad, 1.0) == 'plan rejected: 1 values are not finite (NaN or inf)'
    assert mission.on_plan(PATH[:, :2], 1.0) == 'plan rejected: expected shape (N, 3), got ' \
        '(4, 2)'
    assert mission.on_plan([[1.0, 2, 3], [1, 2, 3]], 1.0) == \
        'plan rejected: fewer than 2 distinct poses'
    assert mission.on_plan([['a', 'b', 'c']], 1.0) == 'plan rejected: not an array of numbers'
    assert mission.state is W and np.array_equal(mission.waypoints, PATH)
    assert mission.target_index == 1 and not mission.holding
    after = mission.step(1.0, [10.0, 0.5, 5], [5.0, 0, 0], 0.0)
    assert np.array_equal(after.setpoint.p_W, before.setpoint.p_W)
    assert np.array_equal(after.setpoint.v_W, before.setpoint.v_W)
    # in PLANNING a plan at ground level is refused too
    sim = Kinematic(triggers=[(P, 0.2, give(PATH * [1, 1, 0]))], arm_delay_s=0.0).run(3.0)
    assert sim.notes['plan events'] == ['plan rejected: flight height 0.00 m is not above the '
                                        'ground']
    assert sim.mission.state is P


def test_a_plan_with_no_poses_holds_in_flight():
    mission = flying(PATH)
    mission.step(1.0, [10.0, 0.5, 5], [5.0, 0, 0], 0.0)
    assert mission.on_plan(NO_POSES, 1.0) == 'planner found no path: holding'
    assert mission.holding and len(mission.waypoints) == 0
    # the hover point: where the next step finds the vehicle
    out = mission.step(1.02, [10.1, 0.5, 5], [5.0, 0, 0], 0.0)
    assert out.state is W and out.event.startswith('holding: no path, hovering at (10.10, '
                                                   '0.50, 5.00)')
    assert np.array_equal(out.setpoint.p_W, [10.1, 0.5, 5]) and not out.setpoint.v_W.any()
    assert mission.on_plan(np.zeros(0), 2.0) == 'planner found no path: still holding'
    out = mission.step(1.04, [10.2, 0.5, 5], [4.0, 0, 0], 0.0)
    assert out.event == '' and np.array_equal(out.setpoint.p_W, [10.1, 0.5, 5])
    # the hold times out 10 s after it began, not after the second empty plan
    assert mission.step(10.98, [10.0, 0.5, 5], np.zeros(3), 0.0).state is W
    out = mission.step(11.0, [10.0, 0.5, 5], np.zeros(3), 0.0)
    assert out.state is L and np.array_equal(out.setpoint.p_W, [10.1, 0.5, 5.0])
    assert np.array_equal(out.setpoint.v_W, [0, 0, -1.0])


def test_the_lidar_hold_shares_its_rank_and_yields_to_a_lost_position():
    mission = flying(PATH)
    assert mission.step(30.0, [0.0, 0, 5], np.zeros(3), 0.0).event == ''  # no lidar: no watch
    mission.on_scan(30.0)
    assert mission.step(30.5, [2.5, 0, 5], [5.0, 0, 0], 0.0, 0.1).event == ''  # 0.5 s: not yet
    out = mission.step(30.52, [2.6, 0, 5], [5.0, 0, 0], 0.0, 0.1)
    assert out.event == ('failsafe: lidar lost (no scan for 0.52 s > 0.5 s): holding for up to '
                         '10 s for it to come back, then landing')
    assert np.array_equal(out.setpoint.p_W, [2.6, 0, 5]) and not out.setpoint.v_W.any()
    assert mission.on_scan(30.01) == ''  # late news: 0.51 s old when the hold began
    # the planner lost too: one rank, one hover point
    mission.on_planner_lost(31.0)
    out = mission.step(31.0, [4.0, 0, 5], np.zeros(3), 0.0, 0.1)  # braked past it
    assert out.event == '' and np.array_equal(out.setpoint.p_W, [2.6, 0, 5])
    # the position lost: its hold is in effect (where the estimate is) and lands first
    out = mission.step(32.0, [4.0, 0.5, 5], np.zeros(3), 0.0, 0.7)
    assert 'failsafe: position estimate lost' in out.event
    assert np.array_equal(out.setpoint.p_W, [4.0, 0.5, 5])
    out = mission.step(37.0, [4.0, 0.5, 5], np.zeros(3), 0.0, 0.7)
    assert out.state is L and 'position estimate not back within 5 s' in out.event
    # a hold for something outside outlasts that landing: its end is answered, nothing resumes
    assert mission.on_scan(37.1) == 'failsafe: lidar back: resuming'
    out = mission.step(37.12, [4.0, 0.5, 4.9], [0, 0, -1.0], 0.0, 0.7)
    assert out.state is L and out.setpoint.v_W[2] == -1.0
    assert np.array_equal(out.setpoint.p_W[:2], [4.0, 0.5])


def test_bad_goals_and_states_raise():
    mission = Mission()
    for goal in ([math.nan, 0, 5], [0, math.inf, 5], [1.0, 2.0]):
        with pytest.raises(ValueError, match='goal'):
            mission.start(goal, 0.0)
    assert mission.state is M
    mission.start(GOAL, 0.0)
    with pytest.raises(ValueError, match='only possible in MANUAL'):
        mission.start(GOAL, 0.1)
    for p, v, yaw in (([math.nan, 0, 0], [0, 0, 0], 0.0), ([0, 0, 0], [0, math.inf, 0], 0.0),
                      ([0, 0, 0], [0, 0, 0], math.nan)):
        with pytest.raises(ValueError, match='not finite'):
            mission.step(0.1, p, v, yaw)
    with pytest.raises(ValueError, match='3 values'):
        mission.step(0.1, [0, 0], [0, 0, 0], 0.0)
    with pytest.raises(ValueError, match='t_s'):
        mission.step(math.nan, [0, 0, 0], [0, 0, 0], 0.0)
    assert mission.state is A
    # nothing was asked yet: the first good step asks to arm
    assert mission.step(0.1, [0, 0, 0], [0, 0, 0], 0.0).arm_request is True


def test_an_estimate_jump_on_the_step_after_an_abort_lands_from_where_it_is():
    # the abort leaves the landing to its next step; a jump on that step begins the landing
    # there, from the current height (it once moved only the landing point: the ramp kept the
    # values of no landing, and the setpoint fell at once to the floor below the ground)
    def abort_then_jump(sim: Kinematic) -> str:
        event = abort(sim)
        jumped((0.0, 10.0, 0.0))(sim)
        return event
    sim = Kinematic(triggers=[(A, 0.0, settled), (P, 0.5, give()), (W, 2.0, abort_then_jump)]
                    ).run()
    t, p, out = sim.first(L)
    assert t == sim.notes['jump t'] and p[2] > 2.0
    assert np.array_equal(out.setpoint.p_W[:2], sim.notes['jump to'][:2])
    descent = sim.mission.config.descent_speed_mps
    assert out.setpoint.p_W[2] == pytest.approx(sim.notes['jump to'][2], abs=descent * sim.dt)
    assert sim.states[-3:] == [L, D, M] and sim.outputs[-1].success is False


def test_a_gps_fix_before_the_first_step_is_not_counted():
    # with no estimate yet there is nowhere to hold at: such a fix does not arm the GPS
    # failsafe, and a mission with no fix after it flies (on eph alone) to the goal
    mission = Mission()
    mission.on_gps(0.0)
    sim = Kinematic(mission, triggers=[(A, 0.0, settled), (P, 0.5, give())]).run()
    assert not any('GPS lost' in e for _, e in sim.events)
    assert sim.states == NOMINAL and sim.outputs[-1].success is True

"""The mission state machine and waypoint follower of the quadcopter (ROS-free).

After the Udacity FCND mission (arm, plan, take off, fly the waypoints, land, disarm), with the
thesis' waypoints passed inside dead-bands so that the vehicle does not stop at intermediate
waypoints. The node feeds the inputs (``start``, ``on_armed``, ``on_plan``, ``abort``, the
holds for something outside the mission: ``on_planner_lost``, ``on_planner_back``,
``on_overloaded``, ``on_overload_cleared``, and the lidar's scans: ``on_scan``) and calls
``step`` with the state estimate at its control rate; ``step`` makes the transitions that
depend on time or the vehicle's state and returns a :class:`MissionOutput` (setpoint for the
cascade, arm or disarm request, goal for the planner, log line). Time is passed in as ``t_s``
[s]; nothing here reads a clock. Frames: ``map`` ENU, SI units.

``docs/mission.md`` is the specification: the states, every transition, the holds and the
failsafes (trigger, response, event, threshold), the landing and the waypoint follower; the
table-driven test (``test/quad_control/test_control_mission.py``) reads its tables.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, replace

import numpy as np

from quad_common.config_field import config_field, require, validate
from quad_control.cascade import Setpoint

#: Period of the repeated arm and disarm requests [s].
REQUEST_PERIOD_S = 1.0
#: Slack on time comparisons [s], so that sums of control periods meet their deadlines.
_TIME_EPS_S = 1e-6
#: Why the mission holds (``Hold.reason``): the position estimate lost, the planner lost, the
#: graph overloaded, the lidar lost (no scan), no path from the planner.
POSITION_LOST, PLANNER_LOST, OVERLOADED, LIDAR_LOST, NO_PATH = (
    'position lost', 'planner lost', 'graph overloaded', 'lidar lost', 'no path')
#: The mission's own holds (on the estimate and the plan) and those for something outside it
#: (``on_planner_lost``, ``on_overloaded``, the scans stopping; their own input ends them).
_OWN, _OUTSIDE = (POSITION_LOST, NO_PATH), (PLANNER_LOST, OVERLOADED, LIDAR_LOST)
#: Precedence of the holds: those of the lowest rank present are in effect, the others wait
#: (their clocks running); holds of one rank share their hover point.
_RANK = {POSITION_LOST: 0, PLANNER_LOST: 1, OVERLOADED: 1, LIDAR_LOST: 1, NO_PATH: 2}
#: Consecutive poses closer than this are one waypoint [m].
_DUPLICATE_M = 1e-6


class MissionState(str, enum.Enum):
    """The seven states of the mission (the values are the mission topic's strings)."""

    MANUAL = 'MANUAL'
    ARMING = 'ARMING'
    PLANNING = 'PLANNING'
    TAKEOFF = 'TAKEOFF'
    WAYPOINT = 'WAYPOINT'
    LANDING = 'LANDING'
    DISARMING = 'DISARMING'


_FLYING = (MissionState.TAKEOFF, MissionState.WAYPOINT, MissionState.LANDING)
_ARMED = (MissionState.PLANNING, *_FLYING)


@dataclass(frozen=True)
class MissionConfig:
    """Speeds, distances and timeouts of the mission; docs/mission.md says what each does."""

    cruise_speed_mps: float = config_field(
        5.0, 'm/s', 'speed along the path between waypoints (capped by max_safe_speed_mps)',
        gt=0.0)
    max_accel_mps2: float = config_field(
        3.0, 'm/s^2', 'deceleration of the speed profile before corners and the final stop',
        gt=0.0)
    deadband_m: float = config_field(
        1.0, 'm', 'dead-band radius at intermediate waypoints when hovering (FCND: 1.0 m)', ge=0.0)
    deadband_per_speed_s: float = config_field(
        0.3, 's', 'growth of the dead-band radius with speed', ge=0.0)
    safety_distance_m: float = config_field(1.0, 'm', 'safety distance at rest', ge=0.0)
    safety_distance_per_speed_s: float = config_field(
        0.5, 's', 'growth of the safety distance with speed', ge=0.0)
    planner_margin_m: float = config_field(
        5.0, 'm', "the planner's inflation margin; the cruise speed is capped so that the safety "
        'distance stays within it', gt=0.0)
    arrival_radius_m: float = config_field(
        0.2, 'm', 'final waypoint: land once horizontally this close ...', gt=0.0)
    land_speed_max_mps: float = config_field(
        1.0, 'm/s', '... and horizontally slower than this (FCND: 1.0 m/s)', gt=0.0)
    takeoff_fraction: float = config_field(
        0.95, '1', 'takeoff is done above this fraction of the flight height above the ground '
        '(FCND: 0.95)', gt=0.0, le=1.0)
    descent_speed_mps: float = config_field(1.0, 'm/s', 'descent speed of the landing', gt=0.0)
    disarm_altitude_m: float = config_field(
        0.1, 'm', "ground level: a path's first waypoint within this height above the ground is "
        "on the ground, and the flight height is the second's. Landing no longer disarms below "
        'it (FCND disarmed below 0.1 m): the disarm follows touchdown (touchdown_*)', gt=0.0)
    landing_floor_m: float = config_field(
        1.5, 'm', 'the landing ramp goes down to this far below the ground height, so that a '
        'vehicle whose ground height is estimated too high is still pushed to the ground (must '
        'exceed touchdown_stall_m)', gt=0.0)
    touchdown_speed_mps: float = config_field(
        0.2, 'm/s', 'touchdown: the vertical speed is below this ...', gt=0.0)
    touchdown_stall_m: float = config_field(
        0.5, 'm', '... and the landing setpoint more than this below the vehicle (commanded '
        'down, it does not follow) ...', gt=0.0)
    touchdown_time_s: float = config_field(
        0.5, 's', '... both for this long without a break; then LANDING -> DISARMING', gt=0.0)
    landing_grace_s: float = config_field(
        3.0, 's', 'with the position and the height lost (eph above eph_lost_m, epv above '
        'epv_lost_m), a landing lasting longer than its ramp to the floor plus this is taken as '
        'down (disarm): an estimate that drifts without GPS may never show the touchdown',
        gt=0.0)
    arm_timeout_s: float = config_field(
        5.0, 's', 'ARMING gives up (MANUAL, failed) when not armed within this time', gt=0.0)
    plan_timeout_s: float = config_field(
        10.0, 's', 'longest wait for a valid plan: on the ground it then disarms, in flight it '
        'lands', gt=0.0)
    corner_speed_fraction_at_90deg: float = config_field(
        0.5, '1', 'speed through a 90-degree corner as a fraction of the cruise speed (straight: '
        '1, hairpin: 0, piecewise linear in the turn angle)', ge=0.0, le=1.0)
    eph_degraded_m: float = config_field(
        0.3, 'm', 'horizontal position sigma above which the estimator counts as degraded (about '
        '2 s of GPS loss in flight with the default EKF; with GPS it is about 0.1 m)', gt=0.0)
    degraded_speed_mps: float = config_field(2.0, 'm/s', 'path speed cap while degraded', gt=0.0)
    eph_lost_m: float = config_field(
        0.6, 'm', 'horizontal position sigma above which the position counts as lost (about 4 s '
        'of GPS loss in flight): hold, then land', gt=0.0)
    epv_lost_m: float = config_field(
        0.4, 'm', 'vertical position sigma above which the height counts as lost too (without '
        'GPS or a barometer it is 0.6 m when a landing after the position-lost hold begins; with '
        'a barometer about 0.2 m): a landing with the position lost finds its touchdown on the '
        'fused height while epv is within this, and goes down by the clock only beyond it',
        gt=0.0)
    overload_timeout_s: float = config_field(
        5.0, 's', 'longest hold while the graph is overloaded before landing where it holds')
    position_lost_timeout_s: float = config_field(
        5.0, 's', 'longest hold on the inertial estimate before landing where it holds (the real '
        "position drifts from the estimate by metres within 10 s: the planner's margin is 5 m)",
        gt=0.0)
    position_jump_m: float = config_field(
        1.0, 'm', 'an estimate that moves between two steps by more than its velocity explains, '
        'by more than this ...', gt=0.0)
    position_jump_sigmas: float = config_field(
        3.0, '1', '... plus this many of its eph, has jumped (an estimator reset): land there',
        ge=0.0)
    arm_max_epv_m: float = config_field(
        0.5, 'm', 'preflight: arming waits until the vertical position sigma is within this (and '
        'eph within eph_degraded_m): the ground height is the estimate when it armed, and a '
        "fresh estimator's first fix is off by up to metres (GPS' vertical sigma is 2 m)", gt=0.0)
    gps_timeout_s: float = config_field(
        0.5, 's', 'no GPS fix fused by the estimator for longer than this (5 periods of the 10 '
        'Hz GPS), once one has been, in TAKEOFF or WAYPOINT: the position is lost, hold at the '
        'last fused fix on the inertial estimate (the position-lost hold)', gt=0.0)
    lidar_timeout_s: float = config_field(
        0.5, 's', 'no lidar scan for longer than this (5 periods of the 10 Hz lidar), once scans '
        'have come, in TAKEOFF or WAYPOINT: the lidar is lost, hold where it is', gt=0.0)
    lidar_lost_timeout_s: float = config_field(
        10.0, 's', 'longest hold for the lidar to come back before landing where it holds',
        gt=0.0)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'planner_margin_m', self.planner_margin_m > self.safety_distance_m,
                f'> safety_distance_m ({self.safety_distance_m!r}): no speed would be safe [m]')
        require(self, 'eph_lost_m', self.eph_lost_m > self.eph_degraded_m,
                f'> eph_degraded_m ({self.eph_degraded_m!r}) [m]')
        require(self, 'landing_floor_m', self.landing_floor_m > self.touchdown_stall_m,
                f'> touchdown_stall_m ({self.touchdown_stall_m!r}): the landing would never '
                'touch down [m]')

    def safety_distance(self, speed_mps: float) -> float:
        """Safety distance at ``speed_mps`` [m]: ``safety_distance_m + per_speed * |speed|``."""
        return self.safety_distance_m + self.safety_distance_per_speed_s * abs(speed_mps)

    @property
    def max_safe_speed_mps(self) -> float:
        """The cruise speed capped so that ``safety_distance(speed) <= planner_margin_m``
        [m/s]: ``min(cruise, (margin - base) / per_speed)`` (cruise when per_speed is 0)."""
        if self.safety_distance_per_speed_s <= 0.0:
            return self.cruise_speed_mps
        return min(self.cruise_speed_mps, (self.planner_margin_m - self.safety_distance_m)
                   / self.safety_distance_per_speed_s)

    def deadband_radius(self, speed_mps: float) -> float:
        """Dead-band radius at ``speed_mps`` [m]: ``deadband_m + per_speed * |speed|``."""
        return self.deadband_m + self.deadband_per_speed_s * abs(speed_mps)

    def corner_fraction(self, turn_rad: float) -> float:
        """Corner speed over cruise speed for a turn of ``turn_rad`` [rad] (0: straight on,
        pi: hairpin), piecewise linear through 1, ``corner_speed_fraction_at_90deg`` and 0."""
        x = min(max(abs(turn_rad) / (math.pi / 2), 0.0), 2.0)
        f90 = self.corner_speed_fraction_at_90deg
        return 1.0 + (f90 - 1.0) * x if x <= 1.0 else f90 * (2.0 - x)


@dataclass(frozen=True)
class Geofence:
    """Where the vehicle may be [m; map ENU]: east and north bounds (the map's) and a ceiling;
    setpoints stay ``margin_m`` inside."""

    east_m: tuple[float, float] = config_field(
        (-math.inf, math.inf), 'm; map', 'east bounds (min, max), more than 2 * margin_m apart',
        finite=False)
    north_m: tuple[float, float] = config_field(
        (-math.inf, math.inf), 'm; map', 'north bounds (min, max), more than 2 * margin_m apart',
        finite=False)
    ceiling_m: float = config_field(math.inf, 'm; map', 'highest point', finite=False)
    margin_m: float = config_field(2.0, 'm', 'how far inside the fence setpoints stay', ge=0.0)

    def __post_init__(self) -> None:
        validate(self)
        for name in ('east_m', 'north_m'):
            lo, hi = getattr(self, name)
            require(self, name, hi - lo > 2 * self.margin_m,
                    f'(min, max) with max - min > 2 * margin ({2 * self.margin_m:g} m) [m]')

    def contains(self, p: np.ndarray) -> bool:
        """Whether ``p`` is inside (on the boundary counts as inside)."""
        return (self.east_m[0] <= p[0] <= self.east_m[1]
                and self.north_m[0] <= p[1] <= self.north_m[1] and p[2] <= self.ceiling_m)

    def clamp(self, p: np.ndarray) -> np.ndarray:
        """``p`` moved ``margin_m`` inside the fence where it is not (a copy)."""
        m = self.margin_m
        return np.array([min(max(p[0], self.east_m[0] + m), self.east_m[1] - m),
                         min(max(p[1], self.north_m[0] + m), self.north_m[1] - m),
                         min(p[2], self.ceiling_m - m)])


@dataclass(frozen=True)
class MissionOutput:
    """What one ``Mission.step`` asks of the node."""

    state: MissionState
    """The state after this step's transitions (to publish)."""
    setpoint: Setpoint | None
    """For the cascade; None: motors idle (on the ground, not flying)."""
    arm_request: bool | None
    """True: ask the vehicle to arm, False: to disarm, None: nothing to ask this step."""
    goal_request: np.ndarray | None
    """The goal (E, N, U) [m] to send to the planner, on the step that enters PLANNING (the
    only request: there are no retries)."""
    event: str
    """'' or a line for the node's log describing a transition or a hold."""
    success: bool | None
    """On the step that returns to MANUAL: True after a normal landing at the goal, False after
    an abort or failure; otherwise None."""


@dataclass(frozen=True, eq=False)
class Hold:
    """One hold of the mission in TAKEOFF or WAYPOINT: hover at ``where``, and land there once
    the hold has lasted ``timeout_s``; see ``docs/mission.md``."""

    reason: str
    """Why: ``POSITION_LOST``, ``PLANNER_LOST``, ``OVERLOADED``, ``LIDAR_LOST`` or
    ``NO_PATH``."""
    since_s: float
    """When it began [s]."""
    where: np.ndarray | None
    """The hover point [m; map ENU]; None until the first step of the hold sets it to where it
    finds the vehicle."""
    timeout_s: float
    """How long it may last [s] ..."""
    then_land: str
    """... then it lands where it holds, this being why (the landing event's text)."""

    def expired(self, t_s: float) -> bool:
        """Whether the hold has lasted its timeout at ``t_s`` [s]."""
        return t_s - self.since_s >= self.timeout_s - _TIME_EPS_S


class Mission:
    """The state machine and waypoint follower; see ``docs/mission.md``."""

    def __init__(self, config: MissionConfig | None = None,
                 fence: Geofence | None = None) -> None:
        self.config = config or MissionConfig()
        self.fence = fence or Geofence()
        self._state = MissionState.MANUAL
        self._t_state = 0.0          # when the current state was entered [s]
        self._goal = np.zeros(3)
        self._armed = False          # the vehicle's arming state, as last reported
        self._failed = False         # aborted or failed: the mission's success is False
        self._request_t: float | None = None  # last arm or disarm request [s]
        self._p: np.ndarray | None = None     # last state estimate
        self._v = np.zeros(3)
        self._prev: tuple | None = None  # the last step's (t, p, v, eph), for jumps
        self._degraded = False       # eph above eph_degraded_m: slow
        self._eph_settled = False    # eph has been within eph_degraded_m since the start
        self._preflight_said = False  # the wait for a settled estimate was logged
        self._holds: list[Hold] = []  # sorted by _RANK (the first is in effect), then by age
        self._home = np.zeros(3)     # where it armed; z is the ground height
        self._yaw = 0.0              # yaw when armed, held throughout
        self._flight_z = 0.0         # takeoff target height [m; map z]
        self._landing_xy: np.ndarray | None = None  # None: set by the next step (abort)
        self._landing_z0 = 0.0
        self._landing_t0 = 0.0
        self._landing_blind = False
        self._touchdown_t: float | None = None  # since when the touchdown condition holds [s]
        self._scan_t: float | None = None  # the latest lidar scan's stamp [s]; None: none yet
        self._gps_t: float | None = None  # the latest GPS fix fused [s]; None: none yet
        self._gps_p: np.ndarray | None = None  # the estimate when it was fused
        self._set_path(np.zeros((0, 3)))

    # -- read-only views ------------------------------------------------------------------------
    @property
    def state(self) -> MissionState:
        """The current state."""
        return self._state

    @property
    def waypoints(self) -> np.ndarray:
        """The current path [m; map ENU], shape (N, 3) (empty while holding or before a plan)."""
        return self._W.copy()

    @property
    def target_index(self) -> int:
        """Index of the waypoint being flown to (0 before WAYPOINT)."""
        return self._i

    @property
    def passed_speeds(self) -> list[tuple[int, float]]:
        """(index, speed [m/s]) at each intermediate waypoint of the current path passed."""
        return list(self._passed)

    @property
    def overshot_waypoints(self) -> list[int]:
        """Intermediate waypoints passed beyond their segment's end, outside the dead-band."""
        return list(self._overshot)

    @property
    def holding(self) -> bool:
        """True while hovering for want of a plan (TAKEOFF or WAYPOINT)."""
        return self._hold_for(NO_PATH) is not None

    @property
    def goal(self) -> np.ndarray:
        """The goal of the current or last mission [m; map ENU]."""
        return self._goal.copy()

    # -- inputs ---------------------------------------------------------------------------------
    def start(self, goal_W: np.ndarray, t_s: float) -> str:
        """MANUAL -> ARMING for ``goal_W`` (E, N, U) [m]; returns the event text.

        ValueError for a goal that is not three finite numbers, or outside MANUAL.
        """
        t_s = _time(t_s)
        goal = np.asarray(goal_W, dtype=float)
        if goal.shape != (3,) or not np.isfinite(goal).all():
            raise ValueError(f'mission: the goal must be 3 finite numbers, got {goal_W!r}')
        if self._state is not MissionState.MANUAL:
            raise ValueError(f'mission: start() is only possible in MANUAL, not in '
                             f'{self._state.value}')
        self._goal = goal.copy()
        self._failed = False
        self._degraded = self._eph_settled = self._preflight_said = False
        self._end_holds(*_RANK)
        self._set_path(np.zeros((0, 3)))
        return self._goto(MissionState.ARMING, t_s, f'goal {_fmt(goal)}')

    def on_armed(self, armed: bool, t_s: float) -> None:
        """The vehicle's arming state (from the arm service's reply or the vehicle's status);
        the transitions it causes happen in the next ``step``."""
        _time(t_s)
        self._armed = bool(armed)

    def on_plan(self, waypoints_W: np.ndarray, t_s: float) -> str:
        """A path (N, 3) [m; map ENU] from the planner; returns '' or an event text.

        No poses (the planner found no path): PLANNING keeps waiting, TAKEOFF and WAYPOINT
        hold. A bad plan is rejected and changes nothing.
        """
        t_s = _time(t_s)
        try:
            W = np.array(waypoints_W, dtype=float)
        except (TypeError, ValueError):
            return 'plan rejected: not an array of numbers'
        state = self._state
        if W.size == 0:
            return self._no_path(t_s)
        if W.ndim != 2 or W.shape[1] != 3:
            return f'plan rejected: expected shape (N, 3), got {W.shape}'
        bad = int(np.count_nonzero(~np.isfinite(W)))
        if bad:
            return f'plan rejected: {bad} values are not finite (NaN or inf)'
        keep = np.ones(len(W), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(W, axis=0), axis=1) > _DUPLICATE_M
        W = W[keep]
        if len(W) < 2:
            return 'plan rejected: fewer than 2 distinct poses'
        if state not in (MissionState.PLANNING, MissionState.TAKEOFF, MissionState.WAYPOINT):
            return f'plan ignored in {state.value}'
        resumed = ' (hold ended)' if self.holding or self._hold_for(PLANNER_LOST) is not None \
            else ''
        self._resume(PLANNER_LOST)  # a plan comes from a planner that is there
        if state is MissionState.WAYPOINT:
            self._set_path(W)
            self._end_holds(NO_PATH)
            self._join()
            return (f'plan replaced{resumed}: {len(W)} waypoints, joined at waypoint '
                    f'{self._i}')
        flight_z = W[0, 2] if W[0, 2] - self._home[2] > self.config.disarm_altitude_m \
            else W[1, 2]
        if flight_z - self._home[2] <= self.config.disarm_altitude_m:
            return (f'plan rejected: flight height {flight_z - self._home[2]:.2f} m is not '
                    'above the ground')
        self._set_path(W)
        self._end_holds(NO_PATH)
        self._flight_z = float(flight_z)
        if state is MissionState.TAKEOFF:
            return f'plan replaced during takeoff{resumed}: {len(W)} waypoints'
        return self._goto(MissionState.TAKEOFF, t_s, f'plan of {len(W)} waypoints, flight '
                          f'height {flight_z - self._home[2]:.2f} m')

    def abort(self, t_s: float) -> str:
        """User abort: in flight land where it is, on the ground disarm; returns the event."""
        t_s = _time(t_s)
        state = self._state
        if state in (MissionState.MANUAL, MissionState.DISARMING):
            return f'abort: nothing to abort in {state.value}'
        self._failed = True
        self._end_holds(*_RANK)
        if state in (MissionState.ARMING, MissionState.PLANNING):
            return self._goto(MissionState.DISARMING, t_s, 'aborted on the ground')
        self._landing_xy = None  # where the next step finds it, also when it was holding
        return self._goto(MissionState.LANDING, t_s, 'aborted, landing where it is',
                          force=True)

    def on_planner_lost(self, t_s: float) -> str:
        """The planner is gone (its node died, or does not answer): in flight hold where the
        next step finds the vehicle, keeping the path; ``on_planner_back`` or a new plan
        resumes, and after ``plan_timeout_s`` without either it lands there (abort). Returns
        the event ('' when nothing changes)."""
        limit = self.config.plan_timeout_s
        if not self._hold_outside(PLANNER_LOST, _time(t_s), limit, f'planner not back within '
                                  f'{limit:g} s, landing where it holds'):
            return ''
        return (f'failsafe: planner lost: holding for up to {limit:g} s for it to come back, '
                'then landing')

    def on_planner_back(self, t_s: float) -> str:
        """The planner is there again: a hold for it ends and the path is flown on."""
        _time(t_s)
        return 'failsafe: planner back: resuming' if self._resume(PLANNER_LOST) else ''

    def on_overloaded(self, t_s: float, detail: str = '') -> str:
        """The graph has fallen behind (the controller acts on a stale estimate): in flight
        hold where the next step finds the vehicle, asking nothing fast of the controller;
        ``on_overload_cleared`` resumes, and after ``overload_timeout_s`` it lands there
        (abort). Returns the event ('' when nothing changes)."""
        limit = self.config.overload_timeout_s
        if not self._hold_outside(OVERLOADED, _time(t_s), limit, f'graph still overloaded '
                                  f'after {limit:g} s, landing where it holds'):
            return ''
        why = f' ({detail})' if detail else ''
        return (f'failsafe: graph overloaded{why}: holding for up to {limit:g} s, then '
                'landing')

    def on_overload_cleared(self, t_s: float) -> str:
        """The graph keeps up again: a hold for it ends and the path is flown on."""
        _time(t_s)
        return 'failsafe: graph keeps up again: resuming' if self._resume(OVERLOADED) else ''

    def on_scan(self, t_s: float) -> str:
        """A lidar scan of time ``t_s`` [s] (its stamp). From the first one on, ``step`` holds
        in TAKEOFF and WAYPOINT when none has come for ``lidar_timeout_s``; a scan no older
        than that at the hold's beginning ends the hold and the path is flown on. Returns the
        event ('' when nothing changes)."""
        t_s = _time(t_s)
        self._scan_t = t_s if self._scan_t is None else max(self._scan_t, t_s)
        hold = self._hold_for(LIDAR_LOST)
        if hold is None or hold.since_s - t_s > self.config.lidar_timeout_s + _TIME_EPS_S:
            return ''
        self._resume(LIDAR_LOST)
        return 'failsafe: lidar back: resuming'

    def on_gps(self, t_s: float) -> None:
        """The estimator fused a GPS fix (position or velocity) of time ``t_s`` [s] (the node:
        ``ekf/diagnostics``' stamp minus its ``gps_age_s``); the last step's estimate is
        taken as where that was (a fix before the first step, with no estimate yet, is not
        counted). From the first one on, ``step`` holds in TAKEOFF and WAYPOINT at the last
        one's estimate when none has come for ``gps_timeout_s``."""
        t_s = _time(t_s)
        if self._p is not None and (self._gps_t is None or t_s > self._gps_t):
            self._gps_t, self._gps_p = t_s, self._p.copy()

    # -- the step -------------------------------------------------------------------------------
    def step(self, t_s: float, p_W: np.ndarray, v_W: np.ndarray,
             yaw_rad: float, eph_m: float | None = None,
             epv_m: float | None = None) -> MissionOutput:
        """One period with the state estimate at ``t_s``: position [m] and velocity [m/s] in
        map ENU, yaw [rad], and the estimate's horizontal and vertical position sigmas
        ``eph_m``, ``epv_m`` [m] (None: unknown: no preflight wait, no position failsafe).
        ValueError for non-finite or wrongly sized input (nothing changes).
        """
        t_s = _time(t_s)
        p = np.array(p_W, dtype=float)
        v = np.array(v_W, dtype=float)
        if p.shape != (3,) or v.shape != (3,):
            raise ValueError(f'mission: p_W and v_W must have 3 values, got {p.shape} and '
                             f'{v.shape}')
        if not (np.isfinite(p).all() and np.isfinite(v).all() and math.isfinite(yaw_rad)):
            raise ValueError('mission: a state value is not finite')
        self._p, self._v = p, v
        before = self._state
        events = self._watch(t_s, p, v, eph_m)
        events += self._step_state(t_s, p, v, yaw_rad, eph_m, epv_m)
        entered = self._state if self._state is not before else None
        arm_request, preflight = self._arm_request(t_s, eph_m, epv_m)
        events.append(preflight)
        return MissionOutput(
            self._state, self._setpoint(t_s), arm_request,
            self._goal.copy() if entered is MissionState.PLANNING else None,  # the one request
            '; '.join(e for e in events if e),
            not self._failed if entered is MissionState.MANUAL else None)

    def _watch(self, t_s: float, p: np.ndarray, v: np.ndarray, eph: float | None
               ) -> list[str]:
        """The failsafes that watch the estimate in flight, before the state's own step: a
        jump (TAKEOFF, WAYPOINT, LANDING), the geofence and the position accuracy (TAKEOFF,
        WAYPOINT). Returns the events."""
        S = MissionState
        events = []
        jump = self._jump(t_s, p, v, eph)  # every step: it keeps the last estimate
        if jump is not None and self._state in _FLYING and self._armed:
            events.append(self._on_jump(t_s, p, jump))
        if self._state in (S.TAKEOFF, S.WAYPOINT) and self._armed:
            if not self.fence.contains(p):
                events.append('failsafe: ' + self._land(
                    self.fence.clamp(p)[:2], t_s, f'geofence breached at {_fmt(p)}, landing '
                    'inside it', _OWN))
            else:
                events += self._watch_position(t_s, p, eph)
                events += self._watch_lidar(t_s)
        return events

    def _step_state(self, t_s: float, p: np.ndarray, v: np.ndarray, yaw_rad: float,
                    eph: float | None, epv: float | None) -> list[str]:
        """The transitions of the current state that depend on time or the vehicle's state;
        returns the events."""
        S = MissionState
        state = self._state
        if state in _ARMED and not self._armed:
            self._failed = True
            return [self._goto(S.MANUAL, t_s, 'the vehicle disarmed unexpectedly')]
        if state in (S.TAKEOFF, S.WAYPOINT) and self._holds:
            return self._step_hold(t_s, p)
        match state:
            case S.ARMING:
                return self._step_arming(t_s, p, yaw_rad)
            case S.PLANNING:
                return self._step_planning(t_s)
            case S.TAKEOFF:
                return self._step_takeoff(t_s, p)
            case S.WAYPOINT:
                return self._step_waypoint(t_s, p, v)
            case S.LANDING:
                return self._step_landing(t_s, p, v, eph, epv)
            case S.DISARMING:
                return self._step_disarming(t_s)
        return []  # MANUAL: nothing until start()

    def _step_arming(self, t_s: float, p: np.ndarray, yaw_rad: float) -> list[str]:
        """ARMING: armed, record home and yaw and go PLANNING (the step asks the planner);
        not armed within ``arm_timeout_s``, give up."""
        c, S = self.config, MissionState
        if self._armed:
            self._home = p.copy()
            self._yaw = float(yaw_rad)
            return [self._goto(S.PLANNING, t_s, f'armed at {_fmt(p)}')]
        if t_s - self._t_state >= c.arm_timeout_s - _TIME_EPS_S:
            self._failed = True
            return [self._goto(S.MANUAL, t_s, f'not armed within {c.arm_timeout_s:g} s')]
        return []

    def _step_planning(self, t_s: float) -> list[str]:
        """PLANNING: no valid plan (``on_plan``) within ``plan_timeout_s``, disarm."""
        c = self.config
        if t_s - self._t_state >= c.plan_timeout_s - _TIME_EPS_S:
            self._failed = True
            return [self._goto(MissionState.DISARMING, t_s,
                               f'no valid plan within {c.plan_timeout_s:g} s')]
        return []

    def _step_takeoff(self, t_s: float, p: np.ndarray) -> list[str]:
        """TAKEOFF (not holding): above ``takeoff_fraction`` of the flight height, join the
        path (WAYPOINT)."""
        height = p[2] - self._home[2]
        if height > self.config.takeoff_fraction * (self._flight_z - self._home[2]):
            self._join()
            return [self._goto(MissionState.WAYPOINT, t_s, f'at {height:.2f} m, joined at '
                               f'waypoint {self._i} of {len(self._W)}')]
        return []

    def _step_waypoint(self, t_s: float, p: np.ndarray, v: np.ndarray) -> list[str]:
        """WAYPOINT (not holding): pass waypoints in their dead-bands; at the final one, slow
        enough, land there."""
        c = self.config
        self._advance(p, v)
        final = self._W[-1]
        if (self._i == len(self._W) - 1
                and math.hypot(*(final[:2] - p[:2])) < c.arrival_radius_m
                and math.hypot(*v[:2]) < c.land_speed_max_mps):
            self._begin_landing(final[:2], t_s)
            return [self._goto(MissionState.LANDING, t_s, 'at the final waypoint')]
        return []

    def _step_landing(self, t_s: float, p: np.ndarray, v: np.ndarray, eph: float | None,
                      epv: float | None) -> list[str]:
        """LANDING: disarm on touchdown (on the fused height: with the position lost too, as
        long as the height is kept), or, with the position and the height lost during the
        landing, once it has outlasted its ramp to the floor by ``landing_grace_s``."""
        c, S = self.config, MissionState
        if self._landing_xy is None:
            self._begin_landing(p[:2], t_s)
        events = []
        z_set, _ = self._landing_z(t_s)
        if z_set < p[2] - c.touchdown_stall_m and abs(v[2]) < c.touchdown_speed_mps:
            if self._touchdown_t is None:
                self._touchdown_t = t_s
            if t_s - self._touchdown_t >= c.touchdown_time_s - _TIME_EPS_S:
                events.append(self._goto(S.DISARMING, t_s, f'touched down (height '
                                         f'{p[2] - self._home[2]:.2f} m above home)'))
        else:
            self._touchdown_t = None
        # with the position and the height lost, the ramp's whole time to its floor and a
        # grace: taken as down (a height drifting without GPS or a barometer may never show a
        # touchdown; one that is kept shows it, and a vehicle slow to come down is not
        # disarmed in the air)
        if self._height_lost(eph, epv):
            self._landing_blind = True
        limit = (self._landing_z0 - float(self._home[2]) + c.landing_floor_m) \
            / c.descent_speed_mps + c.landing_grace_s
        if self._state is S.LANDING and self._landing_blind \
                and t_s - self._landing_t0 >= limit - _TIME_EPS_S:
            events.append('failsafe: ' + self._goto(
                S.DISARMING, t_s, f'no touchdown seen within {limit:.1f} s of landing: '
                'down by the clock (the estimate may be off)'))
        return events

    def _height_lost(self, eph: float | None, epv: float | None) -> bool:
        """Whether a landing cannot find its touchdown on the estimate: the position lost (eph
        above ``eph_lost_m``) and the height not known to be kept (epv unknown, or above
        ``epv_lost_m``). The channels are judged apart: a barometer keeps epv small while eph
        grows without GPS."""
        c = self.config
        return eph is not None and eph > c.eph_lost_m and (epv is None or epv > c.epv_lost_m)

    def _step_disarming(self, t_s: float) -> list[str]:
        """DISARMING: disarmed after a request, back to MANUAL (the mission's success)."""
        if not self._armed and self._request_t is not None:
            return [self._goto(MissionState.MANUAL, t_s, 'disarmed, mission '
                               + ('failed' if self._failed else 'succeeded'))]
        return []

    def _arm_request(self, t_s: float, eph: float | None, epv: float | None
                     ) -> tuple[bool | None, str]:
        """This step's request, True: arm, False: disarm, None: nothing (every
        ``REQUEST_PERIOD_S`` in ARMING and DISARMING; ARMING first waits for a settled
        estimate), and the event of that wait ('' but on its first step)."""
        c, S = self.config, MissionState
        settled = (eph is None or eph <= c.eph_degraded_m) and (
            epv is None or epv <= c.arm_max_epv_m)
        if self._state is S.ARMING and not self._armed and not settled:
            if self._preflight_said:
                return None, ''
            self._preflight_said = True
            return None, (f'preflight: waiting for the estimate to settle (eph '
                          f'{eph if eph is not None else math.nan:.2f} m, epv '
                          f'{epv if epv is not None else math.nan:.2f} m)')
        if self._state in (S.ARMING, S.DISARMING) and (
                self._request_t is None or t_s - self._request_t >= REQUEST_PERIOD_S
                - _TIME_EPS_S):
            self._request_t = t_s
            return self._state is S.ARMING, ''
        return None, ''

    # -- holds ----------------------------------------------------------------------------------
    def _hold_for(self, reason: str) -> Hold | None:
        return next((h for h in self._holds if h.reason == reason), None)

    def _begin_hold(self, reason: str, t_s: float, timeout_s: float, then_land: str,
                    where: np.ndarray | None = None) -> None:
        """Hold for ``reason`` from ``t_s``; holds of one rank share their hover point."""
        rank = _RANK[reason]
        if where is None:
            where = next((h.where for h in self._holds if _RANK[h.reason] == rank), None)
        at = sum(_RANK[h.reason] <= rank for h in self._holds)
        self._holds.insert(at, Hold(reason, t_s, where, timeout_s, then_land))

    def _hold_outside(self, reason: str, t_s: float, timeout_s: float, then_land: str
                      ) -> bool:
        """Hold for something outside the mission (in TAKEOFF or WAYPOINT); False if nothing
        changes."""
        if self._state not in (MissionState.TAKEOFF, MissionState.WAYPOINT) \
                or self._hold_for(reason) is not None:
            return False
        self._begin_hold(reason, t_s, timeout_s, then_land)
        return True

    def _resume(self, reason: str) -> bool:
        """End the hold for ``reason``; once no hold of its kind (``_OWN``, ``_OUTSIDE``) is
        left, WAYPOINT joins its path again. False if there was none."""
        hold = self._hold_for(reason)
        if hold is None:
            return False
        self._holds.remove(hold)
        kind = _OUTSIDE if reason in _OUTSIDE else _OWN
        if not any(h.reason in kind for h in self._holds) \
                and self._state is MissionState.WAYPOINT and len(self._W) >= 2 \
                and self._p is not None:
            self._join()
        return True

    def _end_holds(self, *reasons: str) -> None:
        self._holds = [h for h in self._holds if h.reason not in reasons]

    def _step_hold(self, t_s: float, p: np.ndarray) -> list[str]:
        """A step of TAKEOFF or WAYPOINT while holding. The holds of the first one's rank are
        in effect: without a hover point they get where this step finds the vehicle, and the
        first of them to have lasted its timeout lands there. The position-lost hold ends or
        lands on the estimate, in ``_watch_position``."""
        first = self._holds[0]
        if first.reason == POSITION_LOST:
            return []
        rank, events = _RANK[first.reason], []
        if first.where is None:
            where = p.copy()
            self._holds = [replace(h, where=where) if _RANK[h.reason] == rank else h
                           for h in self._holds]
            if first.reason == NO_PATH:
                events.append(f'holding: no path, hovering at {_fmt(p)} for up to '
                              f'{first.timeout_s:g} s, then landing')
        for hold in self._holds:
            if _RANK[hold.reason] == rank and hold.expired(t_s):
                events.append(self._land_from(hold, t_s))
                break
        return events

    def _land_from(self, hold: Hold, t_s: float) -> str:
        """A hold has lasted its timeout: land where it holds (the mission fails), ending the
        holds of its kind. Returns the event."""
        assert hold.where is not None
        event = self._land(hold.where[:2], t_s, hold.then_land,
                           _OUTSIDE if hold.reason in _OUTSIDE else _OWN)
        return event if hold.reason == NO_PATH else 'failsafe: ' + event

    def _land(self, xy: np.ndarray, t_s: float, why: str, ending: tuple[str, ...]) -> str:
        """Fail the mission and land at ``xy``, ending the holds for ``ending``; returns the
        transition's event."""
        self._failed = True
        self._end_holds(*ending)
        self._begin_landing(xy, t_s)
        return self._goto(MissionState.LANDING, t_s, why, force=True)

    # -- failsafes on the estimate --------------------------------------------------------------
    def _jump(self, t_s: float, p: np.ndarray, v: np.ndarray, eph: float | None
              ) -> float | None:
        """How far the estimate jumped since the last step beyond where its velocity took it
        [m], when that is more than ``position_jump_m`` plus ``position_jump_sigmas`` of the
        last step's eph (an estimator reset to a glitching GPS; a correction after a GPS loss
        stays within its sigmas); else None."""
        prev, self._prev = self._prev, (t_s, p.copy(), v.copy(), eph)
        if prev is None or eph is None or prev[3] is None:  # no sigma: no position failsafe
            return None
        t0, p0, v0, eph0 = prev
        d = float(np.linalg.norm(p - (p0 + v0 * max(t_s - t0, 0.0))))
        c = self.config
        bound = c.position_jump_m + c.position_jump_sigmas * (eph0 if eph0 is not None
                                                              and math.isfinite(eph0) else 0.0)
        return d if d > bound else None

    def _on_jump(self, t_s: float, p: np.ndarray, jump: float) -> str:
        """The estimate jumped in flight: the vehicle is not where the path assumed, so land
        where the estimate now is (no move to chase the jump); in LANDING, go on landing there.
        Returns the event."""
        why = f'failsafe: position estimate jumped {jump:.1f} m (an estimator reset)'
        if self._state is MissionState.LANDING:
            if self._landing_xy is None:  # aborted on the step before: the landing begins here
                self._begin_landing(p[:2], t_s)
            else:
                self._landing_xy = p[:2].copy()
            return f'{why}: landing where it now is'
        return f'{why}: ' + self._land(p[:2], t_s, 'landing where it now is', tuple(_RANK))

    def _watch_position(self, t_s: float, p: np.ndarray, eph: float | None) -> list[str]:
        """The position failsafes of a step in TAKEOFF or WAYPOINT (degraded: slow; lost: no
        GPS fix fused for ``gps_timeout_s``, or eph above ``eph_lost_m``: hold, then land);
        see ``docs/mission.md``. Returns the events."""
        c = self.config
        known = eph is not None and math.isfinite(eph)
        if known and not self._eph_settled:  # the estimator's start (its prior): not a loss
            self._eph_settled = eph <= c.eph_degraded_m
            known = False
        out = [self._watch_degraded(eph)] if known else []
        gps_age = None if self._gps_t is None else t_s - self._gps_t
        gps_lost = gps_age is not None and gps_age > c.gps_timeout_s + _TIME_EPS_S
        lost, limit = self._hold_for(POSITION_LOST), c.position_lost_timeout_s
        then_land = f'position estimate not back within {limit:g} s, landing where it holds'
        if lost is None and gps_lost:
            assert self._gps_p is not None  # set with _gps_t
            where = np.array([self._gps_p[0], self._gps_p[1], p[2]])
            self._begin_hold(POSITION_LOST, t_s, limit, then_land, where)
            out.append(f'failsafe: GPS lost (no fix fused for {gps_age:.2f} s > '
                       f'{c.gps_timeout_s:g} s): holding at the last fix {_fmt(where)} on the '
                       f'inertial estimate for up to {limit:g} s, then landing')
        elif lost is None and known and eph > c.eph_lost_m:
            self._begin_hold(POSITION_LOST, t_s, limit, then_land, p.copy())
            out.append(f'failsafe: position estimate lost (eph {eph:.2f} m > '
                       f'{c.eph_lost_m:g} m): holding on the inertial estimate for up to '
                       f'{limit:g} s, then landing')
        elif lost is not None and known and not self._degraded and not gps_lost:
            self._resume(POSITION_LOST)
            out.append(f'failsafe: position estimate back (eph {eph:.2f} m): resuming')
        elif lost is not None and (known or gps_lost) and lost.expired(t_s):
            out.append(self._land_from(lost, t_s))
        return out

    def _watch_degraded(self, eph: float) -> str:
        """The speed cap while eph is above ``eph_degraded_m``; returns the event."""
        c = self.config
        degraded = eph > c.eph_degraded_m
        if degraded == self._degraded:
            return ''
        self._degraded = degraded
        return (f'failsafe: estimator degraded (eph {eph:.2f} m > {c.eph_degraded_m:g} m): '
                f'speed limited to {c.degraded_speed_mps:g} m/s' if degraded else
                f'failsafe: estimator recovered (eph {eph:.2f} m): full speed')

    def _watch_lidar(self, t_s: float) -> list[str]:
        """The lidar failsafe of a step in TAKEOFF or WAYPOINT: no scan for longer than
        ``lidar_timeout_s`` since the last (once one has come) holds where this step finds
        the vehicle; what the last scan saw is the known-clear space, and braking from cruise
        stays inside it (docs/mission.md). Returns the event."""
        c = self.config
        if self._scan_t is None or t_s - self._scan_t <= c.lidar_timeout_s + _TIME_EPS_S:
            return []
        limit = c.lidar_lost_timeout_s
        if not self._hold_outside(LIDAR_LOST, t_s, limit, f'lidar not back within {limit:g} '
                                  's, landing where it holds'):
            return []
        return [f'failsafe: lidar lost (no scan for {t_s - self._scan_t:.2f} s > '
                f'{c.lidar_timeout_s:g} s): holding for up to {limit:g} s for it to come back, '
                'then landing']

    # -- internals ------------------------------------------------------------------------------
    def _goto(self, state: MissionState, t_s: float, why: str, force: bool = False) -> str:
        old = self._state
        if state is old and not force:
            return ''
        self._state = state
        self._t_state = t_s
        self._request_t = None
        return f'{old.value} -> {state.value}: {why}'

    def _no_path(self, t_s: float) -> str:
        state = self._state
        if state is MissionState.PLANNING:
            left = self.config.plan_timeout_s - (t_s - self._t_state)
            return f'planner found no path: still waiting ({max(left, 0.0):.1f} s left)'
        if state not in (MissionState.TAKEOFF, MissionState.WAYPOINT):
            return f'plan with no poses ignored in {state.value}'
        if self.holding:
            return 'planner found no path: still holding'
        limit = self.config.plan_timeout_s
        self._begin_hold(NO_PATH, t_s, limit, f'no valid plan within {limit:g} s, landing '
                         'where it holds')
        self._set_path(np.zeros((0, 3)))
        return 'planner found no path: holding'

    def _begin_landing(self, xy: np.ndarray, t_s: float) -> None:
        assert self._p is not None
        self._landing_xy = np.array(xy, dtype=float)
        self._landing_z0 = float(max(self._p[2], self._home[2]))
        self._landing_t0 = t_s
        self._touchdown_t = None
        self._landing_blind = False  # the position and the height lost during this landing

    def _landing_z(self, t_s: float) -> tuple[float, float]:
        """The landing ramp's height [m] and vertical velocity [m/s] at ``t_s``."""
        descent = self.config.descent_speed_mps
        z = self._landing_z0 - descent * (t_s - self._landing_t0)
        # below the lower of the ground height and the estimate: a ground height estimated too
        # high (a fresh estimator's z) is no floor above the ground
        low = float(self._home[2]) if self._p is None else min(float(self._home[2]),
                                                                float(self._p[2]))
        floor = low - self.config.landing_floor_m
        return (z, -descent) if z > floor else (floor, 0.0)

    def _set_path(self, W: np.ndarray) -> None:
        """Take a path and precompute its segments and the speed allowed at each waypoint."""
        self._W = W
        self._i = 0
        self._passed: list[tuple[int, float]] = []
        self._overshot: list[int] = []
        n = len(W)
        seg = np.diff(W, axis=0)
        self._seg_len = np.linalg.norm(seg, axis=1)
        self._unit = seg / self._seg_len[:, None] if n >= 2 else seg
        c = self.config
        cruise, a = c.max_safe_speed_mps, c.max_accel_mps2
        limits = np.zeros(n)
        for j in range(n - 2, 0, -1):
            turn = math.acos(min(max(float(self._unit[j - 1] @ self._unit[j]), -1.0), 1.0))
            limits[j] = min(cruise * c.corner_fraction(turn),
                            math.sqrt(limits[j + 1] ** 2 + 2 * a * self._seg_len[j]))
        self._limits = limits

    def _join(self) -> None:
        """Target the end of the segment nearest to the vehicle (the first of equals), then
        pass what lies within the dead-band."""
        assert self._p is not None
        W, p = self._W, self._p
        a, seg = W[:-1], W[1:] - W[:-1]
        s = np.clip(((p - a) * seg).sum(axis=1) / (self._seg_len ** 2), 0.0, 1.0)
        d = np.linalg.norm(a + s[:, None] * seg - p, axis=1)
        self._i = int(np.nonzero(d <= d.min() + 1e-9)[0][0]) + 1
        self._passed, self._overshot = [], []
        self._advance(p, self._v)

    def _advance(self, p: np.ndarray, v: np.ndarray) -> None:
        """Pass intermediate waypoints inside their dead-band (or already behind)."""
        speed = float(np.linalg.norm(v))
        r = self.config.deadband_radius(speed)
        W, n = self._W, len(self._W)
        while self._i < n - 1:
            i = self._i
            if np.linalg.norm(p - W[i]) <= r:
                self._passed.append((i, speed))
            elif (p - W[i - 1]) @ self._unit[i - 1] >= self._seg_len[i - 1]:
                self._passed.append((i, speed))
                self._overshot.append(i)
            else:
                break
            self._i += 1

    def _setpoint(self, t_s: float) -> Setpoint | None:
        """The setpoint of the state (``_target``), clamped inside the geofence."""
        sp = self._target(t_s)
        if sp is None:
            return None
        inside = self.fence.clamp(sp.p_W)
        moved = np.abs(inside - sp.p_W) > 0.0
        if not moved.any():
            return sp
        v = np.where(moved, 0.0, sp.v_W)
        return Setpoint(inside, v, np.where(moved, 0.0, sp.a_W), yaw_rad=sp.yaw_rad)

    def _target(self, t_s: float) -> Setpoint | None:
        S = MissionState
        if self._state in (S.TAKEOFF, S.WAYPOINT) and self._holds:
            where = self._holds[0].where
            assert where is not None  # set by this step (_step_hold)
            return Setpoint(where.copy(), yaw_rad=self._yaw)
        if self._state is S.TAKEOFF:
            return Setpoint(np.array([self._home[0], self._home[1], self._flight_z]),
                            yaw_rad=self._yaw)
        if self._state is S.WAYPOINT:
            return self._follow()
        if self._state is S.LANDING:
            z, vz = self._landing_z(t_s)
            assert self._landing_xy is not None
            return Setpoint(np.array([*self._landing_xy, z]), np.array([0.0, 0.0, vz]),
                            yaw_rad=self._yaw)
        return None

    def _follow(self) -> Setpoint:
        """The closest point of the current segment and the profile's speed along it."""
        assert self._p is not None
        i, W = self._i, self._W
        length, u = float(self._seg_len[i - 1]), self._unit[i - 1]
        s = min(max(float((self._p - W[i - 1]) @ u), 0.0), length)
        if i == len(W) - 1 and s >= length:
            return Setpoint(W[i].copy(), yaw_rad=self._yaw)
        c = self.config
        cap = min(c.max_safe_speed_mps, c.degraded_speed_mps) if self._degraded \
            else c.max_safe_speed_mps
        speed = min(cap, math.sqrt(self._limits[i] ** 2 + 2.0 * c.max_accel_mps2 * (length - s)))
        return Setpoint(W[i - 1] + s * u, speed * u, yaw_rad=self._yaw)


def _time(t_s: float) -> float:
    t = float(t_s)
    if not math.isfinite(t):
        raise ValueError(f'mission: t_s must be finite, got {t_s!r}')
    return t


def _fmt(p: np.ndarray) -> str:
    return '(' + ', '.join(f'{x:.2f}' for x in p) + ')'

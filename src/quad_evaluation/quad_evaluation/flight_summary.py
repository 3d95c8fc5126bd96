"""What a mission's bag says about the flight, measured against the true city (ROS-free core).

:func:`load_flight` reads a bag (``quad_bag.reader.read_messages``, the only place a
message is decoded) into numpy arrays, a :class:`FlightData`; :func:`summarize_flight` computes
the metrics of a :class:`FlightSummary` from them; :func:`summarize` does both. Nothing is
subsampled: the ground truth (125 Hz; 100 or 500 Hz in older bags: nothing here assumes a rate) is
used sample by sample, in vectorized chunks.

Time. Every time here is simulated time [s]: a message's header stamp, or, for a message
without one (``/mission/state``) and for when a message was *recorded*, its bag log time mapped
to simulated time through the ``/clock`` messages (log time -> clock value: the last clock
value recorded at or before that log time). Where the recorder got ``/clock`` later than other
topics, the stamps of ``/ground_truth/odom``, ``/odom`` and ``/setpoint`` (published at the
clock time they carry) extend the same map; a log time before any of them maps to the first
known simulated time.

Definitions (positions [m; map ENU], the ground at z = 0):

- ``sim_time_s``: first to last ground-truth stamp.
- ``flight_time_s``: first TAKEOFF state to the first DISARMING after it (``/mission/state``);
  without states, or without a DISARMING, the ground truth's first and last sample above
  ``AIRBORNE_ALTITUDE_M`` (0.3 m) stand in for the missing ends.
- ``path_length_m``: the length of the ground-truth polyline, every sample.
- ``min_clearance_m``: the minimum over every ground-truth sample of the signed distance from
  the vehicle's position to the nearest TRUE building box (Euclidean distance to the box when
  outside, minus the depth to the nearest face when inside): <= 0 is a collision.
- ``final_error_m``: 3D distance of the last ground-truth position to the goal (the ``goal``
  argument, else the last ``/goal_pose``).
- ``plans``: non-empty ``/plan`` messages; ``replans``: ``planner/stats`` events of kind repair
  or replan with status ok; repair latencies: ``time_ms`` of every repair or replan event that
  has one, percentiles by numpy's default (linear interpolation between order statistics,
  Hyndman and Fan's type 7).
- ``hover_time_s``: simulated time the vehicle spent airborne waiting for an answering plan.
  The requests are each ``/goal_pose`` (at its stamp) and each ``planner/stats`` event of kind
  repair or replan (at its stamp: the planner stamps a report and its plan with the time it
  planned from). The answer to a goal is the first ``/plan`` recorded after the goal; the
  answer to a repair or replan is the ``/plan`` with the same stamp (the first not already
  taken). An empty plan answers too. The wait of a request runs from its stamp to the
  simulated time at which its answer was *recorded* (the plan's log time mapped through
  ``/clock``), or to the end of the ground truth when no answer was recorded; the hover time
  is the measure of the union of the waits (overlapping waits count once) during which the
  ground truth was above ``AIRBORNE_ALTITUDE_M`` (each sample's altitude held until the next
  sample; no ground truth, not airborne). With the planner in lockstep the clock stops while
  it searches and the hover time is about zero; without, it is the planning latency felt in
  flight (docs/topics.md, "Simulated time"). A plan the recorder received late (transient
  local history delivered when it subscribed) counts from when it was recorded. A bag with
  ``/lockstep/planner`` reports was flown with the planner in lockstep: the clock could not
  pass a detection's time before the planner had answered it, so a repair's answer is taken
  at its own stamp, not when a busy recorder happened to log it (a recorder lagging behind a
  fast composed graph logged plans seconds of simulated time late).
- ``ekf_position_rmse_m`` / ``ekf_position_max_error_m``: ``/odom`` position against the ground
  truth at the same stamp (the truth interpolated linearly between its samples, exact where
  the stamps coincide), over the ``/odom`` samples inside the ground truth's time span; None
  without ``/odom``.
- ``faults``: one entry per injected fault (``/faults``, diagnostic_msgs/DiagnosticArray: one
  status per fault that started or ended, ``name`` the fault spec as typed, ``hardware_id`` the
  injecting node, ``message`` 'active' or 'ended' (else the level: WARN active, OK ended),
  key-values ``kind``, ``start_s``,
  ``duration_s`` ('inf' for open-ended), ``target``), in order of start: ``spec``, ``kind``,
  ``source``, ``target``, ``start_s`` (the stamp of its 'active' report, the simulated time it
  began; the planned ``start_s`` when that report was not recorded), ``end_s`` (the stamp of
  its 'ended' report; None when the bag holds none: still active at the end, or cut short),
  ``duration_s`` (planned; None for open-ended), ``position_m`` (the ground truth [m; map ENU]
  at ``start_s``: where the vehicle was when the fault began) and ``final_from_start_m`` (the
  horizontal distance from there to ``final_position_m``, where the flight ended: how far a
  failsafe took it); both None without ground truth. An 'ended' report closes the earliest
  open fault of the same spec and source; a report repeated verbatim counts once.
- ``failsafes``: every ``/mission/events`` message (std_msgs/String) whose text starts with
  ``failsafe: ``, ``{'t_s', 'text'}``, its time the log time mapped through ``/clock`` (the
  messages have no stamp).
- ``touchdown``: how the mission's last landing ended (its last ``LANDING -> DISARMING``
  event): ``'fused height'``, touched down as the estimate showed it (with the position lost
  too, while the height was kept), or ``'clock'``, taken as down by the clock with the position
  and the height lost; None without such an event.
- ``crashes``: what the ground truth (``/ground_truth/odom``: pose in ``map`` ENU, twist in
  ``base_link`` FLU, rotated here into ``map``) shows of a crash, each kind once at its first
  occurrence, in order of time (:func:`crash_events`); ``crash`` the first of them (None: no
  crash). The tilt is the angle between the body's z axis and the world's up; "on the ground"
  is a height within ``GROUND_TOLERANCE_M`` of the ground height, taken as the first
  ground-truth sample's height (the vehicle starts on the ground; roofs are not modelled, and a
  bag that starts in the air would take that height for the ground). Kinds: ``flip``, the first
  sample tilted more than ``FLIP_TILT_DEG``; ``impact``, the first sample on the ground whose
  downward speed, or that of the sample before it, exceeds ``IMPACT_SPEED_MPS`` (the simulator
  stops a vehicle at the ground, so the sample before holds the speed it arrived with when the
  ground truth's rate is too low to catch it inside the tolerance); ``not_upright``, the first
  run of samples on the ground slower than ``REST_SPEED_MPS`` and tilted more than
  ``NOT_UPRIGHT_TILT_DEG`` lasting ``REST_TIME_S`` or more (first to last sample), at its
  start. Each is ``{'kind', 't_s', 'detail'}``, ``detail`` the numbers as text. Collisions with
  buildings are ``collided``/``collision`` above, apart from these.
- timing health (:func:`timing_health`), from the last status (by stamp, then bag order) of
  ``/sim/diagnostics`` (status ``sim``: ``clock_rate``, ``control_periods`` from ``periods``,
  ``late_control_periods`` from ``late_commands``, ``missed_control_periods`` from
  ``missed_commands``, ``worst_lateness_ms``) and of ``/controller/diagnostics`` (status
  ``controller``: ``worst_estimate_age_ms``, ``stale_commands``); both carry running totals,
  so the last one is the whole flight. ``overload_warnings``: the stamps [s] of the controller
  statuses that went from OK to WARN or worse (the controller is taken to start OK, so a first
  status that warns counts). Each field is None when its topic is not in the bag (a bag
  recorded before these topics existed), or its key not in the status.
- ``bag_truncated``: the bag was cut short (a recorder killed; see quad_bag.reader):
  the summary covers what it holds, and ``notes`` says where it ends.

Bad input: a missing path or a file that is not a bag raises
``quad_bag.reader.BagError``; a bag without ``/ground_truth/odom`` a ValueError naming
the bag and the topic.
"""
from __future__ import annotations

import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quad_bag.reader import ReadStatus, read_messages
from quad_common.world import World, box_signed_distance
from quad_planning.pruning import path_length

TRUTH = '/ground_truth/odom'
ODOM = '/odom'
CLOCK = '/clock'
PLAN = '/plan'
STATS = '/planner/stats'
DETECTED = '/obstacles/detected'
STATE = '/mission/state'
SETPOINT = '/setpoint'
GOAL = '/goal_pose'
MARKERS = '/world/markers'
LOCKSTEP_PLANNER = '/lockstep/planner'
FAULTS = '/faults'
EVENTS = '/mission/events'
SIM_DIAGNOSTICS = '/sim/diagnostics'
CONTROLLER_DIAGNOSTICS = '/controller/diagnostics'
TOPICS = (TRUTH, ODOM, CLOCK, PLAN, STATS, DETECTED, STATE, SETPOINT, GOAL, MARKERS,
          LOCKSTEP_PLANNER, FAULTS, EVENTS, SIM_DIAGNOSTICS, CONTROLLER_DIAGNOSTICS)
#: The status each diagnostics topic's publisher names (the others in the array are skipped).
DIAGNOSTIC_NAMES = {SIM_DIAGNOSTICS: 'sim', CONTROLLER_DIAGNOSTICS: 'controller'}
#: A /mission/events text that reports a failsafe action starts with this.
FAILSAFE_PREFIX = 'failsafe: '
#: The mission's events that end a landing contain this; those of a landing taken as down by
#: the clock (the position and the height lost) also the second.
TOUCHDOWN_EVENT, CLOCK_TOUCHDOWN = 'LANDING -> DISARMING: ', 'down by the clock'
#: /faults status messages: a fault began, a fault ended.
FAULT_ACTIVE, FAULT_ENDED = 'active', 'ended'

#: Airborne means a ground-truth altitude above this [m] (the city's ground is z = 0; three
#: times the mission's 0.1 m disarm altitude, so a vehicle resting on the ground is not).
AIRBORNE_ALTITUDE_M = 0.3
#: planner/stats events that re-plan in flight (the planner node's event names).
REQUEST_EVENTS = ('repair', 'replan')
#: A detected voxel centre within this of a hidden box found it [m]: half the diagonal of the
#: scanner's 1 m voxel (0.87 m), rounded up.
DETECTION_TOLERANCE_M = 1.0
#: A setpoint this close to a plan segment lies on it [m] (the mission puts it exactly there).
ON_SEGMENT_M = 1e-3
#: A flip: the body's z axis tilted more than this from the world's up [deg]: past it the
#: rotors push the vehicle down, not up (issue 17's definition).
FLIP_TILT_DEG = 90.0
#: On the ground: a height within this of the ground height [m]. The simulator holds a vehicle
#: on the ground at exactly that height (a point body, z = 0); 0.1 m is the mission's
#: ``disarm_altitude_m`` (config/control.yaml, its ground level) and a third of
#: AIRBORNE_ALTITUDE_M, so a vehicle landing at 1 m/s has samples inside it at 10 Hz and more.
GROUND_TOLERANCE_M = 0.1
#: An impact: reaching the ground faster than this downward [m/s]. The controller sinks at most
#: ``cascade.max_descent_mps`` (2 m/s, config/control.yaml) and the mission lands at
#: ``mission.descent_speed_mps`` (1 m/s), slowing to a touchdown below 0.2 m/s: no landing
#: arrives faster than 2 m/s, and 3 m/s leaves 1 m/s of margin above the fastest commanded sink.
IMPACT_SPEED_MPS = 3.0
#: At rest: a ground-truth speed below this [m/s] (the mission's ``touchdown_speed_mps``) ...
REST_SPEED_MPS = 0.2
#: ... for at least this long [s] (the mission's ``touchdown_time_s``, PX4's land detector).
REST_TIME_S = 0.5
#: Not upright: at rest on the ground tilted more than this [deg]. A landing comes down level
#: and slowly, and the simulator keeps the attitude it touched down with (no legs level it): a
#: few degrees; 30 is well above that and below the 40 degrees (``cascade.max_tilt_rad``, 0.7
#: rad) the controller may tilt to in flight.
NOT_UPRIGHT_TILT_DEG = 30.0
#: The kinds of crash (``crashes``: each found once, at its first occurrence).
CRASH_KINDS = ('flip', 'impact', 'not_upright')
#: diagnostic_msgs/DiagnosticStatus OK (a level above it warns).
_LEVEL_OK = 0
#: visualization_msgs/Marker type and action of a building in /world/markers.
_CUBE, _ADD = 1, 0
_NS_PER_S = 1e9


# -- the data -------------------------------------------------------------------------------
@dataclass
class PlanRecord:
    """One ``/plan`` message."""

    stamp_s: float
    """Header stamp: the time the planner planned from [s]."""
    recorded_s: float
    """Simulated time at which the bag recorded it [s]."""
    waypoints_W: np.ndarray
    """Pruned waypoints (K, 3) [m; map ENU]; K = 0 for "no path"."""
    log_ns: int = 0
    """Bag log time [ns]."""


@dataclass
class GoalRecord:
    """One ``/goal_pose`` message."""

    stamp_s: float
    recorded_s: float
    goal_W: np.ndarray
    """The goal (3,) [m; map ENU]."""
    log_ns: int = 0
    """Bag log time [ns]."""


@dataclass
class FlightData:
    """The time series of a mission bag as arrays; times [s] simulated, positions [m; map ENU].

    ``stats`` holds one dict per ``planner/stats`` report: the status's key-values (numbers
    parsed: ``expansions`` an int, ``time_ms`` a float, ...), plus ``stamp_s``, ``recorded_s``,
    ``level`` and ``message``.
    """

    bag_dir: Path
    truth_t_s: np.ndarray
    """Ground-truth stamps (N,), increasing, unique."""
    truth_p_W: np.ndarray
    """Ground-truth positions (N, 3)."""
    truth_v_W: np.ndarray
    """Ground-truth velocities (N, 3) [m/s; map ENU]."""
    odom_t_s: np.ndarray
    """EKF odometry stamps (K,), increasing; empty without ``/odom``."""
    odom_p_W: np.ndarray
    """EKF positions (K, 3)."""
    odom_p_var: np.ndarray
    """EKF position variances, the covariance diagonal x, y, z (K, 3) [m^2]."""
    setpoint_t_s: np.ndarray
    """Setpoint stamps (S,) [s]."""
    setpoint_p_W: np.ndarray
    """Setpoint positions (S, 3); NaN rows for "no setpoint" (motors idle)."""
    setpoint_v_W: np.ndarray
    """Setpoint velocity feed-forward (S, 3) [m/s]; NaN rows when idle."""
    plans: list[PlanRecord]
    stats: list[dict[str, Any]]
    detections_W: np.ndarray
    """Centres of the detected voxels (M, 3)."""
    detection_t_s: np.ndarray
    """Stamp of the cloud each detected voxel came in (M,)."""
    states: list[tuple[float, str]]
    """(simulated time of the change, state) of every ``/mission/state`` message."""
    goals: list[GoalRecord]
    marker_world: World | None
    """The true city as ``/world/markers`` draws it (ids kept), None without markers."""
    clock_log_ns: np.ndarray
    """Log times of the log -> simulated time map [ns], increasing."""
    clock_sim_s: np.ndarray
    """Simulated times of that map [s], non-decreasing."""
    lockstep_planner: bool = False
    """The bag has ``/lockstep/planner`` reports: the planner ran in lockstep."""
    fault_reports: list[dict[str, Any]] = field(default_factory=list)
    """Every ``/faults`` status, in bag order, repeats removed: ``t_s`` (its stamp),
    ``spec``, ``source``, ``active`` (bool), ``kind``, ``start_s``, ``duration_s`` (inf when
    open-ended), ``target``, ``recorded_s``."""
    mission_events: list[tuple[float, str]] = field(default_factory=list)
    """(simulated time recorded, text) of every ``/mission/events`` message."""
    bag_truncated: bool = False
    """The bag was cut short (reader's ReadStatus)."""
    bag_notes: list[str] = field(default_factory=list)
    """What the reader found wrong with the bag's files."""
    truth_q_WB: np.ndarray = field(default_factory=lambda: np.zeros((0, 4)))
    """Ground-truth attitudes (N, 4), x, y, z, w, body (``base_link`` FLU) to ``map`` ENU."""
    sim_diagnostics: list[dict[str, Any]] = field(default_factory=list)
    """Every ``sim`` status of ``/sim/diagnostics`` (:func:`_diagnostic_report`), by stamp."""
    controller_diagnostics: list[dict[str, Any]] = field(default_factory=list)
    """Every ``controller`` status of ``/controller/diagnostics``, likewise."""

    def sim_time_at(self, log_ns: np.ndarray | int) -> np.ndarray:
        """Simulated time [s] at bag log times [ns] (see the module docstring)."""
        log_ns = np.asarray(log_ns, dtype=np.int64)
        if not len(self.clock_log_ns):
            return np.full(log_ns.shape, np.nan)
        index = np.searchsorted(self.clock_log_ns, log_ns, side='right') - 1
        return self.clock_sim_s[np.clip(index, 0, None)]


def _parse_value(text: str) -> Any:
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


def _float(text: str, default: float = math.nan) -> float:
    try:
        return float(text)
    except (TypeError, ValueError):
        return default


def _fault_report(msg: Any, status: Any) -> dict[str, Any]:
    """One /faults status as a dict (see FlightData.fault_reports); its time added later."""
    values = {kv.key: kv.value for kv in status.values}
    text = str(status.message).strip().lower()
    level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
    return {'t_s': _time_s(msg.header.stamp), 'spec': str(status.name),
            'source': str(status.hardware_id),
            'active': text == FAULT_ACTIVE or (text != FAULT_ENDED and level != 0),
            'kind': str(values.get('kind', '')), 'start_s': _float(values.get('start_s', '')),
            'duration_s': _float(values.get('duration_s', ''), math.inf),
            'target': str(values.get('target', ''))}


def _diagnostic_report(msg: Any, status: Any) -> dict[str, Any]:
    """A diagnostics status as a dict: its key-values (numbers parsed), ``stamp_s`` (the
    header's [s]), ``level`` (int) and ``message``; ``t_s`` and ``recorded_s`` added later."""
    values = {kv.key: _parse_value(kv.value) for kv in status.values}
    level = status.level[0] if isinstance(status.level, bytes) else int(status.level)
    return {**values, 'stamp_s': _time_s(msg.header.stamp), 'level': level,
            'message': str(status.message)}


def _time_s(stamp: Any) -> float:
    return int(stamp.sec) + int(stamp.nanosec) / _NS_PER_S


def _odometry_row(msg: Any) -> list[float]:
    """t, p (3), q (4, x y z w), v_B (3), position variances (3) of an Odometry."""
    pose, twist = msg.pose.pose, msg.twist.twist
    p, q, v = pose.position, pose.orientation, twist.linear
    cov = msg.pose.covariance
    return [_time_s(msg.header.stamp), p.x, p.y, p.z, q.x, q.y, q.z, q.w, v.x, v.y, v.z,
            cov[0], cov[7], cov[14]]


def _odometry_arrays(rows: list[list[float]]) -> tuple[np.ndarray, ...]:
    """(t, p_W, v_W, position variances, q_WB) sorted by stamp, one row per stamp (the
    last)."""
    from scipy.spatial.transform import Rotation

    a = np.array(rows, dtype=float).reshape(-1, 14)
    a = a[np.argsort(a[:, 0], kind='stable')]
    keep = np.ones(len(a), dtype=bool)
    keep[:-1] = np.diff(a[:, 0]) > 0  # of repeated stamps, the last
    a = a[keep]
    q, v_B = a[:, 4:8], a[:, 8:11]
    v_W = np.full_like(v_B, np.nan)
    good = np.linalg.norm(q, axis=1) > 1e-12
    if good.any():
        v_W[good] = Rotation.from_quat(q[good]).apply(v_B[good])  # scipy: (x, y, z, w), R_WB
    return a[:, 0], a[:, 1:4], v_W, a[:, 11:14], q


def _marker_world(msg: Any) -> World | None:
    rows = [(m.id, m.pose.position.x, m.pose.position.y, m.pose.position.z,
             m.scale.x, m.scale.y, m.scale.z)
            for m in msg.markers if m.type == _CUBE and m.action == _ADD]
    if not rows:
        return None
    a = np.array(rows, dtype=float)
    return World(a[:, 1:4], 0.5 * a[:, 4:7], ids=a[:, 0].astype(np.int64))


def load_flight(bag_dir: str | os.PathLike[str]) -> FlightData:
    """Read the mission topics of a bag (see the module docstring) into a FlightData.

    BagError for a missing path or one that is not a bag; ValueError naming the bag when it has
    no ``/ground_truth/odom``.
    """
    from quad_common.ros.conversions import cloud_points, has_estimate, path_points, pose_point
    from quad_control.conversions import setpoint_from_msg

    bag_dir = Path(bag_dir)
    truth: list[list[float]] = []
    odom: list[list[float]] = []
    time_pairs: list[tuple[int, float]] = []  # (log ns, simulated s)
    setpoints: list[tuple[float, np.ndarray, np.ndarray]] = []
    plans: list[tuple[float, int, np.ndarray]] = []
    stats: list[tuple[int, dict[str, Any]]] = []
    clouds: list[tuple[float, np.ndarray]] = []
    states: list[tuple[int, str]] = []
    goals: list[tuple[float, int, np.ndarray]] = []
    marker_world: World | None = None
    lockstep_planner = False
    faults: list[tuple[int, dict[str, Any]]] = []
    events: list[tuple[int, str]] = []
    diagnostics: dict[str, list[tuple[int, dict[str, Any]]]] = {
        topic: [] for topic in DIAGNOSTIC_NAMES}
    nan3 = np.full(3, np.nan)
    read_status = ReadStatus()
    for topic, log_ns, msg in read_messages(bag_dir, TOPICS, read_status):
        if topic == CLOCK:
            time_pairs.append((log_ns, _time_s(msg.clock)))
        elif topic in (TRUTH, ODOM):
            if not has_estimate(msg):  # the EKF still initializing
                continue
            row = _odometry_row(msg)
            (truth if topic == TRUTH else odom).append(row)
            time_pairs.append((log_ns, row[0]))
        elif topic == SETPOINT:
            try:
                stamp_ns, setpoint = setpoint_from_msg(msg)
            except ValueError:
                continue  # the controller ignores such a setpoint too
            setpoints.append((stamp_ns / _NS_PER_S,
                              nan3 if setpoint is None else setpoint.p_W,
                              nan3 if setpoint is None else setpoint.v_W))
            time_pairs.append((log_ns, stamp_ns / _NS_PER_S))
        elif topic == PLAN:
            plans.append((_time_s(msg.header.stamp), log_ns, path_points(msg)))
        elif topic == STATS:
            for status in msg.status:
                if status.name != 'planner':
                    continue
                values = {kv.key: _parse_value(kv.value) for kv in status.values}
                level = status.level  # a byte (rclpy maps the msg's byte to bytes)
                values.update(stamp_s=_time_s(msg.header.stamp), message=status.message,
                              level=level[0] if isinstance(level, bytes) else int(level))
                stats.append((log_ns, values))
        elif topic == DETECTED:
            try:
                clouds.append((_time_s(msg.header.stamp), cloud_points(msg)))
            except ValueError:
                continue  # a malformed cloud: the planner ignores it too
        elif topic == STATE:
            states.append((log_ns, str(msg.data)))
        elif topic == GOAL:
            goals.append((_time_s(msg.header.stamp), log_ns, pose_point(msg)))
        elif topic == MARKERS:
            marker_world = _marker_world(msg) or marker_world
        elif topic == LOCKSTEP_PLANNER:
            lockstep_planner = True
        elif topic == FAULTS:
            faults += [(log_ns, _fault_report(msg, s)) for s in msg.status]
        elif topic == EVENTS:
            events.append((log_ns, str(msg.data)))
        elif topic in DIAGNOSTIC_NAMES:
            diagnostics[topic] += [(log_ns, _diagnostic_report(msg, s)) for s in msg.status
                                   if s.name == DIAGNOSTIC_NAMES[topic]]
    if not truth:
        raise ValueError(f'{bag_dir}: the bag has no {TRUTH} messages; a flight summary needs '
                         'the ground truth')
    time_pairs.sort()
    clock_log_ns = np.array([log for log, _ in time_pairs], dtype=np.int64)
    clock_sim_s = np.maximum.accumulate(np.array([sim for _, sim in time_pairs], dtype=float))
    flight = FlightData(
        bag_dir=bag_dir, truth_t_s=np.zeros(0), truth_p_W=np.zeros((0, 3)),
        truth_v_W=np.zeros((0, 3)), odom_t_s=np.zeros(0), odom_p_W=np.zeros((0, 3)),
        odom_p_var=np.zeros((0, 3)),
        setpoint_t_s=np.array([s[0] for s in setpoints], dtype=float),
        setpoint_p_W=np.array([s[1] for s in setpoints], dtype=float).reshape(-1, 3),
        setpoint_v_W=np.array([s[2] for s in setpoints], dtype=float).reshape(-1, 3),
        plans=[], stats=[],
        detections_W=(np.vstack([c[1] for c in clouds]) if clouds else np.zeros((0, 3))),
        detection_t_s=(np.concatenate([np.full(len(c[1]), c[0]) for c in clouds])
                       if clouds else np.zeros(0)),
        states=[], goals=[], marker_world=marker_world, clock_log_ns=clock_log_ns,
        clock_sim_s=clock_sim_s, lockstep_planner=lockstep_planner,
        bag_truncated=read_status.truncated, bag_notes=list(read_status.notes))
    (flight.truth_t_s, flight.truth_p_W, flight.truth_v_W, _,
     flight.truth_q_WB) = _odometry_arrays(truth)
    flight.odom_t_s, flight.odom_p_W, _, flight.odom_p_var, _ = _odometry_arrays(odom)
    order = np.argsort(flight.setpoint_t_s, kind='stable')
    flight.setpoint_t_s = flight.setpoint_t_s[order]
    flight.setpoint_p_W, flight.setpoint_v_W = (flight.setpoint_p_W[order],
                                                flight.setpoint_v_W[order])
    at = flight.sim_time_at
    flight.plans = [PlanRecord(stamp, float(at(log)), points, log)
                    for stamp, log, points in plans]
    flight.stats = [{**values, 'recorded_s': float(at(log))} for log, values in stats]
    flight.states = [(float(at(log)), state) for log, state in states]
    flight.goals = [GoalRecord(stamp, float(at(log)), point, log) for stamp, log, point in goals]
    seen: set[tuple[Any, ...]] = set()
    for log, report in faults:
        key = (report['t_s'], report['spec'], report['source'], report['active'])
        if key not in seen:  # a repeat (a restarted recorder, a resent history) once
            seen.add(key)
            flight.fault_reports.append({**report, 'recorded_s': float(at(log))})
    flight.mission_events = [(float(at(log)), text) for log, text in events]
    flight.sim_diagnostics, flight.controller_diagnostics = (
        _timed_reports(flight, diagnostics[topic]) for topic in DIAGNOSTIC_NAMES)
    return flight


def _timed_reports(flight: FlightData,
                   reports: list[tuple[int, dict[str, Any]]]) -> list[dict[str, Any]]:
    """Diagnostics reports with ``recorded_s`` and ``t_s`` (the stamp; the recorded time for
    an unstamped one), sorted by ``t_s`` (stable: bag order among equal stamps)."""
    out = []
    for log, report in reports:
        recorded = float(flight.sim_time_at(log))
        stamp = report['stamp_s']
        out.append({**report, 'recorded_s': recorded,
                    't_s': stamp if stamp > 0.0 or not math.isfinite(recorded) else recorded})
    return sorted(out, key=lambda r: r['t_s'])


# -- geometry -------------------------------------------------------------------------------
def airborne(flight: FlightData) -> np.ndarray:
    """Whether each ground-truth sample is airborne (altitude > AIRBORNE_ALTITUDE_M)."""
    return flight.truth_p_W[:, 2] > AIRBORNE_ALTITUDE_M


def airborne_time(flight: FlightData, intervals: Iterable[tuple[float, float]]) -> float:
    """Airborne simulated time [s] inside the union of intervals (a, b) [s]: each ground-truth
    sample's state held until the next sample; none outside the ground truth's span."""
    t = flight.truth_t_s
    if len(t) < 2:
        return 0.0
    up = airborne(flight)[:-1].astype(float)
    cumulative = np.concatenate([[0.0], np.cumsum(up * np.diff(t))])
    total = 0.0
    for a, b in _union(intervals):
        total += float(np.interp(b, t, cumulative) - np.interp(a, t, cumulative))
    return total


def _union(intervals: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    merged: list[list[float]] = []
    for a, b in sorted((float(a), float(b)) for a, b in intervals if b > a):
        if merged and a <= merged[-1][1]:
            merged[-1][1] = max(merged[-1][1], b)
        else:
            merged.append([a, b])
    return [(a, b) for a, b in merged]


def plan_waits(flight: FlightData) -> list[dict[str, Any]]:
    """Every plan request with its answer (see ``hover_time_s`` in the module docstring).

    One dict per request, by request time: ``kind`` (goal, repair, replan), ``request_s``,
    ``answered_s`` (when the answer was recorded, None if never), ``wait_s`` (to the answer or
    the end of the ground truth) and ``airborne_wait_s`` (the part of it airborne) [s].
    """
    requests: list[tuple[float, int, str, int | None]] = []  # (time, order, kind, log ns)
    for goal in flight.goals:
        requests.append((goal.stamp_s, 0, 'goal', goal.log_ns))
    for stat in flight.stats:
        if stat.get('event') in REQUEST_EVENTS:
            requests.append((stat['stamp_s'], 1, str(stat['event']), None))
    taken = [False] * len(flight.plans)
    end = float(flight.truth_t_s[-1]) if len(flight.truth_t_s) else 0.0
    waits = []
    for request_s, _, kind, goal_log_ns in sorted(requests, key=lambda r: (r[0], r[1])):
        answer = None
        for j, plan in enumerate(flight.plans):
            if taken[j]:
                continue
            if (plan.log_ns > goal_log_ns if goal_log_ns is not None
                    else plan.stamp_s == request_s):
                answer = j
                break
        if answer is not None:
            taken[answer] = True
        answered = None if answer is None else flight.plans[answer].recorded_s
        if answer is not None and kind != 'goal' and flight.lockstep_planner:
            answered = flight.plans[answer].stamp_s  # time waited for it (module docstring)
        until = max(request_s, end if answered is None else answered)
        waits.append({'kind': kind, 'request_s': request_s, 'answered_s': answered,
                      'wait_s': until - request_s,
                      'airborne_wait_s': airborne_time(flight, [(request_s, until)])})
    return waits


def hover_time(flight: FlightData, waits: Sequence[dict[str, Any]] | None = None) -> float:
    """Airborne simulated time [s] spent waiting for an answering plan (module docstring)."""
    waits = plan_waits(flight) if waits is None else waits
    return airborne_time(flight, [(w['request_s'], w['request_s'] + w['wait_s'])
                                  for w in waits])


def state_intervals(flight: FlightData) -> list[tuple[float, float, str]]:
    """(start, end, state) of each mission state [s]; the last lasts to the end of the data."""
    end = max([float(flight.truth_t_s[-1]) if len(flight.truth_t_s) else 0.0,
               *(t for t, _ in flight.states)])
    out = []
    for k, (t, state) in enumerate(flight.states):
        until = flight.states[k + 1][0] if k + 1 < len(flight.states) else end
        out.append((t, until, state))
    return out


def fault_intervals(flight: FlightData) -> list[dict[str, Any]]:
    """The faults of the flight (``faults`` in the module docstring), in order of start."""
    faults: list[dict[str, Any]] = []
    for report in flight.fault_reports:
        key = (report['spec'], report['source'])
        open_ = [f for f in faults if (f['spec'], f['source']) == key and f['end_s'] is None]
        if report['active']:
            faults.append({'spec': report['spec'], 'kind': report['kind'],
                           'source': report['source'], 'target': report['target'],
                           'start_s': report['t_s'], 'end_s': None,
                           'duration_s': (report['duration_s']
                                          if math.isfinite(report['duration_s']) else None)})
        elif open_:
            open_[0]['end_s'] = max(report['t_s'], open_[0]['start_s'])
        else:  # its start was not recorded: the planned start stands in
            start = report['start_s'] if math.isfinite(report['start_s']) else report['t_s']
            faults.append({'spec': report['spec'], 'kind': report['kind'],
                           'source': report['source'], 'target': report['target'],
                           'start_s': min(start, report['t_s']), 'end_s': report['t_s'],
                           'duration_s': (report['duration_s']
                                          if math.isfinite(report['duration_s']) else None)})
    for fault in faults:
        fault.update(_where_fault_began(flight, fault['start_s']))
    return sorted(faults, key=lambda f: f['start_s'])


def _where_fault_began(flight: FlightData, t_s: float) -> dict[str, Any]:
    """``position_m`` and ``final_from_start_m`` of a fault that began at ``t_s``."""
    t, p = flight.truth_t_s, flight.truth_p_W
    if not len(t):
        return {'position_m': None, 'final_from_start_m': None}
    at = p[min(int(np.searchsorted(t, t_s)), len(t) - 1)]
    return {'position_m': at.tolist(),
            'final_from_start_m': float(np.linalg.norm(p[-1, :2] - at[:2]))}


def failsafe_events(flight: FlightData) -> list[dict[str, Any]]:
    """The failsafe actions of the mission (``failsafes`` in the module docstring)."""
    return [{'t_s': t, 'text': text} for t, text in flight.mission_events
            if text.startswith(FAILSAFE_PREFIX)]


def touchdown_method(flight: FlightData) -> str | None:
    """How the last landing ended (``touchdown`` in the module docstring)."""
    ends = [text for _, text in flight.mission_events if TOUCHDOWN_EVENT in text]
    if not ends:
        return None
    return 'clock' if CLOCK_TOUCHDOWN in ends[-1] else 'fused height'


# -- crashes and timing health --------------------------------------------------------------
def tilt_deg(q_WB: np.ndarray) -> np.ndarray:
    """Tilt [deg] of attitudes ``q_WB`` (N, 4), x, y, z, w, body (FLU) to world (ENU), of any
    norm: the angle between the body's z axis and the world's up, 0 level, 180 upside down
    (from R_WB[2, 2] = 1 - 2 (x^2 + y^2) / |q|^2); NaN for a zero quaternion."""
    q = np.asarray(q_WB, dtype=float).reshape(-1, 4)
    norm2 = (q * q).sum(axis=1)
    good = norm2 > 1e-12
    cos = np.full(len(q), np.nan)
    cos[good] = 1.0 - 2.0 * (q[good, 0] ** 2 + q[good, 1] ** 2) / norm2[good]
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


def _crash(kind: str, t_s: float, detail: str) -> dict[str, Any]:
    return {'kind': kind, 't_s': float(t_s), 'detail': detail}


def find_flip(t_s: np.ndarray, height_m: np.ndarray,
              tilt: np.ndarray) -> dict[str, Any] | None:
    """The first sample tilted past FLIP_TILT_DEG, as a crash (``crashes`` in the module
    docstring), or None; ``t_s`` (N,) [s], ``height_m`` (N,) above the ground [m], ``tilt``
    (N,) [deg]."""
    past = np.flatnonzero(tilt > FLIP_TILT_DEG)
    if not len(past):
        return None
    k = int(past[0])
    return _crash('flip', t_s[k], f'tilt {tilt[k]:.0f} deg at {t_s[k]:.2f} s, '
                                  f'{height_m[k]:.1f} m up ({np.nanmax(tilt):.0f} deg at most)')


def find_impact(t_s: np.ndarray, height_m: np.ndarray,
                v_W: np.ndarray) -> dict[str, Any] | None:
    """The first sample on the ground whose downward speed, or that of the sample before it,
    exceeds IMPACT_SPEED_MPS, as a crash, or None; ``height_m`` (N,) above the ground [m],
    ``v_W`` (N, 3) [m/s; map ENU]."""
    down = -np.asarray(v_W, dtype=float).reshape(-1, 3)[:, 2]
    before = np.concatenate([[np.nan], down[:-1]])
    arriving = np.fmax(down, before)  # NaN only where both are
    hits = np.flatnonzero((height_m <= GROUND_TOLERANCE_M) & (arriving > IMPACT_SPEED_MPS))
    if not len(hits):
        return None
    k = int(hits[0])
    return _crash('impact', t_s[k], f'{arriving[k]:.1f} m/s down onto the ground at '
                                    f'{t_s[k]:.2f} s')


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True in a boolean array."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(edges == 1).tolist(),
                    (np.flatnonzero(edges == -1) - 1).tolist(), strict=True))


def find_not_upright(t_s: np.ndarray, height_m: np.ndarray, v_W: np.ndarray,
                     tilt: np.ndarray) -> dict[str, Any] | None:
    """The first run of samples on the ground, slower than REST_SPEED_MPS and tilted more than
    NOT_UPRIGHT_TILT_DEG, lasting REST_TIME_S or more (first to last sample), as a crash at its
    start, or None; arguments as :func:`find_flip` and :func:`find_impact`."""
    speed = np.linalg.norm(np.asarray(v_W, dtype=float).reshape(-1, 3), axis=1)
    lying = ((height_m <= GROUND_TOLERANCE_M) & (speed < REST_SPEED_MPS)
             & (tilt > NOT_UPRIGHT_TILT_DEG))
    for a, b in _runs(lying):
        if t_s[b] - t_s[a] >= REST_TIME_S:
            return _crash('not_upright', t_s[a],
                          f'lying at {np.median(tilt[a:b + 1]):.0f} deg on the ground from '
                          f'{t_s[a]:.2f} s (at rest {t_s[b] - t_s[a]:.2f} s in that run)')
    return None


def crash_events(t_s: np.ndarray, p_W: np.ndarray, v_W: np.ndarray,
                 q_WB: np.ndarray) -> list[dict[str, Any]]:
    """Every kind of crash the ground truth shows, each at its first occurrence, in order of
    time (``crashes`` in the module docstring): ``t_s`` (N,) [s], ``p_W`` (N, 3) [m; map ENU],
    ``v_W`` (N, 3) [m/s; map ENU], ``q_WB`` (N, 4) x, y, z, w (an attitude of another length,
    none known: only impacts are found). The ground height is the first sample's."""
    t_s = np.asarray(t_s, dtype=float)
    if not len(t_s):
        return []
    p_W = np.asarray(p_W, dtype=float).reshape(-1, 3)
    height = p_W[:, 2] - p_W[0, 2]
    q_WB = np.asarray(q_WB, dtype=float).reshape(-1, 4)
    tilt = tilt_deg(q_WB) if len(q_WB) == len(t_s) else np.full(len(t_s), np.nan)
    found = [find_flip(t_s, height, tilt), find_impact(t_s, height, v_W),
             find_not_upright(t_s, height, v_W, tilt)]
    return sorted((c for c in found if c is not None), key=lambda c: c['t_s'])


def flight_crashes(flight: FlightData) -> list[dict[str, Any]]:
    """:func:`crash_events` of a flight's ground truth."""
    return crash_events(flight.truth_t_s, flight.truth_p_W, flight.truth_v_W,
                        flight.truth_q_WB)


def _optional(value: Any, kind: type) -> Any:
    """``value`` as ``kind`` (int or float), None when it is missing or not a number."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    if kind is int:
        return int(value) if math.isfinite(value) else None
    return float(value)


def overload_warnings(flight: FlightData) -> list[float] | None:
    """Stamps [s] at which the controller's status went from OK to WARN or worse (the first
    status counts when it warns); None without ``/controller/diagnostics``."""
    if not flight.controller_diagnostics:
        return None
    times, ok = [], True
    for report in flight.controller_diagnostics:
        warns = report['level'] > _LEVEL_OK
        if warns and ok:
            times.append(float(report['t_s']))
        ok = not warns
    return times


def timing_health(flight: FlightData) -> dict[str, Any]:
    """The timing fields of a FlightSummary (module docstring): from the last ``sim`` and
    ``controller`` statuses; None for what the bag does not hold."""
    sim = flight.sim_diagnostics[-1] if flight.sim_diagnostics else {}
    controller = flight.controller_diagnostics[-1] if flight.controller_diagnostics else {}
    return {'clock_rate': _optional(sim.get('clock_rate'), float),
            'control_periods': _optional(sim.get('periods'), int),
            'late_control_periods': _optional(sim.get('late_commands'), int),
            'missed_control_periods': _optional(sim.get('missed_commands'), int),
            'worst_lateness_ms': _optional(sim.get('worst_lateness_ms'), float),
            'worst_estimate_age_ms': _optional(controller.get('worst_estimate_age_ms'), float),
            'stale_commands': _optional(controller.get('stale_commands'), int),
            'overload_warnings': overload_warnings(flight)}


def interpolate_truth(flight: FlightData, t_s: np.ndarray) -> np.ndarray:
    """Ground-truth positions (len(t_s), 3) at the given times, interpolated linearly; NaN
    outside the ground truth's span."""
    t_s = np.asarray(t_s, dtype=float)
    t = flight.truth_t_s
    out = np.column_stack([np.interp(t_s, t, flight.truth_p_W[:, k]) for k in range(3)])
    out[(t_s < t[0]) | (t_s > t[-1])] = np.nan
    return out


def ekf_errors(flight: FlightData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t (K,), position error odom - truth (K, 3) [m], 1-sigma (K, 3) [m]) over the /odom
    samples inside the ground truth's span (empty without /odom)."""
    inside = ((flight.odom_t_s >= flight.truth_t_s[0])
              & (flight.odom_t_s <= flight.truth_t_s[-1]))
    t = flight.odom_t_s[inside]
    error = flight.odom_p_W[inside] - interpolate_truth(flight, t)
    sigma = np.sqrt(np.maximum(flight.odom_p_var[inside], 0.0))
    return t, error, sigma


def current_targets(flight: FlightData) -> tuple[np.ndarray, np.ndarray]:
    """(t (S,), the current target (S, 3)) at each setpoint: in WAYPOINT, the waypoint being
    flown to (the end of the plan segment the setpoint lies on, of the last plan recorded by
    then or, for the setpoints the mission made before taking that plan in, of the one before;
    of two segments, the one along the feed-forward); otherwise, or when the setpoint lies on
    no segment (a hold), the setpoint itself. NaN while the motors idle."""
    t, target = flight.setpoint_t_s, flight.setpoint_p_W.copy()
    in_waypoint = np.zeros(len(t), dtype=bool)
    if flight.states:
        for a, b, state in state_intervals(flight):
            if state == 'WAYPOINT':
                in_waypoint |= (t >= a) & (t < b)
    else:
        in_waypoint[:] = True
    plans = [p for p in flight.plans if len(p.waypoints_W) >= 2]
    for k, plan in enumerate(plans):
        until = plans[k + 1].recorded_s if k + 1 < len(plans) else np.inf
        rows = np.flatnonzero(in_waypoint & (t >= plan.recorded_s) & (t < until)
                              & np.isfinite(target[:, 0]))
        for candidate in (plan, plans[k - 1] if k else None):
            if candidate is None or not len(rows):
                break
            ends, on = _segment_ends(candidate.waypoints_W, flight.setpoint_p_W[rows],
                                     flight.setpoint_v_W[rows])
            target[rows[on]] = ends[on]
            rows = rows[~on]
    return t, target


def _segment_ends(W: np.ndarray, p: np.ndarray,
                  v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point p (P, 3) with direction v, (the end of the segment of W it lies on (the
    one most aligned with v; the later one on a tie), whether it lies on one)."""
    a, b = W[:-1], W[1:]
    ab = b - a
    length2 = (ab * ab).sum(axis=1)
    keep = length2 > 1e-12
    a, b, ab, length2 = a[keep], b[keep], ab[keep], length2[keep]
    s = np.clip(((p[:, None, :] - a[None]) * ab[None]).sum(axis=2) / length2[None], 0.0, 1.0)
    distance = np.linalg.norm(a[None] + s[..., None] * ab[None] - p[:, None, :], axis=2)
    speed = np.linalg.norm(v, axis=1, keepdims=True)
    unit_v = np.divide(v, speed, out=np.zeros_like(v), where=speed > 1e-9)
    align = (unit_v[:, None, :] * (ab / np.sqrt(length2)[:, None])[None]).sum(axis=2)
    score = np.where(distance <= ON_SEGMENT_M, align + 1e-9 * np.arange(len(a))[None], -np.inf)
    best = np.argmax(score, axis=1)
    return b[best], np.isfinite(score[np.arange(len(p)), best])


# -- the summary ----------------------------------------------------------------------------
@dataclass
class FlightSummary:
    """The metrics of one flight (module docstring); times [s] simulated, lengths [m]."""

    bag: str
    sim_time_s: float
    flight_time_s: float | None
    takeoff_s: float | None
    """When the flight began (first TAKEOFF, or first airborne sample) [s]."""
    landed_s: float | None
    """When it ended (DISARMING, or last airborne sample) [s]."""
    path_length_m: float
    start_position_m: list[float]
    final_position_m: list[float]
    goal_m: list[float] | None
    final_error_m: float | None
    min_clearance_m: float | None
    """Signed distance to the nearest true building, minimum over the flight; None without a
    world."""
    min_clearance_t_s: float | None
    nearest_building_id: int | None
    """The building nearest the vehicle at its minimum clearance."""
    collided: bool
    collision: dict[str, Any] | None
    """First sample inside a building: ``{'t_s': ..., 'building_id': ...}``."""
    crash: dict[str, Any] | None
    """The first crash the ground truth shows (:func:`crash_events`): ``{'kind': 'flip' |
    'impact' | 'not_upright', 't_s': ..., 'detail': text with the numbers}``; None: none."""
    crashes: list[dict[str, Any]]
    """Every kind of crash found, each at its first occurrence, in order of time."""
    landed_state: str | None
    """The last /mission/state."""
    mission_states: list[dict[str, Any]]
    """Every state change: ``{'t_s': ..., 'state': ...}``."""
    plans: int
    """Non-empty /plan messages."""
    replans: int
    """Repair or replan events with status ok."""
    first_plan_time_ms: float | None
    repair_latency_p50_ms: float | None
    repair_latency_p95_ms: float | None
    repair_latency_max_ms: float | None
    expansions_total: int
    allocations_total: int
    events: list[str]
    """Kind of each planner/stats event (plan, repair, replan), in order."""
    statuses: list[str]
    expansions: list[int]
    allocations: list[int]
    time_ms: list[float]
    hover_time_s: float
    plan_waits: list[dict[str, Any]]
    """Each plan request and its answer (:func:`plan_waits`)."""
    ekf_position_rmse_m: float | None
    ekf_position_max_error_m: float | None
    hidden_ids: list[int] = field(default_factory=list)
    hidden_detected: int | None = None
    """Hidden buildings with a detected voxel within DETECTION_TOLERANCE_M; None without a
    world or hidden ids."""
    detected_voxels: int = 0
    faults: list[dict[str, Any]] = field(default_factory=list)
    """Injected faults (:func:`fault_intervals`): spec, kind, source, target, start_s, end_s
    (None: no end recorded), duration_s (planned; None: open-ended), position_m and
    final_from_start_m (where the vehicle was when it began, how far from there it ended)."""
    failsafes: list[dict[str, Any]] = field(default_factory=list)
    """Failsafe actions of the mission (:func:`failsafe_events`): t_s, text."""
    touchdown: str | None = None
    """How the last landing ended (:func:`touchdown_method`): 'fused height' or 'clock'."""
    clock_rate: float | None = None
    """Simulated over wall time since time started [1] (the last /sim/diagnostics; in lockstep
    the real-time factor); None without that topic, as every timing field below."""
    control_periods: int | None = None
    """Control periods the simulator stepped."""
    late_control_periods: int | None = None
    """Periods whose motor command arrived after the simulator had stepped past them."""
    missed_control_periods: int | None = None
    """Periods stepped with no command for them (the last one held)."""
    worst_lateness_ms: float | None = None
    """The latest a command arrived after its period [ms]."""
    worst_estimate_age_ms: float | None = None
    """Oldest odometry a command acted on: command time minus odometry stamp [ms] (the last
    /controller/diagnostics)."""
    stale_commands: int | None = None
    """Commands computed on an estimate older than the controller's limit."""
    overload_warnings: list[float] | None = None
    """Stamps [s] at which the controller's status went from OK to WARN (estimate stale)."""
    bag_truncated: bool = False
    """The bag was cut short; ``notes`` says where."""
    notes: list[str] = field(default_factory=list)
    """What could not be measured, and why."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (non-finite numbers become None)."""
        return _plain(asdict(self))


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return _plain(value.tolist())
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _number(value: Any, default: float = math.nan) -> float:
    return float(value) if isinstance(value, (int, float)) else default


def summarize(bag_dir: str | os.PathLike[str], world: World | None = None,
              hidden_ids: Sequence[int] = (), goal: Sequence[float] | None = None,
              ) -> FlightSummary:
    """The metrics of the flight in a bag; ``world`` the TRUE city (default: rebuilt from
    /world/markers), ``goal`` (E, N[, U]) [m] (default: the last /goal_pose)."""
    return summarize_flight(load_flight(bag_dir), world, hidden_ids, goal)


def summarize_flight(flight: FlightData, world: World | None = None,
                     hidden_ids: Sequence[int] = (), goal: Sequence[float] | None = None,
                     ) -> FlightSummary:
    """:func:`summarize` of data already loaded."""
    notes: list[str] = []
    if flight.bag_truncated:
        notes.append('the bag is cut short (its recorder was killed): the summary covers what '
                     'it holds; ' + '; '.join(flight.bag_notes))
    elif flight.bag_notes:
        notes.append('bag: ' + '; '.join(flight.bag_notes))
    t, p = flight.truth_t_s, flight.truth_p_W
    world = world if world is not None else flight.marker_world
    hidden = sorted({int(i) for i in hidden_ids})

    up = np.flatnonzero(airborne(flight))
    first_up = float(t[up[0]]) if len(up) else None
    last_up = float(t[up[-1]]) if len(up) else None
    takeoff = next((s for s, state in flight.states if state == 'TAKEOFF'), None)
    landed = None
    if takeoff is not None:
        landed = next((s for s, state in flight.states if state == 'DISARMING' and s >= takeoff),
                      None)
    if not flight.states:
        notes.append(f'no {STATE}: flight time from the ground-truth altitude')
    takeoff = first_up if takeoff is None else takeoff
    if landed is None and takeoff is not None:
        landed = last_up
        if flight.states:
            notes.append('no DISARMING after TAKEOFF: the flight ends at the last airborne '
                         'sample')
    flight_time = (landed - takeoff) if takeoff is not None and landed is not None else None

    min_clearance = min_t = nearest_id = None
    collided, collision = False, None
    hidden_detected = None
    if world is not None and len(world):
        clearance, rows = world.nearest(p)
        k = int(np.argmin(clearance))
        min_clearance, min_t = float(clearance[k]), float(t[k])
        nearest_id = int(world.ids[rows[k]])
        inside = np.flatnonzero(clearance <= 0.0)
        if len(inside):
            collided = True
            collision = {'t_s': float(t[inside[0]]),
                         'building_id': int(world.ids[rows[inside[0]]])}
        if hidden:
            known = [i for i in hidden if i in set(world.ids.tolist())]
            if len(known) < len(hidden):
                notes.append(f'hidden ids not in the world: {sorted(set(hidden) - set(known))}')
            boxes = world.only(known)
            if len(flight.detections_W) and len(boxes):
                near = np.zeros(len(boxes), dtype=bool)
                for start in range(0, len(flight.detections_W), 4096):
                    d = box_signed_distance(flight.detections_W[start:start + 4096],
                                            boxes.lower, boxes.upper)
                    near |= (d <= DETECTION_TOLERANCE_M).any(axis=0)
                hidden_detected = int(near.sum())
            else:
                hidden_detected = 0
    else:
        notes.append(f'no world given and no {MARKERS} in the bag: clearance not measured')

    goal_W = None
    if goal is not None:
        goal_W = np.zeros(3)
        values = np.asarray(goal, dtype=float).reshape(-1)
        if len(values) not in (2, 3):
            raise ValueError(f'goal must be E,N or E,N,U [m], got {list(values)}')
        goal_W[:len(values)] = values
    elif flight.goals:
        goal_W = flight.goals[-1].goal_W
    final = p[-1]

    stats = flight.stats
    repairs = [s for s in stats if s.get('event') in REQUEST_EVENTS]
    latencies = np.array([_number(s.get('time_ms')) for s in repairs], dtype=float)
    latencies = latencies[np.isfinite(latencies)]
    p50, p95 = (np.percentile(latencies, [50, 95]).tolist() if len(latencies)
                else (None, None))
    first_plan = next((_number(s.get('time_ms')) for s in stats if s.get('event') == 'plan'),
                      None)
    expansions = [int(_number(s.get('expansions'), 0)) for s in stats]
    allocations = [int(_number(s.get('allocations'), 0)) for s in stats]

    waits = plan_waits(flight)
    crashes = flight_crashes(flight)
    rmse = max_error = None
    if len(flight.odom_t_s):
        _, error, _ = ekf_errors(flight)
        norm = np.linalg.norm(error, axis=1)
        if len(norm):
            rmse, max_error = float(np.sqrt(np.mean(norm ** 2))), float(norm.max())
        else:
            notes.append(f'{ODOM} does not overlap the ground truth in time')
    else:
        notes.append(f'no {ODOM} in the bag: EKF error not measured')

    return FlightSummary(
        bag=str(flight.bag_dir), sim_time_s=float(t[-1] - t[0]), flight_time_s=flight_time,
        takeoff_s=takeoff, landed_s=landed, path_length_m=path_length(p),
        start_position_m=p[0].tolist(), final_position_m=final.tolist(),
        goal_m=None if goal_W is None else np.asarray(goal_W, float).tolist(),
        final_error_m=None if goal_W is None else float(np.linalg.norm(final - goal_W)),
        min_clearance_m=min_clearance, min_clearance_t_s=min_t, nearest_building_id=nearest_id,
        collided=collided, collision=collision, crash=crashes[0] if crashes else None,
        crashes=crashes, landed_state=flight.states[-1][1] if flight.states else None,
        mission_states=[{'t_s': s, 'state': state} for s, state in flight.states],
        plans=sum(1 for plan in flight.plans if len(plan.waypoints_W)),
        replans=sum(1 for s in repairs if s.get('status') == 'ok'),
        first_plan_time_ms=first_plan,
        repair_latency_p50_ms=p50, repair_latency_p95_ms=p95,
        repair_latency_max_ms=float(latencies.max()) if len(latencies) else None,
        expansions_total=sum(expansions), allocations_total=sum(allocations),
        events=[str(s.get('event', '')) for s in stats],
        statuses=[str(s.get('status', '')) for s in stats],
        expansions=expansions, allocations=allocations,
        time_ms=[_number(s.get('time_ms')) for s in stats],
        hover_time_s=hover_time(flight, waits), plan_waits=waits,
        ekf_position_rmse_m=rmse, ekf_position_max_error_m=max_error, hidden_ids=hidden,
        hidden_detected=hidden_detected, detected_voxels=len(flight.detections_W),
        faults=fault_intervals(flight), failsafes=failsafe_events(flight),
        touchdown=touchdown_method(flight), **timing_health(flight),
        bag_truncated=flight.bag_truncated, notes=notes)

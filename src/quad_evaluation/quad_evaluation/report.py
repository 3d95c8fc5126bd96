"""The report of a mission bag: PNG plots and ``summary.md`` (matplotlib, headless; ROS-free).

:func:`write_report` reads the bag once (:func:`quad_evaluation.flight_summary.load_flight`),
computes its :class:`~quad_evaluation.flight_summary.FlightSummary` and writes into
``<bag>/report/`` (or ``out_dir``):

- ``top_view.png``: the city from above around the flown region, known buildings grey, the
  buildings hidden from the planner red, the voxels the lidar found purple, every plan (older
  ones faded, the last one bold), the flown ground truth, the start and the goal;
- ``altitude.png``: the ground-truth altitude (and setpoint, and EKF estimate) against time,
  the mission states shaded, each crash (flip, impact, not upright: ``FlightSummary.crashes``)
  a dark red vertical line at its time, named;
- ``target_distance.png``: the distance from the vehicle to its current target against time
  (the thesis' Fig. VIII.10), replans marked;
- ``ekf_error.png``: the EKF position error per axis with its 3-sigma band (only with
  ``/odom``);

  on these three time plots the injected faults (``/faults``) are hatched bands from their
  start to their end (to the end of the data when no end was recorded) and the failsafe
  actions (``/mission/events``) red vertical lines;
- ``planner_stats.png``: time, expansions and allocations of every planner event;

(a plot whose topic the bag lacks is not written, and summary.md says so)
- ``summary.md``: the metrics as a table (the crash, if any, next to the collision), the faults
  and failsafe actions, the timing health of the graph (``/sim/diagnostics``,
  ``/controller/diagnostics``; "not recorded" for a bag without them), and how to read each
  plot; ``summary.json``: the metrics as JSON (``FlightSummary.to_dict``).

A bag cut short (its recorder killed) is reported on as far as it goes; summary.md says so.

A ``fly.json`` in the bag's directory (or the one above it), as ``quad fly`` writes it (a JSON
object with any of ``world``, ``hidden_ids``, ``goal``, ``start``, ``planner``, ``mode``, at
its top level or under ``config``; the top level wins), supplies the world, hidden ids and goal
not given explicitly.
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.patches import Patch, Rectangle

from quad_common.world import World
from quad_evaluation import plots
from quad_evaluation.flight_summary import (
    REQUEST_EVENTS,
    FlightData,
    FlightSummary,
    current_targets,
    ekf_errors,
    failsafe_events,
    fault_intervals,
    interpolate_truth,
    load_flight,
    state_intervals,
    summarize_flight,
)

plt = plots.plt  # pyplot on the headless backend plots.py chose

REPORT_DIR = 'report'
FLY_JSON = 'fly.json'
#: The keys of fly.json used here, at its top level or under ``config``.
FLY_KEYS = ('world', 'hidden_ids', 'goal', 'start', 'planner', 'mode')
TOP_VIEW, ALTITUDE, TARGET, EKF, STATS = ('top_view.png', 'altitude.png', 'target_distance.png',
                                          'ekf_error.png', 'planner_stats.png')
#: One line per plot on how to read it, for summary.md.
PLOT_GUIDE = {
    TOP_VIEW: 'the city from above around the flown region (east right, north up, metres): grey '
              'the buildings the planner knew, red the ones hidden from it, purple dots the '
              'voxels the lidar found, thin blue lines the earlier plans (fainter = older), the '
              'bold blue line the last plan, black the path flown; a gap between black and '
              'red is the clearance kept from a building found in flight.',
    ALTITUDE: 'ground-truth altitude against simulated time, with the setpoint (and the EKF '
              'estimate when recorded); the shaded bands are the mission states, hatched '
              'bands the injected faults, red lines the failsafe actions, thick dark red lines '
              '(named beside them) the crashes: flip, impact, not upright.',
    TARGET: 'distance from the vehicle to its current target against simulated time (the '
            'thesis\' Fig. VIII.10): blue to the waypoint being flown to (it falls to the '
            'dead-band and jumps at each new waypoint; flat while hovering), orange to the '
            'setpoint itself (the tracking error); dotted vertical lines are the '
            'repairs/replans, hatched bands the injected faults, red lines the failsafe '
            'actions.',
    EKF: 'EKF position error (estimate minus truth) per axis against simulated time; the grey '
         'band is +-3 sigma from the filter\'s own covariance: a consistent filter stays '
         'inside; hatched bands are the injected faults, red lines the failsafe actions.',
    STATS: 'one bar per planner event (plan, repair, replan, in order): its search time, node '
           'expansions and allocations (log scale); a cross marks an event whose status was '
           'not ok.',
}
STATE_COLORS = {'MANUAL': '0.97', 'ARMING': '#fde9b0', 'PLANNING': '#fbd3a6',
                'TAKEOFF': '#cdeccd', 'WAYPOINT': '#d6e6f7', 'LANDING': '#e4d5f0',
                'DISARMING': '0.88'}
_HIDDEN_COLOR, _DETECTED_COLOR, _FLOWN_COLOR = 'tab:red', 'tab:purple', 'black'
_PLAN_COLOR = 'tab:blue'
_FAILSAFE_COLOR = 'tab:red'
_CRASH_COLOR = 'darkred'
#: Line style of each kind of crash on the altitude plot.
_CRASH_STYLES = {'flip': '-', 'impact': '--', 'not_upright': '-.'}
#: Colours of successive faults' bands (hatched, so they show over the mission states; red is
#: the failsafes').
_FAULT_COLORS = ('tab:purple', 'tab:brown', 'tab:olive', 'tab:cyan', 'tab:pink', 'tab:gray')
_VIEW_MARGIN_M = 25.0  # around the flown region in the top view (at least) [m]


# -- inputs ---------------------------------------------------------------------------------
def read_fly_json(bag_dir: str | os.PathLike[str]) -> tuple[dict[str, Any], Path | None]:
    """(the run's options, the file) from ``fly.json`` in the bag's directory or its parent;
    ({}, None) when there is none. ValueError naming the file for one that is not a JSON
    object or has a malformed world, hidden_ids or goal."""
    path = Path(bag_dir)
    run_dir = path if path.is_dir() else path.parent
    for folder in (run_dir, run_dir.parent):
        file = folder / FLY_JSON
        if file.is_file():
            break
    else:
        return {}, None
    try:
        options = json.loads(file.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f'{file}: not readable as JSON: {exc}') from None
    if not isinstance(options, dict):
        raise ValueError(f'{file}: expected a JSON object, got {type(options).__name__}')
    nested = options.get('config')  # quad fly nests the mission's settings under "config"
    if isinstance(nested, dict):
        options = {**{k: nested[k] for k in FLY_KEYS if k in nested},
                   **{k: options[k] for k in FLY_KEYS if k in options}}
    if 'world' in options and not isinstance(options['world'], str):
        raise ValueError(f'{file}: "world" must be a map name or path, got {options["world"]!r}')
    ids = options.get('hidden_ids', [])
    if not (isinstance(ids, list) and all(isinstance(i, int) and i >= 0 for i in ids)):
        raise ValueError(f'{file}: "hidden_ids" must be a list of building ids, got {ids!r}')
    for key in ('goal', 'start'):
        value = options.get(key)
        if value is not None and not (isinstance(value, list) and len(value) in (2, 3) and all(
                isinstance(v, (int, float)) and np.isfinite(v) for v in value)):
            raise ValueError(f'{file}: "{key}" must be [E, N] or [E, N, U] in metres, got '
                             f'{value!r}')
    return options, file


def _load_world(world: World | str | os.PathLike[str], base: Path | None) -> World:
    from quad_common.world_io import load_world

    if isinstance(world, World):
        return world
    path = Path(world)
    if base is not None and not path.is_absolute() and (base / path).is_file():
        path = base / path
    return load_world(path)


# -- plots ----------------------------------------------------------------------------------
def _rectangles(world: World, rows: np.ndarray) -> list[Any]:
    lo, hi = world.lower[rows], world.upper[rows]
    return [Rectangle((a[0], a[1]), b[0] - a[0], b[1] - a[1]) for a, b in zip(lo, hi,
                                                                             strict=True)]


def _view(flight: FlightData, extra: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(min, max) E, N corners of the top view: the flown region, start and goal, a margin."""
    points = np.vstack([flight.truth_p_W[:, :2], *(np.reshape(e, (-1, 3))[:, :2]
                                                   for e in extra)])
    lo, hi = points.min(axis=0), points.max(axis=0)
    margin = max(_VIEW_MARGIN_M, 0.08 * float((hi - lo).max()))
    return lo - margin, hi + margin


def plot_top_view(flight: FlightData, summary: FlightSummary, world: World | None,
                  hidden_ids: Sequence[int], path: Path) -> Path:
    """The top view (see PLOT_GUIDE)."""
    goal = np.array(summary.goal_m) if summary.goal_m is not None else None
    lo, hi = _view(flight, [goal] if goal is not None else [])
    span = hi - lo
    width = 10.0
    height = float(np.clip(width * span[1] / span[0], 5.0, 13.0))
    fig, ax = plt.subplots(figsize=(width, height))
    if world is not None and len(world):
        in_view = np.flatnonzero((world.upper[:, 0] >= lo[0]) & (world.lower[:, 0] <= hi[0])
                                 & (world.upper[:, 1] >= lo[1]) & (world.lower[:, 1] <= hi[1]))
        hidden = np.isin(world.ids[in_view], np.asarray(list(hidden_ids), dtype=np.int64))
        ax.add_collection(PatchCollection(_rectangles(world, in_view[~hidden]),
                                          facecolor='0.78', edgecolor='0.55', linewidth=0.4))
        if hidden.any():
            ax.add_collection(PatchCollection(_rectangles(world, in_view[hidden]),
                                              facecolor=_HIDDEN_COLOR, edgecolor=_HIDDEN_COLOR,
                                              alpha=0.45, linewidth=0.8))
            ax.plot([], [], 's', color=_HIDDEN_COLOR, alpha=0.45, ms=9,
                    label=f'hidden buildings ({len(list(hidden_ids))})')
        ax.plot([], [], 's', color='0.78', mec='0.55', ms=9, label='known buildings')
    voxels = flight.detections_W
    if len(voxels):
        ax.scatter(voxels[:, 0], voxels[:, 1], s=1.5, color=_DETECTED_COLOR, linewidths=0,
                   zorder=3, label=f'detected voxels ({len(voxels)})')
    plans = [p for p in flight.plans if len(p.waypoints_W)]
    for k, plan in enumerate(plans[:-1]):
        ax.plot(plan.waypoints_W[:, 0], plan.waypoints_W[:, 1], color=_PLAN_COLOR, lw=0.8,
                alpha=0.12 + 0.4 * k / max(len(plans) - 1, 1), zorder=4,
                label='earlier plans' if k == 0 else None)
    if plans:
        last = plans[-1].waypoints_W
        ax.plot(last[:, 0], last[:, 1], '-o', color=_PLAN_COLOR, lw=2.0, ms=3.5, zorder=5,
                label=f'last plan ({len(plans)} plans)')
    p = flight.truth_p_W
    ax.plot(p[:, 0], p[:, 1], color=_FLOWN_COLOR, lw=1.4, zorder=6,
            label=f'flown ({summary.path_length_m:.0f} m)')
    ax.plot(*p[0, :2], '^', color='tab:green', mec='black', ms=11, zorder=7, label='start')
    if goal is not None:
        ax.plot(*goal[:2], '*', color='gold', mec='black', ms=16, zorder=7, label='goal')
    if summary.min_clearance_t_s is not None:
        k = int(np.argmin(np.abs(flight.truth_t_s - summary.min_clearance_t_s)))
        ax.plot(*p[k, :2], 'x', color='black', ms=9, mew=2, zorder=7,
                label=f'min clearance {summary.min_clearance_m:.2f} m')
    ax.set_xlim(lo[0], hi[0])
    ax.set_ylim(lo[1], hi[1])
    ax.set_aspect('equal')
    ax.set_xlabel('east [m]')
    ax.set_ylabel('north [m]')
    ax.grid(alpha=0.25)
    ax.legend(loc='best', fontsize=8, framealpha=0.85)
    ax.set_title(f'{Path(summary.bag).name}: top view')
    return plots.save_figure(fig, path)


def _shade_states(ax: Any, flight: FlightData) -> None:
    """Mission states as shaded bands, named at the top where there is room."""
    intervals = state_intervals(flight)
    if not intervals:
        return
    t0, t1 = ax.get_xlim()
    seen = set()
    for a, b, state in intervals:
        if b <= a:
            continue
        ax.axvspan(a, b, color=STATE_COLORS.get(state, '0.9'), alpha=0.8, lw=0, zorder=0,
                   label=None if state in seen else state)
        seen.add(state)
        if (b - a) > 0.06 * (t1 - t0):
            ax.text(0.5 * (a + b), 0.98, state, transform=ax.get_xaxis_transform(),
                    ha='center', va='top', fontsize=8, color='0.3')
    ax.set_xlim(t0, t1)


def _shade_faults(ax: Any, flight: FlightData, label: bool = True) -> None:
    """Each fault as a hatched band from its start to its end (the end of the data when
    none was recorded); each failsafe action as a red vertical line."""
    t0, t1 = ax.get_xlim()
    for k, fault in enumerate(fault_intervals(flight)):
        color = _FAULT_COLORS[k % len(_FAULT_COLORS)]
        end = fault['end_s'] if fault['end_s'] is not None else max(t1, fault['start_s'])
        ax.axvspan(fault['start_s'], end, facecolor='none', edgecolor=color, hatch='//',
                   alpha=0.6, lw=0.8, zorder=1,
                   label=f'fault {fault["spec"]}' if label else None)
    failsafes = failsafe_events(flight)
    for k, event in enumerate(failsafes):
        ax.axvline(event['t_s'], color=_FAILSAFE_COLOR, lw=1.2, alpha=0.85, zorder=2,
                   label=f'failsafe ({len(failsafes)})' if label and k == 0 else None)
    ax.set_xlim(t0, t1)


def _mark_crashes(ax: Any, crashes: Sequence[dict[str, Any]]) -> None:
    """Each crash (``FlightSummary.crashes``) as a thick vertical line, named in the legend
    with its time and beside the line (the names of successive crashes at rising heights, so
    crashes a sample apart stay readable)."""
    for k, crash in enumerate(crashes):
        kind = str(crash['kind']).replace('_', ' ')
        ax.axvline(crash['t_s'], color=_CRASH_COLOR, lw=2.2,
                   ls=_CRASH_STYLES.get(str(crash['kind']), '-'), zorder=3,
                   label=f'crash: {kind} at {crash["t_s"]:.2f} s')
        ax.text(crash['t_s'], 0.03 + 0.3 * (k % 3), f'{kind} ', color=_CRASH_COLOR,
                transform=ax.get_xaxis_transform(), rotation=90, ha='right', va='bottom',
                fontsize=8, zorder=3)


def plot_altitude(flight: FlightData, path: Path,
                  crashes: Sequence[dict[str, Any]] = ()) -> Path:
    """Altitude against time with the mission states and the crashes (see PLOT_GUIDE)."""
    fig, ax = plt.subplots(figsize=(11, 4.2))
    ax.plot(flight.truth_t_s, flight.truth_p_W[:, 2], color='black', lw=1.3,
            label='ground truth')
    if len(flight.setpoint_t_s):
        ax.plot(flight.setpoint_t_s, flight.setpoint_p_W[:, 2], '--', color='tab:blue', lw=1.0,
                label='setpoint')
    if len(flight.odom_t_s):
        ax.plot(flight.odom_t_s, flight.odom_p_W[:, 2], color='tab:orange', lw=0.8,
                label='EKF estimate')
    ax.set_xlim(*_time_span(flight))
    top = float(np.nanmax(np.concatenate([flight.truth_p_W[:, 2], [1.0]])))
    ax.set_ylim(min(0.0, float(flight.truth_p_W[:, 2].min())), 1.15 * top + 0.3)  # room for
    _shade_states(ax, flight)                                                    # the names
    _shade_faults(ax, flight)
    _mark_crashes(ax, crashes)
    ax.set_xlabel('simulated time [s]')
    ax.set_ylabel('altitude [m]')
    ax.grid(alpha=0.3)
    ax.legend(loc='upper left', bbox_to_anchor=(1.01, 1.0), fontsize=8, framealpha=0.85)
    ax.set_title('altitude and mission states')
    return plots.save_figure(fig, path)


def _time_span(flight: FlightData) -> tuple[float, float]:
    times = [flight.truth_t_s[[0, -1]]]
    if len(flight.setpoint_t_s):
        times.append(flight.setpoint_t_s[[0, -1]])
    times = np.concatenate(times)
    return float(times.min()), float(times.max())


def _mark_replans(ax: Any, flight: FlightData) -> None:
    for kind in REQUEST_EVENTS:
        stamps = [s['stamp_s'] for s in flight.stats if s.get('event') == kind]
        for k, stamp in enumerate(stamps):
            ax.axvline(stamp, color=plots.EVENT_COLORS[kind], lw=0.7, alpha=0.55, ls=':',
                       label=f'{kind} ({len(stamps)})' if k == 0 else None)


def plot_target_distance(flight: FlightData, path: Path) -> Path:
    """Distance to the current target against time (see PLOT_GUIDE)."""
    t, target = current_targets(flight)
    truth = interpolate_truth(flight, t)
    fig, ax = plt.subplots(figsize=(11, 4.2))
    ax.plot(t, np.linalg.norm(truth - target, axis=1), color='tab:blue', lw=1.2,
            label='to the current waypoint')
    ax.plot(t, np.linalg.norm(truth - flight.setpoint_p_W, axis=1), color='tab:orange', lw=0.8,
            label='to the setpoint')
    _mark_replans(ax, flight)
    ax.set_xlim(*_time_span(flight))
    _shade_faults(ax, flight)
    ax.set_ylim(bottom=0)
    ax.set_xlabel('simulated time [s]')
    ax.set_ylabel('distance [m]')
    ax.grid(alpha=0.3)
    ax.legend(loc='upper right', fontsize=8, framealpha=0.85)
    ax.set_title('distance from the vehicle to its current target')
    return plots.save_figure(fig, path)


def plot_ekf_error(flight: FlightData, summary: FlightSummary, path: Path) -> Path:
    """EKF position error per axis with the 3-sigma band (see PLOT_GUIDE)."""
    t, error, sigma = ekf_errors(flight)
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for k, (ax, axis) in enumerate(zip(axes, 'ENU', strict=True)):
        ax.fill_between(t, -3 * sigma[:, k], 3 * sigma[:, k], color='0.8', lw=0,
                        label='+-3 sigma')
        ax.plot(t, error[:, k], color='tab:blue', lw=0.9, label='estimate - truth')
        if len(t):
            ax.set_xlim(float(t[0]), float(t[-1]))
        _shade_faults(ax, flight, label=k == 0)
        ax.set_ylabel(f'{axis} error [m]')
        ax.grid(alpha=0.3)
    axes[0].legend(loc='upper right', fontsize=8)
    axes[-1].set_xlabel('simulated time [s]')
    rmse = summary.ekf_position_rmse_m
    fig.suptitle('EKF position error' + (f' (RMSE {rmse:.3f} m, max '
                                         f'{summary.ekf_position_max_error_m:.3f} m)'
                                         if rmse is not None else ''))
    return plots.save_figure(fig, path)


def plot_planner_stats(flight: FlightData, path: Path) -> Path:
    """Time, expansions and allocations per planner event (see PLOT_GUIDE)."""
    stats = flight.stats
    index = np.arange(len(stats))
    kinds = [str(s.get('event', '')) for s in stats]
    colors = [plots.EVENT_COLORS.get(k, 'tab:gray') for k in kinds]
    failed = np.array([s.get('status') != 'ok' for s in stats], dtype=bool)
    fig, axes = plt.subplots(3, 1, figsize=(11, 7.5), sharex=True)
    for ax, key, label in zip(axes, ('time_ms', 'expansions', 'allocations'),
                              ('search time [ms]', 'expansions', 'allocations'), strict=True):
        values = np.array([float(s[key]) if isinstance(s.get(key), (int, float)) else 0.0
                           for s in stats])
        ax.bar(index, values, color=colors, width=0.8)
        if failed.any():
            ax.plot(index[failed], values[failed], 'x', color='black', ms=7, mew=1.5)
        if key != 'time_ms':
            plots.count_axis(ax)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3, axis='y')
    handles = [Patch(color=color, label=f'{kind} ({kinds.count(kind)})')
               for kind, color in plots.EVENT_COLORS.items() if kind in kinds]
    if handles:
        axes[0].legend(handles=handles, loc='upper right', fontsize=8)
    axes[-1].set_xlabel('planner event (in order)')
    axes[-1].xaxis.get_major_locator().set_params(integer=True)
    fig.suptitle('planner events')
    return plots.save_figure(fig, path)


# -- summary.md -----------------------------------------------------------------------------
def _fmt(value: Any, unit: str = '') -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        text = f'{value:.3f}' if np.isfinite(value) else 'n/a'
    elif isinstance(value, (list, tuple)):
        text = '(' + ', '.join(f'{v:.3f}' for v in value) + ')'
    else:
        text = str(value)
    return f'{text} {unit}'.rstrip()


def metric_rows(summary: FlightSummary) -> list[tuple[str, str]]:
    """(metric, value with unit) for the summary table."""
    s = summary
    collision = 'no'
    if s.collision is not None:
        collision = f'yes: building {s.collision["building_id"]} at {s.collision["t_s"]:.3f} s'
    clearance = _fmt(s.min_clearance_m, 'm')
    if s.min_clearance_m is not None:
        clearance += f' (building {s.nearest_building_id} at {s.min_clearance_t_s:.3f} s)'
    hidden = 'n/a'
    if s.hidden_detected is not None:
        hidden = f'{s.hidden_detected} of {len(s.hidden_ids)}'
    return [
        ('simulated time (ground truth)', _fmt(s.sim_time_s, 's')),
        ('flight time (takeoff to landing)', _fmt(s.flight_time_s, 's')),
        ('path length flown', _fmt(s.path_length_m, 'm')),
        ('start position (E, N, U)', _fmt(s.start_position_m, 'm')),
        ('final position (E, N, U)', _fmt(s.final_position_m, 'm')),
        ('goal (E, N, U)', _fmt(s.goal_m, 'm')),
        ('final error to the goal', _fmt(s.final_error_m, 'm')),
        ('last mission state', _fmt(s.landed_state)),
        ('minimum clearance to a true building', clearance),
        ('collision', collision),
        ('crash', crash_text(s)),
        ('plans published (non-empty)', _fmt(s.plans)),
        ('replans (repair/replan, ok)', _fmt(s.replans)),
        ('first plan search time', _fmt(s.first_plan_time_ms, 'ms')),
        ('repair latency p50', _fmt(s.repair_latency_p50_ms, 'ms')),
        ('repair latency p95', _fmt(s.repair_latency_p95_ms, 'ms')),
        ('repair latency max', _fmt(s.repair_latency_max_ms, 'ms')),
        ('expansions, all events', _fmt(s.expansions_total)),
        ('allocations, all events', _fmt(s.allocations_total)),
        ('hover time waiting for plans', _fmt(s.hover_time_s, 's')),
        ('EKF position RMSE', _fmt(s.ekf_position_rmse_m, 'm')),
        ('EKF position max error', _fmt(s.ekf_position_max_error_m, 'm')),
        ('hidden buildings detected', hidden),
        ('detected voxels', _fmt(s.detected_voxels)),
        ('faults injected', _fmt(len(s.faults))),
        ('failsafe actions', _fmt(len(s.failsafes))),
        ('bag complete', 'no: cut short (see the notes)' if s.bag_truncated else 'yes'),
    ]


def crash_text(summary: FlightSummary) -> str:
    """The Crash line: 'none', or each kind found with its numbers, the first first."""
    crashes = summary.crashes or ([summary.crash] if summary.crash is not None else [])
    if not crashes:
        return 'none'
    return '; then '.join(f'{c["kind"].replace("_", " ")}: {c["detail"]}' for c in crashes)


def timing_lines(summary: FlightSummary) -> list[str]:
    """The Timing section of summary.md: the graph's timing health, or that the bag has none."""
    s = summary
    lines = ['', '## Timing', '']
    if s.overload_warnings is None and all(v is None for v in (
            s.clock_rate, s.control_periods, s.late_control_periods, s.missed_control_periods,
            s.worst_lateness_ms, s.worst_estimate_age_ms, s.stale_commands)):
        return lines + ['Not recorded: the bag has no /sim/diagnostics or '
                        '/controller/diagnostics (it predates them).']
    warnings = 'n/a'
    if s.overload_warnings is not None:
        warnings = (f'{len(s.overload_warnings)}' + (': at ' + ', '.join(
            _fmt(t, 's') for t in s.overload_warnings) if s.overload_warnings else ''))
    rows = [('clock rate (simulated / wall time)', _fmt(s.clock_rate)),
            ('control periods stepped', _fmt(s.control_periods)),
            ('late control periods (command after the step)', _fmt(s.late_control_periods)),
            ('missed control periods (no command, the last held)',
             _fmt(s.missed_control_periods)),
            ('worst command lateness', _fmt(s.worst_lateness_ms, 'ms')),
            ('worst estimate age (command time - odometry stamp)',
             _fmt(s.worst_estimate_age_ms, 'ms')),
            ('commands on a stale estimate', _fmt(s.stale_commands)),
            ('overload warnings (controller OK to WARN)', warnings)]
    lines += ['| measure | value |', '|---|---|']
    lines += [f'| {name} | {value} |' for name, value in rows]
    lines += ['', 'From the last /sim/diagnostics and /controller/diagnostics (running totals); '
              'n/a: not in the bag. In lockstep the clock rate is the real-time factor; in '
              'real time it should be 1.']
    return lines


def fault_lines(summary: FlightSummary) -> list[str]:
    """The Faults and Failsafes sections of summary.md (none without either)."""
    lines = []
    if summary.faults:
        lines += ['', '## Faults', '', '| fault | kind | from | target | start | end | planned '
                  'duration | ended from where it began |', '|---|---|---|---|---|---|---|---|']
        for f in summary.faults:
            end = (_fmt(f['end_s'], 's') if f['end_s'] is not None
                   else 'not ended (active at the end of the bag)')
            planned = _fmt(f['duration_s'], 's') if f['duration_s'] is not None else 'open-ended'
            lines.append(f'| `{f["spec"]}` | {f["kind"] or "?"} | {f["source"] or "?"} | '
                         f'{f["target"] or "-"} | {_fmt(f["start_s"], "s")} | {end} | '
                         f'{planned} | {_fmt(f.get("final_from_start_m"), "m")} |')
    if summary.failsafes:
        lines += ['', '## Failsafe actions', '']
        lines += [f'- {_fmt(e["t_s"], "s")}: {e["text"]}' for e in summary.failsafes]
    return lines


def summary_markdown(summary: FlightSummary, plots_written: Sequence[str],
                     context: dict[str, Any], notes: Sequence[str]) -> str:
    """The text of summary.md."""
    lines = [f'# Flight report: {Path(summary.bag).name}', '']
    for key, value in context.items():
        lines.append(f'- {key}: {value}')
    lines += ['', '## Metrics', '', '| metric | value |', '|---|---|']
    lines += [f'| {name} | {value} |' for name, value in metric_rows(summary)]
    lines += ['', 'Times are simulated time; percentiles are numpy\'s default (linear '
              'interpolation). Hover time: airborne time between each plan request (the goal, '
              'each repair/replan) and the recording of the plan that answered it '
              '(quad_evaluation.flight_summary).']
    lines += fault_lines(summary)
    lines += timing_lines(summary)
    lines += ['', '## Plots', '']
    lines += [f'- `{name}`: {PLOT_GUIDE[name]}' for name in plots_written]
    if notes:
        lines += ['', '## Notes', '']
        lines += [f'- {note}' for note in notes]
    return '\n'.join(lines) + '\n'


# -- the report -----------------------------------------------------------------------------
def write_report(bag_dir: str | os.PathLike[str], out_dir: str | os.PathLike[str] | None = None,
                 world: World | str | os.PathLike[str] | None = None,
                 hidden_ids: Sequence[int] = (), goal: Sequence[float] | None = None,
                 ) -> list[Path]:
    """Write the plots, ``summary.md`` and ``summary.json`` of a mission bag; returns their
    paths. ``world``: the TRUE city (a World, or a map name or path), else fly.json's, else
    rebuilt from /world/markers; ``hidden_ids`` and ``goal`` (E, N[, U] [m]) likewise from
    fly.json when not given (the goal else the last /goal_pose). Errors as
    :func:`quad_evaluation.flight_summary.load_flight`, and ValueError for a bad fly.json or map.
    """
    bag_path = Path(bag_dir)
    options, fly_file = read_fly_json(bag_path)
    base = fly_file.parent if fly_file is not None else None
    flight = load_flight(bag_path)
    if world is None and options.get('world'):
        world = options['world']
    true_world = _load_world(world, base) if world is not None else flight.marker_world
    hidden = list(hidden_ids) or list(options.get('hidden_ids', []))
    if goal is None and options.get('goal') is not None:
        goal = options['goal']
    summary = summarize_flight(flight, true_world, hidden, goal)

    out = Path(out_dir) if out_dir is not None else (
        (bag_path if bag_path.is_dir() else bag_path.parent) / REPORT_DIR)
    out.mkdir(parents=True, exist_ok=True)
    written = [plot_top_view(flight, summary, true_world, summary.hidden_ids, out / TOP_VIEW),
               plot_altitude(flight, out / ALTITUDE, summary.crashes)]
    notes = list(summary.notes)
    for name, present, missing, plot in (
            (TARGET, len(flight.setpoint_t_s), '/setpoint',
             lambda: plot_target_distance(flight, out / TARGET)),
            (EKF, len(flight.odom_t_s), '/odom (EKF)',
             lambda: plot_ekf_error(flight, summary, out / EKF)),
            (STATS, len(flight.stats), '/planner/stats',
             lambda: plot_planner_stats(flight, out / STATS))):
        if present:
            written.append(plot())
        else:
            (out / name).unlink(missing_ok=True)  # not a stale one from an earlier report
            notes.append(f'`{name}` not written: the bag has no {missing} messages.')

    first = flight.stats[0] if flight.stats else {}
    context = {'bag': f'`{flight.bag_dir}`'}
    if flight.bag_truncated:
        context['bag status'] = ('TRUNCATED (its recorder was killed): this report covers what '
                                 'it holds')
    if fly_file is not None:
        context['run options'] = f'`{fly_file}`'
    if true_world is None:
        context['world'] = 'none (not given, no /world/markers in the bag)'
    else:
        source = ('rebuilt from /world/markers' if world is None
                  else world if isinstance(world, (str, os.PathLike)) else 'given')
        context['world'] = (f'{source} ({len(true_world)} buildings, '
                            f'{len(summary.hidden_ids)} hidden)')
    planner = first.get('algorithm', options.get('planner'))
    mode = first.get('mode', options.get('mode'))
    if planner is not None or mode is not None:
        context['planner'] = f'{planner or "?"} in {mode or "?"}'
    if options.get('start') is not None:
        context['start (fly.json)'] = _fmt([float(v) for v in options['start']], 'm')
    markdown = summary_markdown(summary, [p.name for p in written], context, notes)
    (out / 'summary.md').write_text(markdown, encoding='utf-8')
    (out / 'summary.json').write_text(json.dumps(summary.to_dict(), indent=2) + '\n',
                                      encoding='utf-8')
    return [*written, out / 'summary.md', out / 'summary.json']

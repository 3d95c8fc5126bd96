"""The flight runner: one full-stack mission through the city, launched, recorded, judged.

``fly(config, record_dir)`` builds the graph (sim, scan, EKF, controller, mission, planner) of a
:class:`FlyConfig`, launches it through the launcher with the recorder (one process per node,
or composed), and runs until the mission ends (the vehicle disarmed at the goal, or the mission
failed), the vehicle hits a true building (the sim stops: the mission fails and says which
building), a node fails, or ``timeout_s`` seconds of wall time pass. Then it reads the bag and
returns the summary, and leaves in the bag's directory ``fly.json`` (the mission's settings and
the summary), ``graph.yaml`` (the graph it launched) and ``launch.log`` (every node's output).

Settings left out come from ``config/missions/default.yaml``: the default city, a route across
buildings missing from the planner's map. In lockstep (the default) simulated time waits for
every node, the planner included, so a run depends on its seed only; ``realtime`` runs the clock
at wall speed instead, and planning latency is then felt in flight.

Bad settings raise :class:`~quad_bringup.arguments.UsageError` before anything is launched.
The summary's ``exit_code``: 0 landed at the goal, 3 the mission failed (collision, crash, no
path, timeout, landing elsewhere), 1 a node failed. ``quad fly`` (``quad_bringup.commands.fly``)
is the command line over this module; ``quad compare`` flies it several times.
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from quad_bag.reader import BagError
from quad_bringup.arguments import EXIT_ERROR, EXIT_FAILED, EXIT_OK, load_map, usage_error
from quad_bringup.graph import load_graph
from quad_bringup.launcher import Launcher
from quad_common.json_text import dumps_json
from quad_common.param_file import coerce_like
from quad_common.paths import ConfigNotFoundError, config_dir, resolve_config_file
from quad_common.world_io import world_path
from quad_evaluation.flight_summary import summarize
from quad_planning.search import ALGORITHMS
from quad_sim.faults import FaultSpecError, parse_faults

#: The mission file the defaults come from (config/missions/).
DEFAULT_MISSION = 'default'
PLANNERS = ALGORITHMS  # the planning core's names: dstar_lite, astar
FLY_MODES = ('grid2d', 'grid3d', 'prm')
#: Subscribers each topic must have before the sim starts the clock (the recorder is one).
START_SUBSCRIBERS = {'imu/data': 3, 'gps/fix': 2, 'magnetic_field': 2,  # EKF, controller
                     'air_pressure': 2,  # EKF
                     'ground_truth/odom': 2,  # scan
                     'odom': 4,  # controller, mission, planner
                     'setpoint': 2, 'plan': 2, 'goal_pose': 2, 'obstacles/detected': 2,
                     'motor_commands': 2, 'lockstep/planner': 2, 'lockstep/scan': 2,
                     'scan/points': 2}  # mission (its lidar failsafe, from the first scan)
#: Simulated time between /clock messages in lockstep [s]: no node needs it per period.
CLOCK_PERIOD_S = 0.02
#: Topics whose publishers mean another simulation runs on this ROS domain: a flight there
#: would take its messages (two sims' clocks and sensors mixed) and lose its own.
GRAPH_TOPICS = ('/clock', '/imu/data', '/motor_commands')
#: How long the check listens for them [s]: Fast DDS finds a running graph within 0.2-1.8 s
#: (measured), up to its 3 s announcement period; a busy domain ends the wait at once.
DOMAIN_CHECK_S = 3.5
#: Nodes a ``node-crash`` fault may kill, and those the launcher restarts when they die (the
#: failsafe table in docs/faults.md says what each crash does to the flight).
CRASHABLE_NODES = ('sim', 'scan', 'ekf', 'planner', 'controller', 'mission', 'recorder')
RESTARTABLE_NODES = ('scan', 'planner', 'controller')
#: The control loop's processes run above the others (graph ``priority``: their niceness), as
#: PX4 runs its rate controller above everything else: a machine overloaded by the rest (an
#: estimator, a planner, a CPU hog at nice -10) leaves the vehicle its rate and attitude loops,
#: and the controller reports the estimate going stale. The sim is the physical world, which
#: never waits. (Below 0 needs the right to raise priorities, as root; else they run at 0.)
CONTROL_LOOP_NODES, CONTROL_LOOP_PRIORITY = ('sim', 'controller'), -15
#: A landing further than this from the goal is a failed mission [m] (the mission lands where
#: its estimate says the goal is: a wrong estimate lands elsewhere).
LANDING_TOLERANCE_M = 1.0
#: Files ``quad fly`` writes next to the bag.
FLY_JSON, GRAPH_YAML, LAUNCH_LOG = 'fly.json', 'graph.yaml', 'launch.log'


@dataclass
class FlyConfig:
    """One mission: where, what the planner does not know, how it plans, how it runs."""

    world: str
    """The true city: a colliders.csv path or a name in config/worlds/."""
    start: list[float]
    """E, N, U [m; map]: where the vehicle stands."""
    goal: list[float]
    """E, N, U [m; map]: where it lands."""
    hidden_ids: list[int] = field(default_factory=list)
    """Buildings missing from the planner's map (found by the lidar in flight)."""
    planner: str = 'dstar_lite'
    mode: str = 'grid2d'
    resolution_m: float = 1.0
    resolution_3d_m: float = 2.0
    seed: int = 0
    composed: bool = False
    realtime: bool = False
    timeout_s: float = 1800.0
    faults: list[str] = field(default_factory=list)
    """Faults to inject, ``KIND@T[:DURATION]`` each (quad_sim.faults)."""

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form (fly.json)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__}

    @property
    def resolution(self) -> float:
        """The planner's cell size in its mode [m]."""
        return self.resolution_3d_m if self.mode == 'grid3d' else self.resolution_m


#: What each mission setting must be (the kind of FlyConfig's field; ``coerce_like``'s rules).
_MISSION_KINDS = {'world': 'default_city', 'start': (0.0,), 'goal': (0.0,), 'hidden_ids': (0,),
                  'faults': ('',)}
#: Largest seed and building id a ROS integer parameter carries.
_INT64_MAX = 2**63 - 1


def load_mission(name: str = DEFAULT_MISSION) -> dict[str, Any]:
    """The settings of a mission file (config/missions/NAME.yaml, or a path), each of its
    FlyConfig field's kind; UsageError naming the file and the setting for anything else."""
    try:
        path = resolve_config_file(name, 'missions')
        data = yaml.safe_load(path.read_text(encoding='utf-8'))
    except (ConfigNotFoundError, OSError, yaml.YAMLError, ValueError, RecursionError) as exc:
        # ValueError: not UTF-8, a bad date, a 5000-digit integer; RecursionError: nesting
        raise usage_error(f'mission file {name!r}: {exc}') from exc
    if not isinstance(data, dict):
        raise usage_error(f'mission file {path}: expected a mapping of settings')
    fields = FlyConfig.__dataclass_fields__
    unknown = sorted(str(k) for k in data if k not in fields)
    if unknown:
        raise usage_error(f'mission file {path}: unknown setting(s) {", ".join(unknown)}')
    settings: dict[str, Any] = {}
    for key, value in data.items():
        try:
            value = coerce_like(_MISSION_KINDS.get(key, fields[key].default), value, key)
        except ValueError as exc:
            raise usage_error(f'mission file {path}: {exc}') from None
        settings[key] = list(value) if isinstance(value, tuple) else value
    missing = [key for key in ('world', 'start', 'goal') if key not in settings]
    if missing:
        raise usage_error(f'mission file {path}: missing setting(s) {", ".join(missing)}')
    for key in ('start', 'goal'):
        if len(settings[key]) != 3 or not all(math.isfinite(v) for v in settings[key]):
            raise usage_error(f'mission file {path}: {key} must be three finite numbers '
                              f'E,N,U, got {settings[key]}')
    for key in ('resolution_m', 'resolution_3d_m', 'timeout_s'):
        if key in settings and not (math.isfinite(settings[key]) and settings[key] > 0):
            raise usage_error(f'mission file {path}: {key} must be a finite number > 0, got '
                              f'{settings[key]}')
    for key, values in (('seed', [settings.get('seed', 0)]),
                        ('hidden_ids', settings.get('hidden_ids', []))):
        if not all(0 <= v <= _INT64_MAX for v in values):
            raise usage_error(f'mission file {path}: {key} must be in 0..2**63-1')
    return settings


def check_config(config: FlyConfig) -> Any:
    """The true World of a mission, after checking everything a launch would trip over;
    UsageError (exit 2) naming the problem."""
    if config.planner not in PLANNERS:
        raise usage_error(f'--planner: unknown planner {config.planner!r}; choose one of '
                          f'{", ".join(PLANNERS)}')
    if config.mode not in FLY_MODES:
        raise usage_error(f'--mode: unknown mode {config.mode!r}; choose one of '
                          f'{", ".join(FLY_MODES)}')
    if not config.timeout_s > 0:
        raise usage_error(f'--timeout must be > 0 s, got {config.timeout_s:g}')
    _, world = load_map(config.world)
    lo, hi = world.bounds()
    for what, point in (('--start', config.start), ('--goal', config.goal)):
        p = np.asarray(point, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all():
            raise usage_error(f'{what} must be three finite numbers E,N,U, got {point}')
        if not (lo[0] <= p[0] <= hi[0] and lo[1] <= p[1] <= hi[1]):
            raise usage_error(f'{what} ({p[0]:g}, {p[1]:g}, {p[2]:g}) is outside the map: '
                              f'east {lo[0]:g}..{hi[0]:g} m, north {lo[1]:g}..{hi[1]:g} m')
        if p[2] < 0:
            raise usage_error(f'{what} ({p[0]:g}, {p[1]:g}, {p[2]:g}) is below the ground')
        inside = world.boxes_containing(p)
        if len(inside):
            raise usage_error(f'{what} ({p[0]:g}, {p[1]:g}, {p[2]:g}) is inside building '
                              f'{int(world.ids[inside[0]])}')
    missing = sorted(set(config.hidden_ids) - {int(i) for i in world.ids})
    if missing:
        raise usage_error(f'--hide-ids: no building with id {missing[0]} in {config.world}')
    check_faults(config)
    return world


def check_faults(config: FlyConfig) -> list[Any]:
    """The parsed ``--fault`` specs; UsageError (exit 2) naming a bad one."""
    try:
        faults = parse_faults(config.faults)
    except FaultSpecError as exc:
        raise usage_error(f'--fault: {exc}') from exc
    for fault in faults:
        if fault.kind != 'node-crash':
            continue
        if config.composed:
            raise usage_error(f'--fault {fault.spec}: a node crash needs one process per node '
                              '(leave out --composed)')
        if fault.target not in CRASHABLE_NODES:
            raise usage_error(f'--fault {fault.spec}: no node {fault.target!r} in the flight; '
                              f'choose one of {", ".join(CRASHABLE_NODES)}')
    return faults


def busy_topics(wait_s: float = DOMAIN_CHECK_S) -> list[str]:
    """The ``GRAPH_TOPICS`` that already have publishers on this ROS domain (another flight,
    a simulation or a stray node still running), listening up to ``wait_s`` for discovery."""
    from quad_common.ros.discovery import published_topics

    return published_topics(GRAPH_TOPICS, wait_s)


def check_domain() -> None:
    """UsageError (exit 2) when another graph already runs on this ROS domain."""
    found = busy_topics()
    if found:
        domain = os.environ.get('ROS_DOMAIN_ID', '0')
        raise usage_error(f'another simulation is running on ROS domain {domain}: '
                          f'{", ".join(found)} already have publishers (a flight still '
                          'running, or a stray node); stop it, or set ROS_DOMAIN_ID to a free '
                          'domain (0-101)')


def build_graph(config: FlyConfig, world: Any) -> dict[str, Any]:
    """The graph file's content for a mission (see config/graphs/city_mission.yaml) on its
    true ``world`` (``check_config``'s)."""
    base = config_dir()
    world_file = str(world_path(config.world))
    lockstep = not config.realtime
    vehicle, sensors = str(base / 'vehicle.yaml'), str(base / 'sensors.yaml')
    control, ekf = str(base / 'control.yaml'), str(base / 'ekf.yaml')
    lo, hi = ([float(v) for v in corner] for corner in world.bounds())
    sim: dict[str, Any] = {'world_file': world_file, 'start_position_m': list(config.start),
                           'seed': int(config.seed), 'lockstep': lockstep,
                           'stop_on_collision': True}
    faults = list(config.faults)
    injected = [f for f in faults if f.startswith(('node-crash:', 'cpu-hog@'))]
    if faults:
        sim['faults'] = faults
    # time starts once every node listens to what it needs (and the recorder), in real time
    # too: a flight whose controller is not up yet misses its first periods
    sim['clock_period_s'] = CLOCK_PERIOD_S
    sim['start_when_subscribed'] = [f'{topic}:{count}'
                                    for topic, count in START_SUBSCRIBERS.items()
                                    if lockstep or not topic.startswith('lockstep/')]
    if lockstep:
        sim['lockstep_participants'] = ['scan', *(['fault_injector'] if injected else [])]
    graph = {
        'description': f'quad fly: {config.planner} in {config.mode} on {config.world}, '
                       f'{len(config.hidden_ids)} buildings hidden',
        'nodes': [
            {'name': 'scan', 'package': 'quad_sim', 'module': 'scan_node',
             'parameters': [{'world_file': world_file, 'lockstep_report': lockstep,
                             **({'lockstep_wait_for': ['planner']} if lockstep else {}),
                             **({'faults': faults} if faults else {})}]},
            {'name': 'ekf', 'package': 'quad_estimation', 'module': 'ekf_node',
             'parameters': [vehicle, ekf, {'world_file': world_file}]},
            {'name': 'planner', 'package': 'quad_planning', 'module': 'planner_node',
             'parameters': [{'world_file': world_file, 'hidden_ids': list(config.hidden_ids),
                             'algorithm': config.planner, 'mode': config.mode,
                             'resolution_m': float(config.resolution),
                             'seed': int(config.seed), 'lockstep': lockstep}]},
            {'name': 'controller', 'package': 'quad_control', 'module': 'controller_node',
             'parameters': [vehicle, control, {'sync_setpoint': lockstep}]},
            {'name': 'mission', 'package': 'quad_control', 'module': 'mission_node',
             'parameters': [control, {'goal': list(config.goal), 'exit_on_complete': True,
                                      'lockstep': lockstep,
                                      'goal_bounds': [lo[0], hi[0], lo[1], hi[1]]}]},
            *([{'name': 'fault_injector', 'package': 'quad_sim',
                'module': 'fault_injector_node',
                'parameters': [{'faults': injected, 'lockstep': lockstep}]}] if injected else []),
            # last: it starts the clock, once the others are up (start_when_subscribed)
            {'name': 'sim', 'package': 'quad_sim', 'module': 'sim_node',
             'parameters': [vehicle, sensors, str(base / 'faults.yaml'), sim]},
        ]}
    for node in graph['nodes']:
        if node['name'] in RESTARTABLE_NODES:
            node['restart'] = True
        if node['name'] in CONTROL_LOOP_NODES:
            node['priority'] = CONTROL_LOOP_PRIORITY
    return graph


class _LaunchLog:
    """The launch's output into launch.log; the mission's lines and errors as progress."""

    def __init__(self, path: Path, progress: Callable[[str], None] | None) -> None:
        self.file: TextIO = path.open('w', encoding='utf-8')
        self.progress = progress

    def write(self, text: str) -> None:
        self.file.write(text)
        if self.progress is not None:
            for line in text.splitlines():
                if line.startswith('[mission]') or 'ERROR' in line or 'collision' in line:
                    self.progress(line.split('] ', 3)[-1] if '] ' in line else line)

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def fly(config: FlyConfig, record_dir: Path, progress: Callable[[str], None] | None = None,
        world: Any = None) -> dict[str, Any]:
    """Launch one mission, record it to ``record_dir``, and return its summary (a dict, the
    JSON of ``quad fly``); writes fly.json, graph.yaml and launch.log next to the bag.
    ``progress`` takes a line at each step and each of the mission's log lines."""
    say = progress or (lambda text: None)
    world = world if world is not None else check_config(config)
    record_dir = Path(record_dir)
    with tempfile.TemporaryDirectory(prefix='quad_fly_') as scratch:
        graph_file = Path(scratch) / GRAPH_YAML
        graph_file.write_text(yaml.safe_dump(build_graph(config, world), sort_keys=False),
                              encoding='utf-8')
        graph = load_graph(graph_file)
        log = _LaunchLog(Path(scratch) / LAUNCH_LOG, progress)
        say(f'flying {config.planner} in {config.mode} from {config.start} to '
                 f'{config.goal}, {len(config.hidden_ids)} buildings hidden, recording to '
                 f'{record_dir}')
        t0 = time.monotonic()
        try:
            result = Launcher(graph, record_dir=str(record_dir), composed=config.composed,
                              duration_s=config.timeout_s, out=log,
                              log=lambda text: log.write(f'[launch] {text}\n')).run()
        finally:
            log.close()
        wall_s = time.monotonic() - t0
        for name in (GRAPH_YAML, LAUNCH_LOG):  # next to the bag, once the recorder made it
            if record_dir.is_dir():
                (record_dir / name).write_bytes((Path(scratch) / name).read_bytes())
    say(f'launch ended after {wall_s:.1f} s: {result.reason}; reading the bag')
    try:
        summary = summarize(record_dir, world=world, hidden_ids=config.hidden_ids,
                            goal=config.goal).to_dict()
    except (BagError, ValueError) as exc:  # no bag, or nothing flown: the launch says why
        summary = {'notes': [f'no summary: {exc}']}
        success, reason, code = False, f'{result.reason or "no flight"} ({exc})', EXIT_ERROR
    else:
        success, reason, code = _verdict(result, summary, config, wall_s)
    sim_s = summary.get('sim_time_s') or 0.0
    document = {'success': success, 'reason': reason, 'exit_code': code,
                'wall_time_s': round(wall_s, 3),
                'realtime_factor': round(sim_s / wall_s, 3) if wall_s > 0 else None,
                'bag': str(record_dir), 'config': config.to_dict(), **summary}
    record_dir.mkdir(parents=True, exist_ok=True)  # also when the recorder never started
    (record_dir / FLY_JSON).write_text(dumps_json(document, indent=2) + '\n', encoding='utf-8')
    return document


def _verdict(result: Any, summary: dict[str, Any], config: FlyConfig,
             wall_s: float) -> tuple[bool, str, int]:
    """(success, reason, exit code) of a launch and what its bag shows."""
    collision = summary.get('collision')
    if summary.get('collided') or collision:
        where = f' {collision}' if collision else ''
        return False, f'collision with a building{where}', EXIT_FAILED
    crash = summary.get('crash')
    if crash:
        return False, f'crashed ({crash["kind"]}): {crash["detail"]}', EXIT_FAILED
    failed = result.failed_node
    if failed == 'mission' and result.failed_returncode == EXIT_FAILED:
        return False, f'mission failed (last state {summary.get("landed_state")})', EXIT_FAILED
    if failed == 'composed' and result.failed_returncode == EXIT_FAILED:
        return False, 'mission failed', EXIT_FAILED
    if failed:
        return False, result.reason, EXIT_ERROR
    if result.reason == 'duration reached':
        return False, f'timeout: no landing within {config.timeout_s:g} s of wall time', \
            EXIT_FAILED
    if result.reason == 'stop requested':
        return False, 'stopped by the user', EXIT_FAILED
    error = summary.get('final_error_m')
    if error is None or not error <= LANDING_TOLERANCE_M:
        return False, (f'landed {error if error is not None else float("nan"):.2f} m from the '
                       f'goal, beyond {LANDING_TOLERANCE_M:g} m (the estimate was off)'), \
            EXIT_FAILED
    return True, f'landed {error:.2f} m from the goal', EXIT_OK


def default_record_dir() -> Path:
    """runs/fly-YYYYmmdd-HHMMSS in the working directory."""
    return Path('runs') / time.strftime('fly-%Y%m%d-%H%M%S')



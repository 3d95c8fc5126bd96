"""``quad fly``: one full-stack mission through the city, recorded, summarized (the main job).

It builds the graph (sim, scan, EKF, controller, mission, planner), launches it through the
launcher with the recorder (one process per node, or ``--composed``), and runs until the mission
ends (the vehicle disarmed at the goal, or the mission failed), the vehicle hits a true building
(the sim stops: the mission fails and says which building), a node fails, or ``--timeout``
seconds of wall time pass. Then it reads the bag and prints the summary (``--json``: the same as
one JSON document), and leaves in the bag's directory ``fly.json`` (the mission's settings and
the summary), ``graph.yaml`` (the graph it launched) and ``launch.log`` (every node's output).

Every option left out comes from ``config/missions/default.yaml``: the default city, a route
across buildings missing from the planner's map. In lockstep (the default) simulated time waits
for every node, the planner included, so a run depends on its seed only; ``--realtime`` runs the
clock at wall speed instead, and planning latency is then felt in flight.

Exit codes: 0 landed at the goal, 3 the mission failed (collision, no path, timeout, landing
elsewhere), 2 bad input (found before anything is launched), 1 a node failed.
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import yaml

from quad_bringup.arguments import Progress, dumps_json, parse_ids, parse_point, usage_error
from quad_bringup.errors import EXIT_ERROR, EXIT_FAILED, EXIT_OK
from quad_planning.search import ALGORITHMS

#: The mission file the defaults come from (config/missions/).
DEFAULT_MISSION = 'default'
PLANNERS = ALGORITHMS  # the planning core's names: dstar_lite, astar
FLY_MODES = ('grid2d', 'grid3d', 'prm')
#: Subscribers each topic must have before the sim starts the clock (the recorder is one).
START_SUBSCRIBERS = {'imu/data': 3, 'gps/fix': 2, 'magnetic_field': 2,  # EKF, controller
                     'ground_truth/odom': 2,  # scan
                     'odom': 4,  # controller, mission, planner
                     'setpoint': 2, 'plan': 2, 'goal_pose': 2, 'obstacles/detected': 2,
                     'motor_commands': 2, 'lockstep/planner': 2, 'lockstep/scan': 2}
#: Simulated time between /clock messages in lockstep [s]: no node needs it per period.
CLOCK_PERIOD_S = 0.01
#: Topics whose publishers mean another simulation runs on this ROS domain: a flight there
#: would take its messages (two sims' clocks and sensors mixed) and lose its own.
GRAPH_TOPICS = ('/clock', '/imu/data', '/motor_commands')
#: How long the check listens for them [s]: Fast DDS finds a running graph within 0.2-1.8 s
#: (measured), up to its 3 s announcement period; a busy domain ends the wait at once.
DOMAIN_CHECK_S = 3.5
#: Nodes a ``node-crash`` fault may kill, and those the launcher restarts when they die (the
#: README's failsafe table says what each crash does to the flight).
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
    import math

    from quad_common.param_file import coerce_like
    from quad_common.paths import ConfigNotFoundError, resolve_config_file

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
    from quad_bringup.arguments import load_map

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
    from quad_sim.faults import FaultSpecError, parse_faults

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
    import os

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
    from quad_common.paths import config_dir
    from quad_common.world_io import world_path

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
            *([{'name': 'fault_injector', 'package': 'quad_bringup',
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

    def __init__(self, path: Path, progress: Progress) -> None:
        self.file: TextIO = path.open('w', encoding='utf-8')
        self.progress = progress

    def write(self, text: str) -> None:
        self.file.write(text)
        if self.progress.enabled:
            for line in text.splitlines():
                if line.startswith('[mission]') or 'ERROR' in line or 'collision' in line:
                    self.progress(line.split('] ', 3)[-1] if '] ' in line else line)

    def flush(self) -> None:
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def fly(config: FlyConfig, record_dir: Path, progress: Progress | None = None,
        world: Any = None) -> dict[str, Any]:
    """Launch one mission, record it to ``record_dir``, and return its summary (a dict, the
    JSON of ``quad fly``); writes fly.json, graph.yaml and launch.log next to the bag."""
    from quad_bringup.bag.reader import BagError
    from quad_bringup.flight_summary import summarize
    from quad_bringup.graph import load_graph
    from quad_bringup.launcher import Launcher

    progress = progress or Progress(quiet=True)
    world = world if world is not None else check_config(config)
    record_dir = Path(record_dir)
    with tempfile.TemporaryDirectory(prefix='quad_fly_') as scratch:
        graph_file = Path(scratch) / GRAPH_YAML
        graph_file.write_text(yaml.safe_dump(build_graph(config, world), sort_keys=False),
                              encoding='utf-8')
        graph = load_graph(graph_file)
        log = _LaunchLog(Path(scratch) / LAUNCH_LOG, progress)
        progress(f'flying {config.planner} in {config.mode} from {config.start} to '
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
    progress(f'launch ended after {wall_s:.1f} s: {result.reason}; reading the bag')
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


def config_from_args(args: argparse.Namespace) -> FlyConfig:
    """The mission of the command line over config/missions/default.yaml; UsageError."""
    from quad_bringup.arguments import load_map, split_world

    settings = load_mission(DEFAULT_MISSION)
    if args.world is not None:  # another city: the default mission's points and ids are not its
        for key in ('start', 'goal', 'hidden_ids'):
            settings.pop(key, None)
        settings['world'] = args.world
    for key, option in (('start', '--start'), ('goal', '--goal')):
        value = getattr(args, key)
        if value is not None:
            settings[key] = parse_point(option, value).tolist()
    if args.hide_ids is not None or args.hide_fraction is not None:
        if args.hide_ids is not None and args.hide_fraction is not None:
            raise usage_error('give --hide-ids or --hide-fraction, not both')
        ids = parse_ids('--hide-ids', args.hide_ids) if args.hide_ids is not None else []
        if args.hide_fraction is not None:
            _, world = load_map(settings['world'])
            _, hidden = split_world(world, [], args.hide_fraction, args.seed or 0)
            ids = [int(i) for i in hidden]
        settings['hidden_ids'] = ids
    for key in ('planner', 'mode', 'seed', 'timeout'):
        value = getattr(args, key)
        if value is not None:
            settings['timeout_s' if key == 'timeout' else key] = value
    for key in ('start', 'goal'):
        if key not in settings:
            raise usage_error(f'--{key} is needed with --world (the default mission\'s points '
                              'are on the default city)')
    settings.update(composed=bool(args.composed), realtime=bool(args.realtime))
    if getattr(args, 'fault', None):
        settings['faults'] = list(args.fault)
    return FlyConfig(**settings)


def register(sub: Any) -> None:
    """Add ``quad fly`` to the ``quad`` parser."""
    parser = sub.add_parser(
        'fly', help='fly a full-stack mission through the city and summarize it',
        description=__doc__.split('\n\n')[1].replace('\n', ' '),
        epilog='Defaults: config/missions/default.yaml. Exit codes: 0 landed at the goal, 3 '
               'mission failed, 2 bad input, 1 a node failed.')
    parser.add_argument('--world', metavar='CSV',
                        help='the true city: colliders.csv or a name in config/worlds/ '
                             '(default: the default mission\'s, default_city)')
    parser.add_argument('--start', metavar='E,N,U', help='start [m; map] (on the ground)')
    parser.add_argument('--goal', metavar='E,N,U', help='landing point [m; map]')
    parser.add_argument('--hide-ids', metavar='1,2,...',
                        help='buildings missing from the planner\'s map (default: the '
                             'mission\'s; an empty value hides none)')
    parser.add_argument('--hide-fraction', type=float, metavar='F',
                        help='hide this fraction of the buildings, chosen with --seed')
    parser.add_argument('--planner', help='dstar_lite (default) or astar')
    parser.add_argument('--mode', help='grid2d (default), grid3d or prm')
    parser.add_argument('--seed', type=int, help='sensor noise, wind and sampling seed')
    parser.add_argument('--record', metavar='DIR',
                        help='bag directory (must not exist; default runs/fly-<date>-<time>)')
    parser.add_argument('--composed', action='store_true',
                        help='every node in one process with one executor')
    parser.add_argument('--realtime', action='store_true',
                        help='the clock at wall speed (no lockstep): planning latency is felt')
    parser.add_argument('--timeout', type=float, metavar='S',
                        help='stop after this much wall time [s] (the mission fails)')
    parser.add_argument('--fault', action='append', metavar='KIND@T[:DURATION]',
                        help='inject a fault at simulated time T [s] for DURATION [s] '
                             '(repeatable): gps-loss, gps-glitch, imu-spike, mag-disturbance, '
                             'lidar-blackout, wind-gust, node-crash:NAME, motor-degraded:I, '
                             'cpu-hog; '
                             'see the README\'s failsafe table')
    parser.add_argument('--json', action='store_true', help='print one JSON document')
    parser.set_defaults(handler=cmd_fly)


def cmd_fly(args: argparse.Namespace) -> int:
    """``quad fly``: check, launch, summarize, print."""
    from quad_bringup.bag.writer import check_new_bag_dir

    config = config_from_args(args)
    world = check_config(config)
    record = Path(args.record) if args.record else default_record_dir()
    try:
        check_new_bag_dir(record)
    except (OSError, ValueError) as exc:
        raise usage_error(f'--record: {exc}') from exc
    check_domain()
    record.parent.mkdir(parents=True, exist_ok=True)
    document = fly(config, record, Progress(quiet=args.json), world)
    if args.json:
        print(dumps_json(document))
    else:
        print(format_summary(document))
    return int(document['exit_code'])


def _fmt(value: Any, unit: str = '', digits: int = 2) -> str:
    if value is None:
        return 'n/a'
    if isinstance(value, float):
        return f'{value:.{digits}f}{unit}'
    return f'{value}{unit}'


def _crash_text(doc: dict[str, Any]) -> str:
    crashes = doc.get('crashes') or []
    return '; '.join(f'{c["kind"]}: {c["detail"]}' for c in crashes) or 'none'


def format_summary(doc: dict[str, Any]) -> str:
    """The summary a person reads after a flight."""
    config = doc['config']
    lines = [
        f'quad fly: {"SUCCESS" if doc["success"] else "FAILED"}: {doc["reason"]}',
        f'  mission          {config["planner"]} in {config["mode"]} on {config["world"]}, '
        f'{len(config["hidden_ids"])} buildings hidden, seed {config["seed"]}'
        f'{", composed" if config["composed"] else ""}'
        f'{", real time" if config["realtime"] else ", lockstep"}',
        f'  flight           {_fmt(doc.get("flight_time_s"), " s", 1)} in the air, '
        f'{_fmt(doc.get("sim_time_s"), " s", 1)} simulated, {_fmt(doc["wall_time_s"], " s", 1)} '
        f'wall ({_fmt(doc.get("realtime_factor"), "x real time")})',
        f'  path             {_fmt(doc.get("path_length_m"), " m", 1)} flown, min clearance to '
        f'true buildings {_fmt(doc.get("min_clearance_m"), " m")}',
        f'  landing          {_fmt(doc.get("final_error_m"), " m", 3)} from the goal',
        f'  planner          {doc.get("replans")} replans, repair latency p50 '
        f'{_fmt(doc.get("repair_latency_p50_ms"), " ms", 1)}, '
        f'p95 {_fmt(doc.get("repair_latency_p95_ms"), " ms", 1)}, '
        f'max {_fmt(doc.get("repair_latency_max_ms"), " ms", 1)}; hover waiting for plans '
        f'{_fmt(doc.get("hover_time_s"), " s")}',
        f'  estimator        EKF position RMSE {_fmt(doc.get("ekf_position_rmse_m"), " m", 3)}',
        f'  crash            {_crash_text(doc)}',
        f'  timing           clock {_fmt(doc.get("clock_rate"), "x wall", 3)}, '
        f'{_fmt(doc.get("late_control_periods"))} late and '
        f'{_fmt(doc.get("missed_control_periods"))} missed of '
        f'{_fmt(doc.get("control_periods"))} control periods (worst '
        f'{_fmt(doc.get("worst_lateness_ms"), " ms")}), estimate age at most '
        f'{_fmt(doc.get("worst_estimate_age_ms"), " ms", 1)}, '
        f'{_fmt(doc.get("stale_commands"))} stale commands',
        f'  results          {doc["bag"]} (bag, {FLY_JSON}, {LAUNCH_LOG}); plots: quad report '
        f'{doc["bag"]}',
    ]
    return '\n'.join(lines)


if __name__ == '__main__':  # pragma: no cover - for `python -m` during development
    from quad_bringup.cli import main

    sys.exit(main(['fly', *sys.argv[1:]]))

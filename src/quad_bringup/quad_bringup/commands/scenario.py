"""``quad scenario``: the control scenarios (FCND 1-5 and ours) and the estimator's (issue 6:
``ekf-hover``, ``ekf-circle``, ``gps-outage``, ``gps-glitch``, ``accel-bias``), graded, as text
or JSON, and recorded to bags on request."""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from quad_bag.writer import check_new_bag_dir
from quad_bringup.arguments import EXIT_FAILED, EXIT_OK, usage_error
from quad_bringup.commands.progress import Progress
from quad_common.json_text import dumps_json
from quad_control.config import load_control_config
from quad_sim.faults import DYNAMICS_KINDS, SENSOR_KINDS, FaultSpecError, parse_faults


def register(sub: Any) -> None:
    """Add ``quad scenario`` to the ``quad`` parser."""
    from quad_evaluation.ekf_scenarios import EKF_SCENARIO_NAMES
    from quad_evaluation.scenarios import SCENARIO_NAMES

    parser = sub.add_parser(
        'scenario', help='fly a control scenario (FCND 1-5, masses, wind, figure8) or an '
                         'estimator scenario (ekf-hover, ekf-circle, gps-outage, gps-glitch, '
                         'accel-bias) and grade it',
        description='Fly a control scenario headless and deterministically (the simulator\'s '
                    'dynamics and the cascade at 250 Hz, FCND\'s motor noise and sensor noise '
                    'on) and grade it as FCND does; a metric must also stay within its bar '
                    'until the end of the run. The estimator scenarios (ekf-*, gps-*, '
                    'accel-bias) fly a path on the true state and feed the EKF the '
                    'simulator\'s sensor models (FCND noise) with the seed\'s noise; each run is '
                    'graded against issue 6\'s bars (attitude, yaw, position, NEES and NIS '
                    'bands, glitch rejection, outage drift and containment, bias estimate). '
                    '"all" runs the control scenarios only. Exit 0 when every metric of every '
                    'run passes, 3 otherwise.')
    parser.add_argument('name', choices=[*SCENARIO_NAMES, *EKF_SCENARIO_NAMES, 'all'],
                        help='the scenario, or all the control scenarios')
    parser.add_argument('--seed', type=int, default=0, help='noise seed (default 0)')
    parser.add_argument('--seeds', type=int, default=1, metavar='N',
                        help='fly seeds SEED .. SEED+N-1 (default 1)')
    parser.add_argument('--no-noise', action='store_true',
                        help='fly noise-free (estimator scenarios: noise-free sensors, the '
                             'filter unchanged; its consistency bars are then not graded)')
    parser.add_argument('--config', metavar='YAML',
                        help='control parameter file (default config/control.yaml); for the '
                             'estimator scenarios the EKF\'s (default config/ekf.yaml)')
    parser.add_argument('--record', metavar='DIR',
                        help='record ground truth, setpoints and motor commands (estimator '
                             'scenarios: the sensor messages fed to the EKF, its /odom, the '
                             'ground truth and /clock) to a bag (one run), or one bag per run '
                             'inside DIR')
    parser.add_argument('--fault', action='append', metavar='KIND@T[:DURATION]',
                        help='inject a fault (repeatable, as quad fly --fault): wind-gust and '
                             'motor-degraded:I in the control scenarios, gps-loss, gps-glitch, '
                             'imu-spike and mag-disturbance in the estimator scenarios; the '
                             'run is graded against the same bars')
    parser.add_argument('--json', action='store_true', help='print one JSON document')
    parser.set_defaults(handler=cmd_scenario)


def _faults(args: argparse.Namespace, kinds: tuple[str, ...], where: str) -> list[Any]:
    """The ``--fault`` specs, parsed; UsageError for a bad one or one of another kind."""

    try:
        faults = parse_faults(getattr(args, 'fault', None) or [])
    except FaultSpecError as exc:
        raise usage_error(f'--fault: {exc}') from exc
    for fault in faults:
        if fault.kind not in kinds:
            raise usage_error(f'--fault {fault.spec}: {where} take only {", ".join(kinds)}')
    return faults


def _check_record(record: Path | None) -> None:

    if record is not None:
        try:
            check_new_bag_dir(record)
        except (OSError, ValueError) as exc:
            raise usage_error(f'--record: {exc}') from exc


def cmd_scenario(args: argparse.Namespace) -> int:
    """Run, grade, print; exit 3 when a metric fails."""
    from quad_evaluation.ekf_scenarios import EKF_SCENARIOS
    from quad_evaluation.scenario_conversions import write_scenario_bag
    from quad_evaluation.scenarios import NoiseConfig, build_scenarios, run_scenario

    if args.seeds < 1:
        raise usage_error(f'--seeds must be >= 1, got {args.seeds}')
    if args.name in EKF_SCENARIOS:
        return cmd_ekf_scenario(args)
    try:
        control = load_control_config(args.config)
    except (OSError, ValueError) as exc:
        raise usage_error(f'--config: {exc}') from exc

    faults = _faults(args, DYNAMICS_KINDS, 'the control scenarios (the cascade is fed the true '
                     'state)')
    scenarios = build_scenarios(control.cascade)
    names = list(scenarios) if args.name == 'all' else [args.name]
    seeds = list(range(args.seed, args.seed + args.seeds))
    runs = [(name, seed) for name in names for seed in seeds]
    record = Path(args.record) if args.record else None
    _check_record(record)
    progress = Progress(args.json)
    noise = None if args.no_noise else NoiseConfig()
    results = []
    for i, (name, seed) in enumerate(runs):
        progress(f'{name} seed {seed} ({i + 1}/{len(runs)})')
        result = run_scenario(scenarios[name], seed, noise, faults=faults)
        results.append(result)
        if record is not None:
            bag = record if len(runs) == 1 else record / f'{name}-seed{seed}'
            write_scenario_bag(bag, result)
    report = summarize(results)
    if args.json:
        print(dumps_json(report, indent=2))
    else:
        print_report(report, results, record)
    return EXIT_OK if report['passed'] else EXIT_FAILED


def summarize(results: list[Any]) -> dict[str, Any]:
    """One document: per scenario, every run's metrics and the worst margins over seeds."""
    scenarios: dict[str, dict[str, Any]] = {}
    for r in results:
        entry = scenarios.setdefault(r.scenario, {'scenario': r.scenario, 'runs': [],
                                                  'metrics': {}})
        entry['runs'].append(r.to_dict())
        for m in r.metrics:
            key = f'{m.vehicle}.{m.name}'
            worst = entry['metrics'].setdefault(key, {
                'vehicle': m.vehicle, 'name': m.name, 'signal': m.signal, 'unit': m.unit,
                'threshold': m.threshold, 'window_s': m.window_s, 'ok_runs': 0, 'runs': 0,
                'worst_margin': m.margin, 'worst_time_margin_s': m.time_margin_s})
            worst['runs'] += 1
            worst['ok_runs'] += int(m.ok)
            worst['worst_margin'] = min(worst['worst_margin'], m.margin)
            worst['worst_time_margin_s'] = _min_or_none(worst['worst_time_margin_s'],
                                                        m.time_margin_s)
    out = []
    for entry in scenarios.values():
        entry['metrics'] = list(entry['metrics'].values())
        entry['passed'] = all(run['passed'] for run in entry['runs'])
        entry['seeds'] = [run['seed'] for run in entry['runs']]
        out.append(entry)
    return {'passed': all(e['passed'] for e in out), 'noise': results[0].noise,
            'scenarios': out}


def _min_or_none(a: float | None, b: float | None) -> float | None:
    return None if a is None or b is None else min(a, b)


def print_report(report: dict[str, Any], results: list[Any], record: Path | None) -> None:
    """The human-readable table."""
    print('worst margin: how far under its bar a metric ends; +s: how much sooner than needed '
          'it settled for good')
    for entry in report['scenarios']:
        ok = sum(run['passed'] for run in entry['runs'])
        print(f'{entry["scenario"]}: {"PASS" if entry["passed"] else "FAIL"} '
              f'({ok}/{len(entry["runs"])} runs)')
        for m in entry['metrics']:
            time_margin = m['worst_time_margin_s']
            when = 'never settled' if time_margin is None else f'{time_margin:+.3f} s'
            print(f'  {m["vehicle"]:>6} {m["name"]:<22} |{m["signal"]}| < {m["threshold"]:g} '
                  f'{m["unit"]} for {m["window_s"]:g} s: {m["ok_runs"]}/{m["runs"]} ok, worst '
                  f'margin {m["worst_margin"]:+.4f} {m["unit"]}, {when}')
    if record is not None:
        print(f'bag{"s" if len(results) > 1 else ""}: {record}')


def cmd_ekf_scenario(args: argparse.Namespace) -> int:
    """An estimator scenario: run every seed, grade, print; exit 3 when a run fails."""
    from quad_estimation.config import load_ekf_config
    from quad_evaluation.ekf_scenario_conversions import write_ekf_scenario_bag
    from quad_evaluation.ekf_scenarios import EKF_SCENARIOS, run_ekf_scenario
    from quad_evaluation.ekf_scenarios import summarize as summarize_ekf

    try:
        config = load_ekf_config(args.config)
    except (OSError, ValueError) as exc:
        raise usage_error(f'--config: {exc}') from exc

    faults = _faults(args, SENSOR_KINDS, 'the estimator scenarios (their path is flown '
                     'beforehand)')
    scenario = EKF_SCENARIOS[args.name]
    seeds = list(range(args.seed, args.seed + args.seeds))
    record = Path(args.record) if args.record else None
    _check_record(record)
    progress = Progress(args.json)
    results = []
    for i, seed in enumerate(seeds):
        progress(f'{scenario.name} seed {seed} ({i + 1}/{len(seeds)})')
        result = run_ekf_scenario(scenario, seed, noise=not args.no_noise, config=config,
                                  keep_trace=record is not None, faults=faults)
        if record is not None:
            bag = record if len(seeds) == 1 else record / f'{scenario.name}-seed{seed}'
            progress(f'writing {bag}')
            write_ekf_scenario_bag(bag, result)
            result.run.trace = result.run.samples = None  # written: free them
        results.append(result)
    report = summarize_ekf(results)
    if args.json:
        print(dumps_json(report, indent=2))
    else:
        print_ekf_report(report, record, len(results))
    return EXIT_OK if report['passed'] else EXIT_FAILED


def print_ekf_report(report: dict[str, Any], record: Path | None, runs: int) -> None:
    """The human-readable table of an estimator scenario."""
    print('worst margin: how far inside its bar a metric is in the worst run (negative: '
          'outside)')
    for entry in report['scenarios']:
        ok = sum(run['passed'] for run in entry['runs'])
        print(f'{entry["scenario"]}: {"PASS" if entry["passed"] else "FAIL"} '
              f'({ok}/{len(entry["runs"])} runs) - {entry["description"]}')
        for m in entry['metrics']:
            threshold = m['threshold']
            bar = (f'in [{threshold[0]:.4g}, {threshold[1]:.4g}]' if m['comparison'] == 'within'
                   else f'{m["comparison"]} {threshold:g}')
            value, margin = m['worst_value'], m['worst_margin']
            worst = 'n/a' if value is None else f'{value:.4g}'
            unit = f' {m["unit"]}' if m['unit'] else ''
            print(f'  {m["name"]:<32} {bar}{unit}: {m["ok_runs"]}/{m["runs"]} ok, worst '
                  f'{worst}{unit} (margin {"n/a" if margin is None else f"{margin:+.4g}"})')
        for m in entry.get('aggregate', []):  # the bars on the runs together
            unit = f' {m["unit"]}' if m['unit'] else ''
            value = 'n/a' if m['value'] is None else f'{m["value"]:.4g}'
            print(f'  {m["name"]:<32} {m["comparison"]} {m["threshold"]:g}{unit} over the '
                  f'{len(entry["runs"])} runs: {value}{unit}, '
                  f'{"PASS" if m["passed"] else "FAIL"}')
    if record is not None:
        print(f'bag{"s" if runs > 1 else ""}: {record}')

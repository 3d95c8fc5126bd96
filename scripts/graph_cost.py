"""What the running graph costs: one ``quad fly`` of the default mission, measured from outside.
Prints one JSON document.

    .venv/bin/python scripts/graph_cost.py [--keep DIR] [--probe-after S] [-- QUAD FLY ARGS...]

Figures (issue 17's): the flight's wall time and real-time factor (from ``quad fly --json``),
the CPU time of every process of the graph per simulated second (user + system, read from
``/proc`` every ``SAMPLE_S`` while it flies: the last reading of each process), and the
messages published per simulated second on every topic of the bag together with the messages
received, each topic's count times the subscribers it had in the graph (counted mid-flight by a
probe that subscribes to nothing). Run it alone on an otherwise idle machine, on a free ROS
domain (``ROS_DOMAIN_ID``); the flight's bag goes to a temporary directory unless ``--keep
DIR``.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

#: How often the process table is read [s].
SAMPLE_S = 0.5
#: Wall time into the flight at which the subscribers are counted [s].
PROBE_AFTER_S = 15.0
CLOCK_TICKS = os.sysconf('SC_CLK_TCK')


def _descendants(root: int) -> dict[int, str]:
    """Every live process below ``root``, with a name: the ROS node name (``__node:=``) or the
    ``-m`` module."""
    parents: dict[int, int] = {}
    names: dict[int, str] = {}
    for entry in os.listdir('/proc'):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f'/proc/{entry}/stat').read_text()
            cmd = Path(f'/proc/{entry}/cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        parents[int(entry)] = int(stat.rsplit(')', 1)[1].split()[1])
        names[int(entry)] = _label([c.decode(errors='replace') for c in cmd])
    found = {}
    for pid in names:
        p = pid
        while p in parents and p != root and p > 1:
            p = parents[p]
        if p == root and pid != root:
            found[pid] = names[pid]
    return found


def _label(cmd: list[str]) -> str:
    for arg in cmd:
        if arg.startswith('__node:='):
            return arg.split(':=', 1)[1]
    if '-m' in cmd and cmd.index('-m') + 1 < len(cmd):
        return cmd[cmd.index('-m') + 1].rsplit('.', 1)[-1]
    return Path(cmd[0]).name if cmd and cmd[0] else '?'


def _cpu_s(pid: int) -> float | None:
    try:
        fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    except OSError:
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS  # utime + stime


def _sample(root: int, cpu: dict[int, tuple[str, float]], stop: threading.Event) -> None:
    while not stop.is_set():
        for pid, name in _descendants(root).items():
            seconds = _cpu_s(pid)
            if seconds is not None:  # an exiting process reads as '?': keep its name
                cpu[pid] = (cpu[pid][0] if pid in cpu and name == '?' else name, seconds)
        stop.wait(SAMPLE_S)


def _subscribers(topics_wanted: float) -> dict[str, int]:
    """Subscribers of every topic on the domain, seen by a probe node after ``topics_wanted``
    seconds (the graph is up and flying by then)."""
    import rclpy

    time.sleep(topics_wanted)
    rclpy.init()
    try:
        node = rclpy.create_node('graph_cost_probe')
        time.sleep(3.0)  # discovery
        counts = {name: node.count_subscribers(name)
                  for name, _ in node.get_topic_names_and_types()}
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
    return counts


def main(argv: list[str] | None = None) -> int:
    """Fly once, print the JSON."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--keep', metavar='DIR', help='record the flight here (must not exist)')
    parser.add_argument('--probe-after', type=float, default=PROBE_AFTER_S, metavar='S',
                        help=f'wall time before the subscribers are counted [s] (default '
                             f'{PROBE_AFTER_S:g}: the default mission is flying by then)')
    parser.add_argument('fly_args', nargs=argparse.REMAINDER,
                        help='arguments for quad fly (after --)')
    args = parser.parse_args(argv)
    fly_args = [a for a in args.fly_args if a != '--']
    quad = Path(sys.executable).with_name('quad')
    with tempfile.TemporaryDirectory(prefix='graph_cost_') as scratch:
        record = Path(args.keep) if args.keep else Path(scratch) / 'bag'
        proc = subprocess.Popen([str(quad), 'fly', '--json', '--record', str(record),
                                 *fly_args], stdout=subprocess.PIPE, text=True)
        cpu: dict[int, tuple[str, float]] = {}
        stop = threading.Event()
        sampler = threading.Thread(target=_sample, args=(proc.pid, cpu, stop), daemon=True)
        sampler.start()
        subscribers: dict[str, int] = {}
        probe = threading.Thread(target=lambda: subscribers.update(
            _subscribers(args.probe_after)), daemon=True)
        probe.start()
        out, _ = proc.communicate()
        stop.set()
        sampler.join()
        probe.join(timeout=30)
        flight = json.loads(out)
        from quad_bag import bag_info

        counts = {t.name: t.message_count for t in bag_info(str(record)).topics}
    sim_s = flight.get('sim_time_s') or float('nan')
    per_process: dict[str, float] = {}
    for name, seconds in cpu.values():
        if name in ('quad', 'graph_cost'):
            continue
        per_process[name] = per_process.get(name, 0.0) + seconds
    published = {t: round(c / sim_s, 1) for t, c in sorted(counts.items())}
    received = {t: round(c * subscribers.get(t, 0) / sim_s, 1) for t, c in sorted(counts.items())}
    print(json.dumps({
        'benchmark': 'graph_cost', 'python': platform.python_version(),
        'fly_args': fly_args, 'success': flight['success'], 'reason': flight['reason'],
        'sim_time_s': sim_s, 'wall_time_s': flight['wall_time_s'],
        'realtime_factor': flight['realtime_factor'],
        'final_error_m': flight.get('final_error_m'), 'replans': flight.get('replans'),
        'cpu_s_per_sim_s': {k: round(v / sim_s, 3) for k, v in sorted(per_process.items())},
        'cpu_s_per_sim_s_total': round(sum(per_process.values()) / sim_s, 3),
        'subscribers': {t: subscribers.get(t, 0) for t in sorted(counts)},
        'published_per_sim_s': published, 'received_per_sim_s': received,
        'received_per_sim_s_total': round(sum(received.values()), 1),
    }, indent=2))
    return 0 if flight['success'] else 3


if __name__ == '__main__':
    sys.exit(main())

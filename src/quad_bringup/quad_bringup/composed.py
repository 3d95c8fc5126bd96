"""Run every node of a graph in one process with one executor (``quad launch --composed``).

Each node module exposes its Node class as ``NODE_CLASS``; every node gets exactly the ROS
arguments it would get in its own process (name, namespace, parameter files, remappings).
A required node whose ``finished`` future completes ends the process, as its own process would,
with that node's ``exit_code``.

The control loop's streams pass between the nodes directly (``quad_common.ros.intra``: the
process installs a bus before it creates the nodes and runs its queue between executor
steps), and go out on DDS while another process listens. With ``--record DIR`` the recorder
is a node of the process too (created first, destroyed last), recording every topic into DIR,
the bus's streams straight from the bus: no message of the control loop crosses DDS.
"""
from __future__ import annotations

import argparse
import importlib
import sys
import tempfile
from pathlib import Path
from typing import Any

from quad_bringup.graph import GraphError, load_graph, ros_arguments

EXIT_BAD_INPUT = 2
#: Bus deliveries between two executor steps (about eight control periods).
BUS_BATCH = 50


def main(argv: list[str] | None = None) -> int:
    """Entry point: ``python -m quad_bringup.composed GRAPH.yaml``."""
    parser = argparse.ArgumentParser(prog='quad_composed', description=__doc__.splitlines()[0])
    parser.add_argument('graph', help='graph file')
    parser.add_argument('--record', metavar='DIR', help='record every topic into this bag')
    args, _ = parser.parse_known_args(argv)
    try:
        graph = load_graph(args.graph)
    except GraphError as exc:
        print(f'quad_composed: error: {exc}', file=sys.stderr)
        return EXIT_BAD_INPUT

    import signal
    import threading

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions

    from quad_common.ros.intra import install_bus, uninstall_bus
    from quad_common.ros.node_main import (
        SPIN_PERIOD_S,
        flush_publishers,
        make_executor,
        profiled,
        stop_with_deadline,
    )

    # signals end the spin between callbacks (see quad_common.ros.node_main)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop_with_deadline(stop))
    executor = None
    bus = install_bus()
    nodes = []
    jobs = []
    code = 0
    with tempfile.TemporaryDirectory(prefix='quad_composed_') as scratch:
        try:
            classes = []
            for spec in graph.nodes:
                try:
                    classes.append(importlib.import_module(spec.module_path).NODE_CLASS)
                except AttributeError:
                    raise GraphError(f"node '{spec.name}': module {spec.module_path} has no "
                                     'NODE_CLASS to compose') from None
            # one executor for all: the SingleThreadedExecutor if a node needs it
            kinds = {getattr(c, 'executor_kind', None) for c in classes}
            executor = make_executor(kind='single' if 'single' in kinds else None)
            if args.record:
                recorder = _recorder(args.record)
                nodes.append(recorder)
                executor.add_node(recorder)
            for spec, node_class in zip(graph.nodes, classes, strict=True):
                try:
                    node = node_class(cli_args=ros_arguments(spec, Path(scratch)),
                                      use_global_arguments=False)
                except (ValueError, OSError) as exc:
                    raise GraphError(f"node '{spec.name}' ({spec.module_path}) failed to start: "
                                     f'{exc}') from exc
                nodes.append(node)
                executor.add_node(node)
                if spec.required and getattr(node, 'finished', None) is not None:
                    jobs.append(node)
            # as in separate processes, a required node that finishes its job ends the graph
            with profiled('composed'):
                while not stop.is_set() and not any(job.finished.done() for job in jobs):
                    # DDS (timers, services, the slower topics) between batches of the bus
                    executor.spin_once(timeout_sec=0.0 if bus.queue else SPIN_PERIOD_S)
                    bus.drain(BUS_BATCH)
            done = [job for job in jobs if job.finished.done()]
            code = int(getattr(done[0], 'exit_code', 0)) if done else 0
            if done:  # the graph's last messages reach the recorder before the process ends
                flush_publishers(nodes)
            _drain(executor, bus, nodes)
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        except GraphError as exc:
            print(f'quad_composed: error: {exc}', file=sys.stderr)
            code = EXIT_BAD_INPUT
        finally:
            for node in reversed(nodes):
                if executor is not None and node in executor.get_nodes():
                    executor.remove_node(node)
                node.destroy_node()
            if executor is not None:
                executor.shutdown()
            uninstall_bus()
            rclpy.try_shutdown()
    return code


#: At the end, keep delivering while the recorder still gets messages, up to this long [s],
#: and until it has had none for DRAIN_QUIET_S (as a recorder in its own process drains).
DRAIN_S = 3.0
DRAIN_QUIET_S = 0.3


def _recorder(output: str) -> Any:
    """The recorder node of the process: every topic into ``output``."""
    from quad_bag.recorder_node import RecorderNode

    return RecorderNode(cli_args=['--ros-args', '-r', '__node:=recorder', '-p',
                                  f'output:={output}', '-p', 'all_topics:=true'],
                        use_global_arguments=False)


def _drain(executor: Any, bus: Any, nodes: list[Any]) -> None:
    """Deliver what is still queued on the bus and in DDS (the mission's last state and
    events) to the recorder, and to it only (the graph must not fly on: in lockstep it
    would), while it keeps getting messages."""
    import time
    from collections import deque

    recorders = [n for n in nodes if hasattr(n, 'activity')]
    if not recorders:
        return
    for node in nodes:
        if node not in recorders:
            executor.remove_node(node)
    keep = {id(c) for r in recorders for c in r.bus_callbacks}
    bus.queue = deque(item for item in bus.queue if id(item[0]) in keep)
    bus.routes = {t: [c for c in cbs if id(c) in keep] for t, cbs in bus.routes.items()}
    start = time.monotonic()
    quiet_since, before = start, None
    while time.monotonic() - start < DRAIN_S and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        bus.drain(10_000)
        executor.spin_once(timeout_sec=0.02)
        activity = [n.activity for n in recorders]
        if activity != before or bus.queue:
            quiet_since, before = time.monotonic(), activity


if __name__ == '__main__':
    raise SystemExit(main())

"""The one ``main()`` every node uses: argparse ``--help``, rclpy init, spin, clean shutdown.

Modelled on the Jazzy ``ros2/demos`` talker: KeyboardInterrupt and ExternalShutdownException
(rclpy's SIGINT/SIGTERM handlers) end the spin, the node is destroyed before the context is
shut down, and ``rclpy.try_shutdown`` tolerates a context already shut down by a signal.
"""
from __future__ import annotations

import argparse
import contextlib
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from typing import Any

#: Exit code of a node that failed at start-up (bad parameter, missing file, ...).
EXIT_STARTUP_FAILURE = 2
#: Longest a spin step waits before the loop checks for a signal or a finished job [s].
SPIN_PERIOD_S = 0.1
#: Environment variable choosing the executor: ``events`` (default) or ``single``.
EXECUTOR_ENV = 'QUAD_EXECUTOR'
#: Environment variable naming a directory: each node's spin is profiled (cProfile, in CPU
#: time: on a busy machine wall time is mostly other processes') into ``<dir>/<node
#: name>.prof`` (``python -m pstats`` reads it), for finding where time goes.
PROFILE_ENV = 'QUAD_PROFILE_DIR'


def make_executor(context: Any = None, kind: str | None = None) -> Any:
    """The executor every process of the stack spins: rclpy's EventsExecutor (C++, about three
    times less overhead per callback than the SingleThreadedExecutor, which matters at 500
    messages per simulated second per topic), or the SingleThreadedExecutor with
    ``QUAD_EXECUTOR=single`` or ``kind='single'`` (a node whose callbacks take the message
    info, such as the recorder's: the EventsExecutor cannot call those)."""
    import os

    choice = kind or os.environ.get(EXECUTOR_ENV, 'events')
    if choice not in ('events', 'single'):
        raise ValueError(f'{EXECUTOR_ENV}={choice!r}: expected events or single')
    if choice == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    from rclpy.executors import SingleThreadedExecutor

    return SingleThreadedExecutor(context=context)


def _spin(node: Any, drain_s: float) -> int:
    """``_spin_node``, profiled when ``QUAD_PROFILE_DIR`` is set (see PROFILE_ENV)."""
    with profiled(node.get_name()):
        return _spin_node(node, drain_s)


@contextlib.contextmanager
def profiled(name: str) -> Iterator[None]:
    """Profile the block into ``$QUAD_PROFILE_DIR/<name>.prof`` when that variable is set
    (cProfile in CPU time, see PROFILE_ENV); otherwise just run it."""
    import os

    directory = os.environ.get(PROFILE_ENV)
    if not directory:
        yield
        return
    import cProfile
    import time
    from pathlib import Path

    profile = cProfile.Profile(time.process_time)
    profile.enable()
    try:
        yield
    finally:
        profile.disable()
        Path(directory).mkdir(parents=True, exist_ok=True)
        profile.dump_stats(str(Path(directory) / f'{name}.prof'))


def _spin_node(node: Any, drain_s: float) -> int:
    """Spin until SIGINT or SIGTERM (or the node's ``finished`` future); with ``drain_s`` > 0
    then keep taking what is still arriving until it has been quiet for a while (at most
    ``drain_s``), so a recorder loses nothing in flight. Returns the node's exit code.

    The signals only set a flag checked between callbacks: no KeyboardInterrupt is raised
    inside a callback (the EventsExecutor would report it as a failed callback)."""
    import signal
    import threading
    import time

    import rclpy

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop_with_deadline(stop))
    executor = make_executor(node.context, getattr(node, 'executor_kind', None))
    executor.add_node(node)
    finished = getattr(node, 'finished', None)
    while not stop.is_set() and rclpy.ok(context=node.context) and not (
            finished is not None and finished.done()):
        executor.spin_once(timeout_sec=SPIN_PERIOD_S)
    if finished is not None and finished.done() and not stop.is_set():
        # a node that finished its job: its last messages (a mission's final state) are on
        # their way to reliable subscribers still; keep serving them a moment
        linger_end = time.monotonic() + LINGER_S
        while time.monotonic() < linger_end and rclpy.ok(context=node.context):
            executor.spin_once(timeout_sec=0.05)
        flush_publishers([node])
    deadline = time.monotonic() + drain_s
    quiet_since = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        before = getattr(node, 'activity', None)
        executor.spin_once(timeout_sec=0.02)
        if getattr(node, 'activity', None) != before:
            quiet_since = time.monotonic()
    executor.remove_node(node)
    executor.shutdown()
    if finished is not None and finished.done():
        return int(getattr(node, 'exit_code', 0))  # the node's verdict on its job
    return 0


#: A node that finished its job keeps spinning this long before it exits [s].
LINGER_S = 0.5
#: After SIGINT or SIGTERM a process that has not ended within this [s] exits at once with
#: EXIT_STUCK: one orphaned by a SIGKILLed launcher (PR_SET_PDEATHSIG sends SIGTERM) has nobody
#: to kill it, and a graph left running on the ROS domain spoils every later run there (seen
#: once: a composed process hung in its shutdown for an hour). Its bag stays readable to the
#: last flushed chunk.
STOP_DEADLINE_S = 20.0
EXIT_STUCK = 124


def stop_with_deadline(stop: Any) -> None:
    """Signal handler's work: set ``stop`` and, the first time, start the deadline."""
    import os
    import threading

    if stop.is_set():
        return
    stop.set()

    def _deadline() -> None:
        time.sleep(STOP_DEADLINE_S)
        os._exit(EXIT_STUCK)

    threading.Thread(target=_deadline, name='stop_deadline', daemon=True).start()
#: Longest wait at exit for reliable subscribers to acknowledge what was published [s].
FLUSH_TIMEOUT_S = 3.0


def flush_publishers(nodes: Sequence[Any], timeout_s: float = FLUSH_TIMEOUT_S) -> bool:
    """Wait until every reliable subscriber (the recorder in its process) has acknowledged
    every message the ``nodes`` published, for up to ``timeout_s`` in all; True if all were.
    A node's last messages (a mission's final event) are otherwise lost when its process
    exits before a starved recorder took them."""
    from rclpy.duration import Duration

    deadline = time.monotonic() + timeout_s
    acked = True
    for node in nodes:
        for publisher in list(node.publishers):
            left = deadline - time.monotonic()
            if left <= 0:
                return False
            try:
                acked &= bool(publisher.wait_for_all_acked(Duration(seconds=left)))
            except Exception:  # noqa: BLE001 - a best-effort wait at exit
                acked = False
    return acked
#: With draining: the wait after the last message before stopping [s].
DRAIN_QUIET_S = 0.3


def run_node(node_factory: Callable[[], Any], description: str,
             argv: Sequence[str] | None = None, prog: str | None = None,
             drain_s: float = 0.0) -> int:
    """Parse non-ROS arguments (only ``--help``), then create the node and spin it.

    A node with a ``finished`` attribute (an rclpy Future) is spun until that future is done,
    so a node with a bounded job ends its process by itself (with its ``exit_code``
    attribute as the exit code, 0 when it has none). SIGINT and SIGTERM end the spin
    between callbacks. With ``drain_s`` > 0 the node, before it is destroyed, takes what is
    still arriving (for up to ``drain_s``) while its ``activity`` counter keeps changing.
    A node class may name its executor in ``executor_kind`` (see ``make_executor``).
    Returns the process exit code: 0 after a clean shutdown, EXIT_STARTUP_FAILURE when the
    node could not be created (its error is printed on stderr, naming what was wrong).
    """
    import rclpy
    from rclpy.exceptions import ParameterException
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args

    args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog='ROS arguments go after --ros-args, e.g. --ros-args --params-file FILE '
               '-p name:=value -r from:=to -r __ns:=/quad1')
    parser.parse_args(remove_ros_args(args)[1:])

    from rclpy.signals import SignalHandlerOptions
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)  # see _spin
    node = None
    code = 0
    try:
        node = node_factory()
        code = _spin(node, drain_s)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError, ParameterException) as exc:
        if node is not None:
            raise
        print(f'{prog or args[0]}: error: {exc}', file=sys.stderr)
        code = EXIT_STARTUP_FAILURE
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code

"""The one ``main()`` every node uses: argparse ``--help``, rclpy init, spin, clean shutdown.

Modelled on the Jazzy ``ros2/demos`` talker: KeyboardInterrupt and ExternalShutdownException
(rclpy's SIGINT/SIGTERM handlers) end the spin, the node is destroyed before the context is
shut down, and ``rclpy.try_shutdown`` tolerates a context already shut down by a signal.
"""
from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence
from typing import Any

#: Exit code of a node that failed at start-up (bad parameter, missing file, ...).
EXIT_STARTUP_FAILURE = 2


def _spin_draining(node: Any, drain_s: float) -> None:
    """Spin until SIGINT or SIGTERM, then keep taking what is still arriving until it has
    been quiet for a while (at most ``drain_s``), so a recorder loses nothing in flight."""
    import signal
    import threading
    import time

    from rclpy.executors import SingleThreadedExecutor

    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    finished = getattr(node, 'finished', None)
    while not stop.is_set() and not (finished is not None and finished.done()):
        executor.spin_once(timeout_sec=0.05)
    deadline = time.monotonic() + drain_s
    quiet_since = time.monotonic()
    while time.monotonic() < deadline and time.monotonic() - quiet_since < DRAIN_QUIET_S:
        before = getattr(node, 'activity', None)
        executor.spin_once(timeout_sec=0.02)
        if getattr(node, 'activity', None) != before:
            quiet_since = time.monotonic()
    executor.remove_node(node)
    executor.shutdown()


#: With draining: the wait after the last message before stopping [s].
DRAIN_QUIET_S = 0.3


def run_node(node_factory: Callable[[], Any], description: str,
             argv: Sequence[str] | None = None, prog: str | None = None,
             drain_s: float = 0.0) -> int:
    """Parse non-ROS arguments (only ``--help``), then create the node and spin it.

    A node with a ``finished`` attribute (an rclpy Future) is spun until that future is done,
    so a node with a bounded job ends its process by itself (with its ``exit_code``
    attribute as the exit code, 0 when it has none). With ``drain_s`` > 0 the node
    handles SIGINT/SIGTERM itself and, before it is destroyed, takes what is still arriving
    (for up to ``drain_s``) while its ``activity`` counter keeps changing. Returns the process
    exit code: 0 after a clean shutdown, EXIT_STARTUP_FAILURE when the node could not be
    created (its error is printed on stderr, naming what was wrong).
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

    if drain_s > 0:
        from rclpy.signals import SignalHandlerOptions
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    else:
        rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_factory()
        finished = getattr(node, 'finished', None)
        if drain_s > 0:
            _spin_draining(node, drain_s)
        elif finished is not None:
            rclpy.spin_until_future_complete(node, finished)
            code = int(getattr(node, 'exit_code', 0))  # the node's verdict on its job
        else:
            rclpy.spin(node)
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

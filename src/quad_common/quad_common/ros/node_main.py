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


def run_node(node_factory: Callable[[], Any], description: str,
             argv: Sequence[str] | None = None, prog: str | None = None) -> int:
    """Parse non-ROS arguments (only ``--help``), then create the node and spin it.

    A node with a ``finished`` attribute (an rclpy Future) is spun until that future is done,
    so a node with a bounded job ends its process by itself. Returns the process exit code:
    0 after a clean shutdown, EXIT_STARTUP_FAILURE when the node
    could not be created (its error is printed on stderr, naming what was wrong).
    """
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.utilities import remove_ros_args

    args = list(sys.argv if argv is None else argv)
    parser = argparse.ArgumentParser(
        prog=prog, description=description,
        epilog='ROS arguments go after --ros-args, e.g. --ros-args --params-file FILE '
               '-p name:=value -r from:=to -r __ns:=/quad1')
    parser.parse_args(remove_ros_args(args)[1:])

    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = node_factory()
        finished = getattr(node, 'finished', None)
        if finished is not None:
            rclpy.spin_until_future_complete(node, finished)
        else:
            rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except (ValueError, OSError) as exc:
        if node is not None:
            raise
        print(f'{prog or args[0]}: error: {exc}', file=sys.stderr)
        code = EXIT_STARTUP_FAILURE
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code

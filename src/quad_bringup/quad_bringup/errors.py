"""Exit codes and the bad-input error of the ``quad`` command (ROS-free).

Kept apart from ``cli`` so that command modules can raise UsageError even when ``cli`` runs as
``python -m quad_bringup.cli`` (there it is the ``__main__`` module, a second copy).
"""

EXIT_OK = 0
EXIT_ERROR = 1
EXIT_BAD_INPUT = 2
EXIT_FAILED = 3


class UsageError(Exception):
    """Bad input from the user: printed as ``quad: error: ...`` with exit code 2."""

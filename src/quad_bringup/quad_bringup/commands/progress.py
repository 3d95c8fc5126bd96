"""Progress lines of long ``quad`` commands on a terminal (quiet with ``--json``)."""
from __future__ import annotations

import sys
import time


class Progress:
    """Progress lines on stderr when it is a terminal and --json was not asked for."""

    def __init__(self, quiet: bool) -> None:
        self.enabled = not quiet and sys.stderr.isatty()
        self.t0 = time.perf_counter()

    def __call__(self, text: str) -> None:
        """Print one progress line."""
        if self.enabled:
            print(f'[{time.perf_counter() - self.t0:7.1f} s] {text}', file=sys.stderr,
                  flush=True)

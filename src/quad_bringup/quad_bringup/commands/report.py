"""``quad report DIR``: plots and a summary of a recorded mission (``quad fly``'s bag)."""
from __future__ import annotations

import argparse
import json
from typing import Any

from quad_bag.reader import BagError
from quad_bringup.arguments import EXIT_OK, usage_error
from quad_bringup.commands.progress import Progress
from quad_common.json_text import dumps_json


def register(sub: Any) -> None:
    """Add ``quad report`` to the ``quad`` parser."""
    parser = sub.add_parser(
        'report', help='plots and summary.md of a recorded mission',
        description='Read a mission bag (quad fly --record DIR) and write into DIR/report/: '
                    'top_view.png (known, hidden and discovered buildings, every plan, the '
                    'flown path), altitude.png, target_distance.png (the thesis\' Fig. VIII.10), '
                    'ekf_error.png (with the 3-sigma band), planner_stats.png (per event), '
                    'summary.md and summary.json; injected faults (/faults) and failsafe '
                    'actions (/mission/events) are marked on the time plots and listed. The '
                    'true city, hidden ids and goal come from the fly.json next to the bag '
                    'when there is one. A bag cut short (its recorder killed) or split over '
                    'several files (a restarted recorder) is reported on as far as it goes.')
    parser.add_argument('bag', metavar='DIR', help='the bag directory')
    parser.add_argument('--out', metavar='DIR', help='write here instead of DIR/report/')
    parser.add_argument('--json', action='store_true',
                        help='print the summary and the files written as one JSON document')
    parser.set_defaults(handler=cmd_report)


def cmd_report(args: argparse.Namespace) -> int:
    """Write the report; exit 2 for a missing or unreadable bag."""

    from quad_evaluation.report import write_report

    progress = Progress(quiet=args.json)
    progress(f'reading {args.bag}')
    try:
        written = write_report(args.bag, args.out)
    except (BagError, ValueError, OSError) as exc:
        raise usage_error(f'quad report: {exc}') from exc
    summary = next((p for p in written if p.name == 'summary.json'), None)
    if args.json:
        document = {'files': [str(p) for p in written],
                    'summary': json.loads(summary.read_text()) if summary else None}
        print(dumps_json(document))
    else:
        print(f'report of {args.bag}: {len(written)} files in {written[0].parent}')
        for path in written:
            print(f'  {path}')
    return EXIT_OK

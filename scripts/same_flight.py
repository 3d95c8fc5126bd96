#!/usr/bin/env python3
"""Do two recorded flights have the same ground truth? Prints one JSON document.

    .venv/bin/python scripts/same_flight.py BAG_A BAG_B

Exit code 0 when they are bit-identical up to the mission end (quad_evaluation.same_flight),
3 when they differ, 2 for a path that is not a flight's bag. Used to show that a change of
code or layout does not change a flight: fly the same mission with the same seed before and
after (``quad fly --seed 7 --record DIR``) and compare the two bags.
"""
from __future__ import annotations

import argparse
import json
import sys

from quad_bag import BagError
from quad_evaluation.flight_summary import load_flight
from quad_evaluation.same_flight import compare_ground_truth


def main(argv: list[str] | None = None) -> int:
    """Compare the ground truth of two bags."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('bags', nargs=2, metavar='BAG')
    args = parser.parse_args(argv)
    try:
        a, b = (load_flight(bag) for bag in args.bags)
    except (BagError, ValueError) as exc:
        print(f'same_flight: {exc}', file=sys.stderr)
        return 2
    result = {'bags': args.bags, **compare_ground_truth(a, b)}
    print(json.dumps(result, indent=2))
    return 0 if result['identical'] else 3


if __name__ == '__main__':
    sys.exit(main())

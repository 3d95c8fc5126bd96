"""Grade ``quad scenario gps-outage --record DIR`` bags from their messages alone.

Every bag in DIR (or DIR itself, one bag) is read back, ``/odom`` against
``/ground_truth/odom`` at every stamp the two share (500 Hz), and graded with the scenario's own
outage figures (``quad_evaluation.ekf_scenarios.outage_figures``): the largest vertical and
horizontal errors in the 10 s outage and the largest horizontal error over 3 times the
filter's horizontal sigma; then the bars of issue 19 over the bags (every vertical error at
most 1 m, every horizontal error within 3 sigma, the mean horizontal peak at most 2 m). Prints
one JSON document; exit 0 when every bar holds, 3 otherwise.

    .venv/bin/python scripts/regrade_outage.py runs/outage
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from quad_evaluation.ekf_scenario_conversions import regrade_outage_bag
from quad_evaluation.ekf_scenarios import (
    OUTAGE_HORIZONTAL_MEAN_M,
    OUTAGE_VERTICAL_M,
    outage_aggregate,
)


def bags(root: Path) -> list[Path]:
    """The bags under ``root`` (itself when it is one), in name order."""
    if (root / 'metadata.yaml').is_file():
        return [root]
    return sorted(p for p in root.iterdir() if (p / 'metadata.yaml').is_file())


def main(argv: list[str] | None = None) -> int:
    """Regrade the bags, print the JSON document; the exit code says whether the bars hold."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('dir', type=Path, help='a bag, or a folder of bags')
    args = parser.parse_args(argv)
    found = bags(args.dir)
    if not found:
        parser.error(f'no bag in {args.dir}')
    runs = [{'bag': p.name, **regrade_outage_bag(p)} for p in found]
    (mean,) = outage_aggregate(runs)
    bars = {
        'vertical_error_max_m': max(r['vertical_error_max_m'] for r in runs),
        'horizontal_error_over_3sigma_max': max(r['horizontal_error_over_3sigma_max']
                                                for r in runs),
        'horizontal_error_mean_m': mean.value,
        'horizontal_error_worst_m': max(r['horizontal_error_max_m'] for r in runs),
    }
    passed = (bars['vertical_error_max_m'] <= OUTAGE_VERTICAL_M
              and bars['horizontal_error_over_3sigma_max'] <= 1.0
              and bars['horizontal_error_mean_m'] <= OUTAGE_HORIZONTAL_MEAN_M)
    print(json.dumps({'benchmark': 'regrade_outage', 'bags': len(runs), 'passed': passed,
                      **{k: round(float(v), 4) for k, v in bars.items()},
                      'vertical_error_mean_m': round(float(np.mean(
                          [r['vertical_error_max_m'] for r in runs])), 4),
                      'runs': runs}, indent=2))
    return 0 if passed else 3


if __name__ == '__main__':
    sys.exit(main())

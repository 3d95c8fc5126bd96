"""Two recorded flights compared stamp by stamp (quad_evaluation.same_flight, the check behind
scripts/same_flight.py and the flight test's composed-against-separate comparison)."""
from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
from test_bringup_report import flight_bag, straight

from harness import PYTHON
from quad_evaluation.flight_summary import load_flight
from quad_evaluation.same_flight import compare_ground_truth

STATES = ((0.0, 'MANUAL'), (0.5, 'TAKEOFF'), (9.0, 'DISARMING'), (9.5, 'MANUAL'))


def nudged(t_s: float) -> np.ndarray:
    """The straight flight, 1 um further north from 4 s on."""
    return straight(t_s) + (np.array([0.0, 1e-6, 0.0]) if t_s >= 4.0 else 0.0)


def test_the_same_flight_is_identical_and_a_micrometre_is_found(tmp_path):
    a = load_flight(flight_bag(tmp_path / 'a', states=STATES))
    same = compare_ground_truth(a, load_flight(flight_bag(tmp_path / 'b', states=STATES)))
    assert same['identical'] and same['max_position_difference_m'] == 0.0
    # up to the mission's end less 0.1 s: 9.4 s at one stamp per STEP_NS
    assert same['end_s'] == 9.4 and same['stamps'][0] == same['stamps'][1] > 0
    other = compare_ground_truth(a, load_flight(flight_bag(tmp_path / 'c', nudged,
                                                           states=STATES)))
    assert not other['identical']
    assert other['first_difference_s'] == 4.0
    assert other['max_position_difference_m'] == 1e-6


def test_the_script_exits_3_on_a_difference_and_2_on_a_missing_bag(tmp_path):
    a = flight_bag(tmp_path / 'a', states=STATES)
    c = flight_bag(tmp_path / 'c', nudged, states=STATES)
    script = str(Path(__file__).resolve().parents[2] / 'scripts' / 'same_flight.py')
    run = subprocess.run([PYTHON, script, str(a), str(c)], capture_output=True, text=True,
                         timeout=60)
    assert run.returncode == 3 and '"identical": false' in run.stdout
    run = subprocess.run([PYTHON, script, str(a), str(tmp_path / 'nope')], capture_output=True,
                         text=True, timeout=60)
    assert run.returncode == 2 and 'nope' in run.stderr

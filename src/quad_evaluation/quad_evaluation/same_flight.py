"""Whether two recorded flights flew the same: ground truth compared stamp by stamp.

In lockstep a flight depends on its seed only, so two flights of one mission with one seed
(another layout, another build of the code) must have bit-identical ground truth. The
comparison runs up to the earlier of the two missions' ends: after it the vehicle idles on the
ground until the launch has stopped every node, for as long as that takes in wall time. While
lockstep waits the sim repeats the current ground truth every 0.2 s of wall time, so the bag
holds one sample per stamp only after those repeats are dropped (``load_flight`` does).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from quad_evaluation.flight_summary import FlightData

#: Taken off the earlier mission end [s]: a state's time comes from the log-to-simulated time
#: map, to a few ms.
END_MARGIN_S = 0.1


def compare_ground_truth(a: FlightData, b: FlightData) -> dict[str, Any]:
    """``identical`` (stamps, positions and velocities bit for bit up to the mission end, and
    the same mission states), the number of stamps compared, the first stamp where they differ
    and the largest position difference [m] over the common stamps."""
    end_s = min(a.states[-1][0] if a.states else a.truth_t_s[-1],
                b.states[-1][0] if b.states else b.truth_t_s[-1]) - END_MARGIN_S
    ia, ib = a.truth_t_s <= end_s, b.truth_t_s <= end_s
    ta, tb = a.truth_t_s[ia], b.truth_t_s[ib]
    common, ja, jb = np.intersect1d(ta, tb, assume_unique=True, return_indices=True)
    pa, pb = a.truth_p_W[ia][ja], b.truth_p_W[ib][jb]
    va, vb = a.truth_v_W[ia][ja], b.truth_v_W[ib][jb]
    differs = np.flatnonzero((pa != pb).any(axis=1) | (va != vb).any(axis=1))
    same_states = [s for _, s in a.states] == [s for _, s in b.states]
    identical = (np.array_equal(ta, tb) and differs.size == 0 and same_states)
    return {
        'identical': bool(identical),
        'stamps': [int(ta.size), int(tb.size)],
        'common_stamps': int(common.size),
        'end_s': float(end_s),
        'first_difference_s': float(common[differs[0]]) if differs.size else None,
        'max_position_difference_m': float(np.abs(pa - pb).max()) if common.size else None,
        'same_mission_states': same_states,
        'final_position_m': [a.truth_p_W[-1].tolist(), b.truth_p_W[-1].tolist()],
    }

"""Speed of the lidar ray casting on a city, measured along one of its streets (ROS-free).

The sensor flies the length of the street nearest the city's centre (a straight strip, running
north-south or east-west, that no box footprint touches), heading along it, and every scan is
timed with ``time.perf_counter``.
"""
from __future__ import annotations

import math
import statistics
import time
from typing import Any

import numpy as np

from quad_common.world import World
from quad_sim.lidar import Lidar, LidarConfig

#: Half width of the strip that must be free of boxes for a line to count as a street [m]:
#: FCND-like cities have 20 m streets (quad_common.citygen).
STREET_HALF_WIDTH_M = 5.0
#: Spacing of the candidate street centre lines [m].
STREET_STEP_M = 1.0
#: Distance kept from the city's edges at both ends of the street [m].
STREET_END_MARGIN_M = 30.0
#: Untimed scans before the timed ones (warm caches, first allocations).
WARMUP_SCANS = 5
#: Elevation span of the benchmark's rings [deg], as the default LidarConfig's (-15, 0, 15).
ELEVATION_SPAN_DEG = (-15.0, 15.0)


def find_street(world: World) -> tuple[int, float, float, float]:
    """The street whose centre line is nearest the city's centre: (axis it runs along, 0 east
    or 1 north; its centre line's coordinate on the other axis [m; map ENU]; start; end [m]
    along it).

    ValueError if no straight strip ``2 * STREET_HALF_WIDTH_M`` wide crosses the whole city.
    """
    lo, hi = world.bounds()
    centre = (lo + hi) / 2.0
    best: tuple[float, int, float] | None = None
    for along in (1, 0):
        across = 1 - along
        lines = np.arange(math.ceil(lo[across]), math.floor(hi[across]) + 1, STREET_STEP_M)
        blocked = ((world.lower[None, :, across] < lines[:, None] + STREET_HALF_WIDTH_M)
                   & (world.upper[None, :, across] > lines[:, None] - STREET_HALF_WIDTH_M))
        free = lines[~blocked.any(axis=1)]
        # the centre line of each run of neighbouring free lines
        runs = np.split(free, np.flatnonzero(np.diff(free) > STREET_STEP_M * 1.5) + 1)
        for run in (r for r in runs if len(r)):
            line = float((run[0] + run[-1]) / 2.0)
            offset = abs(line - centre[across])
            if best is None or offset < best[0]:
                best = (offset, along, line)
    if best is None:
        raise ValueError('lidar_benchmark: no straight street crosses the city')
    _, along, line = best
    start, end = lo[along] + STREET_END_MARGIN_M, hi[along] - STREET_END_MARGIN_M
    if start >= end:
        start, end = lo[along], hi[along]
    return along, line, float(start), float(end)


def lidar_benchmark(world: World, rays: int = 1000, scans: int = 200, *,
                    vertical_beams: int = 4, altitude_m: float = 10.0,
                    max_range_m: float = 30.0) -> dict[str, Any]:
    """Time ``scans`` scans of about ``rays`` rays (``vertical_beams`` rings over -15..15 deg,
    ``ceil(rays / vertical_beams)`` azimuths each) at evenly spaced positions along a street,
    ``altitude_m`` above ground [m]. Returns a JSON-friendly dict: ``median_ms`` and
    ``p95_ms`` per scan, ``rays``, the boxes considered after culling, the street."""
    if rays < 1 or scans < 1 or vertical_beams < 1:
        raise ValueError(f'lidar_benchmark: rays, scans and vertical_beams must be >= 1, got '
                         f'{rays}, {scans}, {vertical_beams}')
    elevations = (np.linspace(*ELEVATION_SPAN_DEG, vertical_beams) if vertical_beams > 1
                  else np.zeros(1))
    config = LidarConfig(horizontal_beams=math.ceil(rays / vertical_beams),
                         elevations_deg=tuple(float(e) for e in elevations),
                         max_range_m=max_range_m)
    lidar = Lidar(world, config)
    along, line, start, end = find_street(world)
    positions = np.zeros((scans, 3))
    positions[:, along] = np.linspace(start, end, scans)
    positions[:, 1 - along] = line
    positions[:, 2] = altitude_m
    yaw = math.pi / 2.0 if along == 1 else 0.0  # heading north or east
    q_WB = np.array([0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)])

    for p in positions[:WARMUP_SCANS]:
        lidar.scan(p, q_WB)
    times_ms, considered, hits = [], [], []
    for p in positions:
        t0 = time.perf_counter()
        scan = lidar.scan(p, q_WB)
        times_ms.append((time.perf_counter() - t0) * 1e3)
        considered.append(scan.considered)
        hits.append(int(scan.obstacle.sum()))
    times = np.array(times_ms)
    return {
        'rays': config.rays,
        'scans': scans,
        'boxes': len(world),
        'max_range_m': max_range_m,
        'median_ms': round(float(np.median(times)), 4),
        'p95_ms': round(float(np.percentile(times, 95)), 4),
        'max_ms': round(float(times.max()), 4),
        'boxes_considered_median': float(statistics.median(considered)),
        'boxes_considered_max': int(max(considered)),
        'box_hits_median': float(statistics.median(hits)),
        'street': {'along': 'north' if along == 1 else 'east',
                   'at_m': line, 'from_m': start, 'to_m': end, 'altitude_m': altitude_m},
    }

"""Speed of the dynamics core: one vehicle at 1 kHz, hovering open loop in wind and gusts.

The benchmark reads the wall clock (a core never does); the vehicle and the wind get the
simulated time.
"""
from __future__ import annotations

import math
import platform
import time
from typing import Any

from quad_common.vehicle import VehicleParams
from quad_sim.dynamics import Quadrotor, QuadrotorConfig
from quad_sim.wind import WindConfig, WindModel

#: Wind of the benchmark: 3 m/s from the west-south-west plus gusts (a breezy day) [m/s].
BENCH_WIND = WindConfig(mean_W=(3.0, 1.0, 0.0), gust_std_mps=(1.0, 1.0, 0.3), gust_tau_s=2.0,
                        seed=7)
#: Start altitude [m]: high enough that the open-loop drift never reaches the ground in 20 s.
BENCH_ALTITUDE_M = 50.0


def dynamics_benchmark(seconds: float = 20.0, physics_rate_hz: float = 1000.0) -> dict[str, Any]:
    """Step one vehicle for ``seconds`` of simulated time at ``physics_rate_hz``, one ``step``
    per physics period, with the hover thrust m g / 4 per rotor commanded and the wind model
    queried every step; returns JSON-friendly timings and the final state.
    """
    if not (math.isfinite(seconds) and seconds > 0.0):
        raise ValueError(f'seconds: must be a finite number > 0, got {seconds!r}')
    params = VehicleParams()
    quad = Quadrotor(params, p_W=(0.0, 0.0, BENCH_ALTITUDE_M),
                     config=QuadrotorConfig(physics_rate_hz=physics_rate_hz))
    hover = params.hover_thrust_n
    quad.set_state(thrusts_n=(hover,) * 4)
    quad.arm()
    wind = WindModel(BENCH_WIND)
    dt = 1.0 / physics_rate_hz
    steps = round(seconds * physics_rate_hz)
    cmd = [hover] * 4
    t0 = time.perf_counter()
    for k in range(steps):
        t = k * dt
        quad.step(t, dt, cmd, wind.velocity_tuple_W(t))
    wall_s = time.perf_counter() - t0
    simulated_s = steps * dt
    state = quad.twelve_state()
    return {
        'benchmark': 'dynamics',
        'physics_rate_hz': physics_rate_hz,
        'steps': steps,
        'simulated_s': simulated_s,
        'wall_s': round(wall_s, 4),
        'real_time_factor': round(simulated_s / wall_s, 2),
        'steps_per_s': round(steps / wall_s, 1),
        'us_per_step': round(1e6 * wall_s / steps, 3),
        'wind': BENCH_WIND.to_mapping(),
        'final_p_W': [round(float(v), 6) for v in state[0:3]],
        'final_v_W': [round(float(v), 6) for v in state[6:9]],
        'python': platform.python_version(),
        'machine': platform.machine(),
    }

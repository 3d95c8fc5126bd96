"""The one PID of the stack: every control loop owns one (ROS-free).

Derivative on the measurement (no kick when the setpoint steps), an integral clamped to
``integral_limit`` and frozen while the output saturates in the direction that would wind it
up (conditional integration), the output clamped to ``[output_min, output_max]``, and an
optional feed-forward term added before the clamp. Time is passed in as ``dt_s``; nothing here
reads a clock. NaN or infinite inputs raise ValueError (a loop must never turn bad sensor data
into a motor command).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from quad_common.config_field import config_field, require, validate


@dataclass(frozen=True)
class PidConfig:
    """Gains and limits of one loop (units are the loop's own, e.g. m -> m/s)."""

    kp: float = config_field(0.0, 'output/input', 'proportional gain', ge=0.0)
    ki: float = config_field(0.0, 'output/(input s)', 'integral gain', ge=0.0)
    kd: float = config_field(0.0, 'output s/input',
                             "derivative gain (applied to the measurement's rate)", ge=0.0)
    integral_limit: float = config_field(
        math.inf, 'output', "largest magnitude of ki * integral (the integral's share of the "
        'output)', ge=0.0, finite=False)
    output_min: float = config_field(-math.inf, 'output', 'lowest output', finite=False)
    output_max: float = config_field(math.inf, 'output', 'highest output (above output_min)',
                                     finite=False)

    def __post_init__(self) -> None:
        validate(self)
        require(self, 'output_min', self.output_min < self.output_max,
                f'below output_max ({self.output_max})')


class Pid:
    """See the module docstring."""

    def __init__(self, config: PidConfig) -> None:
        self.config = config
        self.integral_term = 0.0
        """``ki * integral of the error`` [output units], always within the limit."""
        self._last_measurement: float | None = None

    def reset(self) -> None:
        """Forget the integral and the last measurement."""
        self.integral_term = 0.0
        self._last_measurement = None

    def update(self, setpoint: float, measurement: float, dt_s: float,
               measurement_rate: float | None = None, feedforward: float = 0.0,
               integrate: bool = True) -> float:
        """One step: the clamped output for this error.

        ``measurement_rate`` (e.g. a velocity from the estimator) is used for the derivative
        when given; otherwise the measurement is differenced over ``dt_s``. ``integrate=False``
        holds the integral (a cascade does so while an outer command is saturated).
        """
        # a finite sum says at once that all four are (one that is not may be an overflow)
        if not math.isfinite(setpoint + measurement + dt_s + feedforward):
            for name, value in (('setpoint', setpoint), ('measurement', measurement),
                                ('dt_s', dt_s), ('feedforward', feedforward)):
                if not math.isfinite(value):
                    raise ValueError(f'pid: {name} is not finite ({value})')
        if dt_s <= 0:
            raise ValueError(f'pid: dt_s must be > 0, got {dt_s}')
        if measurement_rate is None:
            rate = (0.0 if self._last_measurement is None
                    else (measurement - self._last_measurement) / dt_s)
        elif math.isfinite(measurement_rate):
            rate = measurement_rate
        else:
            raise ValueError(f'pid: measurement_rate is not finite ({measurement_rate})')
        self._last_measurement = measurement
        c = self.config
        error = setpoint - measurement
        unclamped = c.kp * error - c.kd * rate + self.integral_term + feedforward
        # integrate unless the output is saturated and the error would push it further
        pushing_up = unclamped >= c.output_max and error > 0
        pushing_down = unclamped <= c.output_min and error < 0
        if integrate and c.ki and not (pushing_up or pushing_down):
            limit = c.integral_limit
            self.integral_term = min(max(self.integral_term + c.ki * error * dt_s, -limit),
                                     limit)
        output = c.kp * error - c.kd * rate + self.integral_term + feedforward
        return min(max(output, c.output_min), c.output_max)

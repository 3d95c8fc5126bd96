"""The Pid: gains, derivative on measurement, integral limits, anti-windup, bad input."""
from __future__ import annotations

import math

import pytest

from quad_control.pid import Pid, PidConfig


def test_proportional_and_feedforward():
    pid = Pid(PidConfig(kp=2.0))
    assert pid.update(3.0, 1.0, 0.01) == pytest.approx(4.0)
    assert pid.update(3.0, 1.0, 0.01, feedforward=0.5) == pytest.approx(4.5)


def test_derivative_is_on_the_measurement_so_a_setpoint_step_gives_no_kick():
    pid = Pid(PidConfig(kp=1.0, kd=0.5))
    pid.update(0.0, 0.0, 0.01)
    out = pid.update(10.0, 0.0, 0.01)  # the setpoint jumps, the measurement does not move
    assert out == pytest.approx(10.0)
    out = pid.update(10.0, 0.1, 0.01)  # measurement rising at 10 units/s: damped
    assert out == pytest.approx(9.9 - 0.5 * 10.0)
    assert pid.update(10.0, 0.1, 0.01, measurement_rate=2.0) == pytest.approx(9.9 - 1.0)


def test_integral_accumulates_and_never_exceeds_its_limit():
    pid = Pid(PidConfig(ki=4.0, integral_limit=0.3))
    outputs = [pid.update(1.0, 0.0, 0.01) for _ in range(100)]
    assert outputs[0] == pytest.approx(0.04)
    assert outputs[4] == pytest.approx(0.2)
    assert max(outputs) == pytest.approx(0.3) and pid.integral_term == pytest.approx(0.3)
    for _ in range(1000):
        pid.update(-5.0, 0.0, 0.01)
        assert abs(pid.integral_term) <= 0.3 + 1e-12
    assert pid.integral_term == pytest.approx(-0.3)


def test_no_windup_while_the_output_saturates():
    pid = Pid(PidConfig(kp=1.0, ki=1.0, output_min=-1.0, output_max=1.0))
    for _ in range(500):  # a large error for 5 s: the output is pinned at its maximum
        assert pid.update(10.0, 0.0, 0.01) == 1.0
    assert pid.integral_term == pytest.approx(0.0)  # frozen: it would only wind up
    # once the error reverses, the output follows at once instead of unwinding for seconds
    assert pid.update(-0.5, 0.0, 0.01) == pytest.approx(-0.5 - 0.005)


def test_a_first_order_plant_settles_without_steady_state_error():
    # x' = u - 0.5 (a constant disturbance); PI brings x to the setpoint
    pid = Pid(PidConfig(kp=3.0, ki=2.0, output_min=-5, output_max=5))
    x, dt = 0.0, 0.01
    for _ in range(2000):
        x += (pid.update(1.0, x, dt) - 0.5) * dt
    assert x == pytest.approx(1.0, abs=1e-4)
    assert pid.integral_term == pytest.approx(0.5, abs=1e-3)


@pytest.mark.parametrize('args, message', [
    ((math.nan, 0.0, 0.01), 'setpoint is not finite'),
    ((0.0, math.inf, 0.01), 'measurement is not finite'),
    ((0.0, 0.0, 0.0), 'dt_s must be > 0'),
])
def test_bad_input_raises(args, message):
    with pytest.raises(ValueError, match=message):
        Pid(PidConfig(kp=1.0)).update(*args)
    with pytest.raises(ValueError, match='measurement_rate is not finite'):
        Pid(PidConfig(kp=1.0)).update(0.0, 0.0, 0.01, measurement_rate=math.nan)


@pytest.mark.parametrize('kwargs, message', [
    ({'kp': -1.0}, r'PidConfig\.kp must be a finite number >= 0 \[output/input\], got -1\.0'),
    ({'ki': math.nan}, r'PidConfig\.ki must be a finite number >= 0 .*, got nan'),
    ({'integral_limit': -1.0}, r'PidConfig\.integral_limit must be a number \(not NaN\) >= 0'),
    ({'output_min': 1.0, 'output_max': 1.0}, r'PidConfig\.output_min must be below output_max'),
])
def test_bad_gains_are_refused(kwargs, message):
    with pytest.raises(ValueError, match=message):
        PidConfig(**kwargs)


def test_integration_can_be_held():
    pid = Pid(PidConfig(ki=1.0))
    pid.update(1.0, 0.0, 0.1)
    assert pid.update(1.0, 0.0, 0.1, integrate=False) == pytest.approx(0.1)
    assert pid.update(1.0, 0.0, 0.1) == pytest.approx(0.2)

"""What one 2 ms control period costs in the cores and the message conversions, without ROS
transport: the floor under any lockstep graph. Prints one JSON document (microseconds per call).

    .venv/bin/python scripts/period_cost.py [--calls N]

Timed: the simulator's ``advance`` (physics at 1 kHz, sensors, ground truth), the EKF's IMU
prediction and its odometry covariances, a whole period of simulator plus EKF (with the GPS and
magnetometer updates when due), one cascade update, and building and decoding the period's
Imu, Odometry and motor command as the nodes do (CDR bytes, ``quad_common.ros.cdr``), with
rclpy's deserialization of the same bytes into message objects for comparison.
"""
from __future__ import annotations

import argparse
import json
import platform
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu

from quad_common.geodesy import LocalFrame
from quad_common.ros.cdr import decode_imu
from quad_common.ros.conversions import (
    imu_bytes,
    motor_command_arrays,
    motor_command_bytes,
    odometry_arrays,
    odometry_bytes,
)
from quad_common.vehicle import VehicleParams
from quad_common.world_io import load_world
from quad_control.cascade import Cascade, CascadeConfig, Setpoint
from quad_estimation.config import EkfConfig
from quad_estimation.ekf import Ekf
from quad_sim.sensors import SensorConfig
from quad_sim.simulator import SimConfig, Simulator

START = (-160.5, -240.5, 5.0)  # the default mission's start, in the air


def _us(call: Callable[[], Any], calls: int) -> float:
    t0 = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - t0) / calls * 1e6


def measure(calls: int) -> dict[str, Any]:
    """Microseconds per call of each timed piece, ``calls`` calls each."""
    world = load_world('default_city')
    vehicle = VehicleParams()
    sim = Simulator(world, vehicle, SensorConfig(), SimConfig(start_position_m=START))
    sim.quad.arm()
    sim.set_command(np.full(4, vehicle.hover_thrust_n))
    ekf = Ekf(EkfConfig(), LocalFrame(world.lat0_deg, world.lon0_deg), vehicle)

    def period() -> None:
        for out in sim.advance():
            d = out.data
            if out.kind == 'imu':
                ekf.predict_imu(out.t_ns, d.accel_B, d.gyro_B)
            elif out.kind == 'gps':
                ekf.update_gps(out.t_ns, d.lat_deg, d.lon_deg, d.alt_m)
            elif out.kind == 'magnetometer':
                ekf.update_mag(out.t_ns, d.field_B, None)

    result: dict[str, float] = {'sim_and_ekf_period_us': _us(period, calls)}
    if not ekf.initialized:
        raise RuntimeError('the EKF did not initialize: raise --calls')
    result['sim_advance_us'] = _us(sim.advance, calls)
    imu = next(o for o in sim.advance() if o.kind == 'imu')
    t = [ekf.state.t_ns]  # the filter's own time: each sample one IMU period on

    def predict() -> None:
        t[0] += 2_000_000
        ekf.predict_imu(t[0], imu.data.accel_B, imu.data.gyro_B)

    result['ekf_predict_imu_us'] = _us(predict, calls)
    result['ekf_odometry_covariances_us'] = _us(ekf.odometry_covariances, calls)
    truth = sim.ground_truth()
    cascade = Cascade(vehicle, CascadeConfig())
    target = Setpoint(np.array(START) + [1.0, 0.0, 0.0])
    result['cascade_update_us'] = _us(lambda: cascade.update(
        0.002, target, truth['p_W'], truth['v_W'], truth['q_WB'], truth['omega_B']), calls)
    accel_var, gyro_var = np.diag(sim.imu.accel_covariance), np.diag(sim.imu.gyro_covariance)
    build_imu = lambda: imu_bytes(imu.t_ns, imu.data.accel_B, imu.data.gyro_B,  # noqa: E731
                                  accel_var, gyro_var)
    result['imu_bytes_build_us'] = _us(build_imu, calls)
    data = build_imu()
    result['imu_decode_us'] = _us(lambda: decode_imu(data), calls)
    result['imu_rclpy_deserialize_us'] = _us(lambda: deserialize_message(data, Imu), calls)
    pose_cov = twist_cov = np.eye(6)
    build_odom = lambda: odometry_bytes(sim.t_ns, truth['p_W'], truth['q_WB'],  # noqa: E731
                                        truth['v_W'], truth['omega_B'], pose_cov, twist_cov)
    result['odometry_bytes_build_us'] = _us(build_odom, calls)
    data = build_odom()
    result['odometry_arrays_from_bytes_us'] = _us(lambda: odometry_arrays(data), calls)
    result['odometry_rclpy_deserialize_us'] = _us(lambda: deserialize_message(data, Odometry),
                                                  calls)
    thrusts = np.full(4, vehicle.hover_thrust_n)
    result['motor_command_bytes_build_us'] = _us(lambda: motor_command_bytes(sim.t_ns, thrusts),
                                                 calls)
    data = motor_command_bytes(sim.t_ns, thrusts)
    result['motor_command_arrays_from_bytes_us'] = _us(lambda: motor_command_arrays(data), calls)
    return {'benchmark': 'period_cost', 'calls': calls, 'python': platform.python_version(),
            'machine': platform.machine(),
            **{k: round(v, 1) for k, v in result.items()}}


def main() -> int:
    """Entry point: the JSON document on stdout."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--calls', type=int, default=2000, help='calls per timing (2000)')
    args = parser.parse_args()
    if args.calls < 100:
        parser.error('--calls: at least 100 (the EKF initializes within them)')
    print(json.dumps(measure(args.calls), indent=2))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

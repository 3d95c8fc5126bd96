# How strong each injected fault is (quad_sim.faults.FaultConfig; `quad fly --fault`): the sim
# node's fault_config.* parameters. docs/faults.md lists the kinds.
/**:
  ros__parameters:
    fault_config:
      gps_glitch_offset_m: [10.0, 0.0, 0.0]     # gps-glitch: jump of every fix [m; map E, N, U]
      imu_spike_accel_mps2: [40.0, -40.0, 40.0]  # imu-spike: added specific force [m/s^2; FLU]
      imu_spike_gyro_radps: [8.0, -8.0, 4.0]    # imu-spike: added body rates [rad/s; FLU]
      mag_disturbance_rad: 0.8                  # mag-disturbance: field turned about up [rad]
      wind_gust_mps: [6.0, 4.0, 0.0]            # wind-gust: added wind [m/s; map E, N, U]
      motor_degraded_fraction: 0.5              # motor-degraded: max thrust / nominal [1]
